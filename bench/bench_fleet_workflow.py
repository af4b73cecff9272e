"""The fleet workflow at fleet scale: km of road per CPU-second end to end, the cost of adding a
day against the days already there, memory against the number of passes, and the map's
accuracy against the simulated truth.

The fleet is ``roadpipe fleet simulate`` 's example (``--fleet``, e.g. 90 days x 112 passes of
2-3 km on the ~120 km network: the haul truck loaded and empty, the survey's car and bus, the
planted deterioration and bad inputs). The workflow runs on a view of its first days (a folder
of links to the day folders), grown in steps (``--steps``, e.g. 10,30: days 1-10, then 11-30
added), then one more day is added alone. Per step: the jobs' CPU time and peak memory from
Snakemake's ``benchmark:`` files (every job: its process start and imports included), the km
of road of the used drives (drives.csv), and after the last step the fused 100 m IRI against
``roadpipe.fleet.fleet_example.true_segment_iri`` at the last day, the deterioration test on
the planted segments and on the others, and the localized events against the planted potholes.
Snakemake runs with ``--rerun-triggers mtime input``: a step measures what new data costs, not
an edit of the code between steps.

Measured (2026-12-25, --steps 20,44: days 1-20, 21-44, then 45, of the 90-day x 112-pass
fleet; 5,041 files, 12,216 km; CPU from the jobs' benchmarks):

=========  ======  =====  ======  ========  ==================================  ===============
step       passes  km     CPU-s   km/CPU-s  drives / summaries / refs / map     peak RSS [MB]
=========  ======  =====  ======  ========  ==================================  ===============
1-20        2,241  5,422     441      12.3  252 / 135 / 47 / 7.7                day 316, map 571
21-44       2,688  6,522     487      13.4  295 / 179 / - / 12.8                day 319, map 932
+45           112    272      32       8.5  14.2 / 7.1 / - / 10.8               day 313, map 944
=========  ======  =====  ======  ========  ==================================  ===============

(the map's peak after the days' profile sums were added up as read: 404 MB at 20 days, 518 MB
at 45.) Map on day 45: 1,031 of 1,260 segments with an IRI, |IRI error| median 1.09 %, p90
3.09 %, coverage 0.919; planted +20 % segments flagged 10/10, others 7.0 % (BH 1.4 %) of 1,021;
new potholes 2 of 4 within 2 m (1.44, 1.90, 3.01 m, one missed).

Then days 46-90 added to the same results (snakemake -j1, the same triggers; --evaluate-only
scored it): 10,081 files (9,965 ok, 114 refused, 1 partial, 1 duplicate), 24,186 km in 1,727
CPU-s over every job (14.0 km/CPU-s); the map job 15 CPU-s, 705 MB. Day 90: 1,032 segments
with an IRI, |error| median 1.06 %, p90 3.21 %, coverage 0.905; planted segments 1/10 flagged
(their last two windows both after the change), others 3.2 % (BH 0.3 %); new potholes 9/9
found, 7 within 2 m; 26 places confirmed, 36 not.

    .venv/bin/python bench/bench_fleet_workflow.py --fleet /work/fleet_month \\
        --results /work/fleet_bench --steps 10,30 [--jobs 2]
"""
from __future__ import annotations

import argparse
import glob
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from roadpipe.fleet import fleet_example as fe

ROOT = Path(__file__).resolve().parents[1]


def benchmarks(results: Path) -> pd.DataFrame:
    rows = []
    for f in glob.glob(str(results / "benchmarks" / "**" / "*.tsv"), recursive=True):
        d = pd.read_csv(f, sep="\t")
        rel = Path(f).relative_to(results / "benchmarks")
        d["rule"] = rel.parts[0].removesuffix(".tsv")
        d["day"] = rel.stem if len(rel.parts) > 1 else ""
        d["mtime"] = Path(f).stat().st_mtime
        rows.append(d)
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def run_step(view: Path, days: list, cfg_path: Path, jobs: int) -> dict:
    for d in days:
        link = view / d.name
        if not link.exists():
            link.symlink_to(d.resolve(), target_is_directory=True)
    t0 = time.time()
    proc = subprocess.run([sys.executable, "-m", "snakemake", "-s",
                           str(ROOT / "workflow" / "Snakefile.fleet"), "-j", str(jobs),
                           "--keep-going", "all", "--rerun-triggers", "mtime", "input",
                           "--configfile", str(cfg_path)],
                          cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"workflow failed:\n{proc.stderr[-3000:]}")
    return {"wall_s": time.time() - t0, "start": t0}


