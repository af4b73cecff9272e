"""Stationing: where along the road each sample of a time-logged record was.

A time-logged record's distance is the integral of its speed. An odometer (tyre radius) or a
GPS speed carries a scale error of 0.5-2 %, and the integral accumulates it: 1 % costs band R
0.95 -> 0.34 at the reported positions (DESIGN "Registration"). GPS *positions* do not drift.
This module corrects the integrated speed by the GPS track, bridges the speed's gaps, and
applies a distance scale given or estimated from the accelerations.

Method (:func:`station_by_track`)
---------------------------------
1. The fixes (rows with both ``lat`` and ``lon``) are projected to local metres: geodetic
   WGS84 -> Earth-centred -> east/north of the tangent plane at the fixes' mean position
   (:func:`local_metres`; over a few km the plane's distortion is (d / R)^2 ~ 1e-7, while a
   sphere of mean radius would be 0.3-0.7 % off in the meridian's direction).
2. The track's east and north are fitted as least-squares cubic splines of the integrated
   distance s (:func:`fit_track`), interior knots at equal-count quantiles of the fixes' s,
   about one per :data:`KNOT_M` of track (and at least :data:`FIXES_PER_KNOT` fixes per knot
   interval). The smoothing length matters: GPS errors are correlated over tens of seconds
   (a few metres), and a curve that follows their cross-track wander is longer than the road
   (by about half the mean square of its cross-track slope). Knots ~100 m apart follow a road
   of curvature radius down to ~100 m (a spline cuts a tighter bend, shortening the track).
3. Each fix's along-track coordinate u_i = L(s_i) + (P_i - C(s_i)) . T(s_i) — L the fitted
   curve's arc length from the first fix, T its unit tangent — is regressed on s_i by least
   squares: u = a + s / k. k (integrated distance over true distance) is the speed's scale;
   the stations become ``x0 + (s - x0) / k`` and the speed v / k. Its standard error is the
   least-squares slope's with a Bartlett (Newey-West) long-run variance of the residuals, the
   GPS errors being correlated in time (it is rough when the drive lasts only a few
   correlation times).

Assumptions: one scale for the whole record (a tyre radius, a GPS-speed bias; a slowly varying
error, e.g. a tyre warming, is not modelled); the fixes are of this drive and within tens of
metres of the road (no multipath jumps of hundreds of metres); the road's bends are of a radius
of ~100 m or more (the knot spacing). The accuracy measured on simulated drives is in
``bench/bench_stationing.py``.

Speed gaps (:func:`speed_gaps`, :func:`bridge_gaps`): rows without a speed are interpolated
linearly in time (:func:`roadpipe.reconstruction.readers.fill_speed_gaps`); a gap with fixes
at both ends whose interpolation bound (below) exceeds the track's uncertainty
(sqrt(2) x the fixes' rms residual; gaps longer than ~3 s) is then bridged *by the track*: the speed across it gets a half-sine correction
so that the distance driven across it is k times the distance between the fixes at its ends
(the chord; ~ c^3 / (24 R^2) short on a bend of radius R). Its position uncertainty is the
GPS error at its two ends, sqrt(2) x the fixes' rms residual. Without fixes the uncertainty of
the interpolation in time is bounded: with |acceleration| <= A (:data:`MAX_ACCEL_MPS2`) and
the speeds v0, v1 at the gap's ends T apart, the distance lies within
``(A^2 T^2 - (v1 - v0)^2) / (4 A)`` of the interpolated one (:func:`interpolation_bound_m`).
The shorter gaps stay interpolated in time: a GPS speed logged only on the fix rows has a gap
between every two fixes (0.1-1 s), and bridging each by the chord between two noisy fixes made
the integrated distance the noisy polyline's — 1-3.5 % longer than the road at 5-10 Hz — and the
track's scale with it (the realism drives' stations 0.3-0.7 % off; 0.07-0.3 % interpolated).

Bends: noise-free fixes on a circle of radius 100 m give the track's length within 1e-4 at the
default knots (no corner cutting); on winding roads (``road_centreline``: curvature rms 1/400
1/m) the bench finds the scale unbiased, the station errors those of the GPS error itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from roadpipe.io import InputError

# the map between lat/lon and local metres (re-exported: callers import it from here too)
from roadpipe.physics.geodesy import WGS84_A, WGS84_F, geodetic_from_local, local_metres  # noqa: F401

#: Target spacing of the track spline's interior knots [m of track].
KNOT_M = 100.0
#: Time constant [s] of the GPS errors assumed by the track's generalised least squares
#: (first-order Gauss-Markov; receivers' position errors are correlated over 10-100 s).
GPS_ERROR_TAU_S = 30.0
#: Fewest fixes per knot interval of the track spline.
FIXES_PER_KNOT = 8
#: Fewest fixes, and shortest track [m], for a stationing by the track (else by the speed).
MIN_FIXES = 10
MIN_TRACK_M = 100.0
#: Largest |k - 1| accepted from the track: beyond it the fixes and the speed disagree too
#: much to be the same drive in the units decided (an InputError).
MAX_TRACK_SCALE_ERROR = 0.2
#: Acceleration bound [m/s^2] of the position uncertainty of a gap bridged in time (ordinary
#: driving; a heavy truck stays well below it).
MAX_ACCEL_MPS2 = 1.5
#: Longest distance [s] from a gap's edge to a fix for the gap to count as having a fix there.
FIX_NEAR_GAP_S = 1.0


# ----------------------------------------------------------------------------- fixes
def check_fixes(path, lat, lon, where=None) -> np.ndarray | None:
    """The rows with a fix (bool) of optional ``lat``/``lon`` columns [deg]; None without them.

    One-line InputErrors: one column without the other, a value outside +-90 / +-180 degrees,
    a row with only one of the two."""
    if lat is None and lon is None:
        return None
    if (lat is None) != (lon is None):
        have, lack = ("lat", "lon") if lon is None else ("lon", "lat")
        raise InputError(f"{path}: a {have} column without {lack}: give both or neither")
    lat, lon = np.asarray(lat, float), np.asarray(lon, float)
    where = where or (lambda i: f"sample {i}")
    for name, a, lim in (("lat", lat, 90.0), ("lon", lon, 180.0)):
        bad = np.isfinite(a) & (np.abs(a) > lim)
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(f"{path}: {name} {a[i]:g} is outside +-{lim:g} degrees ({where(i)})")
    half = np.isfinite(lat) != np.isfinite(lon)
    if half.any():
        i = int(np.argmax(half))
        raise InputError(f"{path}: a row with {'lat' if np.isfinite(lat[i]) else 'lon'} but no "
                         f"{'lon' if np.isfinite(lat[i]) else 'lat'} ({where(i)})")
    return np.isfinite(lat) & np.isfinite(lon)


# ----------------------------------------------------------------------------- track fit
@dataclass
class TrackFit:
    """Result of :func:`fit_track`: the speed's scale k (integrated / true distance), its
    standard error, the fixes' rms residual from the fitted track and line [m], the number of
    fixes, the track's length between the first and last fix [m]."""
    scale: float
    std_error: float
    rms_residual_m: float
    n_fixes: int
    track_m: float
    knots: int


