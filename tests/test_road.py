"""Tests of roadpipe.physics.road: ISO 8608 classes, Eq. 7 PSDs, Eq. 8 synthesis, Eq. 12 defects."""

import numpy as np
import pytest

from roadpipe.physics import assess, road

DX = 0.25  # [m] the paper's 4 samples/m
LENGTH = 512.0  # [m] the paper's road length

# Octave bands [cycles/m] over which Welch estimates are compared with Eq. 7.
# Starting at 1/8 cycles/m (8 Welch lines of 1/64 cycles/m): below that the Hamming window's
# smoothing of a steep n^-2 spectrum biases the estimate upward by a few % (about +4 % over
# 1/16..1/8 cycles/m, 4 lines), which is a property of the estimator, not of the synthesis.
OCTAVES = [(0.125, 0.25), (0.25, 0.5), (0.5, 1.0), (1.0, 1.9)]
N_SEEDS = 20
# Welch with 256-point Hamming segments and 50 % overlap on 2048 samples: K = 15 segments,
# about nu = 2K / (1 + 2 * 0.235^2) ~ 27 chi-square degrees of freedom per line for a
# Gaussian process. The sd of the mean log-ratio over N_SEEDS seeds and L lines is then
# sqrt(2 / (nu * N_SEEDS * L)); we allow 4 sd for the smallest octave (L = 8): 0.086. A
# random-phase profile with exact amplitudes scatters less than a Gaussian one (measured
# worst octave deviation ~1 %), so this bound is conservative, yet it fails for the classic
# missing-sqrt(2) bug (-50 %) or a wrong slope (e.g. w = 2.5 shifts octaves by +-19 % and more).
NU_PER_LINE = 27.0
PSD_LOG_TOL = 4.0 * np.sqrt(2.0 / (NU_PER_LINE * N_SEEDS * 8))


def _octave_log_ratios(gd, seeds, n0_cpm=road.ISO_N0_CPM, waviness_high=None):
    psds = []
    for seed in seeds:
        _, z = road.synthesize_profile(LENGTH, DX, gd, seed, n0_cpm=n0_cpm,
                                       waviness_high=waviness_high)
        n, p = assess.welch_psd(z, DX)
        psds.append(p)
    p = np.mean(psds, axis=0)
    target = road.displacement_psd(n, gd, n0_cpm, 2.0, waviness_high)
    return np.array([np.mean(np.log(p / target)[(n >= a) & (n < b)]) for a, b in OCTAVES])


@pytest.mark.parametrize("iso_class,n0,w2,seed0", [
    ("A", road.ISO_N0_CPM, None, 0),
    ("C", road.ISO_N0_CPM, None, 100),
    ("E", road.ISO_N0_CPM, None, 200),
    ("D", road.PAPER_N0_CPM, 1.5, 300),  # the paper's two-slope Eq. 7
])
def test_welch_psd_of_synthesis_matches_eq7(iso_class, n0, w2, seed0):
    dev = _octave_log_ratios(road.gd_n0(iso_class), range(seed0, seed0 + N_SEEDS), n0, w2)
    assert np.all(np.abs(dev) < PSD_LOG_TOL), (
        f"class {iso_class}: octave log-ratio deviations {np.round(dev, 4)} "
        f"exceed {PSD_LOG_TOL:.3f} (max {np.abs(dev).max():.4f})")


def test_wrong_slope_would_fail_psd_check():
    # the PSD check can fail: a w = 2.5 profile judged against w = 2
    psds = []
    for seed in range(N_SEEDS):
        _, z = road.synthesize_profile(LENGTH, DX, road.gd_n0("C"), seed, waviness=2.5)
        n, p = assess.welch_psd(z, DX)
        psds.append(p)
    target = road.displacement_psd(n, road.gd_n0("C"))
    logr = np.log(np.mean(psds, axis=0) / target)
    dev = [np.mean(logr[(n >= a) & (n < b)]) for a, b in OCTAVES]
    assert np.max(np.abs(dev)) > PSD_LOG_TOL


