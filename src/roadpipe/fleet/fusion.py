"""Fusion of registered passes: per link and per segment (10 m, 100 m), the fused profile and
IRI with an interval, each vehicle's bias estimated against the others and removed, outlier
passes rejected with a reason.

* :func:`segment_iri` — IRI [m/km] per fixed segment of a link's grid (NaN where a segment is
  not wholly covered), ASTM E1926 on each covered run.
* :func:`vehicle_biases` — each vehicle's IRI factor against the others, by median polish of
  log IRI on segments seen by two or more vehicles.
* :func:`fuse_link` — one link's fused profile and segment IRIs with intervals.
* :func:`fuse_network` — the lot: register every link, estimate the vehicles' biases, fuse.

Method
------
Each aligned pass's profile is put on the link's grid by its registration and divided by its
vehicle's factor (IRI is linear in the profile's amplitude, so a vehicle whose calibration
makes its profiles 10 % large has factor 1.10). Per pass an uncertainty: the variance of its
band-passed (1-20 m) difference from the mean of the others on the link (with fewer than three
passes, all passes weigh the same); the fused profile is the inverse-variance weighted mean
(weights capped at 4x the median, so one lucky pass cannot carry the link). A pass is rejected,
with the reason, when its difference variance is more than :data:`MAX_RESIDUAL_RATIO` times the
passes' median, or its IRI over the link is off the others' by more than
:data:`MAX_IRI_LOG_RATIO` in log (after the vehicle factors).

The segment IRI is not the IRI of the fused profile but the weighted geometric mean of the
passes' own segment IRIs (each pass's IRI on its registered, bias-corrected profile): averaging
profiles cancels each pass's reconstruction error and so exposes the amplitude the
reconstruction shrinks (DESIGN, "Shrinkage"): on real range-model reconstructions the fused
profile's 100 m IRI came out 3 % low at 20 passes, while single passes' IRIs, whose error
adds back about what the shrinkage takes, were within 2 % for the calibrated car. A pass's
weight is the inverse of its own log-IRI spread about the other passes on the link (shrunk
halfway to the link's pooled spread; capped at 4x the median). Its interval is in log IRI,
``log(IRI) +- z sqrt(s^2 / n_eff + floor^2)``, n_eff the passes' effective number, s the
spread of one pass's segment log IRI about the passes' mean (pooled within the link's segments
and shrunk towards :data:`PASS_SPREAD_LOG_SD` with :data:`PRIOR_DOF` degrees of freedom),
``floor`` (:data:`FLOOR_LOG_SD`) the error no number of passes removes (the fleet's mean
calibration, which a fleet cannot see from its own passes; at 10 m also the registration and
the reconstruction's local errors), z the normal quantile of ``level``; with one pass on the
link, ``log(IRI) +- z`` :data:`SINGLE_PASS_LOG_SD` (a single pass's whole error, its
vehicle's unknown bias included). Each is a table by segment length (:func:`at_length`).
The prior, the spread and the floor are measured on the bench's calibration seeds
(``bench/bench_fleet_fusion.py``, seeds 100 and 101), not on the seeds it reports.

Measured there on REAL range-model reconstructions (4 seeds, four cars of different
calibration, 100 m segments): IRI error median 7.1 / 2.0 / 1.45 / 1.40 / 1.33 % and p90
13.3 / 5.3 / 3.8 / 3.8 / 3.4 % with 1 / 2 / 5 / 10 / 20 passes per link, 90 % interval
coverage 0.85-0.91; it stops improving at about 5 passes, where the fleet's mean calibration
(+1.1 %) and the reconstruction's errors that every pass repeats are what is left.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.stats import norm

from roadpipe.fleet.passes import PassPiece
from roadpipe.fleet.registration import BAND_M, LinkRegistration, on_grid, register_link
from roadpipe.io import InputError
from roadpipe.physics import assess

#: Segment lengths [m] the fused IRI is reported on.
SEGMENTS_M = (10.0, 100.0)
#: sd of one pass's segment log IRI about the truth, its vehicle's bias included (the interval
#: with one pass), by segment length [m]; measured on the bench's calibration seeds 100, 101.
SINGLE_PASS_LOG_SD = {10.0: 0.134, 100.0: 0.078}
#: sd of one pass's segment log IRI about the other passes once the vehicles' biases are
#: removed (the prior of a link's own spread), by segment length [m]; measured there.
PASS_SPREAD_LOG_SD = {10.0: 0.107, 100.0: 0.026}
#: Degrees of freedom of that prior when pooled with a link's own spread.
PRIOR_DOF = 4.0
#: sd of the segment log IRI error no number of passes removes, by segment length [m];
#: measured there.
FLOOR_LOG_SD = {10.0: 0.045, 100.0: 0.019}
#: A pass whose band-passed difference from the others has more than this times the passes'
#: median variance is rejected.
MAX_RESIDUAL_RATIO = 6.0
#: A pass whose link IRI differs from the others' by more than this in log is rejected.
MAX_IRI_LOG_RATIO = 0.25
#: Cap on a pass's weight, as a multiple of the median weight.
MAX_WEIGHT_RATIO = 4.0


def at_length(value, segment_m: float) -> float:
    """A per-segment-length figure at ``segment_m`` [m]: ``value`` itself if a number; from a
    {length [m]: value} table, interpolated in log-log between its lengths, and beyond them
    the nearest length's value x sqrt(length / segment_m) (an average over independent
    stretches)."""
    if not isinstance(value, dict):
        return float(value)
    keys = np.array(sorted(value), float)
    vals = np.array([value[k] for k in sorted(value)], float)
    if segment_m <= keys[0]:
        return float(vals[0] * np.sqrt(keys[0] / segment_m))
    if segment_m >= keys[-1]:
        return float(vals[-1] * np.sqrt(keys[-1] / segment_m))
    return float(np.exp(np.interp(np.log(segment_m), np.log(keys), np.log(vals))))


def segment_iri(elevation_m, dx_m: float, segment_m: float) -> np.ndarray:
    """IRI [m/km] of each ``segment_m`` [m] segment of a profile on a link's grid (the grid
    from station 0 at ``dx_m`` [m]; NaN elevations where no pass covers), segments from
    station 0, only whole segments: NaN where a segment is not wholly covered by a run of at
    least 11 m (:func:`roadpipe.physics.assess.iri_of_runs`)."""
    z = np.asarray(elevation_m, float)
    whole = int(np.floor((z.size - 1) * dx_m / segment_m + 1e-9))
    if whole < 1:
        return np.full(0, np.nan)
    out = assess.iri_of_runs(z, dx_m, segment_m)["segments_iri_m_per_km"]
    return np.asarray(out[:whole], float)


@dataclass(frozen=True)
class VehicleBias:
    """A vehicle's IRI ``factor`` against the fleet (1.10: its IRI 10 % above the others'),
    the standard error of its log (``log_se``), and the ``segments`` it was estimated on."""

    factor: float
    log_se: float
    segments: int


def vehicle_biases(observations, reference_vehicles=None, iterations: int = 20) -> dict:
    """Each vehicle's IRI factor against the others.

    ``observations``: (vehicle id, segment key, IRI [m/km]) triples, a segment key naming one
    segment of one link (e.g. ``(link_id, index)``). The model is
    log IRI = mu_segment + b_vehicle + e, fitted by median polish (robust to an outlier pass)
    on the segments seen by two or more vehicles; the b are then shifted so that their mean
    over ``reference_vehicles`` (default: every vehicle, each counted once) is 0 — the fleet
    cannot see its own mean calibration, only each vehicle's against the others. A vehicle
    that shares no segment with another gets factor 1 and an infinite standard error.
    """
    obs = [(str(v), k, float(i)) for v, k, i in observations if np.isfinite(i) and i > 0]
    vehicles = sorted({v for v, _, _ in obs})
    by_seg: dict = {}
    for v, k, i in obs:
        by_seg.setdefault(k, []).append((v, np.log(i)))
    shared = {k: vals for k, vals in by_seg.items() if len({v for v, _ in vals}) >= 2}
    b = {v: 0.0 for v in vehicles}
    for _ in range(iterations):
        mu = {k: float(np.median([y - b[v] for v, y in vals])) for k, vals in shared.items()}
        res: dict = {v: [] for v in vehicles}
        for k, vals in shared.items():
            for v, y in vals:
                res[v].append(y - mu[k])
        new = {v: float(np.median(r)) if r else 0.0 for v, r in res.items()}
        if max((abs(new[v] - b[v]) for v in vehicles), default=0.0) < 1e-6:
            b = new
            break
        b = new
    refs = [v for v in (reference_vehicles or vehicles) if v in b]
    if reference_vehicles and not refs:
        raise InputError(f"vehicle_biases: none of the reference vehicles "
                         f"{list(reference_vehicles)} has an observation")
    shift = float(np.mean([b[v] for v in refs])) if refs else 0.0
    out = {}
    for v in vehicles:
        r = np.asarray([y - mu[k] - b[v] for k, vals in shared.items() for w, y in vals
                        if w == v])
        if r.size:
            sd = 1.4826 * float(np.median(np.abs(r - np.median(r))))
            out[v] = VehicleBias(float(np.exp(b[v] - shift)), 1.2533 * sd / np.sqrt(r.size),
                                 int(r.size))
        else:
            out[v] = VehicleBias(1.0, float("inf"), 0)
    return out


@dataclass(frozen=True)
class SegmentIRI:
    """One segment length's fused IRI along a link: segment ``start_m`` / ``end_m`` [m],
    ``iri_m_per_km`` and its interval ``lower``/``upper`` [m/km] at ``level``, ``passes``
    covering each segment (NaN IRI where none covers it wholly)."""

    segment_m: float
    start_m: np.ndarray
    end_m: np.ndarray
    iri_m_per_km: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    passes: np.ndarray
    level: float


@dataclass(frozen=True)
class LinkFusion:
    """One link fused: ``grid_m`` [m], the fused ``elevation_m`` [m] (NaN where no pass),
    ``segments`` {segment length [m]: :class:`SegmentIRI`}, ``weights`` {pass id: weight in the
    fused profile} of the passes used, ``rejected`` [(pass id, reason)] (not registered, or
    outliers), and the pooled ``log_sd`` of one pass's longest-segment log IRI used for the
    intervals."""

    link_id: str
    grid_m: np.ndarray
    elevation_m: np.ndarray
    segments: dict
    weights: dict
    rejected: list
    log_sd: float


def _band_var(d, dx_m):
    ok = np.isfinite(d)
    if ok.sum() < 100:
        return np.nan
    runs = assess.finite_runs(d, 64)
    vals = [assess.bandpass(d[r], dx_m, BAND_M) for r in runs]
    v = np.concatenate(vals) if vals else np.zeros(0)
    return float(np.mean(v ** 2)) if v.size else np.nan


def fuse_link(registration: LinkRegistration, pieces: list[PassPiece], biases: dict | None = None,
              dx_m: float = 0.25, segments_m=SEGMENTS_M, level: float = 0.90,
              single_pass_log_sd=SINGLE_PASS_LOG_SD, pass_spread_log_sd=PASS_SPREAD_LOG_SD,
              floor_log_sd=FLOOR_LOG_SD) -> LinkFusion:
    """Fuse the registered passes over one link (see the module docstring for the method).

    ``registration`` from :func:`roadpipe.fleet.registration.register_link` of ``pieces`` (same
    order); ``biases`` {vehicle id: :class:`VehicleBias`} (default: none removed).
    ``single_pass_log_sd``, ``pass_spread_log_sd``, ``floor_log_sd``: numbers, or {segment
    length [m]: number} tables (:func:`at_length`).
    """
    if len(pieces) != len(registration.registrations):
        raise InputError(f"fuse_link: {len(pieces)} pieces but "
                         f"{len(registration.registrations)} registrations")
    grid = registration.grid_m
    rejected = [(r.pass_id, r.reason) for r in registration.registrations if not r.aligned]
    use = [(p, r) for p, r in zip(pieces, registration.registrations) if r.aligned]
    biases = biases or {}
    ids = [p.pass_id for p, _ in use]
    stack = np.array([on_grid(p, r.alignment, grid)
                      / (biases[p.vehicle_id].factor if p.vehicle_id in biases else 1.0)
                      for p, r in use]).reshape(len(use), grid.size)
    keep = np.ones(len(use), bool)
    var = np.full(len(use), np.nan)
    if len(use) >= 3:
        for _ in range(2):      # once to find outliers, once more without them
            have = np.isfinite(stack) & keep[:, None]
            total, count = np.where(have, stack, 0.0).sum(0), have.sum(0)
            for q in range(len(use)):
                own = np.isfinite(stack[q])
                n = count - (own & keep[q])
                others = np.where(n > 0, (total - np.where(own & keep[q], stack[q], 0)) /
                                  np.maximum(n, 1), np.nan)
                var[q] = _band_var(stack[q] - others, dx_m)
            med = float(np.nanmedian(var[keep])) if np.isfinite(var[keep]).any() else np.nan
            iri_q = np.array([_link_iri(stack[q], dx_m) for q in range(len(use))])
            new_keep = keep.copy()
            for q in range(len(use)):
                if not keep[q]:
                    continue
                others = [iri_q[j] for j in range(len(use)) if j != q and keep[j]
                          and np.isfinite(iri_q[j])]
                ratio = (np.log(iri_q[q] / np.median(others))
                         if others and np.isfinite(iri_q[q]) else 0.0)
                if np.isfinite(var[q]) and np.isfinite(med) and var[q] > MAX_RESIDUAL_RATIO * med:
                    new_keep[q] = False
                    rejected.append((ids[q], f"outlier: its profile differs from the other passes' "
                                     f"by {var[q] / med:.1f} x their median variance "
                                     f"(> {MAX_RESIDUAL_RATIO:g})"))
                elif abs(ratio) > MAX_IRI_LOG_RATIO:
                    new_keep[q] = False
                    limit = 100 * (np.exp(MAX_IRI_LOG_RATIO) - 1)
                    rejected.append((ids[q], f"outlier: its IRI over the link is "
                                     f"{100 * (np.exp(ratio) - 1):+.0f} % against the other "
                                     f"passes' median (beyond +-{limit:.0f} %)"))
            if (new_keep == keep).all():
                break
            keep = new_keep
    med = float(np.nanmedian(var[keep])) if len(use) and np.isfinite(var[keep]).any() else np.nan
    w = np.where(np.isfinite(var) & (var > 0), 1.0 / var, np.nan)
    if not np.isfinite(w[keep]).any():
        w = np.ones(len(use))
    else:
        wmed = float(np.nanmedian(w[keep]))
        w = np.minimum(np.where(np.isfinite(w), w, wmed), MAX_WEIGHT_RATIO * wmed)
    w = np.where(keep, w, 0.0)
    have = np.isfinite(stack) & (w[:, None] > 0)
    wsum = np.where(have, w[:, None], 0.0).sum(0)
    fused = np.where(wsum > 0, np.where(have, stack * w[:, None], 0.0).sum(0) /
                     np.where(wsum > 0, wsum, 1.0), np.nan)
    kept = np.flatnonzero(keep)
    out, log_sds, iri_weights = {}, {}, None
    for seg in sorted(segments_m, reverse=True):     # the longest first: it sets the weights
        n_seg = int(np.floor((grid.size - 1) * dx_m / seg + 1e-9))
        logs = np.array([np.log(segment_iri(stack[q], dx_m, seg)) for q in kept])
        out[float(seg)], log_sds[float(seg)], iri_weights = segment_fusion(
            logs.reshape(kept.size, n_seg), seg, level, iri_weights, single_pass_log_sd,
            pass_spread_log_sd, floor_log_sd)
    out = {float(seg): out[float(seg)] for seg in segments_m}
    log_sd = log_sds[float(max(segments_m))]
    weights = {ids[q]: float(w[q]) for q in range(len(use)) if keep[q]}
    return LinkFusion(registration.link_id, grid, fused, out, weights, rejected, log_sd)


def segment_fusion(logs, segment_m: float, level: float = 0.90, weights=None,
                   single_pass_log_sd=SINGLE_PASS_LOG_SD, pass_spread_log_sd=PASS_SPREAD_LOG_SD,
                   floor_log_sd=FLOOR_LOG_SD) -> tuple[SegmentIRI, float, np.ndarray]:
    """One link's fused segment IRIs from its passes' segment log IRIs (the module docstring's
    method): the weighted log-mean and its interval at ``level``.

    ``logs`` (passes, segments) [log(m/km)], NaN where a pass does not cover a segment wholly,
    each pass's vehicle factor already removed. ``weights`` (one per pass): given, they are
    used; None, each pass's weight comes from its own spread about the others here (with three
    passes or more; else equal) — :func:`fuse_link` sets them on its longest segments and
    reuses them on the shorter. Returns the :class:`SegmentIRI`, the pooled sd of one pass's
    log IRI, and the weights used.
    """
    logs = np.atleast_2d(np.asarray(logs, float))
    n_pass = logs.shape[0]
    ok = np.isfinite(logs)
    prior = at_length(pass_spread_log_sd, segment_m)
    log_sd = at_length(single_pass_log_sd, segment_m)
    floor = at_length(floor_log_sd, segment_m)
    w_out = np.ones(n_pass) if weights is None else np.asarray(weights, float)
    if n_pass >= 2:
        # one pass's spread: pooled within the segments about their means, shrunk to the prior
        n_s = ok.sum(0)
        mean = np.where(ok, logs, 0).sum(0) / np.maximum(n_s, 1)
        resid = np.where(ok, logs - mean, np.nan)
        dof = int(np.maximum(n_s - 1, 0).sum())
        ss = float(np.nansum(resid ** 2))
        log_sd = float(np.sqrt((ss + PRIOR_DOF * prior ** 2) / (dof + PRIOR_DOF)))
        if weights is None and n_pass >= 3:
            # each pass's own spread about the others (shrunk halfway to the pooled one)
            factor = n_s / np.maximum(n_s - 1, 1)
            with np.errstate(invalid="ignore"):
                own = np.array([np.nanmean(resid[q] ** 2 * factor) if ok[q].any() else np.nan
                                for q in range(n_pass)])
            v = 0.5 * np.where(np.isfinite(own), own, log_sd ** 2) + 0.5 * log_sd ** 2
            w_out = np.minimum(1.0 / v, MAX_WEIGHT_RATIO * np.median(1.0 / v))
    z = float(norm.ppf(0.5 + 0.5 * level))
    W = np.where(ok, w_out[:, None], 0.0)
    sw = W.sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_log = (np.where(ok, logs, 0.0) * W).sum(0) / sw
        n_eff = sw ** 2 / (W ** 2).sum(0)
    iri_f = np.where(sw > 0, np.exp(mean_log), np.nan)
    if n_pass >= 2:
        half = z * np.sqrt(log_sd ** 2 / np.where(sw > 0, n_eff, 1.0) + floor ** 2)
    else:       # one pass: its whole error, its vehicle's unknown bias included
        half = np.full(iri_f.shape, z * log_sd)
    k = np.arange(iri_f.size)
    seg = SegmentIRI(float(segment_m), k * segment_m, (k + 1) * segment_m, iri_f,
                     iri_f * np.exp(-half), iri_f * np.exp(half), ok.sum(0), float(level))
    return seg, float(log_sd), w_out


def _link_iri(z, dx_m) -> float:
    if np.isfinite(z).sum() < assess.iri_min_samples(dx_m):
        return float("nan")
    return float(assess.iri_of_runs(z, dx_m)["iri_m_per_km"])


@dataclass(frozen=True)
class NetworkFusion:
    """Every link fused: ``links`` {link id: :class:`LinkFusion`}, ``registrations`` {link id:
    :class:`~roadpipe.fleet.registration.LinkRegistration`}, ``vehicle_bias`` {vehicle id:
    :class:`VehicleBias`}."""

    links: dict
    registrations: dict
    vehicle_bias: dict = field(default_factory=dict)


def fuse_network(pieces_by_link: dict, link_length_m: dict, dx_m: float = 0.25,
                 segments_m=SEGMENTS_M, level: float = 0.90, remove_vehicle_bias: bool = True,
                 reference_vehicles=None, registration_kw: dict | None = None,
                 **fuse_kw) -> NetworkFusion:
    """Register the passes over every link, estimate each vehicle's bias from the aligned
    passes' 100 m segment IRIs (:func:`vehicle_biases`), and fuse every link
    (:func:`fuse_link`) with those biases removed.

    ``pieces_by_link`` {link id: [:class:`~roadpipe.fleet.passes.PassPiece`]}, ``link_length_m``
    {link id: length [m]}. ``registration_kw`` go to
    :func:`~roadpipe.fleet.registration.register_link`, ``fuse_kw`` to :func:`fuse_link`.
    """
    regs, obs = {}, []
    for link_id, pieces in pieces_by_link.items():
        if not pieces:
            continue
        reg = register_link(pieces, link_length_m[link_id], dx_m, **(registration_kw or {}))
        regs[link_id] = reg
        for p, r in zip(pieces, reg.registrations):
            if r.aligned:
                s = segment_iri(on_grid(p, r.alignment, reg.grid_m), dx_m, max(segments_m))
                obs += [(p.vehicle_id, (link_id, k), v) for k, v in enumerate(s)]
    biases = vehicle_biases(obs, reference_vehicles) if remove_vehicle_bias else {}
    links = {link_id: fuse_link(reg, pieces_by_link[link_id], biases, dx_m, segments_m, level,
                                **fuse_kw)
             for link_id, reg in regs.items()}
    return NetworkFusion(links, regs, biases)
