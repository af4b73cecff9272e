"""Choosing the class network at test time.

The paper trains one network per ISO class and, at test time, keeps the network whose
reconstruction has the smallest error against the *true* profile. A user has no true
profile, so that choice is reported only as ``oracle``. roadpipe's own choice uses the
accelerations alone:

``psd_consistency``
    Every class network reconstructs the record. A network trained on class c is
    self-consistent when its reconstruction's fitted Gd(n0) (ISO 8608, w fixed) lies near
    the middle of class c: the networks extrapolate poorly, so a network trained on
    smoother roads under-reads a rough road and vice versa, and the one whose output
    agrees with its own training class is the one operating inside its training range.
    The distance of network c is ``d_c = |log4(Gd_c / Gd_mean(c))|`` in class widths
    (one class spans a factor 4 in Gd(n0)); the network with the smallest ``d_c`` is chosen.
    The confidence is the softmax weight of that network with scores ``-d_c**2 / (2 s**2)``,
    ``s = 0.5`` class: about 0.9 when the runner-up is a whole class further off, near
    ``1/k`` when ``k`` networks are equally consistent.
"""

from __future__ import annotations

import numpy as np

from roadpipe.physics.assess import classify_profile, error_percent
from roadpipe.physics.road import gd_n0

SELECTIONS = ("psd_consistency", "oracle")


def selection_for(protocol: str) -> str:
    """The class selection reported for a protocol.

    ``"oracle"`` (the paper's choice, by the error against the true profile) for the paper's
    ``open_loop`` protocol; ``"psd_consistency"`` (accelerations only) for every other one.
    """
    return "oracle" if str(protocol) == "open_loop" else "psd_consistency"
_SOFTMAX_SCALE_CLASSES = 0.5


def consistency_distances(estimates: dict, dx_m: float, band_cpm, nperseg: int = 256) -> dict:
    """``d_c`` [class widths] of each class network's reconstruction, see module docstring.

    Parameters
    ----------
    estimates : dict
        ``{iso_class: reconstructed elevation [m]}``, one entry per class network.
    dx_m : float
        Sample spacing [m].
    band_cpm : (float, float)
        Band of the Gd(n0) fit [cycles/m].
    """
    out = {}
    if len(estimates) == 1:  # one model (e.g. the Kalman smoother): nothing to choose
        return {cls: 0.0 for cls in estimates}
    for cls, z in estimates.items():
        z = np.asarray(z, dtype=float)
        z = z[np.isfinite(z)]
        if z.size < 16 or not np.all(np.isfinite(z)) or np.allclose(z, 0):
            out[cls] = np.inf
            continue
        gd = classify_profile(z, dx_m, band_cpm=band_cpm, nperseg=nperseg)["gd_n0_m3"]
        out[cls] = abs(np.log(gd / gd_n0(cls, "mean")) / np.log(4.0))
    return out


def select_psd_consistency(estimates: dict, dx_m: float, band_cpm, nperseg: int = 256):
    """Class network chosen from the reconstructions alone.

    Returns
    -------
    (str, float, dict)
        Chosen class, confidence [0..1], and the distances ``d_c`` of every network.
    """
    d = consistency_distances(estimates, dx_m, band_cpm, nperseg)
    classes = list(d)
    dist = np.array([d[c] for c in classes])
    if not np.isfinite(dist).any():
        raise ValueError("no class network produced a usable reconstruction")
    scores = np.where(np.isfinite(dist), -(dist**2) / (2 * _SOFTMAX_SCALE_CLASSES**2), -np.inf)
    weights = np.exp(scores - scores.max())
    weights /= weights.sum()
    best = int(np.argmax(weights))
    return classes[best], float(weights[best]), d


def select_oracle(estimates: dict, truth) -> str:
    """The paper's choice: the network with the smallest error against the true profile.

    Needs the true profile: for reproducing the paper only, labelled ``oracle`` wherever
    it is reported.
    """
    truth = np.asarray(truth, dtype=float)
    errors = {}
    for cls, z in estimates.items():
        z = np.asarray(z, dtype=float)
        ok = np.isfinite(z)
        errors[cls] = error_percent(z[ok], truth[ok]) if ok.sum() > 16 else np.inf
    return min(errors, key=errors.get)
