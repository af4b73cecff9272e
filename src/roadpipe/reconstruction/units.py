"""What a record's columns are in: time, acceleration and speed units and the gravity level,
decided from the file's own declarations and checked against the data, with the evidence in
every message. The one set of rules for every surface: ``roadpipe reconstruct``
(:func:`roadpipe.reconstruction.readers.read_record`), the survey's logger reader
(:func:`roadpipe.reconstruction.logger.read_logger`) and the workflow's drives.

A column's unit is **declared** by, in this order: the caller (an option such as
``--accel-units``; never checked), a netCDF ``units`` attribute the rules recognise, or the
column's own name in the file when it is roadpipe's (``time_s``, ``speed_kmh``,
``accel_*_mps2``; a column mapped from another name declares nothing). A declared unit is
used unless the data contradict it beyond doubt — then the record is refused, naming the
evidence and the option that overrides it. An undeclared unit is decided from the data; when
the data cannot tell, the record is refused.

Time (:func:`time_unit`): samples as seconds must come at a rate an accelerometer logs
(:data:`PLAUSIBLE_RATE_HZ`); a ``time_s`` column whose median step gives 0.2 Hz as seconds and
200 Hz as milliseconds is in milliseconds. Holes in time are holes (:func:`check_time_gaps`),
not units. A time column of ISO-8601 date-times (``2026-12-21T10:15:30.125Z``, with a UTC
offset, or without a zone) is seconds from its first row (:func:`timestamp_seconds`).

Accelerations (:func:`acceleration_unit`, :func:`remove_gravity`): the gravity level (a mean
of ~1 g or ~9.81 m/s^2) and the magnitude of the dynamic part (:data:`PLAUSIBLE_RMS_MPS2`).

Speed (:func:`speed_unit`): a reference distance (a ``distance_m`` column or the GPS track)
against the integrated speed read as km/h and as m/s, else the maximum.

Imports: numpy, the standard library and :mod:`roadpipe.physics.sampling`.
"""

from __future__ import annotations

import math

import numpy as np

from roadpipe.io import InputError
from roadpipe.physics import sampling

