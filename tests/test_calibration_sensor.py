"""Known-road calibration that estimates where the body accelerometer is (and, optionally, the
c.o.g.), and finds the record's start on the profile from lat/lon
(selfcal.calibrate_on_known_road's fit_sensor_position / fit_cog / profile_positions)."""
import copy

import numpy as np
import pytest

from roadpipe.estimators import selfcal
from roadpipe.physics import geodesy, road, vehicle

BUS_FACTORS = ["pitch_inertia", "front_suspension_stiffness", "rear_suspension_stiffness",
               "front_suspension_damping", "rear_suspension_damping", "front_tyre_stiffness",
               "rear_tyre_stiffness", "front_unsprung_mass", "rear_unsprung_mass"]
CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")
SENSOR = "accel_sprung_mps2"


@pytest.fixture(scope="module")
def bus_far_sensor():
    """The city bus (data sheet x U(0.9, 1.1)) with its body accelerometer 1.5 m ahead of the
    c.o.g., 600 m of class B at 30 km/h, 2 % noise; the data sheet without its sensors block
    (the sensor taken for being at the c.o.g.)."""
    nominal = vehicle.load_parameters("city_bus")
    true = vehicle.nominal_parameters(nominal, 0.10, seed=9700)
    assert true["sensors"] == {SENSOR: 1.5}
    x, z = road.synthesize_profile(600.0, 0.25, road.gd_n0("B"), 9711)
    sim = vehicle.simulate(x, z, 30.0, vehicle.assemble_lpp(true), antialias="zero_phase")
    rng = np.random.default_rng(9712)
    ch = {c: sim[c] + 0.02 * np.std(sim[c]) * rng.standard_normal(sim[c].size) for c in CHANNELS}
    at_cog = copy.deepcopy(vehicle.read_parameter_file("city_bus"))
    del at_cog["sensors"]
    return x, z, ch, vehicle.validate_parameters(at_cog)


def test_a_sensor_1_5_m_off_is_found_and_the_fit_reaches_the_noise(bus_far_sensor):
    """Measured (bench/bench_sensor_position.py): the estimate within 1 mm of 1.5 m (SE 2 mm),
    relative rms residual 0.019, as with the sensor declared; without the estimate 0.263 with
    pitch inertia on its bound (tests/test_bus_example.py)."""
    x, z, ch, at_cog = bus_far_sensor
    assert not selfcal.sensor_position_declared(at_cog, CHANNELS)
    cal = selfcal.calibrate_on_known_road(x, z, ch, x, 30.0, at_cog, factors=BUS_FACTORS,
                                          align=False, max_offset_m=1.0,
                                          fit_sensor_position=True)
    assert cal.sensor_position_m[SENSOR] == pytest.approx(1.5, abs=0.02), cal.as_dict()
    assert 0 < cal.sensor_position_std_m[SENSOR] < 0.02
    assert cal.relative_rms_residual[SENSOR] < 0.025, cal.relative_rms_residual
    assert not [w for w in cal.warnings if "bound" in w or "poor fit" in w], cal.warnings
    assert cal.refusal() is None
    # the calibrated vehicle carries the estimate, so every downstream model uses it
    fitted = cal.vehicle_parameters(at_cog)
    assert fitted["sensors"][SENSOR] == pytest.approx(cal.sensor_position_m[SENSOR])
    assert cal.factors[selfcal.sensor_parameter(SENSOR)] == cal.sensor_position_m[SENSOR]
    assert cal.as_dict()["sensor_position_m"] == cal.sensor_position_m


def test_sensor_position_needs_a_body_channel_and_is_bounded():
    nominal = vehicle.load_parameters("city_bus")
    with pytest.raises(ValueError, match="none of the channels .* is a body accelerometer"):
        selfcal._fitted_positions(nominal, ["accel_front_axle_mps2"], True, False)
    lo, hi = selfcal.position_bounds(nominal, selfcal.sensor_parameter(SENSOR))
    assert (lo, hi) == (-3.2, 4.7)                       # 1 m beyond each axle
    lo, hi = selfcal.position_bounds(nominal, "cog_shift_m")
    assert (lo, hi) == pytest.approx((-1.18, 1.18))      # 0.2 wheelbase
    assert selfcal.sensor_position_declared(nominal, CHANNELS)
    assert selfcal.sensor_position_declared(nominal, ["accel_front_axle_mps2"])


