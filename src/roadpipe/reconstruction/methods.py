"""The reconstruction methods: one registry (:data:`REGISTRY`), one object per method that
turns a record on the grid into a :class:`Reconstruction`, and the checks a record must pass
for a method (units, speed range, the Kalman route's speed and length).

Every list of methods elsewhere is read from :data:`REGISTRY`: the workflow's families and
protocols, the command's ``--method``/``--protocol`` choices, the report's labels and the
figures' styles. Adding a method is one class here (or in its own module) and one
:class:`Method` line.

A method's object follows scikit-learn's estimator shape: built from what it needs (a model
set of :mod:`roadpipe.reconstruction.store`, a vehicle), then ``reconstruct(record)`` needs
nothing but the record. The workflow and ``roadpipe reconstruct`` build the same objects with
the same settings (:func:`build`) and call them through :func:`roadpipe.reconstruction.pipeline.reconstruct_record`.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from roadpipe.io import InputError
from roadpipe.reconstruction.readers import DriveRecord
from roadpipe.reconstruction.registry import (DEFAULT_METHOD, DEFAULT_PROTOCOLS, FAMILIES,  # noqa: F401
                                             FAMILY_PROTOCOLS, HONEST, MODEL_FREE_FAMILIES,
                                             PER_SPEED_FAMILIES, RANGE_FAMILIES, REGISTRY, ROUTES,
                                             Method, method)
from roadpipe.reconstruction.store import ModelSet
from roadpipe.estimators import kalman, selfcal
from roadpipe.estimators import select
from roadpipe.physics import vehicle as _vehicle


#: Amplitude tolerance of the unit check (see :func:`check_units`).
SCALE_TOLERANCE = 2.0


def _models_at(model_set: ModelSet, speed_kmh: float, extrapolate: bool):
    """Grid speeds (with blend weights) used at ``speed_kmh``; warnings; raises outside range."""
    grid = model_set.speeds_kmh
    if not grid:
        return None, []
    lo, hi = min(grid), max(grid)
    if lo - 1e-9 <= speed_kmh <= hi + 1e-9:
        if model_set.per_speed:
            return speed_weights(speed_kmh, grid), []
        return None, []
    if not extrapolate:
        raise InputError(f"speed {speed_kmh:.3g} km/h is outside the range the {model_set.family} "
                         f"models were trained for ({lo:g}-{hi:g} km/h); pass "
                         "--allow-extrapolation to use the nearest trained speed")
    nearest = min(grid, key=lambda g: abs(g - speed_kmh))
    warn = (f"speed {speed_kmh:.3g} km/h is outside the trained range {lo:g}-{hi:g} km/h: "
            + (f"used the {nearest:g} km/h models (--allow-extrapolation)" if model_set.per_speed
               else "extrapolating (--allow-extrapolation)"))
    return ([(nearest, 1.0)] if model_set.per_speed else None), [warn]


def check_units(channels: dict, model_set: ModelSet, speeds=None, allow: bool = False) -> list[str]:
    """Reject accelerations whose offset or scale suggests the wrong unit.

    Rule, per channel ``a`` the models use (their training range ``input_min``/``input_max``
    is in the manifest):

    1. **Static offset** — dynamic accelerations of a drive are zero-mean (the networks were
       trained on such); ``|mean(a)| > 3 std(a)`` and ``|mean(a)| > 0.05`` is an error. The
       message says "gravity included" when the mean is 7.8-11.8 (9.81 m/s^2) and "in g with
       gravity" when it is 0.8-1.2.
    2. **Scale** — the peak ``p = max|a - mean(a)|`` is compared with the training ranges of
       the models used at this speed (all classes): ``r_lo`` the smallest half-range
       ``(input_max - input_min) / 2`` (smoothest class, its upper-bound road dominating),
       ``r_hi`` the largest. The smoothest drive trained on is the lower-bound road of that
       class, about ``r_lo / 2`` (a factor 4 in PSD is 2 in amplitude). With the tolerance
       ``SCALE_TOLERANCE = 2``: ``p < r_lo / 4`` is "too small — in g?" (a record in g is
       9.81 x smaller); with ``allow`` (``--allow-extrapolation``) it warns instead.
       ``p > 2 r_hi`` only warns that the model extrapolates: the record's units were decided
       by the reader (:mod:`roadpipe.reconstruction.units`, whose rms ceilings refuse mm/s^2),
       so a peak beyond every training range is a rougher road than any trained on (measured:
       the realism drives on w = 1.5 roads and class G were refused as "in mm/s^2?").

    What it cannot catch: a record in g with gravity removed, of a road rough enough that
    ``p`` lands inside the trained range (for an A-H model set, roads rougher than about
    class B look like a smoother road in m/s^2). Scale alone cannot tell these apart.

    Returns
    -------
    list of str
        Warnings (also: the record's peak beyond the whole training range).
    """
    warnings = []
    entries = model_set.entries(speeds)
    for c, a in channels.items():
        lo_hi = [(e["input_min"][e["channels"].index(c)], e["input_max"][e["channels"].index(c)])
                 for e in entries if c in e["channels"]]
        if not lo_hi:
            continue
        a = np.asarray(a, dtype=float)
        mean, std = float(np.mean(a)), float(np.std(a))
        if abs(mean) > 3 * std and abs(mean) > 0.05:
            if 7.8 <= abs(mean) <= 11.8:
                why = "gravity (9.81 m/s^2) is included: subtract the static mean"
            elif 0.8 <= abs(mean) <= 1.2:
                why = "looks like g with gravity included: convert to m/s^2 (x 9.81) and remove gravity"
            else:
                why = "the networks expect dynamic (zero-mean) accelerations in m/s^2"
            raise InputError(f"{c}: mean {mean:.3g} is {abs(mean) / max(std, 1e-300):.0f} x its "
                             f"standard deviation; {why}")
        half = [(hi - lo) / 2 for lo, hi in lo_hi]
        r_lo, r_hi = min(half), max(half)
        smallest = [e["input_half_range_min"][e["channels"].index(c)] for e in entries
                    if c in e["channels"] and e.get("input_half_range_min")]
        if smallest:   # a model trained on every class: its smoothest drive sets the floor
            r_lo = min(r_lo, 2.0 * min(smallest))
        peak = float(np.max(np.abs(a - mean)))
        message = None
        if peak < r_lo / (2 * SCALE_TOLERANCE):
            message = (f"{c}: peak {peak:.3g} m/s^2 is {r_lo / max(peak, 1e-300):.1f} x below the "
                       f"smallest training range ({r_lo:.3g} m/s^2): in g? (x 9.81 for m/s^2)")
        elif peak > SCALE_TOLERANCE * r_hi:   # a rough road, not a unit: the reader caught mm/s^2
            warnings.append(f"{c}: peak {peak:.3g} m/s^2 is {peak / r_hi:.1f} x above the largest "
                            f"training range ({r_hi:.3g} m/s^2): a road rougher than any trained "
                            "on; the model extrapolates")
            continue
        if message and not allow:
            raise InputError(message + "; if the unit is right, pass --allow-extrapolation")
        if message:
            warnings.append(message + " (--allow-extrapolation: reconstructed anyway)")
        elif peak > r_hi:
            warnings.append(f"{c}: peak {peak:.3g} m/s^2 exceeds every training range "
                            f"(largest {r_hi:.3g} m/s^2): the networks extrapolate")
    return warnings


def reconstruct_all(model_set: ModelSet, channels: dict, speed_kmh: float, protocol: str,
                    weights=None, progress=None, true_profile=None) -> dict:
    """Every class network's reconstruction of the record ``{class: elevation [m]}``.

    Per-speed families blend the grid speeds of ``weights`` (``[(speed, weight), ...]``, see
    :func:`speed_weights`); NaN where a network's window is incomplete. ``true_profile`` only
    for ``open_loop`` (the paper's protocol).
    """
    out = {}
    for i, cls in enumerate(model_set.classes):
        if progress:
            progress(f"reconstructing with the class {cls} network ({i + 1}/{len(model_set.classes)})")
        entry = model_set.models[cls]
        pairs = weights if isinstance(entry, dict) else [(None, 1.0)]
        z = 0.0
        for speed, w in pairs:
            model = entry[speed] if isinstance(entry, dict) else entry
            u = np.column_stack([channels[c] for c in model.channels])
            z = z + w * model.predict(u, protocol, true_profile)
        out[cls] = np.asarray(z, dtype=float)
    return out


def check_speed_range(speed_kmh, trained_kmh, family: str, allow: bool = False):
    """The speed at every grid sample against a range model's trained range (the vehicle's
    operating range its models were trained for).

    * **Outside** ``trained_kmh`` (a slow-down, a stop merged by the resampling into a station
      at about 0 km/h, or faster than the training drives): the model runs there with the
      speed clipped to the range and the stations are returned in ``outside``, to be masked
      (reported as NaN, see :class:`RangeModel`); never a refusal by itself. A profile
      computed at a speed the model was not trained for is not reported.
    * With ``allow`` (``--allow-extrapolation``) nothing is masked: the model is used outside
      its range with the speed clipped and a warning says how many samples were affected
      (``info["clipped"]``), which the survey reports as an extrapolated drive, never ``ok``.

    1e-9 km/h tolerance either side.

    Returns
    -------
    (speed_used_kmh, outside, warnings, info)
        ``outside`` bool per sample; ``info`` for the summary: min/max/mean seen, trained
        range, ``outside_share``/``outside_samples`` (below or above), ``below_samples``,
        ``above_samples``, ``clipped`` (the model used a clipped speed on reported stations).
    """
    v = np.asarray(speed_kmh, dtype=float)
    lo, hi = (float(s) for s in trained_kmh)
    below, above = v < lo - 1e-9, v > hi + 1e-9
    outside = below | above
    share = float(outside.mean())
    info = {"per_sample": True, "min_kmh": float(v.min()), "max_kmh": float(v.max()),
            "mean_kmh": float(v.mean()), "trained_range_kmh": [lo, hi],
            "outside_share": share, "outside_samples": int(outside.sum()),
            "below_samples": int(below.sum()), "above_samples": int(above.sum()),
            "clipped": bool(allow and outside.any())}
    warnings = []
    if allow and outside.any():
        warnings.append(
            f"the record's speed spans {v.min():.3g}-{v.max():.3g} km/h: {100 * share:.3g} % of "
            f"its {v.size} samples ({int(outside.sum())}) are outside the {lo:.3g}-{hi:.3g} km/h "
            f"the {family} model was trained for: the speed the model uses was clipped to the "
            "range there, not masked (--allow-extrapolation)")
        outside = np.zeros_like(outside)
    return np.clip(v, lo, hi), outside, warnings, info


def dilate(mask, before: int, after: int) -> np.ndarray:
    """``mask`` widened by ``before`` samples towards the start and ``after`` towards the end
    of every True stretch."""
    m = np.asarray(mask, dtype=bool)
    out = m.copy()
    idx = np.flatnonzero(m)
    if idx.size == 0:
        return out
    c = np.concatenate([[0], np.cumsum(m)])
    n = m.size
    t = np.arange(n)
    lo, hi = np.clip(t - int(after), 0, n), np.clip(t + int(before) + 1, 0, n)
    return out | ((c[hi] - c[lo]) > 0)


def mask_stretches(distance_m, mask, reason: str) -> list[dict]:
    """The True stretches of ``mask`` as ``{"start_m", "end_m", "stations", "length_m",
    "reason"}`` (the stations' positions [m]; length = stations x spacing)."""
    x = np.asarray(distance_m, dtype=float)
    m = np.asarray(mask, dtype=bool)
    dx = float(x[1] - x[0]) if x.size > 1 else 0.0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], m.view(np.int8), [0]])))
    return [{"start_m": float(x[a]), "end_m": float(x[b - 1]), "stations": int(b - a),
             "length_m": float((b - a) * dx), "reason": reason}
            for a, b in zip(edges[::2], edges[1::2])]


