"""roadpipe.reconstruction.logger.read_logger: logger files as they come (issue 13, section 2).

Every file is generated here in tmp_path from a known signal: a 200 Hz IMU in g with
gravity and a sensor offset, renamed columns, GPS speed at 5 Hz in m/s with a dropout,
lat/lon at 1 Hz along a straight road north.
"""
import numpy as np
import pytest

from roadpipe.reconstruction import logger, readers
from roadpipe.io import InputError

G = logger.STANDARD_GRAVITY
R = logger.EARTH_RADIUS_M
FS = 200.0
DURATION = 60.0
LAT0, LON0 = -25.75, 28.19
MAPPING = {"time_s": "t", "accel_sprung_mps2": "az_body", "accel_front_axle_mps2": "az_axle",
           "speed_kmh": "gps_speed", "lat": "gps_lat", "lon": "gps_lon"}


def truth(duration=DURATION, fs=FS):
    """The generating drive: time, speed [m/s], position [m], dynamic accelerations [m/s^2]."""
    t = np.arange(round(duration * fs)) / fs
    v = 15.0 + 2.0 * np.sin(2 * np.pi * t / 20.0)  # [m/s], 47-61 km/h
    x = 15.0 * t + 2.0 * 20.0 / (2 * np.pi) * (1 - np.cos(2 * np.pi * t / 20.0))
    body = 0.8 * np.sin(2 * np.pi * 1.7 * t) + 0.3 * np.sin(2 * np.pi * 11.0 * t + 0.4)
    axle = 3.0 * np.sin(2 * np.pi * 12.5 * t + 1.0) + 0.5 * np.sin(2 * np.pi * 3.1 * t)
    return t, v, x, body, axle


def cell(v, fmt="%.9g"):
    return "" if not np.isfinite(v) else fmt % v


def write_csv(path, columns: dict, comments=("# logger XYZ-200, firmware 1.2",)):
    names = list(columns)
    n = len(next(iter(columns.values())))
    lines = list(comments) + [",".join(names)]
    for i in range(n):
        lines.append(",".join(cell(columns[c][i], "%.10f" if c.endswith(("lat", "lon")) else "%.9g")
                              for c in names))
    path.write_text("\n".join(lines) + "\n")
    return path


def logger_columns(gap=(20.0, 21.2), gps_hz=5.0):
    """Columns as the logger writes them (g with gravity, m/s GPS speed with gaps, 1 Hz fix)."""
    t, v, x, body, axle = truth()
    offset_g = 0.004  # sensor offset [g]
    gps_row = np.isclose((t * gps_hz) % 1.0, 0.0, atol=1e-6) | np.isclose((t * gps_hz) % 1.0, 1.0)
    gps_row &= ~((t > gap[0]) & (t < gap[1]))
    fix_row = np.isclose(t % 1.0, 0.0, atol=1e-9) & ~((t > gap[0]) & (t < gap[1]))
    speed = np.where(gps_row, v, np.nan)
    lat = np.where(fix_row, LAT0 + np.degrees(x / R), np.nan)
    lon = np.where(fix_row, LON0, np.nan)
    return {"t": t, "az_body": (G + body) / G + offset_g, "az_axle": (G + axle) / G - offset_g,
            "gps_speed": speed, "gps_lat": lat, "gps_lon": lon}


@pytest.fixture
def logger_file(tmp_path):
    return write_csv(tmp_path / "drive_001.csv", logger_columns())


