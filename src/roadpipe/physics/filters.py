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


@functools.lru_cache(maxsize=256)
def _sosfilt_zi(sos_bytes: bytes, n_sections: int) -> np.ndarray:
    import scipy.signal

    return scipy.signal.sosfilt_zi(np.frombuffer(sos_bytes).reshape(n_sections, 6))


def sosfiltfilt(sos, x, axis: int = -1, padlen: int | None = None) -> np.ndarray:
    """``scipy.signal.sosfiltfilt(sos, x, axis=axis, padtype="odd", padlen=padlen)``, the
    same operations in the same order (equal to the last bit), with the filter's steady-state
    initial conditions (``sosfilt_zi``, a small eigen-solve per section) computed once per
    distinct ``sos``: for the survey's 1 km drives that solve was a third of the filtering.

    Forwards from the odd extension's first value at steady state, backwards from the
    result's last value, the ``padlen`` samples (default ``3 (2 sections + 1)``, scipy's)
    at each end removed.
    """
    import scipy.signal
    from scipy.signal._arraytools import axis_reverse, axis_slice, odd_ext

    sos = np.ascontiguousarray(sos, dtype=float)
    x = np.asarray(x, dtype=float)
    n_sections = sos.shape[0]
    ntaps = 2 * n_sections + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    edge = ntaps * 3 if padlen is None else int(padlen)
    if x.shape[axis] <= edge:
        raise ValueError(f"The length of the input vector x must be greater than padlen, "
                         f"which is {edge}.")
    ext = odd_ext(x, edge, axis=axis) if edge > 0 else x
    shape = [1] * x.ndim
    shape[axis] = 2
    zi = _sosfilt_zi(sos.tobytes(), n_sections).reshape([n_sections] + shape)
    y, _ = scipy.signal.sosfilt(sos, ext, axis=axis, zi=zi * axis_slice(ext, stop=1, axis=axis))
    y, _ = scipy.signal.sosfilt(sos, axis_reverse(y, axis=axis), axis=axis,
                                zi=zi * axis_slice(y, start=-1, axis=axis))
    y = axis_reverse(y, axis=axis)
    return axis_slice(y, start=edge, stop=-edge, axis=axis) if edge > 0 else y