#: Standard gravity [m/s^2] (the g of a record in g).
STANDARD_GRAVITY = 9.80665
#: Accelerometer channels (vertical accelerations) a record may hold.
ACCEL_NAMES = ("accel_sprung_mps2", "accel_front_axle_mps2")
#: |mean| of a channel in g that means gravity is included.
GRAVITY_BAND_G = (0.8, 1.2)
#: |mean| of a channel in m/s^2 that means gravity is included.
GRAVITY_BAND_MPS2 = (7.8, 11.8)
#: |mean| [m/s^2] below which a channel has no gravity level (gravity="auto").
NO_GRAVITY_MPS2 = 1.0
#: Plausible rms [m/s^2] of a channel's dynamic part (magnitude rule of the unit check). A
#: record in g is caught while its rms in g is below the floor: the paper's truck on ISO class
#: C at 40 km/h gives body 0.76, front axle 2.1 m/s^2 (0.077 and 0.215 in g; ``roadpipe
#: road``/``simulate``, seed 5), caught by the axle's 0.3. The price: a very smooth, slow drive
#: in m/s^2 looks like g too (class A's lower bound at 20 km/h: body 0.14, axle 0.25 m/s^2; at
#: 10 km/h 0.09 and 0.10; seed 1) and is refused with the evidence unless ``accel_units`` is
#: stated. A refusal that names its override is the lesser error: a record in g taken as m/s^2
#: reports a road ten times too smooth without a word. Rougher roads in g (axle rms above
#: 0.3 g) are plausible in both units and decided by a declaration, or refused without one.
#: The ceilings hold the roughest roads a truck is driven on: class G at its border with H at
#: 17 km/h gives body 8.3, front axle 20.5 m/s^2 (the realism scenario's ``very_rough`` drive);
#: a body in mm/s^2 (rms >= 20 for any body above 0.02 m/s^2) is still refused.
PLAUSIBLE_RMS_MPS2 = {"accel_sprung_mps2": (0.05, 20.0), "accel_front_axle_mps2": (0.3, 50.0)}
#: A speed column that never exceeds this [its own units] cannot be told km/h from m/s
#: by its maximum.
MAX_SPEED_MPS = 40.0
#: Shortest reference distance [m] the speed unit check trusts.
MIN_REFERENCE_M = 50.0
#: Relative agreement the speed integral needs with the reference distance.
SPEED_REFERENCE_TOLERANCE = 0.25
#: Mean Earth radius [m] (IUGG) for the GPS track length.
EARTH_RADIUS_M = 6371008.8
#: Sampling rates [Hz] a time-logged accelerometer record can have: below 5 Hz a vehicle's
#: body and axle modes (1-10 Hz) are not sampled at all, above 100 kHz no logger writes rows.
#: Used only to tell the unit of a time column, not to warn about the rate.
PLAUSIBLE_RATE_HZ = (5.0, 1.0e5)
#: Time units a time column may be in, with their factor to seconds, tried in this order.
TIME_FACTORS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: A step in time longer than this many median steps is a hole in the record (lost samples),
#: not jitter: loggers' steps jitter by a factor 2-3 at most.
GAP_FACTOR = 10.0
#: Recognised ``units`` attributes (lower case, spaces removed).
G_UNITS = frozenset({"g", "g0", "gn", "g_n", "g_0"})
MPS2_UNITS = frozenset({"m/s2", "m/s^2", "m/s**2", "ms-2", "m.s-2", "ms^-2", "mps2"})
KMH_UNITS = frozenset({"km/h", "kmh", "kph", "kmh-1", "km.h-1", "km/hr"})
MPS_UNITS = frozenset({"m/s", "ms-1", "m.s-1", "mps", "ms^-1"})
TIME_UNITS = {"s": "s", "sec": "s", "second": "s", "seconds": "s", "ms": "ms",
              "millisecond": "ms", "milliseconds": "ms", "us": "us", "microseconds": "us",
              "ns": "ns", "nanoseconds": "ns"}
ACCEL_UNIT_CHOICES = ("auto", "g", "mps2")
SPEED_UNIT_CHOICES = ("auto", "kmh", "mps")
TIME_UNIT_CHOICES = ("auto", *TIME_FACTORS)
GRAVITY_CHOICES = ("auto", "remove", "keep")
#: The unit a roadpipe column name declares (``accel_*_mps2``: m/s^2, ...).
NAME_UNITS = {"time_s": "s", "speed_kmh": "kmh", **{n: "mps2" for n in ACCEL_NAMES}}


def _quiet(func):
    """Run a rule without NumPy's overflow warnings: values near 1e300 give an inf mean or rms,
    which the rule then refuses in its one line (a warning would be a second line)."""
    import functools

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with np.errstate(over="ignore", invalid="ignore"):
            return func(*args, **kwargs)
    return wrapper


def _error(path, message: str) -> InputError:
    return InputError(f"{path}: {' '.join(str(message).split())}")


def unit_key(units: str) -> str:
    """A ``units`` attribute in the form the recognised sets hold (lower case, no spaces)."""
    return units.strip().lower().replace(" ", "")


def check_choice(arg: str, value: str, choices) -> str:
    """``value`` if it is one of ``choices``, else an InputError naming ``arg``."""
    if value not in choices:
        raise InputError(f"{arg} must be one of {', '.join(choices)}, got {value!r}")
    return value


