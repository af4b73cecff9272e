"""Back-to-back logger files of one trip reconstructed end to end (a logger that rotates its file
every few minutes): roadpipe.reconstruction.logger.join_records, ``roadpipe reconstruct --join``
and the survey's grouping (config ``logger.join``).

A module fixture fits a small range model with the survey's tap window (15 m back, 30 m
ahead: what each file alone loses at its ends) and simulates one drive of the paper's truck in
time (100 Hz IMU, GPS speed at 10 Hz with empty cells between, lat/lon at 1 Hz along a road
north), written as one file and as three back-to-back files with epoch-second timestamps.
"""
import csv
import json
import math
import shutil

import numpy as np
import pytest

from roadpipe import io
from roadpipe.applications import cli, survey
from roadpipe.io import InputError
from roadpipe.reconstruction import logger, store

CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")
ASSESSMENT = {"classify_band_cpm": [0.05, 1.0], "welch_nperseg": 256, "iri_segment_m": 20.0,
              "observable_band_m": [1.0, 50.0]}
#: the survey's range model window (config/survey.yaml, range_model.taps_m)
TAPS_M = [[-15.0, -5.0, 1.0], [-5.0, 15.0, 0.25], [15.0, 30.0, 1.0]]
T0 = 1798192800.0            # 2026-12-25T10:00:00Z as epoch seconds
FS = 100.0
LAT0, LON0 = -25.75, 28.19
M_PER_DEG = 6371008.8 * math.pi / 180.0
PARTS = ("trip_a", "trip_b", "trip_c")