def test_a_shifted_cog_keeps_the_body_where_it_is():
    nominal = vehicle.load_parameters("city_bus")
    moved = selfcal.shifted_cog_parameters(nominal, 0.3)
    g0, g1 = nominal["geometry"], moved["geometry"]
    assert g1["front_axle_m"] == pytest.approx(g0["front_axle_m"] - 0.3)
    assert g1["rear_axle_m"] == pytest.approx(g0["rear_axle_m"] + 0.3)
    assert g1["engine_m"] == pytest.approx(g0["engine_m"] - 0.3)
    assert moved["sensors"][SENSOR] == pytest.approx(1.2)   # bolted to the body
    both = selfcal.axle_scaled_parameters(nominal, {"cog_shift_m": 0.3,
                                                    selfcal.sensor_parameter(SENSOR): 1.0})
    assert both["sensors"][SENSOR] == 1.0     # a fitted position is from the fitted c.o.g.


def _route(x):
    """A road heading east with a gentle bend (radius ~ 400 m), lat/lon near Pretoria."""
    heading = np.radians(90.0 - 20.0 * np.sin(2 * np.pi * x / 2500.0))
    dx = np.gradient(x)
    east, north = np.cumsum(dx * np.sin(heading)), np.cumsum(dx * np.cos(heading))
    return geodesy.geodetic_from_local(east - east[0], north - north[0], (-25.77, 28.21))


@pytest.fixture(scope="module")
def late_log():
    """The exact truck over 900 m of class C at 40 km/h; the log starts 80 m into the profile
    (its own stationing from 0) with GPS fixes every 2 m, 3 m rms noise per axis."""
    params = vehicle.load_parameters()
    x, z = road.synthesize_profile(900.0, 0.25, road.gd_n0("C"), 31)
    sim = vehicle.simulate(x, z, 40.0, vehicle.assemble_lpp(params), antialias="zero_phase")
    rng = np.random.default_rng(32)
    keep = (sim["distance_m"] >= 80.0) & (sim["distance_m"] <= 700.0)
    ch = {c: (sim[c] + 0.02 * np.std(sim[c]) * rng.standard_normal(x.size))[keep]
          for c in CHANNELS}
    rx = sim["distance_m"][keep] - 80.0
    lat_p, lon_p = _route(x)
    e, n, origin = geodesy.local_metres(lat_p, lon_p)
    fix = np.arange(rx.size) % 8 == 0
    ee = np.interp(rx + 80.0, x, e) + 3.0 * rng.standard_normal(rx.size)
    nn = np.interp(rx + 80.0, x, n) + 3.0 * rng.standard_normal(rx.size)
    lat_r, lon_r = geodesy.geodetic_from_local(ee, nn, origin)
    lat_r, lon_r = np.where(fix, lat_r, np.nan), np.where(fix, lon_r, np.nan)
    return x, z, ch, rx, (lat_p, lon_p), (lat_r, lon_r), params


def test_the_start_from_lat_lon_is_within_a_metre_before_the_fit(late_log):
    """Measured: 311 fixes put the start at 80.0 +- 0.2 m (3 m noise per fix)."""
    x, z, ch, rx, prof_pos, rec_pos, _ = late_log
    g = selfcal.gps_start_on_profile(x, *prof_pos, rx, *rec_pos)
    assert g.found and g.fixes > 250
    assert g.offset_m == pytest.approx(80.0, abs=1.0), g.as_dict()
    assert g.distance_scale == pytest.approx(1.0, abs=0.005)
    assert 2.0 < g.rms_across_m < 4.5                     # the fixes' own noise


def test_the_calibration_starts_from_lat_lon_and_fits_the_offset(late_log):
    x, z, ch, rx, prof_pos, rec_pos, params = late_log
    cal = selfcal.calibrate_on_known_road(x, z, ch, rx, 40.0, params, factors=["payload_fraction"],
                                          profile_positions=prof_pos, record_positions=rec_pos)
    assert cal.offset_m == pytest.approx(80.0, abs=0.5), cal.alignment
    assert cal.alignment["method"].startswith("lat/lon")
    assert cal.alignment["gps"]["found"]
    assert cal.alignment["start"] == "coarse alignment from the lat/lon start"
    assert cal.alignment["coarse"]["searched_m"][1] - cal.alignment["coarse"]["searched_m"][0] \
        <= 2 * selfcal.GPS_SEARCH_M + 1e-9
    assert cal.relative_rms_residual["accel_sprung_mps2"] < 0.03


