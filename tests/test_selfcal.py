"""Self-calibration by the Whittle likelihood (issue 12, first part)."""
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from roadpipe.physics import road, vehicle
from roadpipe.estimators import selfcal

PARAMS = vehicle.load_parameters()
CHANNELS = ["accel_sprung_mps2", "accel_front_axle_mps2"]


def _record(payload, speed=40.0, seed=21, length=1024.0):
    x, z = road.synthesize_profile(length, 0.25, road.gd_n0("C"), seed)
    sim = vehicle.simulate(x, z, speed, vehicle.assemble_lpp(PARAMS, payload), antialias="zero_phase")
    return np.column_stack([sim[c] for c in CHANNELS])


def test_transfer_is_the_vehicles_static_gain_at_long_wavelengths():
    """At n -> 0 the body follows the road: acceleration -> -w^2 x road for both wheels."""
    veh = vehicle.assemble_lpp(PARAMS)
    n = np.array([1e-4])
    G = selfcal.transfer(veh, CHANNELS, n, 10.0)
    w = 2 * np.pi * n * 10.0
    np.testing.assert_allclose(G[0].real, -(w**2) * np.ones(2), rtol=1e-3)


@pytest.mark.parametrize("payload", [0.1, 0.4])
def test_likelihood_is_maximal_near_the_true_payload(payload):
    """Nominal = true vehicle, noise-free, 1024 m at 40 km/h. Measured (debiased Whittle,
    Fisher scoring): estimates 0.100 / 0.392 for 0.1 / 0.4 GVW, every factor within 0.8 % of 1,
    ~100-125 spectrum evaluations, 0.1 s. Tolerance 0.03 GVW: the plain (biased) Whittle
    likelihood was 0.006-0.08 low on such records (selfcal module docstring)."""
    u = _record(payload)
    segs = selfcal.segments(u, 40.0, 0.25, 128.0)
    cal = selfcal.self_calibrate(u, 40.0, 0.25, PARAMS, CHANNELS, segment_m=128.0)
    # profile of the likelihood over the payload, other parameters at their estimates
    theta = [cal.factors[p] for p in selfcal.PARAMETERS] + [np.log(cal.gd_n0_m3), cal.waviness]
    theta += [np.log(cal.noise_psd[c]) for c in CHANNELS]
    grid = np.linspace(0.0, 0.8, 17)
    nll = [selfcal.negative_log_likelihood([p] + theta[1:], segs, PARAMS, CHANNELS) for p in grid]
    assert abs(grid[int(np.argmin(nll))] - payload) <= 0.05 + 1e-9
    assert abs(cal.payload_fraction - payload) <= 0.03, cal.as_dict()
    assert all(abs(cal.factors[p] - 1.0) <= 0.03 for p in selfcal.PARAMETERS if p != "payload_fraction"), cal.factors


def test_a_record_shorter_than_a_segment_is_refused():
    with pytest.raises(ValueError, match="shorter than one"):
        selfcal.segments(np.zeros((100, 1)), 40.0, 0.25, 64.0)


# --------------------------------------------------------------------------------------
# Pole-residue transfer, linear vehicle family, taper kernel, fast likelihood
# --------------------------------------------------------------------------------------

ALL_PACKAGED = [("haul_truck", 0.3), ("passenger_car", 0.0)]


def _all_channels(veh):
    return [vehicle.accel_key(d) for d in veh.dofs]


@pytest.mark.parametrize("name,payload", ALL_PACKAGED)
@pytest.mark.parametrize("speed_kmh", [30.0, 80.0])
def test_modal_form_transfer_equals_the_direct_solve(name, payload, speed_kmh):
    """Every acceleration channel, 0.005..2 cycles/m (below, through and above the body and
    hop resonances), elementwise rtol 1e-9 (measured: <= 4e-11)."""
    veh = vehicle.assemble_lpp(vehicle.load_parameters(name), payload)
    channels = _all_channels(veh)
    n = np.geomspace(0.005, 2.0, 400)
    got = selfcal.ModalForm.of(veh, channels).transfer(n, speed_kmh / 3.6)
    want = selfcal.transfer(veh, channels, n, speed_kmh / 3.6)
    assert got.shape == want.shape == (n.size, len(channels))
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=0.0)


