"""The generalisation test set (issue 10): drawn conditions, seeds, logging in time, and the
one defect detector scored against the truth."""
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.stats
import yaml

from roadpipe.physics import defects, road, vehicle
from roadpipe.applications import experiment, generalisation, specs

ROOT = Path(__file__).resolve().parents[1]
CONFIG = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
SPEC = specs.GeneralisationSpec.from_config(CONFIG["scenarios"]["generalisation"])


def _small(**over):
    spec = specs.GeneralisationSpec.from_config(dict(CONFIG["scenarios"]["generalisation"], **over))
    road = specs.RoadSpec.from_config(CONFIG["road"]).replace(length_m=160.0)
    return spec, road


def test_default_set_meets_the_issue():
    drives = generalisation.draw_drives(SPEC, CONFIG["road"]["length_m"])
    assert len(drives) >= 120
    kinds = [d["speed_profile"] for d in drives]
    assert sum(k != "constant" for k in kinds) >= len(drives) / 3
    assert set(kinds) == set(generalisation.SPEED_PROFILES)
    for d in drives:
        lo, hi = road.gd_n0(d["iso_class"], "lower"), road.gd_n0(d["iso_class"], "upper")
        assert lo <= d["gd_n0_m3"] <= hi
        assert 0.0 <= d["payload_fraction"] <= 0.5 and 0.0 <= d["noise_to_signal"] <= 0.05
    # roughness is spread inside each class, not at its mean
    spread = np.log(np.array([d["gd_n0_m3"] / road.gd_n0(d["iso_class"], "mean") for d in drives]))
    assert np.std(spread) > 0.25
    # Guards that the constant speeds are drawn uniformly over the configured range, i.e. off
    # the training grid by construction, not snapped to, clustered at or confined near the grid
    # speeds (asserting "no speed equals a grid speed" of a continuous draw could never fail).
    # Measured on the default set: 66 constant drives, 20.18-79.67 km/h, KS p = 0.32, largest
    # gap 3.9 km/h, 7 of 66 within 1 km/h of a grid speed.
    constant = np.array([d["speed"]["v_kmh"] for d in drives if d["speed_profile"] == "constant"])
    lo_v, hi_v = map(float, CONFIG["scenarios"]["generalisation"]["speed_range_kmh"])
    assert constant.size >= 40 and lo_v <= constant.min() and constant.max() <= hi_v
    # uniform on [lo_v, hi_v]: Kolmogorov-Smirnov at the 1 % level (a draw from the grid
    # speeds or from a sub-range has D > 0.2, p < 1e-3 at n = 66)
    assert scipy.stats.kstest(constant, scipy.stats.uniform(lo_v, hi_v - lo_v).cdf).pvalue > 0.01
    # the range is covered: no gap (range ends included) over 10 km/h; for 66 uniform draws
    # on 60 km/h P(largest gap > 10) ~ 67 (5/6)^66 = 4e-4
    assert np.diff(np.sort(np.r_[lo_v, constant, hi_v])).max() < 10.0
    # no clustering at the grid: the +-1 km/h windows of the grid speeds inside the range
    # hold 6 km/h of the 60, expected 6.6 of 66 drives (binomial sd 2.4); at most 16 (+4 sd)
    grid = np.array(CONFIG["speeds_kmh"], dtype=float)
    near = np.abs(constant[:, None] - grid[None, :]).min(axis=1) < 1.0
    assert near.sum() <= 16, near.sum()
    assert sum(d["defect"]["kind"] == "pothole" for d in drives) >= 20


def test_speed_profiles_positive_and_reaching_their_ranges():
    x = np.arange(0, 520, 0.25)
    drives = generalisation.draw_drives(SPEC, 512.0)
    for d in drives:
        v = generalisation.speed_profile(x, d["speed"], d["speed_profile"])
        assert np.all(v > 0)
        if d["speed_profile"] == "stop_and_go":
            assert v.min() == pytest.approx(SPEC.min_speed_kmh, abs=0.5)
        if d["speed_profile"] == "sinusoid":
            assert 29.0 < v.min() < 45.0 or 55.0 < v.max() < 71.0


