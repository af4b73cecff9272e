"""One family's methods on one scenario's drives, through the pipeline `roadpipe reconstruct`
runs (rule reconstruct)."""
import json

from roadpipe import io
from roadpipe.applications import experiment
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    if params.family in ("narx", "lookahead"):
        import torch

        torch.set_num_threads(threads)
    responses = io.read_netcdf(inputs.responses, kind="vehicle_responses")
    cal = None
    if len(inputs.iri_calibration):
        with open(inputs.iri_calibration[0]) as f:
            cal = json.load(f)
    reconstructors = experiment.workflow_reconstructors(
        params.family, params.protocols, model_files=list(inputs.models),
        assessment=dict(params.assessment), vehicle_cfg=dict(params.vehicle) or None,
        kalman_cfg=dict(params.kalman), iri_calibration=cal)
    ds = experiment.reconstruct_scenario(params.family, responses, reconstructors,
                                         true_vehicle=dict(params.vehicle) or None)
    io.write_netcdf(ds, outputs[0])


run(main, globals())