# ----------------------------------------------------------------------------- time
@_quiet
def time_unit(path, t: np.ndarray, declared: str | None, forced: str, notes: list,
              option: str = "time_units") -> float:
    """The factor from a time column's unit to seconds.

    Rules: ``forced`` (not ``"auto"``) is taken as given. Else the rate 1 / median step is
    computed with each unit of :data:`TIME_FACTORS` in turn; the first that gives a rate in
    :data:`PLAUSIBLE_RATE_HZ` is the data's unit. A ``declared`` unit (``units`` attribute or
    the name ``time_s``) is kept when its rate is plausible; when it is not and another unit's
    is, the record is refused with both rates (a column named in seconds that holds
    milliseconds); an undeclared column is converted, with a note.
    """
    if forced != "auto":
        notes.append(f"time taken in {forced} ({option}={forced!r} given)")
        return TIME_FACTORS[forced]
    steps = np.diff(np.asarray(t, dtype=float))
    step = float(np.median(steps)) if steps.size else math.nan
    if not step > 0:
        return 1.0   # the caller refuses a time that does not increase
    lo, hi = PLAUSIBLE_RATE_HZ
    plausible = [u for u, f in TIME_FACTORS.items() if lo <= 1.0 / (step * f) <= hi]
    unit = declared
    if declared is not None and declared not in plausible and plausible:
        found = plausible[0]
        raise _error(path, f"time column is in {declared} by its {'name' if declared == 's' else 'units'} "
                           f"but its median step {step:.6g} gives {1 / (step * TIME_FACTORS[declared]):.4g} Hz "
                           f"as {declared} and {1 / (step * TIME_FACTORS[found]):.4g} Hz as {found}: "
                           f"in {found}? convert it to seconds or pass {option} {found}")
    if unit is not None and unit != "s":
        notes.append(f"time in {unit} (x {TIME_FACTORS[unit]:g} to s): the file's units "
                     f"attribute; its median step {step:.6g} gives "
                     f"{1 / (step * TIME_FACTORS[unit]):.4g} Hz")
    if unit is None:
        if not plausible:
            raise _error(path, f"time column: median step {step:.6g} gives no sampling rate in "
                               f"{lo:g}-{hi:g} Hz as s, ms, us or ns; pass {option}")
        unit = plausible[0]
        if unit != "s":
            notes.append(f"time in {unit} (x {TIME_FACTORS[unit]:g} to s): its median step "
                         f"{step:.6g} gives {1 / (step * TIME_FACTORS[unit]):.4g} Hz as {unit}, "
                         f"{1 / step:.4g} Hz as s")
    return TIME_FACTORS[unit]


