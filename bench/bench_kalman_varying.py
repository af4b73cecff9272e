"""Benchmark the varying-speed Kalman smoother (roadpipe.estimators.kalman, issue 12) on one thread.

512 m class C road (road.synthesize_profile, seed 1), exact unladen truck, speed
50 + 20 sin(2 pi x / 256 m) km/h (30-70 km/h), simulate_drive logged at 200 Hz
(zero-phase), positions from the logged speed, 0.25 m grid with the speed as a channel
(2049 stations). Times, medians of RUNS:

* cold: a new KalmanSmoother (every 0.1 km/h speed bin discretised: ~400 models) + predict;
* warm: the bins' models cached, the time-varying filter and smoother rerun (new record);
* std: warm + return_std (backward covariance recursion);
* 50 posterior draws, the record's gains cached (what follows a predict on the same record),
  and including the gains.

Plain script: prints medians, asserts nothing about time.

    .venv/bin/python bench/bench_kalman_varying.py
"""
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import time  # noqa: E402

import numpy as np  # noqa: E402

from roadpipe.physics import assess, road, vehicle
from roadpipe.physics import sampling
from roadpipe.estimators.kalman import KalmanSmoother  # noqa: E402

DX = 0.25
RUNS = 7


def drive():
    params = vehicle.load_parameters()
    x, z = road.synthesize_profile(512.0, DX, road.gd_n0("C"), 1)
    speed = 50.0 + 20.0 * np.sin(2 * np.pi * x / 256.0)
    d = vehicle.simulate_drive(x, z, vehicle.assemble_lpp(params), speed, log_rate_hz=200.0,
                               antialias="zero_phase")
    grid, ch, _ = sampling.to_distance_grid(
        sampling.distance_from_speed(d["time_s"], d["speed_kmh"]),
        {"a": d["accel_sprung_mps2"], "v": d["speed_kmh"]}, DX, start_m=0.0)
    return params, ch["a"], ch["v"], np.interp(grid, x, z)


def median_s(fn, runs=RUNS):
    ts = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), float(np.min(ts)), float(np.max(ts))


def main():
    params, u, v, true = drive()
    print(f"record: {u.size} stations ({(u.size - 1) * DX:g} m), speed {v.min():.1f}-"
          f"{v.max():.1f} km/h")
    warm = KalmanSmoother(params)
    est = warm.predict(u, v, DX)
    r = assess.pearson_r(assess.bandpass(est, DX), assess.bandpass(true, DX))
    print(f"speed models: {warm.last_info['speed_models']}, max rounding "
          f"{warm.last_info['max_speed_quantisation_kmh']:.3f} km/h, band R {r:.4f}")

    def cold():
        KalmanSmoother(params).predict(u, v, DX)

    def rerun(std=False):
        warm._tv_cache = {}                  # a new record: gains recomputed, models cached
        return warm.predict(u, v, DX, return_std=std)

    def draws_cached():
        warm.posterior_samples(u, v, DX, 50, seed=0)

    def draws_with_gains():
        warm._tv_cache = {}
        warm.posterior_samples(u, v, DX, 50, seed=0)

    rerun()
    for name, fn in (("cold (new smoother, ~400 bin models) + predict", cold),
                     ("warm predict (models cached)", rerun),
                     ("warm predict, return_std", lambda: rerun(True)),
                     ("50 posterior draws, gains cached", draws_cached),
                     ("50 posterior draws incl. gains", draws_with_gains)):
        med, lo, hi = median_s(fn)
        print(f"{name:<50s} median {med:7.3f} s  (min {lo:.3f}, max {hi:.3f}, {RUNS} runs)")


if __name__ == "__main__":
    main()
