"""The experiment layer: scenario construction, seeds, sensor noise, speed blending, selection."""
import json

import numpy as np
import pytest
import xarray as xr
import yaml
from pathlib import Path

from roadpipe.physics import assess, road, vehicle
from roadpipe.applications import experiment
from roadpipe.reconstruction import methods
from roadpipe.applications import simulation, specs
from roadpipe.estimators import narx
from roadpipe.estimators import select

ROOT = Path(__file__).resolve().parents[1]
CFG = yaml.safe_load((ROOT / "config/config.yaml").read_text())
SMALL_ROAD = specs.RoadSpec.from_config(CFG["road"]).replace(length_m=128.0)


def test_training_roads_follow_their_bounds_and_seed():
    a = simulation.training_roads("C", ["lower", "upper"], 11, SMALL_ROAD)
    b = simulation.training_roads("C", ["lower", "upper"], 11, SMALL_ROAD)
    np.testing.assert_array_equal(a["elevation_m"].values, b["elevation_m"].values)
    var = a["elevation_m"].var("distance_m").values
    # same phases would give exactly 4x; independent streams give roughly 4x (upper/lower = 4)
    assert 1.0 < var[1] / var[0] < 16.0
    c = simulation.training_roads("C", ["lower", "upper"], 12, SMALL_ROAD)
    assert not np.allclose(a["elevation_m"].values, c["elevation_m"].values)


def test_damage_scenarios_share_the_base_road():
    spec = specs.ScenarioSpec.from_config(CFG["scenarios"]["damage"]).replace(repetitions=1)
    damage = specs.DamageScenariosSpec.from_config(CFG["damage_scenarios"])
    ds = simulation.scenario_roads("damage", spec, SMALL_ROAD, damage)
    assert list(ds["defect"].values) == ["dam1", "dam2", "dam3", "dam4"]
    diff = ds["elevation_m"].values[3] - ds["elevation_m"].values[0]
    x = ds["distance_m"].values
    expected = road.damage(x, CFG["damage_scenarios"]["dam4"]) - road.damage(x, CFG["damage_scenarios"]["dam1"])
    np.testing.assert_allclose(diff, expected, atol=1e-12)


def test_sensor_noise_has_the_requested_ratio_and_band():
    spec = specs.ScenarioSpec.from_config({"iso_class": "A", "bound": "mean", "speeds_kmh": [50],
                                           "repetitions": 1, "seed": 1})
    roads = simulation.scenario_roads("noise", spec, SMALL_ROAD)
    ds = simulation.drive(roads, "road_case", [50], vehicle.load_parameters(CFG["vehicle"]),
                          specs.SimulationSpec.from_config(CFG["simulation"]),
                          noise_to_signal=[0.0, 0.3], noise_seed=4)
    clean, noisy = ds["accel_sprung_mps2"].values
    ratio = np.std(noisy - clean) / np.std(clean)
    assert ratio == pytest.approx(0.3, rel=1e-6)
    assert np.array_equal(ds["noise_to_signal"].values, [0.0, 0.3])


def test_speed_weights_blend_between_grid_speeds():
    assert methods.speed_weights(50, [20, 30, 50, 80]) == [(50.0, 1.0)]
    (lo, wl), (hi, wh) = methods.speed_weights(40, [20, 30, 50, 80])
    assert (lo, hi) == (30.0, 50.0) and wl == pytest.approx(0.5) and wh == pytest.approx(0.5)
    with pytest.raises(ValueError, match="outside the trained range"):
        methods.speed_weights(90, [20, 30, 50, 80])


def test_lookahead_offsets_from_blocks():
    offs = narx.lookahead_offsets([[-1.0, 0.0, 0.5], [0.0, 2.0, 1.0]], 0.25)
    assert offs == [-4, -2, 0, 4, 8]
    with pytest.raises(ValueError):
        narx.lookahead_offsets([[0.0, 1.0, 0.0]], 0.25)


def test_psd_consistency_picks_the_network_whose_output_matches_its_class():
    x, z = road.synthesize_profile(512, 0.25, road.gd_n0("D"), 3)
    # a network trained on class c is modelled as scaling the road towards class c
    estimates = {c: z * np.sqrt(road.gd_n0(c) / road.gd_n0("D")) ** 0.5 for c in "ABCDEFGH"}
    chosen, conf, dist = select.select_psd_consistency(estimates, 0.25, (0.05, 1.0))
    assert chosen == "D" and 0 < conf <= 1
    assert dist["D"] == min(dist.values())
    assert select.select_oracle({"C": z * 0.5, "D": z * 1.01}, z) == "D"


