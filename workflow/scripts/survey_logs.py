"""One logger file of the example survey, simulated from the vehicle (rule survey_logs)."""
from roadpipe.applications import survey_example
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    survey_example.example_logger_file(params.cfg, params.vehicle, int(params.index), outputs.logger,
                               outputs.truth)


run(main, globals())
