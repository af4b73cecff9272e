"""ISO 8608 road profiles: displacement PSDs, random-phase synthesis, defects, damage.

Ngwangwa et al. (2010), Section 3.2 (Eq. 7, 8) and Section 5.2-5.3 (Eq. 12, 13);
ISO 8608:1995 (road classes A..H).

Conventions
-----------
- spatial frequency ``n`` in cycles/m ("cpm"), PSDs ``Gd(n)`` in m^3 (m^2 per cycle/m),
  one-sided;
- defaults are the standard's form Gd(n) = Gd(n0) (n/n0)^-w with n0 = 0.1 cycles/m, w = 2;
  the paper's two-slope Eq. 7 (w1 = 2.0 for n <= n0, w2 = 1.5 above, datum
  n0 = 1/(2 pi) cycles/m) is available through ``n0_cpm`` and ``waviness_high``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "ISO_CLASSES",
    "ISO_N0_CPM",
    "PAPER_N0_CPM",
    "DEFAULT_BAND_CPM",
    "DAMAGE_SCENARIOS_DEFAULT",
    "gd_n0",
    "class_bounds_table",
    "displacement_psd",
    "synthesize_profile",
    "pothole",
    "damage",
]

#: ISO 8608 road classes, smoothest first.
ISO_CLASSES = "ABCDEFGH"
#: ISO 8608 reference spatial frequency n0 [cycles/m].
ISO_N0_CPM = 0.1
#: The paper's datum k0 = 1/(2 pi) [cycles/m] (Eq. 7).
PAPER_N0_CPM = 1.0 / (2.0 * np.pi)
#: Default synthesis band [cycles/m]: 100 m .. 0.5 m wavelengths (see synthesize_profile).
DEFAULT_BAND_CPM = (0.01, 2.0)

_AMPLITUDE_FORMS = ("deterministic", "random")
_GD_A_MEAN = 16e-6  # [m^3] geometric mean of class A at n0 = 0.1 cycles/m
_BOUND_FACTOR = {"lower": 0.5, "mean": 1.0, "upper": 2.0}


def _class_index(iso_class: str) -> int:
    if not isinstance(iso_class, str) or len(iso_class) != 1 or iso_class.upper() not in ISO_CLASSES:
        raise ValueError(
            f"unknown ISO 8608 class {iso_class!r}: expected one of "
            f"{ISO_CLASSES[0]}..{ISO_CLASSES[-1]}"
        )
    return ISO_CLASSES.index(iso_class.upper())


def gd_n0(iso_class: str, bound: str = "mean") -> float:
    """Displacement PSD of an ISO 8608 class at n0 = 0.1 cycles/m.

    Parameters
    ----------
    iso_class : str
        Class letter ``"A"`` .. ``"H"`` (case-insensitive).
    bound : {"mean", "lower", "upper"}
        ``"mean"`` is the class's geometric mean 16e-6 * 4**i [m^3] (i = 0 for A);
        ``"lower"``/``"upper"`` are the class limits, a factor 2 either side, so the
        classes are contiguous (upper of A = lower of B = 32e-6 m^3).

    Returns
    -------
    float
        Gd(n0) [m^3].

    Notes
    -----
    ISO 8608 leaves the lower limit of A and the upper limit of H open. roadpipe closes
    them with the same factor 2 (A lower = 8e-6 m^3, H upper = 2 * 16e-6 * 4**7 m^3),
    so that every class has a finite band for plotting; :func:`roadpipe.physics.assess.iso_class_of`
    still maps values beyond them to A or H.
    """
    i = _class_index(iso_class)
    if bound not in _BOUND_FACTOR:
        raise ValueError(f"unknown bound {bound!r}: expected 'mean', 'lower' or 'upper'")
    return float(_GD_A_MEAN * 4.0**i * _BOUND_FACTOR[bound])


def class_bounds_table() -> dict[str, tuple[float, float, float]]:
    """Gd(n0) limits of every ISO 8608 class, for plotting class bands.

    Returns
    -------
    dict
        ``{letter: (lower, mean, upper)}`` in [m^3] at n0 = 0.1 cycles/m, A..H in order
        (see :func:`gd_n0` for the choice of the open outer limits).
    """
    return {c: tuple(gd_n0(c, b) for b in ("lower", "mean", "upper")) for c in ISO_CLASSES}


def displacement_psd(n_cpm, gd_n0_m3: float, n0_cpm: float = ISO_N0_CPM,
                     waviness: float = 2.0, waviness_high: float | None = None) -> np.ndarray:
    """Displacement PSD of a road, ISO 8608 / paper Eq. 7.

    Gd(n) = Gd(n0) (n/n0)^-w1 for n <= n0 and Gd(n0) (n/n0)^-w2 for n > n0, with
    w1 = ``waviness`` and w2 = ``waviness_high`` (= w1 when None: the standard's single slope).

    Parameters
    ----------
    n_cpm : array_like
        Spatial frequency n [cycles/m], > 0.
    gd_n0_m3 : float
        Gd(n0) [m^3].
    n0_cpm : float, default 0.1
        Datum n0 [cycles/m]. The standard's 0.1; the paper writes 1/(2 pi)
        (:data:`PAPER_N0_CPM`).
    waviness : float, default 2.0
        Slope w (w1 in Eq. 7) [-].
    waviness_high : float, optional
        Slope above n0 (n2 = 1.5 in the paper's Eq. 7) [-].

    Returns
    -------
    numpy.ndarray
        Gd(n) [m^3], same shape as ``n_cpm``.
    """
    n = np.asarray(n_cpm, dtype=float)
    if np.any(n <= 0):
        raise ValueError("spatial frequencies must be > 0 cycles/m")
    w2 = waviness if waviness_high is None else waviness_high
    w = np.where(n <= n0_cpm, waviness, w2)
    return gd_n0_m3 * (n / n0_cpm) ** (-w)


def _rng(rng_or_seed) -> np.random.Generator:
    if isinstance(rng_or_seed, np.random.Generator):
        return rng_or_seed
    if isinstance(rng_or_seed, (int, np.integer)) and not isinstance(rng_or_seed, bool):
        return np.random.default_rng(int(rng_or_seed))
    raise ValueError("rng_or_seed must be an int seed or a numpy.random.Generator")


def synthesize_profile(length_m: float, dx_m: float, gd_n0_m3: float, rng_or_seed,
                       band_cpm=DEFAULT_BAND_CPM, n0_cpm: float = ISO_N0_CPM,
                       waviness: float = 2.0, waviness_high: float | None = None,
                       amplitudes: str = "deterministic"):
    """Random road profile with an ISO 8608 PSD: random-phase sum of cosines (Eq. 8).

    z(x_r) = sum_k A_k cos(2 pi n_k x_r + theta_k),  n_k = k / (N dx), dn = 1 / (N dx),
    theta_k ~ U[0, 2 pi), evaluated for all N samples at once by an inverse real FFT
    (O(N log N)). With ``amplitudes="deterministic"`` A_k = sqrt(2 Gd(n_k) dn), Cebon's form
    quoted as Eq. 8; with ``"random"`` A_k = sqrt(2 Gd(n_k) dn) R_k, R_k Rayleigh with
    E[R_k^2] = 1 (complex-Gaussian line coefficients).

    Parameters
    ----------
    length_m : float
        Road length [m]; N = round(length_m / dx_m) samples.
    dx_m : float
        Sample spacing [m] (the paper: 0.25 m, 4 samples/m).
    gd_n0_m3 : float
        Gd(n0) [m^3], e.g. ``gd_n0("C")``.
    rng_or_seed : int or numpy.random.Generator
        Source of the phases.
    band_cpm : (float, float), default (0.01, 2.0)
        Spectral lines n_min <= n_k <= n_max [cycles/m] are kept, all others are zero.
        The upper edge is clipped to just below the Nyquist frequency 1/(2 dx) (the Nyquist
        line itself, whose power would depend on its phase, is never used). The default is
        roadpipe's choice: the paper's wave-number ratio 0.01..10 about n0 = 0.1 gives
        0.001..1 cycles/m, below the 1/512 cycles/m resolution of a 512 m road at the low
        end; 0.01 cycles/m (100 m) is close to the ISO 8608 lower limit 0.011 cycles/m and
        gives >= 5 cycles of the longest wave in 512 m, and 2 cycles/m (0.5 m) is the
        Nyquist frequency at 4 samples/m.
    n0_cpm, waviness, waviness_high
        PSD shape, see :func:`displacement_psd` (Eq. 7).
    amplitudes : {"deterministic", "random"}, default "deterministic"
        ``"deterministic"``: every line has exactly the target power (the default; the same
        seed gives the same profile as before this option existed). The profile's variance
        is the same for every seed and its elevations are only approximately Gaussian (a
        sum of cosines). ``"random"``: each line's coefficient is complex Gaussian, so the
        elevations are exactly a stationary Gaussian process with the target PSD on average
        (the phases are the same draws as the deterministic form's, the Rayleigh factors
        are drawn after them). The periodogram then scatters like chi-square with 2 degrees
        of freedom per line, and the profile variance sum_k Gd(n_k) dn E_k (E_k ~ Exp(1))
        varies from seed to seed, with relative sd sqrt(sum w_k^2) / sum w_k,
        w_k = Gd(n_k) dn (0.246 for the default band on 512 m).

    Returns
    -------
    distance_m : numpy.ndarray
        x_r = r dx [m], r = 0..N-1.
    elevation_m : numpy.ndarray
        z(x_r) [m]; zero mean (no k = 0 line). For ``"deterministic"`` its variance equals
        sum_k Gd(n_k) dn exactly (Parseval), i.e. the integral of Gd over the band to the
        accuracy of the midpoint rule on the 1/(N dx) grid; for ``"random"`` that is its
        expected variance.
    """
    if amplitudes not in _AMPLITUDE_FORMS:
        raise ValueError(f"unknown amplitudes {amplitudes!r}: expected one of "
                         f"{', '.join(repr(a) for a in _AMPLITUDE_FORMS)}")
    if not (np.isfinite(length_m) and np.isfinite(dx_m)) or length_m <= 0 or dx_m <= 0:
        raise ValueError(f"length_m and dx_m must be positive, got {length_m!r}, {dx_m!r}")
    n_samples = int(round(length_m / dx_m))
    if n_samples < 8:
        raise ValueError(f"length_m / dx_m = {n_samples} samples: need at least 8")
    if not gd_n0_m3 > 0:
        raise ValueError(f"gd_n0_m3 must be > 0, got {gd_n0_m3!r}")
    n_min, n_max = map(float, band_cpm)
    if not (0 < n_min < n_max):
        raise ValueError(f"invalid band {band_cpm!r}: need 0 < n_min < n_max [cycles/m]")
    rng = _rng(rng_or_seed)

    dn = 1.0 / (n_samples * dx_m)
    k = np.arange(n_samples // 2 + 1)
    n_k = k * dn
    keep = (k >= 1) & (2 * k < n_samples) & (n_k >= n_min * (1 - 1e-12)) & (n_k <= n_max * (1 + 1e-12))
    if not keep.any():
        raise ValueError(
            f"band {band_cpm!r} cycles/m holds no spectral line of a {n_samples * dx_m:g} m "
            f"profile (resolution {dn:g}, Nyquist {0.5 / dx_m:g} cycles/m)"
        )
    amp = np.zeros(k.size)
    amp[keep] = np.sqrt(2.0 * displacement_psd(n_k[keep], gd_n0_m3, n0_cpm, waviness,
                                               waviness_high) * dn)
    # draw phases for every line so a band change does not reshuffle the others
    theta = rng.uniform(0.0, 2.0 * np.pi, size=k.size)
    if amplitudes == "random":
        # Rayleigh modulus with E[R^2] = 2 sigma^2 = 1: complex-Gaussian coefficients
        amp = amp * rng.rayleigh(scale=np.sqrt(0.5), size=k.size)
    # numpy irfft: x_r = (1/N) sum X_k e^{2 pi i k r / N}; a cosine of amplitude A needs X_k = N A / 2
    spectrum = 0.5 * n_samples * amp * np.exp(1j * theta)
    elevation = np.fft.irfft(spectrum, n=n_samples)
    distance = np.arange(n_samples) * dx_m
    return distance, elevation


def pothole(distance_m, start_m: float = 50.0, width_m: float = 2.0,
            amplitude_m: float = -0.012) -> np.ndarray:
    """Half-sine pothole, paper Eq. 12.

    z_def(x) = a sin(2 pi (x - x1) / lambda) for x1 <= x <= x2 = x1 + width, 0 otherwise,
    with lambda = 2 width (one half sine over the width).

    Parameters
    ----------
    distance_m : array_like
        Distance along the road x [m].
    start_m : float, default 50.0
        x1 [m] (the paper: 50 m).
    width_m : float, default 2.0
        x2 - x1 [m] (the paper: 2 m).
    amplitude_m : float, default -0.012
        a [m]. The paper writes +0.012 m in Eq. 12; a pothole is a depression, so roadpipe's
        default is negative. ``amplitude_m=0.012`` reproduces Eq. 12 literally (a bump).

    Returns
    -------
    numpy.ndarray
        z_def [m], added to the random profile as in Eq. 13.
    """
    if not width_m > 0:
        raise ValueError(f"width_m must be > 0, got {width_m!r}")
    x = np.asarray(distance_m, dtype=float)
    inside = (x >= start_m) & (x <= start_m + width_m)
    return np.where(inside, amplitude_m * np.sin(np.pi * (x - start_m) / width_m), 0.0)


#: roadpipe's damage scenarios #1..#4 (paper Section 5.3 gives no numbers, only that they
#: are "distinguished by the lengths of deteriorated road sections and assumed wavelengths
#: of the defects"). Deteriorated length 10, 30, 62, 100 m; wavelengths 1..4 m; amplitudes
#: 2..6 mm. Every section holds a whole number of wavelengths; all lie in 80..440 m of a
#: 512 m road, clear of the 50-52 m pothole. Wavelengths >= 1 m: a 0.5 m wave is the
#: Nyquist wave at 4 samples/m and would sample to zeros.
DAMAGE_SCENARIOS_DEFAULT: dict[str, list[dict[str, float]]] = {
    "dam1": [
        {"start_m": 100.0, "length_m": 10.0, "wavelength_m": 1.0, "amplitude_m": 0.002},
    ],
    "dam2": [
        {"start_m": 100.0, "length_m": 20.0, "wavelength_m": 1.0, "amplitude_m": 0.003},
        {"start_m": 300.0, "length_m": 10.0, "wavelength_m": 2.0, "amplitude_m": 0.003},
    ],
    "dam3": [
        {"start_m": 100.0, "length_m": 30.0, "wavelength_m": 2.0, "amplitude_m": 0.004},
        {"start_m": 250.0, "length_m": 20.0, "wavelength_m": 1.0, "amplitude_m": 0.003},
        {"start_m": 400.0, "length_m": 12.0, "wavelength_m": 3.0, "amplitude_m": 0.004},
    ],
    "dam4": [
        {"start_m": 80.0, "length_m": 40.0, "wavelength_m": 4.0, "amplitude_m": 0.006},
        {"start_m": 200.0, "length_m": 30.0, "wavelength_m": 2.0, "amplitude_m": 0.005},
        {"start_m": 320.0, "length_m": 18.0, "wavelength_m": 3.0, "amplitude_m": 0.005},
        {"start_m": 420.0, "length_m": 12.0, "wavelength_m": 1.0, "amplitude_m": 0.004},
    ],
}

_SECTION_KEYS = ("start_m", "length_m", "wavelength_m", "amplitude_m")


def damage(distance_m, sections) -> np.ndarray:
    """Sinusoidal deterioration over road sections (damage scenarios, paper Section 5.3).

    Each section adds a sin(2 pi (x - start) / wavelength) for start <= x <= start + length,
    untapered: it starts at zero and also ends at zero when the length is a whole number of
    wavelengths (true for :data:`DAMAGE_SCENARIOS_DEFAULT`; otherwise the profile steps at
    the section's end). Overlapping sections add.

    Parameters
    ----------
    distance_m : array_like
        Distance along the road x [m].
    sections : list of dict
        Each ``{"start_m", "length_m", "wavelength_m", "amplitude_m"}`` [m].

    Returns
    -------
    numpy.ndarray
        Elevation to add to the profile [m].
    """
    x = np.asarray(distance_m, dtype=float)
    z = np.zeros_like(x)
    for s in sections:
        missing = [key for key in _SECTION_KEYS if key not in s]
        if missing:
            raise ValueError(f"damage section {s!r} lacks {missing}")
        start, length, wl, amp = (float(s[key]) for key in _SECTION_KEYS)
        if length <= 0 or wl <= 0:
            raise ValueError(f"damage section {s!r}: length_m and wavelength_m must be > 0")
        inside = (x >= start) & (x <= start + length)
        z += np.where(inside, amp * np.sin(2.0 * np.pi * (x - start) / wl), 0.0)
    return z
