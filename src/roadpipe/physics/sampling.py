"""From a logger record to the models' distance grid: the one implementation.

A data logger samples accelerations in time (typically 100-1000 Hz) with the vehicle's speed
beside them; the networks work in distance, on a uniform grid of spacing dx (0.25 m), and were
trained on responses sampled ideally: the 8th-order Butterworth anti-alias low-pass at 0.4 x
the output rate applied forwards and backwards (zero phase, no delay;
``roadpipe.physics.vehicle.simulate(antialias="zero_phase")``, DESIGN: sensor timing). A record must
reach the grid through the same filter, or it carries a delay (about two samples, 0.5 m, for
the causal filter) that the training data lack.

Steps, each a pure function:

1. :func:`distance_from_speed` — position of every sample from the logged speed
   (trapezoidal integral; a stop gives repeated positions, not a division by zero).
2. :func:`apply_sensor_delay` — times corrected for a logger's known delay;
   :func:`positions_at` evaluates the drive's position at those times.
3. :func:`to_distance_grid` — repeated positions merged, cubic-spline interpolation to a
   fine uniform grid, zero-phase low-pass at 0.4 / dx cycles/m, sampling of the grid
   ``start + k dx``.

``roadpipe reconstruct`` (:func:`roadpipe.reconstruction.readers.read_record`,
:func:`roadpipe.reconstruction.readers.resample`) and the generalisation test set both call these.
Imports: numpy at import time; scipy and :mod:`roadpipe.physics.vehicle` inside the functions.
"""

from __future__ import annotations

import math

import numpy as np

from roadpipe.physics.filters import butter_sos, sosfiltfilt
from roadpipe.physics import vehicle

#: Anti-alias modes of :func:`to_distance_grid`.
ANTIALIAS_MODES = ("zero_phase", "causal")
#: The fine grid of :func:`to_distance_grid` divides dx into m = max(4, ceil(dx / median
#: step)) parts, at most this many (bounds the memory of a record logged while creeping).
MAX_SUBDIVISION = 256
#: Relative tolerance on spacings (a record "at dx", a grid point "on" a position).
_RTOL = 1e-4


