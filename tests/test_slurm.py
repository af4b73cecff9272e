"""The workflow on a real one-node Slurm cluster, through Snakemake's Slurm executor.

Starts Slurm (slurmctld, slurmd, slurmdbd + MariaDB for sacct, munged) with the shared tool
``../shared/tools/slurm-single-node.sh`` (needs root and apt-get; about a minute), then runs
one slice of the CI config's DAG (config/ci.yaml, targets ``SLURM_TARGETS``) through
``--workflow-profile config/profiles/slurm`` into a temporary results directory. The
reference is the local run of the whole CI DAG that the workflow tests use
(tests/conftest.py): same config, same seeds, so the slice's files must equal its files.

The slice is every stage of the workflow for one scenario (pothole): training roads and
responses, every training rule (NARX, per-speed look-ahead and linear, the range model on its
own drives, the Table 4 study), reconstruction by every family, the assessment, a figure, the
method comparison, the Table 4 table, the models' MANIFEST.json, kalman_selfcal's IRI
calibration, the modes figure -- 33 of the DAG's 101 jobs, 18 of its 20 rules. Each runs
through the same profile lines (set-threads, set-resources) as in the full DAG; the other 68
jobs are more jobs of the same rules on the other scenarios, plus report_md and
generalisation_summary, which need every scenario's or the 12 generalisation drives'
assessments. They would add Slurm time (each Slurm job starts its own Snakemake: the two
Slurm runs of the whole DAG took ~9.5 of CI's 15 min) but nothing the executor treats
differently.

1. Slurm run with ``ROADPIPE_FAIL_RULE=compare`` (``--keep-going``): it must fail, and its
   output must show the failed job's log (``show-failed-logs`` in the profile) with the
   injected error; every other job completes.
2. Slurm rerun without it: only ``compare`` runs again; no other output is rewritten.
3. Every executed job ran as a Slurm job: one Slurm log per job (``--slurm-logdir``), and
   ``sacct`` has each of those job IDs, COMPLETED (compare's failed attempts: FAILED).
4. The outputs equal the local run's: every file of the Slurm run is a file of the local run
   with the same content, netCDF and npz numerically (rtol 1e-9), tables as text, except
   measured durations and version stamps.

The daemons the tool started are stopped by PID at the end. Without root or apt-get, or when
the tool fails, the test is skipped with the reason. Every snakemake call is wrapped in
``timeout -s KILL`` (a stuck Slurm status query ignores SIGTERM).
"""
from __future__ import annotations

import csv
import io
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.slurm, pytest.mark.timeout(2400)]

PROFILE = ROOT / "config" / "profiles" / "slurm"
CI_CONFIG = ROOT / "config" / "ci.yaml"
TOOL_CANDIDATES = [
    Path(os.environ["ROADPIPE_SLURM_TOOL"]) if os.environ.get("ROADPIPE_SLURM_TOOL") else None,
    ROOT.parent / "shared" / "tools" / "slurm-single-node.sh",
    Path("/work/shared/tools/slurm-single-node.sh"),  # the workplace's copy, wherever the clone is
]
#: What the test cluster calls its account and partition (the tool's ACCOUNT default, its
#: partition); passed the way the README tells users to pass theirs.
ACCOUNT, PARTITION = "x", "debug"
#: The slice of the CI DAG run through Slurm (paths under the results directory): one
#: scenario end to end, and every training rule (see the module docstring).
SLURM_TARGETS = (
    "figures/fig08.png",                 # figure <- assess <- reconstruct x 6 families (pothole)
    "figures/fig05.png",                 # figure <- step_response
    "tables/compare_pothole.csv",        # compare: FAIL_RULE
    "tables/table4.md",                  # table <- train_table4 x 2
    "models/MANIFEST.json",              # models_manifest <- every model file
    "models/kalman/iri_calibration.json",  # kalman_iri_calibration <- range validation drives
)
FAIL_RULE = "compare"
SNAKEMAKE_TIMEOUT_S = 1200  # per snakemake call (the Slurm run of the whole CI grid took 11 min on a busy 2-core machine)
#: Slurm's own files the cluster start writes; they do not belong to roadpipe.
DAEMONS = ("slurmd", "slurmctld", "slurmdbd", "mariadbd", "munged")


