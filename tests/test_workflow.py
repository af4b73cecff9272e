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
    estimates collapses (measured median band R 0.159 on CI), the smoother given the exact
    vehicle stays high (0.9986). The bound against the nominal-vehicle smoother (0.757):
    test_exact_truck_bound_beats_the_nominal_truck_drive_by_drive."""
    _, results, _ = ci_run
    ds = _assessment(results, "generalisation")
    assert _r(ds, "closed_loop", "r_band") < 0.5
    assert _r(ds, "kalman_true_vehicle", "r_band") > 0.75


def _per_drive(ds, protocol, var="r_band"):
    from roadpipe.estimators.select import selection_for

    return ds[var].sel(protocol=protocol, selection=selection_for(protocol)).values


def test_exact_truck_bound_beats_the_nominal_truck_drive_by_drive(ci_run):
    """Guards that ``kalman_true_vehicle`` is given the simulator's exact truck with each
    drive's payload and ``kalman`` the nominal (+-10 %, seed 11), unladen truck: paired on the
    same drives with stated margins (it replaces "median kalman < median bound", which holds
    for almost any two different smoothers). Its negative control, the same two protocols on
    drives of the NOMINAL truck (the gap must flip): test_kalman.py's
    test_nominal_vs_true_vehicle_negative_control.

    Measured on the 12 CI drives: bound 0.9895-0.9998; gap (bound - kalman) 0.036 on the one
    near-unladen drive (payload 0.027: only the nominal factors differ), 0.106-0.600 on the 11
    drives with payload >= 0.1 GVW, median 0.238 (robust se of the median 0.040)."""
    import numpy as np

    _, results, _ = ci_run
    ds = _assessment(results, "generalisation")
    bound, nominal = _per_drive(ds, "kalman_true_vehicle"), _per_drive(ds, "kalman")
    payload = ds["payload_fraction"].values
    gap = bound - nominal
    assert bound.size == nominal.size == 12 and np.isfinite(gap).all()
    # the bound itself: >= 0.98 on every drive (measured min 0.9895; the nominal truck's 0.40-0.96)
    assert bound.min() >= 0.98, bound
    # every drive: the bound wins by >= 0.01, the unladen margin test_kalman.py holds on its road
    # (measured there 0.017 / 0.058; here 0.036 on the near-unladen drive)
    assert gap.min() >= 0.01, gap
    # the laden drives (>= 0.1 GVW: the unladen nominal truck is also wrong by the payload):
    # >= 0.05 each (measured min 0.106, half of it kept)
    laden = payload >= 0.1
    assert laden.sum() >= 6 and gap[laden].min() >= 0.05, (payload, gap)
    # median gap >= 0.158 = measured 0.238 - 2 robust standard errors of the median (0.040)
    assert np.median(gap) >= 0.158, gap


def _ci_config(configs):
    """config/config.yaml with the run's config files merged over it as Snakemake merges
    them (dicts merge, everything else is replaced)."""
    def merge(a, b):
        out = dict(a)
        for k, v in b.items():
            out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
        return out

    cfg = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    for c in configs:
        cfg = merge(cfg, yaml.safe_load(Path(c).read_text()) or {})
    return cfg


def test_conformal_iri_interval_is_calibrated_on_held_out_drives(ci_run):
    """Guards kalman_selfcal's conformally calibrated IRI interval end to end, where a check
    of the interval against itself widened by a constant passes for any factor: (1) the
    factor in models/kalman/iri_calibration.json is the ceil((n + 1) 0.9)-th smallest
    nonconformity score of the n validation drives, recomputed here from their posterior
    intervals without conformal_iri_calibration; (2) that factor is the one applied on the
    generalisation drives; (3) it holds its level there (drives the calibration never saw).

    Measured: n = 9, posterior coverage 0 of 9, factor 1.3255 (log 0.2818, the largest score:
    ceil(10 x 0.9) = 9); on the 12 generalisation drives the posterior interval covers 1, the
    calibrated one 12 (median width 57.7 % of the IRI)."""
    import json
    import math

    import numpy as np

    from roadpipe import io
    from roadpipe.applications import experiment
    from roadpipe.physics import assess, vehicle
    from roadpipe.reconstruction import pipeline

    _, results, configs = ci_run
    cfg = _ci_config(configs)
    cal = json.loads((results / "models" / "kalman" / "iri_calibration.json").read_text())
    validation = io.read_netcdf(results / "responses" / "range" / "exact" / "validation.nc",
                                kind="vehicle_responses")
    n = validation.sizes["record"]
    assert cal["n_drives"] == n == cfg["range_models"]["validation"]["drives"] == 9
    assert cal["level"] == 0.9 and cal["guaranteed"] is True
    # held out: the validation drives are drawn on their own seed, not the generalisation set's
    assert cfg["range_models"]["validation"]["seed"] != cfg["scenarios"]["generalisation"]["seed"]

    # (1) the scores of the validation drives, as the rule reconstructs them (drive r seeded r)
    kalman_cfg = {k: v for k, v in cfg["baselines"]["kalman"].items() if k != "selfcal_scenarios"}
    (method,) = experiment.workflow_reconstructors(
        "kalman", ["kalman_selfcal"], vehicle_cfg=vehicle.load_parameters(cfg["vehicle"]),
        kalman_cfg=kalman_cfg).values()
    dx = float(validation["distance_m"].values[1] - validation["distance_m"].values[0])
    scores, inside = [], []
    for r, record in enumerate(experiment.drive_records(validation)):
        iv = pipeline.reconstruct_record(record, method.with_seed(r)).iri
        y = float(assess.iri(validation["road_front_m"].values[r], dx))
        scores.append(max(math.log(iv["low"] / y), math.log(y / iv["high"])))
        inside.append(iv["low"] <= y <= iv["high"])
    k = math.ceil((n + 1) * 0.9)
    q = sorted(scores)[k - 1]
    assert cal["widening_log"] == pytest.approx(q, rel=1e-9, abs=1e-12), (cal, sorted(scores))
    assert cal["widening_factor"] == pytest.approx(math.exp(q), rel=1e-9)
    assert cal["posterior_coverage"] == pytest.approx(np.mean(inside))

    # (2) applied on the generalisation drives: [min(low / f, median), max(high f, median)]
    ds = _assessment(results, "generalisation")
    f = cal["widening_factor"]
    sc = ds.sel(protocol="kalman_selfcal")
    lo, hi = sc["iri_low_m_per_km"].values, sc["iri_high_m_per_km"].values
    cl, ch = sc["iri_cal_low_m_per_km"].values, sc["iri_cal_high_m_per_km"].values
    med = _per_drive(ds, "kalman_selfcal", "iri_est_m_per_km")
    np.testing.assert_allclose(cl, np.minimum(lo / f, med), rtol=1e-9)
    np.testing.assert_allclose(ch, np.maximum(hi * f, med), rtol=1e-9)

    # (3) coverage on the held-out drives against the nominal 90 %. With n = 9 validation
    # drives the coverage given one calibration is Beta(9, 1) (mean 0.9, not concentrated),
    # so the hits of 12 exchangeable drives are beta-binomial(12, 9, 1): P(<= 6) = 1.7 %,
    # P(<= 7) = 3.9 %. Floor: >= 7 of 12 (measured 12; the posterior interval alone 1).
    y = ds["iri_true_m_per_km"].values
    hits = int(np.sum((cl <= y) & (y <= ch)))
    assert y.size == 12 and hits >= 7, (hits, cl, y, ch)


def test_kalman_selfcal_floors_on_the_ci_drives(ci_run):
    """CI-scale floors of kalman_selfcal on the 12 generalisation drives (the interval's
    coverage: test_conformal_iri_interval_is_calibrated_on_held_out_drives). Each is the
    measured median minus (or, for an error, plus) 2 robust standard errors of the median,
    1.2533 x 1.4826 MAD / sqrt(12), from the spread across the drives.

    Measured band R per drive 0.838-0.997, median 0.9908 (MAD 0.0055, se 0.0030); |IRI
    error| 0.46-13.7 %, median 4.78 % (MAD 1.84 %, se 0.99 %)."""
    import numpy as np

    _, results, _ = ci_run
    ds = _assessment(results, "generalisation")
    r = _per_drive(ds, "kalman_selfcal")
    assert r.size == 12 and np.isfinite(r).all()
    assert np.median(r) >= 0.984, r                    # 0.9908 - 2 x 0.0030
    y = ds["iri_true_m_per_km"].values
    err = 100 * np.abs(_per_drive(ds, "kalman_selfcal", "iri_est_m_per_km") - y) / y
    assert np.median(err) <= 6.75, err                 # 4.78 + 2 x 0.99


def test_one_range_model_beats_the_per_speed_models_off_the_grid(ci_run):
    """On the CI config (12 training drives of 128 m) the range reconstructor reaches median
    band R 0.89 on the generalisation drives, the per-speed linear inverses 0.44 (measured)."""
    _, results, _ = ci_run
    ds = _assessment(results, "generalisation")
    assert _r(ds, "range_linear", "r_band") > 0.8
    assert _r(ds, "range_linear", "r_band") > _r(ds, "linear", "r_band") + 0.2


def test_the_default_is_trained_on_the_nominal_truck_and_its_bound_on_the_exact_one(ci_run):
    """No inverse crime: range_linear's drives (training and validation) are simulated with the
    nominal truck the Kalman route believes in (baselines.kalman.nominal), not the simulator's
    truck the test sets are driven with; range_linear_true_vehicle, the labelled bound, is
    trained on the exact truck's drives; every comparison table reports both."""
    import json

    import pandas as pd

    from roadpipe import io
    from roadpipe.physics import vehicle
    from roadpipe.reconstruction import reconstructors

    _, results, configs = ci_run
    cfg = _ci_config(configs)
    exact = json.loads(json.dumps(vehicle.load_parameters(cfg["vehicle"]), sort_keys=True))
    nominal = json.loads(json.dumps(vehicle.nominal_parameters(
        exact, **cfg["baselines"]["kalman"]["nominal"]), sort_keys=True))
    assert nominal != exact
    for split in ("train", "validation"):
        for truck, params in (("nominal", nominal), ("exact", exact)):
            ds = io.read_netcdf(results / "responses" / "range" / truck / f"{split}.nc",
                                kind="vehicle_responses")
            assert json.loads(ds.attrs["parameters_json"])["vehicle"] == params, (truck, split)
    for family, params in (("range_linear", nominal), ("range_linear_true_vehicle", exact)):
        model = reconstructors.load(results / "models" / family / "ALL.npz")
        trained = model.metadata["training_parameters"]
        assert trained["vehicle"] == params, family
    assert sorted(p.name for p in (results / "models" / "range_linear_true_vehicle").glob("*.npz")) \
        == ["ALL.npz"]                      # a bound: no one-accelerometer models for the command
    manifest = json.loads((results / "models" / "MANIFEST.json").read_text())
    assert {"range_linear", "range_linear_true_vehicle"} <= set(manifest["families"])
    for scenario in cfg["scenarios"]:
        table = pd.read_csv(results / "tables" / f"compare_{scenario}.csv")
        assert {"range_linear", "range_linear_true_vehicle"} <= set(table["protocol"]), scenario


def test_generalisation_outputs(ci_run):
    import pandas as pd

    _, results, _ = ci_run
    table = pd.read_csv(results / "tables" / "generalisation.csv")
    assert set(table["protocol"]) == {"persistence", "open_loop", "closed_loop", "lookahead",
                                      "linear", "kalman", "kalman_true_vehicle", "kalman_selfcal",
                                      "range_linear", "range_linear_true_vehicle"}
    assert (table["drives"] == 12).all()
    splits = pd.read_csv(results / "tables" / "generalisation_splits.csv")
    assert {"mean speed", "speed profile", "payload"} <= set(splits["split"])
    assert set(splits[splits["split"] == "speed profile"]["group"]) == {"constant", "varying"}
    for fig in ("r_speed", "r_payload", "iri"):
        assert (results / "figures" / f"generalisation_{fig}.png").stat().st_size > 1000
    report = (results / "REPORT.md").read_text()
    assert "## Beyond the training grid" in report
