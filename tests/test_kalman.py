"""Tests of roadpipe.estimators.kalman: the smoother against the batch Gaussian posterior, the road model
against ISO 8608, the augmented discrete model against vehicle.simulate (each anti-alias
mode), recovery of a known road from noise-free accelerations of the assumed model, the cost
of a wrong payload, of a wrong sensor timing and of a nominal (+-10 %) truck, and
vehicle.nominal_parameters.

Every simulate call passes ``antialias`` explicitly so that the data and the smoother's model
agree whatever simulate's default is."""

import copy
import json
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

import xarray as xr

from roadpipe.physics import assess, road, vehicle
from roadpipe.applications import experiment
from roadpipe.applications import simulation
from roadpipe.estimators import kalman
from roadpipe.physics import sampling
from roadpipe.estimators.kalman import KalmanSmoother, discrete_model, kalman_smooth, road_process

DX = 0.25
BAND = (1.0, 50.0)


def _r_band(est, true):
    return assess.pearson_r(assess.bandpass(est, DX, BAND), assess.bandpass(true, DX, BAND))


@pytest.fixture(scope="module")
def params():
    return vehicle.load_parameters()


@pytest.fixture(scope="module")
def class_c_road():
    return road.synthesize_profile(512.0, DX, road.gd_n0("C"), 3)


@pytest.fixture(scope="module")
def drives(params, class_c_road):
    """Noise-free zero-phase-resampled records (the smoother's default) of the unladen
    truck and of the truck carrying +0.3 GVW, at 20 and 50 km/h."""
    x, z = class_c_road
    out = {}
    for pay in (0.0, 0.3):
        truck = vehicle.assemble_lpp(params, payload_fraction=pay)
        for speed in (20.0, 50.0):
            out[pay, speed] = vehicle.simulate(x, z, speed, truck, antialias="zero_phase")
    return out


# ---------------------------------------------------------------- the estimator itself
def _batch_posterior(F, Q, H, R, x0, P0, y):
    """Posterior mean and variance of every state by conditioning the joint Gaussian of
    (s_0..s_N-1, y) on the finite entries of y (NaN = not observed)."""
    ns, N, m = F.shape[0], y.shape[0], H.shape[0]
    Tm = np.zeros((ns * N, ns * N))        # s = Tm [s0; w_0; ...; w_N-2]
    for k in range(N):
        Tm[k * ns:(k + 1) * ns, :ns] = np.linalg.matrix_power(F, k)
        for j in range(k):
            Tm[k * ns:(k + 1) * ns, ns * (j + 1):ns * (j + 2)] = np.linalg.matrix_power(F, k - 1 - j)
    Sz = scipy.linalg.block_diag(P0, *([Q] * (N - 1)))
    ms = Tm @ np.concatenate([x0, np.zeros(ns * (N - 1))])
    Ps = Tm @ Sz @ Tm.T
    obs = np.isfinite(y.reshape(-1))
    Hb = np.kron(np.eye(N), H)[obs]
    Sy = Hb @ Ps @ Hb.T + np.kron(np.eye(N), R)[np.ix_(obs, obs)]
    G = np.linalg.solve(Sy, Hb @ Ps).T
    mean = ms + G @ (y.reshape(-1)[obs] - Hb @ ms)
    cov = Ps - G @ Hb @ Ps
    return mean.reshape(N, ns), np.diag(cov).reshape(N, ns)


@pytest.mark.parametrize("m", [1, 2])
def test_smoother_equals_batch_gaussian_posterior(m):
    rng = np.random.default_rng(0)
    ns, N = 4, 25
    F = 0.9 * np.linalg.qr(rng.standard_normal((ns, ns)))[0]
    g = rng.standard_normal(ns)
    Q = np.outer(g, g) + 1e-3 * np.eye(ns)
    H = rng.standard_normal((m, ns))
    R = np.diag(rng.uniform(0.1, 0.5, m))
    x0 = rng.standard_normal(ns)
    P0 = np.eye(ns) * 2.0
    y = rng.standard_normal((N, m))
    ref_mean, ref_var = _batch_posterior(F, Q, H, R, x0, P0, y)
    mean, var = kalman_smooth(F, Q, H, R, x0, P0, y, return_var=True)
    np.testing.assert_allclose(mean, ref_mean, atol=1e-9)
    np.testing.assert_allclose(var, ref_var, atol=1e-9)
    np.testing.assert_allclose(kalman_smooth(F, Q, H, R, x0, P0, y, rows=[2]), ref_mean[:, [2]],
                               atol=1e-9)
    # steady-state path == exact smoother whose prior is the Riccati fixed point
    Pss = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
    ss_mean, _ = _batch_posterior(F, Q, H, R, x0, Pss, y)
    np.testing.assert_allclose(kalman_smooth(F, Q, H, R, x0, Pss, y, P_steady=Pss), ss_mean,
                               atol=1e-8)
    # missing samples: the batch posterior conditioned on the observed entries only
    y_miss = y.copy()
    y_miss[[3, 10], 0] = np.nan
    ref_mean, ref_var = _batch_posterior(F, Q, H, R, x0, P0, y_miss)
    mean, var = kalman_smooth(F, Q, H, R, x0, P0, y_miss, return_var=True)
    np.testing.assert_allclose(mean, ref_mean, atol=1e-9)
    np.testing.assert_allclose(var, ref_var, atol=1e-9)


# ---------------------------------------------------------------- the road model
def test_road_process_is_iso8608_level():
    """q_x = 2 pi^2 n0^2 Gd(n0); stationary variance q_x / (2 a); the sampled AR(1) has the
    ISO 8608 PSD Gd(n0) (n / n0)^-2 well above the corner (Welch, 20 % tolerance: the
    estimator's scatter with ~60 averaged segments and the (n^2 + nc^2) corner term)."""
    gd = road.gd_n0("C")
    phi, var_e, q_x = road_process(gd, DX, corner_cpm=0.01)
    assert road_process(gd, DX)[0] == pytest.approx(math.exp(-2 * math.pi * 0.005 * DX))
    assert q_x == pytest.approx(2 * math.pi**2 * 0.01 * gd)
    a = 2 * math.pi * 0.01
    assert var_e / (1 - phi**2) == pytest.approx(q_x / (2 * a), rel=1e-12)
    rng = np.random.default_rng(5)
    n = 2**17
    e = rng.standard_normal(n) * math.sqrt(var_e)
    r = scipy.signal.lfilter([1.0], [1.0, -phi], e)
    n_cpm, psd = assess.welch_psd(r, DX, nperseg=4096)
    sel = (n_cpm > 0.05) & (n_cpm < 1.0)
    ratio = psd[sel] / road.displacement_psd(n_cpm[sel], gd)
    assert np.median(ratio) == pytest.approx(1.0, abs=0.2)


