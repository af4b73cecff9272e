"""Butterworth designs, cached: the same few filters are designed for every drive of a survey.

``scipy.signal.butter(..., output="sos")`` costs about as much as filtering a 1 km record
with it (zpk2sos); a survey designs the same anti-alias, defect high-pass and band-pass
filters for every file. :func:`butter_sos` designs each (order, band, type, rate) once per
process.
"""
from __future__ import annotations

import functools

import numpy as np


@functools.lru_cache(maxsize=256)
def _butter_sos(order: int, wn, btype: str, fs) -> np.ndarray:
    import scipy.signal

    return scipy.signal.butter(order, wn, btype=btype, fs=fs, output="sos")


def butter_sos(order: int, wn, btype: str = "lowpass", fs: float | None = None) -> np.ndarray:
    """``scipy.signal.butter(order, wn, btype, fs=fs, output="sos")``, designed once per
    distinct argument set (a copy each call: scipy's filters want a writeable array).

    Parameters
    ----------
    order : int
    wn : float or (float, float)
        Cut-off(s), in the units of ``fs`` (or normalised to Nyquist without ``fs``).
    btype : {"lowpass", "highpass", "bandpass", "bandstop"}
    fs : float, optional
        Sampling rate.
    """
    key = tuple(float(w) for w in np.atleast_1d(wn))
    return _butter_sos(int(order), key if len(key) > 1 else key[0], btype,
                       None if fs is None else float(fs)).copy()
