"""Calibration on a known road that finds its own start: the coarse alignment over the whole
profile (selfcal.align_record_to_profile), the offset it hands the fine fit, a known start
honoured, a distance scale found, and the residual check that warns of a poor fit."""
import json

import numpy as np
import pytest

from roadpipe import io
from roadpipe.applications import cli
from roadpipe.estimators import selfcal
from roadpipe.physics import road, sampling, vehicle

EXACT = vehicle.load_parameters()
#: the vehicle the user believes in: every mass/stiffness/damping off by up to 10 %
NOMINAL = vehicle.nominal_parameters(EXACT, 0.10, 7)
CHANNELS = ["accel_sprung_mps2", "accel_front_axle_mps2"]
PAYLOAD, SPEED, NOISE = 0.3, 40.0, 0.02
PROFILE_M, LEAD_M = 1200.0, 300.0
#: few factors where the test is about the warnings, not the factors (a fit in seconds)
FEW = ["payload_fraction", "pitch_inertia", "front_tyre_stiffness"]


@pytest.fixture(scope="module")
def drive():
    """The laden true truck at 40 km/h over a class C road from -300 m to 1500 m, 2 % white
    noise per channel; the measured profile is its 0-1200 m."""
    x, z = road.synthesize_profile(PROFILE_M + 2 * LEAD_M, 0.25, road.gd_n0("C"), 5)
    x = x - LEAD_M
    sim = vehicle.simulate(x, z, SPEED, vehicle.assemble_lpp(EXACT, PAYLOAD), antialias="zero_phase")
    rng = np.random.default_rng(1)
    meas = {c: sim[c] + NOISE * np.std(sim[c]) * rng.standard_normal(x.size) for c in CHANNELS}
    on = (x >= 0.0) & (x <= PROFILE_M)
    return {"x": x, "z": z, "pos": sim["distance_m"], "meas": meas, "px": x[on], "pz": z[on]}


def record(drive, offset_m, length_m=None):
    """The record of a logger started where the truck was at ``offset_m`` of the profile's
    stationing, its own distance 0 there (its sample at x is the truck at x + offset_m), to
    the road's end or for ``length_m``."""
    pos = drive["pos"]
    end = pos[-1] if length_m is None else offset_m + length_m
    k = (pos >= offset_m) & (pos <= end + 1e-9)
    return {c: a[k] for c, a in drive["meas"].items()}, pos[k] - offset_m


OFFSETS = [0.0, 30.0, -30.0, 100.0, -100.0]


@pytest.mark.parametrize("offset", OFFSETS)
def test_coarse_alignment_finds_the_start(drive, offset):
    """Logs started up to 100 m early or late, running 300 m past the profile's end (longer
    than the profile): measured offset errors 0.009-0.011 m, scale within 2e-6 of 1, 74-81 %
    of the 50 m pieces agree, the peak has 16-17x the votes of any other, 0.2-1.2 s."""
    ch, rx = record(drive, offset)
    al = selfcal.align_record_to_profile(drive["px"], drive["pz"], ch, rx, SPEED, NOMINAL)
    assert al.found and al.warnings == [], al.as_dict()
    assert al.offset_m == pytest.approx(offset, abs=0.05)
    assert al.distance_scale == pytest.approx(1.0, abs=1e-5)
    assert al.support > 0.5 and al.peak_ratio > 10 and al.peak > 0.8
    assert al.wander_m < 0.02                             # measured 0.003-0.004 m


def test_record_shorter_than_the_profile(drive):
    """A 400 m record from 500 m of a 1.2 km profile."""
    ch, rx = record(drive, 500.0, length_m=400.0)
    al = selfcal.align_record_to_profile(drive["px"], drive["pz"], ch, rx, SPEED, NOMINAL)
    assert al.found and al.offset_m == pytest.approx(500.0, abs=0.05), al.as_dict()


