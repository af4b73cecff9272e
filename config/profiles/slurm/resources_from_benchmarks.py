#!/usr/bin/env python
"""Per-rule Slurm resources (mem_mb, runtime, threads) from measured Snakemake benchmark files.

Every rule of the workflow writes a benchmark TSV (``<results_dir>/benchmarks/*.tsv``: wall
time ``s``, peak resident memory ``max_rss`` [MB], ``cpu_time``, ...). This script maps each
benchmark file to its rule through the workflow's own DAG (Snakemake's API, so it follows the
rules as they are, not a naming convention), takes per rule the maximum over all its jobs and
over all the runs given, and derives

    mem_mb  = max(mem_floor,  round_up_100(max_rss × mem_factor + mem_overhead)) × attempt
    runtime = max(runtime_floor, ceil(max_s / 60 × runtime_factor)) × attempt   [minutes]
    threads = the threads the rule's jobs declared in the measured run

(``mem_overhead``: the Snakemake process that runs the job inside the Slurm allocation, which
the benchmark of a local run does not see; ``× attempt``: the profile's ``retries: 1`` resubmits a failed job once with twice the memory
and time, the two ways a cluster job fails that a retry can fix). It prints the profile's
``set-threads``/``set-resources`` section, or with ``--write`` replaces it in the profile
between the ``# BEGIN resources_from_benchmarks`` and ``# END resources_from_benchmarks`` lines.

A run is given as ``RESULTS_DIR`` (run with config/config.yaml, e.g. ``results``) or
``RESULTS_DIR=CONFIGFILE[,CONFIGFILE...]`` for a run with extra config files; a run of the
survey workflow (``workflow/Snakefile.survey``, base config ``config/survey.yaml``) as
``--survey-run RESULTS_DIR[=CONFIGFILE,...]``, e.g.::

    python config/profiles/slurm/resources_from_benchmarks.py \
        results  /tmp/rp-local=config/ci.yaml  --write
    python config/profiles/slurm/resources_from_benchmarks.py --survey-run results/survey --write

``--write`` keeps the entries (and their comment lines) of the rules this call did not
measure, so the main grid and the survey can be measured in separate calls. The survey's drive
batches are loop-generated rules, one per batch (``survey_drive_0000``, ...: their number
follows the number of files), so they get no entry of their own: their maximum is written as a
comment, and the script warns when it exceeds the profile's ``default-resources``, which they
get.

Run it from the repository root (the workflow's working directory).
"""
from __future__ import annotations

import argparse
import csv
import datetime as _dt
import math
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
PROFILE = Path(__file__).resolve().parent / "config.yaml"
BEGIN = "# BEGIN resources_from_benchmarks"
END = "# END resources_from_benchmarks"


SNAKEFILE = ROOT / "Snakefile"
SURVEY_SNAKEFILE = ROOT / "workflow" / "Snakefile.survey"
#: Loop-generated rules (one per batch of survey drives): folded into one comment line.
BATCH_RULE = re.compile(r"^survey_drive_\d+$")
BATCH_LABEL = "survey_drive_<k>"


def _jobs(results_dir: Path, configfiles: list[Path], snakefile: Path = SNAKEFILE):
    """(rule name, benchmark path, threads) of every job of the DAG of `all` for that run."""
    from snakemake.api import SnakemakeApi
    from snakemake.settings.types import (ConfigSettings, DAGSettings, OutputSettings, Quietness,
                                          ResourceSettings, StorageSettings)

    with SnakemakeApi(OutputSettings(quiet={Quietness.ALL})) as api:
        wf = api.workflow(
            resource_settings=ResourceSettings(cores=2),
            config_settings=ConfigSettings(configfiles=configfiles,
                                           config={"results_dir": str(results_dir)}),
            storage_settings=StorageSettings(),
            snakefile=snakefile,
            workdir=ROOT,
        )
        wf.dag(DAGSettings()).execute_workflow(executor="dryrun")
        out = []
        for job in wf._workflow.dag.jobs:
            if job.benchmark:
                out.append((job.rule.name, Path(str(job.benchmark)), int(job.threads)))
        return out