@pytest.mark.parametrize("antialias", ["causal", "none", "zero_phase"])
@pytest.mark.parametrize("dx, speed", [(0.25, 20.0), (0.25, 50.0), (0.3, 20.0)])
def test_augmented_model_reproduces_simulate(params, dx, speed, antialias):
    """Driven by the true road through its noise input, the discrete model's measurements
    equal vehicle.simulate's logged accelerations for the same anti-alias mode.

    Measured relative rms difference: ``"causal"`` (digital filter at 2 kHz vs the model's
    analogue Butterworth) 0.4-3.5e-4; ``"none"`` (plain sampling, aliasing included) < 1e-12;
    ``"zero_phase"`` (no filter states; the data lack the content above ~0.35 x the output
    rate that the model keeps) sprung mass 1.5e-3 - 1.8e-2, front axle 0.08-0.19 (its
    spectrum rises to Nyquist), hence the loose bounds. dx = 0.3 m (wheelbase 18.33 samples,
    rear knot inside the interval) is as exact as dx = 0.25 m."""
    x, z = road.synthesize_profile(512.0, dx, road.gd_n0("C"), 3)
    truck = vehicle.assemble_lpp(params)
    channels = ("accel_sprung_mps2", "accel_front_axle_mps2")
    mdl = discrete_model(truck, channels, speed, dx, antialias=antialias)
    assert mdl.delay_samples == pytest.approx(5.5 / dx)
    assert mdl.n_filter == (16 if antialias == "causal" else 0)
    phi = mdl.F[mdl.road_index, mdl.road_index]
    r = z - z[0]                                  # simulate: flat lead-in at z[0]
    s = np.zeros(mdl.F.shape[0])
    s[mdl.road_index] = r[0]
    y = np.empty((r.size, 2))
    for k in range(r.size):
        y[k] = mdl.H @ s
        if k + 1 < r.size:
            s = mdl.F @ s + mdl.G * (r[k + 1] - phi * r[k])
    sim = vehicle.simulate(x, z, speed, truck, antialias=antialias)
    tol = {"causal": (1e-3, 1e-3), "none": (1e-9, 1e-9), "zero_phase": (0.03, 0.25)}[antialias]
    for j, ch in enumerate(channels):
        rel = np.std(y[:, j] - sim[ch]) / np.std(sim[ch])
        assert rel < tol[j], (ch, rel)


def test_antialias_modes(params):
    """True mirrors simulate's zero-phase default, False is plain sampling; bad values refused."""
    assert KalmanSmoother(params).antialias == "zero_phase"
    assert KalmanSmoother(params, antialias=True).antialias == "zero_phase"
    assert KalmanSmoother(params, antialias=False).antialias == "none"
    assert KalmanSmoother(params, antialias="causal").metadata["antialias"] == "causal"
    with pytest.raises(ValueError, match="antialias"):
        KalmanSmoother(params, antialias="butterworth")


# ---------------------------------------------------------------- reconstruction
@pytest.mark.parametrize("speed", [20.0, 50.0])
def test_recovers_known_road_from_noise_free_accelerations(params, drives, class_c_road, speed):
    """Same model as assumed, noise free, zero-phase resampled, sprung-mass acceleration
    only: band-passed (1-50 m) R measured 0.9985 (20 km/h) and 0.9980 (50 km/h) with the
    default noise_to_signal 0.01 and corner 0.005 cycles/m.

    Two channels (sprung mass + front axle): measured 0.9988 / 0.9999 with the zero-phase
    data (the axle channel's out-of-band content is model error, test above), 0.9999 /
    1.0000 when data and model are both causal (exact to ~1e-4)."""
    sim = drives[0.0, speed]
    ks = KalmanSmoother(params)
    est = ks.predict(sim["accel_sprung_mps2"], speed, DX)
    assert est.shape == sim["road_front_m"].shape and np.all(np.isfinite(est))
    assert _r_band(est, sim["road_front_m"]) > 0.99
    assert ks.last_info["gd_n0_m3"] == pytest.approx(road.gd_n0("C"), rel=0.3)
    two = ("accel_sprung_mps2", "accel_front_axle_mps2")
    u = np.column_stack([sim[c] for c in two])
    assert _r_band(KalmanSmoother(params, channels=two).predict(u, speed, DX),
                   sim["road_front_m"]) > 0.998
    x, z = class_c_road
    causal = vehicle.simulate(x, z, speed, vehicle.assemble_lpp(params), antialias="causal")
    u = np.column_stack([causal[c] for c in two])
    est = KalmanSmoother(params, channels=two, antialias="causal").predict(u, speed, DX)
    assert _r_band(est, causal["road_front_m"]) > 0.999


@pytest.mark.parametrize("speed", [20.0, 50.0])
def test_wrong_sensor_timing_costs_accuracy(params, class_c_road, speed):
    """Causal logger data reconstructed with the zero-phase model (no filter states), and the
    reverse: the ~2-sample delay costs band R 0.9989 -> 0.913 (20 km/h) and 0.9967 -> 0.914
    (50 km/h), measured (DESIGN: sensor timing)."""
    x, z = class_c_road
    truck = vehicle.assemble_lpp(params)
    sims = {aa: vehicle.simulate(x, z, speed, truck, antialias=aa)
            for aa in ("causal", "zero_phase")}
    for data, model in (("causal", "zero_phase"), ("zero_phase", "causal")):
        sim = sims[data]
        r_right = _r_band(KalmanSmoother(params, antialias=data).predict(
            sim["accel_sprung_mps2"], speed, DX), sim["road_front_m"])
        r_wrong = _r_band(KalmanSmoother(params, antialias=model).predict(
            sim["accel_sprung_mps2"], speed, DX), sim["road_front_m"])
        assert r_right > 0.99 and r_wrong < r_right - 0.05, (data, r_right, r_wrong)


def test_wrong_payload_costs_accuracy(params, drives):
    """The truck carries +0.3 GVW, the smoother assumes the unladen truck: band-passed R
    falls from 0.9985 to 0.854 (20 km/h) and from 0.9980 to 0.696 (50 km/h), measured.
    Told the payload it recovers: measured 0.9970 (20 km/h) and 0.9895 (50 km/h); at 50 km/h
    the laden body passes so little of the short waves that the assumed 1 % noise sets the
    floor (0.990-0.999 over seeds 90010-90012), hence 0.985 there."""
    for speed in (20.0, 50.0):
        ks = KalmanSmoother(params)
        nominal = _r_band(ks.predict(drives[0.0, speed]["accel_sprung_mps2"], speed, DX),
                          drives[0.0, speed]["road_front_m"])
        wrong = _r_band(ks.predict(drives[0.3, speed]["accel_sprung_mps2"], speed, DX),
                        drives[0.3, speed]["road_front_m"])
        assert wrong < nominal - 0.1 and wrong < 0.9, (speed, nominal, wrong)
        # the same smoother told the payload recovers
        ks_right = KalmanSmoother(params, payload_fraction=0.3)
        right = _r_band(ks_right.predict(drives[0.3, speed]["accel_sprung_mps2"], speed, DX),
                        drives[0.3, speed]["road_front_m"])
        assert right > (0.99 if speed == 20.0 else 0.985), (speed, right)


