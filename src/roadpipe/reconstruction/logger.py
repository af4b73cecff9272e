"""Logger files as they come: one reader that normalises them for ``roadpipe reconstruct``.

A fleet's data logger writes what it writes: its own column names, accelerations in g or
m/s^2 with or without gravity, a GPS speed in km/h or m/s at 1-10 Hz beside a 50-1000 Hz
IMU (empty cells on the rows without a fix), perhaps ``lat``/``lon``. :func:`read_logger`
reads such a file (CSV or netCDF), decides what it holds by the rules below, says in
``notes`` what it decided, and returns a :class:`LoggerRecord` in roadpipe's units
(time [s], speed [km/h], accelerations [m/s^2] without gravity, distance [m]).
:meth:`LoggerRecord.to_csv` writes the layout :func:`roadpipe.reconstruction.readers.read_record`
reads, so ``roadpipe reconstruct`` consumes a normalised logger file unchanged.

Formats
    CSV with a header row (``#`` comment lines and blank lines ignored; line numbers in
    messages are the file's own) or netCDF (HDF5-based netCDF4 or classic netCDF3, told
    apart by the file's first bytes): 1-D numeric variables on one dimension. A
    ``time_s`` variable decoded by xarray as datetimes counts seconds from its first value,
    and so does a time column of ISO-8601 date-times (``2026-12-21T10:15:30.125Z``, with an
    offset or without a zone; :func:`roadpipe.reconstruction.units.timestamp_seconds`).

Column mapping
    ``mapping = {roadpipe name: file column}`` for the names of :data:`NAMES`; a name not
    mapped is looked up under its own name. A mapped column missing from the file is one
    error naming it and listing the columns found. Needed: ``time_s``, at least one of
    :data:`ACCEL_NAMES`, and ``speed_kmh`` or ``distance_m``. Empty (or ``nan``) cells are
    allowed only in ``speed_kmh``, ``lat``, ``lon`` (the rows without a GPS fix).

Sampling
    The IMU rate is 1 / median step of ``time_s``; outside 50-1000 Hz is a
    :class:`LoggerWarning` (and a note), not an error. ``time_s`` must increase strictly.

Units are decided by the one set of rules every reader uses,
:mod:`roadpipe.reconstruction.units` (summarised here). A column under roadpipe's own name
(not mapped from another) declares its unit by that name (``time_s``: s, ``speed_kmh``: km/h,
``accel_*_mps2``: m/s^2), as a netCDF ``units`` attribute does; data that refute a
declaration are refused with the evidence. Time (``time_units``: "auto", "s", "ms", "us",
"ns"): the unit giving a sampling rate of 5 Hz-100 kHz; a step over 10 median steps is a hole
(refused).

Acceleration units (``accel_units``: "auto", "g", "mps2"), the first rule that applies:

1. forced by the argument;
2. declared by a netCDF ``units`` attribute the reader recognises (:data:`G_UNITS`,
   :data:`MPS2_UNITS`) — all accelerometer channels must agree;
3. the gravity level: a channel whose mean |m| lies in 0.8-1.2 is in g with gravity, in
   7.8-11.8 in m/s^2 with gravity (:data:`GRAVITY_BAND_G`, :data:`GRAVITY_BAND_MPS2`);
4. the magnitude, for channels without a gravity level: the rms r of the channel about its
   mean must be plausible for that sensor (:data:`PLAUSIBLE_RMS_MPS2`: body 0.05-20 m/s^2,
   axle 0.3-50 m/s^2); "mps2" is plausible when r is in the range, "g" when 9.80665 r is.
   Exactly one plausible: that unit. Both (r in 0.05-0.51 for the body, 0.3-5.1 for an
   axle: most gravity-free records) or neither: **refused** as ambiguous — scale alone
   cannot tell g from m/s^2 there (the factor 9.81 is smaller than the spread of road
   roughness x speed).

   Channels giving different definite verdicts are refused. Channels are converted to
   m/s^2 with g = 9.80665 m/s^2.

Gravity (``gravity``: "auto", "remove", "keep"), per channel, on the mean m in m/s^2:

- "auto": 7.8 <= |m| <= 11.8 -> gravity present: the record's mean is subtracted (static
  gravity plus the sensor's offset; the note gives m, its difference from 9.80665 and how
  much the mean of each tenth of the record differs — a slowly varying offset, tilt or
  temperature drift, would need a high-pass, which is not applied); |m| < 1 -> no gravity,
  the channel is left unchanged (the note gives its mean); anything else -> **refused** (a
  static level that is neither ~0 nor ~1 g: a tilted or mis-scaled sensor).
- "remove": the record's mean is subtracted whatever it is; "keep": nothing is changed.

A negative gravity level (sensor axis pointing down) is noted, the sign is not changed.

Speed units (``speed_units``: "auto", "kmh", "mps"), the first rule that applies:

1. forced; 2. a recognised netCDF ``units`` attribute (:data:`KMH_UNITS`, :data:`MPS_UNITS`);
3. a reference distance: the ``distance_m`` column's span, or the GPS track (great-circle
   length along the fixes of ``lat``/``lon``, between the first and last fix), if it is at
   least :data:`MIN_REFERENCE_M` long. The speed integrated over the same time span read as
   km/h and as m/s (they differ by 3.6): the one within :data:`SPEED_REFERENCE_TOLERANCE`
   (25 %) of the reference is taken; neither -> **refused** (inconsistent);
4. without a reference, the maximum: above :data:`MAX_SPEED_MPS` (40; 144 km/h as m/s) the
   column is km/h; at or below it **refused** (30 km/h and 30 m/s are both road speeds).

Speed gaps: :func:`roadpipe.reconstruction.readers.fill_speed_gaps` (linear in time between GPS
values, the nearest value held at the ends; no gap is refused: the rows with a logged speed
are kept in ``speed_given``, and :func:`roadpipe.reconstruction.readers.record_from_logger`
bridges the gaps by the GPS track where it can and masks those longer than
:data:`roadpipe.reconstruction.readers.MAX_SPEED_GAP_S`, as ``read_record`` does). A stop (speed 0) is allowed; a
negative speed is an error. Without a speed column the speed is the gradient of
``distance_m`` over time. ``lat``/``lon``: a fix is a row with both; the rows between
fixes are interpolated linearly in time, those before the first or after the last fix stay
NaN. Distance: the ``distance_m`` column when there is one (non-decreasing), else the
speed integrated by :func:`roadpipe.physics.sampling.distance_from_speed` from 0.

Every refusal is one :class:`roadpipe.io.InputError` line naming the file and the problem.

Imports: numpy and the standard library at import time; xarray inside the netCDF reader.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from roadpipe import io
from roadpipe.io import InputError
from roadpipe.io import atomic_path
from roadpipe.physics import sampling
from roadpipe.reconstruction import units
from roadpipe.reconstruction.readers import fill_speed_gaps
from roadpipe.reconstruction.units import (  # noqa: F401  (the rules' constants, re-exported)
    ACCEL_NAMES, ACCEL_UNIT_CHOICES, EARTH_RADIUS_M, G_UNITS, GRAVITY_BAND_G, GRAVITY_BAND_MPS2,
    GRAVITY_CHOICES, KMH_UNITS, MAX_SPEED_MPS, MIN_REFERENCE_M, MPS2_UNITS, MPS_UNITS,
    NO_GRAVITY_MPS2, PLAUSIBLE_RMS_MPS2, SPEED_REFERENCE_TOLERANCE, SPEED_UNIT_CHOICES,
    STANDARD_GRAVITY, TIME_UNIT_CHOICES)

#: roadpipe names a mapping may map (file columns are looked up by these when not mapped).
NAMES = ("time_s", "speed_kmh", *ACCEL_NAMES, "lat", "lon", "distance_m")
#: Columns that may be empty or NaN on some rows (no GPS fix there).
GAPPY = ("speed_kmh", "lat", "lon")
#: IMU sampling rates outside this range [Hz] get a warning.
RATE_RANGE_HZ = (50.0, 1000.0)


class LoggerWarning(UserWarning):
    """A logger file outside the expected ranges that is still read (e.g. its IMU rate)."""


@dataclass
class LoggerRecord:
    """A logger file normalised to roadpipe's units.

    Attributes
    ----------
    time_s : ndarray, shape (N,)
        Sample times [s], strictly increasing (as logged).
    speed_kmh : ndarray, shape (N,)
        Speed at every sample [km/h], >= 0, GPS gaps interpolated.
    channels : dict of str to ndarray
        Vertical accelerations [m/s^2] (gravity removed unless ``gravity="keep"``), keyed by
        :data:`ACCEL_NAMES`.
    lat, lon : ndarray or None
        Position [degrees], interpolated between fixes; NaN before the first / after the
        last fix; None without lat/lon columns.
    distance_m : ndarray, shape (N,)
        Travelled distance [m], non-decreasing: the ``distance_m`` column, else the integral
        of the speed (not yet stationed by the GPS track:
        :func:`roadpipe.reconstruction.readers.record_from_logger` does that).
    notes : list of str
        What was assumed and done (units, gravity, gaps, rate), one sentence each.
    source : dict
        ``file``, ``sha256``, ``format``, ``mapping`` (roadpipe name -> file column used),
        ``rate_hz`` and the decisions (``accel_units``, ``speed_units``, ``gravity``).
    """

    time_s: np.ndarray
    speed_kmh: np.ndarray
    channels: dict
    lat: np.ndarray | None
    lon: np.ndarray | None
    distance_m: np.ndarray
    notes: list = field(default_factory=list)
    source: dict = field(default_factory=dict)
    #: rows with a logged speed value (bool, shape (N,)); None: every row (or no speed column)
    speed_given: np.ndarray | None = None
    #: rows with a lat/lon fix (bool, shape (N,)); None without lat/lon
    fix: np.ndarray | None = None

    def to_csv(self, path) -> Path:
        """Write the record as the CSV ``roadpipe reconstruct`` reads, atomically.

        Columns: ``time_s, speed_kmh`` (``nan`` on the rows without a logged speed, which
        ``read_record`` bridges as the logger's reader did), the accelerations,
        ``distance_m`` (and ``lat, lon`` when present, ``nan`` where there is no fix; the
        record is stationed by them). The
        notes and the source file go first as ``#`` comment lines. ``read_record`` takes
        such a file as time-logged: its distance is the integral of ``speed_kmh`` from the
        first ``distance_m`` value (equal to ``distance_m`` unless that came from the file).
        """
        speed = self.speed_kmh if self.speed_given is None else np.where(
            self.speed_given, self.speed_kmh, np.nan)
        cols = {"time_s": self.time_s, "speed_kmh": speed, **self.channels,
                "distance_m": self.distance_m}
        fmts = ["%.12g", "%.9g", *["%.9g"] * len(self.channels), "%.10g"]
        if self.lat is not None:
            fix = np.isfinite(self.lat) if self.fix is None else self.fix
            cols.update(lat=np.where(fix, self.lat, np.nan), lon=np.where(fix, self.lon, np.nan))
            fmts += ["%.10f", "%.10f"]
        comments = [f"# normalised by roadpipe.reconstruction.logger.read_logger from {self.source.get('file')} "
                    f"(sha256 {self.source.get('sha256')})"]
        comments += ["# " + " ".join(str(n).split()) for n in self.notes]
        data = np.column_stack([np.asarray(v, dtype=float) for v in cols.values()])
        path = Path(path)
        with atomic_path(path) as tmp:
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write("\n".join(comments) + "\n")
                np.savetxt(fh, data, delimiter=",", header=",".join(cols), comments="", fmt=fmts)
        return path


# ----------------------------------------------------------------------------- reading
def _error(path, message: str):
    return InputError(f"{path}: {' '.join(str(message).split())}")


def _resolve(path: Path, found: list[str], mapping: dict) -> dict[str, str]:
    """roadpipe name -> file column, for the names present; errors for missing mapped ones."""
    missing = [f"{col!r} (for {name})" for name, col in mapping.items() if col not in found]
    if missing:
        raise _error(path, f"mapped column(s) {', '.join(missing)} not in the file; "
                           f"found {', '.join(found) or 'none'}")
    used = {name: mapping.get(name, name) for name in NAMES}
    return {name: col for name, col in used.items() if col in found}


def _read_table(path: Path, wanted, used: dict, mapping: dict) -> "io.Table":
    """:func:`roadpipe.io.read_table` of a logger file: the gappy columns are those mapped
    from :data:`GAPPY`, messages name the roadpipe name beside the file's column; an unmapped
    ``time_s`` absent from a netCDF file is its time coordinate, found by its units."""
    class _Gappy:   # resolved once the header is known (``used`` is filled by ``wanted``)
        def __contains__(self, col):
            return any(used.get(n) == col for n in GAPPY)

        def __iter__(self):
            return iter([used[n] for n in GAPPY if n in used])

    class _Labels(dict):
        def get(self, col, default=None):
            return next((n for n, c in used.items() if c == col), default)

    class _Time:   # the time column may hold ISO-8601 date-times
        def __contains__(self, col):
            return used.get("time_s") == col

    roles = {} if "time_s" in mapping else {"time_s": "time"}
    table = io.read_table(path, wanted, gappy=_Gappy(), labels=_Labels(), roles=roles,
                          timestamps=_Time())
    for role in table.roles or {}:   # the time coordinate found by its units
        used[role] = role
    return table


def _check_mapping(mapping) -> dict:
    mapping = dict(mapping or {})
    bad = [k for k in mapping if k not in NAMES]
    if bad:
        raise InputError(f"logger mapping: unknown roadpipe name(s) {', '.join(map(repr, bad))}; "
                         f"known: {', '.join(NAMES)}")
    nonstr = [k for k, v in mapping.items() if not isinstance(v, str) or not v.strip()]
    if nonstr:
        raise InputError(f"logger mapping: the column for {', '.join(nonstr)} must be a "
                         "non-empty string")
    return {k: v.strip() for k, v in mapping.items()}


def _interpolate_fixes(path, t, lat, lon, notes: list):
    """lat/lon interpolated linearly in time between fixes (NaN outside); the fix indices."""
    if (lat is None) != (lon is None):
        raise _error(path, f"{'lat' if lon is None else 'lon'} without "
                           f"{'lon' if lon is None else 'lat'}: give both or neither")
    if lat is None:
        return None, None, None
    fix = np.isfinite(lat) & np.isfinite(lon)
    idx = np.flatnonzero(fix)
    if idx.size == 0:
        notes.append("lat/lon: no row has a fix; kept as NaN")
        return np.full(t.size, np.nan), np.full(t.size, np.nan), None
    for name, a, lim in (("lat", lat, 90.0), ("lon", lon, 180.0)):
        bad = np.abs(a[idx]) > lim
        if bad.any():
            raise _error(path, f"{name} {a[idx][bad][0]:g} is outside +-{lim:g} degrees "
                               f"(sample {int(idx[bad][0])})")
    out = []
    for a in (lat, lon):
        b = np.full(t.size, np.nan)
        inside = slice(idx[0], idx[-1] + 1)
        b[inside] = np.interp(t[inside], t[idx], a[idx])
        out.append(b)
    gaps = np.diff(t[idx]) if idx.size > 1 else np.array([0.0])
    notes.append(f"lat/lon: {idx.size} fixes (median {np.median(gaps):.3g} s apart, longest gap "
                 f"{gaps.max():.3g} s), interpolated linearly in time between them; "
                 f"{idx[0] + t.size - 1 - idx[-1]} row(s) before the first / after the last fix "
                 "left NaN")
    return out[0], out[1], (idx, lat, lon)


def read_logger(path, mapping=None, *, accel_units: str = "auto", speed_units: str = "auto",
                gravity: str = "auto", time_units: str = "auto") -> LoggerRecord:
    """Read a logger file as it comes (CSV or netCDF) and normalise it.

    One function because one pass over a logger file's columns, deciding units and gaps from
    the data; each message names the line.

    Parameters
    ----------
    path : path-like
        The logger file.
    mapping : dict, optional
        ``{roadpipe name: file column}`` for names of :data:`NAMES`; unmapped names are looked
        up under their own name.
    accel_units : {"auto", "g", "mps2"}
        Unit of the accelerometer channels; "auto" decides (module docstring).
    speed_units : {"auto", "kmh", "mps"}
        Unit of the speed column; "auto" decides.
    gravity : {"auto", "remove", "keep"}
        "auto" subtracts the record mean of a channel at the gravity level (7.8-11.8 m/s^2),
        leaves a channel with |mean| < 1 m/s^2, refuses other levels.
    time_units : {"auto", "s", "ms", "us", "ns"}
        Unit of the time column; "auto" decides (:func:`roadpipe.reconstruction.units.time_unit`).

    Returns
    -------
    LoggerRecord

    Raises
    ------
    roadpipe.io.InputError
        One line naming the file and the problem: missing file or mapped column, non-numeric
        or non-finite cells, time not strictly increasing, negative speed, ambiguous units or
        gravity level (unless forced), lat/lon out of range.
    """
    for arg, value, choices in (("accel_units", accel_units, ACCEL_UNIT_CHOICES),
                                ("speed_units", speed_units, SPEED_UNIT_CHOICES),
                                ("time_units", time_units, TIME_UNIT_CHOICES),
                                ("gravity", gravity, GRAVITY_CHOICES)):
        units.check_choice(f"read_logger: {arg}", value, choices)
    mapping = _check_mapping(mapping)
    path = Path(path)
    used: dict[str, str] = {}

    def wanted(found):
        used.update(_resolve(path, found, mapping))
        return list(used.values())

    table = _read_table(path, wanted, used, mapping)
    found, where, fmt = table.names, table.where, table.format
    values = {name: table.columns[col] for name, col in used.items() if col in table.columns}
    declared = {name: table.units[col] for name, col in used.items()
                if col in table.units and name != "time_s"}
    named = {name: units.NAME_UNITS[name] for name, col in used.items()
             if col == name and name in units.NAME_UNITS}
    accel = [n for n in ACCEL_NAMES if n in used]
    missing = []
    if "time_s" not in used:
        missing.append("time_s")
    if not accel:
        missing.append(f"an acceleration ({' or '.join(ACCEL_NAMES)})")
    if "speed_kmh" not in used and "distance_m" not in used:
        missing.append("speed_kmh or distance_m")
    if missing:
        raise _error(path, f"no column for {', '.join(missing)} (map it: mapping="
                           f"{{roadpipe name: file column}}); found {', '.join(found) or 'none'}")
    notes: list[str] = []
    stamps = table.strings.get(used["time_s"])
    if stamps is not None:   # ISO-8601 date-times: seconds from the first row
        values["time_s"] = units.timestamp_seconds(path, stamps, where, used["time_s"], notes,
                                                   time_units)
    t = values["time_s"]
    if t.size < 2:
        raise _error(path, f"only {t.size} sample(s)")
    steps = np.diff(t)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0)) + 1
        shown = ((repr(stamps[k]), repr(stamps[k - 1])) if stamps is not None
                 else (f"{t[k]:.9g}", f"{t[k - 1]:.9g}"))
        raise _error(path, f"time column {used['time_s']!r} does not increase strictly "
                           f"({where(k)}: {shown[0]} after {shown[1]})")
    if stamps is None:
        t_declared = table.units.get(used["time_s"])
        t_declared = units.TIME_UNITS.get(units.unit_key(t_declared)) if t_declared else None
        t = t * units.time_unit(path, t, t_declared or named.get("time_s"), time_units, notes)
    units.check_time_gaps(path, t, where, name=f"time column {used['time_s']!r}")
    steps = np.diff(t)
    dt = float(np.median(steps))
    rate = 1.0 / dt
    rate_note = (f"IMU sampled at {rate:.4g} Hz (1 / median step of time_s; steps "
                 f"{steps.min():.4g}-{steps.max():.4g} s)")
    if not RATE_RANGE_HZ[0] <= rate <= RATE_RANGE_HZ[1]:
        message = (f"{path}: IMU rate {rate:.4g} Hz is outside {RATE_RANGE_HZ[0]:g}-"
                   f"{RATE_RANGE_HZ[1]:g} Hz; read anyway")
        warnings.warn(message, LoggerWarning, stacklevel=2)
        rate_note += f"; outside {RATE_RANGE_HZ[0]:g}-{RATE_RANGE_HZ[1]:g} Hz (warning)"
    notes.append(rate_note)

    # accelerations: unit, then gravity
    a_unit = units.acceleration_unit(path, {n: values[n] for n in accel}, declared, accel_units,
                                     notes, named={n: u for n, u in named.items() if n in accel})
    factor = STANDARD_GRAVITY if a_unit == "g" else 1.0
    channels, gravity_done = {}, {}
    gravity_mean = {}
    for n in accel:
        channels[n], gravity_done[n] = units.remove_gravity(path, n, values[n] * factor, gravity, notes)
        if gravity_done[n].startswith("removed"):   # what was subtracted, for join_records
            with np.errstate(over="ignore", invalid="ignore"):
                gravity_mean[n] = float(np.mean(values[n] * factor))

    # position track and speed
    lat, lon, fixes = _interpolate_fixes(path, t, values.get("lat"), values.get("lon"), notes)
    distance = values.get("distance_m")
    if distance is not None and (np.diff(distance) < 0).any():
        k = int(np.argmax(np.diff(distance) < 0)) + 1
        raise _error(path, f"distance column {used['distance_m']!r} decreases ({where(k)})")
    s_unit = None
    given = None
    if "speed_kmh" in used:
        v_raw = values["speed_kmh"]
        if not np.isfinite(v_raw).any():
            raise _error(path, f"speed column {used['speed_kmh']!r} has no value on any row")
        neg = np.isfinite(v_raw) & (v_raw < 0)
        if neg.any():
            k = int(np.argmax(neg))
            raise _error(path, f"speed column {used['speed_kmh']!r} is negative ({where(k)}: "
                               f"{v_raw[k]:g}); a stop is 0")
        filled, gap_note = fill_speed_gaps(path, t, v_raw)
        given = np.isfinite(v_raw) if not np.isfinite(v_raw).all() else None
        s_unit = units.speed_unit(path, t, filled, float(np.nanmax(v_raw)),
                                  declared.get("speed_kmh"), speed_units, distance, fixes, notes,
                                  named="speed_kmh" in named)
        speed = filled * (3.6 if s_unit == "mps" else 1.0)
        if gap_note:
            notes.append("GPS speed: " + gap_note.replace("speed_kmh given", "given"))
        if (speed == 0).any():
            notes.append(f"the vehicle stands still (speed 0) on {int((speed == 0).sum())} row(s)")
    else:
        speed = 3.6 * np.gradient(distance, t)
        speed = np.maximum(speed, 0.0)
        notes.append("no speed column: speed_kmh is the gradient of distance_m over time_s")
    if distance is not None:
        x = distance
        notes.append(f"distance_m from the file's column {used['distance_m']!r}")
        distance_from = f"column {used['distance_m']!r}"
    else:
        try:
            x = sampling.distance_from_speed(t, speed)
        except ValueError as exc:
            raise _error(path, f"distance from speed: {exc}") from None
        notes.append(f"distance_m integrated from the speed over time (trapezoidal, "
                     f"{x[-1] - x[0]:.6g} m in total)")
        distance_from = "integral of speed_kmh over time_s (sampling.distance_from_speed)"
    source = {"file": str(path), "sha256": io.sha256_file(path), "format": fmt, "mapping": used,
              "rate_hz": rate, "accel_units": a_unit, "speed_units": s_unit,
              "gravity": gravity_done, "distance_from": distance_from,
              **_time_start(path, table, used["time_s"], stamps, t)}
    if gravity_mean:
        source["gravity_mean_mps2"] = gravity_mean
    return LoggerRecord(np.asarray(t, dtype=float), np.asarray(speed, dtype=float), channels,
                        lat, lon, np.asarray(x, dtype=float), notes, source, given,
                        None if fixes is None else np.isin(np.arange(t.size), fixes[0]))



def _time_start(path: Path, table, column: str, stamps, t) -> dict:
    """Where a logger file's time starts on its clock, for :func:`join_records`:
    ``time_start_s`` [s], ``time_kind`` and ``time_start`` (the first stamp as written).

    ``time_kind``: ``"iso_utc"`` (ISO-8601 date-times with a zone: ``time_start_s`` is UTC
    epoch seconds), ``"iso_naive"`` (without a zone: the clock as written, counted as if UTC),
    ``"datetime"`` (a netCDF datetime variable: epoch seconds of its first value), ``"numeric"``
    (a number column: its first value in seconds, as ``time_s`` keeps it). ``time_s`` of the
    first three kinds counts from the first row (0); of ``"numeric"`` it is the column itself.
    """
    from datetime import datetime, timezone

    if stamps is not None:
        first = datetime.fromisoformat(str(stamps[0]).strip())
        zoned = first.utcoffset() is not None
        start = (first if zoned else first.replace(tzinfo=timezone.utc)).timestamp()
        return {"time_start_s": float(start), "time_kind": "iso_utc" if zoned else "iso_naive",
                "time_start": str(stamps[0]).strip()}
    first = (getattr(table, "datetime_start", None) or {}).get(column)
    if first is not None:       # a netCDF datetime variable (io.Table kept its first value)
        first = np.datetime64(first, "ns")
        start = float((first - np.datetime64(0, "ns")) / np.timedelta64(1, "ns")) * 1e-9
        return {"time_start_s": start, "time_kind": "datetime",
                "time_start": str(np.datetime_as_string(first, unit="us"))}
    return {"time_start_s": float(t[0]), "time_kind": "numeric", "time_start": f"{float(t[0]):.6f} s"}


# ----------------------------------------------------------------------------- joining
#: Default largest gap between one file's last sample and the next file's first, in median
#: sample steps (:func:`join_records`, :func:`consecutive_groups`). A logger that rotates its
#: file writes the next sample one step later (gap = 1 step); 3 steps also takes a clock's
#: jitter and up to two samples lost to the rotation (each bridged as the resampling bridges any
#: step); a longer gap is another trip, or samples lost: the files are not joined.
JOIN_MAX_GAP_STEPS = 3.0
#: A numeric time column whose first value is at most this many sample steps counts from the
#: file's own start (relative time): such a file cannot be placed after another.
RELATIVE_START_STEPS = 2.0
#: Files to join must have sampling rates within this fraction of each other (one logger).
JOIN_RATE_TOLERANCE = 0.01
#: GPS continuity at a boundary: the next file's first fix must lie within this [m] plus
#: :data:`MAX_SPEED_MPS` x the time between the two fixes of the previous file's last fix
#: (files of two vehicles whose clocks happen to abut are not one trip).
JOIN_MAX_JUMP_M = 50.0


def _clock_text(kind: str, abs_s: float) -> str:
    """An absolute time of :func:`_time_start`'s ``kind`` as a message shows it."""
    from datetime import datetime, timezone

    if kind == "numeric":
        return f"{abs_s:.6f} s"
    text = datetime.fromtimestamp(abs_s, timezone.utc).isoformat()
    return text.replace("+00:00", "Z" if kind != "iso_naive" else "")


def _haversine_m(lat1, lon1, lat2, lon2) -> float:
    return units.track_length(np.array([lat1, lat2]), np.array([lon1, lon2]))


def _abuts(prev_end_s: float, step_s: float, next_start_s: float, max_gap_s: float | None):
    """``(ok, gap [s], limit [s])``: the next file starts after the previous one's last sample
    by more than 0 and at most ``max_gap_s`` (default :data:`JOIN_MAX_GAP_STEPS` x ``step_s``)."""
    limit = JOIN_MAX_GAP_STEPS * step_s if max_gap_s is None else float(max_gap_s)
    gap = next_start_s - prev_end_s
    return bool(0.0 < gap <= limit * (1 + 1e-9)), gap, limit


def _jump_ok(last_fix, first_fix) -> tuple[bool, float, float]:
    """``(ok, jump [m], allowed [m])`` of the GPS positions across a boundary (:data:`JOIN_MAX_JUMP_M`);
    fixes ``(time [s, absolute], lat, lon)``; True when either is unknown."""
    if last_fix is None or first_fix is None:
        return True, math.nan, math.nan
    jump = _haversine_m(last_fix[1], last_fix[2], first_fix[1], first_fix[2])
    allowed = JOIN_MAX_JUMP_M + MAX_SPEED_MPS * abs(first_fix[0] - last_fix[0])
    return jump <= allowed, jump, allowed


def _step(t) -> float:
    return float(np.median(np.diff(np.asarray(t, dtype=float))))


def join_records(records: list, max_gap_s: float | None = None) -> LoggerRecord:
    """Back-to-back logger files of one trip (a logger that rotates its file every few
    minutes) as one :class:`LoggerRecord`, as if the logger had written one file.

    Reconstructed one by one, each file loses the range model's tap window at both its ends
    (~15 m at the start, ~28 m at the end: :data:`roadpipe.reconstruction.methods.RANGE_MASK_MARGIN`),
    so consecutive files leave ~45 m of road unreported at every boundary; joined they leave
    none.

    Checks (each refusal one :class:`~roadpipe.io.InputError` line naming the file):

    - every record read by :func:`read_logger` (its ``source`` has the time start);
    - times that can be placed: ISO-8601 date-times, netCDF datetimes or numbers on one clock
      (epoch seconds, or a logger's seconds since power-on); a numeric time starting at 0
      (within :data:`RELATIVE_START_STEPS` sample steps) counts from its file's own start and
      is refused; every file of one kind (``time_kind``: a clock without a zone cannot be
      placed against UTC);
    - one logger: the same columns (roadpipe names of ``source["mapping"]``), the same
      acceleration and speed units and gravity handling decided, sampling rates within
      :data:`JOIN_RATE_TOLERANCE`;
    - in time order (the records are sorted by their start) each file starts after the
      previous one's last sample by more than 0 and at most ``max_gap_s`` [s] (default None:
      :data:`JOIN_MAX_GAP_STEPS` = 3 median sample steps of the previous file: one step is a
      seamless rotation; overlapping or farther apart is refused);
    - with GPS in both, the next file's first fix within :data:`JOIN_MAX_JUMP_M` + 144 km/h x
      the time between them of the previous file's last fix.

    The joined record, as :func:`read_logger` of the one file the logger would have written:

    - ``time_s``: the first file's frame (numbers as logged; date-times in seconds from the
      first file's first row, each file placed by its own first stamp, to the microsecond);
    - ``channels`` concatenated; a gravity level each file's reader subtracted (its own mean)
      is put back and the joined record's mean subtracted instead;
    - ``speed_kmh``: the logged values (``speed_given``) concatenated and the rows without one
      bridged again across the boundaries (:func:`roadpipe.reconstruction.readers.fill_speed_gaps`);
    - ``lat``/``lon``: the fixes concatenated and interpolated again across the boundaries;
    - ``distance_m``: the speed integrated over the joined time from 0; a ``distance_m``
      column (an odometer) is continued instead: each next file's offset so that it starts at
      the previous file's end plus the speed integral across the boundary step (trapezoidal);
    - ``notes``: a note on the join first; a note every file has once, the others prefixed by
      their file's name;
    - ``source``: the first file's, with ``file`` (the first file), ``sha256`` (one file: its
      own; several: the SHA-256 of their digests joined by newlines, in time order), ``files``
      (each file's ``file``, ``sha256``, ``time_start`` as written, ``time_start_s`` on its
      clock, ``start_time_s`` / ``start_distance_m`` where it starts in the joined record,
      ``samples``), ``rate_hz`` of the joined record and ``join_max_gap_s`` (the limit used).

    Parameters
    ----------
    records : list of LoggerRecord
        The files of one trip, in any order.
    max_gap_s : float, optional
        Largest gap [s] between one file's last sample and the next file's first (> 0).

    Returns
    -------
    LoggerRecord
    """
    import hashlib

    records = list(records)
    if not records:
        raise InputError("join_records: no logger records to join")
    if max_gap_s is not None and not (math.isfinite(float(max_gap_s)) and float(max_gap_s) > 0):
        raise InputError(f"join: the largest gap between files must be > 0 s, got {max_gap_s}")
    names = [str(r.source.get("file", f"<record {k}>")) for k, r in enumerate(records)]
    for name, r in zip(names, records):
        if "time_kind" not in r.source:
            raise InputError(f"{name}: not read by roadpipe.reconstruction.logger.read_logger "
                             "(its source has no time start): cannot be placed in time")
        step = _step(r.time_s)
        if r.source["time_kind"] == "numeric" and float(r.time_s[0]) <= RELATIVE_START_STEPS * step:
            raise InputError(f"{name}: time starts at {float(r.time_s[0]):.6g} s, i.e. counts from "
                             "the file's own start, so the file cannot be placed after another; "
                             "joining needs absolute times (epoch seconds or ISO-8601 date-times)")

    def start(r):
        return float(r.source["time_start_s"])

    order = sorted(range(len(records)), key=lambda k: start(records[k]))
    records, names = [records[k] for k in order], [names[k] for k in order]
    first, fname = records[0], names[0]
    kind = first.source["time_kind"]
    for name, r in zip(names[1:], records[1:]):
        if r.source["time_kind"] != kind:
            raise InputError(f"{name}: its time is {r.source['time_kind']} but {fname}'s is {kind}: "
                             "files of one trip share one clock")
        for what, key in (("columns", "mapping"), ("acceleration units", "accel_units"),
                          ("speed units", "speed_units")):
            a, b = first.source.get(key), r.source.get(key)
            if key == "mapping":
                a, b = sorted(a or {}), sorted(b or {})
            if a != b:
                raise InputError(f"{name}: {what} {b} differ from {fname}'s {a}: not files of one "
                                 "logger's trip")
        ga = {n: str(v).split(":")[0] for n, v in (first.source.get("gravity") or {}).items()}
        gb = {n: str(v).split(":")[0] for n, v in (r.source.get("gravity") or {}).items()}
        if ga != gb:
            raise InputError(f"{name}: gravity {gb} differs from {fname}'s {ga}: not files of one "
                             "logger's trip")
        ra, rb = 1.0 / _step(first.time_s), 1.0 / _step(r.time_s)
        if abs(rb - ra) > JOIN_RATE_TOLERANCE * ra:
            raise InputError(f"{name}: sampled at {rb:.5g} Hz, {fname} at {ra:.5g} Hz: not files "
                             "of one logger's trip")

    # place each file on the first file's time frame
    times = []
    for r in records:
        if kind == "numeric":
            times.append(np.asarray(r.time_s, dtype=float))
        else:   # date-times: seconds from the file's first row, placed by its first stamp
            offset = round((start(r) - start(first)) * 1e6) * 1e-6
            times.append(np.asarray(r.time_s, dtype=float) - float(r.time_s[0])
                         + float(first.time_s[0]) + offset)

    def fixes(r, t):
        if r.lat is None:
            return None, None
        fix = np.isfinite(r.lat) if r.fix is None else np.asarray(r.fix, bool)
        idx = np.flatnonzero(fix & np.isfinite(r.lat) & np.isfinite(r.lon))
        if idx.size == 0:
            return None, None
        i, j = int(idx[0]), int(idx[-1])
        return (float(t[i]), float(r.lat[i]), float(r.lon[i])), (float(t[j]), float(r.lat[j]), float(r.lon[j]))

    gaps = []
    for k in range(1, len(records)):
        step = _step(times[k - 1])
        ok, gap, limit = _abuts(float(times[k - 1][-1]), step, float(times[k][0]), max_gap_s)
        if not ok:
            end_text = _clock_text(kind, float(times[k - 1][-1]) - float(first.time_s[0]) + start(first)
                                   if kind != "numeric" else float(times[k - 1][-1]))
            begin = _clock_text(kind, start(records[k]))
            how = (f"before {names[k - 1]} ends at {end_text} ({-gap:.6g} s of overlap)"
                   if gap <= 0 else
                   f"{gap:.6g} s after {names[k - 1]} ends at {end_text} (more than the "
                   f"{limit:.3g} s allowed, sample step {step:.4g} s)")
            raise InputError(f"{names[k]}: starts at {begin}, {how}: not back-to-back files of "
                             "one trip; reconstruct them separately")
        ok, jump, allowed = _jump_ok(fixes(records[k - 1], times[k - 1])[1],
                                     fixes(records[k], times[k])[0])
        if not ok:
            raise InputError(f"{names[k]}: its first GPS fix is {jump:.4g} m from the last fix of "
                             f"{names[k - 1]} (at most {allowed:.4g} m for one vehicle): not one "
                             "trip")
        gaps.append(gap)

    t = np.concatenate(times)
    path = Path(fname)
    notes: list[str] = []
    # accelerations: the joined record's gravity level, as one file's reader would take it
    channels, levels = {}, {}
    means = [r.source.get("gravity_mean_mps2") or {} for r in records]
    for n in first.channels:
        if all(n in m for m in means):
            raw = np.concatenate([np.asarray(r.channels[n], float) + m[n]
                                  for r, m in zip(records, means)])
            level = levels[n] = float(np.mean(raw))
            channels[n] = raw - level
            notes.append(f"{n}: the joined record's mean {level:.4g} m/s^2 subtracted (each "
                         "file's reader had subtracted its own)")
        else:
            channels[n] = np.concatenate([np.asarray(r.channels[n], float) for r in records])
    # speed: the logged values, bridged again across the boundaries
    given_parts = [np.ones(r.time_s.size, bool) if r.speed_given is None else
                   np.asarray(r.speed_given, bool) for r in records]
    given = np.concatenate(given_parts)
    speed = np.concatenate([np.asarray(r.speed_kmh, float) for r in records])
    has_speed = first.source.get("speed_units") is not None
    if has_speed and not given.all():
        speed, _ = fill_speed_gaps(path, t, np.where(given, speed, np.nan))
    # lat/lon: the fixes, interpolated again across the boundaries
    lat = lon = fix = None
    if first.lat is not None:
        fix_parts = [np.zeros(r.time_s.size, bool) if r.lat is None else
                     (np.isfinite(r.lat) if r.fix is None else np.asarray(r.fix, bool)) for r in records]
        fixed = np.concatenate(fix_parts)
        la = np.where(fixed, np.concatenate([r.lat for r in records]), np.nan)
        lo = np.where(fixed, np.concatenate([r.lon for r in records]), np.nan)
        track_notes: list[str] = []
        lat, lon, found = _interpolate_fixes(path, t, la, lo, track_notes)
        fix = None if found is None else np.isin(np.arange(t.size), found[0])
        notes += [f"joined record: {n}" for n in track_notes]
    # distance
    from_column = any(not str(r.source.get("distance_from", "")).startswith("integral")
                      for r in records)
    if from_column:
        parts, end = [], None
        for k, r in enumerate(records):
            x = np.asarray(r.distance_m, float)
            if end is None:
                parts.append(x)
            else:
                i0 = sum(p.size for p in parts)
                across = 0.5 * (speed[i0 - 1] + speed[i0]) / 3.6 * (t[i0] - t[i0 - 1])
                parts.append(x - x[0] + end + across)
            end = float(parts[-1][-1])
        distance = np.concatenate(parts)
    else:
        distance = sampling.distance_from_speed(t, speed)
    # provenance
    starts = np.cumsum([0] + [r.time_s.size for r in records])[:-1]
    files = [{"file": name, "sha256": r.source.get("sha256"),
              "time_start": r.source.get("time_start"), "time_start_s": start(r),
              "start_time_s": float(t[i]), "start_distance_m": float(distance[i]),
              "samples": int(r.time_s.size)} for name, r, i in zip(names, records, starts)]
    step = _step(t)
    limit = JOIN_MAX_GAP_STEPS * step if max_gap_s is None else float(max_gap_s)
    head = (f"joined {len(records)} consecutive logger files of one trip in time order "
            f"({', '.join(Path(n).name for n in names)})")
    if gaps:
        head += (f": gaps at the {len(gaps)} boundaries {', '.join(f'{g:.4g}' for g in gaps)} s "
                 f"(median sample step {step:.4g} s, at most {limit:.3g} s allowed)")
    per_file = [list(dict.fromkeys(r.notes)) for r in records]
    common = [n for n in per_file[0] if all(n in p for p in per_file[1:])]
    merged = [head, *notes, *common]
    for name, p in zip(names, per_file):
        merged += [f"{Path(name).name}: {n}" for n in p if n not in common]
    if len(records) == 1:
        merged = list(per_file[0])
    source = dict(first.source)
    digests = [str(r.source.get("sha256")) for r in records]
    source.update(file=fname, sha256=digests[0] if len(records) == 1 else
                  hashlib.sha256("\n".join(digests).encode()).hexdigest(),
                  files=files, rate_hz=1.0 / step, join_max_gap_s=limit)
    source.pop("gravity_mean_mps2", None)
    if levels:
        source["gravity_mean_mps2"] = levels
    return LoggerRecord(t, np.asarray(speed, float), channels, lat, lon,
                        np.asarray(distance, float), list(dict.fromkeys(merged)), source,
                        None if given.all() else given, fix)


# ----------------------------------------------------------------------------- grouping
#: The kinds of time a logger file's time column may hold (``source["time_kind"]``).
TIME_KINDS = ("numeric", "iso_utc", "iso_naive", "datetime")
#: Bytes read at each end of a CSV by :func:`time_span` (~1000 rows of a logger's CSV: a 1 Hz
#: fix among 100-1000 Hz rows is found in most files; without one the GPS check is skipped).
SPAN_BYTES = 65536


@dataclass(frozen=True)
class TimeSpan:
    """Where a logger file lies in time, from its first and last rows (:func:`time_span`).

    ``start_s``/``end_s`` [s] on the file's clock as :func:`read_logger`'s ``time_start_s``
    (epoch seconds for date-times), ``step_s`` the median step of its first rows [s],
    ``kind`` as ``time_kind``, ``columns`` the roadpipe names the file has (sorted),
    ``first_fix``/``last_fix`` ``(time [s, on the clock], lat, lon)`` near its ends or None.
    """

    file: str
    start_s: float
    end_s: float
    step_s: float
    kind: str
    columns: tuple
    first_fix: tuple | None = None
    last_fix: tuple | None = None

    @property
    def placeable(self) -> bool:
        """False for a numeric time that starts at 0 (counts from the file's own start) and
        for a span that could not be read (``kind`` none of :func:`_time_start`'s)."""
        if self.kind not in TIME_KINDS or not all(
                math.isfinite(v) for v in (self.start_s, self.end_s, self.step_s)):
            return False
        return self.kind != "numeric" or self.start_s > RELATIVE_START_STEPS * self.step_s


def _clock_seconds(cells, path, column) -> tuple[np.ndarray, str | None]:
    """Time cells as numbers, or ISO-8601 date-times as epoch seconds (and their kind)."""
    from datetime import datetime, timezone

    cells = [str(c).strip().strip('"').strip() for c in cells]
    if cells and io.looks_like_datetime(cells[0]):
        out, kinds = [], set()
        for c in cells:
            d = datetime.fromisoformat(c)
            kinds.add(d.utcoffset() is not None)
            out.append((d if d.utcoffset() is not None else d.replace(tzinfo=timezone.utc)).timestamp())
        if len(kinds) > 1:
            raise _error(path, f"time column {column!r} mixes date-times with and without a zone")
        return np.array(out), "iso_utc" if kinds.pop() else "iso_naive"
    return np.array([float(c) for c in cells]), None


def _cells(line: str) -> list:
    import csv as _csv

    return next(_csv.reader([line])) if '"' in line else line.split(",")


def _fix_of(lines, ti: int, la: int, lo: int, clock, last: bool):
    """``(time [s], lat, lon)`` of the first (``last``: the last) row of ``lines`` with a fix."""
    for line in (reversed(lines) if last else lines):
        r = _cells(line)
        try:
            lat, lon = float(r[la]), float(r[lo])
        except (ValueError, IndexError):
            continue
        if np.isfinite(lat) and np.isfinite(lon):
            return clock(r[ti]), lat, lon
    return None


#: Rows at each end of a CSV whose time :func:`time_span` parses.
SPAN_ROWS = 64


def time_span(path, mapping=None, time_units: str = "auto") -> TimeSpan:
    """A logger file's first and last time (and GPS fix near each end) without reading it all.

    For deciding at workflow start which files of a folder are one trip
    (:func:`consecutive_groups`). A CSV: the header, the time of its first and last
    :data:`SPAN_ROWS` rows and the GPS fix nearest each end within its first and last
    :data:`SPAN_BYTES`; a netCDF file: its time (and lat/lon) variables. The time column is
    resolved as :func:`read_logger` resolves it (``mapping``, or ``time_s``; a netCDF time
    coordinate); its unit as there (ISO-8601 date-times or netCDF datetimes: epoch seconds;
    numbers: :func:`roadpipe.reconstruction.units.time_unit` on the first rows' steps, or
    ``time_units``).

    Raises
    ------
    roadpipe.io.InputError
        The file or its time column cannot be read (the file's own job then says why, with
        the full reader's message).
    """
    mapping = _check_mapping(mapping)
    path = Path(path)
    if not path.is_file():
        raise _error(path, "no such file")
    col = {n: mapping.get(n, n) for n in NAMES}
    if io._netcdf_engine(path):
        return _netcdf_span(path, col, time_units)
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(SPAN_BYTES)
        whole = len(head) >= size
        fh.seek(max(0, size - SPAN_BYTES))
        tail = head if whole else fh.read()
    def lines(raw: bytes, drop_first: bool, drop_last: bool):
        text = raw.decode("utf-8", errors="replace").lstrip("\ufeff").splitlines()
        if drop_first and text:
            text = text[1:]
        if drop_last and text:
            text = text[:-1]
        # (a row starting with a digit, the usual case, is neither blank nor a comment)
        return [ln for ln in text if ln[:1].isdigit() or (ln.strip() and not ln.lstrip().startswith("#"))]
    head_lines = lines(head, False, not whole and not head.endswith(b"\n"))
    if len(head_lines) < 3:
        raise _error(path, "no header and rows to read the time from")
    header = io._header_cells(head_lines[0])
    first_lines = head_lines[1:]
    last_lines = first_lines if whole else [   # (the header, in a small file)
        ln for ln in lines(tail, True, False) if ln != head_lines[0]]
    if col["time_s"] not in header:
        raise _error(path, f"no time column {col['time_s']!r} (found {', '.join(header)})")
    ti = header.index(col["time_s"])
    t_head, kind = _clock_seconds([_cells(ln)[ti] for ln in first_lines[:SPAN_ROWS]], path,
                                  col["time_s"])
    t_tail, _ = _clock_seconds([_cells(ln)[ti] for ln in last_lines[-SPAN_ROWS:]], path,
                               col["time_s"])
    factor = 1.0
    if kind is None:
        declared = "s" if col["time_s"] == "time_s" else None
        factor = units.time_unit(path, t_head, declared, time_units, [])
        t_head, t_tail = t_head * factor, t_tail * factor
    step = _step(t_head)
    first_fix = last_fix = None
    if col["lat"] in header and col["lon"] in header:
        la, lo = header.index(col["lat"]), header.index(col["lon"])

        def clock(cell):
            return float(_clock_seconds([cell], path, col["time_s"])[0][0]) * factor

        first_fix = _fix_of(first_lines, ti, la, lo, clock, last=False)
        last_fix = _fix_of(last_lines, ti, la, lo, clock, last=True)
    have = tuple(sorted(n for n, c in col.items() if c in header))
    return TimeSpan(str(path), float(t_head[0]), float(t_tail[-1]), step, kind or "numeric", have,
                    first_fix, last_fix)


def _netcdf_span(path: Path, col: dict, time_units: str) -> TimeSpan:
    import xarray as xr

    with xr.open_dataset(path, engine=io._netcdf_engine(path)) as ds:
        name = col["time_s"]
        if name not in ds.variables:
            dims = [d for v in ds.data_vars.values() for d in v.dims]
            found = [d for d in dict.fromkeys(dims) if d in ds.coords and (
                np.issubdtype(ds[d].dtype, np.datetime64) or str(ds[d].attrs.get(
                    "units", ds[d].encoding.get("units", ""))).split(" since ")[0].strip().lower()
                in io.ROLE_UNITS["time"])]
            if not found:
                raise _error(path, f"no time variable {name!r}")
            name = found[0]
        a = ds[name].values
        if np.issubdtype(a.dtype, np.datetime64):
            t = (a - np.datetime64(0, "ns")) / np.timedelta64(1, "ns") * 1e-9
            kind = "datetime"
        else:
            t = np.asarray(a, dtype=float)
            unit = ds[name].attrs.get("units")
            unit = units.TIME_UNITS.get(units.unit_key(unit)) if isinstance(unit, str) else None
            t = t * units.time_unit(path, t, unit or ("s" if name == "time_s" else None), time_units, [])
            kind = "numeric"
        fixes = [None, None]
        if col["lat"] in ds.variables and col["lon"] in ds.variables:
            lat, lon = np.asarray(ds[col["lat"]].values, float), np.asarray(ds[col["lon"]].values, float)
            ok = np.flatnonzero(np.isfinite(lat) & np.isfinite(lon))
            if ok.size:
                fixes = [(float(t[k]), float(lat[k]), float(lon[k])) for k in (ok[0], ok[-1])]
        have = tuple(sorted(n for n, c in col.items() if c in ds.variables or (n == "time_s")))
    return TimeSpan(str(path), float(t[0]), float(t[-1]), _step(t), kind, have, *fixes)


def consecutive_groups(spans: list, max_gap_s: float | None = None) -> list[list[int]]:
    """Which files are back-to-back parts of one trip: groups of indices into ``spans``.

    File j follows file i when both can be placed (:attr:`TimeSpan.placeable`), their times
    are of one kind, they have the same columns and sampling rates within
    :data:`JOIN_RATE_TOLERANCE`, j starts after i's last sample by more than 0 and at most
    ``max_gap_s`` (default :data:`JOIN_MAX_GAP_STEPS` sample steps of i: :func:`join_records`'
    rule), and, with GPS fixes near both ends, j's first fix is within
    :data:`JOIN_MAX_JUMP_M` + 144 km/h x the time between them of i's last. A link is kept
    only when it is the one way on for i and the one way in for j: two files that could both
    follow one (two vehicles whose loggers rotate on the same clock) are not joined to it.
    Every file is in exactly one group, each group in time order; groups ordered by their
    first file's place in ``spans``.
    """
    import bisect

    n = len(spans)
    order = sorted((k for k in range(n) if spans[k].placeable), key=lambda k: spans[k].start_s)
    starts = [spans[k].start_s for k in order]
    succ: dict[int, list[int]] = {k: [] for k in range(n)}
    pred: dict[int, list[int]] = {k: [] for k in range(n)}
    for i in range(n):
        a = spans[i]
        if not a.placeable:
            continue
        limit = JOIN_MAX_GAP_STEPS * a.step_s if max_gap_s is None else float(max_gap_s)
        lo = bisect.bisect_right(starts, a.end_s)
        hi = bisect.bisect_right(starts, a.end_s + limit * (1 + 1e-9))
        for j in (order[m] for m in range(lo, hi)):
            b = spans[j]
            if (j == i or not b.placeable or b.kind != a.kind or b.columns != a.columns
                    or abs(b.step_s - a.step_s) > JOIN_RATE_TOLERANCE * a.step_s
                    or not _abuts(a.end_s, a.step_s, b.start_s, max_gap_s)[0]
                    or not _jump_ok(a.last_fix, b.first_fix)[0]):
                continue
            succ[i].append(j)
            pred[j].append(i)
    nxt = {i: s[0] for i, s in succ.items() if len(s) == 1 and len(pred[s[0]]) == 1}
    has_prev = set(nxt.values())
    groups = []
    for k in range(n):
        if k in has_prev:
            continue
        chain = [k]
        while chain[-1] in nxt:
            chain.append(nxt[chain[-1]])
        groups.append(chain)
    return groups