def _polyline_m(east, north, min_step_m: float = 10.0) -> float:
    """Length of the fixes' polyline through points at least ``min_step_m`` apart [m]."""
    keep = [0]
    for i in range(1, east.size):
        if math.hypot(east[i] - east[keep[-1]], north[i] - north[keep[-1]]) >= min_step_m:
            keep.append(i)
    if keep[-1] != east.size - 1:
        keep.append(east.size - 1)
    return float(np.sum(np.hypot(np.diff(east[keep]), np.diff(north[keep]))))


def _long_run_variance(x: np.ndarray, e: np.ndarray) -> float:
    """Newey-West long-run variance of x_i e_i (Bartlett weights), the lag window set to three
    times the lag at which the residuals' autocorrelation first falls below 1/e."""
    n = e.size
    e0 = e - e.mean()
    var = float(np.dot(e0, e0)) / n
    lag = 1
    if var > 0:
        ac = np.correlate(e0, e0, "full")[n - 1:] / (n * var)
        below = np.flatnonzero(ac < math.exp(-1))
        lag = int(below[0]) if below.size else n
    band = int(min(n - 1, max(1, 3 * lag)))
    z = x * e
    lrv = float(np.dot(z, z))
    for j in range(1, band + 1):
        lrv += 2.0 * (1.0 - j / (band + 1)) * float(np.dot(z[j:], z[:-j]))
    return lrv