def test_steady_state_matches_time_varying_and_missing_samples(params, drives, class_c_road):
    sim = drives[0.0, 20.0]
    u, true = sim["accel_sprung_mps2"], sim["road_front_m"]
    fast = KalmanSmoother(params).predict(u, 20.0, DX)
    exact = KalmanSmoother(params, steady_state=False).predict(u, 20.0, DX)
    assert abs(_r_band(fast, true) - _r_band(exact, true)) < 1e-3
    # the replaced prior lingers only in the unobservable long waves: raw difference measured
    # 1.6e-3 m at 150 m, 3e-5 m at 250 m (corner 1/(200 m)); band-passed < 1e-6 m after 150 m
    mid = slice(600, 1500)
    np.testing.assert_allclose(assess.bandpass(fast, DX, BAND)[mid],
                               assess.bandpass(exact, DX, BAND)[mid], atol=1e-5)
    np.testing.assert_allclose(fast[1000:1500], exact[1000:1500], atol=1e-4)
    # NaN = missing sample: still an estimate everywhere, close to the full-data one.
    # Measured band R with a 4-sample gap: 0.9989 for causal data and model (the filter's
    # memory carries the gap's response into later samples), 0.970 for zero-phase data and
    # the no-filter-state model (one missing sample: 0.998): the 1 m of road inside the gap
    # is then seen only through the slow body response.
    x, z = class_c_road
    causal = vehicle.simulate(x, z, 20.0, vehicle.assemble_lpp(params), antialias="causal")
    for sim_, aa, bound in ((causal, "causal", 0.99), (sim, "zero_phase", 0.95)):
        gap = sim_["accel_sprung_mps2"].copy()
        gap[1000:1004] = np.nan
        est, std = KalmanSmoother(params, antialias=aa).predict(gap, 20.0, DX, return_std=True)
        assert np.all(np.isfinite(est)) and np.all(std > 0)
        assert _r_band(est, sim_["road_front_m"]) > bound, aa
        assert std[1002] > std[500]


def _riccati_residual(F, H, Q, R, P):
    S = H @ P @ H.T + R
    rhs = F @ P @ F.T - F @ P @ H.T @ np.linalg.solve(S, H @ P @ F.T) + Q
    return np.abs(rhs - P).max() / np.abs(P).max()


@pytest.mark.parametrize("speed, channels", [
    (20.0, ["accel_sprung_mps2"]),
    (50.0, ["accel_sprung_mps2", "accel_front_axle_mps2"])])
def test_steady_state_covariance_solves_the_riccati_equation(params, speed, channels):
    """The doubling solves the filter's DARE on the road models (delay-line eigenvalues 0,
    where scipy's balanced QZ failed on one machine), to a residual far below scipy's own
    tolerance, and equals scipy's unbalanced solution where that one passes."""
    mdl = discrete_model(vehicle.assemble_lpp(params), channels, speed, DX)
    assert np.abs(np.linalg.eigvals(mdl.F)).min() < 1e-12      # the case that failed
    Q = mdl.q * np.outer(mdl.G, mdl.G)
    R = np.diag(np.full(len(channels), 1e-3) * (1 + np.arange(len(channels))))
    P = kalman.steady_state_covariance(mdl.F, mdl.H, Q, R)
    np.testing.assert_array_equal(P, P.T)
    assert np.linalg.eigvalsh(P).min() > -1e-12 * np.abs(P).max()
    assert _riccati_residual(mdl.F, mdl.H, Q, R, P) < 1e-10
    ref = scipy.linalg.solve_discrete_are(mdl.F.T, mdl.H.T, Q, R, balanced=False)
    np.testing.assert_allclose(P, ref, rtol=0, atol=1e-6 * np.abs(ref).max())


def test_steady_state_covariance_unstable_and_scalar():
    # scalar DARE with the closed form: p = f^2 p r / (p + r) + q  (h = 1)
    for f in (0.5, 1.2):
        q, r = 0.3, 2.0
        p = kalman.steady_state_covariance([[f]], [[1.0]], [[q]], [[r]])[0, 0]
        b = r * (1 - f * f) - q                      # p^2 + b p - q r = 0 (positive root)
        assert p == pytest.approx((-b + math.sqrt(b * b + 4 * q * r)) / 2, rel=1e-12)


def test_smoother_and_simulator_share_one_discretisation(params):
    # 20 km/h at 0.25 m: the 5.5 m wheelbase is 22 samples, one exact step per sample
    veh = vehicle.assemble_lpp(params)
    ss = vehicle.state_space(veh)
    speed, dx = 20.0, 0.25
    T = dx / (speed / 3.6)
    m = discrete_model(veh, ["accel_sprung_mps2"], speed, dx)
    nv, nr = m.n_vehicle, len(veh.road_inputs)
    Phi, B0, B1 = vehicle.discretise(ss.A, ss.B[:, :nr], T, "foh")
    np.testing.assert_array_equal(m.F[:nv, :nv], Phi)
    np.testing.assert_array_equal(m.G[:nv], B1[:, 0])       # the new front sample's noise
    # the simulator's modal form of the same step gives the same input-to-output map
    disc = vehicle._discretise(veh, T, "foh")
    for modal, direct in ((disc.H0, B0), (disc.H1, B1)):
        np.testing.assert_allclose(np.real(disc.Cy @ modal[:, :nr]), ss.C @ direct,
                                   rtol=1e-7, atol=1e-9 * np.abs(ss.C @ direct).max())


def test_bad_inputs(params):
    ks = KalmanSmoother(params)
    u = np.zeros((100, 1)) + np.random.default_rng(0).standard_normal((100, 1))
    assert ks.kind == "kalman" and ks.channels == ("accel_sprung_mps2",)
    assert "parameters" in ks.metadata["note"]
    with pytest.raises(ValueError):
        ks.predict(np.zeros((100, 2)), 20.0, DX)          # wrong channel count
    for speed in (0.0, -5.0, float("nan")):
        with pytest.raises(ValueError):
            ks.predict(u, speed, DX)
    with pytest.raises(ValueError):
        ks.predict(u, 20.0, 0.0)
    with pytest.raises(ValueError):
        ks.predict(np.full((100, 1), np.inf), 20.0, DX)
    with pytest.raises(ValueError):
        ks.predict(np.full((100, 1), np.nan), 20.0, DX)
    with pytest.raises(ValueError, match="true profile"):
        ks.predict(u, 20.0, DX, true_output=np.zeros(100))
    with pytest.raises(ValueError):
        ks.predict(u, 20.0, DX, protocol="open_loop")
    with pytest.raises(ValueError):
        KalmanSmoother(params, channels=("accel_nonexistent_mps2",))
    with pytest.raises(ValueError):
        KalmanSmoother(params, noise_to_signal=0.0)


