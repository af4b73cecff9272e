"""A vehicle file an owner can fill in: what is required, what is assumed, what is implausible,
where the accelerometers are (``roadpipe.physics.vehicle``) and ``roadpipe vehicle --check``."""
import copy
import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from roadpipe.estimators import kalman, selfcal
from roadpipe.io import InputError
from roadpipe.physics import vehicle as V

BUS = {
    "name": "city_bus",
    "body": {"sprung_mass_kg": 11000.0, "pitch_inertia_kgm2": 90000.0},
    "front_axle": {"unsprung_mass_kg": 700.0, "suspension_stiffness_npm": 3.0e5,
                   "suspension_damping_nspm": 2.0e4, "tyre_stiffness_npm": 1.8e6},
    "rear_axle": {"unsprung_mass_kg": 1100.0, "suspension_stiffness_npm": 5.0e5,
                  "suspension_damping_nspm": 3.0e4, "tyre_stiffness_npm": 3.6e6},
    "geometry": {"front_axle_m": 3.6, "rear_axle_m": 2.4},
}


def test_a_file_with_only_the_pitch_plane_model_loads_and_says_what_it_assumed(tmp_path):
    path = tmp_path / "bus.yaml"
    path.write_text(yaml.safe_dump(BUS))
    params = V.load_parameters(path)
    _, assumed = V.with_defaults(BUS)
    keys = {line.split(":")[0] for line in assumed}
    assert {"driver", "seat_cushion_table", "quarter_car", "geometry.seat_m",
            "geometry.engine_m", "gravity_mps2"} <= keys
    assert params["driver"] == V.PAPER_DRIVER
    assert params["geometry"]["engine_m"] == BUS["geometry"]["front_axle_m"]
    # the quarter car is one front corner: the body's static share on the front axle, halved
    assert params["quarter_car"]["sprung_mass_kg"] == pytest.approx(11000 * 2.4 / 6.0 / 2)
    V.assemble_lpp(params)
    V.assemble_quarter_car(params)
    assert BUS == json.loads(json.dumps(BUS)) and "driver" not in BUS     # not changed


def test_the_packaged_truck_without_its_optional_blocks_is_the_same_model():
    full = V.load_parameters("haul_truck")
    short = copy.deepcopy(full)
    for key in ("driver", "seat_cushion_table", "quarter_car", "name", "gravity_mps2"):
        del short[key]               # the truck's are the paper's: the defaults
    short["geometry"]["seat_m"] = full["geometry"]["seat_m"]
    a, b = V.assemble_lpp(full), V.assemble_lpp(V.validate_parameters(short))
    for m in ("M", "K", "C", "K_road"):
        np.testing.assert_array_equal(getattr(a, m), getattr(b, m))


@pytest.mark.parametrize("path", [("body", "pitch_inertia_kgm2"), ("geometry", "rear_axle_m"),
                                  ("front_axle", "suspension_damping_nspm")])
def test_a_required_key_left_out_is_named(path):
    p = copy.deepcopy(BUS)
    del p[path[0]][path[1]]
    with pytest.raises(InputError, match=rf"missing key '{'.'.join(path)}'"):
        V.validate_parameters(p)


@pytest.mark.parametrize("change,named", [
    (lambda p: p["front_axle"].update(suspension_stiffness_npm=300.0), "front_static_deflection_m"),
    (lambda p: p["rear_axle"].update(unsprung_mass_kg=1.1e5), "rear_axle_hop_hz"),
    (lambda p: p["body"].update(pitch_inertia_kgm2=90.0), "dynamic_index"),
    (lambda p: p["body"].update(sprung_mass_kg=11.0), "body_bounce_hz"),
])
def test_an_implausible_vehicle_is_refused_naming_the_derived_quantity(change, named):
    p = copy.deepcopy(BUS)
    change(p)
    with pytest.raises(InputError, match=rf"{named} = .* outside the plausible .*unit mistake"):
        V.validate_parameters(p)


def test_a_heavy_driver_beyond_the_seat_table_is_taken_with_a_note():
    p = copy.deepcopy(BUS)
    p["driver"] = dict(V.PAPER_DRIVER, standing_mass_kg=110.0)
    full, assumed = V.with_defaults(p)
    assert any("seat pre-load 809 N lies beyond" in a for a in assumed)
    k0, _ = V.seat_cushion(V.validate_parameters(p))
    assert k0 == V.PAPER_SEAT_CUSHION_TABLE["stiffness_npm"][-1]


