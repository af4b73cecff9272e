"""Glue for the workflow scripts: run a script's ``main`` under Snakemake or standalone.

Each script in ``workflow/scripts/`` defines ``main(inputs, outputs, params, threads)`` and ends
with ``run(main, globals())``. Under Snakemake (``script:`` directive) the arguments come from
the injected ``snakemake`` object, stderr/stdout go to the rule's log, matplotlib uses Agg and
torch uses ``threads`` threads. Standalone, for debugging::

    python workflow/scripts/simulate_training.py --params params.json \
        --input road=results/roads/train/C.nc --output response=/tmp/C.nc

where ``params.json`` holds the rule's params (``snakemake --printshellcmds`` shows them, and
every output netCDF stores them in its ``parameters_json`` attribute). Nothing here imports
Snakemake.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
import traceback
from types import SimpleNamespace

from roadpipe.io import InputError


class _Named(SimpleNamespace):
    """Named file lists like snakemake.input: attributes, plus ``[i]`` and iteration."""

    def __init__(self, items: dict):
        super().__init__(**items)
        self._items = list(items.values())

    def __getitem__(self, i):
        return self._items[i]

    def __iter__(self):
        return iter(self._items)

    def __len__(self):
        return len(self._items)


def _set_threads(threads: int) -> None:
    """Thread count for BLAS/OpenMP (environment, before numpy/torch start their pools) and
    for torch if a script already imported it; training scripts also call
    ``torch.set_num_threads`` themselves."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, str(max(1, int(threads))))
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(max(1, int(threads)))


def _params_namespace(params) -> SimpleNamespace:
    if isinstance(params, dict):
        return SimpleNamespace(**params)
    return params


#: Environment variable naming rules (comma-separated) whose jobs fail on purpose; used by the
#: tests to check that a failing job surfaces (and that a rerun resumes) on any executor.
FAIL_RULE_ENV = "ROADPIPE_FAIL_RULE"


def _injected_failure(rule) -> None:
    names = {n.strip() for n in os.environ.get(FAIL_RULE_ENV, "").split(",") if n.strip()}
    if rule is not None and rule in names:
        raise RuntimeError(f"{FAIL_RULE_ENV}={os.environ[FAIL_RULE_ENV]}: "
                           f"injected failure of rule {rule!r}")


#: Between a failed job's error line and what came before it in the rule's log.
OUTPUT_RULE = "----- the job's output before the error -----"
#: Before the traceback of an unexpected error (log and stderr).
TRACEBACK_RULE = "----- traceback (an unexpected error, not a refused input) -----"


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if isinstance(exc, InputError) else f"{type(exc).__name__}: {text}".rstrip(": ")


def _put_first(log: str, line: str, tb: str | None) -> None:
    """Rewrite ``log`` as: the error's one line, then the job's output so far under
    :data:`OUTPUT_RULE`, then the traceback (unexpected errors) under :data:`TRACEBACK_RULE`."""
    if log == os.devnull:
        return
    with open(log) as fh:
        before = fh.read()
    parts = [line + "\n"]
    if before.strip():
        parts += [OUTPUT_RULE + "\n", before if before.endswith("\n") else before + "\n"]
    if tb:
        parts += [TRACEBACK_RULE + "\n", tb]
    with open(log, "w") as fh:
        fh.write("".join(parts))


def run(main, namespace: dict) -> None:
    """Call ``main(inputs, outputs, params, threads)`` from Snakemake or the command line.

    Under Snakemake the job's stdout and stderr go to the rule's log. A failed job's log
    starts with its error in one line (what ``--show-failed-logs`` and a user opening the log
    see first), and the same line, prefixed ``rule <name>:``, goes to Snakemake's stderr:

    - a refused input (:class:`roadpipe.io.InputError`): ``error: <the reason>`` and nothing
      else -- no traceback, the job's output before it below :data:`OUTPUT_RULE`; exit 2;
    - anything else: ``error: <Type>: <message>`` first, the output before it, then the
      traceback below :data:`TRACEBACK_RULE` (in the log and on stderr, after the line):
      an unexpected error keeps its traceback, after the line that says what it is; exit 1.

    The line used to come last, under whatever the job had printed and, for other errors,
    after the whole traceback.
    """
    os.environ.setdefault("MPLBACKEND", "Agg")  # no display; set without importing matplotlib
    smk = namespace.get("snakemake")
    if smk is not None:
        threads = int(getattr(smk, "threads", 1) or 1)
        _set_threads(threads)
        log = smk.log[0] if len(smk.log) else os.devnull
        os.makedirs(os.path.dirname(log) or ".", exist_ok=True)
        failed = None
        with open(log, "w") as fh, contextlib.redirect_stderr(fh), contextlib.redirect_stdout(fh):
            start = time.perf_counter()
            try:
                _injected_failure(getattr(smk, "rule", None))
                main(smk.input, smk.output, smk.params, threads)
            except (KeyboardInterrupt, SystemExit):
                raise
            except InputError as exc:   # bad input: its one line, no traceback
                failed = (f"error: {_one_line(exc)}", None, 2)
            except BaseException as exc:
                failed = (f"error: {_one_line(exc)}", traceback.format_exc(), 1)
            else:
                print(f"done in {time.perf_counter() - start:.2f} s", file=fh)
        if failed is None:
            return
        line, tb, status = failed
        _put_first(log, line, tb)
        rule = getattr(smk, "rule", "?")
        print(f"rule {rule}: {line}", file=sys.__stderr__, flush=True)
        if tb:
            print(f"{TRACEBACK_RULE}\n{tb.rstrip()}", file=sys.__stderr__, flush=True)
        raise SystemExit(status)
    parser = argparse.ArgumentParser(description=(main.__doc__ or "").strip().splitlines()[0:1] and main.__doc__)
    parser.add_argument("--params", required=True, help="JSON file with the rule's params")
    parser.add_argument("--input", action="append", default=[], metavar="NAME=PATH")
    parser.add_argument("--output", action="append", default=[], metavar="NAME=PATH")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()

    def pairs(items):
        out = {}
        for item in items:
            name, _, path = item.partition("=")
            if not path:
                parser.error(f"expected NAME=PATH, got {item!r}")
            out[name] = path
        return _Named(out)

    with open(args.params) as fh:
        params = json.load(fh)
    _set_threads(args.threads)
    main(pairs(args.input), pairs(args.output), _params_namespace(params), args.threads)
