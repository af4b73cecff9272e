"""Roughness indices that profiler users report: two-track IRI, MRI, HRI, standard segments,
localized roughness (continuous IRI over a short base) and homogeneous sections.

Every index here averages the rectified slope of ONE Golden-Car simulation per profile
(:func:`roadpipe.physics.assess.rectified_slope`, the same continuous ASTM E1926 run as
:func:`roadpipe.physics.assess.iri`: 250 mm moving average, 11 m initialisation at the start, exact
transition matrices); only the windows the average is taken over differ.

Definitions
-----------
- IRI per track: the left and right wheel-track profiles on the same stations, each run
  through the Golden Car.
- MRI (Mean Roughness Index) = (IRI_left + IRI_right) / 2, per segment and overall.
- HRI (Half-car Roughness Index) = IRI of the point-by-point average profile
  (z_left + z_right) / 2 (Sayers 1989). The Golden Car is linear but the rectification is
  not, so HRI <= MRI always, with equality for identical tracks.

Segment convention (:func:`segment_table`)
------------------------------------------
Segments are fixed intervals of ``segment_m`` laid end to end from ``start_m`` (default: the
first station, ``x[0]``); segment k covers stations [start + k L, start + (k + 1) L). The
boundaries are exact multiples of L on the station axis, not whole numbers of samples, so a
0.1 mile (160.9344 m) interval does not drift at dx = 0.25 m (where
:func:`roadpipe.physics.assess.iri`'s ``nint(L / dx)``-sample segments would be 161.0 m long). As
in :func:`roadpipe.physics.assess.iri`, rectified-slope value i (the step from sample i to
i + base) stands for the road from ``start + i dx`` to ``start + (i + 1) dx``, the run is
continuous (no re-initialisation per segment), and the profile's road ends at
``start + N dx`` (each of the N samples stands for dx of road). When L / dx is an integer
the segments are exactly :func:`roadpipe.physics.assess.iri`'s. The last segment is usually
partial: it is REPORTED with its own length and ``partial = True`` (ProVAL's fixed-interval
report and the 0.1-mile MRI specifications, e.g. FHWA 401.16 / Iowa DOT 2317, keep and
prorate the partial last segment); ``partial="drop"`` leaves it out. A segment without any
rectified-slope value (the last ``base`` steps have none) is never reported. The
whole-profile value is the mean over all values, i.e. :func:`roadpipe.physics.assess.iri`.
ERPUG's files put the first sample at x = dx from the profile start; ``start_m = x[0] - dx``
reproduces their segment ends.

Localized roughness (:func:`continuous_iri`, :func:`localized_roughness`)
-------------------------------------------------------------------------
The continuous IRI over a base of ``base_m`` (default 7.62 m = 25 ft, the base of ProVAL's
smoothness assurance module) is the mean rectified slope over a window of
``w = nint(base_m / dx)`` consecutive values, sliding one sample at a time, reported at
the window's centre station ``start + (j + w / 2) dx``. With two tracks the continuous MRI
(mean of the two traces) is the index most specifications apply the threshold to; the
exceedances are listed for each trace. An exceedance is a maximal run of centres whose
value is strictly above the threshold; runs whose gap is at most ``merge_gap_m`` are merged
(default 0: only adjacent samples, i.e. contiguous runs). Each centre stands for dx of road,
so a run of n centres spans n dx, from the first centre - dx/2 to the last + dx/2.

Homogeneous sections (:func:`homogeneous_sections`)
---------------------------------------------------
AASHTO (1993) Guide for Design of Pavement Structures, Appendix J, cumulative-difference
approach, with a documented deterministic rule for the boundaries (binary segmentation):
for values r_i over intervals l_i, the cumulative area A_x minus the section-mean line,
Z_x = A_x - (A_total / L_total) x, is evaluated at the interval boundaries; the candidate
boundary of a section is where |Z| is largest (for one change of mean that is where the
slope of Z changes sign). It is accepted when both sides are at least ``min_length`` long,
their means differ by at least ``min_difference`` and the change is significant: under
"no change" with independent noise of standard deviation sigma, max |Z| / (sigma
sqrt(sum l_i^2)) is the supremum of a Brownian bridge (Kolmogorov distribution,
``scipy.stats.kstwobign``); the split needs p < ``alpha``. sigma is estimated once for the
whole series from the successive differences (von Neumann: sigma^2 = mean(diff^2) / 2),
which a few steps in the mean inflate only a little (a step of d adds d^2 / (2 (n - 1))).
Both halves are then split again the same way until no section splits. On white noise
(n = 30, 120, 500 segments, 400 series each) this split a homogeneous series 4.3 %, 5.0 %
and 4.5 % of the time at alpha = 0.05. The noise is assumed independent between segments;
autocorrelated segment values (a survey's IRI often is) make splits more frequent, which
``min_difference`` and ``min_length`` hold back. Like every cumulative-difference
(binary-segmentation) rule it can miss a short pulse in the middle of a long section: a
2-segment jump of +3 between two 20-segment stretches at 2 is not split (|Z| peaks equally
at both of its ends and the test sees 2.9 against a noise level the steps themselves set),
a 6-segment one is.
"""