def _env(**extra):
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.pop("ROADPIPE_FAIL_RULE", None)
    env.update(extra)
    return env


def _tool() -> Path | None:
    for path in TOOL_CANDIDATES:
        if path is not None and path.is_file():
            return path
    return None


def _skip_reason() -> str | None:
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        uid = os.geteuid() if hasattr(os, "geteuid") else "?"
        return f"Slurm test needs root (the cluster tool installs packages and starts daemons); uid is {uid}"
    if shutil.which("apt-get") is None:
        return "Slurm test needs apt-get (the cluster tool installs slurm-wlm with apt); none on PATH"
    if _tool() is None:
        return "Slurm test needs the cluster tool; not found at " + ", ".join(
            str(p) for p in TOOL_CANDIDATES if p is not None)
    return None


def _parse_pids(output: str) -> dict[str, int]:
    """{daemon: pid} from the tool's 'PIDs: munged=1 slurmctld=2 ...' lines."""
    pids = {}
    for line in output.splitlines():
        if line.startswith("PIDs:"):
            for name, pid in re.findall(r"(\w+)=(\d+)", line):
                pids[name] = int(pid)
    return pids


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead for our purposes
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def _stop(pids: dict[str, int]) -> list[str]:
    """Stop the daemons by PID (slurmd first, munged last); returns the ones that needed KILL."""
    killed = []
    for name in DAEMONS:
        pid = pids.get(name)
        if pid is None or not _alive(pid):
            continue
        os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + 20
        while _alive(pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)
            killed.append(name)
    return killed


@pytest.fixture(scope="module")
def cluster():
    """A one-node Slurm cluster started by the shared tool; its daemons stopped by PID after."""
    reason = _skip_reason()
    if reason:
        pytest.skip(reason)
    if subprocess.run(["scontrol", "ping"], capture_output=True, text=True).returncode == 0 \
            if shutil.which("scontrol") else False:
        pytest.skip("a Slurm controller is already running on this machine (scontrol ping "
                    "answers); the test starts its own cluster and stops it, so stop that one first")
    base = Path(tempfile.mkdtemp(prefix="roadpipe-slurm-", dir="/tmp"))
    base.chmod(0o755)  # the slurm and mysql users need to reach their directories in it
    start = time.monotonic()
    try:
        proc = subprocess.run(["bash", str(_tool())], env=_env(BASE=str(base), WITH_DBD="1"),
                              capture_output=True, text=True, timeout=600)
        output = proc.stdout + proc.stderr
    except subprocess.TimeoutExpired as exc:
        proc, output = None, f"timed out after {exc.timeout} s: {exc.stdout or ''}{exc.stderr or ''}"
    pids = _parse_pids(output)
    if proc is None or proc.returncode != 0 or "slurm ready" not in output:
        _stop(pids)
        tail = "\n".join(output.strip().splitlines()[-15:])
        pytest.skip(f"the Slurm cluster tool failed (exit {getattr(proc, 'returncode', None)}):\n{tail}")
    missing = set(DAEMONS) - set(pids)
    assert not missing, f"the tool printed no PID for {sorted(missing)}:\n{output[-2000:]}"
    info = {"pids": pids, "base": base, "start_s": time.monotonic() - start}
    try:
        yield info
    finally:
        killed = _stop(pids)
        still = [n for n, p in pids.items() if _alive(p)]
        shutil.rmtree(base, ignore_errors=True)
        assert not still, f"daemons still running after SIGKILL: {still}"
        if killed:
            print(f"needed SIGKILL: {killed}")


def _snakemake(args, results: Path, tmp: Path, env=None, timeout=SNAKEMAKE_TIMEOUT_S):
    override = tmp / f"results-{results.name}.yaml"
    override.write_text(yaml.safe_dump({"results_dir": str(results)}))
    cmd = ["timeout", "-s", "KILL", str(timeout), sys.executable, "-m", "snakemake",
           "--configfile", str(CI_CONFIG), str(override), *args, "--",
           *(str(results / t) for t in SLURM_TARGETS)]
    start = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, env=env or _env(), capture_output=True, text=True)
    proc.wall_s = time.monotonic() - start
    if proc.returncode == -signal.SIGKILL or proc.returncode == 128 + signal.SIGKILL:
        pytest.fail(f"snakemake killed after {timeout} s: {' '.join(cmd)}\n{proc.stderr[-3000:]}")
    return proc