# ---------------------------------------------------------------- the nominal (believed) truck
_PERTURBED = ([("body", "sprung_mass_kg"), ("body", "pitch_inertia_kgm2")]
              + [(b, k) for b in ("front_axle", "rear_axle")
                 for k in ("unsprung_mass_kg", "suspension_stiffness_npm",
                           "suspension_damping_nspm", "tyre_stiffness_npm")])


def test_nominal_parameters(params):
    """Deterministic per seed, each factor in [1 - u, 1 + u] and != 1, zeros stay zero,
    geometry, gravity and driver unchanged, input untouched, still valid."""
    before = copy.deepcopy(params)
    a = vehicle.nominal_parameters(params, 0.10, seed=11)
    assert a == vehicle.nominal_parameters(params, 0.10, seed=11)
    assert a != vehicle.nominal_parameters(params, 0.10, seed=12)
    assert params == before                                  # deep copy
    for blk, key in _PERTURBED:
        f = a[blk][key] / params[blk][key]
        assert 0.9 <= f <= 1.1 and f != 1.0, (blk, key, f)
    for blk in ("front_axle", "rear_axle"):
        assert a[blk]["tyre_damping_nspm"] == 0.0            # zeros stay zero
    for blk in ("geometry", "driver", "seat_cushion_table"):
        assert a[blk] == params[blk]
    assert a["gravity_mps2"] == params["gravity_mps2"]
    vehicle.validate_parameters(a)
    assert vehicle.nominal_parameters(params, 0.0, seed=3) == params
    for bad in (-0.1, 0.5, float("nan")):
        with pytest.raises(ValueError, match="uncertainty"):
            vehicle.nominal_parameters(params, bad)


def _responses(params, seed, payloads):
    x, z = road.synthesize_profile(512.0, DX, road.gd_n0("C"), seed)
    roads = xr.Dataset({"elevation_m": (("road_case", "distance_m"), z[None])},
                       coords={"distance_m": x})
    sim = {"internal_rate_hz": 2000.0, "antialias": "zero_phase", "extraneous_forces": False,
           "force_seed": 0}
    return simulation.drive(roads, "road_case", [20.0, 50.0], params, sim,
                            payload_fractions=payloads), z


@pytest.mark.slow
def test_reconstruct_kalman_nominal_vs_true_vehicle(params):
    """Workflow protocols on one road (seed 3), 20 and 50 km/h, unladen and +0.3 GVW.

    ``kalman`` (nominal truck, seed 11: body mass x 0.926, front suspension x 0.906 ...,
    unladen) vs the exact truck: measured band R unladen 0.9817 vs 0.9985 (20 km/h) and
    0.9405 vs 0.9980 (50 km/h); ``kalman_true_vehicle`` on its own data 0.9985 / 0.9980
    unladen, 0.9970 / 0.9895 at +0.3 GVW (the laden 50 km/h floor, see
    test_wrong_payload_costs_accuracy). The bound is road-dependent: on fresh roads (seeds
    90020-90022) kalman_true_vehicle measured 0.987-0.999 and kalman 0.93-0.98 unladen."""
    resp, z = _responses(params, 3, (0.0, 0.3))
    cfg = {"channels": ["accel_sprung_mps2"], "noise_to_signal": 0.01,
           "nominal": {"uncertainty": 0.10, "seed": 11}}
    recs = experiment.workflow_reconstructors("kalman", ["kalman", "kalman_true_vehicle"],
                                              vehicle_cfg=params, kalman_cfg=cfg)
    ds = experiment.reconstruct_scenario("kalman", resp, recs, true_vehicle=params)
    assert list(ds["protocol"].values) == ["kalman", "kalman_true_vehicle"]
    assert "a bound" in json.loads(ds.attrs["protocol_notes"])["kalman_true_vehicle"]
    prov = json.loads(ds.attrs["parameters_json"])["methods"]
    assert {prov[p]["antialias"] for p in prov} == {"zero_phase"}      # read from the responses
    nominal = prov["kalman"]["vehicle_parameters"]
    assert nominal == vehicle.nominal_parameters(params, 0.10, 11)
    assert prov["kalman_true_vehicle"]["vehicle_parameters"] == params
    r = {(p, rec): _r_band(ds["elevation_est_m"].sel(protocol=p).values[0, rec], z)
         for p in ("kalman", "kalman_true_vehicle") for rec in range(resp.sizes["record"])}
    for rec in range(resp.sizes["record"]):
        speed = float(resp["speed_kmh"].values[rec])
        pay = float(resp["payload_fraction"].values[rec])
        true_vehicle = r["kalman_true_vehicle", rec]
        assert true_vehicle > (0.985 if (pay, speed) == (0.3, 50.0) else 0.99), (pay, speed)
        if pay == 0.0:                            # same drive, same payload: only the truck differs
            assert r["kalman", rec] < true_vehicle - 0.01, (speed, r["kalman", rec], true_vehicle)


def test_nominal_vs_true_vehicle_negative_control(params):
    """Negative control of the bound's margin (above and tests/test_workflow.py's
    test_exact_truck_bound_beats_the_nominal_truck_drive_by_drive): the same road (seed 3),
    unladen, but the accelerations simulated by the NOMINAL truck (seed 11). Now ``kalman``
    has the exact model and ``kalman_true_vehicle`` (the data sheet) is the one 10 % off, so
    the gap must flip: guards that the bound wins because of the truck it is given and of
    nothing else (channels, noise level, seeds, filter: a protocol favoured by any of those
    would keep winning here). Measured band R kalman 0.9989 / 0.9988 vs kalman_true_vehicle
    0.9778 / 0.9561 (20 / 50 km/h): the mirror of the unladen 0.017 / 0.058 above; the same
    0.01 margin, at 50 km/h only (each record costs ~2.5 s through the pipeline)."""
    nominal = vehicle.nominal_parameters(params, 0.10, 11)
    resp, z = _responses(nominal, 3, (0.0,))
    resp = resp.isel(record=np.flatnonzero(resp["speed_kmh"].values == 50.0))
    assert resp.sizes["record"] == 1
    cfg = {"channels": ["accel_sprung_mps2"], "noise_to_signal": 0.01,
           "nominal": {"uncertainty": 0.10, "seed": 11}}
    recs = experiment.workflow_reconstructors("kalman", ["kalman", "kalman_true_vehicle"],
                                              vehicle_cfg=params, kalman_cfg=cfg)
    ds = experiment.reconstruct_scenario("kalman", resp, recs, true_vehicle=params)
    for rec in range(resp.sizes["record"]):
        r = {p: _r_band(ds["elevation_est_m"].sel(protocol=p).values[0, rec], z)
             for p in ("kalman", "kalman_true_vehicle")}
        speed = float(resp["speed_kmh"].values[rec])
        assert r["kalman"] > 0.99, (speed, r)     # its own truck: as good as the bound was above
        assert r["kalman_true_vehicle"] < r["kalman"] - 0.01, (speed, r)


