"""Benchmark roadpipe.physics.vehicle.simulate against scipy.integrate.solve_ivp (RK45).

512 m class-C-like random profile (standalone: integrated-white-noise displacement with
Gd(0.1) ~ 256e-6 m^3, does not use road.py), 20 km/h, 8-DOF LPP, 2000 Hz internal rate.
Plain script: prints medians and ratios, asserts nothing about time.

    .venv/bin/python bench/bench_vehicle.py
"""
import time

import numpy as np
import scipy.integrate

from roadpipe.physics import vehicle as V

DX = 0.25
LENGTH = 512.0
SPEED = 20.0
RATE = 2000.0
RUNS = 30


def class_c_like_profile(seed=0):
    """Random profile with an n^-2 displacement PSD: integrated white noise (random walk)
    with Gd(n0 = 0.1 cycles/m) = 256e-6 m^3 (ISO 8608 class C geometric mean)."""
    rng = np.random.default_rng(seed)
    x = np.arange(int(LENGTH / DX) + 1) * DX
    # random walk: PSD of slope = (2 pi n)^2 Gd(n) = (2 pi 0.1)^2 Gd(n0), white
    slope_psd = (2 * np.pi * 0.1) ** 2 * 256e-6           # one-sided [m^3 / m^2 ... per cycle/m]
    slope = rng.standard_normal(x.size) * np.sqrt(slope_psd / (2 * DX))
    z = np.cumsum(slope) * DX
    return x, z - z.mean()


def median_ms(fn, runs=RUNS):
    ts = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts)), 1e3 * float(np.min(ts))


def main():
    x, z = class_c_like_profile()
    truck = V.assemble_lpp()
    v = SPEED / 3.6
    print(f"profile: {x.size} samples, {LENGTH:g} m, dx {DX} m, rms {z.std() * 1e3:.1f} mm; "
          f"{SPEED:g} km/h -> {LENGTH / v:.2f} s, output {v / DX:.2f} Hz")

    # cold: a freshly assembled vehicle each run (discretisation not cached)
    cold = median_ms(lambda: V.simulate(x, z, SPEED, V.assemble_lpp(), internal_rate_hz=RATE),
                     runs=10)
    V.simulate(x, z, SPEED, truck, internal_rate_hz=RATE)          # warm the cache
    warm = median_ms(lambda: V.simulate(x, z, SPEED, truck, internal_rate_hz=RATE))
    noaa = median_ms(lambda: V.simulate(x, z, SPEED, truck, internal_rate_hz=RATE,
                                        antialias=False))
    forces = median_ms(lambda: V.simulate(x, z, SPEED, truck, internal_rate_hz=RATE,
                                          extraneous_forces=True, seed=1))
    r = V.simulate(x, z, SPEED, truck, internal_rate_hz=RATE)
    fs = r["attrs"]["internal_rate_hz"]
    steps = (x.size - 1) * r["attrs"]["decimation"]
    print(f"internal rate {fs:.1f} Hz (x{r['attrs']['decimation']}), {steps} steps of a "
          f"{2 * truck.n_dof}-state system")
    print(f"simulate {LENGTH:g} m @ {SPEED:g} km/h, {fs:.0f} Hz internal, warm (cached "
          f"discretisation): median {warm[0]:.1f} ms, min {warm[1]:.1f} ms (target <= 20 ms)")
    print(f"simulate cold (assemble + expm + eig each run): median {cold[0]:.1f} ms, "
          f"min {cold[1]:.1f} ms")
    print(f"simulate warm, antialias=False: median {noaa[0]:.1f} ms")
    print(f"simulate warm, extraneous forces on: median {forces[0]:.1f} ms")

    # solve_ivp RK45 reference on the same problem (road linearly interpolated, rear delayed)
    ss = V.state_space(truck)
    A, B = ss.A, ss.B
    nr = len(truck.road_inputs)
    offs = np.array(truck.road_offsets_m)

    def u(t):
        uu = np.zeros(B.shape[1])
        uu[:nr] = np.interp(x[0] + v * t - offs, x, z) - z[0]
        return uu

    def rhs(t, s):
        return A @ s + B @ u(t)

    t_eval = (x - x[0]) / v
    max_step = DX / v / 4           # a quarter of the time between road samples (0.045 s)

    def run_ivp():
        return scipy.integrate.solve_ivp(rhs, (0, t_eval[-1]), np.zeros(A.shape[0]),
                                         method="RK45", t_eval=t_eval, rtol=1e-6, atol=1e-9,
                                         max_step=max_step)

    t0 = time.perf_counter()
    sol = run_ivp()
    t_ivp = 1e3 * (time.perf_counter() - t0)
    acc_ivp = ss.C[truck.n_dof] @ sol.y + ss.D[truck.n_dof] @ np.array(
        [u(t) for t in t_eval]).T
    raw = V.simulate(x, z, SPEED, truck, internal_rate_hz=RATE, antialias=False)
    acc = raw["accel_sprung_mps2"]
    diff = np.max(np.abs(acc - acc_ivp))
    print(f"solve_ivp RK45 (rtol 1e-6, atol 1e-9, max_step {max_step * 1e3:.0f} ms): "
          f"{t_ivp:.0f} ms, {sol.nfev} rhs evaluations; ratio solve_ivp / simulate (warm) = "
          f"{t_ivp / warm[0]:.0f}x")
    print(f"max |accel_sprung simulate - solve_ivp| (no anti-alias) = {diff:.2e} m/s^2 "
          f"(rms {acc.std():.3f} m/s^2, relative {diff / acc.std():.1e})")


if __name__ == "__main__":
    main()
