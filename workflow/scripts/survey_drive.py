"""A batch of drives (a logger file, or the files of one trip joined) -> each one's drive
folder and status.json (rules survey_drive_<k>:
one process, one model load, for config drives_per_job files). A file read_logger or the
reconstruction refuses is recorded as "refused" (roadpipe.applications.survey.run_drive) with one line on
stderr (and in the log); the job still succeeds, so the table lists it."""
import sys

from roadpipe.applications import survey
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    # each drive's files: one logger file, or the back-to-back files of one trip (logger.join)
    files = getattr(params, "files", None) or [[f] for f in inputs.logger]
    for logger, out_dir in zip(files, params.out_dirs):
        logger = logger[0] if len(logger) == 1 else list(logger)
        status = survey.run_drive(logger, out_dir, params.models_dir, params.cfg)
        if status["status"] == "refused":
            line = f"survey_drive: refused: {status['reason']}"
            print(line)
            print(line, file=sys.__stderr__, flush=True)
        else:
            print(f"{logger}: {status['km']:.3f} km in {status['seconds']:.2f} s, "
                  f"{status['segments']} segments")


run(main, globals())