def timestamp_seconds(path, cells, where, column: str, notes: list,
                      forced: str = "auto", option: str = "time_units") -> np.ndarray:
    """Seconds from the first row of a time column of ISO-8601 date-times.

    Every cell is parsed by :meth:`datetime.datetime.fromisoformat` (extended or basic ISO
    8601: ``2026-12-21T10:15:30.125Z``, ``...+02:00``, ``2026-12-21 10:15:30.125``; fractions
    beyond microseconds are truncated). Rules:

    - one kind per column: every cell a date-time (a number among them, text that is no
      date-time, or an empty cell is refused naming its row: ``where(k)``), and either every
      one with a zone (``Z`` or an offset) or none (a mix is refused naming the first row of
      the other kind: the two cannot be differenced);
    - with zones, the differences are taken in UTC, so an offset that changes inside the record
      (a daylight-saving change written as +01:00 then +02:00) costs nothing; the note lists
      the offsets;
    - without a zone the clock is taken as written (a daylight-saving change inside such a
      record shows as a jump or a step back, which the time checks then refuse);
    - ``forced`` (a time unit stated for the column: ``--time-units``) is refused: date-times
      carry their own unit, and a statement that the column is in ms would be wrong.

    The note in ``notes`` gives the first and last stamp and the span. Epoch seconds (numbers)
    never come here: :func:`roadpipe.io.read_table` reads them as numbers.
    """
    from datetime import datetime, timedelta

    if forced != "auto":
        raise _error(path, f"time column {column!r} holds ISO-8601 date-times, which carry their "
                           f"own unit; {option} {forced!r} does not apply (leave it auto)")
    cells = [str(c).strip() for c in cells]
    out = np.empty(len(cells))
    micro = timedelta(microseconds=1)
    first = zoned = None
    offsets: dict = {}
    for k, text in enumerate(cells):
        try:
            stamp = datetime.fromisoformat(text) if text and text[:1].isdigit() else None
        except ValueError:
            stamp = None
        if stamp is None:
            try:
                float(text)
                what = "is a number among ISO-8601 date-times"
            except ValueError:
                what = ("is an empty cell among ISO-8601 date-times" if not text else
                        "is neither a number nor an ISO-8601 date-time (e.g. "
                        "2026-12-21T10:15:30.125Z)")
            raise _error(path, f"{where(k)}, time column {column!r}: {text!r} {what} (the first "
                               f"row has {cells[0]!r}); give every row in one format")
        has_zone = stamp.utcoffset() is not None
        if first is None:
            first, zoned = stamp, has_zone
        elif has_zone != zoned:
            raise _error(path, f"{where(k)}, time column {column!r}: {text!r} "
                               f"{'has' if has_zone else 'has no'} UTC offset but the first row "
                               f"{cells[0]!r} {'has none' if has_zone else 'has one'}: date-times "
                               "with and without a zone cannot be differenced; give every row a "
                               "zone (Z or +hh:mm) or none")
        if has_zone:
            offsets.setdefault(stamp.utcoffset(), k)
        out[k] = (stamp - first) / micro
    out *= 1e-6
    if zoned:
        zones = ", ".join(_offset_text(o) for o in offsets)
        how = (f"UTC offset {zones}" if len(offsets) == 1 else
               f"UTC offsets {zones} (changing inside the record: differenced in UTC)")
    else:
        how = "no zone (the clock taken as written)"
    notes.append(f"time from the ISO-8601 date-times of column {column!r}: seconds from the "
                 f"first row {cells[0]} to the last {cells[-1]} ({out[-1]:.6g} s), {how}")
    return out


def _offset_text(offset) -> str:
    minutes = int(round(offset.total_seconds() / 60))
    if minutes == 0:
        return "Z"
    sign = "+" if minutes > 0 else "-"
    return f"{sign}{abs(minutes) // 60:02d}:{abs(minutes) % 60:02d}"


@_quiet
def check_time_gaps(path, t: np.ndarray, where=lambda k: f"sample {k}",
                    name: str = "time_s", unit: str = "s") -> None:
    """Refuse a record with a hole in time: a step longer than :data:`GAP_FACTOR` median steps.

    The samples missing there were never logged; interpolating the accelerations across
    them would invent the road under the hole. The message names the hole's time, length,
    where it is in the file, and how many more there are.
    """
    t = np.asarray(t, dtype=float)
    steps = np.diff(t)
    if steps.size < 2:
        return
    step = float(np.median(steps))
    holes = np.flatnonzero(steps > GAP_FACTOR * step)
    if holes.size:
        k = int(holes[0])
        more = (f" ({holes.size} such holes, the longest {steps[holes].max():.4g} {unit})"
                if holes.size > 1 else "")
        raise _error(path, f"{name} jumps by {steps[k]:.4g} {unit} from {t[k]:.9g} to "
                           f"{t[k + 1]:.9g} ({where(k + 1)}), {steps[k] / step:.0f} x the median "
                           f"step {step:.4g} {unit}: samples are missing there{more}; split the record "
                           "there and reconstruct each part")


# ----------------------------------------------------------------------------- accelerations
def _rms(a: np.ndarray) -> float:
    """Standard deviation of a channel; inf (no overflow warning) for values near 1e300."""
    with np.errstate(over="ignore", invalid="ignore"):
        r = float(np.std(a))
    return r if math.isfinite(r) else math.inf


