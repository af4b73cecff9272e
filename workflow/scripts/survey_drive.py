"""A batch of logger files -> each one's drive folder and status.json (rules survey_drive_<k>:
one process, one model load, for config drives_per_job files). A file read_logger or the
reconstruction refuses is recorded as "refused" (roadpipe.applications.survey.run_drive) with one line on
stderr (and in the log); the job still succeeds, so the table lists it."""
import sys

from roadpipe.applications import survey
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    for logger, out_dir in zip(inputs.logger, params.out_dirs):
        status = survey.run_drive(logger, out_dir, params.models_dir, params.cfg)
        if status["status"] == "refused":
            line = f"survey_drive: refused: {status['reason']}"
            print(line)
            print(line, file=sys.__stderr__, flush=True)
        else:
            print(f"{logger}: {status['km']:.3f} km in {status['seconds']:.2f} s, "
                  f"{status['segments']} segments")


run(main, globals())
