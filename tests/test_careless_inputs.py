"""What a careless user gives the command and the readers: one regression test per defect found
by trying it (accelerations in g, time in milliseconds, a hole in time, reruns and killed runs
in one output folder, a truncated manifest, a byte-order mark, NaN in --json, absurd delays,
duplicate columns, misleading hints, a lock file left behind). Profiles and configs have theirs
in test_profile_inputs.py and test_config_strict.py.

Every refusal is one line on stderr naming the file and the problem, exit 2, nothing written.
The model-free route (``--method kalman --no-selfcal``) keeps these tests free of trained models.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from roadpipe import io
from roadpipe.applications import cli
from roadpipe.reconstruction import logger

KALMAN = ("--method", "kalman", "--no-selfcal", "--no-figures", "--quiet")
G = 9.80665


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """A 320 m class C drive at 40 km/h as ``roadpipe simulate`` writes it, and the columns a
    time-logged user file has (time_s, speed_kmh, the two accelerations)."""
    tmp = tmp_path_factory.mktemp("drive")
    assert cli.main(["road", "--iso-class", "C", "--length-m", "320", "--seed", "5",
                     "--out", str(tmp / "road.csv")]) == 0
    assert cli.main(["simulate", str(tmp / "road.csv"), "--speed-kmh", "40",
                     "--out", str(tmp / "sim.csv")]) == 0
    c = io.read_csv_columns(tmp / "sim.csv", ["time_s", "accel_sprung_mps2",
                                               "accel_front_axle_mps2"])
    c["speed_kmh"] = np.full(c["time_s"].size, 40.0)
    return c


def write(path: Path, columns: dict, prefix: bytes = b"") -> Path:
    io.write_csv_columns(path, columns, fmt="%.12g")
    if prefix:
        path.write_bytes(prefix + path.read_bytes())
    return path


def run(capsys, *args) -> tuple[int, str]:
    status = cli.main([*map(str, args)])
    return status, capsys.readouterr().err.strip()


def refused(capsys, path, out, *extra, names=None) -> str:
    status, err = run(capsys, "reconstruct", path, *KALMAN, "--out", out, *extra)
    assert status == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert str(names or path) in err, err
    assert not out.exists() or not any(out.iterdir()), list(out.iterdir())
    return err


def iri(out: Path) -> float:
    return json.loads((out / "summary.json").read_text(), parse_constant=_no_constant)[
        "iri_m_per_km"]


def _no_constant(token):
    raise ValueError(f"non-strict JSON token {token}")


@pytest.fixture(scope="module")
def reference(drive, tmp_path_factory):
    """The drive in roadpipe's units through the command: its IRI."""
    tmp = tmp_path_factory.mktemp("reference")
    path = write(tmp / "drive.csv", drive)
    assert cli.main(["reconstruct", str(path), *KALMAN, "--out", str(tmp / "out")]) == 0
    return iri(tmp / "out")


def test_accelerations_in_g_are_refused_with_the_evidence(drive, reference, tmp_path, capsys):
    """In g with gravity removed: the survey's logger reader caught it, the command took it
    (IRI 10 x too small). Now both say why, and --accel-units g gives the m/s^2 result."""
    in_g = {**drive, "accel_sprung_mps2": drive["accel_sprung_mps2"] / G,
            "accel_front_axle_mps2": drive["accel_front_axle_mps2"] / G}
    path = write(tmp_path / "in_g.csv", in_g)
    err = refused(capsys, path, tmp_path / "out")
    assert "named in m/s^2 but looks like g" in err and "--accel-units g" in err
    with pytest.raises(io.InputError, match="looks like g"):
        logger.read_logger(path)
    assert run(capsys, "reconstruct", path, *KALMAN, "--accel-units", "g",
               "--out", tmp_path / "g")[0] == 0
    assert iri(tmp_path / "g") == pytest.approx(reference, rel=1e-6)


def test_time_in_milliseconds_is_refused_or_converted(drive, reference, tmp_path, capsys):
    """time_s in ms: accepted before as a 1000 x slower drive (IRI 0.00, 124 MB written)."""
    path = write(tmp_path / "ms.csv", {**drive, "time_s": 1000 * drive["time_s"]})
    err = refused(capsys, path, tmp_path / "out")
    assert "in ms?" in err and "--time-units ms" in err
    assert run(capsys, "reconstruct", path, *KALMAN, "--time-units", "ms",
               "--out", tmp_path / "ms")[0] == 0
    assert iri(tmp_path / "ms") == pytest.approx(reference, rel=1e-6)


