# The two commands of the README. Both create .venv (Python 3.11) and install the project into it.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: all test test-fast install bench clean-results fleet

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

## make fleet: install, then the fleet example end to end: the surveys of the car, the city bus
## and the haul truck (each vehicle's calibrated models), a simulated month of their passes
## over a 120 km network (roadpipe fleet simulate: 30 days x 40 passes, bad inputs included)
## and its road-condition map (roadpipe fleet run: snakemake on workflow/Snakefile.fleet)
## -> results/fleet/map/ (map.html, segments.gpkg, links.csv, drives.csv, ...).
fleet: $(STAMP)
	PATH=$(abspath $(BIN)):$$PATH $(BIN)/snakemake -s workflow/Snakefile.survey -j2 --keep-going all
	PATH=$(abspath $(BIN)):$$PATH $(BIN)/snakemake -s workflow/Snakefile.survey -j2 --keep-going all --configfile config/survey_bus.yaml
	PATH=$(abspath $(BIN)):$$PATH $(BIN)/snakemake -s workflow/Snakefile.survey -j2 --keep-going all --configfile config/survey_truck.yaml
	PATH=$(abspath $(BIN)):$$PATH $(BIN)/roadpipe fleet simulate results/fleet_example --days 30 --passes-per-day 40
	PATH=$(abspath $(BIN)):$$PATH $(BIN)/roadpipe fleet run

bench: $(STAMP)
	for b in bench/bench_*.py; do PATH=$(abspath $(BIN)):$$PATH $(BIN)/python $$b || exit 1; done
