"""Fleet passes registered and fused, measured against the truth on simulated networks.

Per seed: a 3 x 3 network of links 500-800 m (``simulate_network(rows=3, cols=3,
spacing_m=650)``, ~10 links, all >= 200 m), a true ISO 8608 profile per link (classes A-D
mixed, :func:`roadpipe.fleet.passes.link_profiles`), and ``--passes`` drives of 3 km on random
routes (:func:`roadpipe.fleet.simulate.simulate_pass`, 40-80 km/h, GPS 5 m at 1 Hz) by four
cars: ``car0`` the survey example's true car (the car the survey's range model was calibrated
for, results/survey/models), ``car1``-``car3`` other cars (that car's parameters off by up to
8 %, :func:`roadpipe.physics.vehicle.nominal_parameters`) with accelerometer gains of 0.92, 1.05
and 1.10 — vehicles that differ in calibration quality. Each pass: the road under its wheels
(the links' profiles along its route, :func:`~roadpipe.fleet.passes.road_under_pass`), the car
simulated over it (:func:`roadpipe.physics.vehicle.simulate_drive`, 200 Hz, noise 0-5 % of each
channel's rms, payload 0-30 %), the logged speed off by a distance scale error (sd 0.3 %), and a
REAL reconstruction with the survey's trained range model (the pipeline `roadpipe reconstruct`
runs: ``record_from_logger`` -> ``to_grid`` -> ``reconstruct_record``); the fixes map-matched
(:func:`roadpipe.fleet.matching.match_track`), the profile cut per link by that stationing,
registered per link (:func:`roadpipe.fleet.registration.register_link`) and fused
(:func:`roadpipe.fleet.fusion.fuse_network`). No stand-in: every figure below is from real
reconstructions (a pass takes ~2.5 CPU-s to simulate, reconstruct and match; a seed's 60
passes ~75 s on 2 cores, cached in ``--cache``).

The interval's three figures (one pass's log-IRI sd, the spread once the vehicles' biases are
removed, the floor) are fitted on calibration seeds 100 and 101 (mean square error = floor^2 +
spread^2 / n for n >= 2) and then used on seeds 0-3, which alone are reported below. A fleet of
n passes per link: for each link, n of the passes covering >= 80 % of it, drawn at random (3
draws per seed); registered, biases estimated and fused from those passes only; a segment is
scored when all n cover it. Measured (2026-12-25, 4 seeds x 3 draws, 60 passes per seed):

Registration, links 430-800 m: 1219 of 1253 pieces aligned (32 overlapped the reference by
< 80 m, 2 peak correlation < 0.5); station error rms per piece, median / p90 / over all
samples: GPS stationing 0.94 m (median); registered to each other 0.094 / 0.19 / 0.12 m
(target <= 0.5 m); against the truth (the consensus frame's error included) 0.20 / 0.43 /
0.26 m. Distance scale error rms 0.30 % as logged, 0.066 % registered.

100 m IRI error [%] against the number of passes per link:

==  ========  ==========  =====  ======  ========  ==========================
n   segments  median |e|  p90    median  coverage  without bias removal: med,
                                 e                 p90
==  ========  ==========  =====  ======  ========  ==========================
1        612        7.11  13.26   +2.16     0.876  7.56, 13.32
2        605        2.02   5.27   +1.28     0.848  4.65, 9.88
5        592        1.45   3.78   +1.02     0.909  3.21, 8.29
10       571        1.40   3.76   +1.16     0.881  2.99, 6.31
20       397        1.33   3.38   +1.18     0.894  2.27, 4.50
==  ========  ==========  =====  ======  ========  ==========================

(coverage: share of segments whose 90 % interval holds the true IRI; target 85-95 %.) With
10 passes: median 1.40 % (target <= 2 %), p90 3.76 % (<= 5 %), coverage 0.88. One pass is off
by its vehicle's calibration (on calibration seed 100 single passes' median error was car0
-1.7 %, car1 -10.7 %, car2 +3.5 %, car3 +8.0 %); two passes from different cars already
remove most of it. It stops improving at about 5 passes: from 5 to 20
the median goes 1.45 -> 1.33 %, because what is left is shared by every pass — the fleet's
mean calibration (+1.1 % median: the fleet sees each car against the others, not their mean
against the road) and the reconstruction's own error on each stretch of road, which cars that
respond alike repeat. 10 m IRI (the same fleets): median 9.0, 5.4, 4.3, 3.7, 3.1 % and
coverage 0.90, 0.83, 0.84, 0.86, 0.89 for n = 1, 2, 5, 10, 20 — still improving at 20, its
floor (0.045 in log against 0.019 at 100 m) reached later. No pass was rejected as an outlier
(none was one).

    .venv/bin/python bench/bench_fleet_fusion.py [--seeds 4] [--passes 60] [--jobs 2]
"""
from __future__ import annotations

