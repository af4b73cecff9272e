"""roadpipe.physics.realism: the independent simulator against vehicle.simulate_drive, the
nonlinear elements, enveloping, stops, and the sensor, GPS and logger models."""
import copy
import math
import time

import numpy as np
import pytest

from roadpipe.physics import realism as R
from roadpipe.physics import road
from roadpipe.physics import vehicle as V

ACC = ("accel_sprung_mps2", "accel_front_axle_mps2", "accel_rear_axle_mps2",
       "accel_pitch_radps2", "accel_seat_mps2")


def rel_rms(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))


@pytest.fixture(scope="module")
def params():
    return V.load_parameters()


@pytest.fixture(scope="module")
def road_c():
    return road.synthesize_profile(300.0, 0.25, road.gd_n0("C"), 3)


def stop_profile(t, v_kmh, t_stop, stand_s, ramp_s=4.0):
    """Speed [km/h]: v, ramp down to 0 at t_stop, stand, ramp up again."""
    s = np.full(t.size, float(v_kmh))
    down = (t > t_stop - ramp_s) & (t <= t_stop)
    s[down] = v_kmh * (t_stop - t[down]) / ramp_s
    s[(t > t_stop) & (t <= t_stop + stand_s)] = 0.0
    up = (t > t_stop + stand_s) & (t <= t_stop + stand_s + ramp_s)
    s[up] = v_kmh * (t[up] - t_stop - stand_s) / ramp_s
    return s


# ---------------------------------------------------------------- the reference check

@pytest.mark.parametrize("speed", ["constant", "varying"])
def test_linear_drive_matches_vehicle_simulate_drive(params, road_c, speed):
    """With linear dampers, point contact and no forces the two simulators (different
    kinematics, discretisation and filtering code) agree to 1e-3 rms of every channel."""
    x, z = road_c
    truck = R.true_vehicle(params, np.random.default_rng(1), cog_shift_m=0.3)
    kmh = 40.0 if speed == "constant" else 25.0 + 30.0 * x / x[-1]
    ref = V.simulate_drive(x, z, V.assemble_lpp(truck, 0.3), kmh)
    out = R.simulate_logged_drive(x, z, truck, 0.3, ref["time_s"], ref["speed_kmh"])
    assert np.max(np.abs(out["distance_m"] - ref["distance_m"])) < 1e-5
    for key in ACC:
        assert rel_rms(out[key], ref[key]) < 1e-3, key
    np.testing.assert_allclose(out["road_front_m"], ref["road_front_m"], atol=1e-6)
    np.testing.assert_allclose(out["road_rear_m"], ref["road_rear_m"], atol=1e-6)


def test_operator_splitting_matches_an_exact_linear_truck(params, road_c):
    """A damper law that is linear with slope q c (knee at ~0) goes through the explicit
    correction loop; it must reproduce the reference simulation of a truck whose dampers
    are q c (first order in h: 0.2-0.6 % at 2 kHz)."""
    x, z = road_c
    q = 0.5
    soft = copy.deepcopy(params)
    for blk in ("front_axle", "rear_axle"):
        soft[blk]["suspension_damping_nspm"] *= q
    ref = V.simulate_drive(x, z, V.assemble_lpp(soft, 0.2), 40.0)
    out = R.simulate_logged_drive(x, z, params, 0.2, ref["time_s"], ref["speed_kmh"],
                                  dampers=R.DamperLaw(1.0, 1e-12, q))
    for key in ACC[:3]:
        assert rel_rms(out[key], ref[key]) < 0.015, key


def test_asymmetric_dampers(params, road_c):
    x, z = road_c
    t = np.arange(0, 20, 1 / 200)
    s = np.full(t.size, 40.0)
    lin = R.simulate_logged_drive(x, z, params, 0.0, t, s)
    one = R.simulate_logged_drive(x, z, params, 0.0, t, s, dampers=R.DamperLaw(1.0))
    for key in ACC:
        np.testing.assert_array_equal(one[key], lin[key])
    asym = R.simulate_logged_drive(x, z, params, 0.0, t, s, dampers={
        "front_suspension": R.DamperLaw(3.0, 0.15, 0.4), "rear_suspension": R.DamperLaw(2.0)})
    assert rel_rms(asym["accel_front_axle_mps2"], lin["accel_front_axle_mps2"]) > 0.05
    assert rel_rms(asym["accel_sprung_mps2"], lin["accel_sprung_mps2"]) > 0.02
    assert asym["attrs"]["dampers"]["front_suspension"]["rebound_ratio"] == 3.0
    assert 0 < asym["attrs"]["damper_step_figure"] < 0.01