def _band_variance(band_cpm, gd_n0_m3, n0_cpm, waviness, waviness_high):
    """Analytic integral of Gd(n) over a band: the variance of the band's profile [m^2]."""
    lo, hi = map(float, band_cpm)
    w2 = waviness if waviness_high is None else waviness_high

    def _int(a, b, w):  # integral of Gd(n0) (n/n0)^-w over [a, b]
        if b <= a:
            return 0.0
        if np.isclose(w, 1.0):
            return gd_n0_m3 * n0_cpm * np.log(b / a)
        return gd_n0_m3 * n0_cpm / (1.0 - w) * ((b / n0_cpm) ** (1 - w) - (a / n0_cpm) ** (1 - w))

    return float(_int(lo, min(hi, n0_cpm), waviness) + _int(max(lo, n0_cpm), hi, w2))


def test_variance_equals_band_integral():
    gd = road.gd_n0("C")
    n_samples = int(LENGTH / DX)
    dn = 1.0 / LENGTH
    # band edges midway between spectral lines k = 6 .. 1000: the lines then tile the band
    band = (5.5 * dn, 1000.5 * dn)
    for w2, n0 in [(None, road.ISO_N0_CPM), (1.5, road.PAPER_N0_CPM)]:
        _, z = road.synthesize_profile(LENGTH, DX, gd, 7, band_cpm=band, n0_cpm=n0,
                                       waviness_high=w2)
        n_k = np.arange(6, 1001) * dn
        riemann = np.sum(road.displacement_psd(n_k, gd, n0, 2.0, w2) * dn)
        # Parseval: exact for the FFT synthesis with sqrt(2 Gd dn) amplitudes
        assert np.var(z) == pytest.approx(riemann, rel=1e-10)
        # midpoint rule vs the analytic integral: error ~ (dn/n)^2/8 < 0.5 % at n = 6 dn
        assert np.var(z) == pytest.approx(_band_variance(band, gd, n0, 2.0, w2), rel=5e-3)
    assert n_samples == z.size


def test_profile_mean_zero_and_distance_grid():
    x, z = road.synthesize_profile(LENGTH, DX, road.gd_n0("B"), 3)
    assert z.size == 2048 and x.size == 2048
    assert x[0] == 0.0 and np.allclose(np.diff(x), DX)
    assert abs(z.mean()) < 1e-12 * np.abs(z).max() * z.size


def test_seed_reproducibility():
    gd = road.gd_n0("C")
    _, a = road.synthesize_profile(LENGTH, DX, gd, 42)
    _, b = road.synthesize_profile(LENGTH, DX, gd, 42)
    _, c = road.synthesize_profile(LENGTH, DX, gd, 43)
    _, d = road.synthesize_profile(LENGTH, DX, gd, np.random.default_rng(42))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, d)
    assert not np.allclose(a, c)


def test_class_bounds_consistent():
    table = road.class_bounds_table()
    assert list(table) == list(road.ISO_CLASSES)
    lows, means, ups = np.array(list(table.values())).T
    assert np.all(lows < means) and np.all(means < ups)
    np.testing.assert_allclose(ups[:-1], lows[1:], rtol=1e-12)  # contiguous classes
    np.testing.assert_allclose(means, np.sqrt(lows * ups), rtol=1e-12)  # geometric mean
    assert road.gd_n0("A") == pytest.approx(16e-6)
    assert road.gd_n0("A", "upper") == pytest.approx(32e-6) == road.gd_n0("B", "lower")
    assert road.gd_n0("A", "lower") == pytest.approx(8e-6)
    assert road.gd_n0("H", "upper") == pytest.approx(2 * 16e-6 * 4**7)
    assert road.gd_n0("H") == pytest.approx(16384e-6 * 16)  # ISO 8608 table: H mean 262144e-6


@pytest.mark.parametrize("iso_class", list(road.ISO_CLASSES))
def test_classify_mean_class_profile(iso_class):
    gd = road.gd_n0(iso_class)
    for seed in range(5):
        _, z = road.synthesize_profile(LENGTH, DX, gd, 1000 + seed)
        out = assess.classify_profile(z, DX)
        assert out["iso_class"] == iso_class
        # the fit over 1..20 m wavelengths scatters by a few % (class limits are x/÷2)
        assert out["gd_n0_m3"] == pytest.approx(gd, rel=0.1)


