# Reconstruction: every class network of a family applied to one scenario's responses.


rule reconstruct:
    """The family's methods on the scenario's drives, by the pipeline the command runs
    (every class network's profile for the per-class methods). Only a family with a method
    that reads the truth (the paper's open_loop, persistence, the kalman_true_vehicle bound)
    gets the responses file with the road and the payload."""
    input:
        records=res("records", "test", "{scenario}.nc"),
        truth=lambda w: ([res("responses", "test", f"{w.scenario}.nc")]
                         if reads_truth(w.family, w.scenario) else []),
        models=lambda w: model_files(w.family),
        iri_calibration=lambda w: ([KALMAN_IRI_CALIBRATION] if kalman_selfcal(w.family, w.scenario)
                                   and "range_models" in config else []),
    output:
        res("reconstructions", "{scenario}", "{family}.nc"),
    wildcard_constraints:
        family="|".join(FAMILIES),
    params:
        family="{family}",
        protocols=lambda w: family_protocols(w.family, w.scenario),
        assessment=lambda w: SELECTION_ASSESSMENT if w.family not in MODEL_FREE_FAMILIES else {},
        vehicle=lambda w: VEHICLE if w.family == "kalman" else {},
        kalman=lambda w: kalman_config() if w.family == "kalman" else {},
        code=script_code("reconstruct.py"),
    threads: 1
    log:
        log_("reconstruct_{scenario}_{family}"),
    benchmark:
        bench_("reconstruct_{scenario}_{family}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/reconstruct.py"