from __future__ import annotations

import numpy as np
import scipy.stats

from roadpipe.physics.assess import _samples_half_up, rectified_slope

__all__ = [
    "MILE_M",
    "STANDARD_SEGMENTS_M",
    "LOCALIZED_BASE_M",
    "segment_table",
    "two_track_indices",
    "standard_segments",
    "continuous_iri",
    "exceedances",
    "localized_roughness",
    "cumulative_difference",
    "homogeneous_sections",
]

#: International mile [m].
MILE_M = 1609.344
#: The segment lengths profiler users report [m]: 20 m (EN 13036-5 / ERPUG), 100 m, 0.1 mile.
STANDARD_SEGMENTS_M = {"20m": 20.0, "100m": 100.0, "0.1mi": 0.1 * MILE_M}
#: Default base of localized roughness [m]: 25 ft (ProVAL smoothness assurance module).
LOCALIZED_BASE_M = 25 * 0.3048

#: Relative tolerance when placing a value's station in a segment (float noise in dx).
_BIN_RTOL = 1e-9


def _check(z, dx_m, name="elevation_m"):
    z = np.asarray(z, dtype=float)
    if z.ndim != 1:
        raise ValueError(f"{name} must be 1-D")
    if not np.all(np.isfinite(z)):
        raise ValueError(f"{name} has NaN/inf values")
    if not (np.isfinite(dx_m) and dx_m > 0):
        raise ValueError(f"dx_m must be > 0, got {dx_m!r}")
    return z


def _tracks(left, right, dx_m):
    zl = _check(left, dx_m, "left")
    zr = _check(right, dx_m, "right")
    if zl.shape != zr.shape:
        raise ValueError(f"left and right tracks must be on the same stations, got "
                         f"{zl.size} and {zr.size} samples")
    return zl, zr


def _segment_index(n_values: int, dx_m: float, segment_m: float) -> np.ndarray:
    """Segment of each rectified-slope value: floor(i dx / L), robust to float noise."""
    r = np.arange(n_values) * (float(dx_m) / float(segment_m))
    return np.floor(r * (1.0 + _BIN_RTOL) + _BIN_RTOL).astype(int)


