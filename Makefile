# The two commands of the README. Both create .venv (Python 3.11) and install the project into it.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: all test test-fast install bench clean-results

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,bench,slurm]'
	touch $(STAMP)

install: $(STAMP)

## make all: install, then rebuild every figure and table of the paper (snakemake -j2 all).
## It resumes a killed run by itself: outputs are written atomically, so it drops the lock a
## killed Snakemake leaves behind (--unlock; do not run two `make all` at once in one checkout)
## and reruns the jobs the kill interrupted (--rerun-incomplete).
all: $(STAMP)
	PATH=$(abspath $(BIN)):$$PATH $(BIN)/snakemake --unlock --quiet all
	PATH=$(abspath $(BIN)):$$PATH $(BIN)/snakemake -j2 --rerun-incomplete all

## make test: install, then run the test suite (unit tests and the small-config workflow)
test: $(STAMP)
	sh tests/setup_chromium.sh
	PATH=$(abspath $(BIN)):$$PATH $(BIN)/python -m pytest

## make test-fast: the unit tests only (no slow, workflow or Slurm tests), for the edit loop;
## under 3 min on 2 cores. CI runs `make test`, which includes everything.
test-fast: $(STAMP)
	PATH=$(abspath $(BIN)):$$PATH $(BIN)/python -m pytest -m "not slow and not workflow and not slurm"

bench: $(STAMP)
	for b in bench/bench_*.py; do PATH=$(abspath $(BIN)):$$PATH $(BIN)/python $$b || exit 1; done