def _rms_range(name: str) -> tuple[float, float]:
    return PLAUSIBLE_RMS_MPS2.get(name, PLAUSIBLE_RMS_MPS2[
        "accel_front_axle_mps2" if "axle" in name else "accel_sprung_mps2"])


def _magnitude_verdict(name: str, a: np.ndarray):
    """('mps2' | 'g' | None, why) from the rms of a gravity-free channel."""
    r = _rms(a)
    lo, hi = _rms_range(name)
    ok = [u for u, f in (("mps2", 1.0), ("g", STANDARD_GRAVITY)) if lo <= r * f <= hi]
    if len(ok) == 1:
        return ok[0], (f"no gravity level (mean {np.mean(a):.3g}); rms {r:.3g} is plausible only "
                       f"as {'g' if ok[0] == 'g' else 'm/s^2'} (range {lo:g}-{hi:g} m/s^2)")
    what = "plausible both as m/s^2 and as g" if ok else "plausible neither as m/s^2 nor as g"
    return None, (f"{name} has no gravity level (mean {np.mean(a):.3g}) and its rms {r:.3g} is "
                  f"{what} (dynamic range {lo:g}-{hi:g} m/s^2)")


def _static(a: np.ndarray) -> bool:
    """A static level that stands out of the motion: |mean| above a quarter of the standard
    deviation (a mean of 10 among swings of +-2000 is no gravity level: mm/s^2; an axle on a
    rough road swings by more than 1 g around its 1 g level)."""
    return abs(float(np.mean(a))) > 0.25 * _rms(a)


def _level_verdict(a: np.ndarray):
    m = float(np.mean(a))
    if not _static(a):
        return None, None
    if GRAVITY_BAND_G[0] <= abs(m) <= GRAVITY_BAND_G[1]:
        return "g", f"mean {m:.4g} ~ 1 g (gravity level)"
    if GRAVITY_BAND_MPS2[0] <= abs(m) <= GRAVITY_BAND_MPS2[1]:
        return "mps2", f"mean {m:.4g} ~ 9.81 m/s^2 (gravity level)"
    return None, None


