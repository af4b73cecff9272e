"""Calibration from a known road (issue 12): selfcal.calibrate_on_known_road, saving the
calibrated vehicle with the models, and `roadpipe calibrate`."""
import json

import numpy as np
import pytest

from roadpipe.applications import cli
from roadpipe import io
from roadpipe.physics import road, vehicle
from roadpipe.estimators import selfcal
from roadpipe.reconstruction import store

EXACT = vehicle.load_parameters()
#: the vehicle the user believes in: every mass/stiffness/damping off by up to 10 %
NOMINAL = vehicle.nominal_parameters(EXACT, 0.10, 7)
CHANNELS = ["accel_sprung_mps2", "accel_front_axle_mps2"]
PAYLOAD, SPEED, NOISE, SHIFT = 0.3, 40.0, 0.02, 0.6
#: the overall scale of masses, stiffnesses and dampings is not identifiable; the front
#: unsprung mass is held nominal, so the fit finds the true truck times this
LAMBDA = NOMINAL["front_axle"]["unsprung_mass_kg"] / EXACT["front_axle"]["unsprung_mass_kg"]


@pytest.fixture(scope="module")
def run():
    """A 1.2 km class C calibration run of the laden true truck at 40 km/h, 2 % white noise
    per channel, the record's stationing 0.6 m behind the profile's."""
    x, z = road.synthesize_profile(1200.0, 0.25, road.gd_n0("C"), 5)
    sim = vehicle.simulate(x, z, SPEED, vehicle.assemble_lpp(EXACT, PAYLOAD), antialias="zero_phase")
    rng = np.random.default_rng(1)
    meas = {c: sim[c] + NOISE * np.std(sim[c]) * rng.standard_normal(x.size) for c in CHANNELS}
    cal = selfcal.calibrate_on_known_road(x, z, meas, sim["distance_m"] - SHIFT, SPEED, NOMINAL)
    return x, z, sim, meas, cal


@pytest.mark.slow
def test_fitted_truck_matches_the_record_to_the_noise(run):
    """Measured: relative rms residual 0.0198 (sprung) / 0.0199 (front axle) for 2 % noise;
    the nominal truck (payload 0, no offset) leaves 0.83 / 2.95 m/s^2. 171 simulations, 4.4 s."""
    *_, cal = run
    for c in CHANNELS:
        assert 0.9 * NOISE < cal.relative_rms_residual[c] < 1.15 * NOISE, cal.as_dict()
        assert cal.nominal_rms_residual[c] > 10 * cal.rms_residual[c]
    assert cal.warnings == [], cal.warnings
    assert cal.condition_number < 100                     # measured 42
    C = np.array(cal.correlation)
    np.fill_diagonal(C, 0.0)
    assert np.nanmax(np.abs(C)) < selfcal.MAX_CORRELATION   # measured 0.88
    assert cal.se_inflation < 1.2                         # white residuals: measured 1.0


@pytest.mark.slow
def test_payload_and_factors_are_recovered(run):
    """Payload: measured 0.330 for 0.3; the error is the anchor's (the nominal front unsprung
    mass is 5 % low, so every mass comes out 5.5 % high): the calibrated sprung mass is
    lambda x the true laden one (measured ratio 1.0003; tolerance 0.3 %), each axle factor the
    true ratio x lambda (measured within 0.29 %, rear damping; tolerance 0.5 %), the 0.6 m
    offset within 1 mm (measured 0.59999 m)."""
    *_, cal = run
    assert abs(cal.payload_fraction - PAYLOAD) <= 0.05
    fitted = cal.vehicle_parameters(NOMINAL)
    true_ms = EXACT["body"]["sprung_mass_kg"] + PAYLOAD * vehicle.gross_vehicle_mass(EXACT)
    assert fitted["body"]["sprung_mass_kg"] / (LAMBDA * true_ms) == pytest.approx(1.0, abs=0.003)
    for axle in ("front", "rear"):
        for key, name in (("suspension_stiffness_npm", "suspension_stiffness"),
                          ("suspension_damping_nspm", "suspension_damping"),
                          ("tyre_stiffness_npm", "tyre_stiffness")):
            truth = LAMBDA * EXACT[f"{axle}_axle"][key] / NOMINAL[f"{axle}_axle"][key]
            assert cal.factors[f"{axle}_{name}"] == pytest.approx(truth, rel=0.005), (axle, name)
    assert cal.offset_m == pytest.approx(SHIFT, abs=0.001)
    for n, se in cal.std_error.items():                   # measured <= 0.0016
        assert 0 < se < 0.01, n