def _slurm_args(logdir: Path):
    return ["--workflow-profile", str(PROFILE),
            "--default-resources", f"slurm_account={ACCOUNT}", f"slurm_partition={PARTITION}",
            "mem_mb=1000", "runtime=10",
            "--slurm-init-seconds-before-status-checks", "1",
            "--slurm-logdir", str(logdir), "--slurm-keep-successful-logs"]


def _executed(stderr: str) -> list[str]:
    """Rule names of the jobs a run started (Snakemake prints 'rule NAME:' per job)."""
    return re.findall(r"^(?:local)?rule (\w+):$", stderr, re.M)


def _started_jobs(stderr: str) -> set[tuple[str, str]]:
    """(rule, wildcards) of every job a run started, once (a retry is printed again, under a
    new job id, with the same rule and wildcards)."""
    jobs = set()
    for rule, body in re.findall(r"^(?:local)?rule (\w+):\n((?:    .*\n)*)", stderr, re.M):
        wildcards = re.search(r"^    wildcards: (.*)$", body, re.M)
        jobs.add((rule, wildcards.group(1) if wildcards else ""))
    return jobs


def _slurm_jobs(logdir: Path) -> dict[str, tuple[str, str]]:
    """{slurm job id: (rule, wildcards)} from the plugin's logs rule_<name>/<wildcards>/<id>.log."""
    jobs = {}
    for log in logdir.rglob("*.log"):
        rel = log.relative_to(logdir).parts
        assert rel[0].startswith("rule_"), log
        jobs[log.stem] = (rel[0][len("rule_"):], "/".join(rel[1:-1]))
    return jobs


@pytest.fixture(scope="module")
def workdir():
    """A private temp dir (not pytest's numbered basetemp, which a concurrent pytest may prune)."""
    path = Path(tempfile.mkdtemp(prefix="roadpipe-slurm-test-"))
    yield path
    shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope="module")
def runs(cluster, workdir, ci_local_run):
    tmp = workdir
    local_res, slurm_res = ci_local_run["results"], tmp / "slurm"
    logs1, logs2 = tmp / "slurm-logs-1", tmp / "slurm-logs-2"

    # The local reference run of the whole DAG (shared with the workflow tests,
    # tests/conftest.py), then the Slurm runs of the slice, one after the other.
    local = {"proc": ci_local_run["proc"]}
    failed = _snakemake(_slurm_args(logs1) + ["--keep-going"], slurm_res, tmp,
                        env=_env(ROADPIPE_FAIL_RULE=FAIL_RULE))
    failed_output_written = (slurm_res / "tables" / "compare_pothole.csv").exists()
    mtimes = {p: p.stat().st_mtime_ns for p in slurm_res.rglob("*")
              if p.is_file() and "logs" not in p.parts and "benchmarks" not in p.parts}
    resumed = _snakemake(_slurm_args(logs2), slurm_res, tmp)
    assert resumed.returncode == 0, "Slurm rerun failed:\n" + resumed.stderr[-4000:]
    print(f"\ncluster start {cluster['start_s']:.0f} s; local run (whole DAG) "
          f"{local['proc'].wall_s:.0f} s; Slurm run of the slice (failing) {failed.wall_s:.0f} s, "
          f"rerun {resumed.wall_s:.0f} s")
    return {"local": local_res, "slurm": slurm_res, "failed": failed, "resumed": resumed,
            "failed_output_written": failed_output_written,
            "mtimes": mtimes, "logs": (logs1, logs2), "local_proc": local["proc"]}


def test_a_failing_job_fails_the_run_and_shows_its_log(runs):
    failed = runs["failed"]
    out = failed.stdout + failed.stderr
    assert failed.returncode != 0, "the run with a failing job succeeded"
    assert f"Error in rule {FAIL_RULE}" in out, out[-3000:]
    # show-failed-logs prints the rule's log, where roadpipe writes the traceback
    assert f"injected failure of rule '{FAIL_RULE}'" in out, out[-3000:]
    assert re.search(r"Logfile .*compare_pothole\.log:", out), out[-3000:]
    assert not runs["failed_output_written"], f"compare_pothole.csv was written although {FAIL_RULE} failed"


