"""kalman_selfcal on the range validation drives: the conformal widening of its IRI interval
(rule kalman_iri_calibration)."""
import json

from roadpipe import io
from roadpipe.applications import experiment
from roadpipe.applications.scripting import run
from roadpipe.physics import vehicle


def main(inputs, outputs, params, threads):
    validation = io.read_netcdf(inputs.validation, kind="vehicle_responses")
    (reconstructor,) = experiment.workflow_reconstructors(
        "kalman", ["kalman_selfcal"], vehicle_cfg=dict(params.vehicle),
        kalman_cfg=dict(params.kalman)).values()
    cal = experiment.kalman_iri_calibration(validation, reconstructor)
    cal["validation"] = "range_models.validation drives (rule kalman_iri_calibration)"
    # fitted for this believed vehicle only: the command applies it to no other
    cal["vehicle_sha256"] = vehicle.parameters_sha256(reconstructor.vehicle_params)
    cal["vehicle"] = "the workflow's nominal vehicle (baselines.kalman.nominal)"
    with io.atomic_path(outputs[0]) as tmp:
        with open(tmp, "w") as f:
            json.dump(cal, f, indent=2)
    print(f"posterior coverage {cal['posterior_coverage']:.2f} on {cal['n_drives']} drives; "
          f"widening factor {cal['widening_factor']:.4f}")


run(main, globals())
