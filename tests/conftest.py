"""Shared fixtures: one local run of the CI workflow config, used by the workflow tests and as
the reference of the Slurm test (running the small DAG once saves minutes of CI)."""
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CI_CONFIG = ROOT / "config" / "ci.yaml"


@pytest.fixture(scope="session")
def ci_local_run():
    """The CI config run locally with ``snakemake -j2 all`` into a private temp dir.

    Returns a dict: ``tmp`` (the temp dir), ``results`` (its results dir), ``configs`` (the
    config files that reproduce the run), ``proc`` (the finished process, with ``wall_s``).
    """
    tmp = Path(tempfile.mkdtemp(prefix="roadpipe-ci-run-"))
    results = tmp / "results"
    override = tmp / "results.yaml"
    override.write_text(yaml.safe_dump({"results_dir": str(results)}))
    configs = [CI_CONFIG, override]
    cmd = [sys.executable, "-m", "snakemake", "-j2", "--configfile", *map(str, configs),
           "--show-failed-logs", "--", "all"]
    start = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=2400)
    proc.wall_s = time.monotonic() - start
    assert proc.returncode == 0, "local CI workflow run failed:\n" + proc.stderr[-4000:]
    yield {"tmp": tmp, "results": results, "configs": configs, "proc": proc}
    shutil.rmtree(tmp, ignore_errors=True)


@pytest.fixture(scope="session")
def survey_tiny(tmp_path_factory):
    """The survey workflow on a tiny config (3 example files + 1 repeat + 1 malformed, 20
    training drives of 300 m): ``(tmp, config path, results dir, process)``. Its models
    directory (<results>/models) serves the fleet workflow's tests too."""
    tmp = tmp_path_factory.mktemp("survey")
    cfg = yaml.safe_load((ROOT / "config" / "survey.yaml").read_text())
    cfg["results_dir"] = str(tmp / "results")
    cfg["example"].update(files=3, length_m=300.0, repeats=1)   # + 1 malformed (default)
    cfg["training"].update(drives=20, length_m=300.0)
    cfg["calibration"].update(length_m=300.0)
    cfg["range_linear"]["speed_basis"]["degree"] = 2   # 20 short drives: a smaller basis
    cfg["range_linear"]["payload_basis"] = False
    cfg["profile_format"] = "erd"                      # every drive folder: + profile.erd
    cfg["drives_per_job"] = 2                          # 5 files: jobs of 2, 2 and 1
    path = tmp / "survey.yaml"
    path.write_text(yaml.safe_dump(cfg))
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "snakemake", "-s", "workflow/Snakefile.survey",
                           "--configfile", str(path), "-j2", "--nolock", "all"],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    elapsed = time.perf_counter() - start
    assert proc.returncode == 0, proc.stderr[-4000:]
    print(f"survey workflow (5 logger files: 3 + 1 repeat + 1 malformed; 20 training drives): "
          f"{elapsed:.1f} s")
    return tmp, path, Path(cfg["results_dir"]), proc


#: The tiny simulated fleet of the fleet workflow's tests: a 3 x 3 network of 500 m links, the
#: survey's car (its tiny models) and the bad inputs (day 0: a GPS jump, a drive off the
#: network, an uncalibrated van, a duplicate; day 1: the corrupt day); day 2 is added by a test.
FLEET_DAYS = 3


def tiny_fleet_spec(models_dir):
    from dataclasses import replace

    from roadpipe.fleet import fleet_example as fe

    car = fe.VehicleSpec("car", "car", str(models_dir), 1.0, (45.0, 80.0), (0.0, 0.3), 1.03)
    return replace(fe.FleetSpec(), network_rows=3, network_cols=3, network_spacing_m=500.0,
                   days=FLEET_DAYS, passes_per_day=6, pass_length_m=(900.0, 1300.0),
                   roughened_segments=2, potholes=1, vehicles=(car,))


@pytest.fixture(scope="session")
def fleet_tiny(survey_tiny, tmp_path_factory):
    """The tiny fleet's first two days written and run through ``roadpipe fleet run`` (the
    fleet workflow): a dict with ``fleet`` (its folder), ``spec``, ``config`` (the overlay),
    ``results``, ``proc`` (the command's process, with ``wall_s``)."""
    from roadpipe.applications.fleet_simulate import true_vehicles
    from roadpipe.fleet import fleet_example as fe

    tmp = tmp_path_factory.mktemp("fleet")
    spec = tiny_fleet_spec(survey_tiny[2] / "models")
    fe.write_fleet(spec, tmp / "fleet", true_vehicles(), days=[0, 1])
    results = tmp / "results"
    cfg = tmp / "fleet.yaml"
    cfg.write_text(yaml.safe_dump({
        "results_dir": str(results), "drives_dir": str(tmp / "fleet" / "drives"),
        "network": str(tmp / "fleet" / "network.geojson"),
        "vehicles": str(tmp / "fleet" / "vehicles.yaml"), "reference_days": 1}))
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "roadpipe", "fleet", "run", "--configfile",
                           str(cfg)], cwd=ROOT, capture_output=True, text=True, timeout=1200)
    proc.wall_s = time.monotonic() - start
    assert proc.returncode == 0, proc.stderr[-4000:]
    return {"fleet": tmp / "fleet", "spec": spec, "config": cfg, "results": results,
            "proc": proc, "tmp": tmp}


# ----------------------------------------------------------------------------- Hypothesis
# Two profiles for the property-based tests (tests/test_fuzz.py). "fast" is the default: a
# fixed, derandomized sequence of few examples, no shrinking (the fast tier stays fast even
# where a property fails; the failing example is still printed), so `make test-fast` gives
# the same examples on every run. "full" draws four times as many, also derandomized (CI
# reproducible: the same examples on every run), and shrinks a failure to its smallest
# example; the fuzz tests' `@pytest.mark.slow` variants run under it (`make test`), and
# HYPOTHESIS_PROFILE=full selects it for every Hypothesis test. A wider random search:
# HYPOTHESIS_PROFILE=explore (200 random examples per test, minutes per test).
import os as _os

from hypothesis import HealthCheck as _HealthCheck
from hypothesis import Phase as _Phase
from hypothesis import settings as _hyp_settings

_hyp_settings.register_profile(
    "fast", derandomize=True, max_examples=6, deadline=None, database=None,
    phases=(_Phase.explicit, _Phase.generate), print_blob=False,
    suppress_health_check=[_HealthCheck.too_slow, _HealthCheck.data_too_large,
                           _HealthCheck.filter_too_much])
_hyp_settings.register_profile(
    "full", derandomize=True, max_examples=25, deadline=None, database=None,
    suppress_health_check=[_HealthCheck.too_slow, _HealthCheck.data_too_large,
                           _HealthCheck.filter_too_much])
_hyp_settings.register_profile(
    "explore", max_examples=200, deadline=None,
    suppress_health_check=[_HealthCheck.too_slow, _HealthCheck.data_too_large,
                           _HealthCheck.filter_too_much])
_hyp_settings.load_profile(_os.environ.get("HYPOTHESIS_PROFILE", "fast"))