@pytest.mark.parametrize("scale", [1.005, 0.99])
def test_distance_scale_is_found(drive, scale):
    """The record's stationing scale off by +0.5 % / -1 % (a tyre radius, a GPS speed bias):
    a whole-record correlation loses its peak (9 and 18 m of drift); the pieces' line finds the
    scale (measured within 2.1e-5) and the start (within 0.014 m)."""
    ch, rx = record(drive, -30.0)
    al = selfcal.align_record_to_profile(drive["px"], drive["pz"], ch, rx * scale, SPEED, NOMINAL)
    assert al.found, al.as_dict()
    assert al.offset_m == pytest.approx(-30.0, abs=0.05)
    assert al.distance_scale * scale == pytest.approx(1.0, abs=1e-4)


def test_wrong_profile_is_a_weak_peak(drive):
    """The record against another road's profile: measured support 0.03, ratio 1.06."""
    ch, rx = record(drive, 0.0)
    x, z = road.synthesize_profile(PROFILE_M, 0.25, road.gd_n0("C"), 99)
    al = selfcal.align_record_to_profile(x, z, ch, rx, SPEED, NOMINAL)
    assert al.weak and not al.found
    assert al.warnings[0].startswith("the record's alignment with the profile is weak")


def test_a_known_start_resolves_a_repeated_road():
    """A road whose 400 m stretch repeats: the record matches twice, 400 m apart, and the
    whole-profile search says it is ambiguous; offset_m (the known start) with a narrower
    search picks the right one."""
    x, z = road.synthesize_profile(400.0, 0.25, road.gd_n0("C"), 8)
    zz = np.concatenate([z, z[1:], z[1:]])
    xx = np.arange(zz.size) * 0.25
    sim = vehicle.simulate(xx, zz, SPEED, vehicle.assemble_lpp(EXACT, PAYLOAD), antialias="zero_phase")
    k = (sim["distance_m"] >= 450.0) & (sim["distance_m"] <= 750.0)
    ch = {c: sim[c][k] for c in CHANNELS}
    rx = sim["distance_m"][k] - 450.0
    whole = selfcal.align_record_to_profile(xx, zz, ch, rx, SPEED, NOMINAL)
    assert whole.ambiguous and not whole.found, whole.as_dict()
    near = selfcal.align_record_to_profile(xx, zz, ch, rx, SPEED, NOMINAL, offset_m=440.0,
                                           search_m=100.0)
    assert near.found and near.offset_m == pytest.approx(450.0, abs=0.05), near.as_dict()


def test_no_overlap_within_the_search_is_refused(drive):
    ch, rx = record(drive, 0.0, length_m=400.0)
    with pytest.raises(ValueError, match="do not overlap by 100 m at any offset"):
        selfcal.align_record_to_profile(drive["px"], drive["pz"], ch, rx + 5000.0, SPEED, NOMINAL)


# ----------------------------------------------------------------------------- the fit
@pytest.mark.slow
@pytest.mark.parametrize("offset", [30.0, -30.0, 100.0, -100.0])
def test_calibration_finds_its_start(drive, offset):
    """The whole calibration on records 30 / 100 m early or late (before the coarse search it
    fitted factors onto their bounds, relative residual 0.92-1.07): measured offset within
    0.0001 m, relative rms residual 0.019 / 0.020 (the 2 % noise), no warning."""
    ch, rx = record(drive, offset)
    cal = selfcal.calibrate_on_known_road(drive["px"], drive["pz"], ch, rx, SPEED, NOMINAL)
    assert cal.offset_m == pytest.approx(offset, abs=0.5)
    assert cal.offset_m == pytest.approx(offset, abs=0.005)
    assert cal.warnings == [] and not cal.poor_fit, cal.warnings
    for c in CHANNELS:
        assert cal.relative_rms_residual[c] < 1.15 * NOISE
    a = cal.alignment
    assert a["start"] == "coarse alignment" and a["offset_m"] == cal.offset_m
    assert abs(a["coarse"]["offset_m"] - offset) < 0.05 and a["refinement_window_m"] == 5.0
    json.dumps(cal.as_dict())                             # the summary is JSON