def fit_track(s_m, east_m, north_m, *, knot_m: float = KNOT_M, fix_t=None,
              tau_s: float | None = None) -> TrackFit:
    """Fit the fixes' track as cubic splines of the integrated distance and return the scale.

    ``s_m`` [m]: the integrated distance at each fix (non-decreasing, in time order);
    ``east_m``, ``north_m`` [m]: the fixes in local metres (:func:`local_metres`). Method in
    the module docstring. The knots depend on the fixes' count and track length only, so a
    record stationed by its track and fitted again gives k = 1.
    """
    from scipy.interpolate import make_lsq_spline

    s, E, N = (np.asarray(a, float) for a in (s_m, east_m, north_m))
    track = _polyline_m(E, N)
    n_int = int(max(0, min(track / knot_m, s.size / FIXES_PER_KNOT - 1)))
    interior = np.quantile(s, np.arange(1, n_int + 1) / (n_int + 1)) if n_int else np.array([])
    interior = np.unique(interior[(interior > s[0]) & (interior < s[-1])])
    t = np.concatenate([[s[0]] * 4, interior, [s[-1]] * 4])
    try:
        fe, fn = make_lsq_spline(s, E, t, k=3), make_lsq_spline(s, N, t, k=3)
    except (ValueError, np.linalg.LinAlgError):   # Schoenberg-Whitney: fall back to fewer knots
        t = np.concatenate([[s[0]] * 4, [s[-1]] * 4])
        fe, fn = make_lsq_spline(s, E, t, k=3), make_lsq_spline(s, N, t, k=3)
    de, dn = fe.derivative(), fn.derivative()
    grid = np.linspace(s[0], s[-1], int(min(20000, max(200, 2 * (s[-1] - s[0])))))
    speed = np.hypot(de(grid), dn(grid))
    L = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(grid))])
    tx, ty = de(s), dn(s)
    norm = np.hypot(tx, ty)
    norm = np.where(norm > 0, norm, 1.0)
    rx, ry = E - fe(s), N - fn(s)
    along = (rx * tx + ry * ty) / norm
    cross = (rx * ty - ry * tx) / norm
    u = np.interp(s, grid, L) + along
    if fix_t is not None and tau_s:
        # generalised least squares for first-order Gauss-Markov errors of time constant tau
        phi = np.exp(-np.diff(np.asarray(fix_t, float)) / tau_s)
        w = 1.0 / np.sqrt(1.0 - phi**2)
        X = np.column_stack([np.concatenate([[1.0], (1 - phi) * w]),
                             np.concatenate([[s[0]], (s[1:] - phi * s[:-1]) * w])])
        y = np.concatenate([[u[0]], (u[1:] - phi * u[:-1]) * w])
        coef, *_ = np.linalg.lstsq(X, y, rcond=None)
        a, b = float(coef[0]), float(coef[1])
        e = u - a - b * s
        r = y - X @ coef
        cov = np.linalg.inv(X.T @ X) * float(np.dot(r, r)) / max(1, y.size - 2)
        se_b = math.sqrt(cov[1, 1])
    else:
        xm = s - s.mean()
        b = float(np.dot(xm, u - u.mean()) / np.dot(xm, xm))
        a = float(u.mean() - b * s.mean())
        e = u - a - b * s
        se_b = math.sqrt(max(_long_run_variance(xm, e), 0.0)) / float(np.dot(xm, xm))
    k = 1.0 / b if b > 0 else math.nan
    rms = float(np.sqrt(np.mean(e**2 + cross**2)))
    return TrackFit(k, se_b / b**2 if b > 0 else math.nan, rms, int(s.size), float(L[-1]),
                    int(interior.size))