FAMILY_SETS = [selfcal.PARAMETERS,
               ("payload_fraction", "unsprung_mass", "rear_suspension_damping",
                "front_tyre_stiffness"),
               # no payload x pitch-inertia or payload x axle-mass product: the delta path
               ("payload_fraction", "front_suspension_stiffness", "rear_suspension_damping",
                "tyre_stiffness")]
FAMILY_IDS = ["default", "unsprung+rear_damping", "no_mass_products"]


def _random_values(parameters, rng):
    return {p: float(rng.uniform(*selfcal.factor_bounds(p))) for p in parameters}


@pytest.mark.parametrize("name", ["haul_truck", "passenger_car"])
@pytest.mark.parametrize("parameters", FAMILY_SETS, ids=FAMILY_IDS)
def test_vehicle_family_matrices_equal_assembly(name, parameters):
    """matrices(vals) is (M, K, C, K_road, C_road) of assemble_lpp at two random points
    (to rounding of the linear combination)."""
    nominal = vehicle.load_parameters(name)
    fam = selfcal.VehicleFamily(nominal, CHANNELS, parameters)
    rng = np.random.default_rng(17)
    for _ in range(2):
        vals = _random_values(parameters, rng)
        veh = vehicle.assemble_lpp(selfcal.axle_scaled_parameters(nominal, vals),
                                   payload_fraction=vals["payload_fraction"])
        want = (veh.M, veh.K, veh.C, veh.K_road, veh.C_road)
        got = fam.matrices(vals)
        for label, g, w in zip(("M", "K", "C", "K_road", "C_road"), got, want):
            scale = max(np.abs(w).max(), 1e-300)
            np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12 * scale,
                                       err_msg=f"{name} {label} at {vals}")


@pytest.mark.parametrize("name", ["haul_truck", "passenger_car"])
@pytest.mark.parametrize("parameters", FAMILY_SETS, ids=FAMILY_IDS)
def test_vehicle_family_is_linear_for_the_packaged_vehicles(name, parameters):
    """The fast path (matrices as base + sum of deltas) must hold for the packaged vehicles;
    otherwise every likelihood evaluation falls back to assemble_lpp. (A payload scales the
    pitch inertia by (Ms + p GVW) / Ms and GVW includes the axle masses, so payload x
    pitch_inertia and payload x unsprung_mass are products, not sums, of the parameters.)"""
    fam = selfcal.VehicleFamily(vehicle.load_parameters(name), CHANNELS, parameters)
    assert fam.linear, (name, parameters)


def _ar2(r, k_peak, m):
    """AR(2) denominator with poles r exp(+-i 2 pi k_peak / m) (a resonance at bin k_peak)."""
    th = 2 * np.pi * k_peak / m
    return np.array([1.0, -2 * r * np.cos(th), r * r])


def _ar2_one_sided_psd(a, n_cpm, dx):
    """One-sided PSD [unit^2 per cycle/m] of lfilter([1], a, unit white noise) at n_cpm."""
    z = np.exp(-2j * np.pi * np.asarray(n_cpm, float) * dx)
    return 2.0 * dx / np.abs(a[0] + a[1] * z + a[2] * z**2) ** 2