def test_a_hole_in_time_is_named_as_a_hole(drive, tmp_path, capsys):
    """30 s without samples was blamed on units ("mm/s^2?"), or with --allow-extrapolation
    reconstructed over ~417 m never sampled."""
    t = drive["time_s"].copy()
    t[t.size // 2:] += 30.0
    path = write(tmp_path / "hole.csv", {**drive, "time_s": t})
    err = refused(capsys, path, tmp_path / "out")
    assert "jumps by 30" in err and "samples are missing" in err and "mm/s" not in err
    refused(capsys, path, tmp_path / "out", "--allow-extrapolation")


def test_a_rerun_replaces_the_whole_output_set(drive, tmp_path, capsys):
    """A rerun without --profile-format erd kept the first run's profile.erd; the hidden
    temporaries a killed run leaves are removed by the next run; a failed run keeps an
    earlier run's files as they were."""
    path = write(tmp_path / "drive.csv", drive)
    out = tmp_path / "out"
    assert run(capsys, "reconstruct", path, *KALMAN, "--profile-format", "erd",
               "--out", out)[0] == 0
    assert (out / "profile.erd").is_file()
    for leftover in (".profile.png.k3j2", "..profile.nc.abc.nc.x1.part",
                     f"{io.TEMP_PREFIX}summary.json.q9.part"):
        (out / leftover).write_text("half")
    assert run(capsys, "reconstruct", path, *KALMAN, "--out", out)[0] == 0
    assert sorted(p.name for p in out.iterdir()) == ["profile.csv", "profile.nc", "summary.json"]
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    bad = write(tmp_path / "bad.csv", {**drive, "time_s": 1000 * drive["time_s"]})
    assert run(capsys, "reconstruct", bad, *KALMAN, "--out", out)[0] == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_truncated_manifest_is_refused(drive, tmp_path, capsys):
    """--method kalman --models DIR with a truncated MANIFEST.json ran on the packaged truck
    (exit 0) and called the calibrated vehicle "not listed"."""
    models = tmp_path / "models"
    (models / "vehicle").mkdir(parents=True)
    (models / "vehicle" / "calibrated.yaml").write_text("name: x\n")
    (models / "MANIFEST.json").write_text('{"manifest_format": 3, "vehic')
    path = write(tmp_path / "drive.csv", drive)
    err = refused(capsys, path, tmp_path / "out", "--models", models,
                  names=models / "MANIFEST.json")
    assert "MANIFEST.json: corrupt" in err


def test_a_byte_order_mark_is_not_a_column_name(drive, reference, tmp_path, capsys):
    """A UTF-8 BOM was refused as "need time_s ... found time_s" by the command and the survey."""
    path = write(tmp_path / "bom.csv", drive, prefix=b"\xef\xbb\xbf")
    assert run(capsys, "reconstruct", path, *KALMAN, "--out", tmp_path / "out")[0] == 0
    assert iri(tmp_path / "out") == pytest.approx(reference, rel=1e-9)
    rec = logger.read_logger(path)
    assert "time_s" in rec.source["mapping"]


def test_json_output_is_strict(tmp_path, capsys):
    """--json printed NaN tokens (calibrate's undetermined standard errors)."""
    cli._print_json({"se": float("nan"), "x": [1.0, float("inf")], "n": np.float64("nan")})
    text = capsys.readouterr().out
    assert json.loads(text, parse_constant=_no_constant) == {"se": None, "x": [1.0, None],
                                                             "n": None}
    io.write_json(tmp_path / "s.json", {"a": float("nan")})
    assert json.loads((tmp_path / "s.json").read_text(), parse_constant=_no_constant) == {"a": None}


def test_absurd_sensor_delay_is_refused(drive, tmp_path, capsys):
    """--sensor-delay-s 1e9 was accepted (stations at -1.4e10 m)."""
    path = write(tmp_path / "drive.csv", drive)
    status, err = run(capsys, "reconstruct", path, *KALMAN, "--sensor-delay-s", "1e9",
                      "--out", tmp_path / "out")
    assert status == 2 and len(err.splitlines()) == 1 and "beyond the 10 s" in err
    assert not (tmp_path / "out").exists()


def test_duplicate_columns_are_refused(drive, tmp_path, capsys):
    """A column named twice was used (the first) without a word."""
    path = tmp_path / "dup.csv"
    write(path, drive)
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0] + ",accel_sprung_mps2"]
                              + [ln + ",0" for ln in lines[1:]]) + "\n")
    err = refused(capsys, path, tmp_path / "out")
    assert "'accel_sprung_mps2' appears 2 times in the header" in err