# ---------------------------------------------------------------- varying speed (issue 12)
@pytest.mark.parametrize("antialias", ["zero_phase", "causal"])
@pytest.mark.parametrize("dx, speed", [(0.25, 30.0), (0.25, 67.3), (0.3, 45.0)])
def test_speed_bin_models_equal_discrete_model(params, dx, speed, antialias):
    """The bins' models (one eigendecomposition, _ModalFOH) equal discrete_model's (one
    matrix exponential per speed): measured 1e-15 - 4e-13 relative."""
    two = ("accel_sprung_mps2", "accel_front_axle_mps2")
    ks = KalmanSmoother(params, channels=two, antialias=antialias)
    F, G, H, var_e, i0, D, nv, nf = ks._bin_model(speed, dx)
    ref = discrete_model(ks.vehicle, two, speed, dx, antialias=antialias)
    for a, b in ((F, ref.F), (G, ref.G), (H, ref.H)):
        assert np.abs(a - b).max() <= 1e-11 * np.abs(b).max()
    assert (var_e, i0, D, nf) == (ref.q, ref.road_index, ref.delay_samples, ref.n_filter)


def test_constant_speed_array_equals_scalar_path(params, drives):
    """A constant speed array takes the time-varying (Joseph-form) filter; the scalar exact
    path (steady_state=False) freezes its gain once it changes by < 1e-12 relative. Measured
    max |difference| of the mean 4.0e-9 m at 20 km/h (profile rms 0.016 m; all of it the
    freeze: against the unfrozen kalman_smooth the difference is 1.1e-12 m) and 1.0e-12 m at
    47.33 km/h; std 1.3e-7 relative. Hence 2e-8 m / 1e-6 against the scalar path and
    1e-10 m against the unfrozen smoother."""
    for speed, sim in ((20.0, drives[0.0, 20.0]), (50.0, drives[0.0, 50.0])):
        u = sim["accel_sprung_mps2"]
        exact = KalmanSmoother(params, steady_state=False)
        m_s, s_s = exact.predict(u, speed, DX, return_std=True)
        ks = KalmanSmoother(params)
        m_v, s_v = ks.predict(u, np.full(u.size, speed), DX, return_std=True)
        assert ks.last_info["speed_models"] == 1
        assert ks.last_info["max_speed_quantisation_kmh"] == 0.0
        assert ks.last_info["gd_n0_m3"] == pytest.approx(exact.last_info["gd_n0_m3"], rel=1e-9)
        np.testing.assert_allclose(m_v, m_s, rtol=0, atol=2e-8)
        np.testing.assert_allclose(s_v, s_s, rtol=1e-6)
        np.testing.assert_allclose(ks.predict(u, np.full(u.size, speed), DX), m_v, atol=0)
        mdl = exact.model(speed, DX)
        info = ks.last_info
        scale = info["gd_n0_m3"] / kalman.GD_REF_M3
        y = u[:, None] - u.mean()
        ref = kalman_smooth(mdl.F, scale * mdl.q * np.outer(mdl.G, mdl.G), mdl.H,
                            np.diag(info["measurement_var_m2ps4"]), np.zeros(mdl.F.shape[0]),
                            scale * mdl.P0, y, rows=[mdl.road_index], freeze_tol=0)[:, 0]
        np.testing.assert_allclose(m_v, ref, rtol=0, atol=1e-10)


def test_time_varying_smoother_equals_batch_posterior():
    """tv_gains / tv_smooth / tv_smoothed_var with a different F and Q at every step (and a
    missing sample) against conditioning the joint Gaussian."""
    rng = np.random.default_rng(4)
    ns, N, m = 3, 12, 2
    Fs = np.stack([0.8 * np.linalg.qr(rng.standard_normal((ns, ns)))[0] for _ in range(3)])
    gs = rng.standard_normal((3, ns))
    Qs = np.einsum("bi,bj->bij", gs, gs) + 1e-3 * np.eye(ns)
    idx = rng.integers(0, 3, N - 1)
    H = rng.standard_normal((m, ns))
    R = np.diag([0.2, 0.4])
    P0 = 1.5 * np.eye(ns)
    y = rng.standard_normal((N, m))
    y[4, 1] = np.nan
    y[7] = np.nan
    # batch: s = T z, z = [s0, w0..w_N-2]
    Tm = np.zeros((N * ns, N * ns))
    for k in range(N):
        M = np.eye(ns)
        for j in range(k - 1, -1, -1):       # s_k = F_k-1 ... F_0 s_0 + ...
            Tm[k * ns:(k + 1) * ns, ns * (j + 1):ns * (j + 2)] = M
            M = M @ Fs[idx[j]]
        Tm[k * ns:(k + 1) * ns, :ns] = M
    Sz = scipy.linalg.block_diag(P0, *[Qs[i] for i in idx])
    Ps = Tm @ Sz @ Tm.T
    obs = np.isfinite(y.reshape(-1))
    Hb = np.kron(np.eye(N), H)[obs]
    Sy = Hb @ Ps @ Hb.T + np.kron(np.eye(N), R)[np.ix_(obs, obs)]
    Gb = np.linalg.solve(Sy, Hb @ Ps).T
    ref_mean = (Gb @ y.reshape(-1)[obs]).reshape(N, ns)
    ref_var = np.diag(Ps - Gb @ Hb @ Ps).reshape(N, ns)
    g = kalman.tv_gains(Fs, Qs, H, R, P0, ~np.isfinite(y), idx)
    np.testing.assert_allclose(kalman.tv_smooth(g, y), ref_mean, atol=1e-10)
    np.testing.assert_allclose(kalman.tv_smoothed_var(g), ref_var, atol=1e-10)
    # a batch of data vectors is smoothed column by column
    yb = np.stack([y, 2 * y], axis=-1)
    np.testing.assert_allclose(kalman.tv_smooth(g, yb)[..., 1], 2 * ref_mean, atol=1e-10)


def _varying_drive(params, seed, length_m=520.0):
    """A drive at 30-70 km/h (sinusoid in distance, period 260 m) over a class C road,
    logged in time at 200 Hz (zero-phase logger), positions from the logged speed, put on
    the 0.25 m grid with the speed as a channel. Returns accelerations, speed per station,
    true road at the stations."""
    x, z = road.synthesize_profile(length_m, DX, road.gd_n0("C"), seed)
    speed = 50.0 + 20.0 * np.sin(2 * np.pi * x / 260.0 + seed)
    truck = vehicle.assemble_lpp(params)
    d = vehicle.simulate_drive(x, z, truck, speed, log_rate_hz=200.0, antialias="zero_phase")
    dist = sampling.distance_from_speed(d["time_s"], d["speed_kmh"])
    grid, ch, _ = sampling.to_distance_grid(
        dist, {"a": d["accel_sprung_mps2"], "v": d["speed_kmh"]}, DX, start_m=0.0)
    return ch["a"], ch["v"], np.interp(grid, x, z)