def test_taper_kernel_is_the_expected_periodogram_of_a_sharp_resonance():
    """Monte Carlo: AR(2) resonance with poles at radius 0.995 (half-width ~0.4 bin of a
    512-sample segment, sharper than the Hann window's main lobe), 6400 segments.

    Each segment gets its own speed bin, so selfcal.segments returns every periodogram
    separately (same taper, scaling and mean removal as the likelihood uses). At a bin away
    from n = 0 a Gaussian series' tapered periodogram is E I x chi^2_2 / 2, relative s.d. 1, so
    the mean of 6400 has a relative standard error of 1/80 = 1.25 % (the empirical one is
    used); 4 standard errors (~5 %) per bin over the 12 bins around the peak is a miss
    probability ~1e-3 for a correct kernel, while the kernel's own error is ~1e-4 (checked
    below against the exact expectation). The undebiased spectrum S(n_k) misses the average
    by >30 % next to the peak: that is the bias the kernel removes."""
    dx, m, n_seg, r, k_peak = 0.25, 512, 6400, 0.995, 64.37
    a = _ar2(r, k_peak, m)
    rng = np.random.default_rng(5)
    burn = 5000                                        # 0.995^5000 ~ 1e-11: stationary
    x = scipy.signal.lfilter([1.0], a, rng.standard_normal(burn + n_seg * m))[burn:]
    speed_kmh = np.repeat(10.0 + selfcal.SPEED_BIN_KMH * np.arange(n_seg), m)
    segs = selfcal.segments(x[:, None], speed_kmh, dx, m * dx, debias=True)
    assert len(segs) == n_seg and all(s.count == 1 for s in segs)
    kernel = segs[0].kernel
    assert kernel is not None and all(s.kernel is kernel for s in segs)
    n_cpm = segs[0].n_cpm
    I = np.array([s.periodogram[:, 0, 0].real for s in segs])          # (seg, f)
    avg = I.mean(axis=0)
    se = I.std(axis=0, ddof=1) / np.sqrt(n_seg)

    S_fine = _ar2_one_sided_psd(a, kernel.n_fine, dx)[:, None, None].astype(complex)
    expected = kernel.expect(S_fine)
    assert expected.shape == (n_cpm.size, 1, 1)
    expected = expected[:, 0, 0]
    assert np.allclose(expected.imag, 0.0)
    expected = expected.real

    k = np.rint(n_cpm * m * dx).astype(int)
    peak = np.abs(k - k_peak) <= 6
    assert peak.sum() == 12
    rel_se = se[peak] / avg[peak]
    assert np.all(rel_se < 0.02)                       # ~1/sqrt(6400): the MC is what we think
    miss = np.abs(avg[peak] / expected[peak] - 1.0)
    assert np.all(miss <= 4.0 * rel_se), np.c_[k[peak], miss, rel_se]

    plain = np.abs(_ar2_one_sided_psd(a, n_cpm, dx)[peak] / avg[peak] - 1.0)
    assert plain.max() > 0.3, plain
    assert plain.max() > 5.0 * (4.0 * rel_se.max()), (plain.max(), rel_se.max())

    # exact expectation of the mean-removed Hann periodogram, E I_k = scale f_k^H W P Sigma P W f_k
    # (Sigma the Toeplitz autocovariance, P the centring projection): the kernel's quadrature
    N = 2**20
    z = np.exp(-2j * np.pi * np.fft.fftfreq(N))
    gamma = np.fft.ifft(1.0 / np.abs(a[0] + a[1] * z + a[2] * z**2) ** 2).real[:m]
    Sigma = scipy.linalg.toeplitz(gamma)
    win = np.hanning(m)
    F = np.exp(-2j * np.pi * np.outer(k, np.arange(m)) / m) * win[None]
    FP = F - F.mean(axis=1, keepdims=True)             # F @ (I - 11^T / m)
    exact = 2.0 * dx / np.sum(win**2) * np.einsum("fi,ij,fj->f", FP, Sigma, FP.conj()).real
    np.testing.assert_allclose(expected, exact, rtol=1e-3)


