"""roadpipe.physics.sampling: time-logged records onto the models' distance grid, zero phase."""
import numpy as np
import pytest

from roadpipe.physics import sampling
from roadpipe.physics import road
from roadpipe.physics import vehicle as V

DX = 0.25
FC = V.ANTIALIAS_CUTOFF_FRACTION / DX  # 1.6 cycles/m
LOG_HZ = 200.0


def _gain(n_cpm):
    """|H|^2 of the 8th-order Butterworth at FC applied forwards and backwards (analogue)."""
    return 1.0 / (1.0 + (n_cpm / FC) ** (2 * V.ANTIALIAS_ORDER))


def _fit(grid, y, n_cpm, margin_m=10.0):
    """Amplitude and delay [m] of the sinusoid sin(2 pi n x) in y, away from the ends."""
    keep = (grid > grid[0] + margin_m) & (grid < grid[-1] - margin_m)
    w = 2 * np.pi * n_cpm * grid[keep]
    (s, c), *_ = np.linalg.lstsq(np.column_stack([np.sin(w), np.cos(w)]), y[keep], rcond=None)
    # y = A sin(2 pi n (x - d)) = A cos(2 pi n d) sin(w) - A sin(2 pi n d) cos(w)
    return float(np.hypot(s, c)), float(-np.arctan2(c, s) / (2 * np.pi * n_cpm))


def _varying_drive(duration_s=60.0):
    """200 Hz log at 40 km/h +- 30 %: steps 0.039-0.072 m in distance."""
    t = np.arange(0.0, duration_s, 1.0 / LOG_HZ)
    v = 40.0 * (1 + 0.3 * np.sin(2 * np.pi * t / duration_s))
    return t, v


def test_distance_from_speed_trapezoid_and_stop():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    v = np.array([36.0, 36.0, 0.0, 0.0, 72.0])  # 10 m/s, a stop, 20 m/s
    x = sampling.distance_from_speed(t, v, start_m=5.0)
    np.testing.assert_allclose(x, [5.0, 15.0, 20.0, 20.0, 30.0])
    np.testing.assert_allclose(sampling.distance_from_speed(t, 36.0), 10.0 * t)


def test_sensor_delay_sign():
    t = np.arange(5) * 0.1
    np.testing.assert_allclose(sampling.apply_sensor_delay(t, 0.05), t - 0.05)
    # the drive's position at the corrected times: back by delay x speed, also before the start
    x = sampling.distance_from_speed(t, 36.0)
    np.testing.assert_allclose(sampling.positions_at(t, x, sampling.apply_sensor_delay(t, 0.05)),
                               x - 0.5, atol=1e-12)


@pytest.mark.parametrize("n_cpm", [0.2, 1.0])
def test_sinusoid_logged_in_time_comes_back_without_delay(n_cpm):
    """A road-fixed sinusoid logged at 200 Hz at a varying speed, onto the 0.25 m grid.

    Delay: zero-phase filtering has none; the tolerance 1 mm (1/250 of a sample) allows the
    cubic-spline interpolation error (measured 3e-9 m). Amplitude: the filter's squared
    Butterworth gain (1 - 5e-4 at 1 cycle/m), within 1e-3 for the discretised filter and the
    interpolation (measured within 7e-5). The causal filter, for contrast, lags by ~2 samples.
    """
    t, v = _varying_drive()
    x = sampling.distance_from_speed(t, v)
    a = np.sin(2 * np.pi * n_cpm * x)
    grid, out, note = sampling.to_distance_grid(x, {"a": a}, DX, start_m=0.0)
    np.testing.assert_allclose(np.diff(grid), DX)
    assert grid[0] == 0.0 and grid[-1] <= x[-1]
    amp, delay = _fit(grid, out["a"], n_cpm)
    assert abs(delay) < 1e-3, delay
    assert abs(amp - _gain(n_cpm)) < 1e-3, amp
    assert "zero-phase" in note and "0.05 m" in note  # fine grid dx/5 (median step 0.056 m)
    if n_cpm == 0.2:  # wavelength 5 m: the causal delay is unambiguous
        _, out_c, note_c = sampling.to_distance_grid(x, {"a": a}, DX, start_m=0.0,
                                                    antialias="causal")
        _, delay_c = _fit(grid, out_c["a"], n_cpm)
        assert 0.4 < delay_c < 0.6 and "causal" in note_c, delay_c