def test_pothole_geometry():
    x = np.arange(0, 100, 0.01)
    z = road.pothole(x)  # 2 m wide at 50 m, -12 mm
    assert x[np.argmin(z)] == pytest.approx(51.0, abs=0.01)
    assert z.min() == pytest.approx(-0.012, abs=1e-6)
    assert np.all(z[(x < 50.0) | (x > 52.0)] == 0.0)
    nonzero = x[z != 0]
    assert nonzero[0] == pytest.approx(50.0, abs=0.011) and nonzero[-1] == pytest.approx(52.0, abs=0.011)
    assert np.all(z <= 0)
    # literal Eq. 12 sign: a bump
    assert road.pothole(x, amplitude_m=0.012).max() == pytest.approx(0.012, abs=1e-6)


def test_damage_scenarios_grow():
    x = np.arange(0, LENGTH, DX)
    names = ["dam1", "dam2", "dam3", "dam4"]
    scen = road.DAMAGE_SCENARIOS_DEFAULT
    assert list(scen) == names
    lengths = [sum(s["length_m"] for s in scen[k]) for k in names]
    rms = [np.sqrt(np.mean(road.damage(x, scen[k]) ** 2)) for k in names]
    assert np.all(np.diff(lengths) > 0), lengths
    assert np.all(np.diff(rms) > 0), rms
    assert lengths[-1] == pytest.approx(100.0)
    for k in names:
        z = road.damage(x, scen[k])
        assert np.count_nonzero(np.abs(z) > 1e-6) > 0  # visible at 4 samples/m
        for s in scen[k]:
            assert s["start_m"] + s["length_m"] <= LENGTH
            assert not (s["start_m"] < 52.0 and s["start_m"] + s["length_m"] > 50.0)  # pothole
            assert all(isinstance(v, float) for v in s.values())
    sec = scen["dam1"][0]
    z = road.damage(x, scen["dam1"])
    inside = (x >= sec["start_m"]) & (x <= sec["start_m"] + sec["length_m"])
    assert np.all(z[~inside] == 0.0)
    assert np.abs(z[inside]).max() == pytest.approx(sec["amplitude_m"], rel=1e-6)


def test_two_slope_psd_eq7():
    n = np.array([0.05, road.PAPER_N0_CPM, 1.0])
    g = road.displacement_psd(n, 1e-4, road.PAPER_N0_CPM, 2.0, 1.5)
    k0 = road.PAPER_N0_CPM
    np.testing.assert_allclose(g, [1e-4 * (0.05 / k0) ** -2, 1e-4, 1e-4 * (1 / k0) ** -1.5])


@pytest.mark.parametrize("call", [
    lambda: road.gd_n0("Z"),
    lambda: road.gd_n0("AB"),
    lambda: road.gd_n0("A", bound="middle"),
    lambda: road.synthesize_profile(-1.0, DX, 1e-4, 0),
    lambda: road.synthesize_profile(LENGTH, 0.0, 1e-4, 0),
    lambda: road.synthesize_profile(1.0, DX, 1e-4, 0),  # 4 samples
    lambda: road.synthesize_profile(LENGTH, DX, 1e-4, 0, band_cpm=(1.0, 0.5)),
    lambda: road.synthesize_profile(LENGTH, DX, 1e-4, 0, band_cpm=(0.0, 1.0)),
    lambda: road.synthesize_profile(LENGTH, DX, 1e-4, 0, band_cpm=(1e-4, 1.5e-3)),  # no line
    lambda: road.synthesize_profile(LENGTH, DX, -1e-4, 0),
    lambda: road.displacement_psd([0.0, 1.0], 1e-4),
    lambda: road.pothole([1.0], width_m=0.0),
    lambda: road.damage([1.0], [{"start_m": 0.0, "length_m": 1.0}]),
])
def test_bad_inputs_raise(call):
    with pytest.raises(ValueError):
        call()


def test_unknown_class_message():
    with pytest.raises(ValueError, match=r"unknown ISO 8608 class 'Z': expected one of A\.\.H"):
        road.gd_n0("Z")


# ---- amplitudes="random": complex-Gaussian line coefficients -----------------------------