def test_logger_file_normalised(logger_file):
    t, v, x, body, axle = truth()
    rec = logger.read_logger(logger_file, MAPPING)
    np.testing.assert_array_equal(rec.time_s, t)
    # accelerations: m/s^2, gravity and sensor offset removed (the record mean)
    for name, dyn in (("accel_sprung_mps2", body), ("accel_front_axle_mps2", axle)):
        err = np.max(np.abs(rec.channels[name] - (dyn - dyn.mean())))
        assert err < 1e-6, (name, err)
        assert abs(np.mean(rec.channels[name])) < 1e-9
    # speed: km/h, 5 Hz GPS and the 1.2 s dropout interpolated; the last value (59.8 s) held
    gps = t <= 59.8 + 1e-9
    assert np.max(np.abs(rec.speed_kmh[gps] - 3.6 * v[gps])) < 0.1
    assert np.all(rec.speed_kmh[~gps] == rec.speed_kmh[gps][-1])
    assert rec.source["speed_units"] == "mps" and rec.source["accel_units"] == "g"
    # lat/lon interpolated between the 1 Hz fixes, NaN after the last fix (t > 59 s)
    true_lat = LAT0 + np.degrees(x / R)
    inside = t <= 59.0
    # linear in time: error <= a dt^2 / 8 = 0.31 m across the 2 s between fixes 20 and 22 s
    assert np.max(np.abs(rec.lat[inside] - true_lat[inside])) < 4e-6  # 0.45 m
    assert np.all(rec.lon[inside] == pytest.approx(LON0))
    assert np.isnan(rec.lat[~inside]).all() and np.isnan(rec.lon[~inside]).all()
    # distance integrated from the speed
    assert abs(rec.distance_m[-1] - x[-1]) < 1e-3 * x[-1]
    # the notes say what was decided
    text = " | ".join(rec.notes)
    assert "accelerations assumed in g" in text and "gravity level" in text
    assert "gravity included" in text and "subtracted the record's mean" in text
    assert "high-pass, not applied" in text
    assert "speed assumed in m/s" in text and "GPS track" in text
    assert "200 Hz" in text
    assert "gap 1.2 s" in text or "longest gap 1.2 s" in text
    assert rec.source["mapping"] == MAPPING
    assert len(rec.source["sha256"]) == 64 and rec.source["format"] == "CSV"


def test_own_names_mps2_with_gravity_and_a_stop(tmp_path):
    """Unmapped names by their own name; m/s^2 with gravity; km/h by its name; a stop."""
    t, _, _, body, _ = truth(30.0, 100.0)
    v_kmh = np.clip(60.0 * np.abs(np.cos(np.pi * t / 30.0)), 0, None)
    v_kmh[(t > 14.0) & (t < 16.0)] = 0.0  # a stop
    path = write_csv(tmp_path / "own.csv", {"time_s": t, "accel_sprung_mps2": G + 0.02 + body,
                                           "speed_kmh": v_kmh})
    rec = logger.read_logger(path)
    assert np.max(np.abs(rec.channels["accel_sprung_mps2"] - (body - body.mean()))) < 1e-6
    np.testing.assert_allclose(rec.speed_kmh, v_kmh, atol=1e-6)
    assert (np.diff(rec.distance_m) >= 0).all()
    text = " | ".join(rec.notes)
    assert "m/s^2" in text and "~ 9.81 m/s^2" in text
    assert "speed in km/h: the column's name speed_kmh" in text
    assert "stands still" in text
    assert rec.lat is None and rec.lon is None


def test_own_names_declare_units_the_data_may_contradict(tmp_path):
    """A column under roadpipe's own name declares its unit: g data under accel_*_mps2, or
    milliseconds under time_s, are refused with the evidence and the option that overrides."""
    t, _, _, body, _ = truth(10.0, 200.0)
    g_data = write_csv(tmp_path / "g.csv", {"time_s": t, "accel_sprung_mps2": 1 + body / G,
                                            "speed_kmh": np.full(t.size, 50.0)})
    with pytest.raises(InputError, match="named in m/s\\^2 but looks like g: mean 1 ~ 1 g"):
        logger.read_logger(g_data)
    assert logger.read_logger(g_data, accel_units="g").source["accel_units"] == "g"
    ms = write_csv(tmp_path / "ms.csv", {"time_s": 1000 * t, "accel_sprung_mps2": body,
                                         "speed_kmh": np.full(t.size, 50.0)})
    with pytest.raises(InputError, match="200 Hz as ms: in ms\\?"):
        logger.read_logger(ms)
    rec = logger.read_logger(ms, accel_units="mps2", time_units="ms")
    np.testing.assert_allclose(rec.time_s, t, rtol=1e-12)
    # mapped from a name that declares nothing: the data decide, with a note
    mapped = write_csv(tmp_path / "mapped.csv", {"t_ms": 1000 * t, "accel_sprung_mps2": body,
                                                 "speed_kmh": np.full(t.size, 50.0)})
    rec = logger.read_logger(mapped, {"time_s": "t_ms"}, accel_units="mps2")
    np.testing.assert_allclose(rec.time_s, t, rtol=1e-12)
    assert any("time in ms" in n for n in rec.notes)


