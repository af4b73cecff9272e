"""Every class network (or the model-based smoother) of a family on one scenario's drives
(rule reconstruct)."""
from roadpipe.applications import experiment
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    if params.family in ("narx", "lookahead"):
        import torch

        torch.set_num_threads(threads)
    responses = io.read_netcdf(inputs.responses, kind="vehicle_responses")
    if params.family == "persistence":
        ds = experiment.reconstruct_persistence(responses)
    elif params.family.startswith("range_"):
        from roadpipe.reconstruction import reconstructors

        ds = experiment.reconstruct_range(params.family, responses, reconstructors.load(inputs.models[0]))
    elif params.family == "kalman":
        cal = None
        if len(inputs.iri_calibration):
            import json

            cal = json.loads(open(inputs.iri_calibration[0]).read())
        ds = experiment.reconstruct_kalman(responses, params.vehicle, params.method,
                                           selfcal=bool(params.selfcal), iri_calibration=cal)
    else:
        ds = experiment.reconstruct(params.family, responses, experiment.load_models(inputs.models))
    io.write_netcdf(ds, outputs[0])


run(main, globals())
