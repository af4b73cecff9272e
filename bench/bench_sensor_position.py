"""Known-road calibration with the body accelerometer's mounting position (and the c.o.g.)
estimated: prints the figures quoted in config/README.md ("Where the accelerometer is") and
selfcal.calibrate_on_known_road's docstring.

    .venv/bin/python bench/bench_sensor_position.py sensor bus      # offsets 0..2 m, city bus
    .venv/bin/python bench/bench_sensor_position.py sensor truck    # the paper's truck
    .venv/bin/python bench/bench_sensor_position.py cog bus         # c.o.g. 0.1 / 0.3 m off

A drive: the true vehicle (the data sheet x U(0.9, 1.1) per mass, stiffness and damping) with
its body accelerometer ``x`` m ahead of the c.o.g. over 600 m of class B (bus, 30 km/h) or
class C (truck, 40 km/h, payload 0.3), 2 % white noise per channel (body and front axle); the
data sheet declares the sensor at the c.o.g. (0).
"""
from __future__ import annotations

import copy
import sys
import time

import numpy as np

from roadpipe.estimators import selfcal
from roadpipe.physics import road, vehicle

BUS_FACTORS = ["pitch_inertia", "front_suspension_stiffness", "rear_suspension_stiffness",
               "front_suspension_damping", "rear_suspension_damping", "front_tyre_stiffness",
               "rear_tyre_stiffness", "front_unsprung_mass", "rear_unsprung_mass"]
CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")


def drive(kind: str, sensor_m: float, cog_shift_m: float = 0.0, seed: int = 0):
    """(x, z, channels, nominal, speed, factors) of one calibration drive."""
    if kind == "bus":
        nominal = vehicle.load_parameters("city_bus")
        true = vehicle.nominal_parameters(nominal, 0.10, seed=9700 + seed)
        x, z = road.synthesize_profile(600.0, 0.25, road.gd_n0("B"), 9711 + seed)
        speed, payload, factors = 30.0, 0.0, BUS_FACTORS
    else:
        nominal = vehicle.nominal_parameters(vehicle.load_parameters(), 0.10, 7 + seed)
        true = vehicle.load_parameters()
        x, z = road.synthesize_profile(600.0, 0.25, road.gd_n0("C"), 5 + seed)
        speed, payload, factors = 40.0, 0.3, list(selfcal.KNOWN_ROAD_FACTORS)
    true = copy.deepcopy(true)
    true["sensors"] = {"accel_sprung_mps2": float(sensor_m)}
    true = selfcal.shifted_cog_parameters(true, cog_shift_m)
    # the sensor is bolted at sensor_m from the DATA SHEET's c.o.g.: after the shift it is
    # sensor_m - cog_shift_m from the true one (shifted_cog_parameters moved it)
    sim = vehicle.simulate(x, z, speed, vehicle.assemble_lpp(true, payload), antialias="zero_phase")
    rng = np.random.default_rng(9712 + seed)
    ch = {c: sim[c] + 0.02 * np.std(sim[c]) * rng.standard_normal(sim[c].size) for c in CHANNELS}
    nominal = copy.deepcopy(nominal)
    nominal["sensors"] = {"accel_sprung_mps2": 0.0}
    return x, z, ch, nominal, speed, factors


def sensor_table(kind: str):
    print(f"{kind}: true offset [m] | declared residual | estimated: offset, error [m], SE [m], "
          "residual, warnings | s")
    for off in (0.0, 0.5, 1.0, 1.5, 2.0):
        x, z, ch, nominal, speed, factors = drive(kind, off)
        kw = dict(factors=factors, align=False, max_offset_m=1.0)
        fixed = selfcal.calibrate_on_known_road(x, z, ch, x, speed, nominal, **kw)
        t0 = time.perf_counter()
        est = selfcal.calibrate_on_known_road(x, z, ch, x, speed, nominal, fit_sensor_position=True,
                                              **kw)
        p = est.sensor_position_m["accel_sprung_mps2"]
        print(f"  {off:4.1f} | {fixed.relative_rms_residual['accel_sprung_mps2']:.4f} "
              f"({len(fixed.warnings)} warnings) | {p:+.4f}, {p - off:+.4f}, "
              f"{est.sensor_position_std_m['accel_sprung_mps2']:.4f}, "
              f"{est.relative_rms_residual['accel_sprung_mps2']:.4f} / "
              f"{est.relative_rms_residual['accel_front_axle_mps2']:.4f}, {est.warnings} | "
              f"{time.perf_counter() - t0:.1f}")


def cog_table(kind: str):
    print(f"{kind}: c.o.g. shift [m] | estimate, error, SE [m] | residual | corr with pitch "
          "inertia, with the sensor position | warnings")
    for shift in (0.0, 0.1, 0.3):
        x, z, ch, nominal, speed, factors = drive(kind, 1.0, cog_shift_m=shift)
        nominal["sensors"] = {"accel_sprung_mps2": 1.0}      # where it is on the data sheet
        if shift:
            off = selfcal.calibrate_on_known_road(x, z, ch, x, speed, nominal, factors=factors,
                                                  align=False, max_offset_m=1.0)
            print(f"  {shift:4.1f} not fitted | residual "
                  f"{off.relative_rms_residual['accel_sprung_mps2']:.4f} | {off.warnings}")
        for sensor in (False, True):
            est = selfcal.calibrate_on_known_road(x, z, ch, x, speed, nominal, factors=factors,
                                                  align=False, max_offset_m=1.0, fit_cog=True,
                                                  fit_sensor_position=sensor)
            names = est.parameters
            C = np.array(est.correlation)
            i = names.index("cog_shift_m")
            c_pi = C[i, names.index("pitch_inertia")]
            c_s = C[i, names.index("accel_sprung_mps2_position_m")] if sensor else float("nan")
            print(f"  {shift:4.1f} sensor {'fitted' if sensor else 'known '} | "
                  f"{est.cog_shift_m:+.4f}, {est.cog_shift_m - shift:+.4f}, "
                  f"{est.cog_shift_std_m:.4f} | "
                  f"{est.relative_rms_residual['accel_sprung_mps2']:.4f} | {c_pi:+.3f}, {c_s:+.3f}"
                  f" | {len(est.warnings)} warnings: {est.warnings[:2]}")


if __name__ == "__main__":
    what, kind = (sys.argv[1:3] + ["sensor", "bus"][len(sys.argv[1:3]):])
    {"sensor": sensor_table, "cog": cog_table}[what](kind)