def test_varying_speed_drive(params):
    """Exact truck, simulate_drive at 30-70 km/h, the 0.25 m grid from the logged speed.
    Measured band R (seeds 1, 2, 3): 0.9931 / 0.9941 / 0.9943 with the speed per station
    (0.1 km/h bins: 389-399 models; unrounded 0.9931 / 0.9940 / 0.9943; band-passed
    estimates differ by 0.24 / 0.14 / 0.15 % rms), against 0.576 / 0.499 / 0.466 for the same
    smoother at the mean speed (50.0 km/h). Floor 0.985."""
    u, v, true = _varying_drive(params, 1)
    assert v.min() < 31 and v.max() > 69
    ks = KalmanSmoother(params)
    est, std = ks.predict(u, v, DX, return_std=True)
    assert np.all(np.isfinite(est)) and np.all(std > 0)
    assert ks.last_info["max_speed_quantisation_kmh"] <= 0.05 + 1e-9
    assert ks.last_info["speed_models"] > 300
    r_var = _r_band(est, true)
    r_mean = _r_band(KalmanSmoother(params).predict(u, float(np.mean(v)), DX), true)
    assert r_var > 0.985, r_var
    assert r_var > r_mean + 0.2, (r_var, r_mean)
    # the 0.1 km/h bins against no rounding
    est0 = KalmanSmoother(params).predict(u, v, DX, speed_bin_kmh=0)
    bp, bp0 = assess.bandpass(est, DX, BAND), assess.bandpass(est0, DX, BAND)
    assert np.std(bp - bp0) < 0.005 * np.std(bp0)
    assert abs(_r_band(est0, true) - r_var) < 1e-3


def test_varying_speed_bad_inputs(params):
    ks = KalmanSmoother(params)
    u = np.random.default_rng(0).standard_normal(200)
    v = np.full(200, 40.0)
    for bad in (0.0, -1.0, np.nan, np.inf):
        w = v.copy()
        w[17] = bad
        with pytest.raises(ValueError, match="index 17"):
            ks.predict(u, w, DX)
        with pytest.raises(ValueError):
            ks.posterior_samples(u, w, DX, 2)
    with pytest.raises(ValueError, match="one value per sample"):
        ks.predict(u, v[:-1], DX)
    with pytest.raises(ValueError, match="one value per sample"):
        ks.predict(u, np.full((200, 1), 40.0), DX)
    with pytest.raises(ValueError):
        ks.posterior_samples(u, v, DX, 0)


# ---------------------------------------------------------------- posterior draws
def test_posterior_samples_match_smoothed_moments(params, class_c_road):
    """Sample mean -> smoothed mean and sample std -> marginal std, also across a gap of 8
    missing samples, varying speed. With n = 2000 draws the mean's error at a station is
    N(0, std^2 / n) and the std's relative error ~ N(0, 1 / (2 n)); over the 801 correlated
    stations the maximum stays below 4.5 standard errors (P(exceed) < 0.6 % for 801
    independent ones), so: max |mean - m| / std < 4.5 / sqrt(n) = 0.10 and
    max |s / std - 1| < 4.5 / sqrt(2 n) = 0.071 (measured 0.053 and 0.049)."""
    x, z = road.synthesize_profile(200.0, DX, road.gd_n0("C"), 3)
    speed = np.linspace(35.0, 55.0, x.size)
    truck = vehicle.assemble_lpp(params)
    d = vehicle.simulate_drive(x, z, truck, speed, log_rate_hz=200.0, antialias="zero_phase")
    grid, ch, _ = sampling.to_distance_grid(
        sampling.distance_from_speed(d["time_s"], d["speed_kmh"]),
        {"a": d["accel_sprung_mps2"], "v": d["speed_kmh"]}, DX, start_m=0.0)
    u = ch["a"].copy()
    u[400:408] = np.nan
    ks = KalmanSmoother(params, noise_to_signal=0.05)
    m, s = ks.predict(u, ch["v"], DX, return_std=True)
    n = 2000
    S = ks.posterior_samples(u, ch["v"], DX, n, seed=1)
    assert S.shape == (n, u.size) and np.all(np.isfinite(S))
    assert np.max(np.abs(S.mean(0) - m) / s) < 4.5 / math.sqrt(n)
    assert np.max(np.abs(S.std(0, ddof=1) / s - 1)) < 4.5 / math.sqrt(2 * n)
    assert s[404] > 1.05 * s[300]          # the 2 m gap is less certain: measured 1.10 x
    # deterministic per seed, chunking does not change the draws' distribution
    np.testing.assert_array_equal(ks.posterior_samples(u, ch["v"], DX, 3, seed=5),
                                  ks.posterior_samples(u, ch["v"], DX, 3, seed=5))
    # a scalar speed: the time-varying filter at that speed, same mean as predict
    S2 = KalmanSmoother(params).posterior_samples(ch["a"], 45.0, DX, 400, seed=2)
    m2, s2 = KalmanSmoother(params).predict(ch["a"], 45.0, DX, return_std=True)
    assert np.max(np.abs(S2.mean(0) - m2) / s2) < 4.5 / math.sqrt(400)


def test_iri_interval_and_class_probabilities():
    rng = np.random.default_rng(0)
    x, z = road.synthesize_profile(120.0, DX, road.gd_n0("C"), 8)
    S = z[None] + 1e-3 * rng.standard_normal((30, z.size))
    iv = kalman.iri_interval(S, DX, segment_m=40.0, level=0.8)
    draws = np.array([assess.iri(s, DX) for s in S])
    np.testing.assert_array_equal(iv["draws_iri_m_per_km"], draws)   # batch == assess.iri
    assert iv["iri_m_per_km"] == pytest.approx(np.median(draws))
    assert iv["iri_low_m_per_km"] == pytest.approx(np.quantile(draws, 0.1))
    assert iv["iri_high_m_per_km"] == pytest.approx(np.quantile(draws, 0.9))
    assert iv["iri_low_m_per_km"] <= iv["iri_m_per_km"] <= iv["iri_high_m_per_km"]
    seg = assess.iri(S[3], DX, segment_m=40.0)
    np.testing.assert_allclose(iv["draws_segments_iri_m_per_km"][3], seg["segments_iri_m_per_km"])
    np.testing.assert_allclose(iv["segment_end_m"], seg["segment_end_m"])
    assert iv["segments_low_m_per_km"].shape == seg["segments_iri_m_per_km"].shape
    assert "segments_iri_m_per_km" not in kalman.iri_interval(S, DX)
    for bad in (0.0, 1.0, 1.5):
        with pytest.raises(ValueError, match="level"):
            kalman.iri_interval(S, DX, level=bad)
    with pytest.raises(ValueError):
        kalman.iri_interval(np.full((2, 100), np.nan), DX)
    p = kalman.class_probabilities(S, DX)
    assert list(p) == list(road.ISO_CLASSES) and sum(p.values()) == pytest.approx(1.0)
    assert p[assess.classify_profile(z, DX)["iso_class"]] == 1.0
    mixed = np.concatenate([S[:10], 4.0 * S[10:]])       # 4x amplitude: 16x Gd, two classes up
    p = kalman.class_probabilities(mixed, DX, band_cpm=(0.05, 1.0), nperseg=128)
    assert sorted(v for v in p.values() if v) == pytest.approx([1 / 3, 2 / 3])


