"""Road assessment: Welch PSD, ISO 8608 class, IRI (ASTM E1926), R and error.

Ngwangwa et al. (2010), Sections 3.2 and 5 (Welch PSD with a Hamming window and 256-point
segments, ISO 8608 classes, IRI); ASTM E1926-08 (IRI from longitudinal profile).
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.linalg
import scipy.signal

from roadpipe.physics.road import ISO_CLASSES, ISO_N0_CPM, gd_n0
from roadpipe.physics.filters import butter_sos, sosfiltfilt

__all__ = [
    "DEFAULT_FIT_BAND_CPM",
    "GOLDEN_CAR",
    "welch_psd",
    "fit_gd_n0",
    "iso_class_of",
    "classify_profile",
    "golden_car_transition",
    "iri",
    "rectified_slope",
    "pearson_r",
    "error_percent",
    "bandpass",
]

#: Default band of the Gd(n0) fit [cycles/m]: wavelengths 1..20 m (see fit_gd_n0).
DEFAULT_FIT_BAND_CPM = (0.05, 1.0)

#: ASTM E1926 Golden Car, per unit sprung mass: c = cs/ms [1/s], k1 = kt/ms, k2 = ks/ms
#: [1/s^2], mu = mu/ms [-].
GOLDEN_CAR = {"c": 6.0, "k1": 653.0, "k2": 63.3, "mu": 0.15}


def _welch(z: np.ndarray, fs: float, nperseg: int, window: str):
    """``scipy.signal.welch(z, fs, window, nperseg, axis=-1)`` (50 % overlap, mean removed
    per segment, density scaling), with the segments framed first (a strided view) so that
    scipy transforms them in one vectorised pass: scipy's Welch (via ``ShortTimeFFT``) loops
    over the segments in Python, 3x slower on a 1 km profile's 29 segments. The same
    periodograms, averaged (equal to ~1e-15 relative; tests/test_assess.py)."""
    from numpy.lib.stride_tricks import sliding_window_view

    n = z.shape[-1]
    nper = min(int(nperseg), n)
    step = nper - nper // 2
    if n <= nper:
        return scipy.signal.welch(z, fs=fs, window=window, nperseg=nper, axis=-1)
    count = (n - nper // 2) // step   # scipy's segments: no padding, a short tail dropped
    frames = sliding_window_view(z, nper, axis=-1)[..., ::step, :][..., :count, :]
    f, p = scipy.signal.welch(frames, fs=fs, window=window, nperseg=nper, axis=-1)
    return f, p.mean(axis=-2)


def welch_psd(elevation_m, dx_m: float, nperseg: int = 256, window: str = "hamming"):
    """One-sided displacement PSD of a profile by Welch's method (paper Section 5).

    Parameters
    ----------
    elevation_m : array_like
        Profile z(x) [m], evenly spaced.
    dx_m : float
        Sample spacing [m]; the sampling rate is 1/dx [samples/m].
    nperseg : int, default 256
        Segment length [samples] (the paper: 256), capped at the profile length;
        50 % overlap, mean removed per segment (scipy defaults).
    window : str, default "hamming"
        Window (the paper: Hamming).

    Returns
    -------
    n_cpm : numpy.ndarray
        Spatial frequencies [cycles/m], n = 0 dropped.
    gd_m3 : numpy.ndarray
        Gd(n) [m^3] (m^2 per cycle/m).
    """
    z = np.asarray(elevation_m, dtype=float)
    if not dx_m > 0:
        raise ValueError(f"dx_m must be > 0, got {dx_m!r}")
    if z.ndim != 1 or z.size < 8:
        raise ValueError("elevation_m must be 1-D with at least 8 samples")
    n, p = _welch(z, 1.0 / dx_m, nperseg, window)
    return n[1:], p[1:]


def fit_gd_n0(n_cpm, gd_m3, band_cpm=DEFAULT_FIT_BAND_CPM, n0_cpm: float = ISO_N0_CPM,
              waviness: float = 2.0) -> float:
    """Fit Gd(n0) to a measured PSD with the slope w fixed (ISO 8608 classification).

    Least squares in log space: log Gd(n0) = mean over the band of
    log(Gd(n) (n/n0)^w), i.e. the geometric mean of the PSD referred to n0.

    Parameters
    ----------
    n_cpm, gd_m3 : array_like
        PSD as from :func:`welch_psd` [cycles/m], [m^3].
    band_cpm : (float, float), default (0.05, 1.0)
        Fit band [cycles/m], wavelengths 1..20 m. roadpipe's choice for 512 m profiles at
        4 samples/m with 256-point Welch segments: the lowest Welch line is 1/64 cycles/m
        and the Hamming window's leakage and smoothing bias the first few lines of a steep
        n^-2 spectrum, so the band starts at 3.2 lines; it stops at 1 cycle/m, half the
        Nyquist frequency, clear of anti-alias and low-pass roll-off; and it lies inside
        the waveband a vehicle observes (about 1..50 m), so it applies to reconstructed
        profiles too.
    n0_cpm : float, default 0.1
        Reference spatial frequency [cycles/m].
    waviness : float, default 2.0
        Fixed slope w [-].

    Returns
    -------
    float
        Gd(n0) [m^3].
    """
    n = np.asarray(n_cpm, dtype=float)
    g = np.asarray(gd_m3, dtype=float)
    lo, hi = map(float, band_cpm)
    if not (0 < lo < hi):
        raise ValueError(f"invalid band {band_cpm!r}: need 0 < n_min < n_max [cycles/m]")
    sel = (n >= lo) & (n <= hi) & (g > 0)
    if not sel.any():
        raise ValueError(f"no positive PSD line inside the fit band {band_cpm!r} cycles/m")
    return float(np.exp(np.mean(np.log(g[sel] * (n[sel] / n0_cpm) ** waviness))))


def iso_class_of(gd_n0_m3: float) -> str:
    """ISO 8608 class whose [lower, upper) range holds Gd(n0).

    Parameters
    ----------
    gd_n0_m3 : float
        Gd(n0 = 0.1 cycles/m) [m^3].

    Returns
    -------
    str
        Class letter. Values below A's lower limit (8e-6 m^3) are "A" and values at or above
        H's upper limit are "H": the standard leaves those ends open.
    """
    g = float(gd_n0_m3)
    if not (np.isfinite(g) and g > 0):
        raise ValueError(f"gd_n0_m3 must be finite and > 0, got {gd_n0_m3!r}")
    lowers = np.array([gd_n0(c, "lower") for c in ISO_CLASSES[1:]])  # B..H lower limits
    return ISO_CLASSES[int(np.searchsorted(lowers, g, side="right"))]


def classify_profile(elevation_m, dx_m: float, band_cpm=DEFAULT_FIT_BAND_CPM,
                     nperseg: int = 256, window: str = "hamming",
                     n0_cpm: float = ISO_N0_CPM, waviness: float = 2.0) -> dict:
    """ISO 8608 class of a profile: Welch PSD, fixed-slope fit of Gd(n0), class lookup.

    Returns
    -------
    dict
        ``{"iso_class": str, "gd_n0_m3": float}`` (Gd(n0) [m^3]).
    """
    n, g = welch_psd(elevation_m, dx_m, nperseg=nperseg, window=window)
    gd = fit_gd_n0(n, g, band_cpm=band_cpm, n0_cpm=n0_cpm, waviness=waviness)
    return {"iso_class": iso_class_of(gd), "gd_n0_m3": gd}


def classify_profiles(elevation_m, dx_m: float, band_cpm=DEFAULT_FIT_BAND_CPM,
                      nperseg: int = 256, window: str = "hamming",
                      n0_cpm: float = ISO_N0_CPM, waviness: float = 2.0) -> list[dict]:
    """:func:`classify_profile` of each row of ``elevation_m`` (equal-length profiles, e.g. a
    survey's 100 m segments), with one Welch call over all rows.

    Parameters
    ----------
    elevation_m : array_like, shape (k, m)
        k profiles [m] of m >= 8 samples each, evenly spaced at ``dx_m`` [m].

    Returns
    -------
    list of dict
        One ``{"iso_class", "gd_n0_m3"}`` per row, as :func:`classify_profile` gives it.
    """
    z = np.asarray(elevation_m, dtype=float)
    if z.ndim != 2 or z.shape[1] < 8:
        raise ValueError("elevation_m must be 2-D (profiles x samples) with >= 8 samples each")
    if not dx_m > 0:
        raise ValueError(f"dx_m must be > 0, got {dx_m!r}")
    n, p = _welch(z, 1.0 / dx_m, nperseg, window)
    out = []
    for row in p:
        gd = fit_gd_n0(n[1:], row[1:], band_cpm=band_cpm, n0_cpm=n0_cpm, waviness=waviness)
        out.append({"iso_class": iso_class_of(gd), "gd_n0_m3": gd})
    return out


@functools.lru_cache(maxsize=64)
def _golden_car_transition(dx_m: float, speed_kmh: float):
    c, k1, k2, mu = (GOLDEN_CAR[key] for key in ("c", "k1", "k2", "mu"))
    a = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-k2, -c, k2, c],
                  [0.0, 0.0, 0.0, 1.0],
                  [k2 / mu, c / mu, -(k1 + k2) / mu, -c / mu]])
    b = np.array([0.0, 0.0, 0.0, k1 / mu])
    st = scipy.linalg.expm(a * dx_m / (speed_kmh / 3.6))
    pr = np.linalg.solve(a, (st - np.eye(4)) @ b)
    return st, pr


def golden_car_transition(dx_m: float, speed_kmh: float = 80.0):
    """Exact state-transition matrices of the Golden Car for one step dx/v (ASTM E1926).

    States z = [zs', zs'', zu', zu''] driven by the profile slope; continuous system
    A, B as in ASTM E1926, discretised exactly: ST = expm(A dt), PR = A^-1 (ST - I) B,
    dt = dx / v.

    Returns
    -------
    ST : numpy.ndarray, shape (4, 4)
    PR : numpy.ndarray, shape (4,)
    """
    st, pr = _golden_car_transition(float(dx_m), float(speed_kmh))   # designed once per (dx, v)
    return st.copy(), pr.copy()


#: Relative tolerance of :func:`_samples_half_up`: a length/spacing ratio within this of a
#: half-integer counts as the half-integer (float noise in a CSV's dx, e.g. 0.1*(1+-1e-12)).
_HALF_UP_RTOL = 1e-9


def _samples_half_up(length_m: float, dx_m: float) -> int:
    """Whole samples in ``length_m`` at spacing ``dx_m``: nearest integer, halves rounded up.

    ASTM E1926 (and Sayers' reference program) take the number of samples of a length as
    the nearest integer (Fortran NINT: halves away from zero, i.e. up for lengths), so the
    250 mm base at dx = 0.1 m is 3 samples (0.25 / 0.1 = 2.5 -> 3). Python's ``round``
    rounds halves to even, and ``0.25 / dx`` lands either side of 2.5 with float noise, so
    the ratio is nudged up by a relative ``_HALF_UP_RTOL`` before ``floor(r + 0.5)``:
    deterministic for dx = 0.1 and 0.1 * (1 +- 1e-12) alike.
    """
    r = float(length_m) / float(dx_m)
    return int(np.floor(r * (1.0 + _HALF_UP_RTOL) + 0.5))


def _rectified_slope(z: np.ndarray, dx_m: float, speed_kmh: float) -> np.ndarray:
    """ASTM E1926 rectified slope |z1 - z3| [m/m] for every profile step (continuous run);
    ``z`` 1-D (one profile) or 2-D (one profile per row, filtered together)."""
    Z = np.atleast_2d(z)
    n = Z.shape[1]
    # 250 mm moving average only when dx < 0.25 m; sample counts half up (_samples_half_up)
    base = max(1, _samples_half_up(0.25, dx_m))
    n11 = _samples_half_up(11.0, dx_m)
    if n <= max(n11, base) + 1:
        raise ValueError(
            f"profile of {n} samples at dx = {dx_m:g} m is shorter than the 11 m "
            "IRI initialisation length"
        )
    # moving average of slope over the base length == elevation difference across it
    slope = (Z[:, base:] - Z[:, :-base]) / (base * dx_m)
    st, pr = golden_car_transition(dx_m, speed_kmh)
    # initial state from the slope over the first 11 m: z1 = z3 = (y(11 m) - y(0)) / 11
    s0 = (Z[:, n11] - Z[:, 0]) / 11.0
    x0 = np.zeros((Z.shape[0], 4))
    x0[:, 0] = x0[:, 2] = s0
    # modal form: ST = V diag(lam) V^-1, q_i = lam_i q_(i-1) + g u_i, out = c V q
    lam, v = np.linalg.eig(st)
    vinv = np.linalg.inv(v)
    g = vinv @ pr
    q0 = x0 @ vinv.T
    cv = np.array([1.0, 0.0, -1.0, 0.0]) @ v
    rel = np.zeros(slope.shape, dtype=complex)
    for j in range(4):  # recursion x_i = ST x_(i-1) + PR u_i, x_0 = initial state
        q, _ = scipy.signal.lfilter([g[j]], [1.0, -lam[j]], slope.astype(complex), axis=1,
                                    zi=(lam[j] * q0[:, j])[:, None])
        rel += cv[j] * q
    rs = np.abs(rel.real)
    return rs[0] if np.ndim(z) == 1 else rs


def _segment_means(rs: np.ndarray, dx_m: float, segment_m: float, n_samples: int):
    """IRI [m/km] per consecutive segment of ``nint(segment_m / dx)`` steps of the rectified
    slope ``rs`` (last axis), and the segment ends [m] (capped at ``n_samples dx``)."""
    n_seg = _samples_half_up(segment_m, dx_m)
    if n_seg < 1:
        raise ValueError(f"segment_m = {segment_m!r} is shorter than one sample")
    idx = np.arange(rs.shape[-1]) // n_seg
    counts = np.bincount(idx)
    sums = np.apply_along_axis(lambda r: np.bincount(idx, weights=r), -1, rs)
    ends = np.minimum((np.arange(counts.size) + 1) * n_seg, n_samples) * dx_m
    return 1000.0 * sums / counts, ends


def iri(elevation_m, dx_m: float, segment_m: float | None = None, speed_kmh: float = 80.0):
    """International Roughness Index, ASTM E1926 (Golden Car quarter-car).

    The profile's slope, averaged over 250 mm when dx < 0.25 m (no smoothing otherwise),
    drives the Golden Car (c = 6.0 1/s, k1 = 653, k2 = 63.3 1/s^2, mu = 0.15) at 80 km/h
    through its exact state-transition matrices; the state starts from the slope over the
    first 11 m (z1 = z3 = (y(11 m) - y(0)) / 11, z2 = z4 = 0). IRI is the mean rectified
    slope |z1 - z3| [m/m] x 1000 -> [m/km]. The recursion runs in modal form with
    ``scipy.signal.lfilter`` (20 000 samples in about a millisecond).

    Lengths become whole samples as ASTM E1926 does it: the nearest integer with halves
    rounded up, ``max(1, nint(0.25 / dx))`` samples for the moving-average base (dx = 0.1 m
    -> 3 samples, 0.3 m; the ERPUG reference values at dx = 0.1 m need 3), ``nint(11 / dx)``
    for the initialisation and ``nint(segment_m / dx)`` per segment. The ratio is taken
    with a relative tolerance of 1e-9, so float noise in dx (0.1 read from a CSV as
    0.1 * (1 +- 1e-12)) cannot flip the count.

    Parameters
    ----------
    elevation_m : array_like
        Profile elevation [m], evenly spaced, at least 11 m long.
    dx_m : float
        Sample spacing [m].
    segment_m : float, optional
        Also report IRI per consecutive segment of this length [m] (to whole samples,
        halves up). The run is continuous over the whole profile (the state carries over
        between segments; one 11 m initialisation at the start); rectified-slope sample i,
        the step from profile sample i to i + base, belongs to segment i // (segment_m/dx).
        The last segment is shorter by the base length (and by any remainder). This
        reproduces the ERPUG/EN 13036-5 reference 20 m values within 0.004 m/km.
    speed_kmh : float, default 80.0
        Simulation speed [km/h]; the IRI is defined at 80 km/h only.

    Raises
    ------
    ValueError
        A non-finite value in ``elevation_m`` (a masked station): a NaN would otherwise run
        through the Golden Car into every later value. A profile with gaps is
        :func:`iri_of_runs`'.

    Returns
    -------
    float or dict
        IRI [m/km] when ``segment_m`` is None; otherwise
        ``{"iri_m_per_km": float, "segments_iri_m_per_km": ndarray,
        "segment_end_m": ndarray}`` with segment ends measured from the profile start with
        each sample standing for dx of road (ERPUG's first sample sits at x = dx), capped at
        N dx.
    """
    bad = int(np.count_nonzero(~np.isfinite(np.asarray(elevation_m, dtype=float))))
    if bad:
        raise ValueError(f"profile has {bad} non-finite value(s) (NaN: masked stations); the IRI "
                         "of a profile with gaps is iri_of_runs'")
    rs = rectified_slope(elevation_m, dx_m, speed_kmh)
    whole = 1000.0 * float(rs.mean())
    if segment_m is None:
        return whole
    seg, ends = _segment_means(rs, dx_m, segment_m, np.size(elevation_m))
    return {"iri_m_per_km": whole, "segments_iri_m_per_km": seg, "segment_end_m": ends}


def rectified_slope(elevation_m, dx_m: float, speed_kmh: float = 80.0) -> np.ndarray:
    """The Golden Car's rectified slope |z1 - z3| [m/m], one value per profile step.

    The same continuous ASTM E1926 run as :func:`iri` (250 mm moving average, 11 m
    initialisation, exact transition matrices): ``iri(z, dx) == 1000 * rectified_slope(z,
    dx).mean()``. Value i is the step from profile sample i to i + base (base =
    ``max(1, nint(0.25 / dx))`` samples), so there are ``len(z) - base`` values; callers
    that average it over other windows (segments on stations, a sliding base for
    localized roughness, see :mod:`roadpipe.physics.indices`) take value i to stand for the road
    from ``i dx`` to ``(i + 1) dx`` after the first station, as :func:`iri`'s segments do.

    Parameters
    ----------
    elevation_m : array_like
        Profile elevation [m], evenly spaced, longer than 11 m.
    dx_m : float
        Sample spacing [m].
    speed_kmh : float, default 80.0
        Simulation speed [km/h].

    Returns
    -------
    numpy.ndarray
        Rectified slope [m/m] (x 1000 for m/km).
    """
    z = np.asarray(elevation_m, dtype=float)
    if not (np.isfinite(dx_m) and dx_m > 0):
        raise ValueError(f"dx_m must be > 0, got {dx_m!r}")
    if not speed_kmh > 0:
        raise ValueError(f"speed_kmh must be > 0, got {speed_kmh!r}")
    if z.ndim != 1:
        raise ValueError("elevation_m must be 1-D")
    key = (z.size, float(dx_m), float(speed_kmh), hash(z.tobytes()))
    hit = _SLOPE_MEMO.get(key)
    if hit is not None and np.array_equal(hit[0], z):
        return hit[1].copy()
    rs = _rectified_slope(z, dx_m, speed_kmh)
    _SLOPE_MEMO[key] = (z.copy(), rs.copy())
    while len(_SLOPE_MEMO) > _SLOPE_MEMO_SIZE:
        _SLOPE_MEMO.pop(next(iter(_SLOPE_MEMO)))
    return rs


#: :func:`rectified_slope` of the last few profiles (content-keyed, checked element by
#: element on a hit): a survey drive's whole-record IRI, its segment table and its localized
#: roughness run the Golden Car on the same profile; the memo runs it once. Bounded, so it
#: holds at most a few profiles' worth of memory.
_SLOPE_MEMO: dict = {}
_SLOPE_MEMO_SIZE = 4


def _pair(estimate, truth):
    e = np.asarray(estimate, dtype=float)
    t = np.asarray(truth, dtype=float)
    if e.shape != t.shape or e.size == 0:
        raise ValueError(f"estimate and truth must have the same non-empty shape, "
                         f"got {e.shape} and {t.shape}")
    return e.ravel(), t.ravel()


def pearson_r(estimate, truth) -> float:
    """Pearson's correlation coefficient R [-] (MATLAB ``postreg``'s R)."""
    e, t = _pair(estimate, truth)
    return float(np.corrcoef(e, t)[0, 1])


def error_percent(estimate, truth) -> float:
    """Normalised mean-square error [%]: 100 mean((est - true)^2) / mean(true^2).

    roadpipe's normalisation, used everywhere; it stands in for the paper's "error %",
    which comes from MATLAB ``mse`` without a stated normalisation.
    """
    e, t = _pair(estimate, truth)
    den = np.mean(t**2)
    if den == 0:
        raise ValueError("truth is identically zero: error_percent undefined")
    return float(100.0 * np.mean((e - t) ** 2) / den)


def bandpass(elevation_m, dx_m: float, wavelength_band_m=(1.0, 50.0), order: int = 4):
    """Zero-phase Butterworth band-pass of a profile in the spatial domain.

    Used to report R and error on the waveband a vehicle observes (DESIGN: observability).

    Parameters
    ----------
    elevation_m : array_like
        Profile [m], evenly spaced (last axis).
    dx_m : float
        Sample spacing [m].
    wavelength_band_m : (float, float), default (1.0, 50.0)
        Shortest and longest kept wavelength [m] (-3 dB per pass; -6 dB after filtfilt).
    order : int, default 4
        Butterworth order (applied forwards and backwards: effective 2x).

    Returns
    -------
    numpy.ndarray
        Band-passed profile [m].
    """
    z = np.asarray(elevation_m, dtype=float)
    lam_min, lam_max = map(float, wavelength_band_m)
    fs = 1.0 / dx_m
    if not (0 < lam_min < lam_max):
        raise ValueError(f"invalid wavelength band {wavelength_band_m!r}: need 0 < min < max [m]")
    if 1.0 / lam_min >= fs / 2:
        raise ValueError(f"shortest wavelength {lam_min:g} m is at or below the Nyquist "
                         f"wavelength {2 * dx_m:g} m")
    sos = butter_sos(order, (1.0 / lam_max, 1.0 / lam_min), "bandpass", fs=fs)
    return sosfiltfilt(sos, z, axis=-1)


# ----------------------------------------------------------------------------- profiles with gaps
def finite_runs(elevation_m, min_samples: int = 1) -> list[slice]:
    """The maximal runs of consecutive finite values of ``elevation_m`` (a profile NaN where
    it is masked), those of at least ``min_samples`` samples, as slices in order."""
    ok = np.isfinite(np.asarray(elevation_m, dtype=float))
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.view(np.int8), [0]])))
    return [slice(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2]) if b - a >= min_samples]


def iri_min_samples(dx_m: float) -> int:
    """Fewest samples of a profile :func:`iri` accepts (longer than the 11 m initialisation)."""
    return max(_samples_half_up(11.0, dx_m), max(1, _samples_half_up(0.25, dx_m))) + 2


def rectified_slope_of_runs(elevation_m, dx_m: float, speed_kmh: float = 80.0):
    """:func:`rectified_slope` of a profile with gaps (NaN at masked stations): each finite
    run of at least :func:`iri_min_samples` its own continuous Golden-Car run.

    Returns
    -------
    (steps, usable, runs)
        ``steps`` (N - base,) the rectified slope of each step, NaN where it is in no usable
        run (base = 250 mm in samples); ``usable`` (N,) bool, the stations of the usable runs;
        ``runs`` the usable runs' slices.
    """
    z = np.asarray(elevation_m, dtype=float)
    base = max(1, _samples_half_up(0.25, dx_m))
    runs = finite_runs(z, iri_min_samples(dx_m))
    steps = np.full(max(z.size - base, 0), np.nan)
    usable = np.zeros(z.size, dtype=bool)
    for r in runs:
        steps[r.start:r.stop - base] = rectified_slope(z[r], dx_m, speed_kmh)
        usable[r] = True
    return steps, usable, runs


def iri_of_runs(elevation_m, dx_m: float, segment_m: float | None = None,
                speed_kmh: float = 80.0) -> dict:
    """IRI of a profile with gaps (NaN at masked stations), ASTM E1926 on each finite run.

    Each run of consecutive finite values at least :func:`iri_min_samples` long (the 11 m
    initialisation; shorter runs are dropped) is its own continuous Golden Car run (its own
    11 m initialisation), as a profilometer's IRI restarts after a gap. The overall IRI is
    the mean of the runs' IRI weighted by their number of slope steps (their length less the
    250 mm base): the mean rectified slope over every usable step. Per segment (the stations
    of :func:`iri`'s segments, counted from the profile's first station): the mean of the
    segment's usable steps, NaN where any station of the segment is not in a usable run. A
    profile without gaps gives exactly :func:`iri`'s values.

    Returns
    -------
    dict
        ``iri_m_per_km`` (NaN: no usable run), ``runs`` (list of ``(start, stop)`` sample
        indices of the usable runs), ``used_samples``; with ``segment_m`` also
        ``segments_iri_m_per_km`` and ``segment_end_m`` as :func:`iri`'s.
    """
    z = np.asarray(elevation_m, dtype=float)
    if z.ndim != 1:
        raise ValueError("elevation_m must be 1-D")
    n = z.size
    steps, usable, runs = rectified_slope_of_runs(z, dx_m, speed_kmh)
    have = np.isfinite(steps)
    whole = 1000.0 * float(steps[have].mean()) if have.any() else float("nan")
    out = {"iri_m_per_km": whole, "runs": [(r.start, r.stop) for r in runs],
           "used_samples": int(usable.sum())}
    if segment_m is None:
        return out
    n_seg = _samples_half_up(segment_m, dx_m)
    if n_seg < 1:
        raise ValueError(f"segment_m = {segment_m!r} is shorter than one sample")
    count = -(-steps.size // n_seg) if steps.size else 0
    seg = np.full(count, np.nan)
    for k in range(count):
        lo, hi = k * n_seg, min((k + 1) * n_seg, steps.size)
        s_ok = have[lo:hi]
        if usable[lo:min(hi, n)].all() and s_ok.any():
            seg[k] = 1000.0 * float(steps[lo:hi][s_ok].mean())
    ends = np.minimum((np.arange(count) + 1) * n_seg, n) * dx_m
    out.update(segments_iri_m_per_km=seg, segment_end_m=ends)
    return out


def welch_psd_runs(elevation_m, dx_m: float, nperseg: int = 256, window: str = "hamming"):
    """:func:`welch_psd` of a profile with gaps (NaN at masked stations): the periodograms
    of every finite run at least ``nperseg`` long, averaged over all their segments (each
    run weighted by its number of Welch segments). Without gaps: :func:`welch_psd` itself
    (its segment capped at the profile length).

    Raises
    ------
    ValueError
        No finite run of ``nperseg`` samples.
    """
    z = np.asarray(elevation_m, dtype=float)
    if np.isfinite(z).all():
        return welch_psd(z, dx_m, nperseg, window)
    nper = int(nperseg)
    step = nper - nper // 2
    total, weight, n_out = None, 0, None
    for r in finite_runs(z, nper):
        n_cpm, p = welch_psd(z[r], dx_m, nper, window)
        w = max(1, (r.stop - r.start - nper // 2) // step)
        total = p * w if total is None else total + p * w
        weight += w
        n_out = n_cpm
    if total is None:
        raise ValueError(f"no finite run of {nper} samples ({nper * dx_m:g} m) for the PSD: "
                         "the profile is masked too often")
    return n_out, total / weight
