"""A logger's time column of ISO-8601 date-times (roadpipe.reconstruction.units.timestamp_seconds):
read by the one table reader for the survey's logger files (read_logger) and the command's
records (read_record), seconds from the first row; epoch seconds unchanged; a mixed or
invalid column refused in one line naming the row."""
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np
import pytest
import yaml

from roadpipe import io
from roadpipe.io import InputError
from roadpipe.reconstruction import logger, readers

ROOT = Path(__file__).resolve().parents[1]
CFG = yaml.safe_load((ROOT / "config" / "survey.yaml").read_text())
MAPPING = CFG["logger"]["mapping"]
BASE = datetime(2026, 12, 21, 10, 15, 30, 125000, tzinfo=timezone(timedelta(hours=2)))


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    """The example's calibration run (300 m) as its logger writes it: t_s in epoch-like
    seconds, IMU in g with gravity, GPS speed in m/s with gaps, lat/lon."""
    from roadpipe.applications import survey_example

    d = tmp_path_factory.mktemp("timestamps")
    cfg = yaml.safe_load((ROOT / "config" / "survey.yaml").read_text())
    cfg["calibration"]["length_m"] = 300.0
    survey_example.calibration_files(cfg, survey_example.true_vehicle(cfg), d / "run.csv",
                                     d / "profile.csv")
    return d / "run.csv"


def _restamp(src: Path, dst: Path, stamp, column: str = "t_s", rows=None) -> Path:
    """``src`` with its time column rewritten by ``stamp(seconds from the first row, row)``."""
    lines = src.read_text().splitlines()
    head = lines[0].split(",")
    i = head.index(column)
    t0 = float(lines[1].split(",")[i])
    out = [lines[0]]
    for k, line in enumerate(lines[1:]):
        cells = line.split(",")
        cells[i] = stamp(float(cells[i]) - t0, k)
        out.append(",".join(cells))
    dst.write_text("\n".join(out) + "\n")
    return dst


def _iso(dt: datetime, spec: str = "microseconds") -> str:
    return dt.isoformat(timespec=spec).replace("+00:00", "Z")


def test_iso_stamps_read_as_seconds_from_the_first_row(logged, tmp_path):
    """Z, +02:00, no zone, and a daylight-saving change of offset inside the record: the same
    record as the numeric time column (to the 1e-4 s of its text), the note saying how."""
    ref = logger.read_logger(logged, MAPPING)
    t_ref = ref.time_s - ref.time_s[0]
    half = ref.time_s.size // 2
    cases = {
        "z": lambda s, k: _iso((BASE + timedelta(seconds=s)).astimezone(timezone.utc), "milliseconds"),
        "offset": lambda s, k: _iso(BASE + timedelta(seconds=s)),
        "naive": lambda s, k: _iso((BASE + timedelta(seconds=s)).replace(tzinfo=None)),
        # the same instants written at +03:00 from the middle row on (a clock change)
        "dst": lambda s, k: _iso((BASE + timedelta(seconds=s)).astimezone(
            timezone(timedelta(hours=2 if k < half else 3)))),
    }
    says = {"z": "UTC offset Z", "offset": "UTC offset +02:00", "naive": "no zone",
            "dst": "UTC offsets +02:00, +03:00 (changing inside the record"}
    for name, stamp in cases.items():
        rec = logger.read_logger(_restamp(logged, tmp_path / f"{name}.csv", stamp), MAPPING)
        err = float(np.max(np.abs((rec.time_s - rec.time_s[0]) - t_ref)))
        assert err < 1e-9, (name, err)
        assert np.allclose(rec.distance_m, ref.distance_m, rtol=0, atol=1e-6), name
        note = [n for n in rec.notes if "ISO-8601" in n]
        assert len(note) == 1 and says[name] in note[0], (name, rec.notes)
        print(f"{name}: |t - t_numeric| <= {err:.2g} s; {note[0]}")