def test_damper_law():
    law = R.DamperLaw(3.0, 0.1, 0.25)
    c_reb, c_comp = law.coefficients(40e3)
    assert (c_reb + c_comp) / 2 == pytest.approx(40e3)
    assert c_reb / c_comp == pytest.approx(3.0)
    f = R.damper_force(law, 40e3, [0.05, -0.05, 0.3, -0.3])
    assert f[0] == pytest.approx(c_reb * 0.05) and f[1] == pytest.approx(-c_comp * 0.05)
    assert f[2] == pytest.approx(c_reb * (0.1 + 0.25 * 0.2))
    assert f[3] == pytest.approx(-c_comp * (0.1 + 0.25 * 0.2))
    assert R.DamperLaw().is_linear and not law.is_linear
    with pytest.raises(ValueError):
        R.DamperLaw(0.0)


def test_tyre_liftoff_on_a_very_rough_road(params):
    x, z = road.synthesize_profile(200.0, 0.25, road.gd_n0("F"), 4)
    t = np.arange(0, 15, 1 / 200)
    s = np.full(t.size, 40.0)
    lin = R.simulate_logged_drive(x, z, params, 0.0, t, s)
    lo = R.simulate_logged_drive(x, z, params, 0.0, t, s, tyre_liftoff=True)
    assert lo["attrs"]["liftoff_fraction"] > 0.01
    assert all(np.all(np.isfinite(lo[k])) for k in ACC)
    assert rel_rms(lo["accel_front_axle_mps2"], lin["accel_front_axle_mps2"]) > 0.02
    smooth = R.simulate_logged_drive(x, z * 0.01, params, 0.0, t, s, tyre_liftoff=True)
    assert smooth["attrs"]["liftoff_fraction"] == 0.0


# ---------------------------------------------------------------- enveloping

@pytest.mark.parametrize("window", ["cosine", "uniform"])
def test_envelope_removes_short_waves_only(window):
    x = np.arange(0, 200, 0.05)
    for wavelength, lo, hi in ((0.3, 0.0, 0.1), (20.0, 0.99, 1.0)):
        z = 0.01 * np.sin(2 * np.pi * x / wavelength)
        xe, ze = R.envelope_road(x, z, 0.6, window=window)
        inner = (xe > 10) & (xe < 190)
        gain = np.max(np.abs(ze[inner])) / 0.01
        assert lo <= gain <= hi + 1e-9, (wavelength, gain)
        # zero phase: the long wave is not shifted
        if wavelength > 1:
            np.testing.assert_allclose(ze[inner], np.interp(xe[inner], x, z), atol=2e-4)


def test_footprint_in_the_drive(params):
    x = np.arange(0, 300, 0.05)
    z = 0.005 * np.sin(2 * np.pi * x / 0.4) + 0.02 * np.sin(2 * np.pi * x / 25.0)
    t = np.arange(0, 20, 1 / 200)
    s = np.full(t.size, 20.0)
    point = R.simulate_logged_drive(x, z, params, 0.0, t, s)
    tyre = R.simulate_logged_drive(x, z, params, 0.0, t, s, footprint_m=0.6)
    ax = "accel_front_axle_mps2"
    assert np.std(tyre[ax]) < 0.5 * np.std(point[ax])
    np.testing.assert_array_equal(tyre["road_front_m"], point["road_front_m"])  # truth kept
    assert tyre["attrs"]["footprint_m"] == 0.6


# ---------------------------------------------------------------- kinematics