def finite_vector(name: str, values) -> np.ndarray:
    """``values`` as a 1-D float array; ``ValueError`` naming ``name`` if it is not 1-D or
    holds NaN/inf (first bad index given)."""
    a = np.asarray(values, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        raise ValueError(f"{name} has {int(bad.sum())} NaN/inf value(s), first at index "
                         f"{int(np.argmax(bad))}")
    return a


_vector = finite_vector


#: Largest sensor delay [s] accepted: a logger's anti-alias filter delays by milliseconds, a
#: GPS-stamped IMU by up to about a second; 10 s is beyond any logger and is a unit mistake.
MAX_SENSOR_DELAY_S = 10.0


def check_delay(delay_s) -> float:
    """``delay_s`` as a float [s]; ValueError unless finite, >= 0 and at most
    :data:`MAX_SENSOR_DELAY_S` (one line)."""
    try:
        d = float(delay_s)
    except (TypeError, ValueError):
        raise ValueError(f"sensor delay must be a number [s], got {delay_s!r}") from None
    if not (math.isfinite(d) and d >= 0):
        raise ValueError(f"sensor delay must be finite and >= 0 [s] (a logger's known "
                         f"filter delay), got {delay_s!r}")
    if d > MAX_SENSOR_DELAY_S:
        raise ValueError(f"sensor delay {d:g} s is beyond the {MAX_SENSOR_DELAY_S:g} s any logger "
                         "has (a filter delays by milliseconds); in ms? give it in seconds")
    return d


def distance_from_speed(time_s, speed_kmh, start_m: float = 0.0) -> np.ndarray:
    """Position of every sample of a time-logged drive: the integral of its speed.

    x_0 = start_m, x_i = x_{i-1} + (v_{i-1} + v_i) / 2 (t_i - t_{i-1}), v = speed / 3.6
    (trapezoidal rule, exact for a speed linear between samples).

    Parameters
    ----------
    time_s : array_like, shape (N,)
        Sample times [s], strictly increasing, N >= 2.
    speed_kmh : array_like, shape (N,) or float
        Speed at each sample [km/h], >= 0 (a stop gives repeated positions); a scalar is a
        constant speed.
    start_m : float
        Position of the first sample [m].

    Returns
    -------
    numpy.ndarray, shape (N,)
        Position [m], non-decreasing.

    Raises
    ------
    ValueError
        Non-finite values, shapes that differ, fewer than 2 samples, time not strictly
        increasing, a negative speed.
    """
    t = _vector("time_s", time_s)
    if np.ndim(speed_kmh) == 0:  # a constant speed
        speed_kmh = np.full(t.shape, float(speed_kmh))
    v = _vector("speed_kmh", speed_kmh)
    if v.shape != t.shape:
        raise ValueError(f"speed_kmh has {v.size} samples, time_s {t.size}")
    if t.size < 2:
        raise ValueError(f"need at least 2 samples, got {t.size}")
    steps = np.diff(t)
    if (steps <= 0).any():
        raise ValueError(f"time_s must increase strictly (first fault at index "
                         f"{int(np.argmax(steps <= 0)) + 1})")
    if (v < 0).any():
        raise ValueError(f"speed_kmh must be >= 0 (first negative value at index "
                         f"{int(np.argmax(v < 0))})")
    if not math.isfinite(start_m):
        raise ValueError(f"start_m must be finite, got {start_m!r}")
    vm = v / 3.6  # [m/s]
    return float(start_m) + np.concatenate([[0.0], np.cumsum(0.5 * (vm[1:] + vm[:-1]) * steps)])


def apply_sensor_delay(time_s, delay_s: float) -> np.ndarray:
    """Times the logged accelerations describe, for a logger with a known delay.

    Sign convention: a sample logged at ``t`` describes the vehicle at ``t - delay_s``
    (a causal filter's group delay makes the logger late), so the corrected time is
    ``t - delay_s``; a road feature then moves back by ``delay x speed`` in distance.

    Parameters
    ----------
    time_s : array_like
        Logged sample times [s].
    delay_s : float
        The logger's delay [s], finite and >= 0.

    Returns
    -------
    numpy.ndarray
        Corrected times [s], same shape.
    """
    return _vector("time_s", np.atleast_1d(time_s)) - check_delay(delay_s)


def positions_at(time_s, distance_m, at_s) -> np.ndarray:
    """Position of a drive at times ``at_s``, from its track ``(time_s, distance_m)``.

    Linear between samples; before the first (after the last) sample the drive continues at
    its first (last) step's speed, so a corrected time :func:`apply_sensor_delay` moved before
    the log's start still has a position.

    Parameters
    ----------
    time_s : array_like, shape (N,)
        Track times [s], strictly increasing, N >= 2.
    distance_m : array_like, shape (N,)
        Track positions [m], non-decreasing.
    at_s : array_like
        Query times [s].

    Returns
    -------
    numpy.ndarray
        Positions [m] at ``at_s``.
    """
    t, x = _vector("time_s", time_s), _vector("distance_m", distance_m)
    q = _vector("at_s", np.atleast_1d(at_s))
    if t.size != x.size or t.size < 2:
        raise ValueError(f"time_s ({t.size}) and distance_m ({x.size}) need the same length >= 2")
    if (np.diff(t) <= 0).any():
        raise ValueError("time_s must increase strictly")
    out = np.interp(q, t, x)
    lo, hi = q < t[0], q > t[-1]
    out[lo] = x[0] + (q[lo] - t[0]) * (x[1] - x[0]) / (t[1] - t[0])
    out[hi] = x[-1] + (q[hi] - t[-1]) * (x[-1] - x[-2]) / (t[-1] - t[-2])
    return out


def _merge_repeats(x: np.ndarray, channels: dict) -> tuple[np.ndarray, dict, int]:
    """Unique positions; channels averaged over the samples that share one (a stop).
    ``x`` non-decreasing (checked by the caller)."""
    if x.size < 2 or (x[1:] != x[:-1]).all():   # no repeat: nothing to sort or average
        return x, channels, 0
    xu, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    if xu.size == x.size:
        return x, channels, 0
    merged = {k: np.bincount(inverse, weights=a) / counts for k, a in channels.items()}
    return xu, merged, int(x.size - xu.size)


#: Most grid points a record may give: 4e7 is 10 000 km at 0.25 m, beyond any one drive; a
#: larger grid comes from distances in other units (and would need tens of GB to resample).
MAX_GRID_POINTS = 40_000_000
#: Most grid points per distinct input position: a record sampled 64 times more coarsely than
#: the grid (16 m apart at 0.25 m) has no road to reconstruct between its samples.
MAX_UPSAMPLING = 64


def to_distance_grid(distance_m, channels: dict, dx_m: float, *, start_m: float | None = None,
                     antialias: str = "zero_phase",
                     linear: tuple = ()) -> tuple[np.ndarray, dict, str | None]:
    """Put a record sampled at non-decreasing positions on the uniform grid ``start + k dx``.

    One function because the resampling's steps (merge stops, interpolate, filter, sample)
    share the fine grid; it is the one implementation every path calls.

    1. Samples at the same position (a stop) are merged: their channels are averaged.
    2. The grid is every ``start_m + k dx_m`` (k integer, possibly negative) within
       [first position, last position]; no point outside the record is invented.
    3. A record finer than ``dx_m`` (median step < dx) is interpolated by a cubic spline
       (not-a-knot; linear interpolation would lose about (2 pi n h)^2 / 12 of the amplitude
       at n cycles/m from a step h, 1 % at 1 cycle/m from 0.056 m) to the fine uniform grid
       ``start_m + j dx / m``, m = max(4, ceil(dx / median step)) (at most
       :data:`MAX_SUBDIVISION`), which holds every grid point; low-passed there by the
       training logger's 8th-order Butterworth at 0.4 / dx cycles/m
       (:data:`roadpipe.physics.vehicle.ANTIALIAS_ORDER`, :data:`~roadpipe.physics.vehicle.ANTIALIAS_CUTOFF_FRACTION`),
       applied forwards and backwards (``"zero_phase"``: no delay, squared magnitude, as
       ``vehicle.simulate(antialias="zero_phase")`` samples the training data) or forwards
       only (``"causal"``: the older logger, delay about 5.13 / (2 pi fc), two samples); and
       sampled at the grid points. Steps locally finer than dx / m (slow driving) are point
       sampled by the interpolation, not averaged.
    4. A record as coarse as dx or coarser is linearly interpolated only: wavelengths
       shorter than twice its step are missing and stay missing.
    5. The channels named in ``linear`` (slow signals: the speed) are linearly interpolated
       from the merged positions in every case: a speed is piecewise linear between GPS
       fixes already, has nothing near the anti-alias band, and a spline would overshoot
       below 0 next to a stop; leaving it out of the spline and the filter is a third of
       their work for a record of two accelerations and a speed.

    A record already on the grid (uniform at dx within 1e-4 relative, first position on it)
    is returned unchanged, with note None.

    Parameters
    ----------
    distance_m : array_like, shape (N,)
        Position of each sample [m], non-decreasing (e.g. :func:`distance_from_speed`).
    channels : dict of str to array_like, shape (N,)
        Signals at those positions (accelerations [m/s^2]).
    dx_m : float
        Grid spacing [m], > 0.
    start_m : float, optional
        Grid origin [m] (default: the first position). The generalisation set passes 0.0 to
        align with the road's grid.
    antialias : {"zero_phase", "causal"}
        Low-pass used when the record is finer than dx.
    linear : tuple of str
        Channels interpolated linearly only (item 5); unknown names are an error.

    Returns
    -------
    grid_m : numpy.ndarray
        The grid [m].
    channels_on_grid : dict of str to numpy.ndarray
        Each channel on ``grid_m``.
    note : str or None
        One sentence saying what was done; None when the record was already on the grid.

    Raises
    ------
    ValueError
        Non-finite values, channels of another length, decreasing positions, fewer than 2
        distinct positions, dx <= 0, no grid point within the record, unknown ``antialias``,
        a grid beyond :data:`MAX_GRID_POINTS` or :data:`MAX_UPSAMPLING` points per position.
    """
    import scipy.interpolate
    import scipy.signal

    x = _vector("distance_m", distance_m)
    chans = {k: _vector(k, a) for k, a in channels.items()}
    for k, a in chans.items():
        if a.size != x.size:
            raise ValueError(f"channel {k} has {a.size} samples, distance_m {x.size}")
    try:
        dx = float(dx_m)
    except (TypeError, ValueError):
        dx = math.nan
    if not (math.isfinite(dx) and dx > 0):
        raise ValueError(f"dx_m must be finite and > 0, got {dx_m!r}")
    unknown = [k for k in linear if k not in chans]
    if unknown:
        raise ValueError(f"linear names channel(s) {', '.join(map(repr, unknown))} the record "
                         "does not have")
    if antialias not in ANTIALIAS_MODES:
        raise ValueError(f"antialias must be one of {', '.join(ANTIALIAS_MODES)}, got {antialias!r}")
    if x.size and (np.diff(x) < 0).any():
        raise ValueError(f"distance_m decreases (first at index {int(np.argmax(np.diff(x) < 0)) + 1})")
    x, chans, merged = _merge_repeats(x, chans)
    if x.size < 2:
        raise ValueError(f"need at least 2 distinct positions, got {x.size}")
    x0 = float(x[0]) if start_m is None else float(start_m)
    if not math.isfinite(x0):
        raise ValueError(f"start_m must be finite, got {start_m!r}")
    steps = np.diff(x)
    h = float(np.median(steps))
    uniform = np.max(np.abs(steps - h)) <= _RTOL * h
    k0 = math.ceil((x[0] - x0) / dx - _RTOL)
    k1 = math.floor((x[-1] - x0) / dx + _RTOL)
    if k1 < k0:
        raise ValueError(f"no grid point {x0:g} + k {dx:g} m within the record "
                         f"({x[0]:g}-{x[-1]:g} m)")
    n_grid = k1 - k0 + 1
    if n_grid > MAX_GRID_POINTS or n_grid > MAX_UPSAMPLING * x.size:
        raise ValueError(
            f"the record spans {x[-1] - x[0]:.6g} m with {x.size} distinct positions (median "
            f"step {h:.4g} m): {n_grid} grid points at {dx:g} m would "
            + ("exceed the " + f"{MAX_GRID_POINTS:.0e} points of any drive" if n_grid > MAX_GRID_POINTS
               else f"invent {n_grid / x.size:.0f} points per sample (at most {MAX_UPSAMPLING})")
            + "; distance or speed in other units?")
    grid = x0 + dx * np.arange(k0, k1 + 1)
    on_grid = abs(grid[0] - x[0]) <= _RTOL * dx and grid.size == x.size
    if uniform and abs(h - dx) <= _RTOL * dx and on_grid and not merged:
        return x, chans, None
    said = (f"merged {merged} sample(s) at repeated positions (stops) by averaging, then "
            if merged else "")
    kind = "non-uniform " if not uniform else ""
    out = {}
    if h < dx * (1 - _RTOL):
        m = min(MAX_SUBDIVISION, max(4, math.ceil(dx / h - _RTOL)))
        hf = dx / m
        # fine grid x0 + j hf within the record (same absolute tolerance as the grid)
        j = np.arange(math.ceil((x[0] - x0) / hf - _RTOL * m),
                      math.floor((x[-1] - x0) / hf + _RTOL * m) + 1)
        fine = x0 + hf * j
        pick = (j % m == 0) & (j >= m * k0) & (j <= m * k1)
        fc = vehicle.ANTIALIAS_CUTOFF_FRACTION / dx  # [cycles/m]
        sos = butter_sos(vehicle.ANTIALIAS_ORDER, fc, fs=1.0 / hf)
        # the other channels in one spline and one filter call (column-wise)
        names = [k for k in chans if k not in linear]
        if names:
            a_f = scipy.interpolate.CubicSpline(x, np.column_stack([chans[k] for k in names]),
                                                axis=0)(fine)
            if antialias == "zero_phase":
                a_f = sosfiltfilt(sos, a_f, axis=0,
                                  padlen=min(3 * (2 * len(sos) + 1), a_f.shape[0] - 1))
            else:  # causal, starting at rest on the first value
                a_f = a_f[0] + scipy.signal.sosfilt(sos, a_f - a_f[0], axis=0)
            out = {k: np.ascontiguousarray(a_f[pick, i]) for i, k in enumerate(names)}
        out.update({k: np.interp(grid, x, chans[k]) for k in chans if k in linear})
        out = {k: out[k] for k in chans}   # the caller's order
        how = ("zero-phase (forwards-backwards, no delay, as the training data are sampled)"
               if antialias == "zero_phase" else "causal (delays the record by about 2 samples)")
        note = (f"{said}resampled from {kind}{h:.4g} m (median step) to {dx:g} m: cubic-spline "
                f"interpolation to {hf:.4g} m, {how} 8th-order Butterworth low-pass at "
                f"{fc:.3g} cycles/m, sampled at {x0:g} + k {dx:g} m"
                + (f" ({', '.join(k for k in chans if k in linear)} linearly)" if linear else ""))
    else:
        for k, a in chans.items():
            out[k] = np.interp(grid, x, a)
        note = (f"{said}resampled from {kind}{h:.4g} m (median step) to {dx:g} m by linear "
                f"interpolation only (wavelengths shorter than {2 * h:.3g} m are missing "
                f"from the record)")
    return grid, out, note
