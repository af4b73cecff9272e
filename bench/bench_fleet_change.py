"""Change over time measured on real range-model reconstructions: planted +20 % IRI segments
and new potholes found between 10 passes before and 10 after, false alarms on what did not
change.

Per seed the fusion bench's world (``bench_fleet_fusion.world``: a 3 x 3 network, a true
profile per link) and its 60 cached "before" passes (``/tmp/roadpipe_bench_fleet``, real
reconstructions). The "after" road: per link (>= 300 m) one interior 100 m segment with its
profile scaled by 1.2 (ramped over 2 m inside each end, so its true IRI rises ~20 %), and one
pothole (:func:`roadpipe.physics.road.pothole`, width 1 m, depth 3 or 5 cm alternately by link)
at a random station in another interior segment. ``--after`` new passes are driven over the
after road (:func:`bench_fleet_fusion.reconstructed_pass` with the world swapped: the same
cars, simulation, REAL reconstruction, map matching), cached. Per link: 10 before and 10 after
passes covering >= 80 % of it (drawn ``--draws`` times); all registered together
(:func:`roadpipe.fleet.registration.register_link`), the vehicles' biases estimated from them
(:func:`roadpipe.fleet.fusion.vehicle_biases`), the deterioration test per 100 m segment
(:func:`roadpipe.fleet.change.link_change`, alpha 0.05) and new localized events
(:func:`roadpipe.fleet.change.link_events`). A null: the 60 before passes alone, split at
random into 10 "before" and 10 "after" — no road changed. Segments scored: those covered
wholly by >= 8 passes in each window. No stand-in: every figure is from real reconstructions
(the after passes ~50 s a seed on 2 cores, cached; the analysis ~6 min for 4 seeds x 3 draws).

Measured (2026-12-25, seeds 0-3, 3 draws of 10 + 10 passes per link, alpha 0.05 per segment):

====================  ========  =======  ==========  ==============  ================
100 m segments        segments  flagged  true ratio  measured ratio  flagged per seed
====================  ========  =======  ==========  ==============  ================
planted +20 %              120    1.000       1.196           1.190  1.000-1.000
unchanged (planted         195    0.056       1.000           0.994  0.000-0.130
world)
null split (no            427    0.054       1.000           1.000  0.021-0.092
change at all)
neighbour of a             214    0.093       1.000           0.998  0.017-0.228
planted segment
holding a pothole           87    0.931       1.147           1.185  0.833-1.000
====================  ========  =======  ==========  ==============  ================

One pass's pooled log-IRI sd 0.0275 (the fusion's prior 0.026): the difference of two
10-pass means has se 0.012, so a +3.6 % change is found with 90 % power at alpha 0.05; +20 %
is 15 se. Unchanged segments flagged 0.55 per km (alpha's 0.50); Benjamini-Hochberg at
q 0.05 over all segments keeps the planted 1.000 and flags 0.026 of the unchanged. The
neighbours of a planted segment (true ratio 1.000-1.005: the IRI's and the reconstruction's
memory carry a few metres of the change over) are flagged 9 %.

Potholes (width 1 m), 10 new passes against the fused reference of the 10 before:
3 cm found 60 of 60, 5 cm 60 of 60; station error median 0.20 / 0.23 m, max 0.72 m (target
2 m); apparent depth (the new passes' mean difference, as reconstructed) median 2.6 / 4.4 cm;
shown by median 10 of 10 passes (min 7). False events: 1 in 75 km of links with potholes
planted (after the shadow rule; without it the ringing 9-18 m after a pothole gave ~0.4 per
pothole), 1 in 56 km of the null split.

    .venv/bin/python bench/bench_fleet_change.py [--seeds 4] [--after 40] [--jobs 2]
"""
from __future__ import annotations

import argparse
import pickle
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_fleet_fusion as bff  # noqa: E402

from roadpipe.fleet import change, fusion, passes, registration  # noqa: E402
from roadpipe.physics import road  # noqa: E402

RAMP_M = 2.0
POTHOLE_WIDTH_M = 1.0
DEPTHS_M = (0.03, 0.05)