def test_a_hole_in_time_is_a_hole(tmp_path):
    """30 s without samples is named as a hole with its time, not blamed on units."""
    t, _, _, body, _ = truth(60.0, 200.0)
    keep = (t < 20.0) | (t > 50.0)
    path = write_csv(tmp_path / "hole.csv", {"time_s": t[keep], "accel_sprung_mps2": body[keep],
                                             "speed_kmh": np.full(keep.sum(), 50.0)})
    with pytest.raises(InputError, match="jumps by 30.01 s from 19.995 to 50.005 .*samples are missing"):
        logger.read_logger(path, accel_units="mps2")


def test_forced_units_and_gravity(tmp_path):
    t, _, _, body, _ = truth(10.0, 200.0)
    path = write_csv(tmp_path / "nograv.csv", {"time_s": t, "az": body / G,
                                              "v": np.full(t.size, 20.0)})
    m = {"accel_sprung_mps2": "az", "speed_kmh": "v"}   # names that declare no unit
    with pytest.raises(InputError, match="cannot tell g from m/s"):
        logger.read_logger(path, m)
    rec = logger.read_logger(path, m, accel_units="g", speed_units="mps")
    assert np.max(np.abs(rec.channels["accel_sprung_mps2"] - body)) < 1e-6  # unchanged: no gravity
    np.testing.assert_allclose(rec.speed_kmh, 72.0)
    kept = logger.read_logger(path, m, accel_units="g", speed_units="kmh", gravity="keep")
    assert "gravity='keep'" in " ".join(kept.notes)
    removed = logger.read_logger(path, m, accel_units="g", speed_units="kmh", gravity="remove")
    assert abs(removed.channels["accel_sprung_mps2"].mean()) < 1e-12


def test_rate_outside_range_is_a_warning(tmp_path):
    t, v, _, body, _ = truth(20.0, 20.0)
    path = write_csv(tmp_path / "slow.csv", {"time_s": t, "az": 1 + body / G,
                                            "speed_kmh": 3.6 * v})
    with pytest.warns(logger.LoggerWarning, match="20 Hz is outside 50-1000 Hz"):
        rec = logger.read_logger(path, {"accel_sprung_mps2": "az"})
    assert "outside 50-1000 Hz (warning)" in rec.notes[0]


def one_line(exc, path):
    message = str(exc.value)
    assert "\n" not in message and str(path) in message
    return message


def test_missing_mapped_column(logger_file):
    with pytest.raises(InputError) as exc:
        logger.read_logger(logger_file, {**MAPPING, "accel_sprung_mps2": "acc_z"})
    message = one_line(exc, logger_file)
    assert "'acc_z' (for accel_sprung_mps2) not in the file" in message
    assert "found t, az_body, az_axle, gps_speed, gps_lat, gps_lon" in message
    with pytest.raises(InputError, match="unknown roadpipe name"):
        logger.read_logger(logger_file, {"az": "az_body"})


def test_required_column_not_found(logger_file):
    with pytest.raises(InputError) as exc:
        logger.read_logger(logger_file)  # no mapping: none of roadpipe's names is there
    message = one_line(exc, logger_file)
    assert "no column for time_s" in message and "found t, az_body" in message


def test_non_numeric_cell(tmp_path):
    cols = logger_columns()
    lines = write_csv(tmp_path / "x.csv", cols).read_text().splitlines()
    cells = lines[101].split(",")
    cells[1] = "ERR"
    lines[101] = ",".join(cells)
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as exc:
        logger.read_logger(path, MAPPING)
    assert "line 102, column 'az_body' (accel_sprung_mps2): 'ERR' is not a number" in one_line(exc, path)
    cells[1] = ""  # an empty acceleration cell is not a GPS gap
    lines[101] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="line 102, column 'az_body' .*empty cell"):
        logger.read_logger(path, MAPPING)


