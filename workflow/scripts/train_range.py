"""One range reconstructor: fit on the training drives, score on the validation drives (rules
train_range and train_range_channels: the config's channels, or one channel set of
roadpipe.reconstruction.store.RANGE_CHANNEL_SETS). The validation medians go into the model's
metadata, whence the manifest and `roadpipe reconstruct`'s summary read them."""
from roadpipe.applications import training
from roadpipe.applications.specs import range_model_spec
from roadpipe import io
from roadpipe.applications.scripting import run
from roadpipe.reconstruction import store

#: Validation medians of the training record copied into the model's metadata.
VALIDATION_KEYS = ("val_r_band_median", "val_r_band_p10", "val_iri_error_pct_median",
                   "val_iri_error_pct_p90")


def main(inputs, outputs, params, threads):
    cfg = dict(params.spec)
    channel_set = getattr(params, "channel_set", None) or ""
    if channel_set:   # one accelerometer: its channel alone; the payload proxy needs both
        cfg.update(channels=list(store.RANGE_CHANNEL_SETS[channel_set][1]), payload_basis=False)
    spec = range_model_spec(params.kind, cfg)
    band = tuple(float(b) for b in params.observable_band_m)
    train = io.read_netcdf(inputs.train, kind="vehicle_responses")
    validation = io.read_netcdf(inputs.validation, kind="vehicle_responses")
    model, record = training.train_range(params.kind, train, validation, spec, band)
    model.metadata["validation"] = {
        "drives": int(record.sizes["val_record"]), "observable_band_m": list(band),
        **{k.removeprefix("val_"): float(record.attrs[k]) for k in VALIDATION_KEYS}}
    with io.atomic_path(outputs.model) as tmp:
        model.save(tmp)
    io.write_netcdf(record, outputs.record)


run(main, globals())
