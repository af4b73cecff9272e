# Reconstruction: every class network of a family applied to one scenario's responses.


rule reconstruct:
    """Profiles reconstructed by each class network, under each protocol of the family."""
    input:
        responses=res("responses", "test", "{scenario}.nc"),
        models=lambda w: model_files(w.family),
    output:
        res("reconstructions", "{scenario}", "{family}.nc"),
    wildcard_constraints:
        family="|".join(FAMILIES),
    params:
        family="{family}",
        code=code("narx", "experiment"),
    threads: 1
    log:
        log_("reconstruct_{scenario}_{family}"),
    benchmark:
        bench_("reconstruct_{scenario}_{family}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/reconstruct.py"