def test_stop_gives_quiet_finite_accelerations(params, road_c):
    """Standing 10 s: the body rings down on its springs (bounce damping ~3 %: a time
    constant of ~6 s) and nothing excites it."""
    x, z = road_c
    t = np.arange(0, 40, 1 / 200)
    s = stop_profile(t, 30.0, 15.0, 10.0)
    for kw in ({}, {"dampers": R.DamperLaw(2.0, 0.1, 0.5), "tyre_liftoff": True}):
        out = R.simulate_logged_drive(x, z, params, 0.2, t, s, **kw)
        assert all(np.all(np.isfinite(out[k])) for k in ACC)
        standing = (t > 15.0) & (t <= 25.0)
        assert np.ptp(out["distance_m"][standing]) < 1e-9
        early, late = (t > 15.0) & (t <= 17.0), (t > 23.0) & (t <= 25.0)
        driving = t < 10.0
        for key in ("accel_sprung_mps2", "accel_front_axle_mps2"):
            assert np.std(out[key][late]) < 0.15 * np.std(out[key][driving]), key
            assert np.std(out[key][late]) < 0.5 * np.std(out[key][early]), key
        np.testing.assert_allclose(out["speed_kmh"], s)
    crawl = R.simulate_logged_drive(x, z, params, 0.0, t, np.full(t.size, 0.5))
    assert crawl["distance_m"][-1] == pytest.approx(0.5 / 3.6 * t[-1])


def test_bad_drives_refused(params, road_c):
    x, z = road_c
    t = np.arange(0, 40, 1 / 200)
    with pytest.raises(ValueError, match="beyond the road"):
        R.simulate_logged_drive(x, z, params, 0.0, t, np.full(t.size, 60.0))
    with pytest.raises(ValueError, match=">= 0"):
        R.simulate_logged_drive(x, z, params, 0.0, t, np.full(t.size, -1.0))
    with pytest.raises(ValueError, match="step too long"):
        R.simulate_logged_drive(x, z, params, 0.0, t[:400], np.full(400, 20.0),
                                internal_rate_hz=200.0, tyre_liftoff=True)


def test_forces_reproduce_with_the_seed(params, road_c):
    x, z = road_c
    t = np.arange(0, 10, 1 / 200)
    s = stop_profile(t, 30.0, 5.0, 2.0, ramp_s=2.0)
    a = R.simulate_logged_drive(x, z, params, 0.0, t, s, extraneous_forces=True, seed=3)
    b = R.simulate_logged_drive(x, z, params, 0.0, t, s, extraneous_forces=True, seed=3)
    c = R.simulate_logged_drive(x, z, params, 0.0, t, s, extraneous_forces=True, seed=4)
    for key in ACC:
        np.testing.assert_array_equal(a[key], b[key])
    assert rel_rms(c["accel_sprung_mps2"], a["accel_sprung_mps2"]) > 0.01
    assert a["attrs"]["force_levels"]["tyre_rolling_radius_m"] == 1.0


@pytest.mark.slow
def test_one_km_drive_is_fast(params):
    x, z = road.synthesize_profile(1100.0, 0.25, road.gd_n0("C"), 5)
    t = np.arange(0, 80, 1 / 200)
    s = 30.0 + 15.0 * (1 - np.cos(2 * np.pi * t / 80))
    R.simulate_logged_drive(x, z, params, 0.0, t[:200], s[:200])          # warm
    start = time.perf_counter()
    R.simulate_logged_drive(x, z, params, 0.3, t, s)
    linear_s = time.perf_counter() - start
    start = time.perf_counter()
    R.simulate_logged_drive(x, z, params, 0.3, t, s, dampers=R.DamperLaw(2.0, 0.1, 0.4),
                            tyre_liftoff=True, footprint_m=0.6, extraneous_forces=True, seed=1)
    full_s = time.perf_counter() - start
    assert linear_s < 3.0 and full_s < 10.0, (linear_s, full_s)


# ---------------------------------------------------------------- the drive's truck

