"""The Snakemake workflow on the small CI config: end to end, then what an edit reruns.

Runs the whole DAG once (a few minutes on 2 cores) into a temporary results directory, then
checks through Snakemake's Python API (dry runs) that a complete run plans nothing, that
editing one class's setting plans only that class's chain, and that editing one figure's
style plans only that figure.
"""
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.workflow
SNAKEMAKE = [sys.executable, "-m", "snakemake"]


def _planned(configfiles):
    """(rule, wildcards) of every job a dry run would execute."""
    from snakemake.api import SnakemakeApi
    from snakemake.settings.types import (ConfigSettings, DAGSettings, OutputSettings, Quietness,
                                          ResourceSettings, StorageSettings)

    with SnakemakeApi(OutputSettings(quiet={Quietness.ALL})) as api:
        wf = api.workflow(
            resource_settings=ResourceSettings(cores=2),
            config_settings=ConfigSettings(configfiles=[Path(c) for c in configfiles]),
            storage_settings=StorageSettings(),
            snakefile=ROOT / "Snakefile",
            workdir=ROOT,
        )
        wf.dag(DAGSettings()).execute_workflow(executor="dryrun")
        dag = wf._workflow.dag
        return {(j.rule.name, tuple(sorted(dict(j.wildcards).items())))
                for j in dag.needrun_jobs(exclude_finished=False)}


def _config(tmp, name, extra):
    path = tmp / name
    path.write_text(yaml.safe_dump(extra))
    return path


@pytest.fixture(scope="module")
def ci_run(ci_local_run):
    return ci_local_run["tmp"], ci_local_run["results"], list(ci_local_run["configs"])


def test_every_figure_table_and_report_is_produced(ci_run):
    _, results, _ = ci_run
    for n in range(3, 18):
        for ext in ("png", "pdf"):
            path = results / "figures" / f"fig{n:02d}.{ext}"
            assert path.is_file() and path.stat().st_size > 1000, path
    for n in range(1, 5):
        for ext in ("csv", "md"):
            assert (results / "tables" / f"table{n}.{ext}").is_file()
    report = (results / "REPORT.md").read_text()
    assert "open_loop" in report and "paper" in report


def test_netcdf_outputs_carry_units_and_parameters(ci_run):
    from roadpipe import io

    _, results, _ = ci_run
    files = sorted(results.rglob("*.nc"))
    assert len(files) > 20
    for path in files:
        ds = io.read_netcdf(path)
        io.check_annotated(ds)
        assert "roadpipe_version" in ds.attrs and "kind" in ds.attrs, path


def test_nothing_planned_after_a_complete_run(ci_run):
    _, _, configs = ci_run
    assert _planned(configs) == set()


def test_editing_one_class_plans_only_that_class_chain(ci_run):
    tmp, _, configs = ci_run
    edit = _config(tmp, "edit_class.yaml", {"classes": {"A": {"train_seed": 4242}}})
    planned = _planned(configs + [edit])
    rules = {rule for rule, _ in planned}
    assert ("training_roads", (("cls", "A"),)) in planned
    assert ("train_narx", (("cls", "A"),)) in planned
    assert ("train_per_speed", (("cls", "A"), ("family", "lookahead"))) in planned
    assert ("train_per_speed", (("cls", "A"), ("family", "linear"))) in planned
    # nothing of class C, no test roads/responses, no vehicle-only figures or tables
    assert not any(dict(w).get("cls") == "C" for _, w in planned)
    assert not rules & {"test_roads", "test_responses", "step_response", "table", "train_table4"}
    figs = {dict(w)["fig"] for r, w in planned if r == "figure"}
    assert "fig03" not in figs and "fig05" not in figs and "fig06" in figs


def test_editing_one_figure_style_plans_only_that_figure(ci_run):
    tmp, _, configs = ci_run
    edit = _config(tmp, "edit_fig.yaml", {"figures": {"per_figure": {"fig08": {"width_in": 9.0}}}})
    assert _planned(configs + [edit]) == {("figure", (("fig", "fig08"),)), ("all", ())}