def masked_summary(distance_m, mask, stretches: list[dict]) -> dict:
    """What a summary says of a reconstruction's masked stations: ``stations``,
    ``length_m``, ``share`` and the ``stretches`` (with their reasons)."""
    m = np.zeros(np.size(distance_m), dtype=bool) if mask is None else np.asarray(mask, bool)
    x = np.asarray(distance_m, dtype=float)
    dx = float(x[1] - x[0]) if x.size > 1 else 0.0
    return {"stations": int(m.sum()), "length_m": float(m.sum() * dx),
            "share": float(m.mean()) if m.size else 0.0, "stretches": list(stretches)}


def record_mask(record: DriveRecord):
    """``(mask, stretches)`` of the record's own masked stretches (the reader's:
    :attr:`DriveRecord.mask`); ``(None, [])`` without."""
    if record.mask is None:
        return None, []
    reasons = [r.get("reason", "masked by the record") for r in (record.mask_reasons or [])]
    why = "; ".join(dict.fromkeys(reasons)) or "masked by the record"
    return record.mask.copy(), mask_stretches(record.distance_m, record.mask, why)


def _refuse_all_masked(record: DriveRecord, name: str, why: str) -> None:
    raise InputError(f"nothing to reconstruct: every station of the {record.distance_m.size} is "
                     f"masked for {name} ({why})")


