"""Every class network of a family on one scenario's drives (rule reconstruct)."""
from roadpipe import experiment, io
from roadpipe.scripting import run


def main(inputs, outputs, params, threads):
    responses = io.read_netcdf(inputs.responses, kind="vehicle_responses")
    models = experiment.load_models(inputs.models)
    ds = experiment.reconstruct(params.family, responses, models)
    io.write_netcdf(ds, outputs[0])


run(main, globals())