# ----------------------------------------------------------------------------- gaps
@dataclass
class Gap:
    """A stretch of a time-logged record without a speed value: from the last value before it
    to the first after (the record's start / end at its ends) [s], where it is."""
    t_from: float
    t_to: float
    where: str
    method: str = "time"           # how it was bridged: "time" or "track"
    uncertainty_m: float = math.nan

    @property
    def length_s(self) -> float:
        return self.t_to - self.t_from


def speed_gaps(time_s, speed_kmh) -> list[Gap]:
    """The gaps (rows with a NaN speed) of a time-logged record, in time order."""
    t = np.asarray(time_s, float)
    ok = np.isfinite(np.asarray(speed_kmh, float))
    idx = np.flatnonzero(ok)
    if ok.all() or idx.size == 0:
        return []
    gaps = []
    if idx[0] > 0:
        gaps.append(Gap(float(t[0]), float(t[idx[0]]), "at the start of the record"))
    for j in np.flatnonzero(np.diff(idx) > 1):
        gaps.append(Gap(float(t[idx[j]]), float(t[idx[j + 1]]), "between speed values"))
    if idx[-1] < t.size - 1:
        gaps.append(Gap(float(t[idx[-1]]), float(t[-1]), "at the end of the record"))
    return gaps


def interpolation_bound_m(length_s: float, v0_mps: float, v1_mps: float,
                          accel_mps2: float = MAX_ACCEL_MPS2) -> float:
    """Largest distance error [m] of the linear interpolation in time of the speed across a
    gap of ``length_s`` [s] between speeds ``v0_mps`` and ``v1_mps`` [m/s], for any speed
    history with |acceleration| <= ``accel_mps2`` [m/s^2]: ``(A^2 T^2 - dv^2) / (4 A)``
    (the area between the line and the envelope ``min(v0 + A t, v1 + A (T - t))``); with
    A the larger of the bound and |dv| / T. A gap at the record's end (one speed known, held)
    has the envelope ``v0 + A t``: ``A T^2 / 2``."""
    T = float(length_s)
    dv = abs(float(v1_mps) - float(v0_mps))
    A = max(float(accel_mps2), dv / T if T > 0 else 0.0)
    if not math.isfinite(v1_mps) or not math.isfinite(v0_mps):
        return 0.5 * A * T * T
    return (A * A * T * T - dv * dv) / (4.0 * A) if A > 0 else 0.0


