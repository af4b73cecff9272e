"""Change over time on a fused link: per segment the IRI trend and a test for deterioration
between a "before" and an "after" window, and new localized events (potholes) in the newer
passes' registered profiles against the link's fused reference.

* :func:`pass_segment_log_iri` — each registered pass's bias-corrected segment log IRI on a
  link (the numbers :func:`roadpipe.fleet.fusion.fuse_link` averages).
* :func:`iri_trend` — one segment's log-IRI trend [1/year] with its standard error (weighted
  least squares on the passes' dates).
* :func:`deterioration_test` — one-sided test that the "after" passes' mean log IRI exceeds the
  "before" passes' by more than ``log(min_ratio)``, at a stated false-alarm rate ``alpha``.
* :func:`benjamini_hochberg`, :func:`expected_false_alarms_per_km` — the many-segments view.
* :func:`link_change` — the lot for one link: trend and test per segment.
* :func:`localized_events` — new localized roughness (potholes) in >= k new passes at the same
  station (within ``cluster_m``), with station and apparent depth.

Method (deterioration)
----------------------
Per segment, d = (weighted mean log IRI after) - (before). Its variance is
``s^2 (1 / n_b + 1 / n_a)``, s one pass's spread of segment log IRI once the vehicles' biases
are removed: pooled within the link's segments and both windows and shrunk towards the fusion's
:data:`~roadpipe.fleet.fusion.PASS_SPREAD_LOG_SD` with
:data:`~roadpipe.fleet.fusion.PRIOR_DOF` degrees of freedom, exactly as the fusion's interval
does. The fusion's floor (the fleet's mean calibration, the reconstruction's error that every
pass repeats on a stretch) is common to both windows and cancels in d, so it is not in the
test. ``t = (d - log(min_ratio)) / se`` against Student's t with the pooled degrees of freedom;
flagged when its one-sided p < ``alpha``. ``alpha`` is per segment: over N unchanged segments
about ``alpha N`` are flagged (:func:`expected_false_alarms_per_km`), so a map of many
kilometres wants either a smaller alpha or :func:`benjamini_hochberg` on the p-values.
Vehicles: the test assumes each pass's bias has been removed (``biases``); a fleet whose mix
of vehicles changes between windows leaves each vehicle's bias error (its ``log_se``) in d.

Method (localized events)
-------------------------
Each new pass's registered, bias-corrected profile minus the reference (the fused profile of
the "before" passes) is run through the continuous IRI over a short base
(:func:`roadpipe.physics.indices.continuous_iri`, ``base_m``); a pass has an exceedance where
that exceeds ``max(min_m_per_km, n_mad x`` its own robust spread ``+`` its median``)``; at the
exceedance's deepest point of the difference lies the pass's candidate. Candidates of different
passes within ``cluster_m`` are one event when at least ``min_passes`` passes agree. Its
station is the candidates' median, its apparent depth the depth of the new passes' mean
difference profile there (a reconstruction shrinks a short dip, so this is a lower bound on
the depth of the road's, not the road's).

Measured on REAL range-model reconstructions (``bench/bench_fleet_change.py``, 4 seeds x 3
draws, 10 passes before and 10 after per link, alpha 0.05): planted +20 % on a 100 m segment
flagged 120 of 120 (target >= 90 %); unchanged segments flagged 0.054-0.056 (per seed
0.00-0.13), i.e. 0.55 per km; one pass's pooled log-IRI sd 0.0275, so +3.6 % is found with
90 % power. Potholes 1 m wide, 3 and 5 cm deep: 120 of 120 found, station error median
0.2 m, max 0.72 m (target 2 m), apparent depth 2.6 / 4.4 cm; 1 false event in 75 km.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.stats import t as student_t

from roadpipe.fleet import fusion
from roadpipe.fleet.passes import PassPiece
from roadpipe.fleet.registration import LinkRegistration, on_grid
from roadpipe.io import InputError
from roadpipe.physics import assess, indices

#: Days per year (Julian), for the trend's unit.
DAYS_PER_YEAR = 365.25
#: Default base [m] of the continuous IRI the event detector runs on: about a pothole's
#: length and a car's wheelbase; short enough that one pothole dominates its window.
EVENT_BASE_M = 3.0
#: Default cluster radius [m]: candidates of different passes within it are one event.
EVENT_CLUSTER_M = 2.0
#: An event within this distance [m] of one with a peak 1 / :data:`EVENT_SHADOW_RATIO` times
#: its own is the stronger one's shadow (ringing after a pothole: seen 9-18 m from 3-5 cm
#: potholes on real range-model reconstructions) and is not reported.
EVENT_SHADOW_M = 25.0
EVENT_SHADOW_RATIO = 0.5


def _days(dates) -> np.ndarray:
    d = np.asarray(dates)
    if np.issubdtype(d.dtype, np.datetime64):
        return (d - np.datetime64("1970-01-01")).astype("timedelta64[s]").astype(float) / 86400.0
    return np.asarray(d, float)


def pass_segment_log_iri(registration: LinkRegistration, pieces: list[PassPiece],
                         biases: dict | None = None, dx_m: float = 0.25,
                         segment_m: float = 100.0) -> tuple[list, np.ndarray]:
    """Each aligned pass's segment log IRI [log(m/km)] on one link, its vehicle's factor
    removed (IRI is linear in amplitude: IRI / factor).

    ``registration`` from :func:`roadpipe.fleet.registration.register_link` of ``pieces`` (same
    order), ``biases`` {vehicle id: :class:`~roadpipe.fleet.fusion.VehicleBias`}. Returns the
    aligned passes' ids and a (passes, segments) array, NaN where a pass does not cover a
    segment wholly (:func:`roadpipe.fleet.fusion.segment_iri`).
    """
    if len(pieces) != len(registration.registrations):
        raise InputError(f"pass_segment_log_iri: {len(pieces)} pieces but "
                         f"{len(registration.registrations)} registrations")
    biases = biases or {}
    ids, rows = [], []
    for p, r in zip(pieces, registration.registrations):
        if not r.aligned:
            continue
        f = biases[p.vehicle_id].factor if p.vehicle_id in biases else 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            rows.append(np.log(fusion.segment_iri(on_grid(p, r.alignment, registration.grid_m),
                                                  dx_m, segment_m) / f))
        ids.append(p.pass_id)
    n_seg = int(np.floor((registration.grid_m.size - 1) * dx_m / segment_m + 1e-9))
    return ids, np.array(rows, float).reshape(len(ids), max(n_seg, 0))


@dataclass(frozen=True)
class Trend:
    """One segment's trend: ``slope_per_year`` of log IRI [1/year] (0.05: IRI +5 % a year) and
    its standard error ``se``, ``intercept`` (log IRI at day 0), passes ``n``."""

    slope_per_year: float
    se: float
    intercept: float
    n: int


def iri_trend(dates, log_iri, log_sd=fusion.PASS_SPREAD_LOG_SD[100.0]) -> Trend:
    """Weighted least-squares line of log IRI against date.

    ``dates``: datetime64 or days [d]; ``log_iri`` [log(m/km)], NaN dropped; ``log_sd``: one
    pass's sd of log IRI (a number or one per pass; default the fusion's 100 m pass spread).
    The standard error is from ``log_sd``, inflated by sqrt(chi^2 / dof) when the residuals
    scatter more than it says.
    """
    x, y = _days(dates), np.asarray(log_iri, float)
    sd = np.broadcast_to(np.asarray(log_sd, float), y.shape)
    if x.shape != y.shape:
        raise InputError(f"iri_trend: {x.size} dates but {y.size} log IRIs")
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(sd) & (sd > 0)
    x, y, w = x[ok] / DAYS_PER_YEAR, y[ok], 1.0 / sd[ok] ** 2
    if x.size < 2 or np.ptp(x) == 0:
        return Trend(float("nan"), float("inf"), float("nan"), int(x.size))
    xm, ym = np.sum(w * x) / w.sum(), np.sum(w * y) / w.sum()
    sxx = np.sum(w * (x - xm) ** 2)
    slope = float(np.sum(w * (x - xm) * (y - ym)) / sxx)
    resid = y - ym - slope * (x - xm)
    chi2 = float(np.sum(w * resid ** 2) / (x.size - 2)) if x.size > 2 else 1.0
    se = float(np.sqrt(max(chi2, 1.0) / sxx))
    return Trend(slope, se, float(ym - slope * xm), int(x.size))


@dataclass(frozen=True)
class ChangeTest:
    """A deterioration test: ``log_change`` (after - before, log IRI; ``ratio`` its exp), its
    ``se``, ``t``, ``dof``, one-sided ``p_value``, ``flagged`` (p < ``alpha``), passes
    ``n_before``/``n_after``, ``min_ratio`` tested against."""

    log_change: float
    ratio: float
    se: float
    t: float
    dof: float
    p_value: float
    flagged: bool
    n_before: int
    n_after: int
    alpha: float
    min_ratio: float


def pooled_pass_sd(log_iri_groups, prior_log_sd: float, prior_dof: float = fusion.PRIOR_DOF):
    """One pass's log-IRI sd pooled over groups (each an array of passes' log IRI of one
    segment in one window, NaN dropped) about each group's mean, shrunk towards
    ``prior_log_sd`` with ``prior_dof`` degrees of freedom (as the fusion's interval). Returns
    (sd, degrees of freedom)."""
    ss, dof = 0.0, 0
    for g in log_iri_groups:
        g = np.asarray(g, float)
        g = g[np.isfinite(g)]
        if g.size >= 2:
            ss += float(np.sum((g - g.mean()) ** 2))
            dof += g.size - 1
    return float(np.sqrt((ss + prior_dof * prior_log_sd ** 2) / (dof + prior_dof))), dof + prior_dof


def deterioration_test(before_log_iri, after_log_iri, alpha: float = 0.05,
                       min_ratio: float = 1.0, log_sd: float | None = None,
                       dof: float | None = None, segment_m: float = 100.0) -> ChangeTest:
    """One-sided test that a segment's IRI rose by more than ``min_ratio`` between windows.

    ``before_log_iri``, ``after_log_iri``: the passes' bias-corrected log IRI [log(m/km)] of the
    segment (NaN dropped). ``log_sd``/``dof``: one pass's sd and its degrees of freedom (from
    :func:`pooled_pass_sd` over the link; default: pooled from these two windows with the
    fusion's prior at ``segment_m`` [m]). Flagged when p < ``alpha`` (the per-segment
    false-alarm rate when the IRI did not change and ``min_ratio`` is 1).
    """
    if not 0 < alpha < 1:
        raise InputError(f"deterioration_test: alpha must be in (0, 1), got {alpha!r}")
    if not min_ratio > 0:
        raise InputError(f"deterioration_test: min_ratio must be > 0, got {min_ratio!r}")
    b = np.asarray(before_log_iri, float)
    a = np.asarray(after_log_iri, float)
    b, a = b[np.isfinite(b)], a[np.isfinite(a)]
    if log_sd is None:
        log_sd, dof = pooled_pass_sd([b, a], fusion.at_length(fusion.PASS_SPREAD_LOG_SD,
                                                                 segment_m))
    dof = float(dof) if dof is not None else float(max(b.size + a.size - 2, 1))
    if b.size == 0 or a.size == 0:
        return ChangeTest(float("nan"), float("nan"), float("inf"), float("nan"), dof, 1.0,
                          False, int(b.size), int(a.size), float(alpha), float(min_ratio))
    d = float(a.mean() - b.mean())
    se = float(log_sd * np.sqrt(1.0 / b.size + 1.0 / a.size))
    t = (d - np.log(min_ratio)) / se
    p = float(student_t.sf(t, dof))
    return ChangeTest(d, float(np.exp(d)), se, float(t), dof, p, bool(p < alpha), int(b.size),
                      int(a.size), float(alpha), float(min_ratio))


def benjamini_hochberg(p_values, q: float = 0.05) -> np.ndarray:
    """Which of many tests are discoveries at false-discovery rate ``q`` (Benjamini &
    Hochberg 1995, step-up); NaN p-values are never discoveries."""
    p = np.asarray(p_values, float)
    out = np.zeros(p.shape, bool)
    ok = np.flatnonzero(np.isfinite(p))
    if ok.size == 0:
        return out
    order = ok[np.argsort(p[ok])]
    below = p[order] <= q * np.arange(1, order.size + 1) / order.size
    if below.any():
        out[order[: np.flatnonzero(below)[-1] + 1]] = True
    return out


def expected_false_alarms_per_km(alpha: float, segment_m: float = 100.0) -> float:
    """Expected flagged segments per km of unchanged road at per-segment rate ``alpha``."""
    return float(alpha * 1000.0 / segment_m)


@dataclass(frozen=True)
class LinkChange:
    """One link's change per segment (``segment_m`` [m], starting ``start_m`` [m]): ``tests``
    [:class:`ChangeTest`], ``trends`` [:class:`Trend`], the pooled pass ``log_sd`` and its
    ``dof``, and the passes used before and after (``before``/``after``: pass ids)."""

    link_id: str
    segment_m: float
    start_m: np.ndarray
    tests: list
    trends: list
    log_sd: float
    dof: float
    before: list
    after: list

    @property
    def p_values(self) -> np.ndarray:
        """One-sided p-values per segment."""
        return np.array([t.p_value for t in self.tests])

    @property
    def flagged(self) -> np.ndarray:
        """Flagged segments (p < alpha)."""
        return np.array([t.flagged for t in self.tests], bool)


def link_change(registration: LinkRegistration, pieces: list[PassPiece], dates: dict,
                split, biases: dict | None = None, dx_m: float = 0.25,
                segment_m: float = 100.0, alpha: float = 0.05,
                min_ratio: float = 1.0) -> LinkChange:
    """Trend and deterioration test per segment of one link.

    ``dates`` {pass id: datetime64 or days}; passes dated before ``split`` are "before", the
    rest "after". One pass's spread is pooled over all the link's segments and both windows
    (:func:`pooled_pass_sd`, the fusion's prior at ``segment_m``), and each segment is tested
    with it (:func:`deterioration_test`).
    """
    ids, logs = pass_segment_log_iri(registration, pieces, biases, dx_m, segment_m)
    missing = [i for i in ids if i not in dates]
    if missing:
        raise InputError(f"link_change: no date for passes {missing[:3]}")
    day = _days([dates[i] for i in ids])
    after = day >= float(_days(np.array([split]))[0])
    groups = [logs[after, k] for k in range(logs.shape[1])]
    groups += [logs[~after, k] for k in range(logs.shape[1])]
    prior = fusion.at_length(fusion.PASS_SPREAD_LOG_SD, segment_m)
    log_sd, dof = pooled_pass_sd(groups, prior)
    tests = [deterioration_test(logs[~after, k], logs[after, k], alpha, min_ratio, log_sd, dof)
             for k in range(logs.shape[1])]
    trends = [iri_trend(day, logs[:, k], log_sd) for k in range(logs.shape[1])]
    before_ids = [i for i, a in zip(ids, after) if not a]
    after_ids = [i for i, a in zip(ids, after) if a]
    return LinkChange(registration.link_id, float(segment_m),
                      np.arange(logs.shape[1]) * float(segment_m), tests, trends, log_sd, dof,
                      before_ids, after_ids)


@dataclass(frozen=True)
class LocalizedEvent:
    """A new localized event: ``station_m`` [m] on the link, ``passes`` that show it,
    ``apparent_depth_m`` [m] (the new passes' mean difference from the reference there, as
    reconstructed), ``peak_m_per_km`` (median over those passes of the difference's continuous
    IRI peak)."""

    station_m: float
    passes: int
    apparent_depth_m: float
    peak_m_per_km: float


def _pass_candidates(diff, dx_m, base_m, n_mad, min_m_per_km):
    out = []
    for run in assess.finite_runs(diff, int(np.ceil(4 * base_m / dx_m))):
        d = diff[run]
        st, ci = indices.continuous_iri(d, dx_m, base_m, start_m=float(run.start) * dx_m)
        med = float(np.median(ci))
        thr = max(min_m_per_km, med + n_mad * 1.4826 * float(np.median(np.abs(ci - med))))
        for e in indices.exceedances(st, ci, thr, dx_m):
            lo = int(round(e["start_m"] / dx_m)) - int(np.ceil(base_m / dx_m / 2))
            hi = int(round(e["end_m"] / dx_m)) + int(np.ceil(base_m / dx_m / 2))
            lo, hi = max(lo, run.start), min(hi, run.stop)
            seg = diff[lo:hi] - np.median(diff[lo:hi])
            k = lo + int(np.argmin(seg))
            out.append((k * dx_m, float(e["peak_m_per_km"])))
    return out


def localized_events(grid_m, reference_m, new_profiles_m, dx_m: float = 0.25,
                     base_m: float = EVENT_BASE_M, cluster_m: float = EVENT_CLUSTER_M,
                     min_passes: int | None = None, n_mad: float = 10.0,
                     min_m_per_km: float = 4.0, shadow_m: float = EVENT_SHADOW_M,
                     shadow_ratio: float = EVENT_SHADOW_RATIO) -> list[LocalizedEvent]:
    """New localized events (potholes, bumps) in new passes against a reference profile.

    ``grid_m`` [m] the link's grid from station 0 at ``dx_m`` [m], ``reference_m`` [m] the
    fused profile of the "before" passes on it, ``new_profiles_m`` (passes, grid) [m] the new
    passes' registered, bias-corrected profiles (NaN off a pass). ``min_passes`` (default: half
    the new passes, at least 2) must show a candidate within ``cluster_m`` [m]. See the module
    docstring for the method. An event within ``shadow_m`` [m] of one whose peak is more than
    ``1 / shadow_ratio`` times its own is that one's shadow (the vehicle's and the
    reconstruction's ringing after a pothole) and is not reported.
    """
    g = np.asarray(grid_m, float)
    ref = np.asarray(reference_m, float)
    new = np.atleast_2d(np.asarray(new_profiles_m, float))
    if ref.shape != g.shape or new.shape[1] != g.size:
        raise InputError(f"localized_events: grid {g.size}, reference {ref.size} and new "
                         f"passes {new.shape[1]} samples differ")
    k_min = int(min_passes) if min_passes else max(2, int(np.ceil(new.shape[0] / 2)))
    cands = []      # (station, peak, pass index)
    diffs = new - ref[None, :]
    for q in range(new.shape[0]):
        cands += [(s, pk, q) for s, pk in _pass_candidates(diffs[q], dx_m, base_m, n_mad,
                                                           min_m_per_km)]
    cands.sort()
    events, used = [], np.zeros(len(cands), bool)
    stations = np.array([c[0] for c in cands])
    while not used.all():
        # the densest cluster first: the candidate with most other passes within cluster_m
        best, best_n = -1, 0
        for i in np.flatnonzero(~used):
            near = np.flatnonzero(~used & (np.abs(stations - stations[i]) <= cluster_m))
            n = len({cands[j][2] for j in near})
            if n > best_n:
                best, best_n = i, n
        if best_n < k_min:
            break
        near = np.flatnonzero(~used & (np.abs(stations - stations[best]) <= cluster_m))
        used[near] = True
        station = float(np.median(stations[near]))
        with warnings.catch_warnings():     # no new pass on some stations: NaN there
            warnings.simplefilter("ignore", RuntimeWarning)
            mean_diff = np.nanmean(diffs, axis=0)
        win = np.abs(g - station) <= cluster_m
        wide = np.abs(g - station) <= 5 * cluster_m
        depth = (float(np.nanmedian(mean_diff[wide]) - np.nanmin(mean_diff[win]))
                 if np.isfinite(mean_diff[win]).any() else float("nan"))
        events.append(LocalizedEvent(station, best_n, depth,
                                     float(np.median([cands[j][1] for j in near]))))
    keep = [e for e in events if not any(
        abs(o.station_m - e.station_m) <= shadow_m and e.peak_m_per_km < shadow_ratio
        * o.peak_m_per_km for o in events if o is not e)]
    return sorted(keep, key=lambda e: e.station_m)


def link_events(registration: LinkRegistration, pieces: list[PassPiece], dates: dict, split,
                biases: dict | None = None, dx_m: float = 0.25, **event_kw) -> list:
    """New localized events on one link: the passes dated before ``split`` fused
    (:func:`roadpipe.fleet.fusion.fuse_link`) into the reference, the later ones' registered,
    bias-corrected profiles searched against it (:func:`localized_events`, ``event_kw``).
    ``dates`` {pass id: datetime64 or days}."""
    if len(pieces) != len(registration.registrations):
        raise InputError(f"link_events: {len(pieces)} pieces but "
                         f"{len(registration.registrations)} registrations")
    missing = [p.pass_id for p in pieces if p.pass_id not in dates]
    if missing:
        raise InputError(f"link_events: no date for passes {missing[:3]}")
    cut = float(_days(np.array([split]))[0])
    after = np.array([_days(np.array([dates[p.pass_id]]))[0] >= cut for p in pieces])
    before_idx = [q for q in range(len(pieces)) if not after[q]]
    if not before_idx or after.sum() == 0:
        return []
    regs = registration.registrations
    ref_reg = LinkRegistration(registration.link_id, registration.grid_m,
                               [regs[q] for q in before_idx], registration.reference)
    ref = fusion.fuse_link(ref_reg, [pieces[q] for q in before_idx], biases, dx_m).elevation_m
    biases = biases or {}
    new = [on_grid(p, r.alignment, registration.grid_m)
           / (biases[p.vehicle_id].factor if p.vehicle_id in biases else 1.0)
           for p, r, a in zip(pieces, regs, after) if a and r.aligned]
    if not new:
        return []
    return localized_events(registration.grid_m, ref, np.array(new), dx_m, **event_kw)
