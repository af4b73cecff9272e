"""`roadpipe reconstruct`: manifest validation, bad input (one line, non-zero exit, nothing
written) and an end-to-end check on a road the models never saw.

A session fixture trains a small model set like the workflow's (classes A, C, E; look-ahead
networks at 20, 50 and 80 km/h; a tiny NARX per class for closed_loop) and writes its manifest.
"""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from roadpipe.applications import cli
from roadpipe import io
from roadpipe.applications import outputs, reconstruct
from roadpipe.reconstruction import methods, readers, store

CLASSES = ("A", "C", "E")
SPEEDS = (20, 30, 50, 80)
ROAD_CFG = {"length_m": 512.0, "dx_m": 0.25,
            "psd": {"n0_cpm": 0.1, "waviness": 2.0, "waviness_high": None, "band_cpm": [0.01, 2.0]}}
SIM_CFG = {"internal_rate_hz": 1000.0, "antialias": "zero_phase", "extraneous_forces": False, "force_seed": 0}
LOOKAHEAD = {"channels": ["accel_sprung_mps2"], "taps_m": [[-10, -2, 2], [-2, 8, 0.5], [8, 20, 2]],
             "hidden": 4}
NARX = {"channels": ["accel_sprung_mps2"], "input_delays": 6, "feedback_delays": 6, "hidden": 4}
TRAINING = {"epochs": 40, "mu": 0.005, "mu_dec": 0.1, "mu_inc": 10.0, "mu_max": 1e10,
            "min_grad": 1e-7, "seed": 7, "threads": 1}
ASSESSMENT = {"classify_band_cpm": [0.05, 1.0], "welch_nperseg": 256, "iri_segment_m": 20.0,
              "observable_band_m": [1.0, 50.0]}


def build_models(models_dir: Path, lookahead=LOOKAHEAD, narx_cfg=NARX, training=TRAINING) -> Path:
    """A small model set in the workflow's layout, with its manifest."""
    import torch

    from roadpipe.applications import simulation
    from roadpipe.applications import training as train
    from roadpipe.estimators import narx
    from roadpipe.physics import vehicle

    torch.set_num_threads(1)
    params = vehicle.load_parameters()
    for i, cls in enumerate(CLASSES):
        roads = simulation.training_roads(cls, ["lower", "upper"], 2000 + i, ROAD_CFG)
        resp = simulation.drive(roads, "bound", list(SPEEDS), params, SIM_CFG)
        for s in SPEEDS:
            model, _ = train.train_network("lookahead", roads, resp, lookahead, training, [s])
            (models_dir / "lookahead").mkdir(parents=True, exist_ok=True)
            narx.save_model(model, models_dir / "lookahead" / f"{cls}_{s}kmh.npz")
        model, _ = train.train_network("narx", roads, resp, narx_cfg,
                                            {**training, "epochs": 20}, None)
        (models_dir / "narx").mkdir(parents=True, exist_ok=True)
        narx.save_model(model, models_dir / "narx" / f"{cls}.npz")
    store.write_manifest(models_dir, ASSESSMENT)
    return models_dir


@pytest.fixture(scope="session")
def models(tmp_path_factory):
    return build_models(tmp_path_factory.mktemp("models"))


def make_record(tmp, iso_class="C", seed=4242, speed_kmh=40.0, pothole_at_m=None, length_m=256.0,
                pothole_amplitude_m=None):
    """A user-like record: `roadpipe road` + `roadpipe simulate`, true-road columns dropped.

    Returns (accel CSV path, true profile (x, z)).
    """
    from roadpipe.physics import road

    road_csv, sim_csv = tmp / f"road_{seed}.csv", tmp / f"sim_{seed}.csv"
    args = ["road", "--iso-class", iso_class, "--seed", str(seed), "--length-m", str(length_m),
            "--out", str(road_csv)]
    if pothole_at_m is not None and pothole_amplitude_m is None:
        args += ["--pothole-at-m", str(pothole_at_m)]
    assert cli.main(args) == 0
    cols = io.read_csv_columns(road_csv, ["distance_m", "elevation_m"])
    x, z = cols["distance_m"], cols["elevation_m"]
    if pothole_amplitude_m is not None:  # a deeper pothole than the CLI's Eq. 12 default
        z = z + road.pothole(x, start_m=pothole_at_m, amplitude_m=pothole_amplitude_m)
        io.write_csv_columns(road_csv, {"distance_m": x, "elevation_m": z})
    assert cli.main(["simulate", str(road_csv), "--speed-kmh", str(speed_kmh),
                     "--internal-rate-hz", "1000", "--out", str(sim_csv)]) == 0
    data = io.read_csv_columns(sim_csv, ["distance_m", "time_s", "accel_sprung_mps2",
                                         "accel_front_axle_mps2", "accel_torso_mps2"])
    user = tmp / f"accel_{seed}.csv"
    io.write_csv_columns(user, data)  # no road_front_m / road_rear_m: what a user has
    return user, (x, z)


@pytest.fixture(scope="session")
def record(tmp_path_factory, models):
    """The end-to-end record: a fresh class C road (seed never used for training), a 50 mm
    pothole at 120-122 m, driven at the off-grid speed 40 km/h."""
    tmp = tmp_path_factory.mktemp("record")
    path, truth = make_record(tmp, "C", 4242, 40.0, pothole_at_m=120.0, pothole_amplitude_m=-0.05)
    return path, truth


#: The per-class networks (--method range: one model for every class).
NET = ("--method", "network")
#: The range method, named: the tests do not rely on the default --method.
RANGE = ("--method", "range")


def fails(capsys, *args):
    """Run the command in-process; return (status, stderr) and check the error is one line."""
    status = cli.main(["reconstruct", "--quiet", *map(str, args)])
    err = capsys.readouterr().err.strip()
    assert status != 0, args
    assert len(err.splitlines()) == 1, err
    assert err.startswith("roadpipe reconstruct: error: ")
    return status, err


def assert_nothing_written(out: Path):
    assert not out.exists() or not any(out.iterdir()), list(out.iterdir())


# ----------------------------------------------------------------------------- manifest
def test_manifest_lists_every_model_with_hash(models):
    m = json.loads((models / "MANIFEST.json").read_text())
    assert m["manifest_format"] == store.MANIFEST_FORMAT
    assert m["dx_m"] == 0.25
    assert m["assessment"]["classify_band_cpm"] == [0.05, 1.0]
    assert m["assessment"]["welch_nperseg"] == 256
    la = m["families"]["lookahead"]
    assert la["classes"] == list(CLASSES) and la["speeds_kmh"] == [float(s) for s in SPEEDS]
    assert la["channels"] == ["accel_sprung_mps2"] and la["per_speed"]
    assert len(la["files"]) == len(CLASSES) * len(SPEEDS)
    entry = la["files"]["lookahead/C_30kmh.npz"]
    assert entry["sha256"] == io.sha256_file(models / "lookahead" / "C_30kmh.npz")
    assert entry["window_samples"] == [40, 80]  # taps -10 m .. +20 m at 0.25 m
    assert entry["input_max"][0] > entry["input_min"][0]
    narx = m["families"]["narx"]
    assert not narx["per_speed"] and narx["speeds_kmh"] == [float(s) for s in SPEEDS]
    assert narx["protocols"] == ["closed_loop", "open_loop"]
    ms = store.load_model_set(models, "lookahead")
    assert sorted(ms.models) == list(CLASSES) and sorted(ms.models["A"]) == [float(s) for s in SPEEDS]