def test_positions_of_another_road_are_said_and_not_used(late_log):
    """Negative control: the profile's positions 500 m north of the road driven."""
    x, z, ch, rx, (lat_p, lon_p), rec_pos, _ = late_log
    e, n, origin = geodesy.local_metres(lat_p, lon_p)
    elsewhere = geodesy.geodetic_from_local(e, n + 500.0, origin)
    g = selfcal.gps_start_on_profile(x, *elsewhere, rx, *rec_pos)
    assert not g.found
    assert "fixes lie on the profile's polyline" in g.warnings[0]


@pytest.mark.slow
def test_calibrate_command_estimates_the_sensor_and_starts_from_lat_lon(tmp_path, capsys):
    """`roadpipe calibrate` on a bus file without its sensors block (auto: estimated), a
    profile CSV with lat/lon and a time-logged record of the bus carrying 0.2 of its mass in
    passengers, started 80 m into it with 3 m GPS noise: the sensor at 1.5 m, the start from
    lat/lon, both in the JSON and the written vehicle."""
    import json

    import yaml

    from roadpipe import io
    from roadpipe.applications import cli

    raw = copy.deepcopy(vehicle.read_parameter_file("city_bus"))
    true = vehicle.nominal_parameters(vehicle.load_parameters("city_bus"), 0.10, seed=9700)
    del raw["sensors"]
    (tmp_path / "bus.yaml").write_text(yaml.safe_dump(raw))
    x, z = road.synthesize_profile(560.0, 0.25, road.gd_n0("B"), 9721)
    sim = vehicle.simulate(x, z, 30.0, vehicle.assemble_lpp(true, 0.2), antialias="zero_phase")
    rng = np.random.default_rng(9722)
    lat_p, lon_p = _route(x)
    io.write_csv_columns(tmp_path / "profile.csv", {"distance_m": x, "elevation_m": z,
                                                    "lat": lat_p, "lon": lon_p})
    keep = (sim["distance_m"] >= 80.0) & (sim["distance_m"] <= 540.0)
    e, n, origin = geodesy.local_metres(lat_p, lon_p)
    xr = sim["distance_m"][keep]
    lat_r, lon_r = geodesy.geodetic_from_local(np.interp(xr, x, e) + 3 * rng.standard_normal(xr.size),
                                               np.interp(xr, x, n) + 3 * rng.standard_normal(xr.size),
                                               origin)
    fix = np.arange(xr.size) % 8 == 0
    cols = {"time_s": sim["time_s"][keep] - sim["time_s"][keep][0],
            "speed_kmh": np.full(xr.size, 30.0),
            **{c: (sim[c] + 0.02 * np.std(sim[c]) * rng.standard_normal(x.size))[keep]
               for c in CHANNELS},
            "lat": np.where(fix, lat_r, np.nan), "lon": np.where(fix, lon_r, np.nan)}
    io.write_csv_columns(tmp_path / "rec.csv", cols)
    models = tmp_path / "models"
    rc = cli.main(["calibrate", str(tmp_path / "rec.csv"), "--profile", str(tmp_path / "profile.csv"),
                   "--vehicle", str(tmp_path / "bus.yaml"), "--models", str(models), "--json",
                   "--channels", ",".join(CHANNELS)])
    out = capsys.readouterr()
    assert rc == 0, out.err
    got = json.loads(out.out)
    assert got["sensor_position_m"][SENSOR] == pytest.approx(1.5, abs=0.05), got["factors"]
    assert got["alignment"]["method"].startswith("lat/lon")
    assert got["offset_m"] == pytest.approx(80.0, abs=0.5)
    assert got["relative_rms_residual"][SENSOR] < 0.05
    fitted = vehicle.load_parameters(str(models / "vehicle" / "calibrated.yaml"))
    assert fitted["sensors"][SENSOR] == pytest.approx(got["sensor_position_m"][SENSOR], abs=1e-6)