def _read_benchmark(path: Path) -> dict:
    """The last row of a Snakemake benchmark TSV (``--benchmark-repeats`` writes several)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    if not rows:
        raise ValueError(f"{path}: empty benchmark file")
    row = rows[-1]

    def num(key):
        try:
            return float(row[key])
        except (KeyError, TypeError, ValueError):
            return math.nan

    return {"s": num("s"), "max_rss": num("max_rss"), "cpu_time": num("cpu_time")}


def measure(runs: list[tuple[Path, list[Path], Path]]) -> dict:
    """Per rule: max wall time, max RSS, threads, job count, over every run given
    (``(results_dir, configfiles, snakefile)``); the survey's batch rules as one, BATCH_LABEL."""
    per_rule: dict[str, dict] = {}
    unmeasured: set[str] = set()
    for results_dir, configfiles, snakefile in runs:
        found = 0
        jobs = [(BATCH_LABEL if BATCH_RULE.match(rule) else rule, bench, threads)
                for rule, bench, threads in _jobs(results_dir, configfiles, snakefile)]
        known = {bench.resolve() for _, bench, _ in jobs}
        stale = sorted(p.name for p in (results_dir / "benchmarks").glob("*.tsv") if p.resolve() not in known)
        if stale:
            print(f"{results_dir}: {len(stale)} benchmark files belong to no job of the current "
                  f"workflow (an older version of it?), ignored: {', '.join(stale[:6])}"
                  + (" ..." if len(stale) > 6 else ""), file=sys.stderr)
        for rule, bench, threads in jobs:
            if not bench.is_file():
                unmeasured.add(rule)
                continue
            b = _read_benchmark(bench)
            found += 1
            r = per_rule.setdefault(rule, {"s": 0.0, "max_rss": 0.0, "threads": 1, "jobs": 0,
                                           "cpu_ratio": 0.0, "runs": set()})
            r["s"] = max(r["s"], b["s"])
            if not math.isnan(b["max_rss"]):  # very short jobs can end before the first sample
                r["max_rss"] = max(r["max_rss"], b["max_rss"])
            r["threads"] = max(r["threads"], threads)
            r["jobs"] += 1
            if b["s"] > 0 and not math.isnan(b["cpu_time"]):
                r["cpu_ratio"] = max(r["cpu_ratio"], b["cpu_time"] / b["s"])
            r["runs"].add(str(results_dir))
        if not found:
            raise SystemExit(f"no benchmark file of this workflow under {results_dir}/benchmarks")
    per_rule_unmeasured = sorted(unmeasured - set(per_rule))
    if per_rule_unmeasured:
        print(f"no measurement for rules {per_rule_unmeasured}: the profile's default-resources "
              "apply to them; run the workflow and rerun this script", file=sys.stderr)
    return per_rule, per_rule_unmeasured


def derive(per_rule: dict, mem_factor: float, mem_floor: int, runtime_factor: float,
           runtime_floor: int, mem_overhead: int = 0) -> dict:
    out = {}
    for rule, m in sorted(per_rule.items()):
        mem = max(mem_floor, int(math.ceil((m["max_rss"] * mem_factor + mem_overhead) / 100.0)) * 100)
        runtime = max(runtime_floor, int(math.ceil(m["s"] / 60.0 * runtime_factor)))
        out[rule] = {"mem_mb": mem, "runtime": runtime, "threads": m["threads"]}
    return out