def test_true_vehicle(params):
    rng = np.random.default_rng(0)
    a = R.true_vehicle(params, rng)
    V.validate_parameters(a)
    for blk, key in R.SPREAD_PATHS:
        if float(params[blk].get(key, 0.0)):
            assert 0.9 <= a[blk][key] / params[blk][key] <= 1.1
    assert a["geometry"] == params["geometry"]
    b = R.true_vehicle(params, np.random.default_rng(0))
    assert a == b
    g = R.true_vehicle(params, np.random.default_rng(0), spread=0.0, cog_shift_m=0.2,
                       wheelbase_scale=1.1, inertia_factor=1.3, driver_mass_kg=95.0,
                       seat_scale=1.5)
    geo, geo0 = g["geometry"], params["geometry"]
    assert geo["front_axle_m"] == pytest.approx(3.7 * 1.1 - 0.2)       # c.o.g. forwards
    assert geo["rear_axle_m"] == pytest.approx(1.8 * 1.1 + 0.2)
    assert geo["seat_m"] == pytest.approx(geo0["seat_m"] - 0.2)
    assert g["body"]["pitch_inertia_kgm2"] == pytest.approx(263160.0 * 1.3)
    assert sum(g["driver"]["masses_kg"]) == pytest.approx(52.5 * 95 / 70)
    k0, _ = V.seat_cushion(g)
    k0_ref, _ = V.seat_cushion(params)
    assert k0 > 1.5 * k0_ref                   # heavier driver and harder seat
    assert g["body"]["sprung_mass_kg"] == params["body"]["sprung_mass_kg"]
    heavy = R.true_vehicle(params, rng, driver_mass_kg=150.0)   # beyond the seat table:
    assert V.seat_preload_note(heavy)                            # its end values, said
    with pytest.raises(ValueError):
        R.true_vehicle(params, rng, cog_shift_m=-2.0)
    assert params == V.load_parameters()                               # not modified


# ---------------------------------------------------------------- sensors

def test_sensor_errors():
    rng = np.random.default_rng(1)
    fs, n = 200.0, 2 ** 16
    a = np.sin(2 * np.pi * 2.0 * np.arange(n) / fs)
    np.testing.assert_allclose(R.sensor_errors(a, fs, rng, bias=0.1, gain=1.02),
                               1.02 * a + 0.1)
    w = R.sensor_errors(np.zeros(n), fs, rng, white_rms=0.05)
    assert np.std(w) == pytest.approx(0.05, rel=0.02)
    p = R.sensor_errors(np.zeros(n), fs, rng, coloured_rms=0.03)
    assert np.sqrt(np.mean(p ** 2)) == pytest.approx(0.03, rel=1e-9)
    f = np.fft.rfftfreq(n, 1 / fs)
    P = np.abs(np.fft.rfft(p)) ** 2
    lo, hi = (f > 0.1) & (f < 1.0), (f > 10) & (f < 100)
    ratio = P[lo].mean() / P[hi].mean()                   # 1/f: 100 between the bands
    assert 50 < ratio < 200
    r = R.sensor_errors(np.zeros(n), fs, rng, coloured_rms=0.02, coloured_kind="ar1",
                        corner_hz=0.5)
    lag = int(fs / (2 * np.pi * 0.5))                     # one correlation time
    rho = np.corrcoef(r[:-lag], r[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1), abs=0.1)
    with pytest.raises(ValueError):
        R.sensor_errors(a, fs, rng, coloured_rms=0.1, coloured_kind="brown")


# ---------------------------------------------------------------- plan, GPS, logger

def test_wgs84_map_is_metric_and_invertible():
    rng = np.random.default_rng(2)
    cl = R.road_centreline(10_000.0, rng, spacing_m=1.0, heading_deg=30.0)
    for origin in (R.DEFAULT_ORIGIN_DEG, (0.0, 10.0), (60.0, -3.0)):
        lat, lon = R.local_to_wgs84(cl["east_m"], cl["north_m"], origin)
        e, nn = R.wgs84_to_local(lat, lon, origin)
        np.testing.assert_allclose(e, cl["east_m"], atol=1e-6)
        np.testing.assert_allclose(nn, cl["north_m"], atol=1e-6)
        # the ellipsoid's own metric, step by step
        phi, lam = np.radians(lat), np.radians(lon)
        mid = 0.5 * (phi[1:] + phi[:-1])
        e2 = R.WGS84_F * (2 - R.WGS84_F)
        w = 1 - e2 * np.sin(mid) ** 2
        M, N = R.WGS84_A_M * (1 - e2) / w ** 1.5, R.WGS84_A_M / np.sqrt(w)   # meridional, prime vertical
        ds = np.hypot(M * np.diff(phi), N * np.cos(0.5 * (phi[1:] + phi[:-1])) * np.diff(lam))
        assert abs(ds.sum() / 10_000.0 - 1) < 1e-4, origin
    assert np.all(np.abs(np.diff(cl["heading_rad"])) < 0.01)           # smooth heading


