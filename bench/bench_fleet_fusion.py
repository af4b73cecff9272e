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
reconstructions.

    .venv/bin/python bench/bench_fleet_fusion.py [--seeds 4] [--passes 60] [--jobs 2]
"""
from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from functools import lru_cache

import numpy as np
import yaml

from roadpipe.applications import survey_example
from roadpipe.applications.reconstruct import ROUTES, resolve_method
from roadpipe.fleet import matching, passes, registration, simulate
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
                                                                      float(pc.station_m[0]))]))
    rows = []
    for link_id, items in by_link.items():
        L = net.links[link_id].length_m
        if L < 200 or len(items) < 2:
            continue
        reg = registration.register_link([pc for pc, _ in items], L)
        for (pc, tr), r in zip(items, reg.registrations):
            e_gps = pc.station_m - tr
            e_reg = r.station(pc.station_m) - tr
            rows.append({"link": link_id, "pass": pc.pass_id, "aligned": r.aligned,
                         "reason": r.reason, "corr": r.alignment.correlation,
                         "sharp": r.alignment.sharpness,
                         "gps_rms": float(np.sqrt(np.nanmean(e_gps ** 2))),
                         "reg_rms": float(np.sqrt(np.nanmean(e_reg ** 2))),
                         "reg_mean": float(np.nanmean(e_reg))})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--passes", type=int, default=60)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    for seed in range(args.seeds):
        t0 = time.perf_counter()
        out = simulate_seed(seed, args.passes, args.jobs)
        net, _ = world(seed)
        print(f"seed {seed}: {len(out)} passes in {time.perf_counter() - t0:.0f} s")
        rows = registration_errors(out, net)
        al = [r for r in rows if r["aligned"]]
        print(f"  pieces {len(rows)} aligned {len(al)}; GPS rms med "
              f"{np.median([r['gps_rms'] for r in rows]):.2f}; reg rms med "
              f"{np.median([r['reg_rms'] for r in al]):.3f} p90 "
              f"{np.percentile([r['reg_rms'] for r in al], 90):.3f}; "
              f"all-sample rms {np.sqrt(np.mean([r['reg_rms'] ** 2 for r in al])):.3f}")
        import collections
        mean_by_link = collections.defaultdict(list)
        for r in al:
            mean_by_link[r["link"]].append(r["reg_mean"])
        rel = [np.sqrt(max(r["reg_rms"] ** 2 - r["reg_mean"] ** 2, 0) + (r["reg_mean"] - np.mean(mean_by_link[r["link"]])) ** 2) for r in al]
        print("  relative rms med %.3f p90 %.3f all %.3f; link common offsets %s" % (np.median(rel), np.percentile(rel, 90), np.sqrt(np.mean(np.square(rel))), [round(float(np.mean(v)), 2) for v in mean_by_link.values()]))
        for r in sorted(al, key=lambda r: -r["reg_rms"])[:6]:
            print("   worst:", {k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()})


if __name__ == "__main__":
    main()
