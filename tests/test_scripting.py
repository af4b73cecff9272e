"""A workflow job's failure as its first line (roadpipe.applications.scripting.run): a refused
input is one line at the top of the rule's log and on stderr, no traceback; an unexpected
error the same line first, then its traceback, set apart."""
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from roadpipe.applications import scripting
from roadpipe.io import InputError

ROOT = Path(__file__).resolve().parents[1]


def _smk(log: Path, rule: str = "some_rule"):
    return SimpleNamespace(log=[str(log)], input=[], output=[], params=SimpleNamespace(),
                           threads=1, rule=rule)


def _run(main, log: Path, capfd):
    with pytest.raises(SystemExit) as exc:
        scripting.run(main, {"snakemake": _smk(log)})
    return exc.value.code, log.read_text().splitlines(), capfd.readouterr().err.splitlines()


def test_refused_input_is_the_first_line(tmp_path, capfd):
    def main(inputs, outputs, params, threads):
        print("reading drive_007.csv")
        print("  3 columns mapped")
        raise InputError("drive_007.csv: line 51, column 'imu_body_az': 'overflow'\n is not a number")

    code, log, err = _run(main, tmp_path / "a.log", capfd)
    line = "error: drive_007.csv: line 51, column 'imu_body_az': 'overflow' is not a number"
    assert code == 2
    assert log == [line, scripting.OUTPUT_RULE, "reading drive_007.csv", "  3 columns mapped"]
    assert err == [f"rule some_rule: {line}"]


def test_unexpected_error_line_first_then_its_traceback(tmp_path, capfd):
    def main(inputs, outputs, params, threads):
        print("fitting")
        {}["missing"]

    code, log, err = _run(main, tmp_path / "b.log", capfd)
    assert code == 1
    assert log[:3] == ["error: KeyError: 'missing'", scripting.OUTPUT_RULE, "fitting"]
    assert log[3] == scripting.TRACEBACK_RULE and log[4].startswith("Traceback")
    assert log[-1] == "KeyError: 'missing'"
    assert err[0] == "rule some_rule: error: KeyError: 'missing'"
    assert err[1] == scripting.TRACEBACK_RULE and err[-1] == "KeyError: 'missing'"


def test_success_log_unchanged(tmp_path):
    scripting.run(lambda i, o, p, t: print("ok"), {"snakemake": _smk(tmp_path / "c.log")})
    lines = (tmp_path / "c.log").read_text().splitlines()
    assert lines[0] == "ok" and lines[1].startswith("done in ")


@pytest.mark.workflow
def test_survey_refusal_tops_its_log(tmp_path):
    """The survey's calibration on a measured profile in mm (named elevation_m): the job fails
    with the refusal as the first line of its log and as one line on snakemake's stderr."""
    from roadpipe import io
    from roadpipe.applications import survey_example

    cfg = yaml.safe_load((ROOT / "config" / "survey.yaml").read_text())
    cfg["calibration"]["length_m"] = 300.0
    survey_example.calibration_files(cfg, survey_example.true_vehicle(cfg), tmp_path / "run.csv",
                                     tmp_path / "m.csv")
    p = io.read_csv_columns(tmp_path / "m.csv", ["distance_m", "elevation_m"])
    io.write_csv_columns(tmp_path / "mm.csv", {"distance_m": p["distance_m"],
                                               "elevation_m": 1e3 * p["elevation_m"]})
    (tmp_path / "my.yaml").write_text(
        "results_dir: out\nsurvey_files: .\n"
        "calibration_files: [{logger: run.csv, profile: mm.csv}]\n")
    proc = subprocess.run([sys.executable, "-m", "snakemake", "-s",
                           str(ROOT / "workflow" / "Snakefile.survey"), "--configfile", "my.yaml",
                           "-j1", "--nolock", "out/survey/calibration.json"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode != 0
    log = (tmp_path / "out" / "logs" / "survey_calibrate.log").read_text().splitlines()
    assert log[0].startswith("error: mm.csv: Gd(n0) = ") and "elevations in mm?" in log[0], log
    assert scripting.TRACEBACK_RULE not in log and not any("Traceback" in ln for ln in log)
    said = [ln for ln in (proc.stdout + proc.stderr).splitlines()
            if ln.startswith("rule survey_calibrate: error: ")]
    assert said == [f"rule survey_calibrate: {log[0]}"], (proc.stdout + proc.stderr)[-3000:]
    assert "Traceback" not in proc.stdout + proc.stderr
    print(log[0])
