"""The roadpipe command: outputs, JSON keys, and one-line errors that write nothing."""
import json
import subprocess
import sys

import numpy as np
import pytest

from roadpipe.applications import cli


def run(*args):
    return subprocess.run([sys.executable, "-m", "roadpipe.applications.cli", *map(str, args)],
                          capture_output=True, text=True)


@pytest.mark.slow
def test_road_iri_classify_round_trip(tmp_path):
    road = tmp_path / "road.csv"
    assert cli.main(["road", "--iso-class", "D", "--seed", "3", "--out", str(road)]) == 0
    header = road.read_text().splitlines()[0]
    assert header == "distance_m,elevation_m"
    r = run("classify", road, "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["iso_class"] == "D" and out["gd_n0_m3"] > 0
    r = run("iri", road, "--segment-m", "20", "--json")
    out = json.loads(r.stdout)
    assert len(out["segments_iri_m_per_km"]) == 26  # 512 m in 20 m segments, last one short
    # a class D road (Gd(n0) = 1024e-6 m^3) has an IRI of the order of 10-25 m/km
    assert 8 < out["iri_m_per_km"] < 30


def test_road_netcdf_has_provenance(tmp_path):
    from roadpipe import io

    path = tmp_path / "road.nc"
    assert cli.main(["road", "--iso-class", "B", "--seed", "9", "--length-m", "100", "--out", str(path)]) == 0
    ds = io.read_netcdf(path, kind="road_profile")
    assert ds.attrs["seed"] == 9
    assert io.parameters_of(ds)["iso_class"] == "B"
    assert ds["elevation_m"].attrs["units"] == "m"


def test_simulate_writes_named_channels(tmp_path):
    road, acc = tmp_path / "road.csv", tmp_path / "acc.csv"
    cli.main(["road", "--iso-class", "C", "--length-m", "100", "--out", str(road)])
    assert cli.main(["simulate", str(road), "--speed-kmh", "50", "--out", str(acc)]) == 0
    header = acc.read_text().splitlines()[0].split(",")
    for col in ("distance_m", "time_s", "accel_sprung_mps2", "accel_front_axle_mps2", "accel_torso_mps2"):
        assert col in header
    data = np.loadtxt(acc, delimiter=",", skiprows=1)
    t = data[:, header.index("time_s")]
    np.testing.assert_allclose(np.diff(t), 0.25 / (50 / 3.6))


def test_vehicle_json_lists_modes():
    r = run("vehicle", "--json")
    modes = json.loads(r.stdout)["modes_hz"]
    assert len(modes) >= 8 and all(m > 0 for m in modes)


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, message",
    [
        (["road", "--iso-class", "Q", "--out", "{tmp}/o.csv"], "unknown ISO 8608 class"),
        (["road", "--iso-class", "C", "--length-m", "-5", "--out", "{tmp}/o.csv"], "must be > 0"),
        (["road", "--iso-class", "C", "--out", "{tmp}/o.txt"], "must end in .nc or .csv"),
        (["simulate", "{tmp}/road.csv", "--speed-kmh", "-20", "--out", "{tmp}/o.csv"], "must be > 0"),
        (["iri", "{tmp}/nan.csv"], "NaN"),
        (["iri", "{tmp}/backwards.csv"], "does not increase"),
        (["classify", "{tmp}/nocol.csv"], "missing column"),
        (["iri", "{tmp}/empty.csv"], "empty file"),
        (["simulate", "{tmp}/missing.csv", "--speed-kmh", "20", "--out", "{tmp}/o.csv"], "no such file"),
    ],
)
def test_bad_input_one_line_nonzero_no_output(tmp_path, args, message):
    (tmp_path / "road.csv").write_text("distance_m,elevation_m\n" + "".join(f"{i*0.25},0\n" for i in range(100)))
    (tmp_path / "nan.csv").write_text("distance_m,elevation_m\n0,0\n0.25,nan\n0.5,0\n")
    (tmp_path / "backwards.csv").write_text("distance_m,elevation_m\n0,0\n0.5,0\n0.25,0\n")
    (tmp_path / "nocol.csv").write_text("x,elevation_m\n0,0\n0.25,0\n")
    (tmp_path / "empty.csv").write_text("")
    before = set(tmp_path.iterdir())
    r = run(*[a.format(tmp=tmp_path) for a in args])
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert set(tmp_path.iterdir()) == before
