"""The calibrated vehicle over its training drives (rule survey_training)."""
from roadpipe import io
from roadpipe.applications import survey
from roadpipe.physics import vehicle
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    calibrated = vehicle.load_parameters(inputs.vehicle)
    io.write_netcdf(survey.training_responses(params.cfg, calibrated), outputs[0])


run(main, globals())
