"""Stationing by the GPS track: the error of the stations of simulated drives with a biased
speed and GPS fixes with correlated errors.

Each drive (seed, index): a road of 1-2 km, either *gentle* (heading h0 + A sin(2 pi s /
lambda), A up to 20 deg, lambda 300-1500 m) or *curved* like the realism drives'
(:func:`roadpipe.physics.realism.road_centreline`: Gaussian curvature of rms 1/400 1/m,
correlation 150 m; radii of a few hundred metres, down to ~100 m), driven at a slowly varying
speed (mean 20-80 km/h, +-15 %), rows at 20 Hz. Fixes (:func:`roadpipe.physics.realism.gps_fixes`)
at 1, 2, 5 or 10 Hz whose east and north errors are independent Gauss-Markov processes
(time constant tau 20-60 s, standard deviation sigma 1.5-3 m), WGS84 lat/lon at a random
latitude within +-60 deg, half of the drives with a dropout of 1-10 s. The speed is logged
either on *every row* ((1 + e) x the true one: an odometer) or *on the fix rows only* (the GPS
Doppler speed, (1 + e) x, empty on the other rows and in the dropout, filled as
:func:`roadpipe.reconstruction.readers.read_record` does: every interval between fixes is a
speed gap); e uniform in +-2 %. `stationing.station_by_track` stations the record; the error
is the largest |station - true distance| over the drive divided by the distance travelled.
Printed: the median, 90th percentile and maximum of that error, the share within 0.2 %, by
road, speed logging, fix rate and tau; the GPS error's own floor; the coverage of +-1.96 SE
of the scale.

    .venv/bin/python bench/bench_stationing.py [--drives 400] [--seed 7]
"""
import argparse
import math

import numpy as np

from roadpipe.physics import realism, sampling
from roadpipe.reconstruction import readers, stationing

ROW_HZ = 20.0


def _gentle(rng, length):
    grid = np.arange(0, length + 2, 1.0)
    h = rng.uniform(0, 2 * np.pi) + np.radians(rng.uniform(0, 20)) * np.sin(
        2 * np.pi * grid / rng.uniform(300, 1500) + rng.uniform(0, 6))
    east = np.concatenate([[0], np.cumsum(np.sin(h[:-1]))])
    north = np.concatenate([[0], np.cumsum(np.cos(h[:-1]))])
    return {"s_m": grid, "east_m": east, "north_m": north, "heading_rad": h}


def drive(rng, i=0, *, road=None, logging=None, rate=None, tau=None, sigma=None, bias=None):
    length = rng.uniform(1000, 2000)
    v_mean = rng.uniform(20, 80) / 3.6
    road = road or str(rng.choice(["gentle", "curved"]))
    logging = logging or str(rng.choice(["every row", "fix rows"]))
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
    line = (_gentle(rng, length) if road == "gentle"
            else realism.road_centreline(length + 2, rng))
    dropouts = []
    if rng.uniform() < 0.5:
        dropouts = [(rng.uniform(0.2, 0.8) * t[-1], rng.uniform(1.0, 10.0))]
    origin = (rng.uniform(-60, 60), rng.uniform(-180, 180))
    g = realism.gps_fixes(t, s_true, 3.6 * v, line, rng, rate_hz=rate, sigma_m=sigma, tau_s=tau,
                          dropouts=dropouts, speed_bias=e, origin_deg=origin)
    rows = np.clip(np.round((g["time_s"] - t[0]) * ROW_HZ).astype(int), 0, t.size - 1)
    fix = np.zeros(t.size, bool)
    lat = np.full(t.size, np.nan)
    lon = np.full(t.size, np.nan)
    fix[rows[g["valid"]]] = True
    lat[rows], lon[rows] = g["lat"], g["lon"]
    if logging == "every row":
        speed, gaps = 3.6 * v * (1 + e), []
    else:
        speed = np.full(t.size, np.nan)
        speed[rows] = g["speed_kmh"]
        gaps = stationing.speed_gaps(t, speed)
        speed, _ = readers.fill_speed_gaps("sim", t, speed)
    # the GPS error along the road from the first fix to the last: what one track carries
    ok = g["valid"]
    de = g["east_m"][ok] - g["true_east_m"][ok]
    dn = g["north_m"][ok] - g["true_north_m"][ok]
    hf = np.interp(np.interp(g["time_s"][ok], t, s_true), line["s_m"], line["heading_rad"])
    along = de * np.sin(hf) + dn * np.cos(hf)
    xf = np.interp(g["time_s"][ok], t, s_true)
    floor = abs(along[-1] - along[0]) / (xf[-1] - xf[0])
    res = stationing.station_by_track("sim", t, speed, 0.0, lat, lon, fix, gaps=gaps)
    err = float(np.max(np.abs(res.distance_m - s_true)) / s_true[-1])
    k, se = res.info["scale"], res.info["scale_std_error"]
    # the speed's true scale: its integral over the true distance between the first and last fix
    x_log = sampling.distance_from_speed(t, speed)
    idx = np.flatnonzero(fix)
    k_true = (x_log[idx[-1]] - x_log[idx[0]]) / (s_true[idx[-1]] - s_true[idx[0]])
    return {"road": road, "logging": logging, "rate": rate, "tau": tau, "sigma": sigma, "e": e,
            "err": err, "floor": floor, "k_err": k / k_true - 1,
            "z": abs(k - k_true) / se if se else math.nan, "length": s_true[-1],
            "v": 3.6 * v_mean, "method": res.info["method"]}


def summary(rows, label):
    if not rows:
        return
    err = np.array([r["err"] for r in rows])
    kerr = np.array([r["k_err"] for r in rows])
    print(f"{label:28s} n={len(rows):4d}  median {100 * np.median(err):.3f} %  p90 "
          f"{100 * np.quantile(err, 0.9):.3f} %  max {100 * err.max():.3f} %  within 0.2 %: "
          f"{100 * np.mean(err <= 0.002):3.0f} %   scale error mean {100 * kerr.mean():+.3f} % "
          f"rms {100 * np.sqrt(np.mean(kerr**2)):.3f} %")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drives", type=int, default=400)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = [drive(rng, i) for i in range(args.drives)]
    print("largest |station error| / distance travelled (no correction: |e| up to 2 %):")
    summary(rows, "all")
    for road in ("gentle", "curved"):
        summary([r for r in rows if r["road"] == road], f"{road} road")
    for logging in ("every row", "fix rows"):
        summary([r for r in rows if r["logging"] == logging], f"speed on {logging}")
    for road in ("gentle", "curved"):
        for logging in ("every row", "fix rows"):
            summary([r for r in rows if r["road"] == road and r["logging"] == logging],
                    f"  {road}, speed on {logging}")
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
