"""The survey config as an overlay: the packaged defaults (config/survey.yaml, found beside the
workflow) are always read first, a user's --configfile holds only what it changes, and the
example's blocks are checked only where the example is used."""
import copy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from roadpipe.applications import survey_example
from roadpipe.applications.specs import validate_config
from roadpipe.io import InputError

ROOT = Path(__file__).resolve().parents[1]
SNAKEFILE = ROOT / "workflow" / "Snakefile.survey"
SCHEMA = ROOT / "workflow" / "schemas" / "survey.schema.yaml"
DEFAULTS = yaml.safe_load((ROOT / "config" / "survey.yaml").read_text())


def _merge(base: dict, over: dict) -> dict:
    """Snakemake's --configfile merge: dictionaries key by key, everything else replaced."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _own_files(tmp: Path) -> None:
    """Logger files and a calibration pair that exist (a dry run reads none of them)."""
    (tmp / "fleet").mkdir()
    for name in ("run_a.csv", "run_b.csv"):
        (tmp / "fleet" / name).write_text("t_s,imu_z\n0,1\n")
    (tmp / "cal").mkdir()
    (tmp / "cal" / "logger.csv").write_text("t_s,imu_z\n0,1\n")
    (tmp / "cal" / "profile.csv").write_text("distance_m,elevation_m\n0,0\n")


def _dry_run(cwd: Path, configfile: str):
    return subprocess.run([sys.executable, "-m", "snakemake", "-s", str(SNAKEFILE),
                           "--configfile", configfile, "-n", "--nolock", "all"],
                          cwd=cwd, capture_output=True, text=True, timeout=300)


@pytest.mark.workflow
def test_overlay_of_five_keys_from_another_directory(tmp_path):
    """A user config of five keys, run from a directory that is not the repository: the
    defaults come from beside the Snakefile, relative paths are the working directory's, the
    example is neither simulated nor required (example: null) and its speed range does not
    block a narrowed training range."""
    _own_files(tmp_path)
    (tmp_path / "my.yaml").write_text(
        "results_dir: out\n"
        "survey_files: fleet\n"
        "calibration_files: [{logger: cal/logger.csv, profile: cal/profile.csv}]\n"
        "training: {speed_range_kmh: [30.0, 70.0]}\n"      # the example's 35-90 lies outside
        "example: null\n")
    proc = _dry_run(tmp_path, "my.yaml")
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    out = proc.stdout + proc.stderr
    for rule in ("survey_calibrate", "survey_training", "survey_model", "survey_drive_0000",
                 "survey_table"):
        assert f"rule {rule}:" in out, rule
    assert "survey_logs" not in out and "survey_calibration_logs" not in out
    assert "survey_accuracy" not in out
    assert "output: out/survey/segments.csv" in out           # results_dir from the cwd
    assert "input: cal/logger.csv, cal/profile.csv" in out      # inputs from the cwd
    print(f"dry run from {tmp_path}: {out.count('rule ')} jobs listed")


@pytest.mark.workflow
def test_missing_own_file_names_the_working_directory(tmp_path):
    (tmp_path / "my.yaml").write_text("survey_files: fleet/*.csv\n")
    proc = _dry_run(tmp_path, "my.yaml")
    assert proc.returncode != 0
    lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "matches no logger" in ln]
    assert len(lines) == 1 and f"working directory {tmp_path}" in lines[0], lines
    print(lines[0])


def _checked(over: dict) -> dict:
    cfg = _merge(DEFAULTS, over)
    validate_config(cfg, SCHEMA, "survey config")
    survey_example.check_example(cfg)
    return cfg


def test_example_blocks_checked_only_where_used():
    """The shipped example passes; with both own survey and calibration files the example's
    blocks may be absent or disagree with training; each used part still refuses what it
    cannot run, in one line naming the key."""
    _checked({})
    own = {"survey_files": "x", "calibration_files": [{"logger": "a", "profile": "b"}]}
    _checked({**own, "example": None, "calibration": {"length_m": None, "route": None,
                                                      "seed": DEFAULTS["training"]["seed"]}})
    _checked({**own, "training": {"speed_range_kmh": [30.0, 60.0]}})
    _checked({"survey_files": "x", "training": {"speed_range_kmh": [30.0, 60.0]}})
    for over, says in (
            ({"training": {"speed_range_kmh": [30.0, 60.0]}},
             "example.speed_range_kmh [35, 90] must lie inside training.speed_range_kmh [30, 60]"),
            ({"example": {"seed": DEFAULTS["training"]["seed"]}},
             "example.seed must differ from training.seed"),
            ({"survey_files": "x", "calibration": {"seed": DEFAULTS["training"]["seed"]}},
             "calibration.seed must differ from training.seed"),
            ({"calibration": {"seed": DEFAULTS["example"]["seed"]}},
             "calibration.seed must differ from example.seed"),
            ({"calibration_files": [{"logger": "a", "profile": "b"}], "example": None},
             "example.files is required: survey_files is null"),
            ({"survey_files": "x", "example": None},
             "example.true_vehicle is required: calibration_files is null"),
            ({"survey_files": "x", "calibration": {"route": None}},
             "calibration.route is required: calibration_files is null")):
        with pytest.raises(InputError) as exc:
            _checked(over)
        msg = str(exc.value)
        assert says in msg and "\n" not in msg and msg.startswith("survey config: "), (over, msg)