def test_taper_kernel_conjugates_cross_spectra_at_negative_wave_numbers():
    """Exact check of expect() for a cross-spectrum whose kernel reaches nu < 0: x an AR(2)
    with its resonance at bin 2.2, y_t = x_(t-60) (so S_xy(n) = S_xx(n) exp(+i 2 pi n 60 dx),
    a phase that turns fast). For a real pair S_xy(-n) = conj(S_xy(n)) elementwise, i.e. the
    transpose of the Hermitian matrix S(|n|). Compared with the exact expectation
    E I_xy(k) = scale f_k^H W Sigma_xy W f_k of the Hann cross-periodogram (no mean removal
    here: this is the kernel's quadrature alone), bins 1..39, to 1e-4 of the peak (measured: the quadrature and the
    kernel's +-6-bin truncation are good to ~2e-5 of it; leaving the negative side
    unconjugated is off by ~7e-3 of it at bin 1)."""
    dx, m, d = 0.25, 512, 60
    a = _ar2(0.99, 2.2, m)
    bins = np.arange(1, 40)
    kernel = selfcal.TaperKernel.hann(m, dx, bins)
    assert kernel.negative.any()
    s = _ar2_one_sided_psd(a, kernel.n_fine, dx)
    ph = np.exp(2j * np.pi * kernel.n_fine * d * dx)
    S_fine = np.zeros((s.size, 2, 2), complex)
    S_fine[:, 0, 0] = S_fine[:, 1, 1] = s
    S_fine[:, 0, 1] = s * ph
    S_fine[:, 1, 0] = s * np.conj(ph)
    got = kernel.expect(S_fine)

    N = 2**20
    z = np.exp(-2j * np.pi * np.fft.fftfreq(N))
    gamma = np.fft.ifft(1.0 / np.abs(a[0] + a[1] * z + a[2] * z**2) ** 2).real   # E x_(t+h) x_t
    t = np.arange(m)
    lag = t[:, None] - t[None, :]
    win = np.hanning(m)
    F = np.exp(-2j * np.pi * np.outer(bins, t) / m) * win[None]
    scale = 2.0 * dx / np.sum(win**2)
    exact_xx = scale * np.einsum("fi,ij,fj->f", F, gamma[np.abs(lag)], F.conj()).real
    exact_xy = scale * np.einsum("fi,ij,fj->f", F, gamma[np.abs(lag + d)], F.conj())
    tol = 1e-4 * exact_xx.max()
    np.testing.assert_allclose(got[:, 0, 0].real, exact_xx, rtol=0.0, atol=tol)
    np.testing.assert_allclose(got[:, 0, 1], exact_xy, rtol=0.0, atol=tol)
    np.testing.assert_allclose(got[:, 1, 0], np.conj(exact_xy), rtol=0.0, atol=tol)


def _reference_nll(theta, segs, nominal, channels, parameters):
    """The Whittle NLL written out: assemble the vehicle, model_spectrum on the kernel's fine
    grid (debiased) or the periodogram bins, kernel.expect, slogdet and inv."""
    C = len(channels)
    k = len(parameters)
    vals = dict(zip(parameters, theta[:k]))
    gd0, w, noise = np.exp(theta[k]), theta[k + 1], np.exp(theta[k + 2:k + 2 + C])
    veh = vehicle.assemble_lpp(selfcal.axle_scaled_parameters(nominal, vals),
                               payload_fraction=vals.get("payload_fraction", 0.0))
    total = 0.0
    for sg in segs:
        if sg.kernel is None:
            S = selfcal.model_spectrum(veh, channels, sg.n_cpm, sg.speed_mps, gd0, w, noise)
        else:
            S = sg.kernel.expect(selfcal.model_spectrum(veh, channels, sg.kernel.n_fine,
                                                        sg.speed_mps, gd0, w, noise))
        sign, logdet = np.linalg.slogdet(S)
        assert np.all(np.abs(sign - 1.0) < 1e-9)
        tr = np.einsum("fij,fji->f", np.linalg.inv(S), sg.periodogram).real
        total += float(np.sum(sg.count * logdet.real + tr))
    return total


