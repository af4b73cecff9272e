"""summary.json separates routine notes from warnings: a record finer than the grid low-passed
onto it, units the data confirmed, gravity removed at its level are ``notes``; what a user
should act on (a record coarser than the grid, a sensor axis that may point down) stays in
``warnings``."""
import json
from pathlib import Path

import numpy as np
import pytest

from roadpipe import io
from roadpipe.applications import cli
from roadpipe.reconstruction import pipeline, readers

KALMAN = ("--method", "kalman", "--no-selfcal", "--no-figures", "--quiet")
G = 9.80665


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """A 320 m class C drive at 40 km/h as ``roadpipe simulate`` writes it (0.25 m grid)."""
    tmp = tmp_path_factory.mktemp("notes")
    assert cli.main(["road", "--iso-class", "C", "--length-m", "320", "--seed", "5",
                     "--out", str(tmp / "road.csv")]) == 0
    assert cli.main(["simulate", str(tmp / "road.csv"), "--speed-kmh", "40",
                     "--out", str(tmp / "sim.csv")]) == 0
    return io.read_csv_columns(tmp / "sim.csv", ["time_s", "distance_m", "accel_sprung_mps2",
                                                  "accel_front_axle_mps2"])


def _summary(tmp_path: Path, name: str, columns: dict) -> dict:
    path = io.write_csv_columns(tmp_path / f"{name}.csv", columns, fmt="%.12g")
    assert cli.main(["reconstruct", str(path), *KALMAN, "--out", str(tmp_path / name)]) == 0
    return json.loads((tmp_path / name / "summary.json").read_text())


def test_routine_conversions_are_notes(drive, tmp_path):
    """Time-logged at twice the grid's rate with gravity on both channels: the resampling and
    the gravity removal are notes; warnings stays an (empty) list."""
    t = np.arange(0.0, drive["time_s"][-1], (drive["time_s"][1] - drive["time_s"][0]) / 2)
    cols = {"time_s": t, "speed_kmh": np.full(t.size, 40.0),
            **{c: np.interp(t, drive["time_s"], drive[c]) + G
               for c in ("accel_sprung_mps2", "accel_front_axle_mps2")}}
    s = _summary(tmp_path, "fine", cols)
    assert s["warnings"] == [], s["warnings"]
    assert s["resampling"] in s["notes"] and s["resampling"].startswith("resampled from")
    gravity = [n for n in s["notes"] if "gravity included" in n]
    assert len(gravity) == 2, s["notes"]


def test_what_to_act_on_stays_a_warning(drive, tmp_path):
    """Every other station only (0.5 m, coarser than the 0.25 m grid: interpolated, the short
    waves missing) and the body channel at -1 g (axis down?): both warnings."""
    k = slice(None, None, 2)
    cols = {"distance_m": drive["distance_m"][k], "speed_kmh": np.full(drive["distance_m"][k].size, 40.0),
            "accel_sprung_mps2": drive["accel_sprung_mps2"][k] - G,
            "accel_front_axle_mps2": drive["accel_front_axle_mps2"][k]}
    s = _summary(tmp_path, "coarse", cols)
    assert s["resampling"] in s["warnings"] and "interpolation only" in s["resampling"]
    assert any("sensor axis may point down" in w for w in s["warnings"]), s["warnings"]
    assert s["resampling"] not in s["notes"]


def test_resampling_is_routine_below_the_grid_step():
    def rec(step):
        x = np.arange(0.0, 100.0, step)
        return readers.Record(x, {}, 40.0, {})
    assert pipeline.resampling_is_routine(rec(0.08), 0.25)
    assert not pipeline.resampling_is_routine(rec(0.25), 0.25)
    assert not pipeline.resampling_is_routine(rec(0.5), 0.25)