def evaluate(fleet: Path, res: Path, last: str, all_days: list, reference_days: int) -> None:
    """The map of ``res`` against the fleet's truth on day ``last``: IRI error and coverage,
    the deterioration test on the planted segments and the others, the new potholes."""
    spec = fe.read_spec(fleet)
    truth = {(t["link"], int(t["segment"])): t["iri_m_per_km"]
             for t in fe.true_segment_iri(spec, last)}
    import geopandas as gpd   # noqa: PLC0415
    gdf = gpd.read_file(res / "map" / "segments.gpkg")
    e, cov = [], []
    for r in gdf.itertuples():
        t = truth.get((r.link_id, int(r.segment)))
        if t is None or not np.isfinite(r.iri_m_per_km):
            continue
        e.append(100 * (r.iri_m_per_km / t - 1))
        cov.append(r.iri_low <= t <= r.iri_high)
    e = np.abs(e)
    print(f"\nmap at {last}: {len(e)} of {len(gdf)} segments with an IRI; |IRI error| median "
          f"{np.median(e):.2f} %, p90 {np.percentile(e, 90):.2f} %; 90 % interval coverage "
          f"{np.mean(cov):.3f}")
    ch = pd.read_csv(res / "map" / "changes.csv")
    planted = pd.read_csv(fleet / "truth" / "changes.csv")
    print(f"planted changes:\n{planted.to_string()}")
    ch_key = set(zip(ch.link_id, ch.segment))
    planted = planted.rename(columns={"link": "link_id"})
    rough = planted[planted.kind == "roughening"]
    hit = []
    for p in rough.itertuples():
        k = (p.link_id, int(p.start_m // 100))
        if k in ch_key:
            hit.append(bool(ch.set_index(["link_id", "segment"]).loc[k, "flagged"]))
    others = ch[[k not in {(p.link_id, int(p.start_m // 100)) for p in rough.itertuples()}
                 for k in zip(ch.link_id, ch.segment)]]
    print(f"deterioration test (last 14 days against the 14 before): planted segments flagged "
          f"{sum(hit)}/{len(hit)}; others flagged {others.flagged.mean():.3f} "
          f"(BH {others.flagged_bh.mean():.3f}) of {len(others)}")
    ev = pd.read_csv(res / "map" / "events.csv")
    holes = planted[planted.kind == "pothole"]
    ref_end = all_days[reference_days - 1].name
    found = []
    for p in holes.itertuples():     # new ones only: after the reference days, by the last day
        if not ref_end < p.date <= last:
            continue
        d = ev.loc[ev.link_id == p.link_id, "station_m"] - 0.5 * (p.start_m + p.end_m)
        found.append(float(d.abs().min()) if len(d) else np.inf)
    print(f"new potholes (after the reference days): {sum(np.array(found) <= 2.0)}/{len(found)} "
          f"found within 2 m (distances {np.round(found, 2).tolist()}); {len(ev)} events in all "
          f"(one per place; {len(ev) - sum(np.array(found) <= 2.0)} not at a planted pothole)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fleet", required=True, type=Path)
    ap.add_argument("--results", required=True, type=Path)
    ap.add_argument("--steps", default="10,30", help="cumulative day counts, then +1 day")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--reference-days", type=int, default=3)
    ap.add_argument("--evaluate-only", action="store_true",
                    help="score the map already in --results on the view's last day")
    args = ap.parse_args()
    if args.evaluate_only:
        view = sorted((args.results / "drives_view").iterdir())
        evaluate(args.fleet, args.results / "results", view[-1].name,
                 sorted(p for p in (args.fleet / "drives").iterdir() if p.is_dir()),
                 args.reference_days)
        return
    all_days = sorted(p for p in (args.fleet / "drives").iterdir() if p.is_dir())
    steps = [int(s) for s in args.steps.split(",")]
    steps.append(steps[-1] + 1)
    if steps[-1] > len(all_days):
        sys.exit(f"{args.fleet}: {len(all_days)} days, the steps need {steps[-1]}")
    args.results.mkdir(parents=True, exist_ok=True)
    view = args.results / "drives_view"
    view.mkdir(exist_ok=True)
    cfg = {"results_dir": str(args.results / "results"), "drives_dir": str(view),
           "network": str(args.fleet / "network.geojson"),
           "vehicles": str(args.fleet / "vehicles.yaml"),
           "reference_days": args.reference_days}
    cfg_path = args.results / "fleet.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg))
    res = Path(cfg["results_dir"])
    report = []
    for n in steps:
        r = run_step(view, all_days[:n], cfg_path, args.jobs)
        b = benchmarks(res)
        new = b[b.mtime >= r["start"] - 1]
        drives = pd.read_csv(res / "map" / "drives.csv")
        used = drives.status.isin(("ok", "partial"))
        km_new = float(drives.loc[used & drives.date.isin(set(new.day) - {""}), "km"].sum())
        passes_new = int(drives.date.isin(set(new.day) - {""}).sum())
        rss = new.groupby("rule").max_rss.max().to_dict()
        cpu = new.groupby("rule").cpu_time.sum().to_dict()
        row = {"days": n, "passes_total": int(len(drives)), "wall_s": r["wall_s"],
               "new_days": int(new.loc[new.rule == "fleet_day_drives", "day"].nunique()),
               "new_passes": passes_new, "km_new": km_new,
               "cpu_s": float(new.cpu_time.sum()), "cpu_by_rule": cpu, "max_rss_mb": rss}
        row["km_per_cpu_s"] = km_new / row["cpu_s"] if row["cpu_s"] else float("nan")
        report.append(row)
        (args.results / f"map_step_{n}.json").write_text((res / "map" / "summary.json")
                                                         .read_text())
        print(f"days 1-{n}: +{row['new_days']} days, {passes_new} passes, {km_new:.0f} km in "
              f"{row['cpu_s']:.0f} CPU-s ({row['km_per_cpu_s']:.1f} km/CPU-s), wall "
              f"{row['wall_s']:.0f} s; CPU by rule {json.dumps({k: round(v, 1) for k, v in cpu.items()})}; "
              f"peak RSS [MB] {json.dumps({k: round(v) for k, v in rss.items()})}", flush=True)
    evaluate(args.fleet, res, all_days[steps[-1] - 1].name, all_days, args.reference_days)
    (args.results / "report.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