def _write(path, cols: dict, rows=None, time_fmt="%.4f"):
    n = len(next(iter(cols.values())))
    rows = range(n) if rows is None else rows

    def cell(c, v):
        if not np.isfinite(v):
            return ""
        return time_fmt % v if c == "time_s" else ("%.10f" % v if c in ("lat", "lon") else "%.9g" % v)

    lines = [",".join(cols)] + [",".join(cell(c, cols[c][i]) for c in cols) for i in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def trip(tmp_path_factory):
    from roadpipe.physics import road, vehicle
    from roadpipe.reconstruction import readers, reconstructors

    tmp = tmp_path_factory.mktemp("join")
    truck = vehicle.assemble_lpp()
    recs, targets = [], []
    for i, v in enumerate(np.linspace(25.0, 75.0, 8)):
        x, z = road.synthesize_profile(480.0, 0.25, road.gd_n0("BCD"[i % 3]), 700 + i)
        sim = vehicle.simulate(x, z, v, truck, antialias="zero_phase")
        recs.append(readers.DriveRecord(x, {c: sim[c] for c in CHANNELS}, np.full(x.size, v)))
        targets.append(sim["road_front_m"])
    model, _ = reconstructors.RangeLinear.fit(
        recs, targets, channels=list(CHANNELS), taps_m=TAPS_M,
        speed_basis={"centre_kmh": 50.0, "scale_kmh": 30.0, "degree": 2})
    models = tmp / "models"
    (models / "range_linear").mkdir(parents=True)
    model.save(models / "range_linear" / "ALL.npz")
    store.write_manifest(models, ASSESSMENT)

    x, z = road.synthesize_profile(1000.0, 0.25, road.gd_n0("C"), 11)
    v = 47.0 + 8.0 * np.sin(2 * np.pi * x / 700.0)
    sim = vehicle.simulate_drive(x, z, truck, v, log_rate_hz=FS)
    t = np.asarray(sim["time_s"])
    k = np.arange(t.size)
    d = np.asarray(sim["distance_m"])
    cols = {"time_s": t + T0,
            "speed_kmh": np.where(k % 10 == 0, np.asarray(sim["speed_kmh"]), np.nan),
            **{c: np.asarray(sim[c]) for c in CHANNELS},
            "lat": np.where(k % 100 == 0, LAT0 + d / M_PER_DEG, np.nan),
            "lon": np.where(k % 100 == 0, LON0, np.nan)}
    single = _write(tmp / "single.csv", cols)
    cut = [0, 2347, 4703, t.size]          # rotations not on a GPS row
    parts = [_write(tmp / f"{name}.csv", cols, range(cut[j], cut[j + 1]))
             for j, name in enumerate(PARTS)]
    return {"tmp": tmp, "models": models, "single": single, "parts": parts, "cols": cols,
            "cut": cut}


def _reconstruct(capsys, *args):
    status = cli.main(["reconstruct", "--quiet", "--method", "range", "--no-figures",
                       *map(str, args)])
    return status, capsys.readouterr()


def _profile(folder):
    p = io.read_csv_columns(folder / "profile.csv", ["distance_m", "elevation_m"],
                            gappy=["elevation_m"])
    return p["distance_m"], p["elevation_m"], json.loads((folder / "summary.json").read_text())


def test_joined_record_is_the_single_file(trip):
    """join_records of the three files (given out of order) is read_logger of the one file:
    times exact, accelerations, speed (bridged again across the boundaries), distance and
    lat/lon to rounding; the source lists each file with where it starts."""
    one = logger.read_logger(trip["single"])
    parts = [logger.read_logger(p) for p in reversed(trip["parts"])]
    joined = logger.join_records(parts)
    assert np.array_equal(joined.time_s, one.time_s)
    for c in CHANNELS:
        np.testing.assert_allclose(joined.channels[c], one.channels[c], rtol=0, atol=1e-12)
    np.testing.assert_allclose(joined.speed_kmh, one.speed_kmh, rtol=0, atol=1e-9)
    np.testing.assert_allclose(joined.distance_m, one.distance_m, rtol=0, atol=1e-8)
    assert np.array_equal(np.isnan(joined.lat), np.isnan(one.lat))
    np.testing.assert_allclose(joined.lat, one.lat, rtol=0, atol=1e-12, equal_nan=True)
    assert np.array_equal(joined.speed_given, one.speed_given)
    files = joined.source["files"]
    assert [f["file"] for f in files] == [str(p) for p in trip["parts"]]
    assert [f["samples"] for f in files] == list(np.diff(trip["cut"]))
    for f, i in zip(files, trip["cut"]):
        assert f["start_time_s"] == pytest.approx(T0 + i / FS, abs=1e-6)
        assert f["start_distance_m"] == pytest.approx(one.distance_m[i], abs=1e-8)
        assert f["sha256"] == io.sha256_file(f["file"])
    assert joined.source["file"] == str(trip["parts"][0])
    assert joined.notes[0].startswith("joined 3 consecutive logger files of one trip")
    assert len(joined.notes) == len(set(joined.notes))


def test_iso_times_and_gravity_joined_as_one_file(tmp_path, trip):
    """ISO-8601 date-times with a zone and accelerations in g with gravity (each file's reader
    subtracts its own mean; the join subtracts the joined record's): equal to the one file."""
    from datetime import datetime, timedelta, timezone

    c = trip["cols"]
    base = datetime(2026, 12, 25, 12, 0, tzinfo=timezone(timedelta(hours=2)))
    stamps = [(base + timedelta(microseconds=round((s - T0) * 1e6))).isoformat()
              for s in c["time_s"]]
    g = 9.80665

    def write(path, rows):
        lines = ["Time,v,az,ax"] + [
            f"{stamps[i]},{'' if not np.isfinite(c['speed_kmh'][i]) else '%.9g' % c['speed_kmh'][i]},"
            f"{(c[CHANNELS[0]][i] + g) / g:.9f},{(c[CHANNELS[1]][i] + g) / g:.9f}" for i in rows]
        path.write_text("\n".join(lines) + "\n")
        return path

    mapping = {"time_s": "Time", "speed_kmh": "v", CHANNELS[0]: "az", CHANNELS[1]: "ax"}
    cut = trip["cut"]
    opts = dict(speed_units="kmh")
    one = logger.read_logger(write(tmp_path / "one.csv", range(cut[-1])), mapping, **opts)
    parts = [logger.read_logger(write(tmp_path / f"p{j}.csv", range(cut[j], cut[j + 1])),
                                mapping, **opts) for j in range(3)]
    assert {p.source["time_kind"] for p in parts} == {"iso_utc"}
    assert parts[1].source["time_start_s"] == pytest.approx(T0 - 7200 + 3600 * 2 + cut[1] / FS)
    joined = logger.join_records(parts)
    np.testing.assert_allclose(joined.time_s, one.time_s, rtol=0, atol=1e-9)
    for ch in CHANNELS:
        assert parts[0].source["gravity_mean_mps2"][ch] != parts[1].source["gravity_mean_mps2"][ch]
        np.testing.assert_allclose(joined.channels[ch], one.channels[ch], rtol=0, atol=1e-9)
    np.testing.assert_allclose(joined.distance_m, one.distance_m, rtol=0, atol=1e-6)


def test_join_reconstructs_the_boundaries(trip, tmp_path, capsys):
    """``roadpipe reconstruct --join`` of the three files (any order) is ``roadpipe reconstruct``
    of the one file: the same profile and IRI, no gap at the boundaries; the files one by one
    leave ~45 m unreported at each boundary (the tap window lost at both ends)."""
    parts = trip["parts"]
    status, cap = _reconstruct(capsys, parts[2], parts[0], parts[1], "--join",
                               "--models", trip["models"], "--out", tmp_path / "joined")
    assert status == 0 and cap.err == "", cap.err
    status, cap = _reconstruct(capsys, trip["single"], "--models", trip["models"],
                               "--out", tmp_path / "single")
    assert status == 0, cap.err
    xj, zj, sj = _profile(tmp_path / "joined")
    xs, zs, ss = _profile(tmp_path / "single")
    assert np.array_equal(xj, xs)
    np.testing.assert_allclose(zj, zs, rtol=0, atol=1e-9, equal_nan=True)
    assert sj["iri_m_per_km"] == pytest.approx(ss["iri_m_per_km"], rel=1e-9)
    assert sj["segments_iri_m_per_km"] == pytest.approx(ss["segments_iri_m_per_km"], rel=1e-9)
    files = sj["source"]["logger"]["files"]
    assert sj["source"]["input_file"] == str(parts[0]) and len(files) == 3
    # where each file starts on the reconstruction's chainage (the GPS track scaled the
    # logger's integrated distance: stationing_info)
    from roadpipe.reconstruction.stationing import logged_distance

    raw = logged_distance(xj, sj["source"]["stationing_info"], 0.0)
    starts = [float(np.interp(f["start_distance_m"], raw, xj)) if f["start_distance_m"] > 0
              else 0.0 for f in files]
    # the joined profile runs through both boundaries
    for b in starts[1:]:
        near = (xj > b - 60) & (xj < b + 60)
        assert near.sum() > 400 and np.isfinite(zj[near]).all()
    # one by one: each file's profile in its own chainage, placed at its start in the trip
    status, cap = _reconstruct(capsys, *parts, "--models", trip["models"],
                               "--out", tmp_path / "apart")
    assert status == 0, cap.err
    spans = []
    for p, s0 in zip(parts, starts):
        x, z, _ = _profile(tmp_path / "apart" / p.stem)
        ok = np.isfinite(z)
        spans.append((s0 + x[ok][0], s0 + x[ok][-1]))
    gaps = [spans[k][0] - spans[k - 1][1] for k in (1, 2)]
    print(f"road unreported at each boundary one file at a time: {gaps[0]:.2f} m, {gaps[1]:.2f} m; "
          f"joined: 0 m (profile max |dz| vs the one file {np.nanmax(np.abs(zj - zs)):.2e} m, "
          f"IRI {sj['iri_m_per_km']:.4f} vs {ss['iri_m_per_km']:.4f} m/km); joined span "
          f"{sj['reconstructed_span_m']}, files one by one {[f'{a:.1f}-{b:.1f}' for a, b in spans]}")
    assert all(35.0 < g < 55.0 for g in gaps), gaps
    # the joined profile at the stations the separate files did report agrees with theirs
    # away from the boundaries: the same model, the same samples
    x1, z1, _ = _profile(tmp_path / "apart" / parts[1].stem)
    inner = np.isfinite(z1)
    zj_at = np.interp(x1[inner] + starts[1], xj, zj)
    assert np.corrcoef(zj_at, z1[inner])[0, 1] > 0.99


def _one_line(exc_info, name):
    text = str(exc_info.value)
    assert "\n" not in text and name in text, text
    return text


def test_refusals(trip, tmp_path, capsys):
    """Files that do not abut (a file missing between, overlapping), a time that starts at 0,
    different columns: one line naming the file; the command exits 2 with one line."""
    from roadpipe.applications.reconstruct import read_joined

    a, b, c = trip["parts"]
    with pytest.raises(InputError) as err:
        read_joined([a, c])
    text = _one_line(err, c.name)
    assert "not back-to-back files of one trip" in text and "23." in text, text
    with pytest.raises(InputError) as err:      # the one file beside its own parts
        read_joined([a, b, trip["single"]])
    assert "s of overlap" in _one_line(err, "single.csv")
    # relative time: the file's time counts from 0
    cols = dict(trip["cols"])
    rel = dict(cols, time_s=cols["time_s"] - cols["time_s"][trip["cut"][1]])
    relative = _write(tmp_path / "relative.csv", rel, range(trip["cut"][1], trip["cut"][2]))
    with pytest.raises(InputError) as err:
        read_joined([a, relative])
    assert "time starts at 0 s" in _one_line(err, "relative.csv")
    # different channels: the second file without the axle accelerometer
    body = {k: v for k, v in cols.items() if k != "accel_front_axle_mps2"}
    one_channel = _write(tmp_path / "body_only.csv", body, range(trip["cut"][1], trip["cut"][2]))
    with pytest.raises(InputError) as err:
        read_joined([a, one_channel])
    assert "columns" in _one_line(err, "body_only.csv")
    # a tighter limit than the gap
    with pytest.raises(InputError) as err:
        read_joined([a, b], max_gap_s=0.005)
    assert "more than the 0.005 s allowed" in _one_line(err, b.name)
    # the command: exit 2, one line, no output folder
    status, cap = _reconstruct(capsys, a, c, "--join", "--models", trip["models"],
                               "--out", tmp_path / "refused")
    lines = cap.err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and c.name in lines[0], cap.err
    assert not (tmp_path / "refused").exists()
    status, cap = _reconstruct(capsys, a, "--join-max-gap-s", "1", "--models", trip["models"],
                               "--out", tmp_path / "refused")
    assert status == 2 and "--join-max-gap-s is for --join only" in cap.err


def test_survey_groups_a_folder(trip, tmp_path):
    """The survey's grouping (from each file's first and last rows): the trip's three files are
    one drive named by the first; a file of another hour, a file whose time starts at 0, a file
    that abuts in time but is far away by GPS (another vehicle), and two files that both abut one
    (ambiguous) stay drives of their own; logger.join: none keeps every file alone."""
    folder = tmp_path / "fleet"
    folder.mkdir()
    for p in trip["parts"]:
        shutil.copy(p, folder / p.name)
    cols, cut = trip["cols"], trip["cut"]
    later = dict(cols, time_s=cols["time_s"] + 3600.0)
    _write(folder / "later.csv", later, range(0, cut[1]))
    rel = dict(cols, time_s=cols["time_s"] - cols["time_s"][0])
    _write(folder / "zero.csv", rel, range(0, cut[1]))
    # abuts later.csv in time, 5 km away: another vehicle
    far = dict(later, time_s=later["time_s"], lat=later["lat"] + 0.05)
    _write(folder / "far.csv", far, range(cut[1], cut[2]))
    # two candidates after one file: both stay alone, and so does the file they follow
    other = dict(cols, time_s=cols["time_s"] + 7200.0)
    _write(folder / "x0.csv", other, range(0, cut[1]))
    _write(folder / "x1.csv", other, range(cut[1], cut[2]))
    _write(folder / "x1bis.csv", dict(other, lat=other["lat"] + 1e-5), range(cut[1], cut[2]))
    (folder / "broken.csv").write_text("time_s,speed_kmh\nnot,a number\n")   # its job says why
    # a file of 64-128 KiB: its first and last 64 KiB overlap
    small = _write(folder / "small.csv", dict(cols, time_s=cols["time_s"] - 600.0), range(0, 2000))
    assert 65536 < small.stat().st_size < 2 * 65536
    span = logger.time_span(small)
    assert span.end_s == pytest.approx(T0 - 600.0 + 1999 / FS) and span.placeable
    cfg = {"survey_files": str(folder), "logger": {"mapping": {}}}
    drives = survey.user_survey_drives(cfg)
    assert drives.pop("broken") == [str(folder / "broken.csv")]
    assert drives.pop("small") == [str(small)]
    assert drives == {"far": [str(folder / "far.csv")], "later": [str(folder / "later.csv")],
                      "trip_a": [str(folder / f"{n}.csv") for n in PARTS],
                      "x0": [str(folder / "x0.csv")], "x1": [str(folder / "x1.csv")],
                      "x1bis": [str(folder / "x1bis.csv")], "zero": [str(folder / "zero.csv")]}
    span = logger.time_span(folder / "trip_b.csv")
    assert span.start_s == pytest.approx(T0 + cut[1] / FS) and span.kind == "numeric"
    assert span.end_s == pytest.approx(T0 + (cut[2] - 1) / FS) and span.step_s == pytest.approx(0.01)
    assert span.first_fix is not None and span.last_fix is not None
    cfg["logger"]["join"] = "none"
    assert all(len(f) == 1 for f in survey.user_survey_drives(cfg).values())
    assert len(survey.user_survey_drives(cfg)) == 11


def test_survey_drive_of_joined_files(trip, tmp_path):
    """run_drive of a drive's files: one reconstruction, status.json with the files, and
    drives.csv's last column lists them (';'-separated); a single file's status is unchanged."""
    cfg = {"logger": {"mapping": {}, "accel_units": "auto", "speed_units": "auto",
                      "gravity": "auto"},
           "method": "range", "segment_m": 100.0, "allow_extrapolation": False,
           "assessment": ASSESSMENT, "profile_format": "csv"}
    files = [str(p) for p in trip["parts"]]
    st = survey.run_drive(files, tmp_path / "trip_a", trip["models"], cfg)
    assert st["status"] in survey.RECONSTRUCTED, st
    assert st["file"] == files[0] and st["files"] == files
    assert st["km"] > 0.9
    single = survey.run_drive(str(trip["single"]), tmp_path / "single", trip["models"], cfg)
    assert "files" not in single and single["km"] == pytest.approx(st["km"], abs=1e-9)
    seg_j = list(csv.DictReader(open(tmp_path / "trip_a" / "segments.csv")))
    seg_s = list(csv.DictReader(open(tmp_path / "single" / "segments.csv")))
    assert [r["iri_m_per_km"] for r in seg_j] == [r["iri_m_per_km"] for r in seg_s]
    survey.survey_table([tmp_path / "trip_a" / "status.json", tmp_path / "single" / "status.json"],
                        tmp_path / "segments.csv", tmp_path / "segments.geojson",
                        tmp_path / "drives.csv")
    rows = list(csv.DictReader(open(tmp_path / "drives.csv")))
    assert list(rows[0]) == list(survey.DRIVE_COLUMNS) and list(rows[0])[-1] == "files"
    assert rows[0]["files"] == "trip_a.csv;trip_b.csv;trip_c.csv"
    assert rows[1]["files"] == "single.csv" and rows[0]["km"] == rows[1]["km"]