@pytest.mark.slow
def test_survey_calibration_starts_from_the_profiles_lat_lon(tmp_path):
    """The survey's calibration (survey_model.calibrate) on the example's stretch, its profile
    starting 40 m after the log did and carrying each station's lat/lon (the example's route),
    no entry offset_m: the start comes from the logger's GPS fixes, calibration.json says so;
    the car's file declares no sensors, so its accelerometer's position is fitted (auto)."""
    import json
    from pathlib import Path

    import yaml

    from roadpipe import io
    from roadpipe.applications import survey_example, survey_model

    root = Path(__file__).resolve().parents[1]
    cfg = yaml.safe_load((root / "config" / "survey.yaml").read_text())
    cfg["calibration"].update(length_m=400.0)
    logger, full = tmp_path / "logger.csv", tmp_path / "full.csv"
    survey_example.calibration_files(cfg, survey_example.true_vehicle(cfg), logger, full)
    prof = io.read_csv_columns(full, ["distance_m", "elevation_m"])
    keep = prof["distance_m"] >= 40.0
    lat, lon = survey_example._route(cfg["calibration"]["route"], prof["distance_m"][keep])
    io.write_csv_columns(tmp_path / "profile.csv", {
        "distance_m": prof["distance_m"][keep] - 40.0, "elevation_m": prof["elevation_m"][keep],
        "lat": lat, "lon": lon}, fmt="%.10f")
    s = survey_model.calibrate(cfg, vehicle.load_parameters(cfg["vehicle"]), [logger],
                               [tmp_path / "profile.csv"], tmp_path / "vehicle" / "calibrated.yaml",
                               tmp_path / "calibration.json")
    assert s["offset_m"] == pytest.approx(-40.0, abs=0.5)
    a = json.loads((tmp_path / "calibration.json").read_text())["alignment"]
    assert a["method"].startswith("lat/lon") and a["gps"]["found"], a
    assert a["gps"]["offset_m"] == pytest.approx(-40.0, abs=3.0)
    assert abs(s["sensor_position_m"][SENSOR]) < 0.05 and not s["poor_fit"]
    assert vehicle.load_parameters(str(tmp_path / "vehicle" / "calibrated.yaml"))["sensors"]


def _cog_drive(kind: str, shift_m: float):
    """bench/bench_sensor_position.py's drive: sensor 1 m ahead on the data sheet's body (and
    declared so), the c.o.g. ``shift_m`` ahead of the data sheet's."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import bench_sensor_position as bench

    x, z, ch, nominal, speed, factors = bench.drive(kind, 1.0, cog_shift_m=shift_m)
    nominal["sensors"] = {SENSOR: 1.0}
    return x, z, ch, nominal, speed, factors


@pytest.mark.slow
def test_the_trucks_cog_is_identified():
    """Measured: 0.3 m off -> estimate 0.2974 m (SE 0.0021), residual 0.019 (not fitted:
    0.066 with rear suspension and tyre stiffness on their bounds, bench/bench_sensor_position.py)."""
    x, z, ch, nominal, speed, factors = _cog_drive("truck", 0.3)
    cal = selfcal.calibrate_on_known_road(x, z, ch, x, speed, nominal, factors=factors,
                                          align=False, max_offset_m=1.0, fit_cog=True)
    assert cal.cog_shift_m == pytest.approx(0.3, abs=0.02), cal.as_dict()
    assert 0 < cal.cog_shift_std_m < 0.01
    assert cal.relative_rms_residual[SENSOR] < 0.025 and cal.refusal() is None
    fitted = cal.vehicle_parameters(nominal)
    assert fitted["geometry"]["front_axle_m"] == pytest.approx(3.7 - cal.cog_shift_m)
    assert fitted["sensors"][SENSOR] == pytest.approx(1.0 - cal.cog_shift_m)


@pytest.mark.slow
def test_the_buses_cog_is_said_to_be_not_identifiable():
    """Measured: 0.3 m off -> estimate 0.115 m, SE 0.28 m, correlated +0.999 with the pitch
    inertia; the fit reaches the noise with it or without it (absorbed by the other factors)."""
    x, z, ch, nominal, speed, factors = _cog_drive("bus", 0.3)
    cal = selfcal.calibrate_on_known_road(x, z, ch, x, speed, nominal, factors=factors,
                                          align=False, max_offset_m=1.0, fit_cog=True)
    assert any(w.startswith("cog_shift_m is not identifiable") for w in cal.warnings), cal.warnings
    assert cal.cog_shift_std_m > selfcal.POSITION_FLAT_SE_M
    assert cal.relative_rms_residual[SENSOR] < 0.025
