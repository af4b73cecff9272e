"""Stationing by the GPS track: the error of the stations of simulated drives with a biased
speed and GPS fixes with correlated errors.

Each drive (seed, index): a gently curved road (heading h0 + A sin(2 pi s / lambda), A up to
20 deg, lambda 300-1500 m) of 1-2 km at a slowly varying speed (mean 20-80 km/h, +-15 %),
rows at 20 Hz; the logged speed is (1 + e) x the true one, e uniform in +-2 %; fixes at 1, 2,
5 or 10 Hz whose east and north errors are independent Gauss-Markov processes (first-order,
time constant tau 20-60 s, standard deviation sigma 1.5-3 m), positions converted to WGS84
lat/lon at a random latitude within +-60 deg. `stationing.station_by_track` stations the
record; the error is the largest |station - true distance| over the drive divided by the
distance travelled. Printed: the median and 90th percentile of that error, the share within
0.2 %, by fix rate and by tau, and the coverage of +-1.96 SE of the scale.

    .venv/bin/python bench/bench_stationing.py [--drives 200] [--seed 7]
"""
import argparse
import math

import numpy as np

from roadpipe.physics import sampling
from roadpipe.reconstruction import stationing

ROW_HZ = 20.0


def gauss_markov(rng, n, dt, tau, sigma):
    phi = math.exp(-dt / tau)
    e = np.empty(n)
    e[0] = sigma * rng.standard_normal()
    w = sigma * math.sqrt(1 - phi * phi) * rng.standard_normal(n)
    for i in range(1, n):
        e[i] = phi * e[i - 1] + w[i]
    return e


def drive(rng, i=0, *, rate=None, tau=None, sigma=None, bias=None):
    length = rng.uniform(1000, 2000)
    v_mean = rng.uniform(20, 80) / 3.6
    rate = rate or float(rng.choice([1.0, 2.0, 5.0, 10.0]))
    tau = tau or rng.uniform(20, 60)
    sigma = sigma or rng.uniform(1.5, 3.0)
    e = rng.uniform(-0.02, 0.02) if bias is None else bias
    # true speed in time: slowly varying
    T = length / v_mean * 1.2 + 10
    t = np.arange(0, T, 1 / ROW_HZ)
    v = v_mean * (1 + 0.15 * np.sin(2 * np.pi * t / rng.uniform(60, 200) + rng.uniform(0, 6)))
    s_true = sampling.distance_from_speed(t, 3.6 * v)
    keep = s_true <= length
    t, v, s_true = t[keep], v[keep], s_true[keep]
    # road centreline on a 1 m grid
    grid = np.arange(0, length + 2, 1.0)
    h = rng.uniform(0, 2 * np.pi) + np.radians(rng.uniform(0, 20)) * np.sin(
        2 * np.pi * grid / rng.uniform(300, 1500) + rng.uniform(0, 6))
    east = np.concatenate([[0], np.cumsum(np.sin(h[:-1]))])
    north = np.concatenate([[0], np.cumsum(np.cos(h[:-1]))])
    step = int(round(ROW_HZ / rate))
    fix = np.zeros(t.size, bool)
    fix[::step] = True
    nf = int(fix.sum())
    ee, en = gauss_markov(rng, nf, 1 / rate, tau, sigma), gauss_markov(rng, nf, 1 / rate, tau, sigma)
    fe = np.interp(s_true[fix], grid, east) + ee
    fn = np.interp(s_true[fix], grid, north) + en
    hf = np.interp(s_true[fix], grid, h)
    along = ee * np.sin(hf) + en * np.cos(hf)      # the GPS error along the road
    floor = abs(along[-1] - along[0]) / (s_true[fix][-1] - s_true[fix][0])
    origin = (rng.uniform(-60, 60), rng.uniform(-180, 180))
    la, lo = stationing.geodetic_from_local(fe, fn, origin)
    lat = np.full(t.size, np.nan)
    lon = np.full(t.size, np.nan)
    lat[fix], lon[fix] = la, lo
    res = stationing.station_by_track("sim", t, 3.6 * v * (1 + e), 0.0, lat, lon, fix)
    err = float(np.max(np.abs(res.distance_m - s_true)) / s_true[-1])
    k, se = res.info["scale"], res.info["scale_std_error"]
    return {"rate": rate, "tau": tau, "sigma": sigma, "e": e, "err": err, "floor": floor,
            "z": abs(k - (1 + e)) / se if se else math.nan, "length": s_true[-1],
            "v": 3.6 * v_mean, "method": res.info["method"]}


def summary(rows, label):
    err = np.array([r["err"] for r in rows])
    print(f"{label:28s} n={len(rows):4d}  median {100 * np.median(err):.3f} %  p90 "
          f"{100 * np.quantile(err, 0.9):.3f} %  within 0.2 %: {100 * np.mean(err <= 0.002):.0f} %")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drives", type=int, default=200)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = [drive(rng, i) for i in range(args.drives)]
    print("largest |station error| / distance travelled (no correction: |e| up to 2 %):")
    summary(rows, "all")
    for rate in (1.0, 2.0, 5.0, 10.0):
        summary([r for r in rows if r["rate"] == rate], f"fixes at {rate:g} Hz")
    for lo, hi in ((20, 40), (40, 60)):
        summary([r for r in rows if lo <= r["tau"] < hi], f"tau {lo}-{hi} s")
    for lo, hi in ((20, 50), (50, 80)):
        summary([r for r in rows if lo <= r["v"] < hi], f"speed {lo}-{hi} km/h")
    floor = np.array([r["floor"] for r in rows])
    print(f"{'the GPS error alone':28s}          median {100 * np.median(floor):.3f} %  p90 "
          f"{100 * np.quantile(floor, 0.9):.3f} %  (the along-road GPS error's change from the "
          "first fix to the last / distance: what one track length over a drive carries)")
    z = np.array([r["z"] for r in rows])
    print(f"scale within +-1.96 SE of the truth: {100 * np.mean(z[np.isfinite(z)] <= 1.96):.0f} %")


if __name__ == "__main__":
    main()