def test_the_rerun_resumes_without_redoing_finished_jobs(runs):
    resumed = runs["resumed"].stderr
    assert _executed(resumed) == [FAIL_RULE], _executed(resumed)
    changed = [str(p) for p, t in runs["mtimes"].items() if p.stat().st_mtime_ns != t]
    assert not changed, f"rerun rewrote finished outputs: {changed[:5]}"


def test_every_job_ran_as_a_slurm_job(runs):
    logs1, logs2 = runs["logs"]
    jobs1, jobs2 = _slurm_jobs(logs1), _slurm_jobs(logs2)
    benchmarks = {p.name for p in (runs["slurm"] / "benchmarks").glob("*.tsv")}  # one per rule job
    distinct = set(jobs1.values()) | set(jobs2.values())
    planned = int(re.search(r"^total\s+(\d+)$", runs["failed"].stderr, re.M).group(1))  # Job stats
    assert len(distinct) == len(benchmarks) == planned, (len(distinct), len(benchmarks), planned)
    # the same jobs ran in the local run of the whole DAG
    assert benchmarks <= {p.name for p in (runs["local"] / "benchmarks").glob("*.tsv")}
    assert {r for r, _ in jobs2.values()} == {FAIL_RULE}
    ids = sorted(set(jobs1) | set(jobs2), key=int)
    proc = subprocess.run(["sacct", "-X", "-n", "-P", "--format=JobID,JobName,State",
                           "-j", ",".join(ids)], capture_output=True, text=True, check=True)
    state = {}
    for line in proc.stdout.splitlines():
        jid, _name, st = line.split("|")
        state[jid] = st.split()[0]
    assert set(state) == set(ids), f"sacct lacks jobs {sorted(set(ids) - set(state))}"
    # The last Slurm job of each rule job COMPLETED (the injected failure: every attempt of it
    # in the first run FAILED). An earlier FAILED attempt of another job is one the profile's
    # `retries: 1` resubmitted (e.g. a node lost or a process killed from outside): allowed.
    attempts: dict[tuple, list[str]] = {}
    for jid in ids:
        attempts.setdefault(jobs1.get(jid) or jobs2[jid], []).append(jid)
    retried = []
    for job, jids in attempts.items():
        first_run = [j for j in jids if j in jobs1]
        if job[0] == FAIL_RULE:
            assert first_run and all(state[j] == "FAILED" for j in first_run), (job, jids, state)
        assert state[jids[-1]] == "COMPLETED", (job, [(j, state[j]) for j in jids])
        assert all(state[j] in ("COMPLETED", "FAILED") for j in jids), (job, jids, state)
        if job[0] != FAIL_RULE and len(jids) > 1:
            retried.append((job, [(j, state[j]) for j in jids]))
    if retried:
        print(f"jobs resubmitted by retries: {retried}")
    # the jobs the failing run started (a retried job counted once) are its Slurm jobs, rule
    # by rule
    started = Counter(rule for rule, _ in _started_jobs(runs["failed"].stderr))
    assert started == Counter(r for r, _ in set(jobs1.values())), (started, jobs1)


# What legitimately differs between two runs of the same config: measured durations (the
# training records' per-epoch clock `time_s` and `duration_s`, `seconds_per_record` of the
# reconstructions, Table 4's "duration [s]", the report's "s per drive").
_VOLATILE_NAME = re.compile(r"^(duration(_s)?|seconds_per_\w+|elapsed\w*)$")
_VOLATILE_RECORD_VARS = {"time_s"}
_VOLATILE_COLUMN = re.compile(r"^(duration|s per |seconds)")


def _same_values(x, y, where):
    x, y = np.asarray(x), np.asarray(y)
    assert x.shape == y.shape, where
    if np.issubdtype(x.dtype, np.number):
        assert np.allclose(x, y, rtol=1e-9, atol=0, equal_nan=True), where
    else:
        assert (x == y).all(), where


def _compare_netcdf(a: Path, b: Path):
    import xarray as xr

    with xr.open_dataset(a, engine="h5netcdf") as da, xr.open_dataset(b, engine="h5netcdf") as db:
        assert set(da.variables) == set(db.variables), a
        skip = _VOLATILE_RECORD_VARS if da.attrs.get("kind") == "training_record" else set()
        for name in set(da.variables) - skip:
            if not _VOLATILE_NAME.match(str(name)):
                _same_values(da[name].values, db[name].values, (a, name))
        assert set(da.attrs) == set(db.attrs), a
        for key in (k for k in da.attrs if not _VOLATILE_NAME.match(k)):
            if key == "parameters_json":
                assert _drop_volatile(da.attrs[key]) == _drop_volatile(db.attrs[key]), (a, key)
            else:
                _same_values(da.attrs[key], db.attrs[key], (a, key))