@pytest.mark.slow
def test_calibrated_file_round_trips_and_is_registered(run, tmp_path):
    x, z, sim, meas, cal = run
    models = tmp_path / "models"
    models.mkdir()
    io.write_json(models / "MANIFEST.json", {"manifest_format": 1, "families": {"x": {"a": 1}}})
    params = cal.vehicle_parameters(NOMINAL)
    path = store.save_calibrated_vehicle(params, models / "vehicle" / "calibrated.yaml",
                                           {"record": "run.csv", "factors": cal.factors})
    text = path.read_text()
    assert text.startswith("# Calibrated vehicle: written by roadpipe")
    assert "# record: \"run.csv\"" in text
    loaded = vehicle.load_parameters(path)
    assert loaded == params
    entry = store.register_vehicle(models, path)
    manifest = json.loads((models / "MANIFEST.json").read_text())
    assert manifest["families"] == {"x": {"a": 1}} and manifest["manifest_format"] == 1
    assert manifest["vehicle"] == entry
    assert entry["file"] == "vehicle/calibrated.yaml"
    import hashlib
    assert entry["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    # the file's truck at payload 0 drives like the true laden one (x lambda: same response)
    i = (x > cal.stretch_m[0] + 300) & (x < cal.stretch_m[1])   # past the start transient
    again = vehicle.simulate(x, z, SPEED, vehicle.assemble_lpp(loaded, 0.0), antialias="zero_phase")
    for c in CHANNELS:
        rel = np.std(again[c][i] - sim[c][i]) / np.std(sim[c][i])
        assert rel < 0.005, (c, rel)                      # measured 0.0011 / 0.0007


@pytest.mark.slow
def test_reconstruct_reads_the_registered_vehicle(run, tmp_path):
    """The kalman route's reader (roadpipe.reconstruction.store.kalman_vehicle) takes the file the
    manifest lists, with payload 0 (the payload is in the file's body)."""
    from roadpipe.reconstruction import store as reconstruct
    *_, cal = run
    path = store.save_calibrated_vehicle(cal.vehicle_parameters(NOMINAL),
                                           tmp_path / "vehicle" / "calibrated.yaml", {})
    store.register_vehicle(tmp_path, path)
    params, payload, info, warnings = reconstruct.kalman_vehicle(None, tmp_path)
    assert params == vehicle.load_parameters(path) and payload == 0.0 and warnings == []


def test_calibrated_parameters_fold_the_payload_into_the_body():
    f = {"payload_fraction": 0.3, "front_tyre_stiffness": 1.1, "rear_unsprung_mass": 0.9,
         "pitch_inertia": 0.95, "suspension_damping": 1.2}
    a = vehicle.assemble_lpp(selfcal.calibrated_parameters(NOMINAL, f), 0.0)
    b = vehicle.assemble_lpp(selfcal.axle_scaled_parameters(NOMINAL, f), 0.3)
    for m in ("M", "K", "C", "K_road", "C_road"):
        np.testing.assert_allclose(getattr(a, m), getattr(b, m), rtol=1e-12)
    s = selfcal.axle_scaled_parameters(NOMINAL, {"suspension_stiffness": 1.1,
                                                 "rear_suspension_stiffness": 0.5})
    assert s["rear_axle"]["suspension_stiffness_npm"] == pytest.approx(
        0.55 * NOMINAL["rear_axle"]["suspension_stiffness_npm"])
    assert s["front_axle"]["suspension_stiffness_npm"] == pytest.approx(
        1.1 * NOMINAL["front_axle"]["suspension_stiffness_npm"])


# ----------------------------------------------------------------------------- bad input
def _short_inputs():
    x = np.arange(0.0, 400.0, 0.25)
    z = 0.01 * np.sin(2 * np.pi * x / 7.0)
    ch = {"accel_sprung_mps2": np.sin(x), "accel_front_axle_mps2": np.cos(x)}
    return x, z, ch


@pytest.mark.parametrize("case, match", [
    ("disjoint", "do not overlap"),
    ("short", "overlap by only 79.75 m"),
    ("nan_profile", "profile elevation_m has 1 NaN"),
    ("nan_record", "record accel_sprung_mps2 has 1 NaN"),
    ("zero_speed", "speed_kmh must be finite and > 0"),
    ("negative_speed", "speed_kmh must be finite and > 0"),
    ("channel", "not accelerations of the vehicle"),
])
def test_bad_inputs_are_refused(case, match):
    x, z, ch = _short_inputs()
    rx, speed = x.copy(), 40.0
    if case == "disjoint":
        rx = x + 1000.0
    elif case == "short":
        rx = x + 320.0
    elif case == "nan_profile":
        z = z.copy()
        z[10] = np.nan
    elif case == "nan_record":
        ch["accel_sprung_mps2"] = ch["accel_sprung_mps2"].copy()
        ch["accel_sprung_mps2"][5] = np.nan
    elif case == "zero_speed":
        speed = np.full(x.size, 40.0)
        speed[100] = 0.0
    elif case == "negative_speed":
        speed = -40.0
    elif case == "channel":
        ch = {"accel_wing_mps2": ch["accel_sprung_mps2"]}
    with pytest.raises(ValueError, match=match):
        selfcal.calibrate_on_known_road(x, z, ch, rx, speed, NOMINAL)


# ----------------------------------------------------------------------------- command
@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """700 m of class C, the exact laden truck, noise-free, as CSV files."""
    d = tmp_path_factory.mktemp("calibrate")
    x, z = road.synthesize_profile(700.0, 0.25, road.gd_n0("C"), 5)
    sim = vehicle.simulate(x, z, SPEED, vehicle.assemble_lpp(EXACT, PAYLOAD), antialias="zero_phase")
    io.write_csv_columns(d / "profile.csv", {"distance_m": x, "elevation_m": z})
    t = (sim["distance_m"] - x[0]) / (SPEED / 3.6)
    io.write_csv_columns(d / "rec.csv", {"time_s": t, "speed_kmh": np.full(x.size, SPEED),
                                         **{c: sim[c] for c in CHANNELS}})
    io.write_csv_columns(d / "far.csv", {"distance_m": x + 5000.0, **{c: sim[c] for c in CHANNELS}})
    stop = np.full(x.size, SPEED)
    stop[1000:1010] = 0.0                                  # the truck stops for a moment
    io.write_csv_columns(d / "stop.csv", {"time_s": t, "speed_kmh": stop,
                                          **{c: sim[c] for c in CHANNELS}})
    return d


def test_calibrate_command_writes_and_registers(files, tmp_path, capsys):
    """Time-logged record (time_s, speed_kmh) of the exact truck, nominal = packaged truck:
    payload 0.3 and factors 1 recovered (measured: payload 0.29999, residual < 0.01 %)."""
    models = tmp_path / "models"
    models.mkdir()
    io.write_json(models / "MANIFEST.json", {"manifest_format": 1, "families": {"k": 1}})
    rc = cli.main(["calibrate", str(files / "rec.csv"), "--profile", str(files / "profile.csv"),
                   "--models", str(models)])
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "payload_fraction" in out.out and "+-" in out.out
    path = models / "vehicle" / "calibrated.yaml"
    params = vehicle.load_parameters(path)
    manifest = json.loads((models / "MANIFEST.json").read_text())
    assert manifest["families"] == {"k": 1}
    assert manifest["vehicle"]["file"] == "vehicle/calibrated.yaml"
    assert manifest["vehicle"]["factors"]["payload_fraction"] == pytest.approx(PAYLOAD, abs=1e-3)
    true_ms = EXACT["body"]["sprung_mass_kg"] + PAYLOAD * vehicle.gross_vehicle_mass(EXACT)
    assert params["body"]["sprung_mass_kg"] == pytest.approx(true_ms, rel=1e-3)
    assert "# profile_sha256:" in path.read_text()


@pytest.mark.parametrize("args, match", [
    (["far.csv", "--speed-kmh", "40"], "do not overlap"),
    (["stop.csv"], "must not stop"),
    (["rec.csv", "--channels", "accel_wing_mps2"], "missing column accel_wing_mps2"),
    (["missing.csv"], "no such file"),
    (["rec.csv", "--vehicle", "no_such_truck"], "no packaged parameter file"),
])
def test_calibrate_command_bad_input_writes_nothing(files, tmp_path, capsys, args, match):
    models = tmp_path / "models"
    argv = ["calibrate", str(files / args[0]), "--profile", str(files / "profile.csv"),
            "--models", str(models), *args[1:]]
    rc = cli.main(argv)
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and match in err, err
    assert not models.exists()


# ----------------------------------------------------------------- several runs combined
class _Run:
    def __init__(self, factors, std_error):
        self.factors, self.std_error = factors, std_error


def test_runs_combine_by_inverse_variance():
    """Weighted mean with weights 1/se^2; the standard error 1/sqrt(sum w), inflated by the
    Birge ratio when the runs scatter more than their errors say; a factor the runs disagree
    on beyond RUNS_DISAGREE_P is warned."""
    a = _Run({"k": 1.00, "c": 2.0}, {"k": 0.01, "c": 0.1})
    b = _Run({"k": 1.02, "c": 2.1}, {"k": 0.02, "c": 0.1})
    got = selfcal.combine_known_road_calibrations([a, b])
    w = np.array([1 / 0.01**2, 1 / 0.02**2])
    mean = float(np.sum(w * [1.00, 1.02]) / w.sum())
    assert got["factors"]["k"] == pytest.approx(mean, rel=1e-12)
    chi2 = float(np.sum(w * (np.array([1.00, 1.02]) - mean) ** 2))        # 0.8: no inflation
    assert got["chi2"]["k"] == pytest.approx(chi2) and chi2 < 1
    assert got["std_error"]["k"] == pytest.approx(1 / np.sqrt(w.sum()), rel=1e-12)
    assert got["factors"]["c"] == pytest.approx(2.05)
    assert got["std_error"]["c"] == pytest.approx(0.1 / np.sqrt(2), rel=1e-12)   # chi2 0.5
    assert got["warnings"] == [] and got["runs"] == 2 and got["dof"] == {"k": 1, "c": 1}
    # the same runs 10x more precise: chi2 x 100 -> Birge-inflated and warned
    tight = [_Run(r.factors, {k: v / 10 for k, v in r.std_error.items()}) for r in (a, b)]
    got = selfcal.combine_known_road_calibrations(tight)
    assert got["chi2"]["k"] == pytest.approx(100 * chi2)
    assert got["std_error"]["k"] == pytest.approx(
        np.sqrt(1 / (100 * w.sum())) * np.sqrt(100 * chi2), rel=1e-9)
    assert len(got["warnings"]) == 2 and got["warnings"][0].startswith("k: the 2 runs with a")
    # one run alone: its own numbers; no standard error anywhere: the plain mean
    one = selfcal.combine_known_road_calibrations([a])
    assert one["factors"] == a.factors and one["std_error"] == a.std_error
    nan = selfcal.combine_known_road_calibrations(
        [_Run({"k": 1.0}, {"k": float("nan")}), _Run({"k": 1.2}, {"k": float("nan")})])
    assert nan["factors"]["k"] == pytest.approx(1.1) and nan["std_error"]["k"] == pytest.approx(0.1)
    with pytest.raises(ValueError, match="must fit the same factors"):
        selfcal.combine_known_road_calibrations([a, _Run({"k": 1.0}, {"k": 0.1})])
    with pytest.raises(ValueError, match="no calibration run"):
        selfcal.combine_known_road_calibrations([])