def planted(seed: int) -> dict:
    """Per link: the +20 % segment index and the pothole's (centre station [m], depth [m])."""
    net, prof = bff.world(seed)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 2020]))
    out = {}
    for i, (link_id, lp) in enumerate(prof.items()):
        n_seg = int(lp.length_m // 100)
        if n_seg < 3:
            continue
        inner = list(range(1, n_seg - 1)) if n_seg >= 4 else [1]
        k = int(rng.choice(inner))
        others = [j for j in range(n_seg) if abs(j - k) >= 2] or [j for j in range(n_seg)
                                                                   if j != k]
        j = int(rng.choice(others))
        lo, hi = j * 100.0 + 10.0, min((j + 1) * 100.0, lp.length_m - 10.0) - 10.0
        out[link_id] = {"segment": k, "pothole_m": float(rng.uniform(lo, hi)),
                        "depth_m": DEPTHS_M[i % 2]}
    return out


def after_world(seed: int):
    net, prof = bff.world(seed)
    plan = planted(seed)
    new = {}
    for link_id, lp in prof.items():
        z = np.asarray(lp.elevation_m, float).copy()
        s = np.asarray(lp.station_m, float)
        if link_id in plan:
            p = plan[link_id]
            a, b = 100.0 * p["segment"], 100.0 * (p["segment"] + 1)
            ramp = np.clip(np.minimum(s - a, b - s) / RAMP_M, 0, 1)
            z = z * (1 + 0.2 * np.sin(0.5 * np.pi * ramp) ** 2)
            z = z + road.pothole(s, p["pothole_m"] - POTHOLE_WIDTH_M / 2, POTHOLE_WIDTH_M,
                                 -p["depth_m"])
        new[link_id] = passes.LinkProfile(s, z, lp.iso_class, lp.gd_n0_m3, lp.length_m)
    return net, new


def _after_pass(seed, k):
    return bff.reconstructed_pass(seed, k)


def after_passes(seed: int, n: int, jobs: int, cache: str) -> list[dict]:
    path = Path(cache) / f"change_seed{seed}_after{n}.pkl"
    if path.is_file():
        with open(path, "rb") as fh:
            return pickle.load(fh)
    w = after_world(seed)
    bff.world = lambda s, _w=w: _w          # the after road for the (forked) workers
    ks = [1000 + j for j in range(n)]
    try:
        if jobs > 1:
            with ProcessPoolExecutor(jobs) as ex:
                out = list(ex.map(_after_pass, [seed] * n, ks))
        else:
            out = [_after_pass(seed, k) for k in ks]
    finally:
        bff.world = _world_orig
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        pickle.dump(out, fh)
    return out


_world_orig = bff.world


def true_ratio(seed: int) -> dict:
    """Per link: true after / before IRI per 100 m segment."""
    net, before = bff.world(seed)
    _, after = after_world(seed)
    out = {}
    for link_id in before:
        g = np.arange(0.0, net.links[link_id].length_m + 0.125, 0.25)
        out[link_id] = (fusion.segment_iri(after[link_id].at(g), 0.25, 100.0)
                        / fusion.segment_iri(before[link_id].at(g), 0.25, 100.0))
    return out


def _covering(out, net, min_cover=0.8):
    by = {}
    for o in out:
        for pc in o["pieces"]:
            if pc.span_m >= min_cover * net.links[pc.link_id].length_m:
                by.setdefault(pc.link_id, []).append(pc)
    return by


def run_link(link_id, before, after, length_m, alpha=0.05):
    pieces = before + after
    reg = registration.register_link(pieces, length_m)
    obs = []
    for p, r in zip(pieces, reg.registrations):
        if r.aligned:
            s = fusion.segment_iri(registration.on_grid(p, r.alignment, reg.grid_m), 0.25, 100.0)
            obs += [(p.vehicle_id, (link_id, k), v) for k, v in enumerate(s)]
    biases = fusion.vehicle_biases(obs)
    dates = {p.pass_id: (0.0 if q < len(before) else 365.0) for q, p in enumerate(pieces)}
    ch = change.link_change(reg, pieces, dates, 180.0, biases, alpha=alpha)
    ev = change.link_events(reg, pieces, dates, 180.0, biases)
    return ch, ev, reg


def evaluate(seed, before_out, after_out, draws, null=False):
    net, _ = bff.world(seed)
    plan = planted(seed)
    ratio = true_ratio(seed)
    by_b = _covering(before_out, net)
    by_a = _covering(after_out, net) if not null else None
    rows, events = [], []
    for d in range(draws):
        rng = np.random.default_rng(np.random.SeedSequence([seed, d, 31, int(null)]))
        for link_id in sorted(by_b):
            L = net.links[link_id].length_m
            if null:
                pool = by_b[link_id]
                if len(pool) < 20:
                    continue
                pick = rng.choice(len(pool), 20, replace=False)
                b, a = [pool[i] for i in pick[:10]], [pool[i] for i in pick[10:]]
            else:
                if link_id not in plan or len(by_b[link_id]) < 10 or \
                        len(by_a.get(link_id, [])) < 10:
                    continue
                b = [by_b[link_id][i] for i in rng.choice(len(by_b[link_id]), 10, replace=False)]
                a = [by_a[link_id][i] for i in rng.choice(len(by_a[link_id]), 10, replace=False)]
            ch, ev, reg = run_link(link_id, b, a, L)
            p = plan.get(link_id)
            for k, t in enumerate(ch.tests):
                if t.n_before < 8 or t.n_after < 8:
                    continue
                kind = "null"
                if not null and p is not None:
                    if k == p["segment"]:
                        kind = "planted"
                    elif int(p["pothole_m"] // 100) == k:
                        kind = "pothole-seg"
                    elif abs(k - p["segment"]) == 1:
                        kind = "neighbour"
                rows.append({"seed": seed, "draw": d, "link": link_id, "k": k, "kind": kind,
                             "flag": t.flagged, "p": t.p_value, "ratio": t.ratio,
                             "true": float(ratio[link_id][k]) if not null else 1.0,
                             "log_sd": ch.log_sd})
            # events: planted potholes matched within 2 m; anything else is a false event
            covered = float(np.sum(np.isfinite(ch.start_m)) * 100.0)
            truth = [] if null or p is None else [(p["pothole_m"], p["depth_m"])]
            found = [False] * len(truth)
            for e in ev:
                hit = [i for i, (s0, _) in enumerate(truth) if abs(e.station_m - s0) <= 2.0]
                if hit:
                    found[hit[0]] = True
                    events.append({"seed": seed, "kind": "hit", "depth": truth[hit[0]][1],
                                   "err": e.station_m - truth[hit[0]][0],
                                   "apparent": e.apparent_depth_m, "passes": e.passes,
                                   "peak": e.peak_m_per_km,
                                   "km": 0.0})
                else:
                    near = any(abs(e.station_m - s0) <= 25.0 for s0, _ in truth)
                    events.append({"seed": seed, "kind": "false", "km": 0.0, "near": near,
                                   "peak": e.peak_m_per_km,
                                   "station": e.station_m, "link": link_id, "passes": e.passes})
            for i, f in enumerate(found):
                if not f:
                    events.append({"seed": seed, "kind": "miss", "depth": truth[i][1],
                                   "km": 0.0, "link": link_id})
            events.append({"seed": seed, "kind": "link", "km": covered / 1000.0})
    return rows, events


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--after", type=int, default=40)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--draws", type=int, default=3)
    ap.add_argument("--cache", default="/tmp/roadpipe_bench_fleet")
    args = ap.parse_args()
    all_rows, all_ev, null_rows, null_ev = [], [], [], []
    for seed in range(args.seeds):
        before = bff.load_or_simulate(seed, 60, args.jobs, args.cache)
        after = after_passes(seed, args.after, args.jobs, args.cache)
        r, e = evaluate(seed, before, after, args.draws)
        rn, en = evaluate(seed, before, None, args.draws, null=True)
        all_rows += r
        all_ev += e
        null_rows += rn
        null_ev += en
        pl = [x for x in r if x["kind"] == "planted"]
        nu = [x for x in r if x["kind"] == "null"]
        print(f"seed {seed}: planted {np.mean([x['flag'] for x in pl]):.3f} of {len(pl)}, "
              f"unchanged flagged {np.mean([x['flag'] for x in nu]):.3f} of {len(nu)}, "
              f"null split flagged {np.mean([x['flag'] for x in rn]):.3f} of {len(rn)}; "
              f"potholes hit {sum(x['kind'] == 'hit' for x in e)}, missed "
              f"{sum(x['kind'] == 'miss' for x in e)}, false "
              f"{sum(x['kind'] == 'false' for x in e)}")
    print("\n100 m deterioration test, alpha 0.05, 10 passes before and 10 after "
          "(real reconstructions)")
    print("  kind          segments  flagged  true ratio median  measured ratio median")
    for kind, rows in (("planted +20%", [x for x in all_rows if x["kind"] == "planted"]),
                       ("unchanged", [x for x in all_rows if x["kind"] == "null"]),
                       ("neighbour", [x for x in all_rows if x["kind"] == "neighbour"]),
                       ("pothole seg", [x for x in all_rows if x["kind"] == "pothole-seg"]),
                       ("null split", null_rows)):
        if not rows:
            continue
        f = np.array([x["flag"] for x in rows])
        per_seed = [np.mean([x["flag"] for x in rows if x["seed"] == s])
                    for s in sorted({x["seed"] for x in rows})]
        print(f"  {kind:12s}  {len(rows):8d}  {f.mean():7.3f}  "
              f"{np.median([x['true'] for x in rows]):17.3f}  "
              f"{np.median([x['ratio'] for x in rows]):21.3f}   per seed "
              f"{min(per_seed):.3f}-{max(per_seed):.3f}")
    nu = [x for x in all_rows if x["kind"] == "null"] + null_rows
    bh = change.benjamini_hochberg([x["p"] for x in all_rows])
    print(f"  pooled pass log sd median {np.median([x['log_sd'] for x in all_rows]):.4f}; "
          f"unchanged flagged per km {10 * np.mean([x['flag'] for x in nu]):.2f} (alpha "
          f"gives {change.expected_false_alarms_per_km(0.05):.2f}); with Benjamini-Hochberg "
          f"q 0.05 over all segments: planted "
          f"{np.mean([b for b, x in zip(bh, all_rows) if x['kind'] == 'planted']):.3f}, "
          f"unchanged {np.mean([b for b, x in zip(bh, all_rows) if x['kind'] == 'null']):.3f}")
    print("\npotholes (width 1 m), 10 new passes against the fused before reference")
    for depth in DEPTHS_M:
        hits = [x for x in all_ev if x["kind"] == "hit" and x["depth"] == depth]
        miss = [x for x in all_ev if x["kind"] == "miss" and x["depth"] == depth]
        err = np.abs([x["err"] for x in hits]) if hits else np.array([np.nan])
        print(f"  {100 * depth:.0f} cm: found {len(hits)} of {len(hits) + len(miss)}; "
              f"station error median {np.median(err):.2f} m, max {np.max(err):.2f} m; apparent "
              f"depth median {100 * np.median([x['apparent'] for x in hits] or [np.nan]):.1f} cm")
    for name, ev in (("planted world", all_ev), ("null split", null_ev)):
        km = sum(x["km"] for x in ev)
        nf = sum(x["kind"] == "false" for x in ev)
        near = sum(x["kind"] == "false" and x["near"] for x in ev)
        print(f"  false events, {name}: {nf} in {km:.1f} km of links ({nf / max(km, 1e-9):.2f}"
              f" per km), {near} of them within 25 m of a planted pothole")
    hits = [x for x in all_ev if x["kind"] == "hit"]
    print(f"  passes showing a found pothole: median {np.median([x['passes'] for x in hits]):.0f}"
          f" of 10, min {min(x['passes'] for x in hits)}; its difference's continuous IRI "
          f"peak median {np.median([x['peak'] for x in hits]):.1f} m/km")


if __name__ == "__main__":
    main()