def segment_table(rs_by_name: dict, n_samples: int, dx_m: float, segment_m: float,
                  start_m: float = 0.0, partial: str = "report") -> dict:
    """Means of rectified-slope series over fixed segments (the module's segment convention).

    Parameters
    ----------
    rs_by_name : dict of str to ndarray
        Rectified-slope series [m/m] of equal length (e.g. ``{"iri_left": ..., ...}``).
    n_samples : int
        Number of profile samples N (the road ends at ``start_m + N dx``).
    dx_m, segment_m : float
        Sample spacing and segment length [m].
    start_m : float, default 0.0
        Station where the first segment starts [m].
    partial : {"report", "drop"}, default "report"
        Keep or leave out the last, shorter segment.

    Returns
    -------
    dict
        ``start_m``, ``end_m``, ``length_m`` (nominal, the last one capped at the road's
        end), ``n_values`` (rectified-slope values averaged), ``partial`` (bool), and for
        each name its per-segment mean x 1000 [m/km]; all arrays.
    """
    if not (np.isfinite(segment_m) and segment_m > 0):
        raise ValueError(f"segment_m must be > 0, got {segment_m!r}")
    if partial not in ("report", "drop"):
        raise ValueError(f"partial must be 'report' or 'drop', got {partial!r}")
    sizes = {rs.size for rs in rs_by_name.values()}
    if len(sizes) != 1:
        raise ValueError("rectified-slope series must have the same length")
    m = sizes.pop()
    idx = _segment_index(m, dx_m, segment_m)
    counts = np.bincount(idx)
    keep = np.flatnonzero(counts > 0)
    road_end = n_samples * dx_m
    starts = keep * segment_m
    ends = np.minimum((keep + 1) * segment_m, road_end)
    lengths = ends - starts
    is_partial = lengths < segment_m * (1.0 - 1e-9)
    if partial == "drop":
        sel = ~is_partial
        keep, starts, ends, lengths, is_partial = (a[sel] for a in
                                                   (keep, starts, ends, lengths, is_partial))
    out = {
        "start_m": start_m + starts,
        "end_m": start_m + ends,
        "length_m": lengths,
        "n_values": counts[keep],
        "partial": is_partial,
    }
    for name, rs in rs_by_name.items():
        out[name] = 1000.0 * np.bincount(idx, weights=rs, minlength=counts.size)[keep] / counts[keep]
    return out


def two_track_indices(left, right=None, dx_m: float = 0.25, segment_m: float | None = None,
                      start_m: float = 0.0, partial: str = "report",
                      speed_kmh: float = 80.0) -> dict:
    """IRI per track, MRI and HRI of a profile pair, overall and per segment.

    Parameters
    ----------
    left : array_like
        Left wheel-track elevation [m], evenly spaced (the only track if ``right`` is None).
    right : array_like, optional
        Right wheel-track elevation [m] on the same stations.
    dx_m : float
        Sample spacing [m].
    segment_m : float, optional
        Segment length [m] (see the module's segment convention); None: overall only.
    start_m : float, default 0.0
        Station of the start of the first segment (pass the first station ``x[0]``).
    partial : {"report", "drop"}
        The last, shorter segment: reported (flagged) or dropped.
    speed_kmh : float, default 80.0
        Golden Car speed [km/h] (IRI is defined at 80 km/h).

    Returns
    -------
    dict
        ``iri_left_m_per_km`` and, with two tracks, ``iri_right_m_per_km``,
        ``mri_m_per_km``, ``hri_m_per_km``; with ``segment_m`` also ``segments``
        (:func:`segment_table` with columns ``iri_left``, ``iri_right``, ``mri``,
        ``hri`` [m/km]) and ``segment_m``.
    """
    if right is None:
        zl = _check(left, dx_m, "left")
        series = {"iri_left": rectified_slope(zl, dx_m, speed_kmh)}
    else:
        zl, zr = _tracks(left, right, dx_m)
        rl = rectified_slope(zl, dx_m, speed_kmh)
        rr = rectified_slope(zr, dx_m, speed_kmh)
        series = {"iri_left": rl, "iri_right": rr, "mri": 0.5 * (rl + rr),
                  "hri": rectified_slope(0.5 * (zl + zr), dx_m, speed_kmh)}
    out = {f"{k}_m_per_km": 1000.0 * float(v.mean()) for k, v in series.items()}
    if segment_m is not None:
        out["segment_m"] = float(segment_m)
        out["segments"] = segment_table(series, zl.size, dx_m, segment_m, start_m, partial)
    return out