@pytest.mark.slow
def test_calibration_applies_the_distance_scale(drive):
    """Stationing 0.5 % long and 30 m early: the scale is applied to positions and speeds;
    measured offset error 0.0025 m, scale within 6e-6, relative residual 0.020 / 0.022."""
    ch, rx = record(drive, -30.0, length_m=900.0)
    cal = selfcal.calibrate_on_known_road(drive["px"], drive["pz"], ch, 1.005 * rx, SPEED, NOMINAL)
    assert cal.distance_scale * 1.005 == pytest.approx(1.0, abs=1e-4)
    assert cal.offset_m == pytest.approx(-30.0, abs=0.01)
    assert cal.position(1.005 * rx[-1]) == pytest.approx(rx[-1] - 30.0, abs=0.02)
    assert cal.warnings == [] and any("distance scale" in n for n in cal.notes)
    for c in CHANNELS:
        assert cal.relative_rms_residual[c] < 1.15 * NOISE


@pytest.mark.slow
def test_a_given_offset_is_honoured(drive):
    """Without fitting the offset the record sits at offset_m as given; with align=False the
    fine fit starts from offset_m (a start 2 m out is refined to the true -30 m). The exact
    truck as nominal and three factors (the offset is the subject): measured relative residual
    0.020 / 0.021, the refined offset within 0.00014 m."""
    ch, rx = record(drive, -30.0, length_m=700.0)
    fixed = selfcal.calibrate_on_known_road(drive["px"], drive["pz"], ch, rx, SPEED, EXACT,
                                            factors=FEW, fit_offset=False, offset_m=-30.0)
    assert fixed.offset_m == -30.0 and fixed.alignment["start"] == "given offset_m, not searched"
    assert max(fixed.relative_rms_residual.values()) < 1.15 * NOISE
    refined = selfcal.calibrate_on_known_road(drive["px"], drive["pz"], ch, rx, SPEED, EXACT,
                                              factors=FEW, align=False, offset_m=-28.0)
    assert refined.offset_m == pytest.approx(-30.0, abs=0.01)
    assert refined.alignment["start_offset_m"] == -28.0 and refined.alignment["coarse"] is None


def _noisy_speed(rx, noise_mps=0.05, gps_hz=1.0, seed=3):
    """A time-logged record's speed: GPS fixes at gps_hz with white noise, linear between
    them; its stationing the integral of that speed."""
    v = SPEED / 3.6
    t = (rx - rx[0]) / v
    tf = np.arange(0.0, t[-1] + 1e-9, 1.0 / gps_hz)
    vf = v + noise_mps * np.random.default_rng(seed).standard_normal(tf.size)
    vs = np.interp(t, tf, vf) * 3.6
    return sampling.distance_from_speed(t, vs, start_m=float(rx[0])), vs


@pytest.mark.slow
def test_noisy_speed_warns_of_a_poor_fit(drive):
    """GPS speed with 0.05 m/s white noise at 1 Hz, integrated into the stationing (it wanders
    by up to 0.37 m): measured relative residual 0.106 (body) / 0.244 (front axle) against
    0.021 / 0.020 with the true stationing; the warning comes first and names the wander."""
    ch, rx = record(drive, 0.0, length_m=800.0)
    d, vs = _noisy_speed(rx)
    cal = selfcal.calibrate_on_known_road(drive["px"], drive["pz"], ch, d, vs, NOMINAL)
    assert cal.poor_fit and max(cal.relative_rms_residual.values()) > selfcal.POOR_FIT_RELATIVE_RMS
    w = cal.warnings[0]
    assert w.startswith("poor fit") and "wander" in w and "noisy" in w, cal.warnings