def _drop_volatile(obj):
    """A JSON text (or its parsed value) without the volatile keys, at any depth."""
    import json

    return _drop_keys(json.loads(obj) if isinstance(obj, str) else obj)


def _drop_keys(obj):
    if isinstance(obj, dict):
        return {k: _drop_keys(v) for k, v in obj.items() if not _VOLATILE_NAME.match(k)}
    if isinstance(obj, list):
        return [_drop_keys(v) for v in obj]
    return obj


def _compare_npz(a: Path, b: Path):
    with np.load(a, allow_pickle=False) as x, np.load(b, allow_pickle=False) as y:
        assert set(x.files) == set(y.files), a
        for k in x.files:
            if k == "header":  # JSON metadata: the training summary holds its duration
                assert _drop_volatile(str(x[k])) == _drop_volatile(str(y[k])), (a, k)
            else:
                _same_values(x[k], y[k], (a, k))


def _csv_rows(path: Path):
    import csv

    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    keep = [i for i, h in enumerate(rows[0]) if not _VOLATILE_COLUMN.match(h.strip())]
    return [[r[i] for i in keep] for r in rows]


def _compare_csv(a: Path, b: Path):
    ra, rb = _csv_rows(a), _csv_rows(b)
    assert len(ra) == len(rb) and ra[0] == rb[0], a
    for row_a, row_b in zip(ra[1:], rb[1:]):
        for x, y in zip(row_a, row_b, strict=True):
            try:
                fx, fy = float(x), float(y)
            except ValueError:
                assert x == y, (a, x, y)
            else:
                assert np.isclose(fx, fy, rtol=1e-9, atol=0, equal_nan=True), (a, x, y)


def _compare_json(a: Path, b: Path):
    """Two JSON files equal but for volatile keys, numbers to rtol 1e-9."""

    def same(x, y, where):
        if isinstance(x, dict):
            assert isinstance(y, dict) and set(x) == set(y), where
            for k in x:
                same(x[k], y[k], f"{where}.{k}")
        elif isinstance(x, list):
            assert isinstance(y, list) and len(x) == len(y), where
            for i, (u, v) in enumerate(zip(x, y)):
                same(u, v, f"{where}[{i}]")
        elif isinstance(x, (int, float)) and not isinstance(x, bool):
            assert np.isclose(x, y, rtol=1e-9, atol=0, equal_nan=True), (where, x, y)
        else:
            assert x == y, (where, x, y)

    same(_drop_volatile(a.read_text()), _drop_volatile(b.read_text()), str(a))


def _markdown_without_durations(path: Path) -> list[str]:
    """The text, with the cells of Markdown table columns of measured durations masked."""
    lines, out, masked = path.read_text().splitlines(), [], set()
    for i, line in enumerate(lines):
        if line.startswith("|"):
            cells = line.split("|")
            nxt = lines[i + 1] if i + 1 < len(lines) else ""
            if re.match(r"^\|[-:| ]+\|$", nxt):  # a header row
                masked = {j for j, c in enumerate(cells) if _VOLATILE_COLUMN.match(c.strip())}
            elif not re.match(r"^\|[-:| ]+\|$", line):
                cells = ["<duration>" if j in masked else c for j, c in enumerate(cells)]
            line = "|".join(cells)
        else:
            masked = set()
        out.append(line)
    return out