@pytest.mark.slow
def test_iri_interval_coverage_exact_model(params):
    """With the exact model the 90 % IRI interval covers the true IRI in ~90 % of drives.

    40 drives, each 100 m measured after a 60 m lead-in (the vehicle's start at rest is
    forgotten), road drawn from the smoother's own prior (class C AR(1), corner 1/(200 m)),
    the exact truck at a constant speed drawn from 30-70 km/h, plain sampling
    (antialias "none": simulate equals the model to < 1e-9), 5 % white noise; the smoother is
    told the level and the noise variance. 150 draws per drive: the interval between the
    empirical 5 % and 95 % quantiles of 150 draws covers ~0.888 on average. Binomial
    tolerance: at least 31 of 40 (P(fewer) = 0.5 % at p = 0.9, 1.1 % at 0.888); 50 m
    segments pooled (80): at least 63. No upper bound: 40 of 40 has probability 1.5 % even
    when calibrated. Measured: 37 / 40 whole, 70 / 80 segments, median interval width
    7.1 % of the IRI; the smoothed MEAN's IRI is 5 % low (median), the
    shrinkage the draws avoid (DESIGN, "Shrinkage")."""
    truck = vehicle.assemble_lpp(params)
    gd = road.gd_n0("C")
    phi, var_e, _ = road_process(gd, DX)
    lead, n = int(60 / DX), int(160 / DX) + 1
    hits, seg_hits, seg_n = 0, 0, 0
    for i in range(40):
        rng = np.random.default_rng(7000 + i)
        z = scipy.signal.lfilter([1.0], [1.0, -phi], rng.standard_normal(n) * math.sqrt(var_e))
        speed = float(rng.uniform(30.0, 70.0))
        sim = vehicle.simulate(np.arange(n) * DX, z, speed, truck, antialias="none")
        a = sim["accel_sprung_mps2"][lead:]
        rv = 0.05**2 * np.var(a)
        a = a + rng.standard_normal(a.size) * math.sqrt(rv)
        ks = KalmanSmoother(params, gd_n0_m3=gd, measurement_var_m2ps4=[rv], antialias="none")
        iv = kalman.iri_interval(ks.posterior_samples(a, speed, DX, 150, seed=i), DX,
                                 segment_m=50.0, level=0.9)
        true = assess.iri(z[lead:], DX, segment_m=50.0)
        hits += iv["iri_low_m_per_km"] <= true["iri_m_per_km"] <= iv["iri_high_m_per_km"]
        t = true["segments_iri_m_per_km"]
        seg_hits += int(np.sum((iv["segments_low_m_per_km"] <= t)
                               & (t <= iv["segments_high_m_per_km"])))
        seg_n += t.size
    assert seg_n == 80
    assert hits >= 31, hits
    assert seg_hits >= 63, seg_hits


# ---------------------------------------------------------------- conformal IRI calibration
#: 19 distinct scores E_i = max(log low - log y, log y - log high): 7 inside (<= 0), 12 outside.
_SCORES = [-0.30, 0.12, -0.05, 0.40, 0.01, -0.20, 0.07, 0.25, -0.11, 0.33, 0.02, -0.01, 0.18,
           0.09, -0.40, 0.50, 0.03, 0.60, -0.08]


def _intervals_with_scores(scores, seed=0):
    """(true, median, low, high) whose conformal scores are exactly ``scores``: inside for
    s <= 0 (symmetric in log), below ``low`` or above ``high`` (alternately) for s > 0."""
    rng = np.random.default_rng(seed)
    y = rng.uniform(2.0, 20.0, len(scores))
    lo, hi = np.empty_like(y), np.empty_like(y)
    for i, s in enumerate(scores):
        if s <= 0:
            lo[i], hi[i] = y[i] * math.exp(s), y[i] * math.exp(-s)
        elif i % 2:
            lo[i] = y[i] * math.exp(s)
            hi[i] = 1.5 * lo[i]
        else:
            hi[i] = y[i] * math.exp(-s)
            lo[i] = hi[i] / 1.5
    return y, np.sqrt(lo * hi), lo, hi


@pytest.mark.parametrize("level, k, expected", [(0.9, 18, 0.50), (0.8, 16, 0.33), (0.5, 10, 0.03)])
def test_conformal_widening_is_the_kth_smallest_score(level, k, expected):
    """n = 19: Q is the ceil(20 level)-th smallest score (0.9 -> 18th, not the largest)."""
    assert math.ceil((19 + 1) * level) == k
    y, m, lo, hi = _intervals_with_scores(_SCORES)
    cal = kalman.conformal_iri_calibration(y, m, lo, hi, level=level)
    assert cal["widening_log"] == pytest.approx(expected, abs=1e-12)
    assert cal["widening_factor"] == pytest.approx(math.exp(expected), rel=1e-12)
    assert cal["n_drives"] == 19 and cal["level"] == level and cal["guaranteed"] is True
    assert cal["posterior_coverage"] == pytest.approx(7 / 19)
    json.dumps(cal)                                  # the workflow writes it as JSON
    # the order of the drives does not matter
    p = np.random.default_rng(1).permutation(19)
    again = kalman.conformal_iri_calibration(y[p], m[p], lo[p], hi[p], level=level)
    assert again["widening_log"] == pytest.approx(expected, abs=1e-12)


def test_conformal_guarantee_needs_nine_drives_at_90_percent():
    scores = _SCORES[:9]
    for n, guaranteed in ((8, False), (9, True)):
        y, m, lo, hi = _intervals_with_scores(scores[:n])
        cal = kalman.conformal_iri_calibration(y, m, lo, hi, level=0.9)
        assert cal["guaranteed"] is guaranteed, n
        # n < 9: ceil((n + 1) 0.9) > n, Q falls back to the largest score; n = 9: the 9th
        assert cal["widening_log"] == pytest.approx(max(scores[:n]), abs=1e-12)
    y, m, lo, hi = _intervals_with_scores(scores[:1])
    assert kalman.conformal_iri_calibration(y, m, lo, hi)["guaranteed"] is False
    # intervals wider than needed: Q < 0, the factor shrinks them
    y, m, lo, hi = _intervals_with_scores([-0.3, -0.2, -0.25, -0.1, -0.15, -0.05, -0.35, -0.4, -0.45])
    cal = kalman.conformal_iri_calibration(y, m, lo, hi, level=0.9)
    assert cal["widening_log"] == pytest.approx(-0.05) and cal["widening_factor"] < 1