@_quiet
def acceleration_unit(path, raw: dict, declared: dict, forced: str, notes: list,
                      named: dict | None = None, option: str = "accel_units") -> str:
    """'g' or 'mps2' for all accelerometer channels.

    Rules, the first that applies:

    1. ``forced`` (not ``"auto"``): taken as given;
    2. a recognised ``units`` attribute in ``declared`` (all channels must agree) declares the
       unit as the names do in 4, over them;
    3. the data: per channel the gravity level (mean |m| in 0.8-1.2: g with gravity; in
       7.8-11.8: m/s^2 with gravity), else the magnitude of the dynamic part
       (:data:`PLAUSIBLE_RMS_MPS2`: "mps2" is plausible when the rms r is in the range, "g"
       when 9.80665 r is; exactly one plausible decides). Channels giving different definite
       verdicts are refused;
    4. the unit the columns' names declare (``named``: {channel: unit}), when the data give no
       definite verdict; a definite verdict against the declaration is refused, with the
       evidence and the option that overrides it, and so is an rms beyond any vehicle's in the
       declared unit (:data:`PLAUSIBLE_RMS_MPS2`'s ceilings: mm/s^2 or milli-g);
    5. nothing declared and the data ambiguous: refused (scale alone cannot tell g from m/s^2
       on most gravity-free records: the factor 9.81 is smaller than the spread of road
       roughness x speed).
    """
    if forced != "auto":
        notes.append(f"accelerations taken as {'g' if forced == 'g' else 'm/s^2'} "
                     f"({option}={forced!r} given)")
        return forced
    said = {}
    for name in raw:
        if name in declared:
            key = unit_key(declared[name])
            if key in G_UNITS:
                said[name] = "g"
            elif key in MPS2_UNITS:
                said[name] = "mps2"
            else:
                notes.append(f"{name}: units attribute {declared[name]!r} not recognised, ignored")
    if said and len(set(said.values())) > 1:
        raise _error(path, "accelerometer units attributes disagree ("
                           + ", ".join(f"{n} {declared[n]!r}" for n in said)
                           + f"); pass {option}")
    how = "name"
    if said:   # the file's units attribute declares, over the names
        unit = next(iter(said.values()))
        named, how = {n: unit for n in raw}, f"units attribute {declared[next(iter(said))]!r}"
    verdicts, why, ambiguous = {}, {}, []
    for name, a in raw.items():
        v, w = _level_verdict(a)
        if v is None:
            v, w = _magnitude_verdict(name, a)
        if v is None:
            ambiguous.append(w)
        else:
            verdicts[name], why[name] = v, w
    units = set(verdicts.values())
    if len(units) > 1:
        raise _error(path, "accelerometer channels disagree on the unit ("
                           + "; ".join(f"{n}: {why[n]}" for n in verdicts)
                           + f"); pass {option}")
    named = {n: u for n, u in (named or {}).items() if n in raw}
    if named:
        name_unit = set(named.values()).pop()
        said_as = "m/s^2" if name_unit == "mps2" else "g"
        by = "named" if how == "name" else f"declared ({how})"
        against = [n for n, v in verdicts.items() if v != name_unit]
        if against:
            n = against[0]
            other = verdicts[n]
            raise _error(path, f"column {n} is {by} in {said_as} "
                               f"but looks like {'g' if other == 'g' else 'm/s^2'}: {why[n]}; convert "
                               f"it (x {STANDARD_GRAVITY} for g to m/s^2) or pass {option} {other}; "
                               f"if it is in {said_as} as {by}, pass {option} {name_unit}")
        for n, a in raw.items():   # beyond any vehicle in the declared unit: mm/s^2, milli-g
            r = _rms(a) * (STANDARD_GRAVITY if name_unit == "g" else 1.0)
            hi = _rms_range(n)[1]
            if r > hi:
                raise _error(path, f"column {n} ({by} in {said_as}) has an rms of {r:.4g} m/s^2, "
                                   f"beyond the {hi:g} m/s^2 of any road vehicle's "
                                   f"{'axle' if 'axle' in n else 'body'}: in mm/s^2, cm/s^2 or "
                                   f"milli-g? convert it, or pass {option} {name_unit} if it is "
                                   "right")
        agree = "; ".join(f"{n} {why[n]}" for n in verdicts)
        source = "the columns' names" if how == "name" else f"the file's {how}"
        notes.append(f"accelerations in {said_as}: {source} ({', '.join(named)}); "
                     + (f"the data agree ({agree})" if agree else "the data cannot tell"))
        return name_unit
    if not units:
        raise _error(path, "cannot tell g from m/s^2: " + "; ".join(ambiguous)
                           + f"; pass {option} g or mps2")
    unit = units.pop()
    notes.append(f"accelerations assumed in {'g (x 9.80665 to m/s^2)' if unit == 'g' else 'm/s^2'}: "
                 + "; ".join(f"{n} {why[n]}" for n in verdicts)
                 + ("" if len(verdicts) == len(raw) else
                    f"; {', '.join(n for n in raw if n not in verdicts)} taken in the same unit"))
    return unit