def bridge_gaps(time_s, speed_kmh, gaps: list[Gap], fix_t, fix_e, fix_n, scale: float,
                gps_error_m: float) -> np.ndarray:
    """The speed [km/h] with the gaps that have a fix at both ends (within
    :data:`FIX_NEAR_GAP_S`) bridged by the track: a half-sine ``c sin(pi (t - t0) / T)`` added
    over the gap so that the integrated distance between the two fixes is ``scale`` times the
    distance between them (the fixes' polyline, the chord without fixes inside); a correction
    that would make the speed negative leaves the gap as it was, and so does a gap whose
    interpolation in time is the surer (:func:`interpolation_bound_m` at most
    ``sqrt(2) gps_error_m``: a short gap, e.g. between two fixes). Sets each gap's ``method``
    and ``uncertainty_m`` (``sqrt(2) gps_error_m`` for the track, else
    :func:`interpolation_bound_m`)."""
    t = np.asarray(time_s, float)
    v = np.array(speed_kmh, float)
    fix_t = np.asarray(fix_t, float)
    for g in gaps:
        i0, i1 = int(np.searchsorted(t, g.t_from)), int(np.searchsorted(t, g.t_to))
        v0 = v[i0] / 3.6 if g.where != "at the start of the record" else math.nan
        v1 = v[min(i1, t.size - 1)] / 3.6 if g.where != "at the end of the record" else math.nan
        g.method, g.uncertainty_m = "time", interpolation_bound_m(
            g.length_s, v0 if math.isfinite(v0) else v1, v1 if math.isfinite(v1) else v0)
        if not (math.isfinite(v0) and math.isfinite(v1)):
            g.uncertainty_m = interpolation_bound_m(g.length_s, 0.0, math.nan)
        if fix_t.size < 2 or not math.isfinite(scale):
            continue
        if not g.uncertainty_m > math.sqrt(2.0) * gps_error_m:
            # the interpolation in time is the surer (every short gap of a speed logged only
            # on the fix rows): the track would put the fixes' noise into the distance
            continue
        a = int(np.searchsorted(fix_t, g.t_from, side="right")) - 1
        b = int(np.searchsorted(fix_t, g.t_to, side="left"))
        if a < 0 or b >= fix_t.size or g.t_from - fix_t[a] > FIX_NEAR_GAP_S \
                or fix_t[b] - g.t_to > FIX_NEAR_GAP_S:
            continue
        d_track = _polyline_m(fix_e[a:b + 1], fix_n[a:b + 1])
        ta, tb = fix_t[a], fix_t[b]
        inside = (t >= ta) & (t <= tb)
        ti, vi = t[inside], v[inside] / 3.6
        driven = float(np.sum(0.5 * (vi[1:] + vi[:-1]) * np.diff(ti)))
        T = g.t_to - g.t_from
        c = (scale * d_track - driven) / (2.0 * T / math.pi)
        gap = (t > g.t_from) & (t < g.t_to)
        new = v[gap] / 3.6 + c * np.sin(math.pi * (t[gap] - g.t_from) / T)
        if (new < 0).any():
            continue
        v[gap] = 3.6 * new
        g.method, g.uncertainty_m = "track", math.sqrt(2.0) * gps_error_m
    return v


# ----------------------------------------------------------------------------- stationing
@dataclass
class Stationing:
    """Result of :func:`station_by_track`: the stations [m], the speed [km/h] (gaps bridged,
    scaled), the gaps, and ``info`` (``source["stationing_info"]``)."""
    distance_m: np.ndarray
    speed_kmh: np.ndarray
    gaps: list
    info: dict = field(default_factory=dict)


def _integrate(t, v_kmh, start):
    from roadpipe.physics import sampling

    return sampling.distance_from_speed(t, v_kmh, start_m=start)