import argparse
import collections
import itertools
import pickle
import time
from concurrent.futures import ProcessPoolExecutor
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

from roadpipe.applications import survey_example
from roadpipe.applications.reconstruct import ROUTES, resolve_method
from roadpipe.fleet import fusion, matching, passes, registration, simulate
from roadpipe.physics import vehicle
from roadpipe.reconstruction import methods, pipeline, store
from roadpipe.reconstruction.logger import LoggerRecord
from roadpipe.reconstruction.readers import record_from_logger

MODELS = "results/survey/models"
GAINS = (1.0, 0.92, 1.05, 1.10)
LEAD_M = 30.0


@lru_cache(maxsize=1)
def _cfg():
    with open("config/survey.yaml", encoding="utf-8") as fh:
        return yaml.safe_load(fh)


@lru_cache(maxsize=8)
def cars(seed: int) -> tuple:
    base = survey_example.true_vehicle(_cfg())
    out = [base] + [vehicle.nominal_parameters(base, uncertainty=0.08, seed=1000 * seed + v)
                    for v in range(1, len(GAINS))]
    return tuple(out)


@lru_cache(maxsize=1)
def _reconstructor():
    method, protocol = resolve_method("range", None)
    ms = store.cached_model_set(MODELS, ROUTES[(method, protocol)])
    return ms, methods.build(protocol, model_set=ms, allow_extrapolation=False)


@lru_cache(maxsize=4)
def world(seed: int):
    net = simulate.simulate_network(rows=3, cols=3, spacing_m=650.0, seed=seed)
    return net, passes.link_profiles(net, seed=seed)


def reconstructed_pass(seed: int, k: int, length_m: float = 3000.0) -> dict:
    """One pass of seed ``seed``: simulated, reconstructed, matched, cut per link."""
    net, prof = world(seed)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 77, k]))
    v_id = k % len(GAINS)
    speed = float(rng.uniform(40.0, 80.0))
    p = simulate.simulate_pass(net, seed=10_000 * seed + k, length_m=length_m, speed_kmh=speed,
                               noise_m=5.0)
    start = passes.pass_start_m(net, p.link_id[0], int(p.direction[0]), p.station_m[0])
    driven = speed / 3.6 * p.time_s[-1]
    road = passes.road_under_pass(prof, net, p.route, start, driven, lead_m=LEAD_M)
    car = vehicle.assemble_lpp(cars(seed)[v_id], payload_fraction=float(rng.uniform(0, 0.3)))
    x0 = road.distance_m - road.distance_m[0]
    sim = vehicle.simulate_drive(x0, road.elevation_m, car, np.full(x0.size, speed),
                                 log_rate_hz=200.0, internal_rate_hz=2000.0,
                                 antialias="zero_phase")
    noise = float(rng.uniform(0.0, 0.05))
    chans = {}
    for name in ("accel_sprung_mps2", "accel_front_axle_mps2"):
        a = np.asarray(sim[name], float) * GAINS[v_id]
        chans[name] = a + rng.standard_normal(a.size) * np.std(a) * noise
    scale_err = float(rng.normal(0.0, 0.003))
    t = np.asarray(sim["time_s"], float)
    v_log = np.asarray(sim["speed_kmh"], float) * (1 + scale_err)
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (v_log[1:] + v_log[:-1]) / 3.6 * np.diff(t))])
    logged = LoggerRecord(t, v_log, chans, None, None, dist, [], {"file": f"pass_{seed}_{k}"})
    ms, rc_ = _reconstructor()
    rec = record_from_logger(logged, list(ms.channels), None, 0.0, per_sample_speed=True)
    grid, _ = pipeline.to_grid(rec, ms.dx_m)
    rc = pipeline.reconstruct_record(grid, rc_)
    # drive distance at the fixes: the fix at pass time t_f is at sim time t_f + lead / v
    t_fix = p.time_s + LEAD_M / (speed / 3.6)
    d_fix = np.interp(t_fix, t, dist)
    m = matching.match_track(net, p.lat_deg, p.lon_deg, noise_m=5.0)
    lengths = {i: l.length_m for i, l in net.links.items()}
    runs = passes.link_stationing(d_fix, m.link_id, m.direction, m.station_m, lengths)
    pieces = passes.cut_by_link(grid.distance_m, rc.elevation_m, runs, f"s{seed}p{k}",
                                f"car{v_id}", margin_m=5.0)
    # truth: logged distance -> true road distance -> true link station
    true_d = np.interp(np.asarray(grid.distance_m), dist, np.asarray(sim["distance_m"], float))
    true_d = true_d + road.distance_m[0]
    truth = {}
    for pc in pieces:
        td = np.interp(pc.distance_m, np.asarray(grid.distance_m), true_d)
        kk = np.clip(np.searchsorted(road.distance_m, td), 0, road.distance_m.size - 1)
        st = np.interp(td, road.distance_m, road.station_m)
        truth[(pc.link_id, pc.pass_id, float(pc.station_m[0]))] = np.where(
            road.link_id[kk] == pc.link_id, st, np.nan)
    return {"pieces": pieces, "truth": truth, "vehicle": f"car{v_id}", "scale_error": scale_err,
            "speed_kmh": speed, "matched": m.matched_share}