def test_a_wrong_config_key_fails_at_parse_time_naming_it(tmp_path):
    bad = _config(tmp_path, "bad.yaml", {"road": {"lenght_m": 100.0}})
    proc = subprocess.run(SNAKEMAKE + ["-n", "--configfile", str(ROOT / "config/ci.yaml"), str(bad)],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode != 0
    assert "lenght_m" in proc.stdout + proc.stderr


def test_a_wrong_config_value_fails_naming_it(tmp_path):
    bad = _config(tmp_path, "bad.yaml", {"speeds_kmh": [20, -5]})
    proc = subprocess.run(SNAKEMAKE + ["-n", "--configfile", str(ROOT / "config/ci.yaml"), str(bad)],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode != 0
    assert "speeds_kmh" in proc.stdout + proc.stderr


def test_html_report_has_a_caption_per_figure(ci_run):
    tmp, results, configs = ci_run
    html = tmp / "report.html"
    cmd = SNAKEMAKE + ["--configfile", *map(str, configs), "--report", str(html)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = html.read_text(errors="replace")
    assert "ISO 8608 displacement PSD classes" in text  # fig03's caption
    assert "open_loop used the true profile" in text


# ----------------------------------------------------------------------------- the science
def _assessment(results, scenario):
    from roadpipe import io

    return io.read_netcdf(results / "assessments" / f"{scenario}.nc", kind="assessment")


def _r(ds, protocol, var="r_raw"):
    import numpy as np

    from roadpipe.estimators.select import selection_for

    return float(np.nanmedian(ds[var].sel(protocol=protocol, selection=selection_for(protocol)).values))


def test_open_loop_scores_like_persistence(ci_run):
    """The trap, measured: the paper's open_loop NARX (true profile fed back) scores within a
    point of R of z_hat(t) = z(t - 1), on the paper's scenarios and off the grid alike."""
    _, results, _ = ci_run
    for scenario in ("classes", "generalisation"):
        ds = _assessment(results, scenario)
        assert abs(_r(ds, "open_loop") - _r(ds, "persistence")) <= 0.01, scenario


def test_open_loop_ignores_the_accelerations(ci_run):
    """Sensor noise 0 -> 0.2 of the signal moves the open_loop error by < 1 point: it barely
    uses the accelerations (measured on CI: 5.6 % at both levels)."""
    import numpy as np

    _, results, _ = ci_run
    ds = _assessment(results, "noise")
    err = ds["error_raw_pct"].sel(protocol="open_loop", selection="oracle")
    nsr = ds["noise_to_signal"].values
    lo, hi = float(np.nanmean(err.values[nsr == nsr.min()])), float(np.nanmean(err.values[nsr == nsr.max()]))
    assert abs(hi - lo) < 1.0


def test_closed_loop_collapses_and_the_model_based_bound_does_not(ci_run):
    """Honest numbers on the generalisation drives: the paper's network run on its own
    estimates collapses (measured median band R 0.16 on CI), the smoother given the exact
    vehicle stays high (0.87), the nominal-vehicle smoother sits below its bound (0.62)."""
    _, results, _ = ci_run
    ds = _assessment(results, "generalisation")
    assert _r(ds, "closed_loop", "r_band") < 0.5
    assert _r(ds, "kalman_true_vehicle", "r_band") > 0.75
    assert _r(ds, "kalman", "r_band") < _r(ds, "kalman_true_vehicle", "r_band")


def test_one_range_model_beats_the_per_speed_models_off_the_grid(ci_run):
    """On the CI config (12 training drives of 128 m) the range reconstructor reaches median
    band R 0.89 on the generalisation drives, the per-speed linear inverses 0.44 (measured)."""
    _, results, _ = ci_run
    ds = _assessment(results, "generalisation")
    assert _r(ds, "range_linear", "r_band") > 0.8
    assert _r(ds, "range_linear", "r_band") > _r(ds, "linear", "r_band") + 0.2


def test_generalisation_outputs(ci_run):
    import pandas as pd

    _, results, _ = ci_run
    table = pd.read_csv(results / "tables" / "generalisation.csv")
    assert set(table["protocol"]) == {"persistence", "open_loop", "closed_loop", "lookahead",
                                      "linear", "kalman", "kalman_true_vehicle", "kalman_selfcal",
                                      "range_linear"}
    assert (table["drives"] == 12).all()
    splits = pd.read_csv(results / "tables" / "generalisation_splits.csv")
    assert {"mean speed", "speed profile", "payload"} <= set(splits["split"])
    assert set(splits[splits["split"] == "speed profile"]["group"]) == {"constant", "varying"}
    for fig in ("r_speed", "r_payload", "iri"):
        assert (results / "figures" / f"generalisation_{fig}.png").stat().st_size > 1000
    report = (results / "REPORT.md").read_text()
    assert "## Beyond the training grid" in report
