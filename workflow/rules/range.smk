# Beyond the paper: drives over the whole operating range, and the reconstructors
# trained on them (one model for every speed, payload and class).
from roadpipe.reconstruction.store import RANGE_CHANNEL_SETS as _RANGE_CHANNEL_SETS

#: The one-accelerometer channel sets of the range models (ALL_<set>.npz beside ALL.npz).
ONE_CHANNEL_SETS = [k for k in _RANGE_CHANNEL_SETS if k != "both"]


def range_channel_model_files(family):
    """A range family's one-accelerometer models (for the manifest and `roadpipe
    reconstruct`; the workflow's rule reconstruct reads ALL.npz alone, model_files)."""
    if family not in RANGE_FAMILIES:
        return []
    return [res("models", family, _RANGE_CHANNEL_SETS[c][0]) for c in ONE_CHANNEL_SETS]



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


rule train_range_channels:
    """The range reconstructor of one accelerometer (body or front axle only: the channel sets
    a logger gives, roadpipe.reconstruction.store.RANGE_CHANNEL_SETS), on the same drives as
    train_range; `roadpipe reconstruct` uses it for a record without the other channel."""
    input:
        train=res("responses", "range", "train.nc"),
        validation=res("responses", "range", "validation.nc"),
    output:
        model=res("models", "{kind}", "ALL_{channel_set}.npz"),
        record=res("models", "{kind}", "ALL_{channel_set}_record.nc"),
    wildcard_constraints:
        kind="|".join(RANGE_FAMILIES) or "none",
        channel_set="|".join(ONE_CHANNEL_SETS),
    params:
        kind="{kind}",
        channel_set="{channel_set}",
        spec=lambda w: plain(config["range_models"][w.kind]),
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