def simulate_seed(seed: int, n_passes: int, jobs: int) -> list[dict]:
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as ex:
            return list(ex.map(reconstructed_pass, [seed] * n_passes, range(n_passes)))
    return [reconstructed_pass(seed, k) for k in range(n_passes)]


def registration_errors(out: list[dict], net) -> dict:
    """Per link (>= 200 m): each pass's registered-station error vs truth [m]."""
    by_link = {}
    for o in out:
        for pc in o["pieces"]:
            by_link.setdefault(pc.link_id, []).append((pc, o["truth"][(pc.link_id, pc.pass_id,
                                                                      float(pc.station_m[0]))],
                                                       o["scale_error"]))
    rows = []
    for link_id, items in by_link.items():
        L = net.links[link_id].length_m
        if L < 200 or len(items) < 2:
            continue
        reg = registration.register_link([pc for pc, _, _ in items], L)
        for (pc, tr, scale_error), r in zip(items, reg.registrations):
            e_gps = pc.station_m - tr
            e_reg = r.station(pc.station_m) - tr
            rows.append({"link": link_id, "pass": pc.pass_id, "aligned": r.aligned,
                         "reason": r.reason, "corr": r.alignment.correlation,
                         "sharp": r.alignment.sharpness,
                         "gps_rms": float(np.sqrt(np.nanmean(e_gps ** 2))),
                         "reg_rms": float(np.sqrt(np.nanmean(e_reg ** 2))),
                         "reg_mean": float(np.nanmean(e_reg)),
                         # the true map from logged distance to station has slope 1 / (1 + e)
                         "scale_err": float(r.alignment.scale * (1 + scale_error) - 1),
                         "logged_scale_err": float(scale_error)})
    by = collections.defaultdict(list)
    for r in rows:
        if r["aligned"]:
            by[r["link"]].append(r["reg_mean"])
    for r in rows:      # error about the link's common (absolute-frame) offset
        common = np.mean(by[r["link"]]) if by[r["link"]] else 0.0
        r["rel_rms"] = float(np.sqrt(max(r["reg_rms"] ** 2 - r["reg_mean"] ** 2, 0.0)
                                     + (r["reg_mean"] - common) ** 2))
    return rows


def load_or_simulate(seed: int, n_passes: int, jobs: int, cache: str | None) -> list[dict]:
    """The seed's reconstructed passes, from ``cache`` (a directory) when there."""
    path = Path(cache) / f"fleet_seed{seed}_passes{n_passes}.pkl" if cache else None
    if path is not None and path.is_file():
        with open(path, "rb") as fh:
            return pickle.load(fh)
    out = simulate_seed(seed, n_passes, jobs)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:
            pickle.dump(out, fh)
    return out


