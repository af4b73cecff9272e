"""Batch throughput of ``roadpipe reconstruct FILE1 FILE2 ... -o OUT`` with the figures on (the
default): km of road per wall-second, ``--jobs 1`` (in-process, one file after the other) vs the
default ``--jobs`` (one worker process per CPU), in the same run.

Printed, not a timed test. Target: >= 5 km of road per wall-second on 2 cores with the figures
on (a batch of 36 files ran at ~1.1 km/wall-s before ``--jobs`` and the cheaper figure saving).

What it does: the first ``--files`` (default 36) logger files of the survey example
(``results/survey/example/logger/``, ~1 km each; ``make survey`` writes them) normalised to
roadpipe's column names and units as the survey workflow reads them (``read_logger`` with
``config/survey.yaml``'s logger mapping, then ``to_csv``); then, ``--repeats`` (3) times in
alternation, the command on all of them with ``--models results/survey/models --method range``,
serial (``--jobs 1``) and parallel (default jobs). Wall time [s] is the whole command (start-up,
imports, model load, every file, the figures); km of road is the sum of the files'
``reconstructed_span_m``; CPU-s is the children's user+system time (``RUSAGE_CHILDREN``: the
command and its workers). Medians over the repeats; the ratio parallel/serial is of the medians
of the same run. The two runs' outputs are compared file by file (byte for byte).

    .venv/bin/python bench/bench_batch_reconstruct.py [--files 36] [--repeats 3] [--jobs N]

Measured 2026-12-25 13:33-13:39 UTC, the command above with the defaults (36 files, 34.6 km;
2 cores shared with two other sessions' benches, load average 5-6):

- serial (--jobs 1): median 42.7 s wall, 0.81 km/wall-s, 28.1 CPU-s (1.23 km/CPU-s);
- parallel (--jobs 2): median 44.5 s wall, 0.78 km/wall-s, 32.2 CPU-s (1.08 km/CPU-s);
- ratio parallel/serial 0.96; outputs byte-identical.

The ratio is the machine's, not the pool's: the kernel's autogroup scheduling
(``/proc/sys/kernel/sched_autogroup_enabled`` = 1) shares the CPUs between sessions, so while
other sessions are busy this session gets the same ~0.7 core with one process or two (CPU-s /
wall-s: 0.66 serial, 0.72 parallel). On 2 idle cores the parallel run's 32 CPU-s would be
~16 s wall plus the ~2 s start-up (~2 km/wall-s): the 5 km/wall-s target is not reached; the
figures still take ~2/3 of the CPU time (constrained layout and tick creation of matplotlib).

Old vs new in one run (13:39-13:43, same files, /usr/bin/time, two repeats): before (commit
6c6d1f2) 57.5 / 50.8 s wall, 38.2 / 33.8 CPU-s; now --jobs 1 25.6 / 37.7 s wall, 23.0 / 25.0
CPU-s; now --jobs 2 40.8 / 41.7 s wall, 26.8 / 28.0 CPU-s: the figures' cheaper saving (Agg
canvas from the start, the layout run once, one mathtext parser, the IRI bars as one
collection) takes ~1/3 off the CPU time per km; profile.csv, profile.nc, summary.json and
psd.png byte-identical to before, profile.png differs in ~95 antialiased bar-edge pixels.
"""
from __future__ import annotations

import argparse
import filecmp
import json
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "results" / "survey" / "example" / "logger"
MODELS = ROOT / "results" / "survey" / "models"
CONFIG = ROOT / "config" / "survey.yaml"


def normalised_files(files, out: Path) -> list[Path]:
    """The logger files as ``roadpipe reconstruct`` reads them (read_logger -> to_csv), with
    ``config/survey.yaml``'s logger mapping and units."""
    import yaml

    from roadpipe.reconstruction import logger

    lg = yaml.safe_load(CONFIG.read_text())["logger"]
    out.mkdir(parents=True)
    return [logger.read_logger(f, lg["mapping"], accel_units=lg["accel_units"],
                               speed_units=lg["speed_units"], gravity=lg["gravity"])
            .to_csv(out / f.name) for f in files]


def children_cpu_s() -> float:
    """User + system CPU time of the finished children [s]."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def one_batch(files, out: Path, jobs: int | None) -> dict:
    """The command once on ``files`` into ``out``: wall [s], CPU [s], km of road [km]."""
    cmd = [sys.executable, "-m", "roadpipe", "reconstruct", "--quiet", "--method", "range",
           "--models", str(MODELS), *map(str, files), "-o", str(out)]
    if jobs is not None:
        cmd += ["--jobs", str(jobs)]
    c0, w0 = children_cpu_s(), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall, cpu = time.perf_counter() - w0, children_cpu_s() - c0
    km = 0.0
    for s in out.glob("*/summary.json"):
        a, b = json.loads(s.read_text())["reconstructed_span_m"]
        km += (b - a) / 1000.0
    return {"wall_s": wall, "cpu_s": cpu, "km": km}


def same_outputs(a: Path, b: Path) -> bool:
    """Every file of ``a`` equal byte for byte to ``b``'s, and the same file names."""
    names_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    names_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    return names_a == names_b and all(filecmp.cmp(a / n, b / n, shallow=False) for n in names_a)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=36)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=None,
                    help="the parallel run's --jobs (default: the command's default)")
    ap.add_argument("--keep", action="store_true", help="keep the temporary directory")
    args = ap.parse_args()
    sources = sorted(EXAMPLE.glob("drive_*.csv"))[:args.files]
    if len(sources) < args.files:
        print(f"need {args.files} logger files in {EXAMPLE} (make survey), found {len(sources)}")
        return 2
    tmp = Path(tempfile.mkdtemp(prefix="bench_batch_"))
    try:
        files = normalised_files(sources, tmp / "in")
        runs: dict[str, list] = {"serial": [], "parallel": []}
        for rep in range(args.repeats):
            for name, jobs in (("serial", 1), ("parallel", args.jobs)):
                out = tmp / f"{name}_{rep}"
                runs[name].append(one_batch(files, out, jobs))
                r = runs[name][-1]
                print(f"  {name:8s} repeat {rep + 1}: {r['km']:.1f} km in {r['wall_s']:.1f} s wall "
                      f"({r['km'] / r['wall_s']:.2f} km/s), {r['cpu_s']:.1f} CPU-s", flush=True)
        identical = same_outputs(tmp / "serial_0", tmp / "parallel_0")
        med = {}
        for name, rs in runs.items():
            wall = statistics.median(r["wall_s"] for r in rs)
            cpu = statistics.median(r["cpu_s"] for r in rs)
            km = rs[0]["km"]
            med[name] = km / wall
            print(f"{name:8s} {len(files)} files, {km:.1f} km of road: median {wall:.1f} s wall, "
                  f"{med[name]:.2f} km/wall-s, {cpu:.1f} CPU-s ({km / cpu:.2f} km/CPU-s)")
        print(f"ratio parallel/serial (km/wall-s, medians of this run): "
              f"{med['parallel'] / med['serial']:.2f}; outputs byte-identical: {identical}")
    finally:
        if args.keep:
            print(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
