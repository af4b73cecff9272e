"""Survey throughput and memory (issue 13, "4. Scale"): km of road per CPU-second, peak RSS.

Printed, not a timed test. Target in the issue: >= 20 km per CPU-second for the default method
(range, one RangeLinear) with the models loaded once, memory not growing with the files.

What it does, all in a temporary directory (removed at the end unless ``--keep``):

1. models: the car's range model from ``config/survey.yaml`` with fewer training drives
   (``--training-drives``, default 24 of 500 m; the config's ``range_linear`` spec unchanged,
   so the model reconstructs at the cost of the real one) via ``survey.training_responses``
   + ``survey_model.fit_range_model``;
2. logger files: ``max(--files, --big)`` (default 1000) distinct files of the example survey x
   ``example.length_m`` (1 km) by ``survey_example.example_logger_file`` (the car as the config names
   it; each file its own road, speed profile, payload and noise), generated on two processes;
3. (a) the first ``--files`` (50) through ``survey.process_drive`` (read_logger -> the record
   in memory -> reconstruct.run: profile.csv, summary.json -> segments.csv, profile.erd,
   localized.csv), as the survey workflow runs each drive; CPU time by ``time.process_time()``
   around each call, and where it goes;
4. the same 50 files with the model cache cleared before each file (= a model load per file);
5. (b) a 1000 km set: the 1000 distinct drives x 1 km (distinct, so that nothing a drive
   designs for its own speed or length — the payload proxy's band-pass, the FIR's spectrum —
   is found in a cache the earlier drives warmed), each into its own output folder, removed
   after the file (disk stays bounded; it does not touch the memory measured); peak RSS
   (``ru_maxrss``) and current RSS after 10, 100 and 1000 files;
6. (c) ``roadpipe reconstruct`` on 10 normalised files: one process per file vs one batch
   process (children's CPU time, ``RUSAGE_CHILDREN``): what the batch's single start-up and
   model load save.

A fixed reference workload (:func:`machine_reference_ms`) is timed at the start and the end:
this machine's speed drifts (40 % within one run on 2026-12-16), so compare figures as ratios.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_survey.py [--files 50] [--big 1000]

(4 min with the defaults on 2026-12-18, 10 on 2026-12-16; over a third of it generating
the 1000 files, 423 MB in /tmp;
``--big 100`` for a quick look.)

Measured 2026-12-18 ~21:25 (commit abd57c1's survey path; this session's machine is an AMD
EPYC, 2 cores, one thread used, nothing else running), the command above with the defaults:
models from 24 training drives (10.4 s), 1000 logger files (423 MB, 73 s on two processes).
The reference workload took 19.7 ms at the start and 18.8 ms at the end. A 1 km file
reconstructs 0.96 km (the model's tap windows at the ends):

- (a) 50 files x 1 km, models loaded once: **21.29 km per CPU-second** over all 50, the first
  file 923 ms (lazy imports), median 27 ms per file (read_logger 5.8 ms, resampling 4.3, the
  model 2.4, assessment 2.4, profile.csv + summary.json 4.0, segments.csv 2.7, profile.erd +
  localized 2.5).
- the same 50 with the model cache cleared before each file: median 29 ms, the load 1.9 ms.
- (b) 1000 distinct drives x 1 km (962.5 km): 29.6 CPU-s = **32.50 km per CPU-second**, median
  28 ms per file. Peak RSS 181.6 MB after the imports, 298.6 MB after 10, 100 and 1000 files
  (current 280.9 / 281.4 / 277.7 MB): memory does not grow with the number of files.
- (c) ``roadpipe reconstruct`` on 10 normalised 1 km files: one process per file 3.02 CPU-s
  per file; one batch process 0.93 CPU-s.
- Target >= 20 km per CPU-second: met in (a) and (b) on this machine.

Nearly the same code measured 2026-12-16 on that day's machine, whose reference workload took
42.7 ms at the start and 60.4 ms at the end (2.2-3.2x today's): (a) 14.6 km per CPU-second
without its first file, (b) **11.70**, median 83 ms per file, peak RSS 288.3 MB. Today's (b)
over that day's is 2.8x, inside the reference workload's 2.2-3.2x: the survey path changed
between the two only in how summary.json's values are cleaned (io._jsonable); the machine
changed. So the target holds on a machine as fast as today's and not on one as slow as
2026-12-16's; compare figures as ratios to the reference workload. That day, against the
starting code 99715b1 in one run (20 files x 2, alternating three times): old 115.0 / 122.0 /
106.6 ms, new 73.4 / 60.2 / 58.2 ms median per file, 1.6-2.0x.
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse  # noqa: E402
import functools  # noqa: E402
import multiprocessing  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402
from pathlib import Path  # noqa: E402

import yaml  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # KiB on Linux


def current_rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


#: CPU seconds spent in each wrapped function (inclusive), and call counts.
CPU = defaultdict(float)
CALLS = defaultdict(int)


def _timed(owner, name: str, label: str) -> None:
    """Wrap ``owner.name`` to add its process time to CPU[label] (skipped if it is gone)."""
    fn = getattr(owner, name, None)
    if fn is None:
        print(f"note: {owner.__name__}.{name} not found; not in the breakdown")
        return

    @functools.wraps(fn)
    def wrapper(*a, **k):
        t0 = time.process_time()
        try:
            return fn(*a, **k)
        finally:
            CPU[label] += time.process_time() - t0
            CALLS[label] += 1

    setattr(owner, name, wrapper)


def instrument() -> None:
    from matplotlib.figure import Figure

    from roadpipe.reconstruction import logger

    from roadpipe.applications import reconstruct
    from roadpipe.applications import survey

    from roadpipe import io
    from roadpipe.reconstruction import reconstructors

    _timed(logger, "read_logger", "read_logger")
    _timed(logger.LoggerRecord, "to_csv", "normalised.csv")
    _timed(reconstruct, "record_from_logger", "run: record_from_logger")
    _timed(io, "write_csv_columns", "run: profile.csv")
    _timed(io, "write_netcdf", "run: profile.nc")

    _timed(reconstruct, "run", "reconstruct.run")
    _timed(reconstruct, "load_model_set", "model load")
    _timed(reconstruct, "read_record", "run: read_record")
    _timed(reconstruct, "resample", "run: resample")
    _timed(reconstruct, "check_units", "run: check_units")
    _timed(reconstructors.RangeLinear, "reconstruct", "run: model")
    _timed(reconstruct, "assess_profile", "run: assess")
    _timed(reconstruct, "write_outputs", "run: write_outputs")
    _timed(reconstruct, "profile_figure", "run: figures")
    _timed(reconstruct, "psd_figure", "run: figures")
    _timed(Figure, "savefig", "run: figures")
    _timed(survey, "_segment_rows", "segments.csv")
    _timed(survey, "drive_exports", "profile.erd + localized")


def machine_reference_ms(repeats: int = 7) -> float:
    """Median CPU time [ms] of a fixed workload (a pure-Python loop, a NumPy sort and FFT):
    how fast this machine is right now, so figures from different days or machines can be
    compared as ratios (the machines here vary ~3x from day to day)."""
    import numpy as np

    x = np.random.default_rng(0).normal(size=1 << 18)
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        sum(i * i for i in range(200_000))
        np.sort(x)
        np.fft.rfft(x)
        times.append(time.process_time() - t0)
    return 1000.0 * sorted(times)[len(times) // 2]


def make_models(cfg: dict, vehicle_cfg: dict, models: Path, drives: int) -> float:
    from roadpipe.applications import survey, survey_model

    t0 = time.perf_counter()
    cfg = yaml.safe_load(yaml.safe_dump(cfg))
    cfg["training"].update(drives=drives)
    resp = survey.training_responses(cfg, vehicle_cfg)
    survey_model.fit_range_model(resp, cfg, models)
    return time.perf_counter() - t0


def prepare(cfg_path: str, tmp: Path, n_files: int, drives: int) -> None:
    """Models and logger files (run in a child process: training's memory is not the survey's)."""
    from roadpipe.applications import survey_example
    from roadpipe.physics import vehicle

    cfg = yaml.safe_load(Path(cfg_path).read_text())
    vehicle_cfg = vehicle.load_parameters(cfg["vehicle"])
    s = make_models(cfg, vehicle_cfg, tmp / "models", drives)
    print(f"models: {cfg['vehicle']} range_linear from {drives} training drives of "
          f"{cfg['training']['length_m']:g} m, the config's spec; {s:.1f} s")
    t0 = time.perf_counter()
    logs = tmp / "logger"
    logs.mkdir()
    gen_cfg = yaml.safe_load(yaml.safe_dump(cfg))
    gen_cfg["example"]["files"] = max(n_files, int(cfg["example"]["files"]))
    with multiprocessing.get_context("fork").Pool(2) as pool:   # the machine's two cores
        files = pool.starmap(survey_example.example_logger_file,
                             [(gen_cfg, vehicle_cfg, i, logs / f"drive_{i:04d}.csv")
                              for i in range(n_files)], chunksize=8)
    size = sum(f.stat().st_size for f in files) / 2**20
    print(f"logger files: {len(files)} distinct drives x "
          f"{float(cfg['example']['length_m']) / 1000:g} km by survey_example.example_logger_file "
          f"(each its own road, speed profile, payload, noise), {size:.0f} MB, "
          f"{time.perf_counter() - t0:.1f} s wall on 2 processes (not counted below)", flush=True)


def survey_pass(files, out_root: Path, models: Path, cfg: dict, *, clear_cache=False,
                remove=False, checkpoints=(), label="") -> dict:
    from roadpipe.reconstruction import store
    from roadpipe.applications import survey

    cpu, km, done, per_file = 0.0, 0.0, 0, []
    CPU.clear()
    CALLS.clear()
    for k, path in enumerate(files, 1):
        out = out_root / f"{k:05d}_{path.stem}"
        if clear_cache:
            store.clear_model_cache()
        t0 = time.process_time()
        summary = survey.process_drive(path, out, models, cfg)
        per_file.append(time.process_time() - t0)
        cpu += per_file[-1]
        a, b = summary["reconstructed_span_m"]
        km += (b - a) / 1000.0
        done += 1
        if remove:
            shutil.rmtree(out)
        if k in checkpoints:
            print(f"  {label}after {k:5d} files ({km:7.1f} km): peak RSS {peak_rss_mb():6.1f} MB, "
                  f"current RSS {current_rss_mb():6.1f} MB, {km / cpu:5.2f} km/CPU-s so far",
                  flush=True)
    return {"files": done, "km": km, "cpu_s": cpu, "km_per_cpu_s": km / cpu,
            "breakdown": dict(CPU), "calls": dict(CALLS), "per_file_s": per_file}


def print_pass(name: str, r: dict) -> None:
    print(f"{name}: {r['files']} files, {r['km']:.1f} km reconstructed, {r['cpu_s']:.1f} CPU-s "
          f"-> {r['km_per_cpu_s']:.2f} km per CPU-second "
          f"({1000 * r['cpu_s'] / r['files']:.0f} ms CPU per file); model loads: "
          f"{r['calls'].get('model load', 0)}")
    pf = sorted(r["per_file_s"])
    print(f"    per file: first {1000 * r['per_file_s'][0]:.0f} ms, median "
          f"{1000 * pf[len(pf) // 2]:.0f} ms, max {1000 * pf[-1]:.0f} ms CPU")
    for label in ("read_logger", "normalised.csv", "reconstruct.run", "model load",
                  "run: read_record", "run: record_from_logger", "run: resample",
                  "run: check_units", "run: model", "run: assess", "run: write_outputs",
                  "run: profile.csv", "run: profile.nc", "run: figures", "segments.csv",
                  "profile.erd + localized"):
        if label in r["breakdown"]:
            s = r["breakdown"][label]
            print(f"    {label:<20s} {s:7.2f} CPU-s  {100 * s / r['cpu_s']:5.1f} %  "
                  f"{1000 * s / r['files']:6.1f} ms/file")
    run_s = r["breakdown"].get("reconstruct.run", 0.0)
    wo = r["breakdown"].get("run: write_outputs", 0.0)
    if run_s:
        figs = r["breakdown"].get("run: figures", 0.0)
        print(f"    the same minus the two PNG figures: {r['km'] / (r['cpu_s'] - figs):.2f} km "
              f"per CPU-second; minus all five output files: "
              f"{r['km'] / (r['cpu_s'] - wo):.2f}")


def normalised_files(files, out: Path, cfg: dict) -> list[Path]:
    """The logger files as ``roadpipe reconstruct`` reads them (read_logger -> to_csv)."""
    from roadpipe.reconstruction import logger

    out.mkdir(parents=True)
    lg = cfg["logger"]
    return [logger.read_logger(f, lg["mapping"], accel_units=lg["accel_units"],
                               speed_units=lg["speed_units"], gravity=lg["gravity"])
            .to_csv(out / f.name) for f in files]


def cli_batch_vs_per_file(normalised, tmp: Path, models: Path, cfg: dict) -> None:
    roadpipe = [sys.executable, "-m", "roadpipe", "reconstruct", "--quiet", "--models",
                str(models), "--segment-m", str(cfg["segment_m"])]
    if cfg.get("allow_extrapolation"):
        roadpipe.append("--allow-extrapolation")

    def children_cpu():
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        return ru.ru_utime + ru.ru_stime

    src = tmp / "in"
    src.mkdir(parents=True)
    normalised = [Path(shutil.copy(f, src / f"drive_{k:03d}.csv")) for k, f in enumerate(normalised)]
    c0, w0 = children_cpu(), time.perf_counter()
    for k, f in enumerate(normalised):
        subprocess.run([*roadpipe, str(f), "--out", str(tmp / "per_file" / f"{k}")], check=True)
    per_cpu, per_wall = children_cpu() - c0, time.perf_counter() - w0
    c0, w0 = children_cpu(), time.perf_counter()
    subprocess.run([*roadpipe, *map(str, normalised), "--out", str(tmp / "batch")], check=True)
    b_cpu, b_wall = children_cpu() - c0, time.perf_counter() - w0
    n = len(normalised)
    print(f"(c) roadpipe reconstruct on {n} normalised 1 km files: one process per file "
          f"{per_cpu / n:.2f} CPU-s ({per_wall / n:.2f} s wall) per file; one batch process "
          f"{b_cpu / n:.2f} CPU-s ({b_wall / n:.2f} s wall) per file")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "survey.yaml"))
    ap.add_argument("--files", type=int, default=50, help="distinct logger files (set a)")
    ap.add_argument("--big", type=int, default=1000, help="drives of the large set (b)")
    ap.add_argument("--training-drives", type=int, default=24)
    ap.add_argument("--cli-files", type=int, default=10, help="files of (c); 0 skips it")
    ap.add_argument("--keep", action="store_true", help="keep the temporary directory")
    ap.add_argument("--prepare", metavar="DIR", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.prepare:
        prepare(args.config, Path(args.prepare), args.files, args.training_drives)
        return 0

    cfg = yaml.safe_load(Path(args.config).read_text())
    length_km = float(cfg["example"]["length_m"]) / 1000.0
    tmp = Path(tempfile.mkdtemp(prefix="roadpipe-bench-survey-"))
    try:
        subprocess.run([sys.executable, __file__, "--config", args.config, "--files",
                        str(max(args.files, args.big)), "--training-drives",
                        str(args.training_drives), "--prepare", str(tmp)], check=True)
        models = tmp / "models"
        every = sorted((tmp / "logger").glob("drive_*.csv"))
        files = every[:args.files]
        import roadpipe.applications.survey  # noqa: F401  (the survey's imports before the first RSS)
        import matplotlib.figure  # noqa: F401

        instrument()
        print(f"peak RSS before the survey (imports only): {peak_rss_mb():.1f} MB")
        ref0 = machine_reference_ms()
        print(f"machine reference workload: {ref0:.1f} ms CPU (median of 7; lower is faster)")

        a = survey_pass(files, tmp / "a", models, cfg, checkpoints=(10, len(files)), label="(a) ")
        print_pass(f"(a) {len(files)} files x {length_km:g} km, models loaded once", a)
        normalised = normalised_files(files[:args.cli_files], tmp / "normalised", cfg)
        nc = survey_pass(files, tmp / "nocache", models, cfg, clear_cache=True, remove=True)
        print_pass(f"    the same, model cache cleared before each file", nc)
        med = [sorted(r["per_file_s"])[len(r["per_file_s"]) // 2] for r in (a, nc)]
        print(f"    median per file: {1000 * med[0]:.0f} ms CPU with the cache (one load), "
              f"{1000 * med[1]:.0f} ms loading the model each time (the load itself "
              f"{1000 * nc['breakdown'].get('model load', 0) / nc['files']:.1f} ms per file)")

        big = every[:args.big]
        b = survey_pass(big, tmp / "b", models, cfg, remove=True,
                        checkpoints=(10, 100, args.big), label="(b) ")
        print_pass(f"(b) {args.big} distinct drives x {length_km:g} km", b)
        print(f"peak RSS at the end: {peak_rss_mb():.1f} MB")
        if args.cli_files:
            cli_batch_vs_per_file(normalised, tmp / "c", models, cfg)
        print(f"machine reference workload at the end: {machine_reference_ms():.1f} ms CPU "
              f"(at the start {ref0:.1f})")
        target = 20.0
        print(f"target >= {target:g} km per CPU-second: (a) {a['km_per_cpu_s']:.2f}, "
              f"(b) {b['km_per_cpu_s']:.2f} -> {'met' if b['km_per_cpu_s'] >= target else 'NOT met'}")
    finally:
        if args.keep:
            print(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