_GOOD = dict(true_iri=[5.0, 6.0, 7.0], median=[5.1, 5.9, 7.2], low=[4.9, 5.8, 7.0],
             high=[5.3, 6.1, 7.5])


@pytest.mark.parametrize("key, index, value", [
    ("true_iri", 1, float("nan")), ("median", 1, float("nan")), ("low", 1, float("nan")),
    ("high", 1, float("nan")), ("true_iri", 0, 0.0), ("true_iri", 0, -5.0), ("low", 2, 0.0),
    ("low", 2, 7.6),                                           # low > high
    ("true_iri", 2, float("inf")), ("median", 2, float("inf")),
])
def test_conformal_bad_values_raise(key, index, value):
    args = {k: list(v) for k, v in _GOOD.items()}
    args[key][index] = value
    with pytest.raises(ValueError):
        kalman.conformal_iri_calibration(**args)


def test_conformal_non_finite_interval_raises():
    """An infinite posterior bound would give an infinite factor, which
    roadpipe.reconstruction.store.kalman_iri_calibration_of refuses when it reads the file."""
    args = {k: list(v) for k, v in _GOOD.items()}
    args["low"][0] = args["high"][0] = float("inf")
    with pytest.raises(ValueError):
        kalman.conformal_iri_calibration(**args)


@pytest.mark.parametrize("bad", [
    dict(level=1.0), dict(level=0.0), dict(level=1.5), dict(level=float("nan")),
    dict(true_iri=[], median=[], low=[], high=[]), dict(true_iri=[5.0, 6.0]),
    dict(true_iri=[[5.0, 6.0, 7.0]], median=[[5.1, 5.9, 7.2]], low=[[4.9, 5.8, 7.0]],
         high=[[5.3, 6.1, 7.5]]),
])
def test_conformal_bad_level_or_shapes_raise(bad):
    with pytest.raises(ValueError):
        kalman.conformal_iri_calibration(**{**_GOOD, **bad})


@pytest.mark.parametrize("case", ["too_narrow", "too_wide"])
def test_conformal_coverage_monte_carlo(case):
    """2000 repetitions of 30 validation drives + 1 test drive, exchangeable: log true =
    log median + bias + noise, the posterior's half-width (log) drawn per drive. CQR: the
    calibrated coverage is in [0.9, 0.9 + 1/31] (continuous scores); tolerance 3 binomial
    standard errors (0.0067). too_narrow: bias 0.05, noise sd 0.08, half-width 0.005-0.02
    (posterior coverage ~0.1: the situation the calibration is for); too_wide: no bias, noise
    0.05, half-width 0.25-0.35 (posterior ~1.0, Q < 0 shrinks)."""
    reps, n, level = 2000, 30, 0.9
    bias, sd, hw = {"too_narrow": (0.05, 0.08, (0.005, 0.02)),
                    "too_wide": (0.0, 0.05, (0.25, 0.35))}[case]
    rng = np.random.default_rng(20240 + len(case))
    med = np.exp(rng.uniform(np.log(2.0), np.log(30.0), (reps, n + 1)))
    half = rng.uniform(*hw, (reps, n + 1))
    y = med * np.exp(bias + sd * rng.standard_normal((reps, n + 1)))
    lo, hi = med * np.exp(-half), med * np.exp(half)
    cal_hits = post_hits = 0
    factors = []
    for r in range(reps):
        cal = kalman.conformal_iri_calibration(y[r, :n], med[r, :n], lo[r, :n], hi[r, :n], level)
        assert cal["guaranteed"]
        factors.append(cal["widening_factor"])
        a, b = kalman.calibrated_iri_interval(med[r, n], lo[r, n], hi[r, n], cal)
        cal_hits += a <= y[r, n] <= b
        post_hits += lo[r, n] <= y[r, n] <= hi[r, n]
    cov, post = cal_hits / reps, post_hits / reps
    se = math.sqrt(level * (1 - level) / reps)
    assert level - 3 * se <= cov <= level + 1 / (n + 1) + 3 * se, cov
    if case == "too_narrow":
        assert post < 0.3, post
        assert np.median(factors) > 1.05
    else:
        assert post > 0.99, post
        assert np.median(factors) < 0.95


def test_calibrated_interval_contains_the_median():
    rng = np.random.default_rng(5)
    for _ in range(2000):
        lo = rng.uniform(1.0, 20.0)
        hi = lo * math.exp(rng.uniform(0.0, 0.5))
        med = rng.uniform(lo, hi)
        f = math.exp(rng.uniform(-1.0, 1.0))
        a, b = kalman.calibrated_iri_interval(med, lo, hi, {"widening_factor": f})
        assert isinstance(a, float) and isinstance(b, float)
        assert a <= med <= b, (med, lo, hi, f, a, b)
        if f >= 1:                       # widening: exactly (low / f, high f), contains [low, high]
            assert (a, b) == (lo / f, hi * f)
            assert a <= lo and hi <= b
    # a shrinking factor that would cross the median is clamped to it (4.9 / 0.5, 6.0 x 0.5)
    assert kalman.calibrated_iri_interval(5.0, 4.9, 6.0, {"widening_factor": 0.5}) == (5.0, 5.0)
    assert kalman.calibrated_iri_interval(5.0, 4.0, 6.0, {"widening_factor": 0.9}) == (4.0 / 0.9, 5.4)


def test_tyre_damping_left_to_the_noise():
    """A damped tyre (the passenger car's 29.2 N s/m) feeds the road velocity into the axle
    acceleration, which the zero-phase model leaves to the measurement noise: it used to be
    refused; the cost is negligible (measured band R 0.99957 at 40 km/h, module docstring)."""
    from roadpipe.physics import assess, road

    car = vehicle.load_parameters("passenger_car")
    assert car["front_axle"]["tyre_damping_nspm"] > 0
    x, z = road.synthesize_profile(512.0, 0.25, road.gd_n0("C"), 3)
    sim = vehicle.simulate(x, z, 40.0, vehicle.assemble_lpp(car), antialias="zero_phase")
    ch = ("accel_sprung_mps2", "accel_front_axle_mps2")
    u = np.column_stack([sim[c] for c in ch])
    est = KalmanSmoother(car, channels=ch).predict(u, 40.0, 0.25)
    r = assess.pearson_r(assess.bandpass(est, 0.25), assess.bandpass(sim["road_front_m"], 0.25))
    assert r >= 0.995, r
    v = np.linspace(35.0, 60.0, u.shape[0])       # the time-varying path takes it too
    assert np.all(np.isfinite(KalmanSmoother(car, channels=ch).predict(u, v, 0.25)))
