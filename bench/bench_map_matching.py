"""Map matching compared: leuvenmapmatching vs mappymatch on simulated passes with known truth.

Each seed: a simulated network (`simulate_network(seed=seed)`, ~120 km irregular grid with
junctions) and, per scenario, one pass of ~3 km at 50 km/h (`simulate_pass`, its own seed),
starting part way along a link.
Scenarios: white GPS errors of sigma 3, 5, 10 m per axis at 1 Hz; sigma 5 m at 10 Hz; sigma 5 m
correlated in time (Gauss-Markov, 20 s); sigma 5 m with a 30 m multipath jump lasting 10 s.
Every pass is matched by both libraries through `roadpipe.fleet.matching.match_track` (the
same post-processing: one direction per run of fixes on a link).

Per pass: link share (fixes on the true link), direction share (fixes with the true link and
direction), station error |station - true| [m] median and 90th percentile over the fixes on
the true link, time per 1000 fixes [s] (the library's map of the network built beforehand;
the build time is printed separately). The table shows medians over the seeds, and the worst
seed's link and direction shares (a matcher that fails a whole pass now and then is worse than
its median says).

The fast path (`match_track(..., hmm_spacing_m=...)`: leuvenmapmatching on fixes at least that
far apart, the others projected onto its route) is a row per spacing (`--spacings`), with the
time per km of road as well. The build of leuvenmapmatching's map and its load from a prepared
file (`matching.prepare_map` / `load_map`) are timed per seed.

    .venv/bin/python bench/bench_map_matching.py [--seeds 6] [--length 3000]
        [--spacings 50 100 200] [--libraries leuvenmapmatching mappymatch]
"""
import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from roadpipe.fleet import matching, simulate

SCENARIOS = [  # name, simulate_pass keywords
    ("3 m, 1 Hz", dict(noise_m=3.0, rate_hz=1.0)),
    ("5 m, 1 Hz", dict(noise_m=5.0, rate_hz=1.0)),
    ("10 m, 1 Hz", dict(noise_m=10.0, rate_hz=1.0)),
    ("5 m, 10 Hz", dict(noise_m=5.0, rate_hz=10.0)),
    ("5 m corr. 20 s", dict(noise_m=5.0, rate_hz=1.0, noise_correlation_s=20.0)),
    ("5 m + 30 m jump", dict(noise_m=5.0, rate_hz=1.0, jump_m=30.0, jump_s=10.0)),
]


def scores(p, m) -> dict:
    right = m.link_id == p.link_id
    err = np.abs(m.station_m - p.station_m)[right]
    return {"link": float(right.mean()),
            "direction": float((right & (m.direction == p.direction)).mean()),
            "st_med": float(np.median(err)) if err.size else np.nan,
            "st_p90": float(np.percentile(err, 90)) if err.size else np.nan}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--length", type=float, default=3000.0, help="pass length [m]")
    ap.add_argument("--spacings", type=float, nargs="*", default=[50.0, 100.0, 200.0],
                    help="fast-path spacings [m] (leuvenmapmatching)")
    ap.add_argument("--libraries", nargs="*", default=list(matching.LIBRARIES))
    args = ap.parse_args()
    methods = [(lib, None) for lib in args.libraries]   # (library, hmm_spacing_m)
    if "leuvenmapmatching" in args.libraries:
        methods += [("leuvenmapmatching", sp) for sp in args.spacings]
    rows = {(lib, sp, name): [] for lib, sp in methods for name, _ in SCENARIOS}
    build = {lib: [] for lib in args.libraries}
    load = []
    for seed in range(args.seeds):
        net = simulate.simulate_network(seed=seed)
        for lib in args.libraries:   # build (and time) each library's map once
            t0 = time.perf_counter()
            (matching._leuven_map if lib == "leuvenmapmatching" else matching._mappy_map)(net)
            build[lib].append(time.perf_counter() - t0)
        if "leuvenmapmatching" in args.libraries:   # a prepared map: write, then load afresh
            with tempfile.TemporaryDirectory() as tmp:
                path = matching.prepare_map(net, Path(tmp) / "map.pkl")
                fresh = simulate.simulate_network(seed=seed)
                t0 = time.perf_counter()
                matching.load_map(fresh, path)
                load.append(time.perf_counter() - t0)
        for k, (name, kw) in enumerate(SCENARIOS):
            p = simulate.simulate_pass(net, seed=1000 * seed + k, length_m=args.length, **kw)
            km = p.speed_kmh / 3.6 * (p.time_s[-1] + 1.0 / p.rate_hz) / 1000.0
            for lib, sp in methods:
                t0 = time.perf_counter()
                m = matching.match_track(net, p.lat_deg, p.lon_deg, noise_m=kw["noise_m"],
                                         library=lib, hmm_spacing_m=sp)
                dt = time.perf_counter() - t0
                rows[(lib, sp, name)].append({**scores(p, m), "t1000": 1000 * dt / len(p.time_s),
                                              "tkm": dt / km})
        print(f"seed {seed} done ({net.length_m / 1000:.0f} km, {len(net.links)} links, "
              f"{len(net.junctions)} junctions)", flush=True)
    print(f"\nmedians over {args.seeds} seeds, passes of {args.length:.0f} m at 50 km/h")
    print(f"{'library':<18} {'HMM every':<9} {'scenario':<16} {'link':>6} {'worst':>6} {'dir':>6} "
          f"{'worst':>6} {'st med':>7} {'st p90':>7} {'s/1000 fixes':>12} {'s/km':>7}")
    for (lib, sp, name), vals in rows.items():
        med = {key: statistics.median(v[key] for v in vals) for key in vals[0]}
        worst = {key: min(v[key] for v in vals) for key in ("link", "direction")}
        every = "fix" if sp is None else f"{sp:.0f} m"
        print(f"{lib:<18} {every:<9} {name:<16} {med['link']:>6.3f} {worst['link']:>6.3f} "
              f"{med['direction']:>6.3f} {worst['direction']:>6.3f} "
              f"{med['st_med']:>7.2f} {med['st_p90']:>7.2f} {med['t1000']:>12.2f} "
              f"{med['tkm']:>7.4f}")
    for lib, ts in build.items():
        print(f"{lib}: map of the ~120 km network built in {statistics.median(ts):.2f} s (median)")
    if load:
        print(f"leuvenmapmatching: prepared maps (all vertices and thinned) loaded in "
              f"{statistics.median(load):.3f} s (median)")

if __name__ == "__main__":
    main()
