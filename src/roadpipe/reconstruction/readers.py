"""Every record a user gives becomes one :class:`Record`: CSV and netCDF readers, logger
records, the speed at every sample (GPS gaps bridged), the stationing and the one
resampling onto the models' grid (:func:`resample`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from roadpipe.io import InputError, sha256_file
from roadpipe import io
from roadpipe.physics import sampling
from roadpipe.reconstruction import stationing


#: Longest stretch [s] of a time-logged record without a speed value (a GPS beside a faster
#: IMU logs speed on some rows only, and loses its fix in tunnels or under trees) whose
#: profile :func:`read_record` reports: bridged by the GPS track when there are fixes at both
#: its ends, else by linear interpolation in time (:mod:`roadpipe.reconstruction.stationing`).
#: Measured from the last speed value before the gap to the first after it (from the record's
#: start / to its end for a gap there, where the nearest value is held). A longer gap is
#: bridged too, but its stretch is masked (``Record.masked``: the profile is not reported).
MAX_SPEED_GAP_S = 10.0
#: Gaps up to this length [s] are bridged silently (a 1-10 Hz GPS beside the IMU, a short
#: dropout); a longer one gets a warning stating its position uncertainty.
QUIET_SPEED_GAP_S = 2.0


#: Largest speed [km/h] a record may hold (beyond road vehicles: a unit or logging mistake).
MAX_SPEED_KMH = 500.0

#: Relative speed variation above which a variable-speed record gets a warning.
SPEED_VARIATION_WARN = 0.10




@dataclass
class Record:
    """An acceleration record in the distance domain.

    Attributes
    ----------
    distance_m : ndarray
        Front-axle position [m], non-decreasing (not necessarily uniform; repeated at a
        stop of a time-logged drive). The true travelled distance: the input's stationing
        (``distance_m``), or the integral of the speed over ``time_s`` from the first
        ``distance_m`` value (0 without one); ``source["stationing"]`` says which.
    channels : dict of str to ndarray
        Accelerations [m/s^2] at ``distance_m``.
    speed_kmh : float
        The drive's (mean) speed [km/h].
    source : dict
        Input file, its SHA-256, position column, where the speed came from.
    warnings : list of str
    sample_speed_kmh : ndarray or None
        Speed [km/h] at every sample of ``distance_m`` (>= 0; 0 at a stop): the speed column
        at each sample (gaps bridged in time, :data:`MAX_SPEED_GAP_S`), or the constant
        speed. The range families reconstruct with it sample by sample.
    masked : list of dict
        Stretches whose profile is not to be reported, ``{"start_m", "end_m", "reason"}``
        [m, in the record's ``distance_m``] (e.g. a speed gap too long to bridge): the
        reconstruction there is NaN (:func:`roadpipe.reconstruction.pipeline.to_grid` turns
        them into :attr:`DriveRecord.mask`).
    notes : list of str
        Routine conversions the data confirmed (a unit converted, gravity removed at its
        level, a coordinate read by its role), for the reconstruction's ``notes``; what a user
        should act on is in ``warnings``.
    """

    distance_m: np.ndarray
    channels: dict
    speed_kmh: float
    source: dict
    warnings: list = field(default_factory=list)
    sample_speed_kmh: np.ndarray | None = None
    masked: list = field(default_factory=list)
    notes: list = field(default_factory=list)


def _suggest(missing: str, found) -> str:
    """" (is 'x' meant to be missing?)" for a close match among the file's names that is not
    itself a name roadpipe knows (another channel is not a typo of this one)."""
    import difflib

    from roadpipe.reconstruction.units import ACCEL_NAMES

    known = {*ACCEL_NAMES, "time_s", "speed_kmh", "distance_m", "lat", "lon"}
    close = difflib.get_close_matches(missing, [f for f in found if f not in known], n=1,
                                      cutoff=0.6)
    return f" (is {close[0]!r} meant to be {missing}?)" if close else ""


#: Columns that may be empty or NaN on some rows (bridged by :func:`read_record`).
_GAPPY_COLUMNS = ("speed_kmh", "lat", "lon")

#: The unit choices of :func:`read_record` (``units=``), all decided from the file by default.
UNIT_DEFAULTS = {"accel_units": "auto", "time_units": "auto", "speed_units": "auto",
                 "gravity": "auto"}


def _increasing(values) -> bool:
    return bool((np.diff(values) > 0).all())


def _read_columns(path: Path, channels, extra=("speed_kmh", "lat", "lon"), *,
                  prefer_time: bool = False, units: Mapping | None = None) -> tuple[dict, str, list]:
    """Numeric columns of a CSV or netCDF record, validated and in roadpipe's units; the
    position column used; and the notes on the units.

    Read by :func:`roadpipe.io.read_table`. Every column must be complete (no empty, NaN or
    inf value) except those of :data:`_GAPPY_COLUMNS` (``speed_kmh``), which may be empty or
    NaN on some rows. The position column is ``distance_m`` when present, else ``time_s``;
    with ``prefer_time`` (no ``--speed-kmh``) a strictly increasing ``time_s`` beside a
    ``speed_kmh`` column is the position (a time-logged record: its ``distance_m``, if any,
    gives only the stationing offset and need not increase). The position must increase
    strictly and have no hole (:func:`roadpipe.reconstruction.units.check_time_gaps`).

    Units (:mod:`roadpipe.reconstruction.units`; ``units`` forces any of
    :data:`UNIT_DEFAULTS`): the columns' names declare seconds, km/h and m/s^2 and a netCDF
    ``units`` attribute overrides the name; the data may refute a declaration (a time step
    of milliseconds, a gravity level of 1 g, an rms plausible only in g, a speed whose
    integral matches the ``distance_m`` column only as m/s), which is refused with the
    evidence. Gravity at 7.8-11.8 m/s^2 is removed (the record's mean), with a note. A
    ``time_s`` of ISO-8601 date-times is seconds from its first row
    (:func:`roadpipe.reconstruction.units.timestamp_seconds`).
    """
    from roadpipe.reconstruction import units as rules

    choice = {**UNIT_DEFAULTS, **dict(units or {})}
    for arg, choices in (("accel_units", rules.ACCEL_UNIT_CHOICES),
                         ("time_units", rules.TIME_UNIT_CHOICES),
                         ("speed_units", rules.SPEED_UNIT_CHOICES),
                         ("gravity", rules.GRAVITY_CHOICES)):
        rules.check_choice("--" + arg.replace("_", "-"), choice[arg], choices)
    channels = list(channels)
    table = io.read_table(path, ["distance_m", "time_s", *channels, *extra],
                          gappy=_GAPPY_COLUMNS, roles={"time_s": "time", "distance_m": "length"},
                          timestamps=("time_s",))
    found, cols = table.names, dict(table.columns)
    notes: list[str] = [f"{role} read from the netCDF coordinate {coord!r} (by its units)"
                        for role, coord in (table.roles or {}).items()]
    stamped = "time_s" in table.strings   # ISO-8601 date-times: seconds from the first row
    if stamped:
        cols["time_s"] = rules.timestamp_seconds(path, table.strings["time_s"], table.where,
                                                 "time_s", notes, choice["time_units"],
                                                 option="--time-units")
    d_unit = table.units.get("distance_m")
    if d_unit is not None and "distance_m" in cols:
        from roadpipe.physics.formats import length_factor

        factor = length_factor(d_unit, path, "distance_m")
        if factor != 1.0:
            cols["distance_m"] = cols["distance_m"] * factor
            notes.append(f"distance_m in {d_unit} (x {factor:g} to m): the file's units attribute")
    if "distance_m" not in found and "time_s" not in found:
        raise io.InputError(f"{path}: no position column: need distance_m, or time_s with "
                            f"--speed-kmh or a speed_kmh column; found {', '.join(found) or 'none'}")
    for c in channels:
        if c not in found:
            raise io.InputError(f"{path}: missing column {c} (needed by the models){_suggest(c, found)}; "
                                f"found {', '.join(found)}")
    positions = [c for c in ("distance_m", "time_s") if c in found]
    position = _position_column(path, cols, positions[0], prefer_time, table.where)
    declared = {c: u for c, u in table.units.items()}
    if "time_s" in cols and not stamped and (position == "time_s" or "distance_m" not in cols):
        t_unit = declared.get("time_s")
        t_unit = rules.TIME_UNITS.get(rules.unit_key(t_unit)) if t_unit else None
        cols["time_s"] = cols["time_s"] * rules.time_unit(
            path, cols["time_s"], t_unit or "s", choice["time_units"], notes,
            option="--time-units")
    if position == "time_s":
        rules.check_time_gaps(path, cols["time_s"], table.where)
    else:
        rules.check_time_gaps(path, cols["distance_m"], table.where, name="distance_m", unit="m")
    linear = [c for c in channels if c.endswith("_mps2")]   # not a pitch in rad/s^2
    a_unit = rules.acceleration_unit(
        path, {c: cols[c] for c in linear}, {c: declared[c] for c in linear if c in declared},
        choice["accel_units"], notes, named={c: "mps2" for c in linear},
        option="--accel-units") if linear else "mps2"
    factor = rules.STANDARD_GRAVITY if a_unit == "g" else 1.0
    for c in linear:
        cols[c], _ = rules.remove_gravity(path, c, cols[c] * factor, choice["gravity"], notes,
                                          option="--gravity")
    if "speed_kmh" in cols and position == "time_s":
        v = cols["speed_kmh"]
        if np.isfinite(v).any():
            distance = cols.get("distance_m")
            distance = distance if distance is not None and _increasing(distance) else None
            filled = np.interp(cols["time_s"], cols["time_s"][np.isfinite(v)], v[np.isfinite(v)])
            s_unit = rules.speed_unit(path, cols["time_s"], filled, float(np.nanmax(v)),
                                      declared.get("speed_kmh"), choice["speed_units"], distance,
                                      None, notes, named=True, option="--speed-units")
            if s_unit == "mps":
                cols["speed_kmh"] = v * 3.6
    return cols, position, notes


def _position_column(path, cols: dict, first: str, prefer_time: bool, where) -> str:
    """The position column of a record's columns (rule of :func:`_read_columns`), checked to
    increase strictly; ``first`` is the one present of ``distance_m``, ``time_s`` in that order."""
    if (prefer_time and "time_s" in cols and "speed_kmh" in cols
            and _increasing(cols["time_s"])):
        position = "time_s"
    else:
        position = first
    if cols[position].size < 2:
        raise io.InputError(f"{path}: only {cols[position].size} sample(s)")
    steps = np.diff(cols[position])
    if (steps <= 0).any():
        raise io.InputError(f"{path}: column {position} does not increase strictly "
                            f"({where(int(np.argmax(steps <= 0)) + 1)})")
    return position


def _sensor_delay(value) -> float:
    """``--sensor-delay-s`` checked by :func:`roadpipe.physics.sampling.check_delay`, as an InputError."""
    try:
        return sampling.check_delay(value)
    except ValueError as exc:
        raise InputError(f"--sensor-delay-s: {exc}") from None


def fill_speed_gaps(path, time_s, speed_kmh) -> tuple[np.ndarray, dict | None]:
    """Bridge the rows without a speed (NaN) of a time-logged record by interpolation in time.

    A GPS logs the speed at 1-10 Hz beside a 100-1000 Hz IMU, so most rows may have none,
    and it loses its fix under trees or in a tunnel. Between two values the speed is
    interpolated linearly in time; before the first (after the last) value the nearest is
    held. A gap is measured from the last value before it to the first after it (from the
    record's start / to its end at the ends). No gap is refused here: :func:`read_record`
    bridges the longer ones by the GPS track where it can, warns with their position
    uncertainty, and masks those longer than :data:`MAX_SPEED_GAP_S`
    (:mod:`roadpipe.reconstruction.stationing`).

    Returns
    -------
    (speed_kmh, note)
        The speed at every row [km/h]; ``note`` (for ``source["speed_gaps"]``) says how many
        rows had a value and the longest gap, None when no row lacked one.

    Raises
    ------
    roadpipe.io.InputError
        No row has a speed.
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_kmh, dtype=float)
    ok = np.isfinite(v)
    if ok.all():
        return v, None
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        raise InputError(f"{path}: speed_kmh has no value on any row")
    gaps = stationing.speed_gaps(t, v)
    longest = max(g.length_s for g in gaps)
    filled = np.interp(t, t[idx], v[idx])
    step = np.median(np.diff(t[idx])) if idx.size > 1 else math.nan
    n_long = sum(g.length_s > MAX_SPEED_GAP_S * (1 + 1e-9) for g in gaps)
    note = (f"speed_kmh given on {idx.size} of {t.size} rows (median {step:.3g} s apart), "
            f"interpolated linearly in time between them; longest gap {longest:.3g} s "
            f"(gaps up to {MAX_SPEED_GAP_S:g} s are bridged"
            + (f"; {n_long} longer one(s) masked)" if n_long else ")"))
    return filled, note


def _gap_reports(gaps, t, x, masked: list, warnings: list) -> None:
    """Warnings for the gaps longer than :data:`QUIET_SPEED_GAP_S` (their position
    uncertainty) and the masked stretches of those longer than :data:`MAX_SPEED_GAP_S`."""
    for g in gaps:
        if g.length_s <= QUIET_SPEED_GAP_S * (1 + 1e-9):
            continue
        a, b = float(np.interp(g.t_from, t, x)), float(np.interp(g.t_to, t, x))
        how = ("bridged by the GPS track (the error of the fixes at its two ends)"
               if g.method == "track" else
               "bridged by interpolation in time (worst case for |acceleration| <= "
               f"{stationing.MAX_ACCEL_MPS2:g} m/s^2)")
        text = (f"speed_kmh has a gap of {g.length_s:.3g} s from t = {g.t_from:.6g} s to "
                f"{g.t_to:.6g} s ({g.where}, {a:.6g}-{b:.6g} m), {how}: the positions after it "
                f"are uncertain by up to +-{g.uncertainty_m:.2g} m")
        if g.length_s > MAX_SPEED_GAP_S * (1 + 1e-9):
            masked.append({"start_m": a, "end_m": b,
                           "reason": f"speed gap of {g.length_s:.3g} s (longer than "
                                     f"{MAX_SPEED_GAP_S:g} s): the speed there is unknown"})
            text += f"; longer than {MAX_SPEED_GAP_S:g} s, so {a:.6g}-{b:.6g} m is masked (not reported)"
        warnings.append(text)


def read_record(path, channels, speed_kmh: float | None = None,
                sensor_delay_s: float = 0.0, *, per_sample_speed: bool = False,
                units: Mapping | None = None, distance_scale=None) -> Record:
    """Read an acceleration record and put it in the distance domain.

    Position (all through :mod:`roadpipe.physics.sampling`, the code the generalisation set uses),
    always the true travelled distance of the front axle:

    - **time-logged** (a strictly increasing ``time_s`` and a ``speed_kmh`` column, no
      ``--speed-kmh``): the trapezoidal integral of the speed over time
      (:func:`roadpipe.physics.sampling.distance_from_speed`), starting at the input's stationing
      (the first value of a ``distance_m`` column, whose other values are not used) or at 0
      without one. A stop (speed 0) gives repeated positions that :func:`resample` merges.
    - else ``distance_m`` when present (the input's stationing);
    - else ``time_s`` x the constant ``--speed-kmh``, from 0.

    ``source["distance_from"]`` and ``source["stationing"]`` say which.

    GPS track: a time-logged record with ``lat``/``lon`` columns (WGS84 degrees, empty or NaN
    on rows without a fix) is stationed by its track: the integrated speed divided by the
    scale k that makes it follow the track's length
    (:func:`roadpipe.reconstruction.stationing.station_by_track`: the fixes in local metres,
    the track fitted as splines of the integrated distance, the fixes' along-track
    coordinates regressed on it), the speed likewise. ``source["stationing_info"]`` has the
    ``method`` ("gps_track", "speed", "speed_scaled", "distance_m"), the ``scale`` k and its
    ``scale_std_error``, the fixes' ``rms_residual_m`` and ``n_fixes``.
    ``distance_scale``: a number c multiplies the distances and the speed (an odometer's known
    factor; with a track, the speed is scaled before the track's fit); None: none. (``auto``,
    the scale from the accelerations, is estimated by ``roadpipe reconstruct``, which knows
    the vehicle.)

    Speed at every sample (``Record.sample_speed_kmh``; the range families use it sample by
    sample): the ``speed_kmh`` column at each sample, the constant ``--speed-kmh``, or
    ``distance_m / time_s`` differentiated (``numpy.gradient``). The drive's (mean) speed
    ``Record.speed_kmh`` is ``--speed-kmh``, else the time mean of the column for a time-logged
    record (distance over time), the harmonic mean for a distance-logged one, else distance /
    time. For the per-speed families (``per_sample_speed`` False), a speed that varies by more
    than 10 % around its mean gets a warning (those models assume a constant speed and are
    applied at the mean); with ``per_sample_speed`` the varying speed is handled, no warning.

    Speed gaps: in a time-logged record ``speed_kmh`` may be empty (or NaN) on rows without a
    GPS fix (a 1-10 Hz GPS beside a 100-1000 Hz IMU). :func:`fill_speed_gaps` interpolates it
    linearly in time, holding the nearest value at the record's ends; a gap with fixes at
    both ends is then bridged by the track (:func:`roadpipe.reconstruction.stationing.bridge_gaps`).
    A gap longer than :data:`QUIET_SPEED_GAP_S` (2 s) gets a warning naming its time, length
    and the position uncertainty it leaves; one longer than :data:`MAX_SPEED_GAP_S` (10 s) is
    masked too (``Record.masked``: the profile is not reported there), not refused. Without a
    usable ``time_s`` the speed column must be complete. The accelerations (and
    ``distance_m``, ``time_s``) must always be complete.

    A known logger delay ``sensor_delay_s`` (accelerations logged at t describe the vehicle
    at t - delay, :func:`roadpipe.physics.sampling.apply_sensor_delay`) moves every sample back: with
    ``time_s`` the corrected times are mapped through the drive's track
    (:func:`roadpipe.physics.sampling.positions_at`, the speed per sample likewise taken at the
    corrected times); a ``distance_m`` record without (a strictly increasing) ``time_s``
    moves back by delay x speed (the ``speed_kmh`` column per sample, else the constant
    speed). It is recorded in ``source`` (``sensor_delay_s``, and a ``sensor_delay_note``
    when > 0), not as a warning.

    Parameters
    ----------
    path : path-like
        CSV with a header (``#`` lines ignored) or netCDF (``.nc``).
    channels : sequence of str
        Acceleration columns the models need [m/s^2].
    speed_kmh : float, optional
        Constant speed [km/h] (``--speed-kmh``); overrides a ``speed_kmh`` column.
    sensor_delay_s : float
        The logger's known delay [s], >= 0 (``--sensor-delay-s``; default 0).
    per_sample_speed : bool
        The models take the speed at every sample (range families): no constant-speed warning.
    units : mapping, optional
        Forced units, any of :data:`UNIT_DEFAULTS` (``accel_units``: g | mps2, ``time_units``:
        s | ms | us | ns, ``speed_units``: kmh | mps, ``gravity``: remove | keep); by default
        each is decided from the file (:func:`_read_columns`). What was decided is in
        ``source["units"]``; a conversion (or gravity removed) is also in ``Record.notes``
        (routine: the data confirmed it), a gravity level below zero (the sensor axis may point
        down) in ``Record.warnings``.

    Raises
    ------
    roadpipe.io.InputError
        Missing/empty file, missing columns, non-numeric or NaN/inf values, non-increasing
        position, missing or negative speed (0 only in a time-logged record), lat without lon
        (or outside +-90 / +-180 degrees), fixes that do not move, a track that disagrees with
        the speed by more than 20 %, a negative or NaN delay. NaN/inf gaps in the
        accelerations are not bridged: the tap windows would read invented data.
    """
    path = Path(path)
    delay = _sensor_delay(sensor_delay_s)
    cols, position, notes = _read_columns(path, channels, prefer_time=speed_kmh is None,
                                          units=units)
    source = {"input_file": str(path), "input_sha256": sha256_file(path),
              "position_column": position, "units": notes}
    record = _record_from_columns(path, cols, channels, source, speed_kmh, delay, per_sample_speed,
                                  distance_scale)
    changed = ("x 9.80665", "x 3.6", "to s)", "to m)", "subtracted the record's mean",
               "netCDF coordinate")
    done = [n for n in notes if any(k in n for k in changed)]
    # routine (the data confirmed the unit): a note; a sensor axis that may point down: act
    act = [n for n in done if "sensor axis may point down" in n]
    record.notes[:0] = [n for n in done if n not in act]
    record.warnings[:0] = act
    return record


def record_from_logger(logged, channels, speed_kmh: float | None = None,
                       sensor_delay_s: float = 0.0, *, per_sample_speed: bool = False,
                       distance_scale=None) -> Record:
    """:func:`read_record` of a logger record already read by
    :func:`roadpipe.reconstruction.logger.read_logger`, without the file round trip.

    The same :class:`Record` as ``read_record`` of the file
    :meth:`~roadpipe.reconstruction.logger.LoggerRecord.to_csv` writes (that CSV, read back, differs only by
    its 9-10 significant digits): its columns ``time_s``, ``speed_kmh`` (gaps already
    bridged), the accelerations and ``distance_m``, taken as time-logged unless ``speed_kmh``
    is given. ``source`` names the logger file and its SHA-256, and carries the logger
    reader's notes (``logger_notes``: units, gravity, gaps, rate) and decisions (``logger``).

    Raises
    ------
    roadpipe.io.InputError
        A channel the models need is not in the record; otherwise as :func:`read_record`.
    """
    path = Path(logged.source.get("file", "<logger record>"))
    delay = _sensor_delay(sensor_delay_s)
    missing = [c for c in channels if c not in logged.channels]
    if missing:
        raise InputError(f"{path}: no {' or '.join(missing)} in the logger record (needed by the "
                         f"models); it has {', '.join(logged.channels) or 'no acceleration'} "
                         "(map the file's column with the logger mapping)")
    speed = np.asarray(logged.speed_kmh, dtype=float)
    given = getattr(logged, "speed_given", None)
    if given is not None:      # the rows the logger had a speed on: the gaps are bridged here
        speed = np.where(given, speed, np.nan)
    cols = {"time_s": np.asarray(logged.time_s, dtype=float), "speed_kmh": speed,
            **{c: np.asarray(logged.channels[c], dtype=float) for c in channels},
            "distance_m": np.asarray(logged.distance_m, dtype=float)}
    if getattr(logged, "lat", None) is not None:
        fixed = getattr(logged, "fix", None)
        fixed = np.isfinite(logged.lat) if fixed is None else fixed
        cols["lat"] = np.where(fixed, logged.lat, np.nan)
        cols["lon"] = np.where(fixed, logged.lon, np.nan)
    position = _position_column(path, cols, "distance_m", speed_kmh is None,
                                lambda i: f"sample {i}")
    source = {"input_file": str(path), "input_sha256": logged.source.get("sha256"),
              "position_column": position, "logger_notes": list(logged.notes),
              "logger": {k: v for k, v in logged.source.items() if k not in ("file", "sha256")}}
    return _record_from_columns(path, cols, channels, source, speed_kmh, delay, per_sample_speed,
                                distance_scale)


def _record_from_columns(path: Path, cols: dict, channels, source: dict, speed_kmh, delay: float,
                         per_sample_speed: bool, distance_scale=None) -> Record:
    """The body of :func:`read_record` once the columns are read: position, speed, delay.

    One function because the stationing, the speed and the delay of one record are decided
    together from its columns.
    """
    warnings, masked, gaps = [], [], []
    factor = stationing.distance_factor(distance_scale)
    if factor == "auto":
        raise InputError("--distance-scale auto needs the vehicle: it is estimated by "
                         "`roadpipe reconstruct` (applications.reconstruct.run), not by the reader")
    fix = stationing.check_fixes(path, cols.get("lat"), cols.get("lon"))
    position = source["position_column"]
    t = cols.get("time_s")
    timed = t is not None and bool((np.diff(t) > 0).all())  # a usable time track
    v_col = cols.get("speed_kmh")
    if speed_kmh is not None and v_col is not None:
        mean = float(np.nanmean(v_col)) if np.isfinite(v_col).any() else math.nan
        if not abs(mean - speed_kmh) <= 0.05 * speed_kmh:
            warnings.append(f"--speed-kmh {speed_kmh:g} used; the speed_kmh column "
                            f"(mean {mean:.3g} km/h) was ignored")
        v_col = None
    if v_col is not None and not np.isfinite(v_col).all():
        if not timed:
            bad = ~np.isfinite(v_col)
            raise InputError(f"{path}: speed_kmh has {int(bad.sum())} empty/NaN value(s), first "
                             f"at sample {int(np.argmax(bad))}; gaps in the speed are bridged only "
                             "in a time-logged record (a strictly increasing time_s column)")
        gaps = stationing.speed_gaps(t, v_col)
        v_col, gap_note = fill_speed_gaps(path, t, v_col)
        source["speed_gaps"] = gap_note
    time_logged = v_col is not None and timed
    if v_col is not None:
        fast = v_col > MAX_SPEED_KMH
        if fast.any():
            raise InputError(f"{path}: speed_kmh {v_col[fast][0]:.4g} (sample "
                             f"{int(np.argmax(fast))}) is beyond the {MAX_SPEED_KMH:g} km/h of "
                             "any road vehicle: in m/h or another unit?")
        # a time-logged drive may stop; a distance-sampled one cannot (positions increase)
        bad = v_col < 0 if time_logged else v_col <= 0
        if bad.any():
            raise InputError(f"{path}: speed_kmh must be {'>= 0' if time_logged else '> 0'} "
                             f"(first bad value at sample {int(np.argmax(bad))})")
    if time_logged:
        if "distance_m" in cols:
            start = float(cols["distance_m"][0])
            source["stationing"] = (f"offset {start:g} m: the first value of the input's "
                                    "distance_m column; distances from the integrated speed")
        else:
            start = 0.0
            source["stationing"] = "from 0 m at the first sample (no distance_m column)"
        if factor is not None:     # a known factor (an odometer's): the speed is scaled by it
            v_col = v_col * factor
        st = stationing.station_by_track(path, t, v_col, start, cols.get("lat"), cols.get("lon"),
                                         fix if fix is not None else np.zeros(t.size, bool),
                                         gaps=gaps)
        x, v_col, info = st.distance_m, st.speed_kmh, st.info
        if factor is not None:
            info.update(distance_factor=float(factor), scale_from="--distance-scale")
            if info["method"] == "speed":
                info["method"] = "speed_scaled"
        source["stationing"] += "; " + stationing.describe(info)
        source["stationing_info"] = info
        _gap_reports(gaps, t, x, masked, warnings)
        speed = 3.6 * (x[-1] - x[0]) / (t[-1] - t[0])
        v_samples = v_col
        source["speed_from"] = "speed_kmh column (time mean)"
        source["distance_from"] = "time_s x speed (integral of speed_kmh over time_s)"
        track = (t, x)
    elif position == "distance_m":
        x = cols["distance_m"]
        if speed_kmh is not None:
            speed, source["speed_from"] = float(speed_kmh), "--speed-kmh"
            v_samples = np.full(x.size, speed)
        elif v_col is not None:
            speed = float(1.0 / np.mean(1.0 / v_col))  # distance-sampled: harmonic mean
            v_samples = v_col
            source["speed_from"] = "speed_kmh column (mean)"
        elif t is not None:
            if not timed:
                raise InputError(f"{path}: column time_s does not increase strictly")
            speed = 3.6 * (x[-1] - x[0]) / (t[-1] - t[0])
            v_samples = 3.6 * np.gradient(x, t)
            source["speed_from"] = "distance_m / time_s"
        else:
            raise InputError(f"{path}: no speed: pass --speed-kmh or add a speed_kmh column")
        source["distance_from"] = "distance_m"
        source["stationing"] = "the input's distance_m column"
        track = (t, x) if timed else None
    else:
        if speed_kmh is None:
            raise InputError(f"{path}: time_s needs a speed: pass --speed-kmh or add a "
                             "speed_kmh column")
        x = sampling.distance_from_speed(t, speed_kmh)
        speed, source["speed_from"] = float(speed_kmh), "--speed-kmh"
        v_samples = np.full(x.size, speed)
        source["distance_from"] = "time_s x speed"
        source["stationing"] = "from 0 m at the first sample (no distance_m column)"
        track = (t, x)
    if not (math.isfinite(speed) and speed > 0):
        raise InputError(f"{path}: speed {speed:g} km/h is not > 0")
    if speed > MAX_SPEED_KMH:
        raise InputError(f"{path}: the mean speed {speed:.4g} km/h ({source.get('speed_from')}) "
                         f"is beyond the {MAX_SPEED_KMH:g} km/h of any road vehicle: distance "
                         "or time in other units?")
    source["sensor_delay_s"] = delay
    if delay > 0:
        if track is not None:  # where the drive was at the corrected times
            corrected = sampling.apply_sensor_delay(track[0], delay)
            x = sampling.positions_at(*track, corrected)
            v_samples = np.interp(corrected, track[0], v_samples)
            how = "applied to time_s before the mapping to distance"
        else:
            v = v_samples / 3.6  # [m/s], per sample
            x = x - delay * v
            how = "applied as delay x speed to distance_m"
            if (np.diff(x) <= 0).any():
                raise InputError(f"{path}: --sensor-delay-s {delay:g} x speed_kmh makes "
                                 f"distance_m non-increasing (sample "
                                 f"{int(np.argmax(np.diff(x) <= 0)) + 1}); add a time_s column")
        source["sensor_delay_note"] = (
            f"known logger delay {delay:g} s {how}: samples moved back by "
            f"{delay * speed / 3.6:.3g} m at the mean speed {speed:.3g} km/h")
    spread = float(np.max(np.abs(v_samples - speed)) / speed)
    if spread > SPEED_VARIATION_WARN and not per_sample_speed:
        warnings.append(f"speed varies by up to {100 * spread:.0f} % around its mean "
                        f"{speed:.3g} km/h; the models assume a constant speed and were "
                        "applied at the mean")
    source["speed_kmh"] = speed
    source.setdefault("stationing_info", {
        "method": "distance_m" if source["distance_from"] == "distance_m" else "speed",
        "scale": 1.0, "scale_std_error": None, "rms_residual_m": None,
        "n_fixes": int(fix.sum()) if fix is not None else 0})
    record = Record(np.asarray(x, dtype=float), {c: cols[c] for c in channels}, speed, source,
                    warnings, np.asarray(v_samples, dtype=float), masked)
    if factor is not None and not time_logged:
        stationing.scale_record(record, float(factor), {"scale_from": "--distance-scale"})
    return record


def resample(distance_m, channels: dict, dx_m: float,
             linear: tuple = ("speed_kmh",)) -> tuple[np.ndarray, dict, str | None]:
    """Put a record on the models' uniform spacing ``dx_m``: :func:`roadpipe.physics.sampling.to_distance_grid`.

    Zero phase, consistent with the training data: a record finer than ``dx_m`` is
    interpolated to a fine uniform grid, low-passed by the training logger's 8th-order
    Butterworth at 0.4 / dx cycles/m forwards and backwards (no delay, as
    ``vehicle.simulate(antialias="zero_phase")`` samples the training responses) and sampled
    at ``x0 + k dx`` (x0 the first position); a coarser record is interpolated only; samples
    at one position (a stop) are averaged. A record already at ``dx_m`` is returned as it is.
    The channels of ``linear`` that the record has (by default the speed, ``speed_kmh``) are
    interpolated linearly, neither splined nor filtered (``to_distance_grid``'s item 5).

    Returns
    -------
    (distance_m, channels, note)
        ``note`` says what was done (None when nothing was).

    Raises
    ------
    roadpipe.io.InputError
        The record cannot be put on the grid (message of ``to_distance_grid``).
    """
    try:
        return sampling.to_distance_grid(distance_m, channels, dx_m, antialias="zero_phase",
                                        linear=tuple(k for k in linear if k in channels))
    except ValueError as exc:
        raise InputError(f"resampling to {dx_m:g} m: {exc}") from None


def _record_names(path: Path) -> list[str]:
    """The column (CSV) or variable (netCDF) names of a record (:func:`roadpipe.io.table_names`)."""
    return io.table_names(path)


@dataclass(frozen=True)
class DriveRecord:
    """One drive as a reconstructor sees it.

    Attributes
    ----------
    distance_m : ndarray (T,)
        Uniform stations of the front axle [m].
    channels : mapping of str -> ndarray (T,)
        Accelerations at those stations [m/s^2] (names as ``roadpipe simulate`` writes them).
    speed_kmh : ndarray (T,)
        Speed when the front axle was at each station [km/h], >= 0 (0: a stop, merged into one
        station by the resampling; each method refuses it or clips the speed it uses).
    payload_fraction : float, optional
        The drive's true payload [fraction of unladen GVW] — known for simulated drives only:
        it trains :class:`roadpipe.reconstruction.reconstructors.PayloadProxy` and feeds the
        ``kalman_true_vehicle`` bound; never used by an honest method.
    nominal_speed_kmh : float, optional
        The drive's speed as its source states it (a constant speed, or the mean of the logged
        speed before resampling) [km/h]; None: the mean of ``speed_kmh``. The per-class
        methods apply their networks at it.
    antialias : {"zero_phase", "causal", "none"}
        The filter the accelerations went through on their way to the grid: ``zero_phase``
        for every record :func:`resample` puts on the grid, the simulation's for a workflow
        dataset. The Kalman route models it.
    source : dict
        Where the record came from (file, hashes, stationing, speed), for provenance.
    mask : ndarray of bool (T,), optional
        Stations whose profile is not reported (True): the reconstruction is NaN there
        (a stretch of :attr:`Record.masked`, or samples a method cannot reconstruct, e.g.
        below its trained speed). None: none.
    mask_reasons : list of dict
        The masked stretches ``{"start_m", "end_m", "reason"}`` (for the summary).
    """

    distance_m: np.ndarray
    channels: Mapping[str, np.ndarray]
    speed_kmh: np.ndarray
    payload_fraction: float | None = None
    nominal_speed_kmh: float | None = None
    antialias: str = "zero_phase"
    source: Mapping = field(default_factory=dict)
    mask: np.ndarray | None = None
    mask_reasons: list = field(default_factory=list)

    def __post_init__(self):
        x = np.asarray(self.distance_m, float)
        v = np.broadcast_to(np.asarray(self.speed_kmh, float), x.shape).copy()
        if x.ndim != 1 or x.size < 2:
            raise ValueError("distance_m must be 1-D with at least 2 stations")
        for k, a in self.channels.items():
            if np.shape(a) != x.shape:
                raise ValueError(f"channel {k} has {np.size(a)} samples, distance_m has {x.size}")
        if not np.all(np.isfinite(v)) or np.any(v < 0):
            raise ValueError("speed_kmh must be finite and >= 0 at every sample")
        if self.mask is not None:
            mask = np.asarray(self.mask, dtype=bool)
            if mask.shape != x.shape:
                raise ValueError(f"mask has {mask.size} values, distance_m has {x.size}")
            object.__setattr__(self, "mask", mask if mask.any() else None)
        object.__setattr__(self, "distance_m", x)
        object.__setattr__(self, "speed_kmh", v)
        object.__setattr__(self, "channels", {k: np.asarray(a, float) for k, a in self.channels.items()})

    @property
    def dx_m(self) -> float:
        return float((self.distance_m[-1] - self.distance_m[0]) / (self.distance_m.size - 1))

    def inputs(self, channels: Sequence[str]) -> np.ndarray:
        """The named channels as columns (T, C); ``ValueError`` naming a missing one."""
        missing = [c for c in channels if c not in self.channels]
        if missing:
            raise ValueError(f"record lacks channel(s) {', '.join(missing)}")
        return np.column_stack([self.channels[c] for c in channels])
