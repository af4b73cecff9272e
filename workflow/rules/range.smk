# Beyond the paper: drives over the whole operating range, and the reconstructors
# trained on them (one model for every speed, payload and class).
# (the one-accelerometer model lists are in common.smk)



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
    """A truck over the range drives, logged in time and resampled as the command does: the
    nominal truck (the one the Kalman route believes in) for the default, the simulator's exact
    truck for the bounds and the Kalman route's conformal calibration (RANGE_VEHICLES)."""
    input:
        road=res("roads", "range", "{split}.nc"),
    output:
        res("responses", "range", "{vehicle}", "{split}.nc"),
    wildcard_constraints:
        split="train|validation",
        vehicle="|".join(RANGE_VEHICLES),
    params:
        spec=lambda w: range_drive_spec(w.split),
        vehicle=lambda w: RANGE_VEHICLES[w.vehicle],
        simulation=plain(config["simulation"]),
        code=script_code("simulate_range.py"),
    log:
        log_("range_responses_{vehicle}_{split}"),
    benchmark:
        bench_("range_responses_{vehicle}_{split}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/simulate_range.py"


rule train_range:
    """One range reconstructor, fitted on the training drives and scored on the validation
    drives of its family's truck (range_vehicle: nominal for the default, exact for a bound)."""
    input:
        train=lambda w: range_responses(w.kind, "train"),
        validation=lambda w: range_responses(w.kind, "validation"),
    output:
        model=res("models", "{kind}", "ALL.npz"),
        record=res("models", "{kind}", "ALL_record.nc"),
    wildcard_constraints:
        kind="|".join(RANGE_FAMILIES) or "none",
    params:
        kind=lambda w: RANGE_MODEL_KINDS[w.kind],
        spec=lambda w: plain(method_config(w.kind)),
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


rule train_range_channels:
    """The range reconstructor of one accelerometer (body or front axle only: the channel sets
    a logger gives, roadpipe.reconstruction.store.RANGE_CHANNEL_SETS), on the same drives as
    train_range; `roadpipe reconstruct` uses it for a record without the other channel."""
    input:
        train=lambda w: range_responses(w.kind, "train"),
        validation=lambda w: range_responses(w.kind, "validation"),
    output:
        model=res("models", "{kind}", "ALL_{channel_set}.npz"),
        record=res("models", "{kind}", "ALL_{channel_set}_record.nc"),
    wildcard_constraints:
        kind="|".join(RANGE_FAMILIES) or "none",
        channel_set="|".join(ONE_CHANNEL_SETS),
    params:
        kind=lambda w: RANGE_MODEL_KINDS[w.kind],
        channel_set="{channel_set}",
        spec=lambda w: plain(method_config(w.kind)),
        observable_band_m=plain(config["assessment"]["observable_band_m"]),
        code=script_code("train_range.py"),
    threads: config["training"]["threads"]
    log:
        log_("train_range_{kind}_{channel_set}"),
    benchmark:
        bench_("train_range_{kind}_{channel_set}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/train_range.py"


rule kalman_iri_calibration:
    """kalman_selfcal on the range validation drives: how far its posterior IRI interval must
    be widened to hold its level (conformal; applied on every test set). On the drives of the
    simulator's exact truck: the truck the route believes in (nominal) is not the one that
    drove, as on every test set."""
    input:
        validation=res("responses", "range", "exact", "validation.nc"),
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