def test_time_not_increasing(tmp_path):
    cols = logger_columns()
    cols["t"] = cols["t"].copy()
    cols["t"][500] = cols["t"][499]  # sample 500 is line 503 (a comment, the header)
    path = write_csv(tmp_path / "t.csv", cols)
    with pytest.raises(InputError) as exc:
        logger.read_logger(path, MAPPING)
    assert "time column 't' does not increase strictly (line 503" in one_line(exc, path)


def test_gps_gap_too_long(tmp_path):
    """A 3 s GPS gap is bridged by the track (fixes at its ends) with a warning; a 15 s gap
    is bridged and masked, not refused."""
    path = write_csv(tmp_path / "tunnel.csv", logger_columns(gap=(30.0, 33.0)))
    rec = readers.record_from_logger(logger.read_logger(path, MAPPING), list(logger.ACCEL_NAMES))
    message = " | ".join(rec.warnings)
    assert "speed_kmh has a gap of 3 s from t = 30 s to 33 s" in message
    assert "by the GPS track" in message and "uncertain by up to" in message
    assert not rec.masked
    path = write_csv(tmp_path / "long.csv", logger_columns(gap=(30.0, 45.0)))
    rec = readers.record_from_logger(logger.read_logger(path, MAPPING), list(logger.ACCEL_NAMES))
    assert len(rec.masked) == 1 and "speed gap of 15 s" in rec.masked[0]["reason"]
    assert rec.masked[0]["end_m"] - rec.masked[0]["start_m"] == pytest.approx(15 * 15.0, rel=0.05)


def test_ambiguous_speed_units(tmp_path):
    t, v, _, body, _ = truth(20.0, 100.0)
    path = write_csv(tmp_path / "speed.csv", {"time_s": t, "az": 1 + body / G,
                                             "v": v})  # m/s, no reference
    m = {"accel_sprung_mps2": "az", "speed_kmh": "v"}
    with pytest.raises(InputError) as exc:
        logger.read_logger(path, m)
    assert "cannot tell whether the speed column is in km/h or m/s" in one_line(exc, path)
    # a column named speed_kmh is km/h by its name; with a reference the data must agree
    own = write_csv(tmp_path / "own.csv", {"time_s": t, "az": 1 + body / G, "speed_kmh": v,
                                           "distance_m": truth(20.0, 100.0)[2]})
    with pytest.raises(InputError, match="column speed_kmh is named in km/h .* in m/s"):
        logger.read_logger(own, {"accel_sprung_mps2": "az"})
    # with a distance column the integral decides
    path2 = write_csv(tmp_path / "speed2.csv", {"time_s": t, "az": 1 + body / G,
                                               "v": v, "odo": truth(20.0, 100.0)[2]})
    rec = logger.read_logger(path2, {**m, "distance_m": "odo"})
    assert rec.source["speed_units"] == "mps" and "distance_m column" in " ".join(rec.notes)
    np.testing.assert_allclose(rec.distance_m, truth(20.0, 100.0)[2], atol=1e-6)
    # a distance that matches neither reading is refused
    path3 = write_csv(tmp_path / "speed3.csv", {"time_s": t, "az": 1 + body / G,
                                               "v": v, "odo": 2 * truth(20.0, 100.0)[2]})
    with pytest.raises(InputError, match="neither within 25 %"):
        logger.read_logger(path3, {**m, "distance_m": "odo"})


def test_ambiguous_gravity_level(tmp_path):
    t, v, _, body, _ = truth(10.0, 100.0)
    path = write_csv(tmp_path / "tilt.csv", {"time_s": t, "accel_sprung_mps2": 5.0 + body,
                                            "speed_kmh": 3.6 * v})
    with pytest.raises(InputError) as exc:
        logger.read_logger(path, accel_units="mps2")
    assert "mean 5 m/s^2 is neither ~0 nor ~9.81" in one_line(exc, path)


