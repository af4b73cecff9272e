"""vehicle: unknown in the survey (issue 13): the range model trained on calibration drives
alone (roadpipe.applications.survey_model.fit_calibration_model), its refusals, and its models directory."""
import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from roadpipe.physics import assess
from roadpipe import io
from roadpipe.reconstruction import reconstructors, store
from roadpipe.applications import reconstruct
from roadpipe.applications import survey
from roadpipe.applications import survey_example
from roadpipe.applications import survey_model

ROOT = Path(__file__).resolve().parents[1]


def _merge(base: dict, over: dict) -> dict:
    """Snakemake's --configfile merge: dictionaries key by key, everything else replaced."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


#: the shipped vehicle: unknown example, as the workflow sees it
CFG = _merge(yaml.safe_load((ROOT / "config" / "survey.yaml").read_text()),
             yaml.safe_load((ROOT / "config" / "survey_unknown.yaml").read_text()))


def test_shipped_example_passes_and_short_sets_are_refused():
    """The shipped example passes the start-up check (5 runs over 30-95 km/h covering the
    survey files' 30-87 km/h); one run, two calibration files, the payload basis, or runs too
    slow for the survey are refused with one line saying what is needed. A named vehicle takes
    the runs (each calibrated on its own, the factors combined)."""
    from snakemake.utils import validate

    validate(copy.deepcopy(CFG), str(ROOT / "workflow" / "schemas" / "survey.schema.yaml"))
    survey_model.check_calibration_set(CFG)
    lo, hi = survey.example_speed_span(CFG)
    assert 29.9 < lo and hi < 95.0                              # measured 30.0-86.5
    for change, says in (
            ({"calibration": {"runs": None}}, "needs at least 3 (the example's calibration.runs gives 1)"),
            ({"calibration_files": [{"logger": "a", "profile": "b"}] * 2},
             "needs at least 3 (calibration_files has 2)"),
            ({"range_linear": {"payload_basis": True}}, "payload_basis"),
            ({"calibration": {"runs": [{"speed_kmh": [40.0]}, {"speed_kmh": [60.0]},
                                       {"speed_kmh": [95.0]}]}}, "outside the calibration.runs' 40-95")):
        with pytest.raises(ValueError) as exc:
            survey_model.check_calibration_set(_merge(CFG, change))
        msg = str(exc.value)
        assert says in msg and "\n" not in msg and msg.startswith("survey config: "), msg
    with pytest.raises(ValueError, match="at least 3 calibration drives; got 2"):
        survey_model.fit_calibration_model(CFG, [{"logger": "a", "profile": "b"}] * 2, "unused")
    named = _merge(CFG, {"vehicle": "passenger_car", "range_linear": {"payload_basis": True}})
    survey_model.check_calibration_set(named)                       # runs and payload basis: fine
    loads = _merge(named, {"calibration": {"runs": [{"speed_kmh": [40.0]},
                                                    {"speed_kmh": [60.0], "payload_fraction": 0.3}]}})
    with pytest.raises(ValueError, match=r"payload_fraction differ \(0, 0.3\); drive them at one load"):
        survey_model.check_calibration_set(loads)
    assert len(survey_example.example_calibration_set(named, "r")) == len(CFG["calibration"]["runs"])


#: misregistration of one calibration run's profile [m] (the leave-one-out alignment finds it)
SHIFT = 1.0


def _tiny_cfg():
    cfg = copy.deepcopy(CFG)
    # three runs that each span 40-80 km/h (every held-out model covers the held-out run's
    # speeds), and a fourth at a steady 40 km/h for the single-drive baseline
    cfg["calibration"].update(length_m=300.0, runs=[
        {"speed_kmh": [40.0, 80.0]}, {"speed_kmh": [80.0, 40.0]}, {"speed_kmh": [60.0, 40.0, 80.0]},
        {"speed_kmh": [40.0]}])
    # 900 m of calibration: a smaller basis, and taps 0.5 m apart near the axles (222
    # weights instead of 856: each of the 7 ridge fits well under a second)
    cfg["range_linear"]["speed_basis"]["degree"] = 2
    cfg["range_linear"]["taps_m"] = [[-10.0, -4.0, 2.0], [-4.0, 10.0, 0.5], [10.0, 20.0, 2.0]]
    return cfg


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """Three 300 m calibration runs of the example's true car over one class B stretch
    (40->80, 80->40 and 60->40->80 km/h), the third with its profile's stationing SHIFT metres
    ahead of its record's (the record at x is the car at x + SHIFT of that profile); a fourth
    run at 40 km/h (the baseline's); a held-out drive over ANOTHER road (calibration seed + 1)
    at 50->75 km/h; all as logger files. The model trained on the first three runs alone."""
    tmp = tmp_path_factory.mktemp("unknown")
    cfg = _tiny_cfg()
    car = survey_example.true_vehicle(cfg)
    runs = []
    for k in range(4):
        survey_example.calibration_files(cfg, car, tmp / f"run_{k}.csv", tmp / "profile.csv", run=k)
        runs.append({"logger": str(tmp / f"run_{k}.csv"), "profile": str(tmp / "profile.csv")})
    prof = io.read_csv_columns(tmp / "profile.csv", ["distance_m", "elevation_m"])
    io.write_csv_columns(tmp / "profile_shifted.csv", {"distance_m": prof["distance_m"] + SHIFT,
                                                       "elevation_m": prof["elevation_m"]})
    runs[2]["profile"] = str(tmp / "profile_shifted.csv")
    other = _merge(cfg, {"calibration": {"seed": cfg["calibration"]["seed"] + 1,
                                         "runs": [{"speed_kmh": [50.0, 75.0]}]}})
    survey_example.calibration_files(other, car, tmp / "held_out.csv", tmp / "held_out_profile.csv")
    summary = survey_model.fit_calibration_model(cfg, runs[:3], tmp / "models",
                                           tmp / "calibration.json", tmp)
    return tmp, cfg, runs, summary


def _band_r(model, cfg, tmp, logger, profile):
    drive, target, _ = survey_model.calibration_training_drive(cfg, logger, profile, 0.0,
                                                         tmp / "norm_check.csv")
    z = np.asarray(model.reconstruct(drive), float)
    ok = np.isfinite(z)
    band = tuple(cfg["assessment"]["observable_band_m"])
    dx = drive.dx_m
    return assess.pearson_r(assess.bandpass(z[ok], dx, band),
                            assess.bandpass(np.asarray(target)[ok], dx, band))


def test_calibration_drives_alone_reconstruct_a_new_road(tiny):
    """Trained on the three runs alone, the model reconstructs the held-out road at band R
    >= 0.9 (measured 0.951), and beats the model of the one 40 km/h run (the single-drive case
    the workflow refuses: measured 0.775) by >= 0.05. The leave-one-out alignment finds the
    third run's misregistration (offset SHIFT against the others') and the manifest lists no
    vehicle."""
    tmp, cfg, runs, s = tiny
    model = reconstructors.RangeLinear.load(tmp / "models" / "range_linear" / "ALL.npz")
    assert model.payload is None and model.metadata["training_drives"]["simulated"] == 0
    assert len(model.metadata["training_drives"]["calibration"]) == 3
    assert model.speed_range_kmh[0] == pytest.approx(40.0, abs=0.5)
    assert model.speed_range_kmh[1] == pytest.approx(80.0, abs=0.5)
    r = _band_r(model, cfg, tmp, tmp / "held_out.csv", tmp / "held_out_profile.csv")
    d0, t0, _ = survey_model.calibration_training_drive(cfg, runs[3]["logger"], runs[3]["profile"],
                                                  0.0, tmp / "norm_one.csv")
    spec = {**cfg["range_linear"], "payload_basis": False}
    one, _ = reconstructors.RangeLinear.fit([d0], [t0], **spec)
    r_one = _band_r(one, cfg, tmp, tmp / "held_out.csv", tmp / "held_out_profile.csv")
    print(f"held-out road: band R {r:.3f} (three runs), {r_one:.3f} (the 40 km/h run alone); "
          f"leave-one-out median band R {s['held_out']['median_band_r']:.3f}")
    assert r >= 0.9 and r >= r_one + 0.05, (r, r_one)
    off = [d["offset_m"] for d in s["drives"]]
    # relative offsets only: the third run's against the mean of the other two (unaligned:
    # off by SHIFT; a lag from a held-out model of 600 m is good to a few tenths of a metre)
    assert abs(off[2] - (off[0] + off[1]) / 2 - SHIFT) < 0.3, off
    assert 0.5 < s["held_out"]["median_band_r"] <= 1.0 and s["held_out"]["segments"] >= 6
    assert json.loads((tmp / "calibration.json").read_text())["vehicle"] == "unknown"
    manifest = json.loads((tmp / "models" / "MANIFEST.json").read_text())
    assert manifest["vehicle"] == survey.NO_VEHICLE_ENTRY and "range_linear" in manifest["families"]


def test_models_directory_serves_reconstruct_and_kalman_asks_for_a_vehicle(tiny):
    """roadpipe reconstruct --models <dir> (the range model) works on a logger file as the
    survey reads it; --method kalman refuses with one line naming --vehicle, and runs with it."""
    from roadpipe.reconstruction import logger

    tmp, cfg, _, _ = tiny
    lg = cfg["logger"]
    rec = logger.read_logger(tmp / "held_out.csv", lg["mapping"], accel_units=lg["accel_units"],
                             speed_units=lg["speed_units"], gravity=lg["gravity"])
    norm = rec.to_csv(tmp / "held_out_norm.csv")
    s = reconstruct.run(norm, tmp / "out", models_dir=str(tmp / "models"), method="range",
                        segment_m=100.0, allow_extrapolation=True, figures=False)
    assert s["model"]["family"] == "range_linear" and 0.1 < s["iri_m_per_km"] < 20
    with pytest.raises(io.InputError) as exc:
        store.kalman_vehicle(models_dir=tmp / "models")
    assert "trained without a vehicle model" in str(exc.value) and "--vehicle" in str(exc.value)
    params, _, info, _ = store.kalman_vehicle("passenger_car", models_dir=tmp / "models")
    assert info["source"] == "--vehicle"