def test_read_record_takes_iso_stamps(tmp_path):
    """roadpipe reconstruct's reader (read_record): a time_s column of date-times gives the
    record of the same times in seconds; epoch seconds still work."""
    n, rate = 4000, 200.0
    t = np.arange(n) / rate
    rng = np.random.default_rng(4)
    cols = {"time_s": 1.8e9 + t, "speed_kmh": np.full(n, 50.0),
            "accel_sprung_mps2": rng.normal(0, 0.8, n), "accel_front_axle_mps2": rng.normal(0, 3.0, n)}
    epoch = io.write_csv_columns(tmp_path / "epoch.csv", cols, fmt="%.6f")
    stamped = _restamp(epoch, tmp_path / "iso.csv",
                       lambda s, k: _iso(datetime(2026, 12, 21, 8, 0, tzinfo=timezone.utc)
                                         + timedelta(microseconds=round(1e6 * k / rate))),
                       column="time_s")
    channels = ["accel_sprung_mps2", "accel_front_axle_mps2"]
    a = readers.read_record(epoch, channels, per_sample_speed=True)
    b = readers.read_record(stamped, channels, per_sample_speed=True)
    # epoch seconds near 1.8e9 are doubles 2.4e-7 s apart: 3.3e-6 m at 50 km/h
    assert np.allclose(a.distance_m - a.distance_m[0], b.distance_m - b.distance_m[0],
                       rtol=0, atol=1e-5)
    assert any("ISO-8601" in u for u in b.source["units"]), b.source["units"]
    assert not any("ISO-8601" in u for u in a.source["units"])
    with pytest.raises(InputError, match="carry their own unit; --time-units 'ms' does not apply"):
        readers.read_record(stamped, channels, units={"time_units": "ms"})


def test_mixed_or_invalid_stamps_refused_naming_the_row(logged, tmp_path):
    """One line naming the file, the row (its line) and what is wrong."""
    def at(row, text):
        return lambda s, k: text if k == row else _iso(BASE + timedelta(seconds=s))

    for name, stamp, says in (
            ("naive_in_zoned", at(7, "2026-12-21T10:15:30.160"),
             ["line 9, time column 't_s'", "has no UTC offset but the first row",
              "give every row a zone (Z or +hh:mm) or none"]),
            ("number_in_stamps", at(3, "1766304930.14"),
             ["line 5, time column 't_s'", "'1766304930.14' is a number among ISO-8601 date-times"]),
            ("garbage", at(12, "2026-12-21T25:99:00Z"),
             ["line 14", "'2026-12-21T25:99:00Z' is neither a number nor an ISO-8601 date-time"]),
            ("empty", at(20, ""), ["line 22", "is an empty cell among ISO-8601 date-times"]),
            ("backwards", at(30, _iso(BASE)),
             ["does not increase strictly (line 32: '2026-12-21T10:15:30.125000+02:00' after"])):
        path = _restamp(logged, tmp_path / f"{name}.csv", stamp)
        with pytest.raises(InputError) as exc:
            logger.read_logger(path, MAPPING)
        msg = str(exc.value)
        assert "\n" not in msg and msg.startswith(str(path)), msg
        for s in says:
            assert s in msg, (name, s, msg)
    # a number first, then a date-time: the numeric column's own message
    path = _restamp(logged, tmp_path / "stamp_in_numbers.csv",
                    lambda s, k: _iso(BASE) if k == 5 else f"{100 + s:.4f}")
    with pytest.raises(InputError, match=r"line 7, column 't_s' \(time_s\): '2026-12-21T10:15:30.125000"
                                         r"\+02:00' is not a number"):
        logger.read_logger(path, MAPPING)


def test_both_csv_paths_keep_the_stamps_as_text(tmp_path):
    """Arrow's fast path and the row loop (taken here for a '#' inside a data line) return the
    same stamps, quoted or not, and the same numbers."""
    stamps = [_iso(BASE + timedelta(seconds=k / 100)) for k in range(50)]
    clean = tmp_path / "clean.csv"
    clean.write_text("t,a,note\n" + "".join(f'"{s}",{k * 0.5},x\n' for k, s in enumerate(stamps)))
    padded = tmp_path / "padded.csv"
    padded.write_text("t,a,note\n" + "".join(f"{s},{k * 0.5}," + ("lap #2\n" if k == 7 else "x\n")
                                             for k, s in enumerate(stamps)))
    text = io._csv_text(padded)
    assert io._csv_fast(padded, text, ["t", "a", "note"], ["t", "a"], (), None, ("t",)) is None
    for path in (clean, padded):
        table = io.read_table(path, ["t", "a"], timestamps=("t",))
        assert list(table.strings["t"]) == stamps and "t" not in table.columns, path
        assert np.array_equal(table.columns["a"], 0.5 * np.arange(50)), path
    numeric = io.read_table(padded, ["a"], timestamps=("a",))
    assert numeric.strings == {} and numeric.columns["a"][7] == 3.5
