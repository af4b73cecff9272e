"""A killed run resumes with the Makefile's `make all` commands and gives the same models.

On the small CI config, shrunk to one class's networks: an uninterrupted reference run, then a
run whose Snakemake process group is SIGKILLed while the NARX training job is running (its
output marked incomplete in .snakemake/incomplete, no model file yet), then the Makefile's
`all` recipe (unlock the killed run's lock, --rerun-incomplete) on the same targets. The
resumed models must equal the reference's value for value (training is seeded).

Both runs use the repository's .snakemake/ (the Snakefile's paths are relative to it), so
they run one after the other.
"""
import base64
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CI_CONFIG = ROOT / "config" / "ci.yaml"
INCOMPLETE = ROOT / ".snakemake" / "incomplete"
pytestmark = pytest.mark.workflow

#: Over config/ci.yaml: a NARX that trains for several seconds (so the kill lands in the
#: job, 2 s after it started), a small look-ahead network beside it (so two jobs run under
#: -j2). 150 epochs: ~5 s of training on an idle 2-core machine, 15 s on a busy one; 600
#: epochs (60 s busy, for each of the reference and the resumed run) proved nothing more.
SHRINK = {
    "training": {"epochs": 150},
    "networks": {"narx": {"input_delays": 10, "feedback_delays": 10, "hidden": 10},
                 "lookahead": {"epochs": 50, "hidden": 6}},
}
KILL_AFTER_S = 2.0  # after the NARX job's incomplete marker appears


def _makefile_all_commands():
    """The snakemake arguments of each recipe line of the Makefile's `all` target."""
    text = (ROOT / "Makefile").read_text()
    recipe = re.search(r"^all:[^\n]*\n((?:\t[^\n]*\n)+)", text, re.M)
    assert recipe, "Makefile has no `all` recipe"
    commands = []
    for line in recipe.group(1).splitlines():
        words = shlex.split(line.strip())
        i = next(k for k, w in enumerate(words) if w.endswith("/snakemake"))
        args = words[i + 1:]
        if args and args[-1] == "all":
            args = args[:-1]
        commands.append(args)
    assert any("--rerun-incomplete" in a for a in commands), commands
    return commands


def _setup(tmp: Path):
    tmp.mkdir(parents=True, exist_ok=True)
    results = tmp / "results"
    override = tmp / "override.yaml"
    override.write_text(yaml.safe_dump({"results_dir": str(results), **SHRINK}))
    speeds = yaml.safe_load(CI_CONFIG.read_text())["speeds_kmh"]
    targets = [results / "models" / "narx" / "A.npz"] + [
        results / "models" / "lookahead" / f"A_{int(s)}kmh.npz" for s in speeds]
    return results, [str(CI_CONFIG), str(override)], [str(t) for t in targets]


def _snakemake(args, configs, targets):
    return [sys.executable, "-m", "snakemake", *args, "--configfile", *configs,
            "--show-failed-logs", "--", *targets]


def _run(args, configs, targets, timeout=300):
    proc = subprocess.run(_snakemake(args, configs, targets), cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return proc


def _marked_incomplete(path: str) -> bool:
    """Whether Snakemake's file persistence holds an incomplete marker for ``path``."""
    if not INCOMPLETE.is_dir():
        return False
    for d, _, files in os.walk(INCOMPLETE):
        for f in files:
            parts = Path(d, f).relative_to(INCOMPLETE).parts
            try:
                key = base64.urlsafe_b64decode("".join(p.lstrip("@") for p in parts)).decode()
            except ValueError:
                continue
            if key == path:
                return True
    return False


#: Keys of a model's JSON header that hold wall-clock measurements, not results.
TIMING_KEYS = {"duration_s"}


def _untimed(text):
    """A JSON header without its wall-clock entries (anything else must match exactly)."""
    def strip(obj):
        if isinstance(obj, dict):
            return {k: strip(v) for k, v in obj.items() if k not in TIMING_KEYS}
        if isinstance(obj, list):
            return [strip(v) for v in obj]
        return obj
    try:
        return strip(json.loads(text))
    except ValueError:
        return text


def _models(results: Path):
    return {p.relative_to(results): p for p in sorted((results / "models").rglob("*.npz"))}


def test_killed_run_resumes_with_make_all_flags_and_matches(tmp_path):
    start = time.monotonic()
    ref_results, ref_configs, ref_targets = _setup(tmp_path / "reference")
    _run(["-j2"], ref_configs, ref_targets)

    results, configs, targets = _setup(tmp_path / "killed")
    narx_model = targets[0]
    log = open(tmp_path / "killed_run.txt", "w")
    proc = subprocess.Popen(_snakemake(["-j2"], configs, targets), cwd=ROOT, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)
    try:
        marked_at = None
        deadline = time.monotonic() + 240
        while proc.poll() is None and time.monotonic() < deadline:
            if marked_at is None and _marked_incomplete(narx_model):
                marked_at = time.monotonic()
            if marked_at is not None and time.monotonic() - marked_at >= KILL_AFTER_S:
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the run finished before the training job could be killed"
        assert marked_at is not None, "the NARX training job never started"
        assert _marked_incomplete(narx_model) and not Path(narx_model).exists()
        os.killpg(proc.pid, signal.SIGKILL)  # the whole group: Snakemake and its jobs
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
        log.close()
    assert _marked_incomplete(narx_model), "the kill should leave the job marked incomplete"
    assert not Path(narx_model).exists()

    for args in _makefile_all_commands():  # what `make all` runs, on these targets
        _run(args, configs, targets)
    assert not _marked_incomplete(narx_model)

    ref, got = _models(ref_results), _models(results)
    assert set(got) == set(ref) and len(ref) == len(targets)
    for name, path in ref.items():
        with np.load(path, allow_pickle=False) as a, np.load(got[name], allow_pickle=False) as b:
            assert sorted(a.files) == sorted(b.files), name
            for key in a.files:
                x, y = a[key], b[key]
                if x.dtype.kind == "U" and x.ndim == 0:  # JSON header: equal but for timings
                    x, y = _untimed(str(x)), _untimed(str(y))
                    assert y == x, f"{name}: {key}"
                else:
                    np.testing.assert_array_equal(y, x, err_msg=f"{name}: {key}")
    print(f"resume test wall time {time.monotonic() - start:.1f} s; npz byte-identical: "
          f"{all(p.read_bytes() == got[n].read_bytes() for n, p in ref.items())}")