def test_defect_metrics_find_the_papers_pothole_with_no_false_detection():
    x, z = road.synthesize_profile(200, 0.25, road.gd_n0("A"), 5)
    z = z + road.pothole(x, start_m=50.0, width_m=2.0, amplitude_m=-0.012)
    m = experiment.defect_metrics(z, x, 0.25, [(51.0, 2.0)], [])
    assert abs(m["pothole_error_m"]) <= 0.5
    assert m["potholes_missed"] == 0 and m["false_detections"] == 0


def test_persistence_is_the_truth_one_sample_late():
    import xarray as xr

    z = np.arange(6.0)[None, :] ** 2
    resp = xr.Dataset({"road_front_m": (("record", "distance_m"), z)},
                      coords={"distance_m": np.arange(6) * 0.25, "record": [0],
                              "speed_kmh": ("record", [50.0])})
    recs = experiment.workflow_reconstructors("persistence", ["persistence"])
    est = experiment.reconstruct_scenario("persistence", resp, recs)["elevation_est_m"].values[0, 0, 0]
    assert np.isnan(est[0]) and np.array_equal(est[1:], z[0, :-1])


def test_profile_metrics_on_the_truth_are_perfect():
    x, z = road.synthesize_profile(512, 0.25, road.gd_n0("C"), 8)
    est = z.copy()
    est[:40] = np.nan  # an incomplete window at the start
    m = experiment.profile_metrics(est, z, 0.25, CFG["assessment"])
    assert m["r_raw"] == pytest.approx(1.0) and m["error_raw_pct"] == pytest.approx(0.0, abs=1e-9)
    assert m["class_est"] == assess.classify_profile(z[40:], 0.25)["iso_class"]


# ----------------------------------------------------------------------------- kalman_selfcal
KALMAN_CFG = {"channels": ["accel_sprung_mps2", "accel_front_axle_mps2"], "noise_to_signal": 0.01,
              "nominal": {"uncertainty": 0.10, "seed": 11}, "selfcal_segment_m": 64.0}
KALMAN_PROTOCOLS = ("kalman", "kalman_true_vehicle", "kalman_selfcal")


def reconstruct_kalman(resp, params, cfg, selfcal=False, iri_calibration=None):
    """The workflow's kalman job: the family's methods through the command's pipeline."""
    protocols = KALMAN_PROTOCOLS if selfcal else KALMAN_PROTOCOLS[:2]
    recs = experiment.workflow_reconstructors("kalman", protocols, vehicle_cfg=params,
                                              kalman_cfg=cfg, iri_calibration=iri_calibration)
    return experiment.reconstruct_scenario("kalman", resp, recs, true_vehicle=params)
#: Widening factor of the hand-made calibration passed to reconstruct_kalman.
WIDEN = 1.3
SELFCAL_VARS = ("payload_est", "iri_low_m_per_km", "iri_high_m_per_km", "iri_cal_low_m_per_km",
                "iri_cal_high_m_per_km")
#: Of these, what only the self-calibrated method has: every Kalman method reports the
#: posterior interval of its draws (as the command does), only kalman_selfcal reads the payload
#: and has a conformal calibration.
SELFCAL_ONLY = ("payload_est", "iri_cal_low_m_per_km", "iri_cal_high_m_per_km")


@pytest.fixture(scope="module")
def kalman_drives():
    """Two 256 m drives of the exact truck on one class C road at 40 km/h, unladen and +0.3
    GVW (the layout of test_kalman._responses, shorter), and the road."""
    x, z = road.synthesize_profile(256.0, 0.25, road.gd_n0("C"), 5)
    roads = xr.Dataset({"elevation_m": (("road_case", "distance_m"), z[None])},
                       coords={"distance_m": x})
    sim = specs.SimulationSpec(internal_rate_hz=1000.0, antialias="zero_phase", extraneous_forces=False,
                               force_seed=0)
    params = vehicle.load_parameters(CFG["vehicle"])
    return roads, simulation.drive(roads, "road_case", [40.0], params, sim,
                                   payload_fractions=(0.0, 0.3)), params