@_quiet
def remove_gravity(path, name: str, a: np.ndarray, mode: str, notes: list,
                   option: str = "gravity") -> tuple[np.ndarray, str]:
    """The channel [m/s^2] with gravity handled per ``mode``; and what was done.

    ``"auto"``: 7.8 <= |mean| <= 11.8 m/s^2, above a quarter of the channel's standard
    deviation (a static level) -> gravity present: the record's mean is subtracted
    (static gravity plus the sensor's offset; the note gives the mean, its difference from
    9.80665 and how much the mean of each tenth of the record differs — a slowly varying
    offset would need a high-pass, which is not applied); |mean| < 1 m/s^2 or below half the
    channel's standard deviation (a level lost in the motion: no static level) -> no gravity,
    unchanged;
    anything else -> refused (a static level that is neither ~0 nor ~1 g: a tilted or
    mis-scaled sensor). ``"remove"``: the record's mean is subtracted whatever it is;
    ``"keep"``: nothing is changed. A negative level (axis pointing down) is noted.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        m = float(np.mean(a))
        blocks = [float(np.mean(b)) for b in np.array_split(a, 10) if b.size]
    drift = max(blocks) - min(blocks)
    drift_txt = (f"the means of the record's tenths differ by up to {drift:.3g} m/s^2; a slowly "
                 "varying offset would need a high-pass, not applied")
    sign = (" (negative: the sensor axis may point down; the sign was not changed)"
            if m < 0 else "")
    if mode == "keep":
        notes.append(f"{name}: kept as logged ({option}='keep'), mean {m:.4g} m/s^2")
        return a, "kept"
    if mode == "remove":
        notes.append(f"{name}: subtracted the record's mean {m:.4g} m/s^2 ({option}='remove'){sign}; "
                     + drift_txt)
        return a - m, "removed (forced): record mean subtracted"
    if GRAVITY_BAND_MPS2[0] <= abs(m) <= GRAVITY_BAND_MPS2[1] and _static(a):
        notes.append(f"{name}: gravity included (mean {m:.4g} m/s^2); subtracted the record's mean "
                     f"{m:.4g} m/s^2 (static gravity {STANDARD_GRAVITY:g} + sensor offset "
                     f"{abs(m) - STANDARD_GRAVITY:+.3g}){sign}; {drift_txt}")
        return a - m, "removed: record mean subtracted"
    if abs(m) < NO_GRAVITY_MPS2 or abs(m) < 0.5 * _rms(a):
        notes.append(f"{name}: no gravity level (mean {m:.3g} m/s^2), left unchanged")
        return a, "absent"
    raise _error(path, f"{name}: mean {m:.3g} m/s^2 is neither ~0 nor ~{STANDARD_GRAVITY:.2f} "
                       "(gravity): cannot tell whether gravity is included (tilted or mis-scaled "
                       f"sensor?); pass {option} remove or keep" + (
                           "" if not 0.8 <= abs(m) <= 1.2 else " (or accel_units g)"))


# ----------------------------------------------------------------------------- speed
def track_length(lat: np.ndarray, lon: np.ndarray) -> float:
    """Great-circle length [m] along consecutive fixes (haversine)."""
    p, q = np.radians(lat), np.radians(lon)
    h = (np.sin(np.diff(p) / 2) ** 2
         + np.cos(p[:-1]) * np.cos(p[1:]) * np.sin(np.diff(q) / 2) ** 2)
    return float(np.sum(2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(h, 0, 1)))))


@_quiet
def speed_unit(path, t, v_filled, v_max, declared: str | None, forced: str,
               distance, fixes, notes: list, named: bool = False,
               option: str = "speed_units") -> str:
    """'kmh' or 'mps' for the speed column.

    Rules, the first that applies: 1. ``forced``; 2. a recognised ``units`` attribute
    (:data:`KMH_UNITS`, :data:`MPS_UNITS`); 3. a reference distance — the ``distance_m``
    column's span, or the GPS track (great-circle length along the fixes ``(idx, lat, lon)``
    between the first and last fix), if at least :data:`MIN_REFERENCE_M` long: the speed
    integrated over the same time span read as km/h and as m/s (they differ by 3.6); the one
    within :data:`SPEED_REFERENCE_TOLERANCE` (25 %) of the reference is taken, neither is
    refused, and one against the column's name (``named``: the column is ``speed_kmh`` in the
    file) is refused with both distances; 4. the column's name (``named``: km/h); 5. the
    maximum: above :data:`MAX_SPEED_MPS` (40; 144 km/h as m/s) km/h, else refused (30 km/h
    and 30 m/s are both road speeds).
    """
    if forced != "auto":
        notes.append(f"speed taken as {'km/h' if forced == 'kmh' else 'm/s'} "
                     f"({option}={forced!r} given)")
        return forced
    if declared is not None:
        key = unit_key(declared)
        if key in KMH_UNITS or key in MPS_UNITS:
            unit = "kmh" if key in KMH_UNITS else "mps"
            notes.append(f"speed in {'km/h' if unit == 'kmh' else 'm/s'}: the file's units "
                         f"attribute {declared!r}")
            return unit
        notes.append(f"speed_kmh: units attribute {declared!r} not recognised, ignored")
    ref = None
    if distance is not None and distance[-1] - distance[0] >= MIN_REFERENCE_M:
        ref = (float(distance[-1] - distance[0]), 0, t.size - 1, "the distance_m column")
    elif fixes is not None and fixes[0].size >= 2:
        idx, lat, lon = fixes
        length = track_length(lat[idx], lon[idx])
        if length >= MIN_REFERENCE_M:
            ref = (length, int(idx[0]), int(idx[-1]), "the GPS track (lat/lon fixes)")
    if ref is not None:
        length, i0, i1, what = ref
        as_kmh = float(np.ptp(sampling.distance_from_speed(t[i0:i1 + 1], v_filled[i0:i1 + 1])))
        ratios = {"kmh": as_kmh / length, "mps": 3.6 * as_kmh / length}
        unit = min(ratios, key=lambda u: abs(math.log(max(ratios[u], 1e-300))))
        if abs(ratios[unit] - 1) > SPEED_REFERENCE_TOLERANCE:
            raise _error(path, f"speed_kmh integrated over {t[i1] - t[i0]:.4g} s gives "
                               f"{as_kmh:.4g} m as km/h and {3.6 * as_kmh:.4g} m as m/s; {what} "
                               f"gives {length:.4g} m: neither within "
                               f"{100 * SPEED_REFERENCE_TOLERANCE:g} %; pass {option}")
        if named and unit != "kmh":
            raise _error(path, f"column speed_kmh is named in km/h but integrated over "
                               f"{t[i1] - t[i0]:.4g} s it gives {as_kmh:.4g} m as km/h and "
                               f"{3.6 * as_kmh:.4g} m as m/s against {length:.4g} m from {what}: "
                               f"in m/s? convert it (x 3.6) or pass {option} mps")
        notes.append(f"speed {'in km/h' if unit == 'kmh' else 'assumed in m/s (x 3.6 to km/h)'}: "
                     f"integrated over {t[i1] - t[i0]:.4g} s it gives {ratios[unit] * length:.4g} m "
                     f"against {length:.4g} m from {what} (as "
                     f"{'m/s' if unit == 'kmh' else 'km/h'}: {ratios['mps' if unit == 'kmh' else 'kmh'] * length:.4g} m)")
        return unit
    if named:
        notes.append("speed in km/h: the column's name speed_kmh (no distance_m column or GPS "
                     "track to check it against)")
        return "kmh"
    if v_max > MAX_SPEED_MPS:
        notes.append(f"speed assumed in km/h: its maximum {v_max:.4g} exceeds {MAX_SPEED_MPS:g} "
                     f"({MAX_SPEED_MPS * 3.6:g} km/h as m/s); no distance column or GPS track to check")
        return "kmh"
    raise _error(path, f"cannot tell whether the speed column is in km/h or m/s: its maximum "
                       f"{v_max:.4g} does not exceed {MAX_SPEED_MPS:g} and there is no distance_m "
                       f"column or lat/lon track (>= {MIN_REFERENCE_M:g} m) to check it against; "
                       f"pass {option} kmh or mps")