def write_netcdf(path, cols, units):
    import xarray as xr

    ds = xr.Dataset({k: ("sample", np.asarray(v, dtype=float), {"units": units[k]} if k in units else {})
                     for k, v in cols.items()})
    ds["matrix"] = (("sample", "axis"), np.zeros((len(cols["t"]), 3)))  # not mapped: ignored
    ds.to_netcdf(path, engine="h5netcdf")
    return path


def test_netcdf_input(tmp_path):
    cols = logger_columns()
    t, v, x, body, axle = truth()
    path = write_netcdf(tmp_path / "drive.nc", cols, {"az_body": "g", "az_axle": "g"})
    rec = logger.read_logger(path, MAPPING)
    assert rec.source["format"] == "netCDF4/HDF5"
    assert "the file's units attribute" in " ".join(rec.notes)
    assert np.max(np.abs(rec.channels["accel_sprung_mps2"] - (body - body.mean()))) < 1e-9
    assert np.max(np.abs(rec.speed_kmh[t <= 59.8] - 3.6 * v[t <= 59.8])) < 0.1
    assert rec.source["speed_units"] == "mps"
    # a declared speed unit is used as is
    path2 = write_netcdf(tmp_path / "drive2.nc", {**cols, "gps_speed": 3.6 * cols["gps_speed"]},
                         {"gps_speed": "km/h"})
    rec2 = logger.read_logger(path2, MAPPING)
    assert rec2.source["speed_units"] == "kmh"
    np.testing.assert_allclose(rec2.speed_kmh, rec.speed_kmh, rtol=1e-12)
    with pytest.raises(InputError, match="'matrix' .* are not 1-D"):
        logger.read_logger(path, {**MAPPING, "distance_m": "matrix"})
    with pytest.raises(InputError, match="'acc' \\(for accel_sprung_mps2\\) not in the file; found t"):
        logger.read_logger(path, {**MAPPING, "accel_sprung_mps2": "acc"})


def test_to_csv_round_trip(logger_file, tmp_path):
    rec = logger.read_logger(logger_file, MAPPING)
    out = rec.to_csv(tmp_path / "normalised.csv")
    back = readers.read_record(out, list(logger.ACCEL_NAMES), per_sample_speed=True)
    assert back.source["distance_from"].startswith("time_s x speed")
    # stationed by the GPS track, as the in-memory route stations the logger record
    direct = readers.record_from_logger(rec, list(logger.ACCEL_NAMES), per_sample_speed=True)
    np.testing.assert_allclose(back.distance_m, direct.distance_m, atol=1e-3)
    np.testing.assert_allclose(back.sample_speed_kmh, direct.sample_speed_kmh, rtol=1e-6)
    for name in logger.ACCEL_NAMES:
        np.testing.assert_allclose(back.channels[name], rec.channels[name], atol=1e-8)
    # and read_logger reads its own output back to the same record
    again = logger.read_logger(out)
    np.testing.assert_allclose(again.lat, rec.lat, atol=1e-9, equal_nan=True)
    assert again.source["speed_units"] == "kmh" and again.source["accel_units"] == "mps2"
    np.testing.assert_allclose(again.distance_m, rec.distance_m, atol=1e-3)


def test_record_from_logger_is_read_record_of_to_csv(logger_file, tmp_path):
    """The survey's in-memory route (record_from_logger) gives read_record's record of the
    normalised CSV, up to that file's 9-10 digits; its source carries the reader's notes."""
    rec = logger.read_logger(logger_file, MAPPING)
    chans = list(logger.ACCEL_NAMES)
    via_file = readers.read_record(rec.to_csv(tmp_path / "n.csv"), chans, per_sample_speed=True)
    direct = readers.record_from_logger(rec, chans, per_sample_speed=True)
    np.testing.assert_allclose(direct.distance_m, via_file.distance_m, rtol=0, atol=1e-6)
    np.testing.assert_allclose(direct.sample_speed_kmh, via_file.sample_speed_kmh, rtol=1e-8)
    for name in chans:
        np.testing.assert_allclose(direct.channels[name], via_file.channels[name], atol=1e-8)
    assert direct.speed_kmh == pytest.approx(via_file.speed_kmh, rel=1e-9)
    assert direct.source["distance_from"] == via_file.source["distance_from"]
    assert direct.source["input_file"] == str(logger_file)
    assert direct.source["input_sha256"] == rec.source["sha256"]
    assert direct.source["logger_notes"] == rec.notes
    with pytest.raises(InputError, match="no accel_front_axle_mps2 in the logger record"):
        readers.record_from_logger(
            logger.read_logger(logger_file, {k: v for k, v in MAPPING.items()
                                             if k != "accel_front_axle_mps2"}), chans)