def test_outputs_equal_a_local_run(runs):
    local, slurm = runs["local"], runs["slurm"]
    files_l = {p.relative_to(local) for p in local.rglob("*") if p.is_file()}
    files_s = {p.relative_to(slurm) for p in slurm.rglob("*") if p.is_file()}
    assert {Path(t) for t in SLURM_TARGETS} <= files_s, sorted(files_s)[:10]
    assert files_s <= files_l, sorted(files_s - files_l)[:10]
    # (that the slice's jobs all ran, each as a Slurm job, is test_every_job_ran_as_a_slurm_job)
    compared = {"nc": 0, "npz": 0, "text": 0}
    for rel in sorted(files_s):
        if rel.parts[0] in ("logs", "benchmarks"):
            continue
        a, b = local / rel, slurm / rel
        if rel.suffix == ".nc":
            _compare_netcdf(a, b)
            compared["nc"] += 1
        elif rel.suffix == ".npz":
            _compare_npz(a, b)
            compared["npz"] += 1
        elif rel.suffix == ".csv":
            _compare_csv(a, b)
            compared["text"] += 1
        elif rel.suffix == ".md":
            assert _markdown_without_durations(a) == _markdown_without_durations(b), rel
            compared["text"] += 1
        elif rel.name == "MANIFEST.json":
            # sizes and SHA-256 of the model files, whose headers hold training durations:
            # the same files must be listed (their contents are compared above/below)
            import json

            ma, mb = (json.loads(p.read_text()) for p in (a, b))
            assert set(ma) == set(mb) and set(ma.get("families", {})) == set(mb.get("families", {})), rel
        elif rel.suffix == ".json":
            _compare_json(a, b)
            compared["text"] += 1
        else:  # figures: PNG/PDF bytes may differ (embedded dates), they must exist and be non-trivial
            assert b.stat().st_size > 1000, rel
    assert compared["nc"] > 20 and compared["npz"] > 5 and compared["text"] >= 5, compared


# --------------------------------------------------------------------------- the survey
SURVEY_SNAKEFILE = ROOT / "workflow" / "Snakefile.survey"


def _tiny_survey_config(path: Path, results: Path) -> Path:
    """The survey example cut to a few files: 2 logger files + 1 malformed, short roads, a
    small range model (the same reductions as tests/test_survey.py)."""
    cfg = yaml.safe_load((ROOT / "config" / "survey.yaml").read_text())
    cfg["results_dir"] = str(results)
    cfg["example"].update(files=2, length_m=300.0, repeats=0, malformed_files=1)
    cfg["training"].update(drives=12, length_m=300.0)
    cfg["calibration"].update(length_m=300.0)
    cfg["range_linear"]["speed_basis"]["degree"] = 2
    cfg["range_linear"]["payload_basis"] = False
    path.write_text(yaml.safe_dump(cfg))
    return path


def _survey(args, config: Path, timeout=SNAKEMAKE_TIMEOUT_S):
    cmd = ["timeout", "-s", "KILL", str(timeout), sys.executable, "-m", "snakemake",
           "-s", str(SURVEY_SNAKEFILE), "--keep-going", *args, "all", "--configfile", str(config)]
    start = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True)
    proc.wall_s = time.monotonic() - start
    if proc.returncode in (-signal.SIGKILL, 128 + signal.SIGKILL):
        pytest.fail(f"snakemake killed after {timeout} s: {' '.join(cmd)}\n{proc.stderr[-3000:]}")
    return proc


def test_the_survey_runs_unchanged_through_slurm(cluster, workdir):
    """Issue 13: the survey workflow through the same Slurm profile, a malformed file among
    the logger files: every job a Slurm job (the drives' `group:` submitted as group jobs),
    the malformed file refused in drives.csv, and the same tables as a local run."""
    local_res, slurm_res = workdir / "survey-local", workdir / "survey-slurm"
    logs = workdir / "survey-slurm-logs"
    local = _survey(["-j2"], _tiny_survey_config(workdir / "survey-local.yaml", local_res))
    assert local.returncode == 0, "local survey failed:\n" + local.stderr[-4000:]
    slurm = _survey(_slurm_args(logs), _tiny_survey_config(workdir / "survey-slurm.yaml", slurm_res))
    assert slurm.returncode == 0, "Slurm survey failed:\n" + slurm.stderr[-4000:]
    print(f"\nsurvey: local {local.wall_s:.0f} s, Slurm {slurm.wall_s:.0f} s")
    # the plugin logs a rule job under rule_<name>/<wildcards>/<id>.log and a group job
    # under group_<group>_<rules>/<id>.log
    tops = {log.relative_to(logs).parts[0] for log in logs.rglob("*.log")}
    slurm_rules = {t[len("rule_"):] for t in tops if t.startswith("rule_")}
    groups = {t for t in tops if t.startswith("group_")}
    local_rules = {r for r in _executed(local.stderr) if r != "all"}
    # group: survey_drives (the batches of drives, survey_drive_<k>); the example's logger
    # simulations (survey_logs) are Slurm jobs of their own
    grouped = {r for r in local_rules if r.startswith("survey_drive_")}
    print(f"Slurm job logs: rules {sorted(slurm_rules)}, groups {sorted(groups)}")
    assert local_rules - grouped <= slurm_rules, (sorted(local_rules), sorted(slurm_rules))
    assert any("survey_drives" in g for g in groups), tops
    import csv

    with open(slurm_res / "survey" / "drives.csv", newline="") as fh:
        drives = list(csv.DictReader(fh))
    refused = [d for d in drives if d["status"] == "refused"]
    assert len(drives) == 3 and len(refused) == 1 and refused[0]["reason"], drives
    # the refusal reason names the logger file under each run's own results directory
    for name in ("drives.csv", "segments.csv"):
        a, b = (workdir / f"{name}.{k}" for k in ("local", "slurm"))
        a.write_text((local_res / "survey" / name).read_text().replace(str(local_res), "<results>"))
        b.write_text((slurm_res / "survey" / name).read_text().replace(str(slurm_res), "<results>"))
        _compare_csv(a, b)