# The random form is a Gaussian process: each spectral line of the 512 m profile (spacing
# 1/512 cycles/m) carries an Exp(1)-distributed power, 2 chi-square degrees of freedom. An
# octave [a, b) holds N_f = (b - a) 512 lines, so over N_SEEDS seeds the mean log-ratio has
# sd ~ sqrt(1 / (N_f N_SEEDS)) (0.028 for the lowest octave, 64 lines; measured over 50
# groups of 20 seeds: 0.027, 0.022, 0.013, 0.010 for the four octaves against 0.028, 0.020,
# 0.014, 0.010 predicted). The Welch-line formula above (nu = 27 per line, lines treated as
# independent) underestimates this scatter: adjacent Welch lines overlap. Tolerance: 4 sd plus
# 0.02 for the estimator's leakage bias in the lowest octave (measured +0.015 over 1000
# profiles, +0.009 for the deterministic form).
_N_FINE = np.array([(b - a) * LENGTH for a, b in OCTAVES])
RANDOM_PSD_LOG_TOL = 0.02 + 4.0 * np.sqrt(1.0 / (_N_FINE * N_SEEDS))


def _random_octave_log_ratios(gd, seeds, target_gd=None, n0_cpm=road.ISO_N0_CPM,
                              waviness_high=None):
    psds = []
    for seed in seeds:
        _, z = road.synthesize_profile(LENGTH, DX, gd, seed, n0_cpm=n0_cpm,
                                       waviness_high=waviness_high, amplitudes="random")
        n, p = assess.welch_psd(z, DX)
        psds.append(p)
    target = road.displacement_psd(n, gd if target_gd is None else target_gd, n0_cpm, 2.0,
                                   waviness_high)
    logr = np.log(np.mean(psds, axis=0) / target)
    return np.array([np.mean(logr[(n >= a) & (n < b)]) for a, b in OCTAVES])


@pytest.mark.parametrize("iso_class,n0,w2,seed0", [
    ("C", road.ISO_N0_CPM, None, 500),
    ("D", road.PAPER_N0_CPM, 1.5, 600),
])
def test_random_amplitudes_psd_matches_eq7_on_average(iso_class, n0, w2, seed0):
    gd = road.gd_n0(iso_class)
    dev = _random_octave_log_ratios(gd, range(seed0, seed0 + N_SEEDS), n0_cpm=n0,
                                    waviness_high=w2)
    assert np.all(np.abs(dev) < RANDOM_PSD_LOG_TOL), (np.round(dev, 4), RANDOM_PSD_LOG_TOL)


def test_random_amplitudes_psd_check_rejects_wrong_target():
    # the same check fails for a target 25 % off (log 0.22) or of the wrong slope
    gd = road.gd_n0("C")
    dev = _random_octave_log_ratios(gd, range(500, 500 + N_SEEDS), target_gd=1.25 * gd)
    assert np.all(np.abs(dev) > RANDOM_PSD_LOG_TOL), dev
    psds = []
    for seed in range(N_SEEDS):
        _, z = road.synthesize_profile(LENGTH, DX, gd, seed, waviness=2.5, amplitudes="random")
        n, p = assess.welch_psd(z, DX)
        psds.append(p)
    logr = np.log(np.mean(psds, axis=0) / road.displacement_psd(n, gd))
    dev = np.array([np.mean(logr[(n >= a) & (n < b)]) for a, b in OCTAVES])
    assert np.any(np.abs(dev) > RANDOM_PSD_LOG_TOL), dev