def standard_segments(left, right=None, dx_m: float = 0.25, start_m: float = 0.0,
                      partial: str = "report", lengths_m: dict | None = None) -> dict:
    """:func:`two_track_indices` for each standard segment length (20 m, 100 m, 0.1 mile).

    Returns
    -------
    dict
        ``{"whole": {overall indices}, "20m": {...}, "100m": {...}, "0.1mi": {...}}``,
        each segment entry as :func:`two_track_indices` with ``segment_m``.
    """
    lengths_m = STANDARD_SEGMENTS_M if lengths_m is None else lengths_m
    out = {"whole": two_track_indices(left, right, dx_m)}
    for name, length in lengths_m.items():
        out[name] = two_track_indices(left, right, dx_m, length, start_m, partial)
    return out


# ----------------------------------------------------------------------------- localized
def _window_samples(base_m: float, dx_m: float) -> int:
    if not (np.isfinite(base_m) and base_m > 0):
        raise ValueError(f"base_m must be > 0, got {base_m!r}")
    return max(1, _samples_half_up(base_m, dx_m))


def _moving_mean(rs: np.ndarray, w: int) -> np.ndarray:
    if rs.size < w:
        raise ValueError(f"the localized-roughness base ({w} samples) is longer than the "
                         f"{rs.size} rectified-slope values of the profile")
    c = np.concatenate([[0.0], np.cumsum(rs)])
    return (c[w:] - c[:-w]) / w


def continuous_iri(elevation_m, dx_m: float, base_m: float = LOCALIZED_BASE_M,
                   start_m: float = 0.0, speed_kmh: float = 80.0):
    """Continuous IRI over a sliding base (localized roughness), ProVAL-style.

    The mean rectified slope of the one continuous Golden-Car run over every window of
    ``nint(base_m / dx)`` consecutive values (halves up), x 1000 [m/km], at the window's
    centre station ``start_m + (j + w / 2) dx``.

    Returns
    -------
    station_m : numpy.ndarray
    iri_m_per_km : numpy.ndarray
    """
    z = _check(elevation_m, dx_m)
    w = _window_samples(base_m, dx_m)
    values = 1000.0 * _moving_mean(rectified_slope(z, dx_m, speed_kmh), w)
    station = start_m + (np.arange(values.size) + 0.5 * w) * dx_m
    return station, values