@pytest.mark.slow
def test_wrong_profile_is_said_before_the_bound(drive):
    """The record on another road's profile: the poor fit and the weak alignment are said
    first, the factor on its bound after them (measured: relative residual 1.23, the payload
    on its bound 1)."""
    ch, rx = record(drive, 0.0, length_m=800.0)
    x, z = road.synthesize_profile(800.0, 0.25, road.gd_n0("C"), 99)
    cal = selfcal.calibrate_on_known_road(x, z, ch, rx, SPEED, NOMINAL, factors=FEW, max_nfev=10)
    assert cal.warnings[0].startswith("poor fit") and "no clear peak" in cal.warnings[0]
    assert cal.warnings[1].startswith("the record's alignment with the profile is weak")
    assert cal.alignment["start"].startswith("given offset_m")
    why = cal.refusal()
    assert why.startswith("poor fit") and "; so " in why and "sits on its bound" in why


# ----------------------------------------------------------------------------- the command
@pytest.fixture(scope="module")
def early_files(drive, tmp_path_factory):
    """The measured profile (0-1200 m) and a 700 m record of a log started 30 m before its
    zero, the record's own distance_m from 0, as CSV files."""
    d = tmp_path_factory.mktemp("early")
    io.write_csv_columns(d / "profile.csv", {"distance_m": drive["px"], "elevation_m": drive["pz"]})
    ch, rx = record(drive, -30.0, length_m=700.0)
    io.write_csv_columns(d / "rec.csv", {"distance_m": rx, "speed_kmh": np.full(rx.size, SPEED),
                                         **ch})
    return d


@pytest.mark.slow
def test_calibrate_command_finds_and_reports_the_start(early_files, tmp_path, capsys):
    """`roadpipe calibrate` on a log 30 m early: the offset found (measured -30.0000 m), the
    JSON says how (the coarse peak, its quality, the refined value), the vehicle file's
    provenance too; with --no-offset --record-offset-m the offset is the one given."""
    models = tmp_path / "models"
    argv = ["calibrate", str(early_files / "rec.csv"), "--profile",
            str(early_files / "profile.csv"), "--models", str(models), "--json"]
    assert cli.main(argv) == 0, capsys.readouterr().err
    out = json.loads(capsys.readouterr().out)
    assert out["offset_m"] == pytest.approx(-30.0, abs=0.5)
    a = out["alignment"]
    assert a["start"] == "coarse alignment" and a["coarse"]["offset_m"] == pytest.approx(-30.0, abs=0.05)
    assert a["coarse"]["support"] > 0.5 and not a["coarse"]["weak"] and a["offset_m"] == out["offset_m"]
    assert "# alignment:" in (models / "vehicle" / "calibrated.yaml").read_text()
    assert cli.main([*argv[:-1], "--no-offset", "--record-offset-m", "-30"]) == 0
    text = capsys.readouterr().out
    assert "offset: -30.000 m" in text and "given offset_m, not searched" in text