@pytest.fixture(scope="module")
def varying_speed_record():
    """1024 m of class C under the truck (payload 0.3), 3 channels; the speeds handed to
    segments() vary 38..42 km/h so there are several speed groups, some of several segments."""
    x, z = road.synthesize_profile(512.0 * 2, 0.25, road.gd_n0("C"), 8)
    ch = ["accel_sprung_mps2", "accel_front_axle_mps2", "accel_rear_axle_mps2"]
    sim = vehicle.simulate(x, z, 40.0, vehicle.assemble_lpp(PARAMS, 0.3), antialias="zero_phase")
    u = np.column_stack([sim[c] for c in ch])
    speed = np.repeat([38.0, 40.0, 40.1, 42.0, 40.0, 38.1, 40.0, 42.0], u.shape[0] // 8)
    return u[:speed.size], speed, ch


@pytest.mark.parametrize("n_channels", [1, 2, 3])
@pytest.mark.parametrize("debias", [True, False])
@pytest.mark.parametrize("parameters", FAMILY_SETS, ids=FAMILY_IDS)
def test_whittle_likelihood_equals_the_reference(varying_speed_record, n_channels, debias,
                                                 parameters):
    """The fast closed-form (1, 2 channels) / batched (3) likelihood equals the NLL written
    out with model_spectrum, kernel.expect on the full matrix, slogdet and inv, to rel 1e-10,
    at a theta off the nominal vehicle and a second one with another payload."""
    u, speed, ch = varying_speed_record
    channels = ch[:n_channels]
    segs = selfcal.segments(u[:, :n_channels], speed, 0.25, 128.0, debias=debias)
    assert len(segs) >= 3 and max(s.count for s in segs) >= 2
    assert all((s.kernel is not None) == debias for s in segs)
    rng = np.random.default_rng(4)
    vals = [0.27 if p == "payload_fraction" else float(rng.uniform(0.8, 1.25)) for p in parameters]
    mean_I = np.mean([s.periodogram[:, 0, 0].real.mean() / s.count for s in segs])
    theta = np.array(vals + [np.log(3e-6), 2.3]
                     + list(np.log(mean_I * np.geomspace(1e-3, 1e-2, n_channels) / 11.0)))
    f = selfcal.WhittleLikelihood(segs, PARAMS, channels, parameters)
    got = f(theta)
    want = _reference_nll(theta, segs, PARAMS, channels, parameters)
    assert np.isfinite(want)
    assert got == pytest.approx(want, rel=1e-10)
    assert selfcal.negative_log_likelihood(theta, segs, PARAMS, channels, parameters) == pytest.approx(want, rel=1e-10)
    # and the likelihood actually depends on the vehicle (a wrong family would show)
    theta2 = theta.copy()
    theta2[0] = 0.05
    assert f(theta2) == pytest.approx(_reference_nll(theta2, segs, PARAMS, channels, parameters), rel=1e-10)
    assert abs(f(theta2) - got) > 1.0


def _noise_record():
    rng = np.random.default_rng(2)
    return rng.standard_normal((1024, 2)) * [0.1, 1.0]


def test_self_calibrate_refuses_an_unknown_parameter_by_name():
    with pytest.raises(ValueError, match="bogus_factor"):
        selfcal.self_calibrate(_noise_record(), 40.0, 0.25, PARAMS, CHANNELS,
                               parameters=("payload_fraction", "bogus_factor"))


@pytest.mark.parametrize("name", ["front_pitch_inertia", "rear_payload_fraction", "tyre_damping"])
def test_self_calibrate_refuses_a_name_axle_scaled_parameters_ignores(name):
    """A name axle_scaled_parameters would silently ignore must not become a free (flat)
    parameter of the fit: it would be reported as estimated (at its start value)."""
    with pytest.raises(ValueError, match=name):
        selfcal.self_calibrate(_noise_record(), 40.0, 0.25, PARAMS, CHANNELS,
                               parameters=("payload_fraction", name))