@pytest.fixture(scope="module")
def kalman_selfcal_run(kalman_drives):
    """reconstruct_kalman(selfcal=True) with a calibration of factor WIDEN; the segment
    lengths self_calibrate was called with."""
    from roadpipe.estimators import selfcal

    roads, resp, params = kalman_drives
    seen = []
    real = selfcal.self_calibrate

    def spy(*args, **kwargs):
        seen.append(kwargs.get("segment_m"))
        return real(*args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(selfcal, "self_calibrate", spy)
        ds = reconstruct_kalman(resp, params, KALMAN_CFG, selfcal=True,
                                iri_calibration={"widening_factor": WIDEN, "n_drives": 30,
                                                 "level": 0.9, "guaranteed": True,
                                                 "method": "test"})
    return ds, seen


@pytest.mark.slow
def test_reconstruct_kalman_selfcal_protocol_and_variables(kalman_drives, kalman_selfcal_run):
    roads, resp, params = kalman_drives
    ds, seen = kalman_selfcal_run
    protocols = list(ds["protocol"].values)
    assert protocols == ["kalman", "kalman_true_vehicle", "kalman_selfcal"]
    assert seen == [64.0, 64.0]              # selfcal_segment_m reaches the likelihood
    # every variable and coordinate states its units
    for name in list(ds.data_vars) + list(ds.coords):
        assert "units" in ds[name].attrs, name
    for k in SELFCAL_VARS:
        assert ds[k].dims == ("protocol", "record"), k
        v = ds[k].values
        assert np.isfinite(v[protocols.index("kalman_selfcal")]).all(), k
        others = v[[protocols.index("kalman"), protocols.index("kalman_true_vehicle")]]
        assert (np.isnan(others) if k in SELFCAL_ONLY else np.isfinite(others)).all(), k
    assert ds["selfcal_factor"].dims == ("record", "selfcal_parameter")
    sc = ds.sel(protocol="kalman_selfcal")
    np.testing.assert_array_equal(sc["payload_est"].values,
                                  ds["selfcal_factor"].sel(selfcal_parameter="payload_fraction").values)
    # the payload read from each record: 256 m, both channels (measured 0.014 and 0.309)
    assert np.abs(sc["payload_est"].values - resp["payload_fraction"].values).max() <= 0.05
    lo, hi = sc["iri_low_m_per_km"].values, sc["iri_high_m_per_km"].values
    med = sc["iri_reported_m_per_km"].values
    assert (lo <= med).all() and (med <= hi).all()
    # the calibrated interval: the posterior's widened by the factor, containing it
    cl, ch = sc["iri_cal_low_m_per_km"].values, sc["iri_cal_high_m_per_km"].values
    assert (cl < lo).all() and (hi < ch).all()
    np.testing.assert_allclose(cl, lo / WIDEN, rtol=1e-12)
    np.testing.assert_allclose(ch, hi * WIDEN, rtol=1e-12)
    assert set(json.loads(ds.attrs["seconds_per_record"])) == set(protocols)
    assert (ds["refusal"].values == "").all()
    # the profile itself is a reconstruction of the road
    z = roads["elevation_m"].values[0]
    for r in range(resp.sizes["record"]):
        est = sc["elevation_est_m"].values[0, r]
        assert np.isfinite(est).all()
        assert assess.pearson_r(assess.bandpass(est, 0.25, (1.0, 50.0)),
                                assess.bandpass(z, 0.25, (1.0, 50.0))) > 0.9


@pytest.mark.slow
def test_assessment_carries_the_selfcal_variables(kalman_drives, kalman_selfcal_run):
    """assess_scenario copies CARRIED_PER_RECORD per protocol, with their units; report's
    interval coverage reads them."""
    from roadpipe.applications import report

    roads, resp, params = kalman_drives
    ds, _ = kalman_selfcal_run
    plain = reconstruct_kalman(resp, params, KALMAN_CFG)   # no selfcal variables
    a = experiment.assess_scenario(roads, resp, [plain, ds], CFG["assessment"])
    protocols = list(a["protocol"].values)
    assert protocols == ["kalman", "kalman_true_vehicle"] * 2 + ["kalman_selfcal"]
    assert set(SELFCAL_VARS) <= set(experiment.CARRIED_PER_RECORD)
    for k, (units, _) in experiment.CARRIED_PER_RECORD.items():
        assert a[k].dims == ("protocol", "record") and a[k].attrs["units"] == units, k
        np.testing.assert_array_equal(a[k].values[-1], ds[k].sel(protocol="kalman_selfcal").values)
        if k in SELFCAL_ONLY:
            assert np.isnan(a[k].values[:-1]).all(), k
    post = report.interval_coverage(a, "kalman_selfcal", "post")
    cal = report.interval_coverage(a, "kalman_selfcal", "cal")
    assert post["drives"] == cal["drives"] == 2
    assert cal["width_pct_median"] > post["width_pct_median"]
    assert cal["coverage_pct"] >= post["coverage_pct"]
    assert report.interval_coverage(a.isel(protocol=[0]), "kalman", "cal") == {}   # none for it
    assert report.interval_coverage(a.isel(protocol=[0]), "kalman", "post")["drives"] == 2


def test_reconstruct_kalman_selfcal_without_calibration(kalman_drives):
    roads, resp, params = kalman_drives
    ds = reconstruct_kalman(resp.isel(record=[1]), params, KALMAN_CFG, selfcal=True)
    sc = ds.sel(protocol="kalman_selfcal")
    assert np.isfinite(sc["iri_low_m_per_km"].values).all()
    assert np.isnan(sc["iri_cal_low_m_per_km"].values).all()
    assert np.isnan(sc["iri_cal_high_m_per_km"].values).all()


def test_reconstruct_kalman_without_selfcal(kalman_drives):
    roads, resp, params = kalman_drives
    ds = reconstruct_kalman(resp, params, KALMAN_CFG)
    assert tuple(ds["protocol"].values) == ("kalman", "kalman_true_vehicle")
    for k in SELFCAL_ONLY:
        assert np.isnan(ds[k].sel(protocol="kalman").values).all(), k
    assert "selfcal_factor" not in ds and "selfcal_parameter" not in ds.coords
    assert set(json.loads(ds.attrs["seconds_per_record"])) == {"kalman", "kalman_true_vehicle"}


@pytest.mark.slow
def test_kalman_iri_calibration_on_validation_drives(kalman_drives, kalman_selfcal_run):
    """The same drives, seeds and segments as reconstruct_kalman: the same posterior
    intervals, Q the largest score (n = 2 < 9: not guaranteed)."""
    roads, resp, params = kalman_drives
    ds, _ = kalman_selfcal_run
    (sc_method,) = experiment.workflow_reconstructors(
        "kalman", ["kalman_selfcal"], vehicle_cfg=params, kalman_cfg=KALMAN_CFG).values()
    cal = experiment.kalman_iri_calibration(resp, sc_method)
    assert cal["n_drives"] == 2 and cal["level"] == 0.9 and cal["guaranteed"] is False
    sc = ds.sel(protocol="kalman_selfcal")
    lo, hi = sc["iri_low_m_per_km"].values, sc["iri_high_m_per_km"].values
    y = np.array([assess.iri(resp["road_front_m"].values[r], 0.25) for r in range(2)])
    q = np.max(np.maximum(np.log(lo / y), np.log(y / hi)))
    assert cal["widening_log"] == pytest.approx(q, rel=1e-9, abs=1e-12)
    assert cal["posterior_coverage"] == pytest.approx(np.mean((lo <= y) & (y <= hi)))


def test_a_reconstruction_step_receives_no_truth(kalman_drives):
    """The records a reconstruct job reads hold the accelerations and the logged speed only;
    an honest method makes the same profile from them as from the full responses, and a
    method that reads the truth refuses to run without it."""
    roads, resp, params = kalman_drives
    view = experiment.record_view(resp)
    assert not set(experiment.TRUTH_VARIABLES) & set(view.variables)
    assert "payload_fraction" not in view.coords and "parameters_json" in view.attrs
    assert "vehicle" not in json.loads(view.attrs["parameters_json"])
    recs = experiment.workflow_reconstructors("kalman", ["kalman"], vehicle_cfg=params, kalman_cfg=KALMAN_CFG)
    a = experiment.reconstruct_scenario("kalman", view, recs)["elevation_est_m"].values
    b = experiment.reconstruct_scenario("kalman", resp, recs)["elevation_est_m"].values
    np.testing.assert_array_equal(a, b)
    bound = experiment.workflow_reconstructors("kalman", ["kalman_true_vehicle"], vehicle_cfg=params,
                                               kalman_cfg=KALMAN_CFG)
    ds = experiment.reconstruct_scenario("kalman", view, bound)      # no true payload: refused
    assert all("true payload" in r for r in ds["refusal"].values[0])
    with pytest.raises(ValueError, match="reads the true profile"):
        experiment.reconstruct_scenario("persistence", view, experiment.workflow_reconstructors(
            "persistence", ["persistence"]))