def test_calibrate_help_says_how_the_start_is_found(capsys):
    with pytest.raises(SystemExit):
        cli.main(["calibrate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for words in ("--record-offset-m", "--search-m", "--no-scale", "refinement window",
                  "cross-correlation over the whole profile", "poor fit"):
        assert words in text, words


# ----------------------------------------------------------------------------- the survey
def test_calibration_files_entry_takes_offset_m(tmp_path):
    """The survey config's calibration_files entry carries offset_m: the schema accepts it,
    user_calibration_set passes it on."""
    import copy
    import yaml
    from pathlib import Path
    from roadpipe.applications import specs, survey_model

    root = Path(__file__).resolve().parents[1]
    cfg = yaml.safe_load((root / "config" / "survey.yaml").read_text())
    for name in ("log.csv", "prof.csv"):
        (tmp_path / name).write_text("x\n")
    cfg["calibration_files"] = [{"logger": str(tmp_path / "log.csv"),
                                 "profile": str(tmp_path / "prof.csv"), "offset_m": -40.0}]
    cfg["calibration"]["search_m"] = 20.0
    checked = copy.deepcopy(cfg)
    specs.validate_config(checked, root / "workflow" / "schemas" / "survey.schema.yaml", "survey config")
    assert checked["calibration"]["fit_scale"] is True
    got = survey_model.user_calibration_set(cfg)
    assert got[0]["offset_m"] == -40.0 and set(got[0]) == {"logger", "profile", "offset_m"}


@pytest.mark.slow
def test_survey_calibration_honours_an_entry_offset(tmp_path):
    """The survey's calibration (survey_model.calibrate) on the example's stretch whose
    profile starts 40 m after the log did: with the entry's offset_m -40 and a search of
    +-10 m about it the start is found (measured -40.000 m) and calibration.json says how."""
    import yaml
    from pathlib import Path
    from roadpipe.applications import survey_example, survey_model

    root = Path(__file__).resolve().parents[1]
    cfg = yaml.safe_load((root / "config" / "survey.yaml").read_text())
    cfg["calibration"].update(length_m=400.0, search_m=10.0)
    logger, full = tmp_path / "logger.csv", tmp_path / "full.csv"
    survey_example.calibration_files(cfg, survey_example.true_vehicle(cfg), logger, full)
    prof = io.read_csv_columns(full, ["distance_m", "elevation_m"])
    keep = prof["distance_m"] >= 40.0
    io.write_csv_columns(tmp_path / "profile.csv", {"distance_m": prof["distance_m"][keep] - 40.0,
                                                    "elevation_m": prof["elevation_m"][keep]})
    from roadpipe.physics import vehicle as _vehicle
    s = survey_model.calibrate(cfg, _vehicle.load_parameters(cfg["vehicle"]), [logger],
                               [tmp_path / "profile.csv"], tmp_path / "vehicle" / "calibrated.yaml",
                               tmp_path / "calibration.json", offsets_m=[-40.0])
    assert s["offset_m"] == pytest.approx(-40.0, abs=0.5)
    a = json.loads((tmp_path / "calibration.json").read_text())["alignment"]
    assert a["given_offset_m"] == -40.0 and a["start"] == "coarse alignment"
    assert a["coarse"]["searched_m"][0] >= -50.0 - 1e-9 and a["coarse"]["searched_m"][1] <= -30.0 + 1e-9
    assert not s["poor_fit"]


def test_calibration_drive_carries_the_distance_scale(tmp_path):
    """The calibration drive as a training drive with the calibration's distance scale: the
    record's distances and speeds are scaled about its first position before the grid, its
    target is the profile there + offset_m."""
    import yaml
    from pathlib import Path
    from roadpipe.applications import survey_example, survey_model

    root = Path(__file__).resolve().parents[1]
    cfg = yaml.safe_load((root / "config" / "survey.yaml").read_text())
    cfg["calibration"]["length_m"] = 300.0
    logger, profile = tmp_path / "run.csv", tmp_path / "profile.csv"
    survey_example.calibration_files(cfg, survey_example.true_vehicle(cfg), logger, profile)
    plain, _, _ = survey_model.calibration_training_drive(cfg, logger, profile, 0.0, tmp_path / "a.csv")
    drive, target, info = survey_model.calibration_training_drive(
        cfg, logger, profile, -1.5, tmp_path / "b.csv", distance_scale=0.99,
        scale_origin_m=float(plain.distance_m[0]))
    prof = survey_model.read_measured_profile(profile)
    assert np.allclose(target, np.interp(drive.distance_m - 1.5, prof["distance_m"],
                                         prof["elevation_m"]))
    assert info["distance_scale"] == 0.99
    x1, *_ = survey_model.calibration_grid(cfg, logger, tmp_path / "c.csv")
    x2, *_ = survey_model.calibration_grid(cfg, logger, tmp_path / "d.csv", 0.99, float(x1[0]))
    assert x2[-1] - x2[0] == pytest.approx(0.99 * (x1[-1] - x1[0]), abs=0.25)
    assert np.median(drive.speed_kmh) == pytest.approx(0.99 * np.median(plain.speed_kmh), rel=1e-3)


def test_a_negative_search_is_refused(drive):
    ch, rx = record(drive, 0.0, length_m=300.0)
    with pytest.raises(ValueError, match="search_m must be >= 0"):
        selfcal.calibrate_on_known_road(drive["px"], drive["pz"], ch, rx, SPEED, NOMINAL,
                                        search_m=-1.0)
