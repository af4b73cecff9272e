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
    for n in accel:
        channels[n], gravity_done[n] = units.remove_gravity(path, n, values[n] * factor, gravity, notes)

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
              "gravity": gravity_done, "distance_from": distance_from}
    return LoggerRecord(np.asarray(t, dtype=float), np.asarray(speed, dtype=float), channels,
                        lat, lon, np.asarray(x, dtype=float), notes, source, given,
                        None if fixes is None else np.isin(np.arange(t.size), fixes[0]))