def test_the_packaged_vehicles_are_plausible():
    for name in V.packaged_vehicles():
        for key, value in V.plausibility(V.load_parameters(name)).items():
            lo, hi = V.PLAUSIBLE[key][:2]
            assert lo <= value <= hi, (name, key, value)


# ----------------------------------------------------------------------------- sensors
def test_a_body_sensor_ahead_of_the_cog_logs_bounce_minus_pitch():
    road = np.cumsum(np.random.default_rng(3).normal(0, 2e-3, 1024))
    x = np.arange(road.size) * 0.25
    at_cog = V.simulate(x, road, 40.0, V.assemble_lpp(V.validate_parameters(BUS)))
    p = dict(copy.deepcopy(BUS), sensors={"accel_sprung_mps2": 1.5})
    ahead = V.simulate(x, road, 40.0, V.assemble_lpp(V.validate_parameters(p)))
    want = at_cog["accel_sprung_mps2"] - 1.5 * at_cog["accel_pitch_radps2"]
    np.testing.assert_allclose(ahead["accel_sprung_mps2"], want, rtol=1e-9,
                               atol=1e-12 * np.abs(want).max())
    np.testing.assert_array_equal(ahead["accel_front_axle_mps2"], at_cog["accel_front_axle_mps2"])
    assert "1.5 m ahead" in ahead["attrs"]["long_names"]["accel_sprung_mps2"]


def test_the_calibration_and_the_kalman_route_see_the_sensor_where_it_is():
    p = dict(copy.deepcopy(BUS), sensors={"accel_sprung_mps2": -0.8})
    veh, veh0 = V.assemble_lpp(V.validate_parameters(p)), V.assemble_lpp(V.validate_parameters(BUS))
    n = np.linspace(0.02, 1.5, 40)
    ch = ["accel_sprung_mps2", "accel_front_axle_mps2"]
    g = selfcal.transfer(veh, ch, n, 12.0)
    both = selfcal.transfer(veh0, ["accel_sprung_mps2", "accel_pitch_radps2"], n, 12.0)
    np.testing.assert_allclose(g[:, 0], both[:, 0] + 0.8 * both[:, 1], rtol=1e-10)
    np.testing.assert_allclose(selfcal.ModalForm.of(veh, ch).transfer(n, 12.0), g, rtol=1e-8)
    W = kalman._channel_rows(veh, ch)
    assert W[0, V.DOFS.index("theta")] == pytest.approx(0.8) and W[1, V.DOFS.index("zuf")] == 1


@pytest.mark.parametrize("sensors,message", [
    ({"accel_front_axle_mps2": 0.3}, "on its own DOF"),
    ({"accel_sprung_mps2": 9.0}, "beyond the body"),
    ({"accel_sprung_mps2": "front"}, "is not a number"),
])
def test_a_sensor_that_cannot_be_is_refused(sensors, message):
    with pytest.raises(InputError, match=message):
        V.validate_parameters(dict(copy.deepcopy(BUS), sensors=sensors))


# ----------------------------------------------------------------------------- the command
def _roadpipe(*args):
    return subprocess.run([sys.executable, "-m", "roadpipe", *args], capture_output=True, text=True)


def test_vehicle_check_prints_what_is_assumed_and_refuses_in_one_line(tmp_path):
    good = tmp_path / "bus.yaml"
    good.write_text(yaml.safe_dump(dict(BUS, sensors={"accel_sprung_mps2": 1.5})))
    proc = _roadpipe("vehicle", "--check", str(good), "--payload-fraction", "0.3", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["ok"] and out["sensors"]["accel_sprung_mps2"] == 1.5
    assert any(a.startswith("driver:") for a in out["assumed"])
    assert set(out["modes"]) == {"0", "0.3"}
    assert out["payload"]["unladen_gross_mass_kg"] == pytest.approx(
        V.gross_vehicle_mass(V.load_parameters(good)))
    bounce = [m["natural_hz"] for m in out["modes"]["0"] if m["label"] == "bounce"]
    assert bounce and 0.8 < bounce[0] < 2.0
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(dict(BUS, front_axle=dict(BUS["front_axle"],
                                                            suspension_stiffness_npm=300.0))))
    proc = _roadpipe("vehicle", "--check", str(bad))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "front_static_deflection_m" in proc.stderr
