"""The simulated example fleet (roadpipe.fleet.fleet_example): its layout, a day re-written
alone byte for byte, logger files read_logger reads with absolute times on their date, the
planted deterioration in the truth IRI (x1.2 on its segment from its date, not before) and
the bad inputs where bad_inputs.csv says."""
import csv
import datetime as dt
from dataclasses import replace

import numpy as np
import pytest
import yaml
from shapely.geometry import Point

from roadpipe.applications.fleet_simulate import true_vehicles
from roadpipe.fleet import fleet_example as fe
from roadpipe.io import InputError
from roadpipe.reconstruction.logger import read_logger

SPEC = replace(fe.FleetSpec(), network_rows=3, network_cols=3, network_spacing_m=400.0,
               days=2, passes_per_day=4, pass_length_m=(500.0, 700.0), roughened_segments=3,
               potholes=2)


@pytest.fixture(scope="module")
def vehicles():
    return true_vehicles()


@pytest.fixture(scope="module")
def fleet(tmp_path_factory, vehicles):
    out = tmp_path_factory.mktemp("fleet")
    fe.write_fleet(SPEC, out, vehicles)
    return out


def _rows(path):
    with open(path, encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_the_layout_is_the_one_the_fleet_workflow_reads(fleet):
    assert (fleet / "network.geojson").is_file()
    models = yaml.safe_load((fleet / "vehicles.yaml").read_text())["vehicles"]
    assert set(models) == {"truck_loaded", "truck_empty", "car", "bus"}
    assert models["truck_loaded"] == models["truck_empty"]       # one truck, one model
    for name in ("spec.yaml", "changes.csv", "bad_inputs.csv"):
        assert (fleet / "truth" / name).is_file()
    assert fe.read_spec(fleet) == SPEC
    for d in range(SPEC.days):
        date = SPEC.date(d).isoformat()
        rows = _rows(fleet / "truth" / "passes" / f"{date}.csv")
        plan = fe.day_plan(SPEC, d)
        assert [r["pass_id"] for r in rows] == [p.pass_id for p in plan]
        for r in rows:
            assert r["file"] == f"drives/{date}/{r['vehicle']}/{r['pass_id']}.nc"
            assert (fleet / r["file"]).is_file()


def test_a_day_written_alone_is_byte_identical(fleet, tmp_path, vehicles):
    fe.write_fleet(SPEC, tmp_path, vehicles, days=[0])
    date = SPEC.date(0).isoformat()
    files = sorted((fleet / "drives" / date).rglob("*.nc"))
    assert len(files) == SPEC.passes_per_day + 1                 # and the duplicate
    for f in files:
        assert (tmp_path / f.relative_to(fleet)).read_bytes() == f.read_bytes()
    day = f"truth/passes/{date}.csv"
    assert (tmp_path / day).read_bytes() == (fleet / day).read_bytes()
    assert not (tmp_path / "drives" / SPEC.date(1).isoformat()).exists()


def test_files_read_with_absolute_times_on_their_date(fleet):
    date = SPEC.date(0)
    epoch0 = dt.datetime.combine(date, dt.time(), dt.timezone.utc).timestamp()
    for r in _rows(fleet / "truth" / "passes" / f"{date.isoformat()}.csv"):
        rec = read_logger(fleet / r["file"])
        assert set(rec.channels) == {"accel_sprung_mps2", "accel_front_axle_mps2"}
        assert rec.source["rate_hz"] == pytest.approx(SPEC.log_rate_hz, rel=1e-6)
        assert rec.source["time_kind"] == "datetime" and rec.time_s[0] == 0.0
        t0 = rec.source["time_start_s"]                    # absolute: UTC epoch seconds
        assert SPEC.day_start_h <= (t0 - epoch0) / 3600 < SPEC.day_end_h
        assert t0 == pytest.approx(dt.datetime.fromisoformat(r["start_utc"]).timestamp(),
                                   abs=1e-6)
        assert rec.fix.sum() == pytest.approx(float(r["duration_s"]) * SPEC.gps_rate_hz, abs=2)
        assert rec.speed_kmh.mean() == pytest.approx(float(r["speed_kmh"]), rel=0.02)


def test_planted_changes_are_in_the_truth_from_their_date_only():
    net = fe.network_of(SPEC)
    base = fe.base_profiles(SPEC, net)
    changes = fe.planted_changes(SPEC, net)
    assert sum(c.kind == "roughening" for c in changes) == 3
    assert all(c.depth_m >= 0.03 for c in changes if c.kind == "pothole")
    before = {(r["link"], r["segment"]): r["iri_m_per_km"]
              for r in fe.true_segment_iri(SPEC, SPEC.date(0), network=net, base=base)}
    after = {(r["link"], r["segment"]): r["iri_m_per_km"]
             for r in fe.true_segment_iri(SPEC, SPEC.date(1), network=net, base=base)}
    changed = set()
    for c in changes:
        assert dt.date.fromisoformat(c.date) == SPEC.date(1)
        k = int(c.start_m // 100)
        ratio = after[(c.link, k)] / before[(c.link, k)]
        if c.kind == "roughening":
            assert 1.17 < ratio < 1.23, (c, ratio)
        else:
            assert ratio > 1.05, (c, ratio)                   # a >= 3 cm pothole shows
        changed |= {(c.link, j) for j in (k - 1, k, k + 1)}
    same = [after[key] / before[key] for key in before if key not in changed]
    assert same and np.allclose(same, 1.0, atol=0.01)


def test_bad_inputs_are_where_the_list_says(fleet):
    rows = _rows(fleet / "truth" / "bad_inputs.csv")
    kinds = {r["kind"] for r in rows}
    assert {"gps_jump", "off_network", "duplicate", "uncalibrated", "truncated",
            "garbage"} <= kinds
    models = yaml.safe_load((fleet / "vehicles.yaml").read_text())["vehicles"]
    net = fe.network_of(SPEC)
    lines = [l.geometry for l in net.links.values()]

    def far_m(path):
        rec = read_logger(path)
        x, y = net.to_local(rec.lat[rec.fix], rec.lon[rec.fix])
        return np.array([min(g.distance(Point(a, b)) for g in lines) for a, b in zip(x, y)])

    for r in rows:
        path = fleet / r["file"]
        if r["kind"] == "duplicate":
            src = next(p for p in fe.day_plan(SPEC, 0) if p.pass_id == r["pass_id"]).copy_of
            other = path.with_name(f"{src}.nc")
            assert path.read_bytes() == other.read_bytes() and path != other
        elif r["kind"] == "uncalibrated":
            assert r["vehicle"] == "van" and "van" not in models
            read_logger(path)
        elif r["kind"] == "off_network":
            assert far_m(path).min() >= 2000.0
        elif r["kind"] == "gps_jump":
            d = far_m(path)
            assert d.max() > 150.0 and np.median(d) < 15.0
        else:
            with pytest.raises(InputError):
                read_logger(path)


def test_a_spec_without_bad_inputs_has_none():
    spec = replace(SPEC, bad_inputs=False)
    assert fe.bad_inputs(spec) == []
    assert all(not p.bad for d in range(spec.days) for p in fe.day_plan(spec, d))


def test_the_csv_layout_reads_too(tmp_path):
    """The CSV variant: ISO-8601 UTC stamps, empty cells between fixes."""
    t0 = dt.datetime(2027, 1, 4, 6, 30, tzinfo=dt.timezone.utc).timestamp() + 0.125
    n = 2001
    t = t0 + np.arange(n) / 200.0
    rng = np.random.default_rng(0)
    fix = np.arange(n) % 200 == 0
    cols = {"time_s": t, "accel_sprung_mps2": 0.3 * rng.standard_normal(n),
            "accel_front_axle_mps2": 2.0 * rng.standard_normal(n),
            "speed_kmh": np.where(fix, 36.0, np.nan),
            "lat": np.where(fix, -25.75 + 1e-4 * np.arange(n) / 200, np.nan),
            "lon": np.where(fix, 28.23, np.nan)}
    path = tmp_path / "p.csv"
    path.write_bytes(fe.logger_bytes(cols, "csv"))
    assert path.read_text().splitlines()[1].startswith("2027-01-04T06:30:00.125Z,")
    rec = read_logger(path)
    assert rec.source["time_kind"] == "iso_utc"
    assert rec.source["time_start_s"] == pytest.approx(t0, abs=1e-6)
    assert rec.source["rate_hz"] == pytest.approx(200.0, rel=1e-9)
    assert rec.fix.sum() == fix.sum()


def test_the_command_writes_the_days_asked_for(tmp_path):
    from roadpipe.applications.fleet_simulate import main

    out = tmp_path / "fleet"
    assert main([str(out), "--days", "3", "--passes-per-day", "2", "--only-days",
                 "2027-01-05", "--jobs", "1", "--no-bad-inputs"]) == 0
    assert sorted(p.name for p in (out / "drives").iterdir()) == ["2027-01-05"]
    assert len(list((out / "drives").rglob("*.nc"))) == 2
    assert fe.read_spec(out).days == 3
    assert main([str(out), "--only-days", "7"]) == 2          # outside the period


def test_a_fleet_of_another_spec_is_not_mixed_in(fleet, vehicles):
    with pytest.raises(InputError, match="another spec"):
        fe.write_fleet(replace(SPEC, seed=1), fleet, vehicles, days=[0])