def kept_entries(profile_text: str, measured) -> tuple[list[str], dict]:
    """The current block's source lines, and its entries for rules not in ``measured``:
    ``{rule: {"threads", "comment", "mem_mb", "runtime"}}`` (the expressions as written)."""
    m = re.search(rf"^{re.escape(BEGIN)}\n(.*?)^{re.escape(END)}$", profile_text, re.S | re.M)
    if not m:
        return [], {}
    lines = m.group(1).splitlines()
    sources = [ln[4:] for ln in lines if ln.startswith("#   ")]
    entries: dict[str, dict] = {}
    section = None
    for ln in lines:
        if ln in ("set-threads:", "set-resources:"):
            section = ln[:-1]
            continue
        head = re.match(r"^  ([A-Za-z_][\w]*):\s*(\S*)\s*(#.*)?$", ln)
        if head and section == "set-threads":
            entries.setdefault(head.group(1), {})["threads"] = head.group(2)
        elif head and section == "set-resources":
            rule = head.group(1)
            entries.setdefault(rule, {})["comment"] = (head.group(3) or "#").lstrip("# ")
        elif section == "set-resources" and (res := re.match(r"^    (mem_mb|runtime): (.+)$", ln)):
            entries[rule][res.group(1)] = res.group(2)
    return sources, {r: e for r, e in entries.items() if r not in measured}


def render(per_rule: dict, derived: dict, sources: list[str], args, unmeasured=(),
           kept: dict | None = None) -> str:
    """The generated block: the measured rules (``derived``), the ``kept`` entries of earlier
    measurements as they were, the batch rules' maximum as a comment."""
    today = _dt.date.today().isoformat()
    kept = kept or {}
    batch = derived.get(BATCH_LABEL)
    derived = {r: d for r, d in derived.items() if r != BATCH_LABEL}
    lines = [
        BEGIN,
        f"# Generated {today} by resources_from_benchmarks.py from the benchmark files of:",
        *[f"#   {s}" for s in sources],
        f"# mem_mb = max({args.mem_floor}, max_rss x {args.mem_factor:g} + {args.mem_overhead}, rounded up to 100) x attempt;",
        f"# runtime [min] = max({args.runtime_floor}, ceil(max s / 60 x {args.runtime_factor:g})) x attempt.",
        "# Per rule: measured max wall time s, max RSS MB, CPU time / wall time, jobs measured.",
        *([f"# Not measured (default-resources apply): {', '.join(unmeasured)}"] if unmeasured else []),
    ]
    if batch is not None:
        m = per_rule[BATCH_LABEL]
        lines.append(f"# {BATCH_LABEL} (one rule per batch of survey drives; default-resources "
                     f"apply): max {m['s']:.1f} s, {m['max_rss']:.0f} MB, cpu/wall "
                     f"{m['cpu_ratio']:.2f}, {m['jobs']} jobs -> would be mem_mb {batch['mem_mb']}, "
                     f"runtime {batch['runtime']}")
    rules = sorted(set(derived) | {r for r, e in kept.items() if "mem_mb" in e or "threads" in e})
    lines.append("set-threads:")
    for rule in rules:
        threads = derived[rule]["threads"] if rule in derived else kept[rule].get("threads")
        if threads is not None:
            lines.append(f"  {rule}: {threads}")
    lines.append("set-resources:")
    for rule in rules:
        if rule in derived:
            d, m = derived[rule], per_rule[rule]
            lines += [f"  {rule}:  # max {m['s']:.1f} s, {m['max_rss']:.0f} MB, "
                      f"cpu/wall {m['cpu_ratio']:.2f}, {m['jobs']} jobs",
                      f"    mem_mb: {d['mem_mb']}*attempt", f"    runtime: {d['runtime']}*attempt"]
        elif "mem_mb" in kept[rule]:
            e = kept[rule]
            lines += [f"  {rule}:  # {e.get('comment', '')}".rstrip(),
                      f"    mem_mb: {e['mem_mb']}", f"    runtime: {e['runtime']}"]
    lines.append(END)
    return "\n".join(lines) + "\n"


def default_resources(profile_text: str) -> dict:
    """The profile's ``default-resources`` (mem_mb, runtime) as numbers."""
    import yaml

    got = (yaml.safe_load(profile_text) or {}).get("default-resources") or {}
    return {k: float(got[k]) for k in ("mem_mb", "runtime") if k in got}


