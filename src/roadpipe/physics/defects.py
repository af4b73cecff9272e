"""Discrete defects (potholes) found in a road profile, and their scoring against the truth.

One detector, :func:`detect_depressions`, serves the workflow's assessment and
``roadpipe reconstruct``: it looks at the whole record and sees the reconstruction only. The
truth enters afterwards, in :func:`score_detections`, which matches detections to the true
defects and counts what was missed and what was detected where there is nothing.
"""

from __future__ import annotations

import numpy as np

from roadpipe.physics.filters import butter_sos, sosfiltfilt

#: Detector settings: high-pass corner [m], threshold [robust rms], widest depression [m].
HIGHPASS_M = 5.0
K_ROBUST_RMS = 4.0
MAX_WIDTH_M = 3.0
#: A detection within this distance [m] of a true pothole's centre (or half its width, if
#: larger) is that pothole; inside a damaged patch (plus this margin) it is not a false one.
MATCH_TOLERANCE_M = 2.0


def detect_depressions(distance_m, elevation_m, dx_m: float, k: float = K_ROBUST_RMS,
                       highpass_m: float = HIGHPASS_M, max_width_m: float = MAX_WIDTH_M) -> list[dict]:
    """Short depressions (potholes) in a profile, from the profile alone.

    The profile is high-passed at ``highpass_m`` (4th-order Butterworth, zero-phase), its
    robust rms ``s = 1.4826 MAD`` (so that the defects themselves do not inflate it) sets the
    threshold: every local minimum deeper than ``k s`` whose width at half its depth is at
    most ``max_width_m`` is a depression. Minima closer than ``max_width_m`` keep the deepest.
    NaN samples (a network's incomplete window at the ends) are ignored.

    Parameters
    ----------
    distance_m, elevation_m : array_like
        Uniformly spaced stations [m] and elevations [m].
    dx_m : float
        Station spacing [m].

    Returns
    -------
    list of dict
        ``{"position_m", "depth_m", "width_m", "score"}`` (depth in the high-passed profile
        [m], score = depth / s), deepest first.
    """
    import scipy.signal

    x = np.asarray(distance_m, dtype=float)
    z = np.asarray(elevation_m, dtype=float)
    ok = np.flatnonzero(np.isfinite(z))
    if ok.size < 16:
        return []
    x, z = x[ok[0]:ok[-1] + 1], z[ok[0]:ok[-1] + 1]
    z = np.where(np.isfinite(z), z, np.nanmean(z))
    sos = butter_sos(4, 1.0 / highpass_m, "highpass", fs=1.0 / dx_m)
    r = sosfiltfilt(sos, z - z.mean())
    s = 1.4826 * float(np.median(np.abs(r - np.median(r))))
    if not s > 0:
        return []
    sep = max(1, int(round(max_width_m / dx_m)))
    idx, _ = scipy.signal.find_peaks(-r, height=k * s, distance=sep)
    found = []
    for i in idx:
        depth = -r[i]
        lo = i
        while lo > 0 and r[lo] < -depth / 2:
            lo -= 1
        hi = i
        while hi < r.size - 1 and r[hi] < -depth / 2:
            hi += 1
        width = (hi - lo) * dx_m
        if width <= max_width_m:
            found.append({"position_m": float(x[i]), "depth_m": float(depth),
                          "width_m": float(width), "score": float(depth / s)})
    return sorted(found, key=lambda d: -d["score"])


def score_detections(positions_m, potholes, patches=(), tolerance_m: float = MATCH_TOLERANCE_M) -> dict:
    """Match detections to the true defects of one drive.

    Parameters
    ----------
    positions_m : sequence of float
        Detected depression positions [m] (:func:`detect_depressions`).
    potholes : sequence of (centre_m, width_m)
        True potholes. Each is matched to the nearest unmatched detection within
        ``max(tolerance_m, width_m / 2)`` of its centre.
    patches : sequence of (start_m, end_m)
        Damaged patches: detections inside ``[start - tol, end + tol]`` are neither matches
        nor false detections (a patch is rough, not a single defect).

    Returns
    -------
    dict
        ``location_error_m`` (detected minus true centre [m] per pothole, NaN if missed),
        ``missed`` (count), ``false_detections`` (count of detections matched to nothing and
        outside every patch).
    """
    pos = [float(p) for p in positions_m]
    used = set()
    errors, missed = [], 0
    for centre, width in potholes:
        tol = max(tolerance_m, 0.5 * float(width))
        cand = [(abs(p - centre), i) for i, p in enumerate(pos) if i not in used and abs(p - centre) <= tol]
        if not cand:
            errors.append(float("nan"))
            missed += 1
            continue
        _, i = min(cand)
        used.add(i)
        errors.append(pos[i] - float(centre))
    false = 0
    for i, p in enumerate(pos):
        if i in used:
            continue
        if any(a - tolerance_m <= p <= b + tolerance_m for a, b in patches):
            continue
        false += 1
    return {"location_error_m": errors, "missed": missed, "false_detections": false}