def test_draws_are_seeded_and_disjoint_from_training():
    a = generalisation.draw_drives(SPEC, 512.0)
    assert a == generalisation.draw_drives(SPEC, 512.0)
    b = generalisation.draw_drives(SPEC.replace(seed=SPEC.seed + 1), 512.0)
    assert a[0]["gd_n0_m3"] != b[0]["gd_n0_m3"]
    seeds = {CONFIG["classes"][c]["train_seed"] for c in CONFIG["classes"]}
    seeds |= {v["seed"] for k, v in CONFIG["scenarios"].items() if k != "generalisation"}
    assert SPEC.seed not in seeds


def test_drives_logged_in_time_come_back_on_the_road_grid():
    spec, road_cfg = _small(drives=4, iso_classes=["C"],
                            speed_profiles={"constant": 1, "stop_and_go": 1})
    roads = generalisation.roads(spec, road_cfg)
    drives = generalisation.drives(roads, spec, vehicle.load_parameters(CONFIG["vehicle"]),
                                   specs.SimulationSpec.from_config(CONFIG["simulation"]))
    assert drives.sizes["distance_m"] == roads.sizes["distance_m"]
    np.testing.assert_array_equal(drives["road_front_m"].values, roads["elevation_m"].values)
    assert np.all(np.isfinite(drives["accel_sprung_mps2"].values))
    kinds = drives["speed_profile"].values.tolist()
    assert kinds == ["constant", "stop_and_go", "constant", "stop_and_go"]
    v = drives["speed_kmh"].values
    drawn = json.loads(roads.attrs["drives_json"])
    assert v[0] == pytest.approx(drawn[0]["speed"]["v_kmh"], rel=1e-3)
    # the stop-and-go drive's mean speed (distance/time) is below its cruise speed
    assert v[1] < drawn[1]["speed"]["cruise_kmh"]
    assert drives["varying_speed"].values.tolist() == [0, 1, 0, 1]


def _scored(est, x, potholes, patches=()):
    found = defects.detect_depressions(x, est, float(x[1] - x[0]))
    return defects.score_detections([d["position_m"] for d in found], potholes, patches)


def test_detector_finds_a_pothole_anywhere_and_counts_false_ones():
    x, z = road.synthesize_profile(300.0, 0.25, road.gd_n0("A"), 3)
    for start in (37.0, 211.5):
        zp = z + road.pothole(x, start_m=start, width_m=1.0, amplitude_m=-0.03)
        s = _scored(zp, x, [(start + 0.5, 1.0)])
        assert s["missed"] == 0 and abs(s["location_error_m"][0]) <= 0.5
        assert s["false_detections"] == 0
        # scored against a pothole that is not there: one miss and one false detection
        s = _scored(zp, x, [(100.0, 1.0)])
        assert s["missed"] == 1 and s["false_detections"] == 1


def test_score_detections_matching_rules():
    s = defects.score_detections([10.2, 50.0, 80.0], potholes=[(10.0, 1.0), (30.0, 1.0)],
                                 patches=[(45.0, 55.0)])
    assert s["location_error_m"][0] == pytest.approx(0.2)
    assert np.isnan(s["location_error_m"][1])
    assert s["missed"] == 1 and s["false_detections"] == 1      # 50 m is inside the patch


def test_assessment_uses_the_whole_record_not_a_window_around_the_truth():
    """A reconstruction with its pothole 30 m from the true one is a miss plus a false
    detection (the old search window of +-10 m around the true centre would have hidden it)."""
    x, z = road.synthesize_profile(200.0, 0.25, road.gd_n0("A"), 5)
    est = z + road.pothole(x, start_m=130.0, width_m=1.0, amplitude_m=-0.03)
    m = experiment.defect_metrics(est, x, 0.25, [(100.5, 1.0)], [])
    assert m["potholes_missed"] == 1 and m["false_detections"] == 1 and np.isnan(m["pothole_error_m"])
