"""Time to reconstruct 512 m at 20 km/h with the baselines (issue 6): the linear FIR inverse
(predict only; fit timed separately) and the Kalman/RTS smoother (steady-state default, the
exact time-varying filter, and the first call that also solves the Riccati equation).

Plain script: ``python bench/bench_baselines.py``; prints medians of >= 5 runs.
"""
import statistics
import time

import numpy as np

from roadpipe.physics import assess, road, vehicle
from roadpipe.estimators import narx
from roadpipe.estimators import kalman, linear

TAPS_M = [[-15.0, -2.0, 2.0], [-2.0, 10.0, 0.5], [10.0, 30.0, 2.0]]
DX, SPEED, N_RUNS = 0.25, 20.0, 7


def median_time(fn, n=N_RUNS):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), min(ts)


def main():
    params = vehicle.load_parameters()
    truck = vehicle.assemble_lpp(params)
    sims = []
    for seed in (1, 2, 3):
        x, z = road.synthesize_profile(512.0, DX, road.gd_n0("C"), seed)
        sims.append(vehicle.simulate(x, z, SPEED, truck))
    ch = "accel_sprung_mps2"
    offs = narx.lookahead_offsets(TAPS_M, DX)
    inputs = [s[ch][:, None] for s in sims[:2]]
    targets = [s["road_front_m"] for s in sims[:2]]
    t_fit, _ = median_time(lambda: linear.fit_linear([ch], offs, inputs, targets, DX))
    model, _ = linear.fit_linear([ch], offs, inputs, targets, DX)
    u, true = sims[2][ch], sims[2]["road_front_m"]
    t_lin, t_lin_min = median_time(lambda: model.predict(u))

    ks = kalman.KalmanSmoother(params)
    t0 = time.perf_counter()
    est_k = ks.predict(u, SPEED, DX)
    t_first = time.perf_counter() - t0
    t_k, t_k_min = median_time(lambda: ks.predict(u, SPEED, DX))
    ks_tv = kalman.KalmanSmoother(params, steady_state=False)
    ks_tv.predict(u, SPEED, DX)
    t_tv, t_tv_min = median_time(lambda: ks_tv.predict(u, SPEED, DX), n=5)

    def r_band(e):
        ok = np.isfinite(e)
        return assess.pearson_r(assess.bandpass(e[ok], DX, (1, 50)),
                                assess.bandpass(true[ok], DX, (1, 50)))

    print(f"512 m at {SPEED:g} km/h, dx {DX} m ({u.size} samples), medians of >= 5 runs")
    print(f"  linear fit (2 records, GCV)          {1e3 * t_fit:8.1f} ms")
    print(f"  linear predict                       {1e3 * t_lin:8.2f} ms (min {1e3 * t_lin_min:.2f})"
          f"   R band {r_band(model.predict(u)):.4f}")
    print(f"  kalman first call (model + DARE)     {1e3 * t_first:8.1f} ms")
    print(f"  kalman steady-state                  {1e3 * t_k:8.1f} ms (min {1e3 * t_k_min:.1f})"
          f"   R band {r_band(est_k):.4f}")
    print(f"  kalman time-varying (exact)          {1e3 * t_tv:8.1f} ms (min {1e3 * t_tv_min:.1f})")
    print(f"  ratio kalman steady / linear         {t_k / t_lin:8.1f}")


if __name__ == "__main__":
    main()
