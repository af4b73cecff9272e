"""Distance scale from the accelerations: how well the wheelbase delay gives the record's
distance scale k (record distance / true distance) without GPS fixes.

Each drive: a random ISO 8608 road (class B-E, w = 2), the packaged truck at a random payload
(0-0.6) driven by `vehicle.simulate_drive` at a constant speed drawn in 20-80 km/h over
512-1024 m, logged at 200 Hz with 2 % white sensor noise; the record's distances and speed
are k times the true ones (k drawn in 0.98-1.02: an odometer or GPS-speed error), put on the
0.25 m grid, and `selfcal.estimate_distance_scale` is given a NOMINAL truck
(`vehicle.nominal_parameters(exact, 0.1, seed)`, a different draw per drive) and both
channels accel_sprung_mps2, accel_front_axle_mps2. Printed: each drive, then the share of
|k_hat - k| <= 0.5 % (overall and by speed), the median |error|, and the coverage of the
+-1.96 SE interval.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_distance_scale.py [--drives 24] [--seed 4242]
"""
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import time

import numpy as np

from roadpipe.estimators import selfcal
from roadpipe.physics import road, sampling, vehicle

CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")
DX = 0.25


def drive(i: int, seed: int) -> dict:
    rng = np.random.default_rng([seed, i])
    exact = vehicle.load_parameters("haul_truck")
    nominal = vehicle.nominal_parameters(exact, 0.1, seed=int(rng.integers(1 << 30)))
    cls = "BCDE"[i % 4]
    v = float(rng.uniform(20, 80))
    length = float(rng.uniform(512, 1024))
    k = float(rng.uniform(0.98, 1.02))
    payload = float(rng.uniform(0.0, 0.6))
    x, z = road.synthesize_profile(length + 60.0, 0.05, road.gd_n0(cls), rng)[:2]
    veh = vehicle.assemble_lpp(exact, payload_fraction=payload)
    sim = vehicle.simulate_drive(x, z, veh, v, log_rate_hz=200.0)
    keep = sim["distance_m"] >= 30.0            # past the start transient
    chans = {}
    for c in CHANNELS:
        a = np.asarray(sim[c], float)[keep]
        chans[c] = a + 0.02 * np.std(a) * rng.standard_normal(a.size)
    xr = k * np.asarray(sim["distance_m"], float)[keep]            # the record's distances
    grid, on_grid, _ = sampling.to_distance_grid(xr, chans, DX, antialias="zero_phase")
    u = np.column_stack([on_grid[c] for c in CHANNELS])
    t0 = time.perf_counter()
    res = selfcal.estimate_distance_scale(u, k * v, DX, nominal, CHANNELS)
    return {"i": i, "cls": cls, "v": v, "length": length, "k": k, "payload": payload,
            "k_hat": res.scale, "se": res.std_error, "seconds": time.perf_counter() - t0,
            "warnings": res.warnings}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drives", type=int, default=24)
    ap.add_argument("--seed", type=int, default=4242)
    ap.add_argument("--jobs", type=int, default=1)
    args = ap.parse_args()
    if args.jobs > 1:
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(args.jobs) as ex:
            rows = list(ex.map(drive, range(args.drives), [args.seed] * args.drives))
    else:
        rows = [drive(i, args.seed) for i in range(args.drives)]
    for r in rows:
        err = r["k_hat"] - r["k"]
        print(f"drive {r['i']:2d} class {r['cls']} {r['v']:5.1f} km/h {r['length']:6.0f} m "
              f"payload {r['payload']:.2f}  k {r['k']:.4f} k_hat {r['k_hat']:.4f} "
              f"err {100 * err:+.2f} % se {100 * r['se']:.2f} %  {r['seconds']:.1f} s"
              + (f"  [{'; '.join(r['warnings'])}]" if r["warnings"] else ""))
    err = np.array([r["k_hat"] - r["k"] for r in rows])
    se = np.array([r["se"] for r in rows])
    v = np.array([r["v"] for r in rows])
    ok = np.abs(err) <= 0.005
    print(f"\n{len(rows)} drives: |k_hat - k| <= 0.5 % on {ok.sum()} ({100 * ok.mean():.0f} %); "
          f"median |error| {100 * np.median(np.abs(err)):.2f} %, p90 "
          f"{100 * np.quantile(np.abs(err), 0.9):.2f} %")
    for lo, hi in ((20, 40), (40, 60), (60, 80)):
        sel = (v >= lo) & (v < hi)
        if sel.any():
            print(f"  {lo}-{hi} km/h: {ok[sel].sum()}/{sel.sum()} within 0.5 %, median |error| "
                  f"{100 * np.median(np.abs(err[sel])):.2f} %")
    fin = np.isfinite(se)
    cover = np.abs(err[fin]) <= 1.96 * se[fin]
    print(f"SE: finite on {fin.sum()} drives, median {100 * np.median(se[fin]):.2f} %; "
          f"+-1.96 SE covers the truth on {cover.sum()}/{fin.sum()} ({100 * cover.mean():.0f} %)")
    print(f"time per drive: median {np.median([r['seconds'] for r in rows]):.1f} s")


if __name__ == "__main__":
    main()