def test_one_channel_hint_does_not_name_the_other_channel(tmp_path):
    """With only accel_sprung_mps2 the hint asked whether it was "meant to be
    accel_front_axle_mps2"; a real typo still gets its hint."""
    from roadpipe.reconstruction import readers

    assert readers._suggest("accel_front_axle_mps2", ["time_s", "accel_sprung_mps2"]) == ""
    assert "accel_front_axle_mps" in readers._suggest(
        "accel_front_axle_mps2", ["time_s", "accel_front_axle_mps"])


def test_calibrate_leaves_no_lock_file(tmp_path):
    """register_vehicle left .MANIFEST.json.lock in the models directory."""
    from roadpipe.reconstruction import store

    models = tmp_path / "models"
    (models / "vehicle").mkdir(parents=True)
    (models / "vehicle" / "calibrated.yaml").write_text("name: x\n")
    store.register_vehicle(models, models / "vehicle" / "calibrated.yaml", {"payload_fraction": 0.1})
    assert sorted(p.name for p in models.iterdir()) == ["MANIFEST.json", "vehicle"]
    assert store.read_manifest(models)["vehicle"]["payload_fraction"] == 0.1


def test_netcdf_record_coordinates_are_found_by_their_role(drive, reference, tmp_path, capsys):
    """A netCDF record whose time coordinate is called ``time`` (units "ms") is read as
    time_s in seconds, by the command and by the logger reader."""
    import xarray as xr

    t_ms = 1000 * drive["time_s"]
    ds = xr.Dataset({k: ("time", v, {"units": u, "long_name": k}) for k, v, u in (
        ("accel_sprung_mps2", drive["accel_sprung_mps2"], "m/s^2"),
        ("accel_front_axle_mps2", drive["accel_front_axle_mps2"], "m/s^2"),
        ("speed_kmh", drive["speed_kmh"], "km/h"))},
        coords={"time": ("time", t_ms, {"units": "ms", "long_name": "time"})})
    path = tmp_path / "drive.nc"
    io.write_netcdf(ds, path)
    assert run(capsys, "reconstruct", path, *KALMAN, "--out", tmp_path / "out")[0] == 0
    assert iri(tmp_path / "out") == pytest.approx(reference, rel=1e-6)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    # read by its role and converted from ms: routine, the data confirmed it
    assert any("coordinate 'time'" in n for n in summary["notes"])
    assert not any("coordinate 'time'" in w for w in summary["warnings"])
    rec = logger.read_logger(path)
    np.testing.assert_allclose(rec.time_s, drive["time_s"], rtol=1e-12, atol=1e-12)


def test_every_command_refuses_a_profile_in_mm(tmp_path, capsys):
    """The elevation check of `iri`/`classify` protects `simulate` and `calibrate` too: a
    class C profile in mm was simulated as metres (a road 1000 x rougher)."""
    assert cli.main(["road", "--iso-class", "C", "--length-m", "200", "--seed", "3",
                     "--out", str(tmp_path / "road.csv")]) == 0
    c = io.read_csv_columns(tmp_path / "road.csv", ["distance_m", "elevation_m"])
    mm = write(tmp_path / "mm.csv", {"distance_m": c["distance_m"],
                                     "elevation_m": 1000 * c["elevation_m"]})
    status, err = run(capsys, "simulate", mm, "--speed-kmh", "40", "--out", tmp_path / "s.csv")
    assert status == 2 and len(err.splitlines()) == 1 and "elevations in mm?" in err, err
    assert str(mm) in err and not (tmp_path / "s.csv").exists()
