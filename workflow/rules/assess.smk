# Assessment: R, error, IRI and ISO class of every reconstruction; class selection.


rule assess:
    """Metrics per case and protocol, with the honest and the oracle class selection."""
    input:
        roads=res("roads", "test", "{scenario}.nc"),
        responses=res("responses", "test", "{scenario}.nc"),
        reconstructions=expand(res("reconstructions", "{{scenario}}", "{family}.nc"), family=FAMILIES),
    output:
        res("assessments", "{scenario}.nc"),
    params:
        assessment=plain({k: config["assessment"][k] for k in
                          ("observable_band_m", "classify_band_cpm", "welch_nperseg")}),
        code=script_code("assess.py"),
    log:
        log_("assess_{scenario}"),
    benchmark:
        bench_("assess_{scenario}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/assess.py"