@lru_cache(maxsize=64)
def true_segment_iri(seed: int, segment_m: float = 100.0) -> dict:
    net, prof = world(seed)
    out = {}
    for link_id, lp in prof.items():
        grid = np.arange(0.0, net.links[link_id].length_m + 0.125, 0.25)
        out[link_id] = fusion.segment_iri(lp.at(grid), 0.25, segment_m)
    return out


def fusion_errors(out: list[dict], seed: int, n: int, draws: int, fuse_kw: dict,
                  remove_bias: bool = True, min_cover: float = 0.8) -> list[dict]:
    """For ``draws`` random fleets of ``n`` passes per link (among the passes covering at
    least ``min_cover`` of it): per 100 m segment covered by all n, the fused IRI's error [%]
    and whether the interval holds the truth."""
    net, _ = world(seed)
    by_link = {}
    for o in out:
        for pc in o["pieces"]:
            if pc.span_m >= min_cover * net.links[pc.link_id].length_m:
                by_link.setdefault(pc.link_id, []).append(pc)
    rows = []
    for d in range(draws):
        rng = np.random.default_rng(np.random.SeedSequence([seed, n, d, 5]))
        chosen = {k: [v[i] for i in rng.choice(len(v), n, replace=False)]
                  for k, v in by_link.items() if len(v) >= n}
        if not chosen:
            continue
        lengths = {k: net.links[k].length_m for k in chosen}
        nf = fusion.fuse_network(chosen, lengths, remove_vehicle_bias=remove_bias, **fuse_kw)
        for (link_id, lf), seg_m in itertools.product(nf.links.items(), (100.0, 10.0)):
            seg = lf.segments[seg_m]
            t = true_segment_iri(seed, seg_m)[link_id][:seg.iri_m_per_km.size]
            for k in range(t.size):
                if seg.passes[k] >= n and np.isfinite(seg.iri_m_per_km[k]):
                    rows.append({"seed": seed, "n": n, "link": link_id, "k": k, "seg": seg_m,
                                 "truth": float(t[k]), "iri": float(seg.iri_m_per_km[k]),
                                 "err": 100 * (seg.iri_m_per_km[k] / t[k] - 1),
                                 "covered": bool(seg.lower[k] <= t[k] <= seg.upper[k]),
                                 "rejected": len(lf.rejected)})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--calibration-seeds", type=int, default=2,
                    help="seeds 100, 101, ... on which the interval's prior and floor are measured")
    ap.add_argument("--passes", type=int, default=60)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--draws", type=int, default=3)
    ap.add_argument("--cache", default="/tmp/roadpipe_bench_fleet")
    args = ap.parse_args()
    counts = (1, 2, 5, 10, 20)
    # 1. the interval's single-pass prior and floor, on calibration seeds
    cal = {n: [] for n in counts}
    for seed in range(100, 100 + args.calibration_seeds):
        out = load_or_simulate(seed, args.passes, args.jobs, args.cache)
        for n in counts:
            cal[n] += fusion_errors(out, seed, n, args.draws, {})
    fuse_kw = {"single_pass_log_sd": {}, "floor_log_sd": {}, "pass_spread_log_sd": {}}
    for seg in (100.0, 10.0):
        log_err = {n: np.log1p(np.array([r["err"] for r in cal[n] if r["seg"] == seg]) / 100)
                   for n in counts}
        ms = np.array([np.mean(log_err[n] ** 2) for n in counts])
        # n >= 2 (the vehicles' biases removed): mean square error = floor^2 + spread^2 / n
        A = np.column_stack([np.ones(len(counts) - 1), 1.0 / np.array(counts[1:])])
        (f2, r2), *_ = np.linalg.lstsq(A, ms[1:], rcond=None)
        fuse_kw["single_pass_log_sd"][seg] = float(np.sqrt(ms[0]))
        fuse_kw["floor_log_sd"][seg] = float(np.sqrt(max(f2, 0.0)))
        fuse_kw["pass_spread_log_sd"][seg] = float(np.sqrt(max(r2, 0.0)))
        print(f"calibration seeds {list(range(100, 100 + args.calibration_seeds))}, {seg:g} m: "
              f"one pass's log-IRI error rms {np.sqrt(ms[0]):.4f}; n >= 2: floor "
              f"{np.sqrt(max(f2, 0)):.4f}, spread {np.sqrt(max(r2, 0)):.4f} (module defaults "
              f"{fusion.SINGLE_PASS_LOG_SD[seg]}, {fusion.FLOOR_LOG_SD[seg]}, "
              f"{fusion.PASS_SPREAD_LOG_SD[seg]})")
        for n in counts:
            print(f"  n {n:2d}: log-IRI error rms {np.sqrt(ms[counts.index(n)]):.4f}, coverage "
                  "with the defaults "
                  f"{np.mean([r['covered'] for r in cal[n] if r['seg'] == seg]):.3f}")
    # 2. registration and fusion on the reported seeds
    reg_rows, rows, rows_nobias = [], {n: [] for n in counts}, {n: [] for n in counts}
    for seed in range(args.seeds):
        t0 = time.perf_counter()
        out = load_or_simulate(seed, args.passes, args.jobs, args.cache)
        net, _ = world(seed)
        reg_rows += registration_errors(out, net)
        for n in counts:
            rows[n] += fusion_errors(out, seed, n, args.draws, fuse_kw)
            rows_nobias[n] += fusion_errors(out, seed, n, 1, fuse_kw, remove_bias=False)
        print(f"seed {seed}: {time.perf_counter() - t0:.0f} s")
    al = [r for r in reg_rows if r["aligned"]]
    print(f"\nregistration, links >= 200 m: {len(reg_rows)} pieces, {len(al)} aligned")
    print(f"  GPS stationing rms [m]: median {np.median([r['gps_rms'] for r in reg_rows]):.2f}")
    for name, key in (("absolute", "reg_rms"), ("to each other", "rel_rms")):
        v = np.array([r[key] for r in al])
        print(f"  registered, {name} rms [m]: median {np.median(v):.3f}, p90 "
              f"{np.percentile(v, 90):.3f}, over all samples {np.sqrt(np.mean(v ** 2)):.3f}")
    v = np.array([r["scale_err"] for r in al])
    w = np.array([r["logged_scale_err"] for r in al])
    print(f"  distance scale: logged error rms {np.sqrt(np.mean(w ** 2)):.5f}, registered "
          f"{np.sqrt(np.mean(v ** 2)):.5f}")
    reasons = collections.Counter(r["reason"].split(" ")[0] for r in reg_rows if not r["aligned"])
    print(f"  not aligned: {dict(reasons)}")
    print("\n100 m IRI, fused from n passes per link (real reconstructions; "
          f"{args.seeds} seeds x {args.draws} draws)")
    print("  n   segments  |err| med %  p90 %  bias %  coverage  | without vehicle-bias removal: "
          "med  p90")
    for n in counts:
        e = np.array([r["err"] for r in rows[n] if r["seg"] == 100])
        c = np.array([r["covered"] for r in rows[n] if r["seg"] == 100])
        e0 = np.array([r["err"] for r in rows_nobias[n] if r["seg"] == 100])
        print(f"  {n:2d}  {e.size:8d}  {np.median(np.abs(e)):11.2f}  "
              f"{np.percentile(np.abs(e), 90):5.2f}"
              f"  {np.median(e):+6.2f}  {c.mean():8.3f}  |  {np.median(np.abs(e0)):5.2f}"
              f"  {np.percentile(np.abs(e0), 90):5.2f}")
    print("\n10 m IRI, the same fleets")
    print("  n   segments  |err| med %  p90 %  bias %  coverage")
    for n in counts:
        e = np.array([r["err"] for r in rows[n] if r["seg"] == 10])
        c = np.array([r["covered"] for r in rows[n] if r["seg"] == 10])
        print(f"  {n:2d}  {e.size:8d}  {np.median(np.abs(e)):11.2f}  "
              f"{np.percentile(np.abs(e), 90):5.2f}"
              f"  {np.median(e):+6.2f}  {c.mean():8.3f}")
    print(f"\npasses rejected as outliers per link and fleet (n = 10): "
          f"{np.mean([r['rejected'] for r in rows[10] if r['seg'] == 100]):.2f}")


if __name__ == "__main__":
    main()
