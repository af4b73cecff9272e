"""The city bus, the second worked example of your own vehicle (config/survey_bus.yaml,
roadpipe/data/city_bus.yaml): its config resolves as an overlay of the survey's, its vehicle
file holds only the pitch-plane model with the body accelerometer 1.5 m ahead of the c.o.g.,
and its known-road calibration fits the record only with the sensor where it is."""
import copy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from roadpipe.estimators import selfcal
from roadpipe.physics import road, vehicle

ROOT = Path(__file__).resolve().parents[1]


def test_the_bus_file_is_short_and_declares_its_sensor():
    raw = vehicle.read_parameter_file("city_bus")
    assert not {"driver", "seat_cushion_table", "quarter_car"} & set(raw)
    params = vehicle.load_parameters("city_bus")
    assert params["sensors"] == {"accel_sprung_mps2": 1.5}
    m = vehicle.modes(vehicle.assemble_lpp(params))
    hz = dict(zip(m["label"], m["natural_hz"]))
    assert 1.0 < hz["bounce"] < 1.3 and 1.0 < hz["pitch"] < 1.3       # air suspension
    assert 8.0 < hz["front axle hop"] < 9.0 and 8.5 < hz["rear axle hop"] < 9.5


def test_the_bus_config_is_an_overlay_that_plans_its_own_range(tmp_path):
    """A dry run from another directory: the bus's operating range reaches the training rule."""
    proc = subprocess.run(
        [sys.executable, "-m", "snakemake", "-s", str(ROOT / "workflow" / "Snakefile.survey"), "-n",
         "all", "--configfile", str(ROOT / "config" / "survey_bus.yaml"),
         "--config", f"results_dir={tmp_path / 'res'}"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "survey_training" in proc.stdout and "survey_calibrate" in proc.stdout


@pytest.fixture(scope="module")
def bus_run():
    """The bus (data sheet x U(0.9, 1.1), sensor 1.5 m ahead) at 30 km/h over 600 m of class
    B road, the record 2 % noisy."""
    nominal = vehicle.load_parameters("city_bus")
    true = vehicle.nominal_parameters(nominal, 0.10, seed=9700)
    x, z = road.synthesize_profile(600.0, 0.25, road.gd_n0("B"), 9711)
    sim = vehicle.simulate(x, z, 30.0, vehicle.assemble_lpp(true))
    rng = np.random.default_rng(9712)
    ch = {c: sim[c] + 0.02 * np.std(sim[c]) * rng.standard_normal(sim[c].size)
          for c in ("accel_sprung_mps2", "accel_front_axle_mps2")}
    return x, z, ch, nominal


def test_the_calibration_fits_the_bus_only_with_its_sensor_where_it_is(bus_run):
    x, z, ch, nominal = bus_run
    factors = ["pitch_inertia", "front_suspension_stiffness", "rear_suspension_stiffness",
               "front_suspension_damping", "rear_suspension_damping", "front_tyre_stiffness",
               "rear_tyre_stiffness", "front_unsprung_mass", "rear_unsprung_mass"]
    kw = dict(factors=factors, align=False, max_offset_m=1.0)
    where = selfcal.calibrate_on_known_road(x, z, ch, x, 30.0, nominal, **kw)
    at_cog = copy.deepcopy(nominal)
    del at_cog["sensors"]                     # the sensor taken for being at the c.o.g.
    wrong = selfcal.calibrate_on_known_road(x, z, ch, x, 30.0, at_cog, **kw)
    good = where.relative_rms_residual["accel_sprung_mps2"]
    bad = wrong.relative_rms_residual["accel_sprung_mps2"]
    assert good < 0.05, where.relative_rms_residual
    assert bad > 2 * good, (good, bad)