def exceedances(station_m, values, threshold: float, dx_m: float,
                merge_gap_m: float = 0.0) -> list[dict]:
    """Runs of a continuous index strictly above ``threshold``, merged where contiguous.

    Parameters
    ----------
    station_m, values : array_like
        Evenly spaced stations [m] and the index there (e.g. :func:`continuous_iri`).
    threshold : float
        Threshold [same units as ``values``].
    dx_m : float
        Station spacing [m]; each station stands for dx of road.
    merge_gap_m : float, default 0.0
        Runs separated by at most this much road below the threshold are merged
        (0: only runs of adjacent stations, i.e. contiguous ones).

    Returns
    -------
    list of dict
        Per exceedance, in station order: ``start_m``, ``end_m`` (first centre - dx/2,
        last centre + dx/2), ``length_m`` (= end - start), ``peak_m_per_km`` (maximum),
        ``peak_at_m`` (its station, the first if tied), ``area`` (sum of (value -
        threshold) dx over the exceeding stations, [value units x m]; the "area of
        localized roughness" of some specifications).
    """
    x = np.asarray(station_m, dtype=float)
    v = np.asarray(values, dtype=float)
    if x.shape != v.shape or x.ndim != 1:
        raise ValueError("station_m and values must be 1-D of the same length")
    if merge_gap_m < 0:
        raise ValueError(f"merge_gap_m must be >= 0, got {merge_gap_m!r}")
    above = v > threshold
    if not above.any():
        return []
    d = np.diff(np.concatenate([[0], above.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)  # [start, stop)
    runs = [[int(starts[0]), int(stops[0])]]
    for a, b in zip(starts[1:], stops[1:]):
        gap_m = (a - runs[-1][1]) * dx_m  # road below the threshold between the runs
        if gap_m <= merge_gap_m * (1 + 1e-9):
            runs[-1][1] = int(b)
        else:
            runs.append([int(a), int(b)])
    out = []
    for a, b in runs:
        seg = v[a:b]
        k = a + int(np.argmax(seg))
        mask = above[a:b]
        start, end = x[a] - 0.5 * dx_m, x[b - 1] + 0.5 * dx_m
        out.append({"start_m": float(start), "end_m": float(end), "length_m": float(end - start),
                    "peak_m_per_km": float(v[k]), "peak_at_m": float(x[k]),
                    "area": float(np.sum(seg[mask] - threshold) * dx_m)})
    return out


def localized_roughness(left, dx_m: float, threshold_m_per_km: float | None = None,
                        right=None, base_m: float = LOCALIZED_BASE_M, start_m: float = 0.0,
                        merge_gap_m: float = 0.0, speed_kmh: float = 80.0) -> dict:
    """Continuous IRI (and, with two tracks, continuous MRI) with the exceedances listed.

    Returns
    -------
    dict
        ``base_m``, ``window_samples``, ``threshold_m_per_km``, ``station_m`` and per
        trace (``left``; with two tracks also ``right`` and ``mri``, the mean of the two):
        ``{name: {"iri_m_per_km": ndarray, "max_m_per_km": float, "max_at_m": float,
        "exceedances": list}}`` (empty lists without a threshold).
    """
    traces = {}
    if right is None:
        zl = _check(left, dx_m, "left")
        station, traces["left"] = continuous_iri(zl, dx_m, base_m, start_m, speed_kmh)
    else:
        zl, zr = _tracks(left, right, dx_m)
        station, traces["left"] = continuous_iri(zl, dx_m, base_m, start_m, speed_kmh)
        _, traces["right"] = continuous_iri(zr, dx_m, base_m, start_m, speed_kmh)
        traces["mri"] = 0.5 * (traces["left"] + traces["right"])
    out = {"base_m": float(base_m), "window_samples": _window_samples(base_m, dx_m),
           "threshold_m_per_km": threshold_m_per_km, "station_m": station}
    for name, values in traces.items():
        k = int(np.argmax(values))
        out[name] = {
            "iri_m_per_km": values,
            "max_m_per_km": float(values[k]),
            "max_at_m": float(station[k]),
            "exceedances": ([] if threshold_m_per_km is None else
                            exceedances(station, values, threshold_m_per_km, dx_m, merge_gap_m)),
        }
    return out


# ----------------------------------------------------------------------------- sections
def _lengths_of(values, lengths):
    r = np.asarray(values, dtype=float)
    if r.ndim != 1 or r.size == 0 or not np.all(np.isfinite(r)):
        raise ValueError("values must be a non-empty 1-D finite series")
    if lengths is None:
        ell = np.ones_like(r)
    else:
        ell = np.broadcast_to(np.asarray(lengths, dtype=float), r.shape).copy()
        if not np.all(ell > 0):
            raise ValueError("segment lengths must be > 0")
    return r, ell


def cumulative_difference(values, lengths=None):
    """AASHTO 1993 Appendix J cumulative difference Z_x at the segment boundaries.

    Z_x = A_x - (A_total / L_total) x, A_x the cumulative area sum(r_i l_i) up to x.

    Returns
    -------
    x : numpy.ndarray
        Boundaries 0, l_1, l_1 + l_2, ..., L_total (lengths' units).
    z : numpy.ndarray
        Z at those boundaries (0 at both ends).
    """
    r, ell = _lengths_of(values, lengths)
    x = np.concatenate([[0.0], np.cumsum(ell)])
    area = np.concatenate([[0.0], np.cumsum(r * ell)])
    z = area - area[-1] / x[-1] * x
    z[-1] = 0.0
    return x, z


def _noise_sigma(r: np.ndarray) -> float:
    if r.size < 3:
        return 0.0
    d = np.diff(r)
    return float(np.sqrt(np.sum(d**2) / (2.0 * d.size)))


def homogeneous_sections(values, lengths=None, min_length: float | None = None,
                         alpha: float = 0.05, min_difference: float = 0.0,
                         start: float = 0.0) -> list[dict]:
    """Homogeneous sections of a segment series, AASHTO 1993 cumulative difference.

    Binary segmentation at the maximum |Z| of each section's own cumulative difference,
    accepted by the Kolmogorov (Brownian-bridge) test at level ``alpha`` with the noise
    level from the successive differences of the whole series (see the module docstring).

    Parameters
    ----------
    values : array_like
        Segment values in order along the road (e.g. IRI per 100 m).
    lengths : array_like or float, optional
        Segment lengths (default 1 each; then lengths count segments).
    min_length : float, optional
        Shortest section (lengths' units); default 3 times the median segment length.
        A side also needs at least 2 segments.
    alpha : float, default 0.05
        Significance level of a split.
    min_difference : float, default 0.0
        Smallest difference of the two sides' means worth a boundary (values' units).
    start : float, default 0.0
        Position of the series' start (added to the reported boundaries).

    Returns
    -------
    list of dict
        In order: ``start``, ``end`` (positions), ``first``, ``stop`` (segment indices,
        [first, stop)), ``n_segments``, ``mean`` (length-weighted), ``std`` (of the values).
    """
    r, ell = _lengths_of(values, lengths)
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    if min_length is None:
        min_length = 3.0 * float(np.median(ell))
    sigma = _noise_sigma(r)
    x = np.concatenate([[0.0], np.cumsum(ell)])
    tol = 1e-9 * float(x[-1])

    def split(a: int, b: int):
        """Index j of the accepted boundary inside [a, b), or None."""
        if b - a < 4:
            return None
        _, z = cumulative_difference(r[a:b], ell[a:b])
        pos = x[a:b + 1] - x[a]
        j = np.arange(a, b + 1)
        ok = ((j - a >= 2) & (b - j >= 2) & (pos >= min_length - tol)
              & (pos[-1] - pos >= min_length - tol))
        if not ok.any():
            return None
        score = np.where(ok, np.abs(z), -1.0)
        k = int(np.argmax(score))
        zmax = float(score[k])
        jj = a + k
        left_mean = np.average(r[a:jj], weights=ell[a:jj])
        right_mean = np.average(r[jj:b], weights=ell[jj:b])
        if abs(left_mean - right_mean) < min_difference or zmax <= 1e-12 * max(1.0, pos[-1] * np.abs(r[a:b]).max()):
            return None
        if sigma > 0:
            stat = zmax / (sigma * np.sqrt(np.sum(ell[a:b] ** 2)))
            if not scipy.stats.kstwobign.sf(stat) < alpha:
                return None
        return jj

    bounds, stack = [], [(0, r.size)]
    while stack:
        a, b = stack.pop()
        j = split(a, b)
        if j is None:
            bounds.append((a, b))
        else:
            stack.extend([(j, b), (a, j)])
    out = []
    for a, b in sorted(bounds):
        out.append({"start": float(start + x[a]), "end": float(start + x[b]), "first": a,
                    "stop": b, "n_segments": b - a,
                    "mean": float(np.average(r[a:b], weights=ell[a:b])),
                    "std": float(np.std(r[a:b]))})
    return out

