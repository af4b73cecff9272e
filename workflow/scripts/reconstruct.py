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
    records = io.read_netcdf(inputs.records, kind="drive_records")
    truth = io.read_netcdf(inputs.truth[0], kind="vehicle_responses") if len(inputs.truth) else None
    cal = None
    if len(inputs.iri_calibration):
        with open(inputs.iri_calibration[0]) as f:
            cal = json.load(f)
    reconstructors = experiment.workflow_reconstructors(
        params.family, params.protocols, model_files=list(inputs.models),
        assessment=dict(params.assessment), vehicle_cfg=dict(params.vehicle) or None,
        kalman_cfg=dict(params.kalman), iri_calibration=cal)
    ds = experiment.reconstruct_scenario(params.family, records, reconstructors,
                                         true_vehicle=dict(params.vehicle) or None, truth=truth)
    io.write_netcdf(ds, outputs[0])


run(main, globals())