def test_time_logged_simulation_matches_distance_sampled_one():
    """One drive, logged twice: at 200 Hz (dx/4 at 45 km/h) and resampled here, or sampled
    directly at 0.25 m by the simulator. The road is piecewise linear on the 0.25 m knots so
    both simulations see the same road; both use the zero-phase logger.

    Tolerance: relative RMS error 1 % (measured 4e-5 sprung, 8e-4 front axle, 2e-5 torso);
    the causal resampling of the same record differs by 1.7-3.2 %, so 1 % detects a delay.
    """
    lpp = V.assemble_lpp()
    speed, m = 45.0, 4
    xc, zc = road.synthesize_profile(256.0, DX, road.gd_n0("C"), 11)
    xf = np.arange(0.0, xc[-1] + 1e-9, DX / m)
    zf = np.interp(xf, xc, zc)
    coarse = V.simulate(xc, zc, speed, lpp, antialias="zero_phase")
    fine = V.simulate(xf, zf, speed, lpp, antialias="zero_phase")
    assert fine["attrs"]["output_rate_hz"] == pytest.approx(LOG_HZ)
    names = ["accel_sprung_mps2", "accel_front_axle_mps2", "accel_torso_mps2"]
    pos = sampling.distance_from_speed(fine["time_s"], np.full(xf.size, speed))
    grid, out, _ = sampling.to_distance_grid(pos, {k: fine[k] for k in names}, DX, start_m=0.0)
    np.testing.assert_allclose(grid, xc[:grid.size], atol=1e-9)
    keep = (grid > 20.0) & (grid < grid[-1] - 20.0)  # away from the filters' end effects
    for k in names:
        ref = coarse[k][:grid.size][keep]
        err = np.sqrt(np.mean((out[k][keep] - ref) ** 2) / np.mean(ref ** 2))
        assert err < 0.01, (k, err)
    _, causal, _ = sampling.to_distance_grid(pos, {k: fine[k] for k in names}, DX, start_m=0.0,
                                            antialias="causal")
    ref = coarse["accel_sprung_mps2"][:grid.size][keep]
    err = np.sqrt(np.mean((causal["accel_sprung_mps2"][keep] - ref) ** 2) / np.mean(ref ** 2))
    assert err > 0.01, err


def test_simulate_drive_log_matches_distance_sampled_one():
    """The generalisation set's path: ``vehicle.simulate_drive`` logs at 200 Hz in time
    (time_s, speed_kmh); distance_from_speed + to_distance_grid(start_m=0) give the records
    ``vehicle.simulate`` samples at 0.25 m (constant 40 km/h, zero-phase logger in both).

    Tolerances: positions within 1e-6 m of the simulator's exact x(t) (measured 1e-11 m at
    constant speed, 4e-6 m at 40 km/h +- 30 %, where the speed is linear in distance, not in
    time); accelerations within 1 % relative RMS (measured 3e-5 sprung, 5e-4 front axle).
    """
    lpp = V.assemble_lpp()
    xc, zc = road.synthesize_profile(256.0, DX, road.gd_n0("C"), 11)
    coarse = V.simulate(xc, zc, 40.0, lpp, antialias="zero_phase")
    log = V.simulate_drive(xc, zc, lpp, 40.0, log_rate_hz=LOG_HZ, antialias="zero_phase")
    pos = sampling.distance_from_speed(log["time_s"], log["speed_kmh"])
    np.testing.assert_allclose(pos, log["distance_m"], atol=1e-6)
    names = ["accel_sprung_mps2", "accel_front_axle_mps2", "accel_torso_mps2"]
    grid, out, _ = sampling.to_distance_grid(pos, {k: log[k] for k in names}, DX, start_m=0.0)
    keep = (grid > 20.0) & (grid < grid[-1] - 20.0)
    for k in names:
        ref = coarse[k][:grid.size][keep]
        err = np.sqrt(np.mean((out[k][keep] - ref) ** 2) / np.mean(ref ** 2))
        assert err < 0.01, (k, err)
    v = 40.0 * (1 + 0.3 * np.sin(2 * np.pi * xc / xc[-1]))
    log = V.simulate_drive(xc, zc, lpp, v, log_rate_hz=LOG_HZ, antialias="zero_phase")
    pos = sampling.distance_from_speed(log["time_s"], log["speed_kmh"])
    np.testing.assert_allclose(pos, log["distance_m"], atol=1e-4)


def test_stops_are_merged():
    """Two 3 s stops in the drive: the samples at one position are averaged, the grid is the
    same as without the stops and the sinusoid is unchanged (same tolerances as above)."""
    t = np.arange(0.0, 40.0, 1.0 / LOG_HZ)
    v = np.full(t.size, 30.0)
    v[(t > 10) & (t < 13)] = 0.0
    v[(t > 25) & (t < 28)] = 0.0
    x = sampling.distance_from_speed(t, v)
    assert (np.diff(x) == 0).sum() > 1000
    n = 0.2
    a = np.sin(2 * np.pi * n * x)
    grid, out, note = sampling.to_distance_grid(x, {"a": a}, DX)
    assert note.startswith("merged") and "stops" in note and "averaging" in note
    amp, delay = _fit(grid, out["a"], n)
    assert abs(delay) < 1e-3 and abs(amp - _gain(n)) < 1e-3, (amp, delay)
    # the stop's samples are averaged: a record constant in time at the stop gives its mean
    wobble = a + np.where(v == 0, np.sin(2 * np.pi * 5.0 * t), 0.0)  # idling vibration
    _, out2, _ = sampling.to_distance_grid(x, {"a": wobble}, DX)
    assert np.max(np.abs(out2["a"] - out["a"])) < 0.05