def _line_weights(gd, band=road.DEFAULT_BAND_CPM):
    """w_k = Gd(n_k) dn [m^2] of the lines synthesize_profile keeps for LENGTH, DX."""
    n_samples = int(round(LENGTH / DX))
    dn = 1.0 / LENGTH
    k = np.arange(1, (n_samples + 1) // 2)
    n_k = k * dn
    keep = (n_k >= band[0] * (1 - 1e-12)) & (n_k <= band[1] * (1 + 1e-12))
    return road.displacement_psd(n_k[keep], gd) * dn


def test_random_amplitudes_elevations_are_gaussian():
    """Samples at one station across seeds are independent, so their tests are calibrated
    (elevations along one profile are strongly correlated and would not be): for the random
    form z(x_0) ~ N(0, sum w_k) exactly. With only two lines in the band the deterministic
    form's z(x_0) = A1 cos(t1) + A2 cos(t2) is far from Gaussian (excess kurtosis about -0.8)
    and the same test rejects it: the test can fail."""
    from scipy import stats
    gd = road.gd_n0("C")
    n_seeds = 2000
    for band, expect_gauss_det in [(road.DEFAULT_BAND_CPM, None), ((10 / LENGTH, 11 / LENGTH),
                                                                    False)]:
        sigma = np.sqrt(np.sum(_line_weights(gd, band)))
        z = {form: np.array([road.synthesize_profile(LENGTH, DX, gd, s, band_cpm=band,
                                                     amplitudes=form)[1][0]
                             for s in range(n_seeds)]) / sigma
             for form in ("random", "deterministic")}
        # random form: standard normal (KS against N(0, 1), D'Agostino K^2, kurtosis)
        assert stats.kstest(z["random"], "norm").pvalue > 1e-3
        assert stats.normaltest(z["random"]).pvalue > 1e-3
        # kurtosis sd ~ sqrt(24 / n) = 0.11
        assert abs(stats.kurtosis(z["random"])) < 4 * np.sqrt(24 / n_seeds)
        if expect_gauss_det is False:
            assert stats.normaltest(z["deterministic"]).pvalue < 1e-6
            assert stats.kurtosis(z["deterministic"]) < -0.5


def test_random_amplitudes_variance_varies_like_chi_square():
    """var(z) = sum_k w_k E_k with E_k ~ Exp(1) (chi-square 2 / 2), exactly (Parseval, zero
    mean): mean sum w_k, relative sd s = sqrt(sum w_k^2) / sum w_k (0.246 here). Over M = 400
    seeds the mean has relative sd s / sqrt(M) = 0.012 and the sample sd a relative sd
    ~ 0.5 sqrt((2 + kappa) / M) = 0.046 (kappa = 6 sum w^4 / (sum w^2)^2 = 1.35, the excess
    kurtosis of the sum); both are checked to 4 sd. The deterministic form has the same
    variance, sum w_k, for every seed, and so fails the spread check."""
    gd = road.gd_n0("C")
    w = _line_weights(gd)
    mean, rel_sd = w.sum(), np.sqrt(np.sum(w ** 2)) / w.sum()
    kappa = 6 * np.sum(w ** 4) / np.sum(w ** 2) ** 2
    m = 400
    var = {form: np.array([np.var(road.synthesize_profile(LENGTH, DX, gd, s,
                                                          amplitudes=form)[1])
                           for s in range(m)]) for form in ("random", "deterministic")}

    def spread_ok(v):
        tol_sd = 4 * 0.5 * np.sqrt((2 + kappa) / m)
        return abs(np.std(v, ddof=1) / v.mean() / rel_sd - 1) < tol_sd

    v = var["random"]
    assert abs(v.mean() / mean - 1) < 4 * rel_sd / np.sqrt(m)
    assert spread_ok(v)
    assert v.min() < 0.8 * mean and v.max() > 1.2 * mean
    d = var["deterministic"]
    np.testing.assert_allclose(d, mean, rtol=1e-10)
    assert not spread_ok(d)


def test_amplitudes_option_default_and_seed():
    gd = road.gd_n0("C")
    _, a = road.synthesize_profile(LENGTH, DX, gd, 42)
    _, b = road.synthesize_profile(LENGTH, DX, gd, 42, amplitudes="deterministic")
    np.testing.assert_array_equal(a, b)
    _, r1 = road.synthesize_profile(LENGTH, DX, gd, 42, amplitudes="random")
    _, r2 = road.synthesize_profile(LENGTH, DX, gd, np.random.default_rng(42),
                                    amplitudes="random")
    np.testing.assert_array_equal(r1, r2)
    assert not np.allclose(a, r1)
    with pytest.raises(ValueError, match=r"amplitudes.*'deterministic', 'random'"):
        road.synthesize_profile(LENGTH, DX, gd, 42, amplitudes="gaussian")