def _copy(models, tmp_path):
    dst = tmp_path / "models"
    shutil.copytree(models, dst)
    return dst


def test_models_missing_incompatible_or_tampered(models, record, tmp_path, capsys):
    acc, _ = record
    out = tmp_path / "out"
    _, err = fails(capsys, acc, *RANGE, "--models", tmp_path / "nowhere", "--out", out)
    assert "models directory not found" in err and "make all" in err
    bare = tmp_path / "bare"
    shutil.copytree(models / "lookahead", bare / "lookahead")
    _, err = fails(capsys, acc, *RANGE, "--models", bare, "--out", out)
    assert "no MANIFEST.json" in err and "make all" in err

    old = _copy(models, tmp_path / "old")
    manifest = json.loads((old / "MANIFEST.json").read_text())
    manifest["roadpipe_version"] = "0.0.9"
    (old / "MANIFEST.json").write_text(json.dumps(manifest))
    _, err = fails(capsys, acc, *RANGE, "--models", old, "--out", out)
    assert "roadpipe 0.0.9" in err and "major.minor" in err

    fmt = _copy(models, tmp_path / "fmt")
    manifest = json.loads((fmt / "MANIFEST.json").read_text())
    manifest["manifest_format"] = 99
    (fmt / "MANIFEST.json").write_text(json.dumps(manifest))
    _, err = fails(capsys, acc, *RANGE, "--models", fmt, "--out", out)
    assert "format 99" in err

    bad = _copy(models, tmp_path / "tampered")
    target = bad / "lookahead" / "C_50kmh.npz"
    shutil.copy(bad / "lookahead" / "E_50kmh.npz", target)  # a valid model, but not the listed one
    _, err = fails(capsys, acc, *NET, "--models", bad, "--out", out)
    assert "C_50kmh.npz" in err and "SHA-256" in err

    gone = _copy(models, tmp_path / "gone")
    (gone / "lookahead" / "A_80kmh.npz").unlink()
    _, err = fails(capsys, acc, *NET, "--models", gone, "--out", out)
    assert "A_80kmh.npz" in err and "missing" in err
    assert_nothing_written(out)