def test_on_grid_unchanged_and_coarse_interpolated():
    x = 0.5 + DX * np.arange(400)
    a = np.sin(2 * np.pi * 0.1 * x)
    grid, out, note = sampling.to_distance_grid(x, {"a": a}, DX)
    assert note is None and np.array_equal(grid, x) and np.array_equal(out["a"], a)
    grid, out, note = sampling.to_distance_grid(x + 0.1, {"a": a}, DX, start_m=0.0)  # off grid
    assert grid[0] == 0.75 and "interpolation only" in note
    np.testing.assert_allclose(out["a"], np.interp(grid, x + 0.1, a))
    xc = 0.5 * np.arange(200)
    grid, out, note = sampling.to_distance_grid(xc, {"a": np.sin(2 * np.pi * 0.1 * xc)}, DX)
    assert grid.size == 2 * 199 + 1 and "interpolation only" in note and "1 m" in note


@pytest.mark.parametrize("call, message", [
    (lambda: sampling.distance_from_speed([0, 1, 1], [10, 10, 10]), "increase strictly"),
    (lambda: sampling.distance_from_speed([0, 1, 2], [10, -1, 10]), ">= 0"),
    (lambda: sampling.distance_from_speed([0, 1, 2], [10, np.nan, 10]), "NaN"),
    (lambda: sampling.distance_from_speed([0, 1, 2], [10, 10]), "samples"),
    (lambda: sampling.distance_from_speed([0.0], [10.0]), "at least 2"),
    (lambda: sampling.apply_sensor_delay([0, 1], -0.1), ">= 0"),
    (lambda: sampling.apply_sensor_delay([0, 1], np.nan), ">= 0"),
    (lambda: sampling.to_distance_grid([0, 1, 0.5], {"a": [0, 0, 0]}, DX), "decreases"),
    (lambda: sampling.to_distance_grid([0, 1, 2], {"a": [0, 0]}, DX), "samples"),
    (lambda: sampling.to_distance_grid([0, 1, 2], {"a": [0, np.inf, 0]}, DX), "NaN/inf"),
    (lambda: sampling.to_distance_grid([0, 1, 2], {"a": [0, 0, 0]}, 0.0), "dx_m"),
    (lambda: sampling.to_distance_grid([0, 1, 2], {"a": [0, 0, 0]}, DX, antialias="x"), "antialias"),
    (lambda: sampling.to_distance_grid([1, 1, 1], {"a": [0, 0, 0]}, DX), "2 distinct"),
    (lambda: sampling.to_distance_grid([0.1, 0.2], {"a": [0, 0]}, DX, start_m=0.0), "no grid point"),
])
def test_bad_inputs_raise_one_clear_valueerror(call, message):
    with pytest.raises(ValueError, match=message) as exc:
        call()
    assert len(str(exc.value).splitlines()) == 1


def test_linear_channels_skip_the_spline_and_filter():
    """linear=("speed_kmh",): the speed linearly interpolated from the merged positions (no
    overshoot below 0 at a stop), the accelerations as without it; an unknown name refused."""
    x = np.concatenate([np.linspace(0.0, 50.0, 1001), np.full(20, 50.0), np.linspace(50.05, 100.0, 1000)])
    v = np.interp(x, [0.0, 49.9, 50.0, 50.1, 100.0], [40.0, 5.0, 0.0, 5.0, 40.0])
    v[1001:1021] = 0.0                                   # stopped at 50 m
    a = np.sin(2 * np.pi * x / 3.0)
    g0, c0, _ = sampling.to_distance_grid(x, {"a": a, "speed_kmh": v}, 0.25)
    g1, c1, note = sampling.to_distance_grid(x, {"a": a, "speed_kmh": v}, 0.25, linear=("speed_kmh",))
    assert np.array_equal(g0, g1) and list(c1) == ["a", "speed_kmh"]
    assert np.array_equal(c1["a"], sampling.to_distance_grid(x, {"a": a}, 0.25)[1]["a"])
    xu, merged, _ = sampling._merge_repeats(x, {"speed_kmh": v})
    assert np.array_equal(c1["speed_kmh"], np.interp(g1, xu, merged["speed_kmh"]))
    assert c1["speed_kmh"].min() >= 0.0 and "speed_kmh linearly" in note
    with pytest.raises(ValueError, match="linear names channel"):
        sampling.to_distance_grid(x, {"a": a}, 0.25, linear=("speed",))