def station_by_track(path, time_s, speed_kmh, start_m: float, lat, lon, fix, *,
                     gaps: list[Gap] | None = None, knot_m: float = KNOT_M) -> Stationing:
    """Stations of a time-logged record from its speed corrected by its GPS track.

    ``time_s`` [s] strictly increasing, ``speed_kmh`` [km/h] at every row (gaps already
    interpolated in time), ``start_m`` the first station [m], ``lat``/``lon`` [deg] with
    ``fix`` the rows holding a fix, ``gaps`` the speed's gaps (:func:`speed_gaps`). Without
    enough fixes (:data:`MIN_FIXES`, :data:`MIN_TRACK_M`) the stations are the integrated
    speed, ``info["method"] = "speed"`` with the reason. Method: module docstring.

    Raises
    ------
    roadpipe.io.InputError
        Fixes that do not move while the speed says the vehicle does; a track whose length
        differs from the integrated speed's by more than :data:`MAX_TRACK_SCALE_ERROR`.
    """
    t = np.asarray(time_s, float)
    v = np.asarray(speed_kmh, float)
    gaps = list(gaps or [])
    idx = np.flatnonzero(fix)
    x = _integrate(t, v, start_m)
    info = {"method": "speed", "scale": 1.0, "scale_std_error": None,
            "rms_residual_m": None, "n_fixes": int(idx.size)}
    if idx.size == 0:
        info["note"] = "no lat/lon fix"
        bridge_gaps(t, v, gaps, [], [], [], math.nan, math.nan)
        return Stationing(x, v, gaps, info)
    E, N, origin = local_metres(np.asarray(lat)[idx], np.asarray(lon)[idx])
    driven = float(x[idx[-1]] - x[idx[0]])
    extent = float(np.max(np.hypot(E - E[0], N - N[0])))
    if driven > MIN_TRACK_M and extent < 0.1 * driven:
        raise InputError(f"{path}: the lat/lon fixes do not move (at most {extent:.3g} m from the "
                         f"first while the speed drives {driven:.4g} m): a frozen GPS or the wrong "
                         "columns? drop lat/lon to station by the speed")
    track = _polyline_m(E, N)
    if idx.size < MIN_FIXES or track < MIN_TRACK_M:
        info["note"] = (f"{idx.size} fixes over {track:.3g} m: too few for the track (at least "
                        f"{MIN_FIXES} fixes over {MIN_TRACK_M:g} m); stationed by the speed")
        bridge_gaps(t, v, gaps, [], [], [], math.nan, math.nan)
        return Stationing(x, v, gaps, info)
    fit = fit_track(x[idx], E, N, knot_m=knot_m, fix_t=t[idx], tau_s=GPS_ERROR_TAU_S)
    if gaps:   # bridge by the track at the first scale, then fit again
        v = bridge_gaps(t, v, gaps, t[idx], E, N, fit.scale, fit.rms_residual_m)
        x = _integrate(t, v, start_m)
        fit = fit_track(x[idx], E, N, knot_m=knot_m, fix_t=t[idx], tau_s=GPS_ERROR_TAU_S)
    if not (math.isfinite(fit.scale) and abs(fit.scale - 1.0) <= MAX_TRACK_SCALE_ERROR):
        raise InputError(f"{path}: the GPS track ({fit.track_m:.4g} m between the first and last "
                         f"fix) and the integrated speed ({driven:.4g} m over the same time) differ "
                         f"by {100 * (fit.scale - 1):+.3g} %, beyond +-"
                         f"{100 * MAX_TRACK_SCALE_ERROR:g} %: lat/lon of another drive, or the "
                         "speed in other units?")
    for g in gaps:
        if g.method == "track":
            g.uncertainty_m = math.sqrt(2.0) * fit.rms_residual_m
    x = start_m + (x - start_m) / fit.scale
    info.update(method="gps_track", scale=fit.scale, scale_std_error=fit.std_error,
                rms_residual_m=fit.rms_residual_m, n_fixes=fit.n_fixes, track_m=fit.track_m,
                knots=fit.knots, origin_deg=[float(origin[0]), float(origin[1])])
    return Stationing(x, v / fit.scale, gaps, info)


def describe(info: dict) -> str:
    """One sentence for ``source["stationing"]`` of a stationing ``info``."""
    m = info.get("method")
    if m == "gps_track":
        return (f"by the GPS track: the integrated speed divided by {info['scale']:.5g} "
                f"(+- {info['scale_std_error']:.2g}) so that it follows the track of "
                f"{info['n_fixes']} fixes (rms residual {info['rms_residual_m']:.3g} m)")
    if m == "speed_scaled":
        return (f"the integrated speed multiplied by {info['distance_factor']:.5g} "
                f"({info.get('scale_from', 'given')})")
    return "the integrated speed"