# --------------------------------------------------------------------------- the fleet
FLEET_SNAKEFILE = ROOT / "workflow" / "Snakefile.fleet"


def test_the_fleet_runs_through_slurm(cluster, workdir, fleet_tiny):
    """The fleet workflow (the tiny fleet of tests/conftest.py, its bad inputs included)
    through the Slurm profile: the days' drive jobs and summaries submitted as group jobs
    (groups drives and summaries, one day each, as the survey's batches: the test cluster's
    node has one CPU, and a group of several days would ask for one per day it runs side by
    side), every other job a Slurm job, and the same drives and link tables as the local run."""
    import yaml as _yaml

    # the local run brought up to date with the fleet's current days (a test may add one)
    local = subprocess.run([sys.executable, "-m", "roadpipe", "fleet", "run", "--configfile",
                            str(fleet_tiny["config"])], cwd=ROOT, env=_env(),
                           capture_output=True, text=True, timeout=SNAKEMAKE_TIMEOUT_S)
    assert local.returncode == 0, local.stderr[-3000:]
    local_res, slurm_res = fleet_tiny["results"], workdir / "fleet-slurm"
    cfg = _yaml.safe_load(fleet_tiny["config"].read_text())
    cfg["results_dir"] = str(slurm_res)
    config = workdir / "fleet-slurm.yaml"
    config.write_text(_yaml.safe_dump(cfg))
    logs = workdir / "fleet-slurm-logs"
    cmd = ["timeout", "-s", "KILL", str(SNAKEMAKE_TIMEOUT_S), sys.executable, "-m", "snakemake",
           "-s", str(FLEET_SNAKEFILE), "--keep-going", "--configfile", str(config),
           *_slurm_args(logs), "--", "all"]
    start = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True)
    assert proc.returncode == 0, "Slurm fleet run failed:\n" + proc.stderr[-4000:]
    print(f"\nfleet through Slurm: {time.monotonic() - start:.0f} s")
    tops = {log.relative_to(logs).parts[0] for log in logs.rglob("*.log")}
    groups = {t for t in tops if t.startswith("group_")}
    rules = {t[len("rule_"):] for t in tops if t.startswith("rule_")}
    assert any("drives" in g for g in groups) and any("summaries" in g for g in groups), tops
    assert {"fleet_references", "fleet_map"} <= rules, tops
    for name in ("drives.csv", "links.csv", "changes.csv"):
        a, b = (workdir / f"fleet-{name}.{k}" for k in ("local", "slurm"))
        a.write_text((local_res / "map" / name).read_text().replace(str(local_res), "<results>"))
        b.write_text((slurm_res / "map" / name).read_text().replace(str(slurm_res), "<results>"))
        if name == "drives.csv":    # cpu_s is the machine's, not the result's
            for p in (a, b):
                rows = list(csv.reader(io.StringIO(p.read_text())))
                k = rows[0].index("cpu_s")
                buf = io.StringIO()
                csv.writer(buf, lineterminator="\n").writerows(r[:k] + r[k + 1:] for r in rows)
                p.write_text(buf.getvalue())
        _compare_csv(a, b)