#: Acceleration columns the Kalman route uses, those of the record among these (both when
#: present: the sprung mass sees the long waves, the front axle the short ones and the hop).
KALMAN_CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")


#: Station spacing [m] of the Kalman route (the workflow's; no model set fixes it).
KALMAN_DX_M = 0.25


#: Floor of each channel's measurement noise rms, relative to the channel's rms (see
#: :func:`kalman_measurement_variance`).
NOISE_FLOOR = 0.05


#: Posterior draws (``--samples``) and the central probability of the IRI interval.
DEFAULT_SAMPLES = 100


IRI_LEVEL = 0.9


#: Slowest speed [km/h] the time-domain model runs at: a stop (merged by :func:`resample`
#: into one station at ~0 km/h) has no sampling interval dx / v. Stations below it are
#: smoothed with the speed clipped to it and masked (NaN), with :data:`KALMAN_MASK_MARGIN_M`
#: either side.
KALMAN_MIN_SPEED_KMH = 5.0


#: Margin [m] masked either side of the stations below :data:`KALMAN_MIN_SPEED_KMH`.
KALMAN_MASK_MARGIN_M = 5.0


def _masked_draws_iri(draws, dx_m: float, segment_m: float, level: float, distance_m):
    """:func:`roadpipe.estimators.kalman.iri_interval`'s dict and the class probabilities of
    posterior draws NaN at masked stations: each draw's IRI over its finite runs
    (:func:`roadpipe.physics.assess.iri_of_runs`), its class from the Welch PSD over the runs
    (:func:`roadpipe.physics.assess.welch_psd_runs`)."""
    from roadpipe.physics import assess

    q = [(1 - level) / 2, 0.5, (1 + level) / 2]
    runs = [assess.iri_of_runs(d, dx_m, segment_m) for d in draws]
    whole = np.array([r["iri_m_per_km"] for r in runs])
    if not np.isfinite(whole).any():
        raise InputError(f"no unmasked stretch of {assess.iri_min_samples(dx_m) * dx_m:g} m "
                         "for the IRI: the record is masked too often")
    seg = np.array([r["segments_iri_m_per_km"] for r in runs])
    lo, med, hi = np.quantile(whole, q)
    with np.errstate(all="ignore"):
        slo, smed, shi = (np.quantile(seg, qq, axis=0) for qq in q)
    iv = {"iri_m_per_km": float(med), "iri_low_m_per_km": float(lo), "iri_high_m_per_km": float(hi),
          "draws_iri_m_per_km": whole, "level": level, "n_samples": len(runs),
          "segments_iri_m_per_km": smed, "segments_low_m_per_km": slo,
          "segments_high_m_per_km": shi, "segment_end_m": runs[0]["segment_end_m"]}
    classes = []
    for d in draws:
        try:
            n, g = assess.welch_psd_runs(d, dx_m)
        except ValueError:
            raise InputError("no unmasked stretch long enough for the PSD (256 samples): the "
                             "record is masked too often") from None
        classes.append(assess.iso_class_of(assess.fit_gd_n0(n, g)))
    probs = {c: classes.count(c) / len(classes) for c in kalman.ISO_CLASSES}
    return iv, probs


#: Self-calibration needs at least this many segments of ``selfcal.SEGMENT_M``.
MIN_SELFCAL_SEGMENTS = 2


def kalman_measurement_variance(noise_psd, channels: dict, speed_kmh, dx_m: float,
                                floor: float = NOISE_FLOOR):
    """Measurement noise variance per distance sample [(m/s^2)^2] of each channel.

    Derivation: the calibration's sensor noise is white in TIME with one-sided PSD ``N_c``
    [(m/s^2)^2/Hz]. At speed v [m/s] a frequency f is the wave number n = f / v, so in
    distance its PSD is ``N_c v`` per cycle/m (what :mod:`roadpipe.estimators.selfcal`'s likelihood adds
    to the spectral matrix). White noise of variance R on stations dx apart has the one-sided
    PSD ``2 R dx`` over 0 .. 1/(2 dx); equating the two in the band the calibration saw gives

        R_c = N_c v / (2 dx).

    The smoother takes one R per channel: v is the record's mean speed (R scales with v; at
    varying speed the noise is then slightly over-told at the slow stations, under-told at
    the fast ones).

    Floor: ``R_c >= (floor std_c)^2`` (default :data:`NOISE_FLOOR` = 5 % of the channel's
    rms). The smoother's zero-phase model has unit gain up to the Nyquist wave number, while
    the resampled record was low-passed above ~0.3/dx (the logger's Butterworth, forwards and
    backwards): the calibration band stops at 0.35/dx and does not see that model error. On a
    noise-free simulated record the sprung channel's noise comes out at the optimiser's lower
    bound (1e-11 (m/s^2)^2/Hz, R ~ 5e-10), the smoother then trusts the low-passed record to
    say there is no road above the cutoff, and the posterior collapses onto its mean (draws'
    IRI = the mean's, interval < 1 % wide). Measured on a 512 m class C drive of the exact
    truck +0.3 GVW at 30-60 km/h (seed 4242), both channels, 128 m calibration segments: 90 %
    IRI interval 8.38-8.44 m/km without a floor (2 of 26 20 m segments covered), 8.32-8.52
    with 5 % (25 of 26); true 8.51. (With the earlier 64 m segments: 7.78-7.87 without a floor,
    8.32-8.46 with 2 %.)

    Returns
    -------
    (variances, notes)
        ``variances`` in the order of ``channels``; ``notes`` says which channels got the floor.
    """
    v = float(np.mean(np.asarray(speed_kmh, dtype=float))) / 3.6
    out, notes = [], []
    for c, a in channels.items():
        told = float(noise_psd[c]) * v / (2.0 * dx_m)
        low = (floor * float(np.std(a))) ** 2
        out.append(max(told, low))
        if low > told:
            notes.append(f"{c}: estimated sensor noise {math.sqrt(told):.3g} m/s^2 rms is below "
                         f"the floor {floor:g} x the channel's rms ({math.sqrt(low):.3g} m/s^2), "
                         "which the smoother uses (model error above the anti-alias cutoff)")
    return out, notes