# ----------------------------------------------------------------------------- distance scale
def distance_factor(value) -> float | str | None:
    """``--distance-scale`` checked: None / "none" -> None, "auto" -> "auto", else a number in
    0.5-2 (a factor multiplying the record's distances and speed), as an InputError."""
    if value is None or (isinstance(value, str) and value.strip().lower() == "none"):
        return None
    if isinstance(value, str) and value.strip().lower() == "auto":
        return "auto"
    try:
        c = float(value)
    except (TypeError, ValueError):
        raise InputError(f"--distance-scale must be auto, none or a number, got {value!r}") from None
    if not (math.isfinite(c) and 0.5 <= c <= 2.0):
        raise InputError(f"--distance-scale {value!r} is outside 0.5-2 (a factor on the distances)")
    return c


def scale_record(record, factor: float, info: dict) -> None:
    """Multiply a :class:`roadpipe.reconstruction.readers.Record`'s distances (about its first
    station), its speeds and its masked stretches by ``factor``, in place; ``info`` is merged
    into ``source["stationing_info"]`` and ``source["stationing"]`` says so."""
    x0 = float(record.distance_m[0])
    record.distance_m = x0 + factor * (np.asarray(record.distance_m, float) - x0)
    if record.sample_speed_kmh is not None:
        record.sample_speed_kmh = np.asarray(record.sample_speed_kmh, float) * factor
    record.speed_kmh = float(record.speed_kmh) * factor
    record.source["speed_kmh"] = record.speed_kmh
    for m in record.masked:
        m["start_m"] = x0 + factor * (m["start_m"] - x0)
        m["end_m"] = x0 + factor * (m["end_m"] - x0)
    merged = {**record.source.get("stationing_info", {}), **info, "method": "speed_scaled",
              "distance_factor": float(factor)}
    record.source["stationing_info"] = merged
    record.source["stationing"] = (f"{record.source.get('stationing', '')}; distances multiplied "
                                   f"by {factor:.5g} ({info.get('scale_from', 'given')})")


def estimate_record_scale(record, nominal: dict, channels, dx_m: float = 0.25):
    """:func:`roadpipe.estimators.selfcal.estimate_distance_scale` of a record: its channels
    put on the ``dx_m`` grid (:func:`roadpipe.physics.sampling.to_distance_grid`), its speed
    per station, the ``nominal`` vehicle. Returns the :class:`~roadpipe.estimators.selfcal.DistanceScale`
    (k: the record's distance over the true one; the true distances are the record's / k)."""
    from roadpipe.estimators import selfcal
    from roadpipe.physics import sampling

    chans = {c: record.channels[c] for c in channels}
    chans["speed_kmh"] = np.asarray(record.sample_speed_kmh, float)
    try:
        _, grid, _ = sampling.to_distance_grid(record.distance_m, chans, dx_m,
                                               antialias="zero_phase", linear=("speed_kmh",))
        u = np.column_stack([grid[c] for c in channels])
        return selfcal.estimate_distance_scale(u, np.maximum(grid["speed_kmh"], 1.0), dx_m,
                                               nominal, list(channels))
    except ValueError as exc:
        raise InputError(f"--distance-scale auto: {exc}") from None


def logged_distance(stations_m, info: dict | None, start_m: float = 0.0) -> np.ndarray:
    """The record's own integrated-speed distance [m] at stations ``stations_m`` of its
    reconstruction: the inverse of the stationing ``info`` (``source["stationing_info"]``)
    applied — the GPS track divided the distances from ``start_m`` by its ``scale``, a distance
    factor multiplied them. A logger's fixes, interpolated on its integrated distance, are found
    at a reported chainage through it."""
    s = np.asarray(stations_m, float)
    info = info or {}
    x = s
    factor = info.get("distance_factor")
    if factor:
        x = start_m + (x - start_m) / float(factor)
    if info.get("scale") and (info.get("method") == "gps_track" or "origin_deg" in info):
        x = start_m + (x - start_m) * float(info["scale"])
    return x
