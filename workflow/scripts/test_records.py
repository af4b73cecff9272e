"""A scenario's drives as a reconstruction step receives them, without the truth (rule test_records)."""
from roadpipe import io
from roadpipe.applications import experiment
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    responses = io.read_netcdf(inputs[0], kind="vehicle_responses")
    io.write_netcdf(experiment.record_view(responses), outputs[0])


run(main, globals())