def _check_offsets(channels: dict) -> None:
    """Zero-mean dynamic accelerations (the first rule of :func:`check_units`; the Kalman
    route has no training range to check the scale against)."""
    for c, a in channels.items():
        mean, std = float(np.mean(a)), float(np.std(a))
        if std <= 0:
            raise InputError(f"{c}: constant ({mean:g}); not an acceleration record")
        if abs(mean) > 3 * std and abs(mean) > 0.05:
            why = ("gravity (9.81 m/s^2) is included: subtract the static mean"
                   if 7.8 <= abs(mean) <= 11.8 else
                   "the model expects dynamic (zero-mean) accelerations in m/s^2")
            raise InputError(f"{c}: mean {mean:.3g} is {abs(mean) / std:.0f} x its standard "
                             f"deviation; {why}")


def speed_weights(speed_kmh: float, grid_kmh) -> list[tuple[float, float]]:
    """Weights of the grid speeds bracketing ``speed_kmh``: ``[(grid speed, weight), ...]``.

    A drive at a grid speed uses that speed's model alone; between two grid speeds the two
    reconstructions are blended linearly in speed. Outside the grid: ``ValueError``.
    """
    grid = sorted(float(g) for g in grid_kmh)
    v = float(speed_kmh)
    for g in grid:
        if abs(g - v) < 1e-9:
            return [(g, 1.0)]
    if v < grid[0] or v > grid[-1]:
        raise ValueError(f"speed {v:g} km/h is outside the trained range {grid[0]:g}-{grid[-1]:g} km/h")
    hi = next(g for g in grid if g > v)
    lo = max(g for g in grid if g < v)
    w = (v - lo) / (hi - lo)
    return [(lo, 1.0 - w), (hi, w)]


def predict_record(models, inputs_of, speed_kmh: float, protocol: str, true_profile=None,
                   extrapolate: bool = False) -> np.ndarray:
    """One class's reconstruction of one drive.

    Parameters
    ----------
    models : model or dict
        One model for all speeds (NARX), or ``{grid speed: model}`` (per-speed families).
    inputs_of : callable
        ``inputs_of(model) -> ndarray (T, n_channels)``: the drive's channels that model uses.
    protocol : str
        ``open_loop`` needs ``true_profile`` (the paper's protocol), the others refuse it.
    extrapolate : bool
        Per-speed families outside their speed grid: use the nearest grid speed instead of
        raising ``ValueError``.
    """
    if not isinstance(models, dict):
        return models.predict(inputs_of(models), protocol, true_profile)
    try:
        weights = speed_weights(speed_kmh, models)
    except ValueError:
        if not extrapolate:
            raise
        nearest = min(models, key=lambda g: abs(float(g) - float(speed_kmh)))
        weights = [(nearest, 1.0)]
    out = 0.0
    for grid_speed, w in weights:
        model = models[grid_speed]
        out = out + w * model.predict(inputs_of(model), protocol, true_profile)
    return out


# ----------------------------------------------------------------------------- reconstructions
@dataclass
class Reconstruction:
    """What a method makes of one record.

    Attributes
    ----------
    protocol : str
    elevation_m : ndarray
        The profile under the front wheel at the record's stations [m] (the posterior mean for
        the Kalman route); NaN where the method's window is incomplete.
    elevation_std_m : ndarray or None
        Its posterior standard deviation [m] (Kalman route).
    candidates : dict
        Per-class methods: every class network's profile (``{class: ndarray}``).
    network : str
        The model used: the chosen class (per-class methods), ``"ALL"`` (range), or
        ``"vehicle_model"`` (Kalman).
    selection, model, speed : dict
        How the class was chosen; the model's provenance; the speed as the method used it.
    iri : dict or None
        An IRI the method reports instead of the mean profile's (the posterior draws' median
        and interval, overall and per segment, Kalman route): keys ``iri_m_per_km``, ``low``,
        ``high``, ``level``, ``kind``, ``segments`` (list of dicts) and ``segment_end_m``.
    class_probabilities : dict or None
    calibration : dict or None
        The self-calibration's factors, standard errors, road, noise and cost (summary.json's
        ``calibration``).
    payload_fraction : float
        The payload the method read from the record or started from [fraction of unladen GVW]
        (NaN: none).
    masked : dict or None
        Stations reported as NaN (:func:`masked_summary`: ``stations``, ``length_m``,
        ``share``, ``stretches`` with their reasons); None: none masked.
    warnings : list of str
    seconds : float
    """

    protocol: str
    elevation_m: np.ndarray
    network: str
    elevation_std_m: np.ndarray | None = None
    candidates: dict = field(default_factory=dict)
    selection: dict = field(default_factory=dict)
    model: dict = field(default_factory=dict)
    speed: dict = field(default_factory=dict)
    iri: dict | None = None
    class_probabilities: dict | None = None
    calibration: dict | None = None
    payload_fraction: float = float("nan")
    warnings: list = field(default_factory=list)
    seconds: float = 0.0
    masked: dict | None = None


class Reconstructor(ABC):
    """A method ready to reconstruct: ``reconstruct(record)`` needs nothing but the record
    (and, for a method that reads the truth, the true profile)."""

    #: The registry's entry.
    method: Method
    #: The models it reconstructs with, as the ``network`` coordinate of a workflow dataset:
    #: the classes of a per-class method, else one name.
    networks: tuple = ()

    @property
    def channels(self) -> tuple:
        """Acceleration channels it reads, in order."""
        return tuple(self._channels)

    def check_channels(self, record: DriveRecord) -> None:
        missing = [c for c in self.channels if c not in record.channels]
        if missing:
            raise InputError(f"{self.method.name} needs channel(s) {', '.join(missing)}; the record "
                             f"has {', '.join(record.channels) or 'none'}")

    @abstractmethod
    def reconstruct(self, record: DriveRecord, true_profile=None) -> Reconstruction:
        """The record's :class:`Reconstruction`."""

    def with_seed(self, seed: int) -> "Reconstructor":
        """The same method with its random draws seeded by ``seed`` (itself when it draws
        nothing): the workflow seeds each drive with its index, as ``--seed`` does."""
        return self