def write(profile: Path, block: str) -> None:
    text = profile.read_text()
    pattern = re.compile(rf"^{re.escape(BEGIN)}.*?^{re.escape(END)}\n", re.S | re.M)
    if not pattern.search(text):
        raise SystemExit(f"{profile}: no '{BEGIN}' ... '{END}' block to replace")
    profile.write_text(pattern.sub(lambda _: block, text, count=1))


def _parse_run(spec: str, survey: bool = False) -> tuple[Path, list[Path], Path]:
    """``RESULTS_DIR[=CONFIGFILE,...]`` -> (results dir, config files, Snakefile)."""
    results_dir, _, cfgs = spec.partition("=")
    base = ROOT / "config" / ("survey.yaml" if survey else "config.yaml")
    configfiles = [base] + [Path(c).resolve() for c in cfgs.split(",") if c]
    return (Path(results_dir).resolve(), configfiles,
            SURVEY_SNAKEFILE if survey else SNAKEFILE)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", metavar="RESULTS_DIR[=CONFIGFILE,...]",
                    help="a measured run: its results directory and the config files it used")
    ap.add_argument("--survey-run", action="append", default=[],
                    metavar="RESULTS_DIR[=CONFIGFILE,...]",
                    help="a measured run of workflow/Snakefile.survey (base config/survey.yaml)")
    ap.add_argument("--mem-factor", type=float, default=2.0, help="safety factor on max_rss (2)")
    ap.add_argument("--mem-floor", type=int, default=1000, help="minimum mem_mb (1000)")
    ap.add_argument("--mem-overhead", type=int, default=300,
                    help="MB added for the Snakemake process inside the Slurm job (300)")
    ap.add_argument("--runtime-factor", type=float, default=3.0,
                    help="safety factor on the wall time (3: shared nodes, slower cores)")
    ap.add_argument("--runtime-floor", type=int, default=10, help="minimum runtime in minutes (10)")
    ap.add_argument("--write", action="store_true", help=f"update {PROFILE.relative_to(ROOT)} in place")
    ap.add_argument("--profile", type=Path, default=PROFILE, help="profile file to update")
    args = ap.parse_args(argv)

    runs = [_parse_run(s) for s in args.runs] + [_parse_run(s, True) for s in args.survey_run]
    if not runs:
        ap.error("give at least one run (RESULTS_DIR or --survey-run RESULTS_DIR)")

    def rel(c: Path) -> str:
        return str(c.relative_to(ROOT)) if c.is_relative_to(ROOT) else str(c)

    sources = [f"{r} (configs: {', '.join(rel(c) for c in cf)})" for r, cf, _ in runs]
    per_rule, unmeasured = measure(runs)
    derived = derive(per_rule, args.mem_factor, args.mem_floor, args.runtime_factor,
                     args.runtime_floor, args.mem_overhead)
    text = args.profile.read_text()
    old_sources, kept = kept_entries(text, set(per_rule)) if args.write else ([], {})
    if kept:
        print(f"kept the entries of {len(kept)} rules not measured here: "
              f"{', '.join(sorted(kept))}", file=sys.stderr)
    batch = derived.get(BATCH_LABEL)
    default = default_resources(text)
    if batch and any(batch[k] > default.get(k, float("inf")) for k in ("mem_mb", "runtime")):
        print(f"warning: the survey's drive batches measured above the profile's "
              f"default-resources {default}: mem_mb {batch['mem_mb']}, runtime "
              f"{batch['runtime']} -- raise default-resources or lower drives_per_job",
              file=sys.stderr)
    all_sources = sources + [s for s in old_sources if s not in sources and kept]
    block = render(per_rule, derived, all_sources, args,
                   [r for r in unmeasured if r not in kept], kept)
    if args.write:
        write(args.profile, block)
        print(f"updated {args.profile}", file=sys.stderr)
    else:
        sys.stdout.write(block)
    return 0


if __name__ == "__main__":
    sys.exit(main())
