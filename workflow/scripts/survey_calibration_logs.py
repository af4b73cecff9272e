"""The example's calibration drives: the known stretch's measured profile + one logger file of
the true car per run (rule survey_calibration_logs)."""
from roadpipe.applications import survey_example
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    for k, path in enumerate(outputs.runs):
        drawn = survey_example.calibration_files(params.cfg, params.vehicle, path, outputs.profile, run=k)
        print(f"calibration run {k}: {drawn}")


run(main, globals())