def _mean_speed(record: DriveRecord) -> float:
    return float(record.nominal_speed_kmh if record.nominal_speed_kmh is not None
                 else np.mean(record.speed_kmh))


class Persistence(Reconstructor):
    """The trap's baseline: ``z_hat(x_k) = z(x_{k-1})``, the TRUE profile one sample late."""

    def __init__(self):
        self.method = method("persistence")
        self._channels = ()
        self.networks = ("true_profile",)

    def reconstruct(self, record, true_profile=None) -> Reconstruction:
        if true_profile is None:
            raise InputError("persistence is the TRUE profile one sample late: it needs the true "
                             "profile (a baseline of the paper's protocol, not a reconstruction)")
        z = np.full(record.distance_m.size, np.nan)
        z[1:] = np.asarray(true_profile, float)[:-1]
        mask, stretches = record_mask(record)
        if mask is not None:
            z[mask] = np.nan
        return Reconstruction(self.method.name, z, "true_profile",
                              selection={"method": "none", "class": None},
                              model={"family": "persistence"},
                              masked=None if mask is None else masked_summary(
                                  record.distance_m, mask, stretches))


class ClassNetworks(Reconstructor):
    """The per-class families (the paper's NARX under ``open_loop``/``closed_loop``, the
    look-ahead networks, the linear inverse): every class network reconstructs the record at its
    mean speed (per-speed families blend the two grid speeds bracketing it,
    :func:`speed_weights`), and the class is chosen from the accelerations alone
    (:func:`roadpipe.estimators.select.select_psd_consistency`).

    ``allow_extrapolation``: a mean speed outside the grid uses the nearest grid speed, and
    the unit check's scale rule warns instead of refusing (``--allow-extrapolation``).
    """

    def __init__(self, name: str, model_set: ModelSet, allow_extrapolation: bool = False):
        self.method = method(name)
        if self.method.layout not in ("per_class", "per_speed"):
            raise ValueError(f"{name} is not a per-class method")
        if model_set.family != self.method.family:
            raise ValueError(f"{name} runs {self.method.family} models, not {model_set.family}")
        self.model_set = model_set
        self.allow_extrapolation = bool(allow_extrapolation)
        self._channels = tuple(model_set.channels)
        self.networks = tuple(model_set.classes)

    def reconstruct(self, record, true_profile=None) -> Reconstruction:
        t0 = time.perf_counter()
        ms, name = self.model_set, self.method.name
        if self.method.reads_true_profile and true_profile is None:
            raise InputError(f"protocol {name} is refused: it feeds the TRUE road profile back "
                             "into the network (the paper's protocol, for reproducing the paper "
                             "only); a measured record has none. Use lookahead or closed_loop")
        self.check_channels(record)
        speed = _mean_speed(record)
        weights, warnings = _models_at(ms, speed, self.allow_extrapolation)
        grid_speeds = [s for s, _ in weights] if weights else None
        chans = {c: record.channels[c] for c in self.channels}
        warnings = list(warnings) + check_units(chans, ms, grid_speeds, self.allow_extrapolation)
        truth = true_profile if self.method.reads_true_profile else None
        estimates = reconstruct_all(ms, chans, speed, name, weights, true_profile=truth)
        assessment = ms.assessment
        chosen, confidence, distances = select.select_psd_consistency(
            estimates, record.dx_m, tuple(assessment["classify_band_cpm"]),
            int(assessment["welch_nperseg"]))
        entries = [e for e in ms.entries(grid_speeds) if e["iso_class"] == chosen]
        files = sorted(k for k, e in ms.info["files"].items() if e in entries)
        v = record.speed_kmh
        mask, stretches = record_mask(record)
        if mask is not None:
            if mask.all():
                _refuse_all_masked(record, name, "the record's own masked stretches")
            estimates = {c: np.where(mask, np.nan, z) for c, z in estimates.items()}
        return Reconstruction(
            name, estimates[chosen], chosen, candidates=estimates,
            selection={"method": "psd_consistency", "class": chosen, "confidence": confidence,
                       "distances": {c: float(d) for c, d in distances.items()}},
            model={"family": ms.family, "class": chosen,
                   "speeds_kmh": [{"speed_kmh": s, "weight": wt} for s, wt in (weights or [])],
                   "files": files, "trained_on": [e["trained_on"] for e in entries],
                   **ms.provenance()},
            speed={"per_sample": False, "min_kmh": float(np.min(v)), "max_kmh": float(np.max(v)),
                   "mean_kmh": speed, "applied_at_kmh": speed},
            warnings=warnings, seconds=time.perf_counter() - t0,
            masked=None if mask is None else masked_summary(record.distance_m, mask, stretches))


#: Margin of the stations masked around a stretch below a range model's trained speed, as
#: a fraction of the model's tap window on each side (the FIR reads ``ahead`` samples ahead
#: and ``back`` behind: a station within that reach of a clipped sample is computed partly
#: from it). Measured (the tests' range model, taps -6..+8 m, trained 21.7-77 km/h; three
#: 768 m class C roads driven at 45 km/h dipping to 8 km/h around 380 m, against the same
#: roads at a constant 45 km/h): rms error in the 20 m beside the mask, relative to the
#: profile's rms, 0.23-0.32 with no margin, 0.19-0.24 with half the window, 0.18-0.19 with
#: the whole window (1-2 % far from it; what is left near it is the model at 22-30 km/h,
#: in range); the IRI outside the mask is within 0.1-0.8 % of the no-stop drive's at the
#: same stations with any of the three. The whole window: the honest choice.
RANGE_MASK_MARGIN = 1.0