def drive_for_gps(params):
    x, z = road.synthesize_profile(1200.0, 0.25, road.gd_n0("B"), 7)
    t = np.arange(0, 90, 1 / 200)
    s = stop_profile(t, 40.0, 40.0, 5.0)
    return R.simulate_logged_drive(x, z, params, 0.0, t, s), x


def test_gps_fixes(params):
    drive, x = drive_for_gps(params)
    rng = np.random.default_rng(3)
    cl = R.road_centreline(x[-1] + 10, rng)
    fx = R.gps_fixes(drive["time_s"], drive["distance_m"], drive["speed_kmh"], cl, rng,
                     rate_hz=5.0, sigma_m=3.0, tau_s=20.0, dropouts=[(30.0, 1.5)],
                     speed_noise_mps=0.05, speed_bias=0.01)
    assert np.allclose(np.diff(fx["time_s"]), 0.2)
    gap = (fx["time_s"] >= 30.0) & (fx["time_s"] < 31.5)
    assert gap.sum() == 8 and np.all(np.isnan(fx["lat"][gap]))
    assert np.all(np.isnan(fx["speed_kmh"][gap])) and np.all(np.isfinite(fx["lat"][~gap]))
    err = np.hypot(fx["east_m"] - fx["true_east_m"], fx["north_m"] - fx["true_north_m"])[~gap]
    assert 0.5 < np.sqrt(np.mean(err ** 2)) / math.sqrt(2) < 2.0 * 3.0
    de = np.diff((fx["east_m"] - fx["true_east_m"])[~gap][:100])
    assert np.std(de) < 1.0                              # correlated, not white at 3 m
    v_true = np.interp(fx["time_s"], drive["time_s"], drive["speed_kmh"])
    moving = ~gap & (v_true > 20)
    assert np.median(fx["speed_kmh"][moving] / v_true[moving]) == pytest.approx(1.01, abs=0.003)
    assert np.all(fx["speed_kmh"][~gap] >= 0)
    np.testing.assert_allclose(R.odometer_speed([36.0, 0.0], -0.01), [35.64, 0.0])


def test_logger_file_reads_back(params, tmp_path):
    from roadpipe.reconstruction import logger, readers

    drive, x = drive_for_gps(params)
    rng = np.random.default_rng(4)
    cl = R.road_centreline(x[-1] + 10, rng)
    fx = R.gps_fixes(drive["time_s"], drive["distance_m"], drive["speed_kmh"], cl, rng,
                     rate_hz=1.0, dropouts=[(50.0, 1.0)])
    meas = {k: R.sensor_errors(drive[k], 200.0, rng, white_rms=0.01, bias=0.02)
            for k in R.LOGGER_CHANNELS}
    rows = R.logger_rows(drive, fx, accel=meas)
    assert list(rows) == ["time_s", "speed_kmh", "lat", "lon", *R.LOGGER_CHANNELS]
    assert np.isfinite(rows["speed_kmh"]).sum() == np.isfinite(fx["speed_kmh"]).sum()
    path = R.write_logger_csv(tmp_path / "drive.csv", rows)
    rec = logger.read_logger(path)
    assert rec.distance_m[-1] == pytest.approx(drive["distance_m"][-1], rel=0.02)
    assert np.isfinite(rec.lat).sum() > 0.9 * rec.lat.size
    rec2 = readers.read_record(path, ["accel_sprung_mps2"], per_sample_speed=True)
    assert rec2 is not None
    odo = R.logger_rows(drive, accel=meas, speed_kmh=R.odometer_speed(drive["speed_kmh"],
                                                                      0.005))
    assert np.all(np.isfinite(odo["speed_kmh"])) and "lat" not in odo


def test_concatenated_road():
    x, za = road.synthesize_profile(2000.0, 0.25, road.gd_n0("B"), 1)
    _, zb = road.synthesize_profile(2000.0, 0.25, road.gd_n0("D"), 2)
    z = R.concatenated_road(x, za, zb, 1000.0, fade_m=50.0)
    np.testing.assert_array_equal(z[x < 975], za[x < 975])
    np.testing.assert_array_equal(z[x > 1025], zb[x > 1025])
    step = R.concatenated_road(x, za, zb, 1000.0, fade_m=0.0)
    assert step[x < 1000].std() < 0.5 * step[x >= 1000].std()
