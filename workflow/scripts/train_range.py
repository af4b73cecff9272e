"""One range reconstructor: fit on the training drives, score on the validation drives (rule train_range)."""
from roadpipe.applications import training
from roadpipe.applications.specs import range_model_spec
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    spec = range_model_spec(params.kind, params.spec)
    band = tuple(float(b) for b in params.observable_band_m)
    train = io.read_netcdf(inputs.train, kind="vehicle_responses")
    validation = io.read_netcdf(inputs.validation, kind="vehicle_responses")
    model, record = training.train_range(params.kind, train, validation, spec, band)
    with io.atomic_path(outputs.model) as tmp:
        model.save(tmp)
    io.write_netcdf(record, outputs.record)


run(main, globals())
