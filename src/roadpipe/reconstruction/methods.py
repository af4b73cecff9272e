"""The reconstruction methods: which ``--method``/``--protocol`` runs which model family,
the checks a record must pass for a method (units, speed range) and the Kalman route's
settings and measurement noise.
"""

from __future__ import annotations

import math
import numpy as np
from roadpipe.reconstruction.store import ModelSet


#: (method, protocol) -> model family. ``open_loop`` is never here: it needs the true profile.
ROUTES = {
    ("range", "range_linear"): "range_linear",
    ("network", "lookahead"): "lookahead",
    ("network", "closed_loop"): "narx",
    ("linear", "linear"): "linear",
    ("kalman", "kalman_selfcal"): "kalman",
    ("kalman", "kalman"): "kalman",
}


#: ``--method`` when none is given: one range model for every speed and class (issue 11).
DEFAULT_METHOD = "range"


#: ``--protocol`` when none is given, per method.
DEFAULT_PROTOCOLS = {"range": "range_linear", "network": "lookahead", "linear": "linear",
                     "kalman": "kalman_selfcal"}


#: Families that need no trained models: model-based (the vehicle's parameters instead;
#: :func:`run_kalman`). ``kalman_selfcal`` estimates the vehicle factors from the record,
#: ``kalman`` (``--no-selfcal``) smooths with the nominal vehicle as it is.
MODEL_FREE_FAMILIES = frozenset({"kalman"})


#: Families of :mod:`roadpipe.reconstruction.reconstructors`: ONE model for every speed, payload and class
#: (no class selection), applied with the speed at every sample of the record
#: (:class:`roadpipe.reconstruction.reconstructors.DriveRecord`). The other families are per class (and per
#: grid speed) and assume a constant speed.
RANGE_FAMILIES = frozenset({"range_linear"})


#: Amplitude tolerance of the unit check (see :func:`check_units`).
SCALE_TOLERANCE = 2.0


def _models_at(model_set: ModelSet, speed_kmh: float, extrapolate: bool):
    """Grid speeds (with blend weights) used at ``speed_kmh``; warnings; raises outside range."""
    from roadpipe.io import InputError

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
       9.81 x smaller), ``p > 2 r_hi`` is "too large — in mm/s^2, cm/s^2 or milli-g?".
       With ``allow`` (``--allow-extrapolation``) the scale rule warns instead.

    What it cannot catch: a record in g with gravity removed, of a road rough enough that
    ``p`` lands inside the trained range (for an A-H model set, roads rougher than about
    class B look like a smoother road in m/s^2). Scale alone cannot tell these apart.

    Returns
    -------
    list of str
        Warnings (also: the record's peak beyond the whole training range).
    """
    from roadpipe.io import InputError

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
        elif peak > SCALE_TOLERANCE * r_hi:
            message = (f"{c}: peak {peak:.3g} m/s^2 is {peak / r_hi:.1f} x above the largest "
                       f"training range ({r_hi:.3g} m/s^2): in mm/s^2, cm/s^2 or milli-g?")
        if message and not allow:
            raise InputError(message + "; if the unit is right, pass --allow-extrapolation")
        if message:
            warnings.append(message + " (--allow-extrapolation: reconstructed anyway)")
        elif peak > r_hi:
            warnings.append(f"{c}: peak {peak:.3g} m/s^2 exceeds every training range "
                            f"(largest {r_hi:.3g} m/s^2): the networks extrapolate")
    return warnings


def reconstruct_all(model_set: ModelSet, channels: dict, speed_kmh: float, protocol: str,
                    weights=None, progress=None) -> dict:
    """Every class network's reconstruction of the record ``{class: elevation [m]}``.

    Per-speed families blend the grid speeds of ``weights`` (``[(speed, weight), ...]``, see
    :func:`roadpipe.reconstruction.methods.speed_weights`); NaN where a network's window is incomplete.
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
            z = z + w * model.predict(u, protocol)
        out[cls] = np.asarray(z, dtype=float)
    return out


def check_speed_range(speed_kmh, trained_kmh, family: str, allow: bool = False):
    """The speed at every grid sample against a range model's trained range.

    A sample is outside when its speed is below ``trained_kmh[0]`` or above
    ``trained_kmh[1]`` (1e-9 km/h tolerance); a stop, merged by the resampling, is a sample
    at (or near) 0 km/h and counts as outside. Any sample outside is an InputError naming the
    range, the lowest and highest speed seen and the share of the record outside, unless
    ``allow`` (``--allow-extrapolation``): then the speed the model uses is clipped to the
    range and a warning says how many samples were affected.

    Returns
    -------
    (speed_used_kmh, warnings, info)
        ``info`` for the summary: min/max seen, trained range, share outside, clipped.
    """
    from roadpipe.io import InputError

    v = np.asarray(speed_kmh, dtype=float)
    lo, hi = (float(s) for s in trained_kmh)
    outside = (v < lo - 1e-9) | (v > hi + 1e-9)
    share = float(outside.mean())
    info = {"per_sample": True, "min_kmh": float(v.min()), "max_kmh": float(v.max()),
            "mean_kmh": float(v.mean()), "trained_range_kmh": [lo, hi],
            "outside_share": share, "outside_samples": int(outside.sum()),
            "clipped": bool(outside.any())}
    if not outside.any():
        return v, [], info
    seen = (f"the record's speed spans {v.min():.3g}-{v.max():.3g} km/h: {100 * share:.3g} % of "
            f"its {v.size} samples ({int(outside.sum())}) are outside the {lo:.3g}-{hi:.3g} km/h "
            f"the {family} model was trained for")
    if not allow:
        raise InputError(f"{seen} (a stop counts as outside); pass --allow-extrapolation to "
                         "clip the speed the model uses to that range")
    return np.clip(v, lo, hi), [f"{seen}: the speed the model uses was clipped to the range "
                                "there (--allow-extrapolation)"], info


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


#: Slowest speed [km/h] at a grid station the time-domain model accepts: a stop (merged by
#: :func:`resample` into one station at ~0 km/h) has no sampling interval dx / v.
KALMAN_MIN_SPEED_KMH = 5.0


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
    from roadpipe.io import InputError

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
