# The survey's settings and helpers (workflow/Snakefile.survey includes this before
# rules/survey.smk). Paths under config["results_dir"] (default results/survey).
import json
from pathlib import Path

from roadpipe.applications import survey as _survey
from roadpipe.applications import survey_example as _survey_example
from roadpipe.applications import survey_model as _survey_model
from roadpipe.physics.vehicle import load_parameters
from roadpipe.applications.workflow_support import code_hash

SURVEY = config.get("results_dir", "results/survey")
REPO = Path(workflow.basedir).parent
SURVEY_SRC = REPO / "src" / "roadpipe"
SURVEY_SCRIPTS = REPO / "workflow" / "scripts"
# which parts of the simulated example run (its logger files, its calibration stretch); the
# Snakefile's check_example has checked those parts and nothing else
SURVEY_EXAMPLE_USE = _survey_example.example_use(config)
# vehicle: unknown (no vehicle model): the range model is trained on the calibration drives
# alone (rule survey_model_unknown); too few of them, or too narrow a speed span, is refused here
_survey_model.check_calibration_set(config)
SURVEY_UNKNOWN = _survey_model.is_unknown_vehicle(config)
# The user's own files (config survey_files / calibration_files; roadpipe.applications.survey): None = the
# simulated example. A drive is named by its (first) file's stem: {drive: [its files]}, the
# back-to-back files of one trip one drive with logger.join: consecutive (decided here from each
# file's first and last time rows, roadpipe.applications.survey.user_survey_drives); the
# example's files are never joined.
SURVEY_USER = _survey.user_survey_drives(config)
SURVEY_USER_CAL = _survey_model.user_calibration_set(config)
try:
    # the NOMINAL (data-sheet) vehicle the user believes in: calibration starts from it
    SURVEY_VEHICLE = None if SURVEY_UNKNOWN else json.loads(json.dumps(
        load_parameters(config["vehicle"]), sort_keys=True))
    # the example's TRUE car (example.true_vehicle): drives the logger files and the
    # calibration run; only the example's simulation rules see it (the user's survey and
    # calibration files: nothing is simulated, no example data sheet is needed)
    SURVEY_TRUE_VEHICLE = json.loads(json.dumps(_survey_example.true_vehicle(config), sort_keys=True)) \
        if any(SURVEY_EXAMPLE_USE.values()) else None
except ValueError as _exc:
    raise ValueError(f"survey config: {_exc}") from None
SURVEY_EXAMPLE = _survey.example_files(config) if SURVEY_EXAMPLE_USE["survey"] else []
SURVEY_FILES = list(SURVEY_USER) if SURVEY_USER else [f["name"] for f in SURVEY_EXAMPLE]
# the rules' params: the user's file lists are inputs, not parameters (a model does not
# rerun because the survey's file list changed); the per-drive output keys (profile_format,
# localized: roadpipe.applications.survey.drive_exports; write_normalised, drive_netcdf:
# roadpipe.applications.survey.process_drive) reach the survey_drive_<k> rules alone, so changing them reruns the drive
# jobs, not the calibration, training or model
SURVEY_EXPORT_KEYS = ("profile_format", "localized", "write_normalised", "drive_netcdf")
# logger.join / join_max_gap_s decide the drives (their files), not how a file is read: not in
# the calibration's, training's or model's params; the drive jobs get them with survey_files
SURVEY_JOIN_KEYS = ("join", "join_max_gap_s")
SURVEY_CFG = json.loads(json.dumps({k: ({kk: vv for kk, vv in v.items() if kk not in SURVEY_JOIN_KEYS}
                                        if k == "logger" and isinstance(v, dict) else v)
                                    for k, v in config.items()
                                    if k not in ("survey_files", "calibration_files",
                                                 "drives_per_job", *SURVEY_EXPORT_KEYS)},
                                   sort_keys=True))
SURVEY_DRIVE_CFG = json.loads(json.dumps(
    {**SURVEY_CFG, **{k: config[k] for k in SURVEY_EXPORT_KEYS if k in config}}, sort_keys=True))
if SURVEY_USER:
    SURVEY_DRIVE_CFG["logger"].update({k: config["logger"][k] for k in SURVEY_JOIN_KEYS
                                       if config["logger"].get(k) is not None})
SURVEY_FIGURE_NAMES = ("iri_along", "iri_by_class", "map")
SURVEY_REPORT = "Survey"


def sres(*parts):
    return str(Path(SURVEY, *parts))


def sbench(name):
    """A rule's benchmark TSV (wall time, peak RSS, CPU time): what
    config/profiles/slurm/resources_from_benchmarks.py --survey-run reads."""
    return sres("benchmarks", f"{name}.tsv")


# The calibration drives: the user's (calibration_files) or the example's simulated runs over
# its known stretch (one run, or calibration.runs; roadpipe.applications.survey_example.example_calibration_set).
SURVEY_EXAMPLE_CAL = (_survey_example.example_calibration_set(config, SURVEY)
                      if SURVEY_EXAMPLE_USE["calibration"] else [])
SURVEY_CAL_SET = SURVEY_USER_CAL or SURVEY_EXAMPLE_CAL
SURVEY_CAL_LOGGERS = [e["logger"] for e in SURVEY_CAL_SET]
SURVEY_CAL_PROFILES = [e["profile"] for e in SURVEY_CAL_SET]
# each run's start on its profile as known (a calibration_files entry's offset_m; None: not known)
SURVEY_CAL_OFFSETS = [e.get("offset_m") for e in SURVEY_CAL_SET]


def survey_logger(drive):
    """A drive's logger files: the user's (survey_files; several when joined, in time order)
    or the example's simulated one."""
    if SURVEY_USER:
        return list(SURVEY_USER[drive])
    return [sres("example", "logger", f"{drive}.csv")]


# The drives in batches of drives_per_job, one job (one process: one start-up, one model
# load) per batch. Each batch is its own rule, survey_drive_<k> (a job's outputs
# must share one wildcard pattern, so the batches cannot be instances of one rule). Changing
# drives_per_job regroups the jobs, reruns nothing else; adding a file reruns its batch.
SURVEY_BATCHES = _survey.drive_batches(
    SURVEY_FILES, config.get("drives_per_job", _survey.DRIVES_PER_JOB))


def survey_code(script):
    return code_hash(SURVEY_SCRIPTS / script, SURVEY_SRC)


def survey_outputs():
    return [sres("survey", "segments.csv"), sres("survey", "segments.geojson"),
            sres("survey", "drives.csv"), sres("survey", "calibration.json"),
            sres("survey", "repeatability.csv"), sres("survey", "localized.csv"),
            *[sres("survey", "figures", f"{name}.png") for name in SURVEY_FIGURE_NAMES],
            # against the simulated truth: the example only (real files have none)
            *([] if SURVEY_USER else [sres("survey", "accuracy.md")])]