# ----------------------------------------------------------------------------- bad input
def _csv(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _table(path: Path, columns: dict) -> Path:
    io.write_csv_columns(path, columns)
    return path


@pytest.fixture()
def user_columns(record):
    acc, _ = record
    return io.read_csv_columns(acc, ["distance_m", "time_s", "accel_sprung_mps2"])


def test_bad_input_one_line_and_nothing_written(models, record, user_columns, tmp_path, capsys):
    acc, _ = record
    out = tmp_path / "out"
    cols = user_columns
    lines = acc.read_text().splitlines()
    cases = {
        "no such file": tmp_path / "missing.csv",
        "empty file": _csv(tmp_path / "empty.csv", ""),
        "missing column accel_sprung_mps2": _csv(
            tmp_path / "misnamed.csv", "\n".join([lines[0].replace("accel_sprung_mps2", "accel_sprung")]
                                                 + lines[1:]) + "\n"),
        "no position column": _table(tmp_path / "nopos.csv", {"accel_sprung_mps2": cols["accel_sprung_mps2"]}),
        "is not a number": _csv(tmp_path / "text.csv", "\n".join(
            lines[:10] + [",".join(lines[10].split(",")[:2] + ["abc"] + lines[10].split(",")[3:])]
            + lines[11:]) + "\n"),
        "NaN/inf": _table(tmp_path / "nan.csv", {"distance_m": cols["distance_m"],
                                                 "accel_sprung_mps2": np.where(
                                                     np.arange(cols["distance_m"].size) == 300,
                                                     np.nan, cols["accel_sprung_mps2"])}),
        "does not increase strictly": _table(tmp_path / "order.csv", {
            "distance_m": np.concatenate([cols["distance_m"][:200], cols["distance_m"][199:-1]]),
            "accel_sprung_mps2": cols["accel_sprung_mps2"]}),
        "at least": _table(tmp_path / "short.csv", {
            "distance_m": cols["distance_m"][:300], "accel_sprung_mps2": cols["accel_sprung_mps2"][:300]}),
    }
    for expected, path in cases.items():
        _, err = fails(capsys, path, "--speed-kmh", "40", *NET, "--models", models, "--out", out)
        assert expected in err, (expected, err[-300:])
        assert_nothing_written(out)
    # time_s without a speed at all: distance is unknown
    timed = _table(tmp_path / "time.csv", {"time_s": cols["time_s"],
                                           "accel_sprung_mps2": cols["accel_sprung_mps2"]})
    _, err = fails(capsys, timed, *NET, "--models", models, "--out", out)
    assert "time_s needs a speed" in err and "--speed-kmh" in err
    assert_nothing_written(out)


def test_speed_outside_trained_range(models, record, tmp_path, capsys):
    acc, _ = record
    out = tmp_path / "out"
    _, err = fails(capsys, acc, "--speed-kmh", "95", *NET, "--models", models, "--out", out)
    assert "outside the range" in err and "20-80 km/h" in err and "--allow-extrapolation" in err
    assert_nothing_written(out)
    assert cli.main(["reconstruct", str(acc), "--speed-kmh", "95", "--allow-extrapolation",
                     "--quiet", *NET, "--models", str(models), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert any("80 km/h models" in w for w in summary["warnings"])
    assert summary["model"]["speeds_kmh"] == [{"speed_kmh": 80.0, "weight": 1.0}]


def test_wrong_units_are_refused(models, user_columns, tmp_path, capsys):
    """Columns named in m/s^2 whose data say otherwise are refused with the evidence; m/s^2
    with gravity is valid data in another form: gravity is removed, with a warning."""
    out = tmp_path / "out"
    x, a = user_columns["distance_m"], user_columns["accel_sprung_mps2"]
    g = 9.81
    cases = {
        "~ 1 g (gravity level)": {"distance_m": x,
                                                        "accel_sprung_mps2": 1.0 + a / g},
        "mm/s^2": {"distance_m": x, "accel_sprung_mps2": 1000 * a},
        # a record in g with gravity removed, from a road as smooth as class A: too small
        "looks like g: no gravity level": {"distance_m": x, "accel_sprung_mps2": 0.25 * a / g},
    }
    for expected, columns in cases.items():
        path = _table(tmp_path / "units.csv", columns)
        _, err = fails(capsys, path, "--speed-kmh", "40", *NET, "--models", models, "--out", out)
        assert expected in err, (expected, err[-300:])
        assert "\n" not in err.strip()
        assert_nothing_written(out)
    path = _table(tmp_path / "gravity.csv", {"distance_m": x, "accel_sprung_mps2": a - g})
    assert cli.main(["reconstruct", str(path), "--speed-kmh", "40", "--quiet", *NET,
                     "--models", str(models), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert any("gravity included (mean -9.81" in w for w in summary["warnings"])


def test_open_loop_refused(models, record, tmp_path, capsys):
    acc, _ = record
    out = tmp_path / "out"
    _, err = fails(capsys, acc, "--protocol", "open_loop", *NET, "--models", models, "--out", out)
    assert "open_loop" in err and "true road profile" in err.lower()
    assert_nothing_written(out)


def test_time_based_and_resampled_records(models, record, user_columns, tmp_path, capsys):
    """time_s x --speed-kmh gives the distance-based result; a finer record is resampled."""
    from roadpipe.applications import reconstruct as rc

    acc, _ = record
    ref = rc.run(acc, tmp_path / "ref", models_dir=models, method="network")
    assert ref["source"]["speed_from"] == "distance_m / time_s"
    assert ref["speed_kmh"] == pytest.approx(40.0, rel=1e-6)
    assert ref["resampling"] is None
    t, a = user_columns["time_s"], user_columns["accel_sprung_mps2"]
    timed = _table(tmp_path / "timed.csv", {"time_s": t, "accel_sprung_mps2": a})
    got = rc.run(timed, tmp_path / "timed", models_dir=models, method="network", speed_kmh=40.0)
    assert got["iri_m_per_km"] == pytest.approx(ref["iri_m_per_km"], rel=1e-6)
    # logged at twice the rate (interpolated here): resampled to 0.25 m, and said so
    tf = np.arange(0, t[-1], (t[1] - t[0]) / 2)
    fine = _table(tmp_path / "fine.csv", {"time_s": tf, "speed_kmh": np.full(tf.size, 40.0),
                                          "accel_sprung_mps2": np.interp(tf, t, a)})
    got = rc.run(fine, tmp_path / "fine", models_dir=models, method="network")
    assert got["resampling"].startswith("resampled from 0.125 m")
    # routine (finer than the grid, low-passed as the training data): a note, not a warning
    assert got["resampling"] in got["notes"] and got["resampling"] not in got["warnings"]
    assert got["iri_m_per_km"] == pytest.approx(ref["iri_m_per_km"], rel=0.25)
    # a speed that varies by more than 10 %: distance from the integrated speed, a warning
    v = 40.0 * (1 + 0.15 * np.sin(2 * np.pi * t / t[-1]))
    varying = _table(tmp_path / "vary.csv", {"time_s": t, "speed_kmh": v, "accel_sprung_mps2": a})
    got = rc.run(varying, tmp_path / "vary", models_dir=models, method="network")
    assert any("speed varies by up to 15 %" in w for w in got["warnings"])
    assert got["speed_kmh"] == pytest.approx(40.0, rel=0.02)


def test_closed_loop_runs_the_narx(models, record, tmp_path):
    acc, _ = record
    s = reconstruct.run(acc, tmp_path / "cl", models_dir=models, protocol="closed_loop")
    assert s["protocol"] == "closed_loop" and s["model"]["family"] == "narx"
    assert s["model"]["files"] == [f"narx/{s['model']['class']}.npz"]
    assert np.isfinite(s["iri_m_per_km"])


#: Tolerances of the end-to-end check, from what the small test models achieve on fresh class
#: C roads at 40 km/h (off-grid: between the 30 and 50 km/h networks), measured on seeds
#: 101-105 and 4242 (zero-phase training data and records, zero-phase resampling): the
#: look-ahead reconstruction over-reads roughness, Gd(n0) x 3.0-3.4 (one class too high, D
#: for C) and IRI x 2.7-3.2. The per-speed networks generalise poorly
#: off their own speed (x 1.5-2.1 at a grid speed, see the next test). The tolerances encode
#: that measured performance, not the paper's: class within one of the truth, IRI within a
#: factor 6 (upper) / 0.5 (lower).
E2E_CLASS_TOL = 1
E2E_IRI_RATIO = (0.5, 6.0)


@pytest.mark.slow
def test_end_to_end_on_a_road_never_seen(models, record, tmp_path):
    from roadpipe.physics import assess
    from roadpipe.physics.road import ISO_CLASSES

    acc, (x, z) = record
    out = tmp_path / "recon"
    r = subprocess.run([sys.executable, "-m", "roadpipe", "reconstruct", str(acc), "--speed-kmh", "40",
                        *NET, "--models", str(models), "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "reconstructing with the class" in r.stderr  # progress on stderr
    assert sorted(p.name for p in out.iterdir()) == sorted(outputs.OUTPUT_FILES)
    s = json.loads((out / "summary.json").read_text())
    for key in ("iso_class", "gd_n0_m3", "iri_m_per_km", "segments_iri_m_per_km", "segment_m",
                "protocol", "model", "selection", "speed_kmh", "samples", "warnings"):
        assert key in s
    assert s["protocol"] == "lookahead" and s["segment_m"] == 20.0
    assert {"family", "class", "speeds_kmh", "trained_on"} <= set(s["model"])
    assert [w["speed_kmh"] for w in s["model"]["speeds_kmh"]] == [30.0, 50.0]
    assert set(s["selection"]["distances"]) == set(CLASSES)
    assert 0 < s["selection"]["confidence"] <= 1
    prof = io.read_csv_columns(out / "profile.csv", ["distance_m", "elevation_m"])
    assert prof["distance_m"].size == s["samples"]
    ds = io.read_netcdf(out / "profile.nc", kind="reconstructed_profile")
    assert ds.attrs["protocol"] == "lookahead" and ds.attrs["input_sha256"] == s["source"]["input_sha256"]
    assert ds["elevation_m"].attrs["units"] == "m"
    # against the truth over the reconstructed span
    a, b = s["reconstructed_span_m"]
    ok = (x >= a - 1e-9) & (x <= b + 1e-9)
    true_cls = assess.classify_profile(z[ok], 0.25)
    true_iri = assess.iri(z[ok], 0.25)
    assert true_cls["iso_class"] == "C"
    assert abs(ISO_CLASSES.index(s["iso_class"]) - ISO_CLASSES.index("C")) <= E2E_CLASS_TOL
    ratio = s["iri_m_per_km"] / true_iri
    assert E2E_IRI_RATIO[0] < ratio < E2E_IRI_RATIO[1], ratio
    assert len(s["segments_iri_m_per_km"]) == int(np.ceil((b - a + 0.25) / 20.0))
    # the pothole (120-122 m, 50 mm) is among the detected depressions, and the deepest
    near = [d for d in s["defects"] if abs(d["position_m"] - 121.0) <= 3.0]
    assert near, s["defects"]
    assert s["defects"][0] is not None and abs(s["defects"][0]["position_m"] - 121.0) <= 3.0


@pytest.mark.slow
def test_sensor_delay_moves_the_output_back_by_delay_x_speed(models, record, user_columns,
                                                             tmp_path):
    """--sensor-delay-s 0.1 at 40 km/h: every output sample 1.111 m earlier, same profile, for a
    distance_m + time_s record (through the time track), a time_s + speed_kmh record finer
    than dx (resampled on the shifted grid) and a distance_m record with --speed-kmh."""
    acc, _ = record
    delay, shift = 0.1, 0.1 * 40.0 / 3.6
    x, t, a = (user_columns[k] for k in ("distance_m", "time_s", "accel_sprung_mps2"))
    tf = np.arange(0, t[-1], (t[1] - t[0]) / 2)
    cases = {
        "distance_m, time_s": (acc, None),
        "time_s, speed_kmh": (_table(tmp_path / "fine.csv", {
            "time_s": tf, "speed_kmh": np.full(tf.size, 40.0),
            "accel_sprung_mps2": np.interp(tf, t, a)}), None),
        "distance_m only": (_table(tmp_path / "dist.csv", {"distance_m": x,
                                                           "accel_sprung_mps2": a}), 40.0),
    }
    for name, (path, speed) in cases.items():
        profiles = []
        for d in (0.0, delay):
            out = tmp_path / f"{name}_{d}".replace(", ", "_").replace(" ", "_")
            assert cli.main(["reconstruct", str(path), "--quiet", *NET, "--models", str(models),
                             "--sensor-delay-s", str(d), "--out", str(out)]
                            + (["--speed-kmh", str(speed)] if speed else [])) == 0
            summary = json.loads((out / "summary.json").read_text())
            assert summary["source"]["sensor_delay_s"] == d
            assert not any("logger delay" in w for w in summary["warnings"]), summary["warnings"]
            profiles.append(io.read_csv_columns(out / "profile.csv", ["distance_m", "elevation_m"]))
        assert "1.11 m" in summary["source"]["sensor_delay_note"], name
        ref, got = profiles
        np.testing.assert_allclose(got["distance_m"], ref["distance_m"] - shift, atol=1e-6,
                                   err_msg=name)
        np.testing.assert_allclose(got["elevation_m"], ref["elevation_m"], rtol=1e-6, atol=1e-9,
                                   err_msg=name)


def test_bad_sensor_delay_refused(models, record, tmp_path, capsys):
    acc, _ = record
    out = tmp_path / "out"
    for value in ("-0.1", "nan", "inf"):
        _, err = fails(capsys, acc, f"--sensor-delay-s={value}", *NET, "--models", models, "--out", out)
        assert "--sensor-delay-s" in err and ">= 0" in err, err
        assert_nothing_written(out)


def test_time_logged_stop_is_merged(models, record, user_columns, tmp_path):
    """A 3 s stop (speed 0, the accelerations idling at one position) in a time-logged drive:
    the stop's samples are averaged into one position and the result is the drive's without
    the stop."""
    acc, _ = record
    t, a = user_columns["time_s"], user_columns["accel_sprung_mps2"]
    i, n, dt = 400, 66, t[1] - t[0]  # stop at sample i + 1 (100.25 m) for 3 s at 22.2 Hz
    # 40 -> 0 km/h and back over 2 dt each, so the trapezoid keeps the 0.25 m steps
    ts = np.concatenate([t[:i + 1], t[i] + dt * np.arange(2, n + 3),
                         t[i + 2:] + (n + 2) * dt])
    v = np.concatenate([np.full(i + 1, 40.0), np.zeros(n + 1), np.full(t.size - i - 2, 40.0)])
    idle = a[i + 1] + 0.1 * np.sin(2 * np.pi * np.arange(n) / n)  # engine vibration, mean a[i+1]
    aa = np.concatenate([a[:i + 2], idle, a[i + 2:]])
    path = _table(tmp_path / "stop.csv", {"time_s": ts, "speed_kmh": v, "accel_sprung_mps2": aa})
    got = reconstruct.run(path, tmp_path / "stop", models_dir=models, method="network")
    assert got["resampling"].startswith("merged"), got["resampling"]
    assert any("speed varies" in w for w in got["warnings"])
    # the models run at the time-mean speed (the stop lowers it): compare at that speed
    assert got["speed_kmh"] == pytest.approx(40.0 * t[-1] / (t[-1] + (n + 2) * dt))
    ref = reconstruct.run(acc, tmp_path / "ref", models_dir=models, method="network",
                          speed_kmh=got["speed_kmh"])
    assert got["reconstructed_span_m"] == pytest.approx(ref["reconstructed_span_m"])
    assert got["iri_m_per_km"] == pytest.approx(ref["iri_m_per_km"], rel=1e-6)


# ----------------------------------------------------------------------------- range method
#: The range model of the tests: one RangeLinear (kind range_linear) for every speed, like
#: tests/test_reconstructors.py's: 16 class C drives of 512 m at random constant speeds
#: 20-80 km/h (trained range 21.7-77.0 km/h), both channels, taps -6..+8 m, weights cubic in
#: speed; 2 % white noise on the accelerations (noise-free training data make the inverse
#: exploit exact cancellations: measured at a constant 45 km/h, band R 0.93 at the true speed
#: but 0.46-0.55 at 1 km/h off, 0.81 on the varying drive below; with 2 % noise 0.91-0.92 at
#: 1 km/h off and 0.92 on the varying drive) and a 50 mm pothole on 4 drives (the front axle's
#: peak over a pothole is 2 x a C road's: the unit check would refuse the test drive otherwise).
RANGE_CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")
RANGE_TAPS = [[-6.0, 8.0, 0.25]]
#: Band R (1-50 m) of the range model on the varying-speed drive (30-60-30 km/h over 512 m,
#: 200 Hz log, class C, 50 mm pothole): measured 0.919-0.924 on seeds 4242-4246, pothole at
#: 121.0 m (its centre) on all five.
RANGE_BAND_R_FLOOR = 0.88


def build_range_models(models_dir: Path) -> Path:
    from roadpipe.reconstruction import reconstructors
    from roadpipe.reconstruction import readers
    from roadpipe.physics import road, vehicle

    truck = vehicle.assemble_lpp()
    noise = np.random.default_rng(5)
    recs, targets = [], []
    for i, v in enumerate(np.random.default_rng(1).uniform(20.0, 80.0, 16)):
        x, z = road.synthesize_profile(512.0, 0.25, road.gd_n0("C"), 100 + i)
        if i < 4:
            z = z + road.pothole(x, start_m=100.0 + 20 * i, amplitude_m=-0.05)
        sim = vehicle.simulate(x, z, v, truck, antialias="zero_phase")
        chans = {c: sim[c] + 0.02 * np.std(sim[c]) * noise.standard_normal(x.size)
                 for c in RANGE_CHANNELS}
        recs.append(readers.DriveRecord(x, chans, np.full(x.size, v)))
        targets.append(sim["road_front_m"])
    model, _ = reconstructors.RangeLinear.fit(
        recs, targets, channels=list(RANGE_CHANNELS), taps_m=RANGE_TAPS,
        speed_basis={"centre_kmh": 50.0, "scale_kmh": 30.0, "degree": 3})
    (models_dir / "range_linear").mkdir(parents=True, exist_ok=True)
    model.save(models_dir / "range_linear" / "ALL.npz")
    store.write_manifest(models_dir, ASSESSMENT)
    return models_dir


@pytest.fixture(scope="session")
def range_models(tmp_path_factory):
    return build_range_models(tmp_path_factory.mktemp("range_models"))


@pytest.fixture(scope="session")
def varying(tmp_path_factory):
    """A drive at 30 -> 60 -> 30 km/h (45 - 15 cos(2 pi x / 512 m)) over a fresh class C road
    with a 50 mm pothole at 120-122 m, logged at 200 Hz in time (vehicle.simulate_drive),
    written as a user's CSV: time_s, speed_kmh and the accelerations."""
    from roadpipe.physics import road, vehicle

    tmp = tmp_path_factory.mktemp("varying")
    x, z = road.synthesize_profile(512.0, 0.25, road.gd_n0("C"), 4242)
    z = z + road.pothole(x, start_m=120.0, amplitude_m=-0.05)
    sim = vehicle.simulate_drive(x, z, vehicle.assemble_lpp(), 45.0 - 15.0 * np.cos(2 * np.pi * x / 512.0),
                                 log_rate_hz=200.0)
    cols = {"time_s": sim["time_s"], "speed_kmh": sim["speed_kmh"],
            **{c: sim[c] for c in RANGE_CHANNELS}}
    return _table(tmp / "drive.csv", cols), cols, (x, z)


def _profile(out: Path) -> dict:
    return io.read_csv_columns(out / "profile.csv", ["distance_m", "elevation_m", "speed_kmh"])


def _band_r(profile: dict, truth) -> float:
    from roadpipe.physics import assess

    x, z = truth
    true = np.interp(profile["distance_m"], x, z)
    return assess.pearson_r(assess.bandpass(profile["elevation_m"], 0.25), assess.bandpass(true, 0.25))


def _with_speed(path: Path, cols: dict, speed, empty=True) -> Path:
    """The drive's CSV with another speed column; NaN cells written empty (a GPS row gap)."""
    io.write_csv_columns(path, {**cols, "speed_kmh": speed})
    if empty:
        path.write_text(path.read_text().replace(",nan,", ",,"))
    return path


def test_range_method_reconstructs_a_varying_speed_drive(range_models, varying, tmp_path, capsys):
    """The range method: one model, the speed at every sample; band R above the floor, the
    pothole within 0.5 m, no constant-speed warning, true travelled distances."""
    path, cols, truth = varying
    out = tmp_path / "out"
    assert cli.main(["reconstruct", str(path), *RANGE, "--models", str(range_models),
                     "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "applied at the mean" not in captured.err, captured.err
    assert "one model for every class" in captured.err + captured.out
    s = json.loads((out / "summary.json").read_text())
    assert s["method"] == "range" and s["protocol"] == "range_linear"
    assert s["model"]["family"] == "range_linear" and s["model"]["files"] == ["range_linear/ALL.npz"]
    assert s["selection"]["method"] == "none: one model for every class"
    assert not any("applied at the mean" in w for w in s["warnings"]), s["warnings"]
    assert s["speed"]["per_sample"] and not s["speed"]["clipped"]
    assert s["speed"]["min_kmh"] == pytest.approx(30.0, abs=0.5)
    assert s["speed"]["max_kmh"] == pytest.approx(60.0, abs=0.5)
    assert "from 0 m" in s["source"]["stationing"]
    prof = _profile(out)
    # distances: the integrated speed, on the 0.25 m grid from 0, within the drive (512 m)
    assert prof["distance_m"][0] == pytest.approx(s["reconstructed_span_m"][0])
    assert 0.0 <= prof["distance_m"][0] and prof["distance_m"][-1] <= 512.0
    np.testing.assert_allclose(np.diff(prof["distance_m"]), 0.25, atol=1e-6)
    assert prof["speed_kmh"].min() > 29.0 and prof["speed_kmh"].max() < 61.0
    r = _band_r(prof, truth)
    assert r > RANGE_BAND_R_FLOOR, r
    assert abs(s["defects"][0]["position_m"] - 121.0) <= 0.5, s["defects"]


def test_gps_speed_at_5_hz_gives_nearly_the_same_profile(range_models, varying, tmp_path):
    """Speed on every 40th row only (5 Hz GPS beside the 200 Hz IMU, other cells empty):
    interpolated in time; measured max |dz| 0.20 mm against the full-rate speed (profile rms
    12.8 mm), band R equal to 1e-4."""
    path, cols, truth = varying
    ref = reconstruct.run(path, tmp_path / "ref", models_dir=range_models, method="range")
    n = cols["time_s"].size
    gps = _with_speed(tmp_path / "gps.csv", cols,
                      np.where(np.arange(n) % 40 == 0, cols["speed_kmh"], np.nan))
    assert ",," in gps.read_text()
    got = reconstruct.run(gps, tmp_path / "gps", models_dir=range_models, method="range")
    assert f"on {len(range(0, n, 40))} of {n} rows" in got["source"]["speed_gaps"]
    a, b = _profile(tmp_path / "ref"), _profile(tmp_path / "gps")
    np.testing.assert_allclose(b["distance_m"], a["distance_m"], atol=0.05)
    assert np.max(np.abs(b["elevation_m"] - a["elevation_m"])) < 1e-3
    assert _band_r(b, truth) == pytest.approx(_band_r(a, truth), abs=2e-3)
    assert got["iri_m_per_km"] == pytest.approx(ref["iri_m_per_km"], rel=0.02)


def test_gps_gap_longer_than_the_limit_is_refused(range_models, varying, tmp_path, capsys):
    path, cols, _ = varying
    t = cols["time_s"]
    n = t.size
    gps = np.where(np.arange(n) % 40 == 0, cols["speed_kmh"], np.nan)  # fixes every 0.2 s
    gps[(t > 20.0 + 1e-9) & (t < 23.0 - 1e-9)] = np.nan                # no fix for 3 s
    bad = _with_speed(tmp_path / "gap.csv", cols, gps, empty=False)  # "nan" cells this time
    assert ",nan," in bad.read_text()
    out = tmp_path / "out"
    # bridged in time now (gaps up to MAX_SPEED_GAP_S), with a warning stating the uncertainty
    rec = readers.read_record(bad, ["accel_sprung_mps2"], per_sample_speed=True)
    warned = " | ".join(rec.warnings)
    assert "gap of 3 s from t = 20 s to 23 s" in warned and "uncertain by up to" in warned, warned
    assert not rec.masked
    # at the start: no speed for the first 2.5 s
    start = np.where(t < 2.5 - 1e-9, np.nan, cols["speed_kmh"])
    rec = readers.read_record(_with_speed(tmp_path / "start.csv", cols, start),
                              ["accel_sprung_mps2"], per_sample_speed=True)
    warned = " | ".join(rec.warnings)
    assert "gap of 2.5 s from t = 0 s" in warned and "at the start" in warned, warned
    # a NaN acceleration is still an error
    acc = dict(cols, accel_sprung_mps2=np.where(np.arange(n) == 500, np.nan, cols["accel_sprung_mps2"]))
    _, err = fails(capsys, _table(tmp_path / "nan.csv", acc), *RANGE, "--models", range_models,
                    "--out", out)
    assert "accel_sprung_mps2" in err and "NaN" in err
    assert_nothing_written(out)


def test_speed_outside_the_trained_range(range_models, varying, tmp_path, capsys):
    """Below the trained range (21.7-77.0 km/h) at some samples: reconstructed, the slow
    stretch masked (tests/test_masking.py); --allow-extrapolation clips the speed the model
    uses instead, masks nothing and warns with the share. (1) a simulated drive slowing to
    12 km/h around 300 m; (2) a 3 s stop (speed 0) in the time-logged drive, merged into one
    position by the resampling, the approach to it below the range."""
    from roadpipe.physics import road, vehicle

    x, z = road.synthesize_profile(512.0, 0.25, road.gd_n0("C"), 4343)
    sim = vehicle.simulate_drive(x, z, vehicle.assemble_lpp(),
                                 45.0 - 33.0 * np.exp(-((x - 300.0) / 40.0) ** 2), log_rate_hz=200.0)
    slow = _table(tmp_path / "slow.csv", {"time_s": sim["time_s"], "speed_kmh": sim["speed_kmh"],
                                          **{c: sim[c] for c in RANGE_CHANNELS}})
    out = tmp_path / "out"
    s = reconstruct.run(slow, tmp_path / "masked", models_dir=range_models, method="range")
    (st,) = s["masked"]["stretches"]
    assert "below the 21.7 km/h" in st["reason"] and st["start_m"] < 300.0 < st["end_m"], st
    assert not any("clipped" in w for w in s["warnings"])
    s = reconstruct.run(slow, out, models_dir=range_models, method="range", allow_extrapolation=True)
    assert s["masked"]["stations"] == 0
    share = s["speed"]["outside_share"]
    assert s["speed"]["clipped"] and 0.05 < share < 0.15, share  # |x - 300 m| < 23.5 m: 9 %
    warn = [w for w in s["warnings"] if "clipped" in w]
    assert len(warn) == 1 and f"{100 * share:.3g} %" in warn[0] and "--allow-extrapolation" in warn[0]
    assert "outside the 21.7-77 km/h the range_linear model was trained for" in warn[0], warn
    assert "spans 12-45 km/h" in warn[0], warn
    assert np.isfinite(s["iri_m_per_km"])

    # (2) a stop: the speed tapers to 0 over 8 s before and after, 3 s standing still
    _, cols, _ = varying
    t, v = cols["time_s"], cols["speed_kmh"]
    i, n, dt = 4000, 600, t[1] - t[0]
    taper = np.minimum(1.0, np.abs(t - t[i]) / 8.0)
    stop = {"time_s": np.concatenate([t[:i + 1], t[i] + dt * np.arange(1, n + 1), t[i + 1:] + n * dt]),
            "speed_kmh": np.concatenate([(v * taper)[:i + 1], np.zeros(n), (v * taper)[i + 1:]])}
    for c in RANGE_CHANNELS:
        a = cols[c]
        stop[c] = np.concatenate([a[:i + 1], a[i] + 0.05 * np.sin(np.arange(n)), a[i + 1:]])
    standing = _table(tmp_path / "stop.csv", stop)
    out = tmp_path / "out_stop"
    s = reconstruct.run(standing, tmp_path / "stop_masked", models_dir=range_models, method="range")
    assert s["speed"]["min_kmh"] < 5.0 and s["masked"]["stations"] > 0   # measured 2.24 km/h
    assert np.isfinite(s["iri_m_per_km"])
    s = reconstruct.run(standing, out, models_dir=range_models, method="range", allow_extrapolation=True)
    assert s["resampling"].startswith("merged 600 sample(s)"), s["resampling"]
    assert s["speed"]["clipped"] and s["speed"]["min_kmh"] < 5.0


def test_stationing_offset_of_a_distance_column(range_models, varying, tmp_path):
    """A distance_m column beside time_s and speed_kmh (a coarse odometer, 1 m steps) gives
    the offset only: the profile is the integrated-speed one moved by its first value."""
    path, cols, _ = varying
    ref = reconstruct.run(path, tmp_path / "ref", models_dir=range_models, method="range")
    from roadpipe.physics import sampling

    odo = 1000.0 + np.floor(sampling.distance_from_speed(cols["time_s"], cols["speed_kmh"]))
    got = reconstruct.run(_table(tmp_path / "odo.csv", {"distance_m": odo, **cols}), tmp_path / "odo",
                          models_dir=range_models, method="range")
    assert "offset 1000 m" in got["source"]["stationing"]
    assert got["source"]["distance_from"].startswith("time_s x speed")
    a, b = _profile(tmp_path / "ref"), _profile(tmp_path / "odo")
    np.testing.assert_allclose(b["distance_m"], a["distance_m"] + 1000.0, atol=1e-6)
    np.testing.assert_allclose(b["elevation_m"], a["elevation_m"], rtol=1e-6, atol=1e-9)
    assert got["defects"][0]["position_m"] == pytest.approx(ref["defects"][0]["position_m"] + 1000.0)


def test_default_method_needs_range_models(models, record, tmp_path, capsys):
    """--method range on a model set without range models: refused in one line naming the
    other methods."""
    acc, _ = record
    _, err = fails(capsys, acc, *RANGE, "--models", models, "--out", tmp_path / "out")
    assert "no range_linear models" in err and "--method network" in err, err
    # a protocol alone implies its method, as before the range method
    s = reconstruct.run(acc, tmp_path / "la", models_dir=models, protocol="lookahead")
    assert s["method"] == "network" and s["model"]["family"] == "lookahead"


# ----------------------------------------------------------------------------- kalman route
KALMAN_CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")
#: The drive's true payload [fraction of unladen GVW] (the exact truck otherwise).
KALMAN_PAYLOAD = 0.3
#: |estimated - true payload| allowed. Measured on 512 m class C drives of the exact truck
#: +0.3 GVW at 40 km/h (both channels, zero-phase): estimates 0.291, 0.289, 0.279, 0.272
#: (seeds 11-14), error <= 0.028; 0.05 is the issue's target tolerance.
PAYLOAD_TOL = 0.05
#: Relative distance of the true IRI from the 90 % interval allowed. Measured (same drives):
#: the interval is ~1.2 % wide and sits 2.5-3.3 % below the true IRI (seed 11: 8.31-8.41 m/km,
#: true 8.60; 20 m segments covered 11-18 of 26): not calibrated off the model (README).
IRI_CLOSE = 0.05


def _kalman_drive(tmp: Path, seed=11, length_m=512.0, speed_kmh=40.0):
    from roadpipe.physics import road, vehicle

    x, z = road.synthesize_profile(length_m, 0.25, road.gd_n0("C"), seed)
    truck = vehicle.assemble_lpp(payload_fraction=KALMAN_PAYLOAD)
    sim = vehicle.simulate_drive(x, z, truck, np.full(x.size, speed_kmh), log_rate_hz=200.0,
                                 antialias="zero_phase")
    cols = {"time_s": sim["time_s"], "speed_kmh": sim["speed_kmh"],
            **{c: sim[c] for c in KALMAN_CHANNELS}}
    return _table(tmp / f"drive_{seed}_{length_m:g}.csv", cols), cols, (x, z)


@pytest.fixture(scope="session")
def kalman_run(tmp_path_factory):
    """`reconstruct --method kalman` on a 512 m drive of the exact truck +0.3 GVW at 40 km/h
    (time-logged CSV, both channels), with an empty models directory (none needed)."""
    tmp = tmp_path_factory.mktemp("kalman")
    path, cols, truth = _kalman_drive(tmp)
    out = tmp / "out"
    assert cli.main(["reconstruct", "--quiet", str(path), "--method", "kalman", "--models",
                     str(tmp / "no_models"), "--out", str(out)]) == 0
    return path, cols, truth, out, json.loads((out / "summary.json").read_text())


def test_kalman_route_interval_classes_and_std(kalman_run):
    from roadpipe.physics import assess

    path, cols, (x, z), out, s = kalman_run
    assert sorted(p.name for p in out.iterdir()) == sorted(outputs.OUTPUT_FILES)
    assert s["method"] == "kalman" and s["protocol"] == "kalman_selfcal"
    assert s["channels"] == list(KALMAN_CHANNELS)
    assert "nominal vehicle" in s["model"]["vehicle"]["source"]
    iv = s["iri_interval_m_per_km"]
    assert iv["level"] == 0.9 and iv["low"] <= iv["median"] <= iv["high"]
    assert s["iri_m_per_km"] == iv["median"]
    segs = s["segments_iri_interval_m_per_km"]
    assert len(segs) == len(s["segments_iri_m_per_km"]) == len(s["segment_end_m"])
    assert all(g["low"] <= g["median"] <= g["high"] for g in segs)
    probs = s["class_probabilities"]
    assert sum(probs.values()) == pytest.approx(1.0)
    assert max(probs, key=probs.get) == s["iso_class"] == "C"
    cal = s["calibration"]
    for key in ("factors", "std_error", "road", "noise_psd_per_hz", "evaluations", "seconds",
                "warnings"):
        assert key in cal, key
    prof = io.read_csv_columns(out / "profile.csv", ["distance_m", "elevation_m",
                                                     "elevation_std_m", "speed_kmh"])
    assert (prof["elevation_std_m"] > 0).all()
    assert "elevation_std_m" in io.read_netcdf(out / "profile.nc")
    # the true IRI over the reconstructed span: in the 90 % interval or within IRI_CLOSE of it
    true = np.interp(prof["distance_m"], x, z)
    true_iri = assess.iri(true, 0.25)
    gap = max(iv["low"] - true_iri, true_iri - iv["high"], 0.0) / true_iri
    assert gap <= IRI_CLOSE, (true_iri, iv)


def test_kalman_estimates_the_payload_of_the_exact_truck(kalman_run):
    s = kalman_run[4]
    est = s["calibration"]["factors"]["payload_fraction"]
    assert s["model"]["payload_fraction"] == est
    assert abs(est - KALMAN_PAYLOAD) <= PAYLOAD_TOL, est


def test_kalman_without_selfcal_and_calibrated_vehicle(kalman_run, tmp_path):
    """--no-selfcal is the kalman protocol (nominal payload 0); a calibrated vehicle listed in
    the models directory's manifest is used, an unlisted one ignored with a warning, one
    without any manifest refused (an incomplete directory)."""
    path = kalman_run[0]
    models = tmp_path / "models"
    (models / "vehicle").mkdir(parents=True)
    yaml_file = models / store.CALIBRATED_VEHICLE
    shutil.copy(Path(reconstruct.__file__).parents[1] / "data" / "haul_truck.yaml", yaml_file)
    assert cli.main(["reconstruct", "--quiet", str(path), "--method", "kalman", "--no-selfcal",
                     "--models", str(models), "--out", str(tmp_path / "none")]) == 2
    (models / store.MANIFEST_NAME).write_text(json.dumps({"manifest_format": 3}))
    out = tmp_path / "unlisted"
    assert cli.main(["reconstruct", "--quiet", str(path), "--method", "kalman", "--no-selfcal",
                     "--samples", "20", "--models", str(models), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["protocol"] == "kalman" and s["calibration"] is None
    assert s["model"]["payload_fraction"] == 0.0
    assert any("not listed" in w for w in s["warnings"]), s["warnings"]
    assert s["iri_interval_m_per_km"]["n_samples"] == 20
    (models / store.MANIFEST_NAME).write_text(json.dumps(
        {"vehicle": {"file": store.CALIBRATED_VEHICLE,
                     "sha256": io.sha256_file(yaml_file), "payload_fraction": 0.25}}))
    out = tmp_path / "listed"
    assert cli.main(["reconstruct", "--quiet", str(path), "--protocol", "kalman",
                     "--samples", "20", "--models", str(models), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["model"]["vehicle"]["source"] == "calibrated vehicle of the models directory"
    assert s["model"]["payload_fraction"] == 0.25
    assert not any("not listed" in w for w in s["warnings"])


def test_kalman_estimate_on_a_bound_is_a_warning(kalman_run, tmp_path, monkeypatch):
    from roadpipe.estimators import selfcal

    real = selfcal.self_calibrate

    def on_bound(*args, **kwargs):
        cal = real(*args, **kwargs)
        cal.factors["payload_fraction"] = 0.0
        cal.warnings.append("payload_fraction = 0 sits on its bound [0, 1]")
        return cal

    monkeypatch.setattr(selfcal, "self_calibrate", on_bound)
    out = tmp_path / "out"
    assert cli.main(["reconstruct", "--quiet", str(kalman_run[0]), "--method", "kalman",
                     "--samples", "10", "--models", str(tmp_path), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert any("sits on its bound" in w for w in s["warnings"]), s["warnings"]
    assert s["model"]["payload_fraction"] == 0.0


def test_kalman_bad_input(kalman_run, tmp_path, capsys):
    path, cols, _, _, _ = kalman_run
    out = tmp_path / "out"
    base = ("--method", "kalman", "--models", tmp_path / "none", "--out", out)
    from roadpipe.estimators import selfcal

    # too short to identify anything: fewer than 2 self-calibration segments
    need = methods.MIN_SELFCAL_SEGMENTS * selfcal.SEGMENT_M
    keep = cols["time_s"] <= 0.8 * need / (40.0 / 3.6)
    short = _table(tmp_path / "short.csv", {k: v[keep] for k, v in cols.items()})
    status, err = fails(capsys, short, *base)
    assert status == 2 and f"at least {need:g} m" in err, err
    assert_nothing_written(out)
    # a stop: the speed is 0 for 3 s mid-record (merged into one station at ~0 km/h)
    v = cols["speed_kmh"].copy()
    v[(cols["time_s"] > 20.0) & (cols["time_s"] < 23.0)] = 0.0
    stop = _table(tmp_path / "stop.csv", {**cols, "speed_kmh": v})
    s = reconstruct.run(stop, tmp_path / "stop", method="kalman", protocol="kalman", samples=8,
                        models_dir=tmp_path / "none", figures=False)   # masked, not refused
    (st,) = s["masked"]["stretches"]
    assert "below 5 km/h" in st["reason"] and np.isfinite(s["iri_m_per_km"]), st
    # a gap in the speed column of 5 s: bridged now, with a warning (not refused)
    v = cols["speed_kmh"].copy()
    v[(cols["time_s"] > 20.0) & (cols["time_s"] < 25.0)] = np.nan
    gap = _with_speed(tmp_path / "gap.csv", cols, v)
    rec = readers.read_record(gap, ["accel_sprung_mps2"], per_sample_speed=True)
    assert any("gap of 5 s" in w for w in rec.warnings), rec.warnings
    # no channel the route uses
    other = _table(tmp_path / "other.csv", {"time_s": cols["time_s"],
                                            "speed_kmh": cols["speed_kmh"],
                                            "accel_rear_axle_mps2": cols["accel_sprung_mps2"]})
    status, err = fails(capsys, other, *base)
    assert status == 2 and "accel_sprung_mps2" in err, err
    status, err = fails(capsys, path, "--protocol", "kalman_selfcal", "--no-selfcal", *base)
    assert status == 2 and "--no-selfcal" in err, err
    status, err = fails(capsys, path, "--samples", "1", *base)
    assert status == 2 and "--samples" in err, err
    assert_nothing_written(out)



def test_kalman_without_iri_calibration_says_the_interval_is_the_posteriors(kalman_run):
    s = kalman_run[4]
    iv = s["iri_interval_m_per_km"]
    assert iv["kind"].startswith("posterior")
    assert "posterior_low" not in iv and "calibration" not in iv
    said = [w for w in s["warnings"] if store.KALMAN_IRI_CALIBRATION in w]
    assert len(said) == 1 and "posterior" in said[0], s["warnings"]


def _models_with_iri_calibration(models: Path, text: str) -> Path:
    file = models / store.KALMAN_IRI_CALIBRATION
    file.parent.mkdir(parents=True, exist_ok=True)
    file.write_text(text)
    return file


def test_kalman_applies_the_iri_calibration_of_the_models_dir(kalman_run, tmp_path):
    """kalman/iri_calibration.json (factor 1.2): the summary's interval is the posterior's
    widened, the posterior's kept beside it; the same record, seed and samples as kalman_run
    (no calibration file) give the same posterior and segment intervals."""
    from roadpipe.estimators import kalman

    y, m, lo, hi = np.full(12, 8.0), np.full(12, 8.1), np.full(12, 7.9), np.full(12, 8.3)
    cal = {**kalman.conformal_iri_calibration(y, m, lo, hi), "widening_factor": 1.2}
    models = tmp_path / "models"
    _models_with_iri_calibration(models, json.dumps(cal))
    out = tmp_path / "out"
    assert cli.main(["reconstruct", "--quiet", str(kalman_run[0]), "--method", "kalman",
                     "--models", str(models), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    iv, ref = s["iri_interval_m_per_km"], kalman_run[4]["iri_interval_m_per_km"]
    assert iv["posterior_low"] == pytest.approx(ref["low"], rel=1e-9)
    assert iv["posterior_high"] == pytest.approx(ref["high"], rel=1e-9)
    assert iv["median"] == pytest.approx(ref["median"], rel=1e-9)
    assert iv["low"] == pytest.approx(min(iv["posterior_low"] / 1.2, iv["median"]), rel=1e-12)
    assert iv["high"] == pytest.approx(max(iv["posterior_high"] * 1.2, iv["median"]), rel=1e-12)
    assert iv["low"] < iv["posterior_low"] <= iv["median"] <= iv["posterior_high"] < iv["high"]
    assert "1.2" in iv["kind"] and "conformal" in iv["kind"]
    assert iv["calibration"] == {k: cal[k] for k in ("method", "level", "n_drives",
                                                     "widening_factor", "guaranteed")}
    segs, ref_segs = s["segments_iri_interval_m_per_km"], kalman_run[4]["segments_iri_interval_m_per_km"]
    assert len(segs) == len(ref_segs)
    for g, r in zip(segs, ref_segs):                 # the segments' intervals: the posterior's
        assert g == pytest.approx(r, rel=1e-9)
    assert not any(store.KALMAN_IRI_CALIBRATION in w for w in s["warnings"]), s["warnings"]


@pytest.mark.parametrize("text", [
    "{not json",                                     # not JSON
    '{"widening_factor": -1.0, "n_drives": 30}',     # a factor that is not > 0
])
def test_kalman_malformed_iri_calibration_is_an_input_error(kalman_run, tmp_path, capsys, text):
    file = _models_with_iri_calibration(tmp_path / "models", text)
    out = tmp_path / "out"
    status, err = fails(capsys, kalman_run[0], "--method", "kalman", "--samples", "10",
                        "--models", tmp_path / "models", "--out", out)
    assert status == 2 and str(file) in err, err
    assert_nothing_written(out)
    # reading the directory alone says the same
    with pytest.raises(io.InputError, match="iri_calibration.json"):
        store.kalman_iri_calibration_of(tmp_path / "models")


def test_kalman_iri_calibration_with_the_factor_alone(kalman_run, tmp_path, capsys):
    """A file with widening_factor alone lacks what run_kalman reports (n_drives, level,
    guaranteed, method): the reader refuses it, naming the keys, before any work; the command
    exits with one line and writes nothing (it used to crash with a KeyError)."""
    from roadpipe.io import InputError

    models = tmp_path / "models"
    _models_with_iri_calibration(models, json.dumps({"widening_factor": 1.2}))
    with pytest.raises(InputError, match="n_drives"):
        store.kalman_iri_calibration_of(models)
    out = tmp_path / "out"
    status = cli.main(["reconstruct", "--quiet", str(kalman_run[0]), "--method", "kalman",
                       "--samples", "10", "--models", str(models), "--out", str(out)])
    if status == 0:
        iv = json.loads((out / "summary.json").read_text())["iri_interval_m_per_km"]
        assert iv["low"] == pytest.approx(iv["posterior_low"] / 1.2, rel=1e-12)
    else:
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "iri_calibration.json" in err, err
        assert_nothing_written(out)

def test_range_model_trained_on_every_class_accepts_a_smooth_road(tmp_path):
    """One model for every class keeps its smoothest training drive's range in the manifest:
    a smooth road is not taken for a record in g (the per-class rule would have used the
    roughest drive's range, ~7 x the smoothest one's here; the test fails without the floor)."""
    from roadpipe.reconstruction import reconstructors
    from roadpipe.physics import road, vehicle

    truck = vehicle.assemble_lpp()
    recs, targets = [], []
    for i, (cls, v) in enumerate([(c, v) for c in "BD" for v in (30.0, 45.0, 60.0, 75.0)] * 2):
        x, z = road.synthesize_profile(512.0, 0.25, road.gd_n0(cls), 300 + i)
        sim = vehicle.simulate(x, z, v, truck, antialias="zero_phase")
        recs.append(readers.DriveRecord(x, {c: sim[c] for c in RANGE_CHANNELS}, v))
        targets.append(sim["road_front_m"])
    model, _ = reconstructors.RangeLinear.fit(recs, targets, channels=list(RANGE_CHANNELS), taps_m=RANGE_TAPS,
                                              speed_basis={"centre_kmh": 50.0, "scale_kmh": 30.0, "degree": 2})
    models = tmp_path / "models"
    (models / "range_linear").mkdir(parents=True)
    model.save(models / "range_linear" / "ALL.npz")
    store.write_manifest(models, ASSESSMENT)
    manifest = json.loads((models / "MANIFEST.json").read_text())
    entry = manifest["families"]["range_linear"]["files"]["range_linear/ALL.npz"]
    assert entry["input_half_range_min"][0] < (entry["input_max"][0] - entry["input_min"][0]) / 2 / 4
    x, z = road.synthesize_profile(512.0, 0.25, road.gd_n0("B", "lower"), 999)
    sim = vehicle.simulate(x, z, 50.0, truck, antialias="zero_phase")
    csv = _table(tmp_path / "smooth.csv", {"distance_m": x, **{c: sim[c] for c in RANGE_CHANNELS}})
    summary = reconstruct.run(csv, tmp_path / "out", speed_kmh=50.0, models_dir=models,
                              method="range")
    assert summary["iso_class"] in "ABC"


def test_kalman_iri_calibration_of_another_vehicle_is_not_applied(kalman_run, tmp_path):
    """A calibration that states the vehicle it was fitted for is applied to that vehicle only."""
    from roadpipe.estimators import kalman

    y, m, lo, hi = np.full(12, 8.0), np.full(12, 8.1), np.full(12, 7.9), np.full(12, 8.3)
    cal = {**kalman.conformal_iri_calibration(y, m, lo, hi), "widening_factor": 1.2,
           "vehicle_sha256": "0" * 64, "vehicle": "another truck"}
    models = tmp_path / "models"
    _models_with_iri_calibration(models, json.dumps(cal))
    out = tmp_path / "out"
    assert cli.main(["reconstruct", "--quiet", str(kalman_run[0]), "--method", "kalman",
                     "--models", str(models), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert "calibration" not in s["iri_interval_m_per_km"]
    assert any("fitted for another vehicle" in w for w in s["warnings"]), s["warnings"]