def test_fast_csv_path_equals_the_row_loop(logger_file, monkeypatch):
    """The Arrow path of :func:`roadpipe.io.read_table` reads exactly what its row loop reads
    (both round decimal text to the nearest double); a file it does not take clean goes to
    the row loop, which names the bad line."""
    from roadpipe import io

    cols = list(MAPPING.values())
    gappy = [MAPPING[n] for n in logger.GAPPY if n in MAPPING]
    text = io._csv_text(logger_file)
    header = io._header_cells(next(ln for ln in text.splitlines()
                                   if ln.strip() and not ln.startswith("#")))
    fast = io._csv_fast(logger_file, text, header, cols, gappy, None)
    assert fast is not None   # comment line, gaps, quotes-free: the fast path takes it
    slow = io._csv_rows(logger_file, text, header, cols, gappy, None)
    for name in cols:
        np.testing.assert_array_equal(fast[0][name], slow[name])
    table = io.read_table(logger_file, cols, gappy)
    assert table.where(5) == "line 8"   # comment + header: data row 5 on line 8
    lines = logger_file.read_text().splitlines()
    for bad, why in ((lines[10] + ",1", "has 7 fields, the header 6"),
                     (lines[10].replace(lines[10].split(",")[1], "inf", 1), "is not finite"),
                     (lines[10].replace(lines[10].split(",")[1], "", 1), "empty cell"),
                     (lines[10] + " # note", "is not a number")):
        text = "\n".join(lines[:10] + [bad] + lines[11:]) + "\n"
        logger_file.write_text(text)
        assert io._csv_fast(logger_file, io._csv_text(logger_file), header, cols, gappy,
                            None) is None
        with pytest.raises(InputError, match=f"line 11, .*{why}|line 11 {why}"):
            logger.read_logger(logger_file, MAPPING)


def test_netcdf3_with_datetime_time(tmp_path):
    """A classic netCDF3 file whose time is a CF datetime: seconds from its first value."""
    import xarray as xr

    t, v, x, body, _ = truth(20.0, 100.0)
    stamps = np.datetime64("2026-03-01T08:00:00", "ns") + (t * 1e9).astype("timedelta64[ns]")
    ds = xr.Dataset({"az": ("n", G + body, {"units": "m/s2"}), "v": ("n", 3.6 * v),
                     "time": ("n", stamps)})
    path = tmp_path / "classic.nc"
    ds.to_netcdf(path, engine="scipy", encoding={"time": {
        "units": "seconds since 2026-03-01 08:00:00", "dtype": "float64"}})
    rec = logger.read_logger(path, {"time_s": "time", "accel_sprung_mps2": "az", "speed_kmh": "v"})
    assert rec.source["format"] == "netCDF3"
    np.testing.assert_allclose(rec.time_s, t, atol=1e-9)
    assert np.max(np.abs(rec.channels["accel_sprung_mps2"] - (body - body.mean()))) < 1e-9
    assert rec.source["speed_units"] == "kmh"  # maximum 61 > 40


def test_lat_without_lon(tmp_path):
    cols = logger_columns()
    del cols["gps_lon"]
    path = write_csv(tmp_path / "half.csv", cols)
    with pytest.raises(InputError, match="lat without lon"):
        logger.read_logger(path, {k: c for k, c in MAPPING.items() if k != "lon"})
