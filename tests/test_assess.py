"""Tests of roadpipe.physics.assess: IRI against the ERPUG reference set, PSD, class, metrics."""

import os
from pathlib import Path

import numpy as np
import pytest

from roadpipe.physics import assess, road

# The ERPUG / EN 13036-5 IRI validation set, vendored (1.2 MB) so the test runs on any clone;
# ROADPIPE_ERPUG_DIR points elsewhere if needed.
ERPUG_DIR = Path(os.environ.get("ROADPIPE_ERPUG_DIR", Path(__file__).resolve().parent / "data" / "erpug"))
ERPUG_PROFILES = ["low", "medium", "high"]
# README: an ASTM E1926 implementation "is expected to reproduce the 0.05 m columns to
# within 0.01 m/km per segment"; the reference is printed to 1e-6 m/km.
ERPUG_TOL = 0.01


def _erpug():
    ref_file = ERPUG_DIR / "reference_iri_20m.txt"
    if not ref_file.exists():
        pytest.skip(f"ERPUG reference set not found in {ERPUG_DIR} (set ROADPIPE_ERPUG_DIR)")
    # 3 header lines; columns: end distance, then (low, medium, high) at dx = 0.125, 0.1, 0.05
    return np.loadtxt(ref_file, skiprows=3)


@pytest.mark.parametrize("j,name", list(enumerate(ERPUG_PROFILES)))
def test_iri_reproduces_erpug_20m_segments(j, name):
    ref = _erpug()
    data = np.loadtxt(ERPUG_DIR / f"{name}_dx_50mm.txt")
    dx = 0.05
    assert np.allclose(np.diff(data[:, 0]), dx)
    out = assess.iri(data[:, 1] / 1000.0, dx, segment_m=20.0)  # [mm] -> [m]
    seg = np.asarray(out["segments_iri_m_per_km"])
    np.testing.assert_allclose(out["segment_end_m"], ref[:, 0])
    dev = np.abs(seg - ref[:, 7 + j])
    assert dev.max() < ERPUG_TOL, (
        f"ERPUG {name}: max |IRI - ref| = {dev.max():.5f} m/km at segment ending "
        f"{ref[np.argmax(dev), 0]:g} m")
    # whole-profile IRI is the sample-weighted mean of the segments (continuous run)
    n = np.bincount(np.arange(data.shape[0] - 5) // 400)
    assert out["iri_m_per_km"] == pytest.approx(np.sum(seg * n) / n.sum(), rel=1e-12)
    assert assess.iri(data[:, 1] / 1000.0, dx) == pytest.approx(out["iri_m_per_km"])


@pytest.mark.parametrize("j,name", list(enumerate(ERPUG_PROFILES)))
def test_iri_erpug_at_dx_100mm_needs_base_rounded_half_up(j, name):
    # every other sample of the 0.05 m profile (x = 0.1, 0.2, ...) against the reference
    # column at dx = 0.1 m: 0.25 / 0.1 = 2.5 samples, which E1926 rounds up to 3 (a base
    # of 2 samples misses the reference by up to 0.09 m/km)
    ref = _erpug()
    z = np.loadtxt(ERPUG_DIR / f"{name}_dx_50mm.txt")[1::2, 1] / 1000.0
    seg = np.asarray(assess.iri(z, 0.1, segment_m=20.0)["segments_iri_m_per_km"])
    assert seg.size == ref.shape[0]
    dev = np.abs(seg - ref[:, 4 + j])
    assert dev.max() < ERPUG_TOL, f"ERPUG {name} at dx = 0.1 m: max |IRI - ref| = {dev.max():.5f}"


def test_iri_base_length_is_deterministic_under_float_noise():
    # 0.25 / dx lands either side of 2.5 for dx = 0.1 read with float noise; the count
    # must not flip between 2 and 3 samples (8.53 vs 8.66 m/km in issue 10)
    for dx in (0.1, 0.1 * (1 + 1e-12), 0.1 * (1 - 1e-12), float("0.1000000000001")):
        assert assess._samples_half_up(0.25, dx) == 3, dx
        assert assess._samples_half_up(11.0, dx) == 110, dx
    assert assess._samples_half_up(0.25, 0.05) == 5
    assert assess._samples_half_up(0.25, 0.125) == 2
    assert assess._samples_half_up(0.25, 0.25) == 1
    assert assess._samples_half_up(0.25, 0.2) == 1  # 1.25 -> 1
    assert assess._samples_half_up(0.25, 0.15) == 2  # 1.67 -> 2
    assert assess._samples_half_up(0.25, 0.1001) == 2  # 2.4975: a real 2.5 miss rounds down
    _, z = road.synthesize_profile(600.0, 0.1, road.gd_n0("D"), 3)
    values = [assess.iri(z, dx) for dx in (0.1, 0.1 * (1 + 1e-12), 0.1 * (1 - 1e-12))]
    assert values[1] == pytest.approx(values[0], rel=1e-9)
    assert values[2] == pytest.approx(values[0], rel=1e-9)


def test_iri_flat_and_sloped_are_zero():
    x = np.arange(0, 200, 0.25)
    assert assess.iri(np.zeros_like(x), 0.25) == pytest.approx(0.0, abs=1e-12)
    # a constant grade of 3 %: the 11 m initialisation puts the car in steady state
    assert assess.iri(0.03 * x + 1.0, 0.25) == pytest.approx(0.0, abs=1e-9)
    xf = np.arange(0, 200, 0.05)
    assert assess.iri(-0.02 * xf, 0.05) == pytest.approx(0.0, abs=1e-9)


def test_iri_linear_in_amplitude():
    _, z = road.synthesize_profile(512, 0.25, road.gd_n0("C"), 5)
    base = assess.iri(z, 0.25)
    assert base > 0
    assert assess.iri(3.0 * z, 0.25) == pytest.approx(3.0 * base, rel=1e-10)


def test_iri_sinusoid_matches_frequency_response():
    # steady-state IRI of A sin(2 pi x / L) = |H(f)| * mean|slope| with H the Golden Car's
    # slope-to-relative-slope response at f = v / L; check at L = 10 m, dx = 0.25 m (no
    # smoothing): mean|d/dx A sin| = (2/pi) * A * 2 pi / L.
    A, L, dx = 0.005, 10.0, 0.25
    x = np.arange(0, 2000, dx)
    got = assess.iri(A * np.sin(2 * np.pi * x / L), dx)
    c, k1, k2, mu = (assess.GOLDEN_CAR[k] for k in ("c", "k1", "k2", "mu"))
    w = 2 * np.pi * (80 / 3.6) / L
    s = 1j * w
    # zs, zu response to road displacement y: (s^2 + c s + k2) zs = (c s + k2) zu,
    # (mu s^2 + c s + k1 + k2) zu = (c s + k2) zs + k1 y
    hs_over_hu = (c * s + k2) / (s**2 + c * s + k2)
    hu = k1 / (mu * s**2 + c * s + k1 + k2 - (c * s + k2) * hs_over_hu)
    gain = abs(hu * (hs_over_hu - 1.0))
    expected = 1000 * gain * (2 / np.pi) * A * 2 * np.pi / L
    # the profile's discrete slope (first difference over dx) differs from the analytic
    # slope by sinc(pi dx / L) = 0.9974 at L = 10 m; start-up transient decays in < 100 m
    assert got == pytest.approx(expected * np.sinc(dx / L), rel=2e-3)


def test_iri_is_fast_enough_shape():
    out = assess.iri(np.zeros(20000), 0.05, segment_m=20.0)
    assert len(out["segments_iri_m_per_km"]) == 50 == len(out["segment_end_m"])


def test_iri_bad_inputs():
    with pytest.raises(ValueError):
        assess.iri(np.zeros(10), 0.25)  # shorter than 11 m
    with pytest.raises(ValueError):
        assess.iri(np.zeros(100), 0.0)
    with pytest.raises(ValueError):
        assess.iri(np.zeros(100), 0.25, segment_m=0.01)


def test_welch_psd_of_white_noise_level():
    # white noise of variance s^2 sampled at fs = 1/dx: one-sided density 2 s^2 dx [m^3]
    rng = np.random.default_rng(1)
    dx, s = 0.25, 0.003
    z = rng.normal(0.0, s, 2**16)
    n, g = assess.welch_psd(z, dx)
    assert n[0] > 0 and n[-1] == pytest.approx(0.5 / dx)
    # 511 segments, ~14000 dof per line; averaged over 127 lines: sd << 1 %; allow 2 %
    assert np.mean(g[:-1]) == pytest.approx(2 * s**2 * dx, rel=0.02)


def test_fit_and_iso_class_of():
    n = np.geomspace(0.01, 2.0, 200)
    gd = road.gd_n0("D")
    assert assess.fit_gd_n0(n, road.displacement_psd(n, gd)) == pytest.approx(gd, rel=1e-12)
    for c in road.ISO_CLASSES:
        lo, mean, hi = road.class_bounds_table()[c]
        assert assess.iso_class_of(mean) == c
        assert assess.iso_class_of(lo) == c  # [lower, upper)
        assert assess.iso_class_of(hi * (1 - 1e-9)) == c
    assert assess.iso_class_of(1e-9) == "A"
    assert assess.iso_class_of(10.0) == "H"
    with pytest.raises(ValueError):
        assess.iso_class_of(-1.0)


def test_error_percent_and_pearson_r():
    t = np.sin(np.linspace(0, 20, 1000))
    assert assess.error_percent(t, t) == 0.0
    assert assess.error_percent(np.zeros_like(t), t) == pytest.approx(100.0)
    assert assess.error_percent(1.1 * t, t) == pytest.approx(1.0)
    assert assess.pearson_r(t, t) == pytest.approx(1.0)
    assert assess.pearson_r(-2 * t + 3, t) == pytest.approx(-1.0)
    assert assess.pearson_r(2 * t + 3, t) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        assess.error_percent(t[:-1], t)


def test_bandpass_keeps_observable_band():
    dx = 0.25
    x = np.arange(0, 2048, dx)
    long_wave = np.sin(2 * np.pi * x / 200.0)
    short_wave = np.sin(2 * np.pi * x / 10.0)
    mid = slice(len(x) // 4, 3 * len(x) // 4)  # away from filtfilt edge transients
    # 200 m vs the 50 m edge, order 4 forwards and backwards: |H|^2 = 1/(1 + 4^8) ~ 1.5e-5
    assert np.abs(assess.bandpass(long_wave, dx)[mid]).max() < 1e-3
    # 10 m is well inside 1..50 m: |H|^2 = 1/(1 + (10/50)^8) ~ 1 - 2.6e-6
    np.testing.assert_allclose(assess.bandpass(short_wave, dx)[mid], short_wave[mid], atol=1e-3)
    with pytest.raises(ValueError):
        assess.bandpass(short_wave, dx, wavelength_band_m=(0.4, 50.0))  # below Nyquist 0.5 m


def test_classify_profiles_is_classify_profile_row_by_row():
    """One Welch call over equal-length segments gives each segment's own class and Gd(n0);
    rows of different roughness stay apart (a class A and a class D segment)."""
    rng = np.random.default_rng(3)
    white = rng.normal(size=(4, 401))
    rows = np.vstack([1e-4 * white[:2], 3e-2 * white[2:]])
    many = assess.classify_profiles(rows, 0.25, nperseg=256)
    one = [assess.classify_profile(r, 0.25, nperseg=256) for r in rows]
    assert [m["iso_class"] for m in many] == [o["iso_class"] for o in one]
    np.testing.assert_allclose([m["gd_n0_m3"] for m in many], [o["gd_n0_m3"] for o in one],
                               rtol=1e-12)
    assert many[0]["iso_class"] != many[3]["iso_class"]
    with pytest.raises(ValueError, match="2-D"):
        assess.classify_profiles(rows[0], 0.25)


@pytest.mark.parametrize("shape", [(3852,), (3853,), (256,), (300,), (100,), (9, 400), (4, 1000)])
def test_framed_welch_equals_scipy_welch(shape):
    """assess._welch (the segments framed, one scipy call) is scipy.signal.welch's estimate."""
    import scipy.signal

    z = np.cumsum(np.random.default_rng(shape[-1]).normal(size=shape), axis=-1)
    f1, p1 = scipy.signal.welch(z, fs=4.0, window="hamming", nperseg=min(256, shape[-1]), axis=-1)
    f2, p2 = assess._welch(z, 4.0, 256, "hamming")
    assert np.array_equal(f1, f2) and p1.shape == p2.shape
    np.testing.assert_allclose(p2, p1, rtol=1e-13, atol=0)