class RangeModel(Reconstructor):
    """One model for every class and speed (:mod:`roadpipe.reconstruction.reconstructors`),
    applied with the speed at every sample after :func:`check_speed_range` and
    :func:`check_units`; its payload proxy, when it has one, reads the payload.

    **Channel sets.** A model set may hold one model per channel set (both accelerometers,
    ``ALL.npz``; body only, ``ALL_body.npz``; front axle only, ``ALL_front_axle.npz``:
    :data:`roadpipe.reconstruction.store.RANGE_CHANNEL_SETS`): the record is reconstructed by
    the model with the most channels the record has (both when present).

    **Masking.** Stations outside the model's trained speed range (a slow-down, a stop, a
    stretch faster than the training drives) are reconstructed with the speed clipped to the
    range and reported as NaN, widened by :data:`RANGE_MASK_MARGIN` x the tap window on each
    side (the FIR's output at a station within the window's reach of a clipped sample is
    computed partly from it); the record's own masked stretches (:attr:`DriveRecord.mask`)
    are NaN too. Only a record with nothing left is refused. ``allow_extrapolation`` instead
    uses the model outside its range with the speed clipped and masks nothing for speed (the
    workflow's scenarios, which score what the model does there), with a warning and
    ``speed.clipped`` in the summary.
    """

    def __init__(self, name: str, model_set: ModelSet, allow_extrapolation: bool = False):
        self.method = method(name)
        if model_set.family != self.method.family:
            raise ValueError(f"{name} runs {self.method.family} models, not {model_set.family}")
        self.variants = model_set.channel_variants()
        self.model_set = self.variants[0]        # the most channels: the workflow's
        (self.chosen, self.model), = self.model_set.models.items()
        self.allow_extrapolation = bool(allow_extrapolation)
        self._channels = tuple(self.model.channels)
        self.networks = ("ALL",)

    def variant_for(self, record) -> ModelSet:
        """The model set's variant whose channels the record has, most channels first."""
        for ms in self.variants:
            if all(c in record.channels for c in ms.channels):
                return ms
        return self.model_set

    def reconstruct(self, record, true_profile=None) -> Reconstruction:
        t0 = time.perf_counter()
        ms = self.variant_for(record)
        (chosen, model), = ms.models.items()
        name = self.method.name
        missing = [c for c in model.channels if c not in record.channels]
        if missing:
            have = ", ".join(" + ".join(v.channels) for v in self.variants)
            raise InputError(f"{name} needs channel(s) {', '.join(missing)}; the record has "
                             f"{', '.join(record.channels) or 'none'} (the {ms.family} models "
                             f"here read: {have})")
        lo_hi = model.info()["speed_range_kmh"]
        v_used, outside, warnings, speed_info = check_speed_range(
            record.speed_kmh, lo_hi, ms.family, self.allow_extrapolation)
        chans = {c: record.channels[c] for c in model.channels}
        mask, stretches = record_mask(record)
        slow = None
        if outside.any():
            back, ahead = model.info()["window_samples"]
            widen = (int(math.ceil(RANGE_MASK_MARGIN * ahead)), int(math.ceil(RANGE_MASK_MARGIN * back)))
            slow = dilate(outside, *widen)
            v = np.asarray(record.speed_kmh, float)
            for side, hit, limit in (("below", v < lo_hi[0], lo_hi[0]), ("above", v > lo_hi[1], lo_hi[1])):
                if (hit & outside).any():
                    stretches += mask_stretches(
                        record.distance_m, dilate(hit & outside, *widen),
                        f"speed {side} the {limit:.3g} km/h the model was trained for (and "
                        f"{RANGE_MASK_MARGIN:g} x its tap window around it)")
            mask = slow if mask is None else (mask | slow)
        if mask is not None and mask.all():
            why = [] if slow is None else [
                f"the record's speed is {speed_info['min_kmh']:.3g}-{speed_info['max_kmh']:.3g} "
                f"km/h, {'below' if speed_info['above_samples'] == 0 else 'outside'} the "
                f"{lo_hi[0]:.3g}-{lo_hi[1]:.3g} km/h the model was trained for on "
                f"{100 * outside.mean():.3g} % of it; --allow-extrapolation reconstructs it "
                "with the speed clipped"]
            if record.mask is not None:
                why.append("the record's own masked stretches")
            _refuse_all_masked(record, name, "; ".join(why))
        units_of = {c: a[~mask] for c, a in chans.items()} if mask is not None else chans
        warnings = list(warnings) + check_units(units_of, ms, None, self.allow_extrapolation)
        drive = DriveRecord(record.distance_m, chans, v_used)
        z = np.asarray(model.reconstruct(drive), dtype=float)
        if mask is not None:
            z[mask] = np.nan
            speed_info.update(masked_stations=int(slow.sum()) if slow is not None else 0)
        proxy = getattr(model, "payload", None)
        entries = ms.entries(None)
        return Reconstruction(
            name, z, "ALL",
            selection={"method": "none: one model for every class", "class": chosen,
                       "confidence": None, "distances": {}},
            model={"family": ms.family, "class": chosen, "speeds_kmh": [],
                   "files": sorted(ms.info["files"]), "trained_on": [e["trained_on"] for e in entries],
                   **ms.provenance(),
                   "speed_range_kmh": list(lo_hi),
                   "channel_set": ms.channel_set()},
            speed=speed_info,
            payload_fraction=float(proxy.estimate(drive)) if proxy is not None else float("nan"),
            warnings=warnings, seconds=time.perf_counter() - t0,
            masked=None if mask is None else masked_summary(record.distance_m, mask, stretches))


@dataclass(frozen=True)
class KalmanSettings:
    """Settings of the Kalman route, the same for the command and the workflow.

    Attributes
    ----------
    samples : int
        Posterior draws for the IRI interval and the class probabilities (``--samples``).
    seed : int
        Seed of the draws (``--seed``).
    iri_level : float
        Central probability of the IRI interval.
    noise_to_signal : float
        ``kalman`` (no self-calibration): the sensor noise rms the smoother assumes, relative
        to each channel's rms (``--noise-to-signal``).
    noise_floor : float
        ``kalman_selfcal``: floor of the estimated noise rms, relative to each channel's rms
        (:func:`kalman_measurement_variance`).
    selfcal_segment_m : float
        Segment length of the self-calibration's likelihood [m] (``--selfcal-segment-m``).
    corner_cpm : float
        The road prior's corner wave number [cycles/m].
    segment_m : float
        Segment of the per-segment IRI interval [m] (``--segment-m``).
    """

    samples: int = DEFAULT_SAMPLES
    seed: int = 0
    iri_level: float = IRI_LEVEL
    noise_to_signal: float = 0.01
    noise_floor: float = NOISE_FLOOR
    selfcal_segment_m: float = 128.0
    corner_cpm: float = 0.005
    segment_m: float = 20.0

    def __post_init__(self):
        if int(self.samples) < 2:
            raise InputError(f"--samples must be >= 2, got {self.samples}")
        for name in ("noise_to_signal", "noise_floor", "selfcal_segment_m", "corner_cpm", "segment_m"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"kalman setting {name} must be finite and > 0, got {v!r}")
        if not 0 < float(self.iri_level) < 1:
            raise InputError(f"kalman setting iri_level must lie in (0, 1), got {self.iri_level!r}")


