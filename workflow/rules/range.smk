# Beyond the paper: drives over the whole operating range, and the reconstructors
# trained on them (one model for every speed, payload and class).


rule range_roads:
    """Roads of the range training or validation drives (drawn like the generalisation set)."""
    output:
        res("roads", "range", "{split}.nc"),
    wildcard_constraints:
        split="train|validation",
    params:
        spec=lambda w: range_drive_spec(w.split),
        road=plain(config["road"]),
        code=script_code("make_range_roads.py"),
    log:
        log_("range_roads_{split}"),
    benchmark:
        bench_("range_roads_{split}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/make_range_roads.py"


rule range_responses:
    """The truck over the range drives, logged in time and resampled as the command does."""
    input:
        road=res("roads", "range", "{split}.nc"),
    output:
        res("responses", "range", "{split}.nc"),
    wildcard_constraints:
        split="train|validation",
    params:
        spec=lambda w: range_drive_spec(w.split),
        vehicle=VEHICLE,
        simulation=plain(config["simulation"]),
        code=script_code("simulate_range.py"),
    log:
        log_("range_responses_{split}"),
    benchmark:
        bench_("range_responses_{split}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/simulate_range.py"


rule train_range:
    """One range reconstructor, fitted on the training drives and scored on the validation drives."""
    input:
        train=res("responses", "range", "train.nc"),
        validation=res("responses", "range", "validation.nc"),
    output:
        model=res("models", "{kind}", "ALL.npz"),
        record=res("models", "{kind}", "ALL_record.nc"),
    wildcard_constraints:
        kind="|".join(RANGE_FAMILIES) or "none",
    params:
        kind="{kind}",
        spec=lambda w: plain(config["range_models"][w.kind]),
        observable_band_m=plain(config["assessment"]["observable_band_m"]),
        code=script_code("train_range.py"),
    threads: config["training"]["threads"]
    log:
        log_("train_range_{kind}"),
    benchmark:
        bench_("train_range_{kind}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/train_range.py"


rule kalman_iri_calibration:
    """kalman_selfcal on the range validation drives: how far its posterior IRI interval must
    be widened to hold its level (conformal; applied on every test set)."""
    input:
        validation=res("responses", "range", "validation.nc"),
    output:
        KALMAN_IRI_CALIBRATION,
    params:
        vehicle=VEHICLE,
        kalman=kalman_config(),
        code=script_code("kalman_iri_calibration.py"),
    threads: 1
    log:
        log_("kalman_iri_calibration"),
    benchmark:
        bench_("kalman_iri_calibration")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/kalman_iri_calibration.py"