class KalmanRoute(Reconstructor):
    """Model-based: Kalman filter and RTS smoother on the vehicle the user believes in
    (:class:`roadpipe.estimators.kalman.KalmanSmoother`).

    * ``kalman`` — the vehicle as given, payload ``payload_fraction``, sensor noise
      ``settings.noise_to_signal`` of each channel's rms (the smoother's own rule).
    * ``kalman_selfcal`` — payload, suspension and tyre factors, road level and noise per
      channel estimated from the record first (:func:`roadpipe.estimators.selfcal.self_calibrate`);
      noise :func:`kalman_measurement_variance`.
    * ``kalman_true_vehicle`` — the simulator's exact vehicle and the record's TRUE payload
      (``record.payload_fraction``): a bound, not a result.

    Each smooths at the speed of every station (a constant-speed record with the steady-state
    gain), draws ``settings.samples`` profiles from the posterior and reports their IRI
    (median and interval, overall and per segment) and ISO class probabilities: the mean
    profile is shrunk where the data say little, so its own IRI is biased low. With
    ``conformal`` (:func:`roadpipe.estimators.kalman.conformal_iri_calibration`), the
    overall interval is widened by its factor.

    The anti-alias filter the smoother models is the one the record went through
    (``record.antialias``).
    """

    def __init__(self, name: str, vehicle_params: dict, payload_fraction: float = 0.0,
                 settings: KalmanSettings = KalmanSettings(), conformal: dict | None = None,
                 vehicle_info: dict | None = None, channels=KALMAN_CHANNELS):
        self.method = method(name)
        if self.method.family != "kalman":
            raise ValueError(f"{name} is not a Kalman method")
        self.vehicle_params = vehicle_params
        self.payload0 = float(payload_fraction)
        self.settings = settings
        self.conformal = conformal if name == "kalman_selfcal" else None
        self.vehicle_info = dict(vehicle_info or {})
        self._channels = tuple(channels)
        self.networks = ("vehicle_model",)

    def with_seed(self, seed: int) -> "KalmanRoute":
        if int(seed) == int(self.settings.seed):
            return self
        other = copy.copy(self)
        other.settings = dataclasses.replace(self.settings, seed=int(seed))
        return other

    def channels_of(self, record) -> list[str]:
        """The channels of :data:`KALMAN_CHANNELS` the record has (both when present)."""
        used = [c for c in self._channels if c in record.channels]
        if not used:
            raise InputError(f"no acceleration channel the Kalman route uses: need "
                             f"{' and/or '.join(self._channels)}; found "
                             f"{', '.join(record.channels) or 'none'}")
        return used

    def check_record(self, record: DriveRecord) -> list[str]:
        """Long enough to calibrate, zero-mean channels (stations below
        :data:`KALMAN_MIN_SPEED_KMH` are masked by :meth:`reconstruct`, not refused)."""
        x, v, dx = record.distance_m, record.speed_kmh, record.dx_m
        if self.method.name == "kalman_selfcal":
            seg = float(self.settings.selfcal_segment_m)
            need_m = MIN_SELFCAL_SEGMENTS * seg
            if (x.size - 1) * dx < need_m - 1e-9 or x.size < MIN_SELFCAL_SEGMENTS * round(seg / dx):
                raise InputError(
                    f"record is {(x.size - 1) * dx:g} m; kalman_selfcal needs at least {need_m:g} m "
                    f"({MIN_SELFCAL_SEGMENTS} segments of {seg:g} m) to identify the vehicle and "
                    "the road level (--selfcal-segment-m, or --no-selfcal)")
        elif (x.size - 1) * dx < self.settings.segment_m - 1e-9:
            raise InputError(f"record is {(x.size - 1) * dx:g} m; the Kalman route needs at least "
                             f"one IRI segment ({self.settings.segment_m:g} m)")
        used = self.channels_of(record)
        _check_offsets({c: record.channels[c] for c in used})
        return used

    def reconstruct(self, record, true_profile=None) -> Reconstruction:
        t0 = time.perf_counter()
        name, st = self.method.name, self.settings
        used = self.check_record(record)
        dx = record.dx_m
        chans = {c: record.channels[c] for c in used}
        u = np.column_stack([chans[c] for c in used])
        v_rec = record.speed_kmh
        mask, stretches = record_mask(record)
        below = v_rec < KALMAN_MIN_SPEED_KMH
        if below.any():   # a stop or a crawl: smoothed at the minimum speed, not reported
            n = int(math.ceil(KALMAN_MASK_MARGIN_M / dx - 1e-9))
            slow = dilate(below, n, n)
            stretches += mask_stretches(
                record.distance_m, slow, f"speed below {KALMAN_MIN_SPEED_KMH:g} km/h (a stop "
                f"or a crawl; and {KALMAN_MASK_MARGIN_M:g} m around it)")
            mask = slow if mask is None else (mask | slow)
        if mask is not None and mask.all():
            _refuse_all_masked(record, name, f"the speed is below {KALMAN_MIN_SPEED_KMH:g} km/h "
                               "or the record's own masked stretches cover it")
        v = np.maximum(v_rec, KALMAN_MIN_SPEED_KMH)
        # constant (to round-off: a speed stored and read back jitters by 1e-14): the
        # steady-state gain, the same for a record read from a CSV or from a netCDF
        speed = round(float(v[0]), 9) if np.ptp(v) <= 1e-9 * abs(float(v[0])) else v
        warnings, calibration = [], None
        if name == "kalman_selfcal":
            try:
                cal = selfcal.self_calibrate(u, speed, dx, self.vehicle_params, used,
                                             segment_m=float(st.selfcal_segment_m))
            except ValueError as exc:
                raise InputError(f"self-calibration: {str(exc).splitlines()[0]}") from None
            payload = cal.payload_fraction
            params = cal.vehicle_parameters(self.vehicle_params)
            Rd, notes = kalman_measurement_variance(cal.noise_psd, chans, v, dx, st.noise_floor)
            warnings += [f"self-calibration: {w}" for w in cal.warnings]
            calibration = {
                "method": "roadpipe.estimators.selfcal.self_calibrate (Whittle likelihood)",
                "factors": cal.factors, "std_error": cal.std_error,
                "road": {"gd_n0_m3": cal.gd_n0_m3, "waviness": cal.waviness},
                "noise_psd_per_hz": cal.noise_psd, "nll": cal.nll,
                "evaluations": cal.evaluations, "seconds": cal.seconds,
                "seconds_per_evaluation": cal.seconds_per_evaluation, "warnings": cal.warnings,
                "bounds": {p: list(selfcal.factor_bounds(p)) for p in selfcal.PARAMETERS},
                "segment_m": float(st.selfcal_segment_m), "noise_floor_notes": notes}
        elif name == "kalman_true_vehicle":
            if record.payload_fraction is None:
                raise InputError("kalman_true_vehicle is a bound: it needs the drive's true payload")
            payload, params, Rd = float(record.payload_fraction), self.vehicle_params, None
        else:
            payload, params, Rd = self.payload0, self.vehicle_params, None
        try:
            ks = kalman.KalmanSmoother(params, payload_fraction=payload, channels=tuple(used),
                                       measurement_var_m2ps4=Rd, noise_to_signal=st.noise_to_signal,
                                       corner_cpm=st.corner_cpm, antialias=record.antialias)
            if np.ndim(speed) == 0:   # the steady-state gain for the mean, the full filter for std
                mean = ks.predict(u, speed, dx)
                info = dict(ks.last_info)
                std = ks.predict(u, speed, dx, return_std=True)[1]
            else:
                mean, std = ks.predict(u, speed, dx, return_std=True)
                info = dict(getattr(ks, "last_info", {}) or {})
            Rd = info.get("measurement_var_m2ps4", Rd)
            draws = ks.posterior_samples(u, speed, dx, int(st.samples), seed=int(st.seed))
        except ValueError as exc:
            raise InputError(f"Kalman smoother: {str(exc).splitlines()[0]}") from None
        if mask is None:
            iv = kalman.iri_interval(draws, dx, segment_m=st.segment_m, level=st.iri_level)
            probs = kalman.class_probabilities(draws, dx)
        else:
            mean, std = np.where(mask, np.nan, mean), np.where(mask, np.nan, std)
            draws = np.where(mask[None, :], np.nan, draws)
            iv, probs = _masked_draws_iri(draws, dx, st.segment_m, st.iri_level, record.distance_m)
        most = max(probs, key=lambda c: probs[c])
        x0 = float(record.distance_m[0])
        interval = {"iri_m_per_km": iv["iri_m_per_km"], "low": iv["iri_low_m_per_km"],
                    "high": iv["iri_high_m_per_km"], "level": st.iri_level,
                    "n_samples": int(st.samples),
                    "kind": "posterior (the smoother's draws; model error not included)",
                    "segment_end_m": [x0 + float(e) for e in iv["segment_end_m"]],
                    "segments": [{"end_m": x0 + float(e), "median": float(m), "low": float(lo),
                                  "high": float(hi)} for e, m, lo, hi in zip(
                        iv["segment_end_m"], iv["segments_iri_m_per_km"],
                        iv["segments_low_m_per_km"], iv["segments_high_m_per_km"])]}
        if self.conformal is not None:
            lo_c, hi_c = kalman.calibrated_iri_interval(iv["iri_m_per_km"], iv["iri_low_m_per_km"],
                                                        iv["iri_high_m_per_km"], self.conformal)
            interval.update(
                low=lo_c, high=hi_c, posterior_low=iv["iri_low_m_per_km"],
                posterior_high=iv["iri_high_m_per_km"],
                kind=(f"posterior widened by x{self.conformal['widening_factor']:.4g} (conformal, "
                      f"{self.conformal['n_drives']} validation drives); the segments' intervals "
                      "are the posterior's"),
                calibration={k: self.conformal[k] for k in ("method", "level", "n_drives",
                                                            "widening_factor", "guaranteed")})
        gvw = _vehicle.gross_vehicle_mass(self.vehicle_params)
        return Reconstruction(
            name, mean, "vehicle_model", elevation_std_m=std,
            selection={"method": "none: model-based (Kalman/RTS smoother)", "class": most,
                       "confidence": None, "distances": {}},
            model={"family": "kalman", "class": None, "speeds_kmh": [], "files": [],
                   "vehicle": self.vehicle_info, "payload_fraction": payload,
                   "nominal_payload_fraction": self.payload0, "channels": used,
                   "antialias": record.antialias,
                   "measurement_var_m2ps4": dict(zip(used, map(float, Rd or []))),
                   "gd_n0_m3_prior": info.get("gd_n0_m3"),
                   "road_prior": f"ISO 8608 w = 2, moment-matched level, corner {st.corner_cpm:g} "
                                 "cycles/m (roadpipe.estimators.kalman)",
                   "seed": int(st.seed), "unladen_gvw_kg": gvw},
            speed={"per_sample": True, "min_kmh": float(v_rec.min()), "max_kmh": float(v_rec.max()),
                   "mean_kmh": float(v_rec.mean()), "min_model_kmh": KALMAN_MIN_SPEED_KMH,
                   "below_samples": int(below.sum()), "clipped": False},   # masked, not reported
            iri=interval, class_probabilities=probs, calibration=calibration,
            payload_fraction=float(payload), warnings=warnings,
            seconds=time.perf_counter() - t0,
            masked=None if mask is None else masked_summary(record.distance_m, mask, stretches))


def build(name: str, *, model_set: ModelSet | None = None, vehicle_params: dict | None = None,
          payload_fraction: float = 0.0, vehicle_info: dict | None = None,
          allow_extrapolation: bool = False, kalman_settings: KalmanSettings = KalmanSettings(),
          conformal: dict | None = None) -> Reconstructor:
    """The :class:`Reconstructor` of the registry's method ``name``: what the command and
    the workflow both call, with the same settings."""
    m = method(name)
    if m.layout == "none":
        return Persistence()
    if m.layout == "vehicle":
        if vehicle_params is None:
            raise ValueError(f"{name} needs the vehicle's parameters")
        return KalmanRoute(name, vehicle_params, payload_fraction, kalman_settings, conformal,
                           vehicle_info)
    if model_set is None:
        raise ValueError(f"{name} needs the {m.family} model set")
    cls = RangeModel if m.layout == "range" else ClassNetworks
    return cls(name, model_set, allow_extrapolation)
