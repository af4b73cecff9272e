"""The generalisation test set: drives unlike the training grid (config ``scenarios.generalisation``).

The paper's scenarios test every method on the grid it was trained on: the four training speeds,
the class-mean roughness, deterministic spectral amplitudes, no payload. A user's drives are not
like that. Each drive here draws, from its own seeded stream,

- a road: ISO 8608 class from ``iso_classes`` (cycled), Gd(n0) log-uniform between the class's
  lower and upper bound (not at its mean), random (complex-Gaussian) spectral amplitudes;
- a speed profile in distance (:data:`SPEED_PROFILES`, cycled by ``speed_profiles`` weights):
  ``constant`` (uniform over ``speed_range_kmh``), ``sinusoid`` (between ``sinusoid_kmh``,
  default 30-70 km/h, wavelength 300-600 m), ``ramps`` (accelerate/brake between random speeds
  every 80-200 m), or ``stop_and_go`` (cruise uniform over ``cruise_kmh``, default 30-60 km/h,
  with one or two slow-downs to ``min_speed_kmh``); the defaults are a car's, a bus's example
  sets its own;
- a payload fraction and a sensor-noise level, uniform over their ranges;
- a defect: a pothole (random position, width, depth), a short damaged patch, or none.

The truck (:func:`roadpipe.physics.vehicle.simulate_drive`) is driven in time and logged in time at
``log_rate_hz``, as a GPS + IMU logger records; white sensor noise is added to every channel at
the log rate. Each log is then put on the road's distance grid by the same function
``roadpipe reconstruct`` uses (:func:`roadpipe.physics.sampling.to_distance_grid`, positions from the
logged speed), so the methods see a drive exactly as the command would. The record's
``speed_kmh`` is the drive's mean speed (distance / time), which is what a constant-speed
method is given; the speed at every station is kept in ``speed_at_distance_kmh``.

Seeds: drive ``i`` draws from ``SeedSequence([seed, STREAM, i])`` with one stream per purpose
(:data:`STREAMS`); training roads use two-word sequences ``[train_seed, bound]``, the paper's
scenarios ``[seed, case]``, so no stream is shared.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import xarray as xr

from roadpipe.applications.specs import (GeneralisationSpec, RoadSpec, SimulationSpec, SpeedProfilesSpec,
                                         as_spec)
from roadpipe.io import annotate, provenance_attrs
from roadpipe.physics import road as _road
from roadpipe.physics import sampling
from roadpipe.physics import vehicle

SPEED_PROFILES = ("constant", "sinusoid", "ramps", "stop_and_go")
STREAMS = {"draw": 1, "road": 2, "noise": 3}
#: Extra road length [m] simulated past the end so the logger covers the whole test road.
RUN_OUT_M = 8.0


def _rng(seed: int, purpose: str, i: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), STREAMS[purpose], int(i)]))


def _spec(spec) -> tuple[GeneralisationSpec, dict]:
    """``spec`` as a :class:`GeneralisationSpec` and the dict its provenance records.

    A mapping is still accepted for the callers that pass one (the survey's drive specs,
    :func:`roadpipe.applications.survey.drive_spec`, which carry keys of their own, e.g.
    ``include_calibration_drives``): the spec is built from the keys it knows and the
    provenance records the mapping as given, as before specs.
    """
    if isinstance(spec, GeneralisationSpec):
        return spec, spec.to_dict()
    if isinstance(spec, Mapping):
        known = GeneralisationSpec.keys()
        return GeneralisationSpec.from_config({k: v for k, v in spec.items() if k in known}), dict(spec)
    raise TypeError(f"expected a GeneralisationSpec (or its config block), got {type(spec).__name__}")


def _profile_kinds(weights: SpeedProfilesSpec, n: int, k: int = 1) -> list[str]:
    """Speed-profile kind of each of ``n`` drives whose class cycles with period ``k``: the
    weighted pattern cycled along each class (drive ``i = k q + c`` takes ``pattern[q]``).
    A set with fewer drives per class than the pattern holds (the range validation drives: 5
    per class, pattern 6) would miss its last kinds, so there each class's cycle starts one
    later than the previous class's (``pattern[(q + c) % len]``): every kind is in the set in
    its share, stratified like the test mix (the full sets are as before)."""
    pattern = [s for s in SPEED_PROFILES for _ in range(weights.weight(s))]
    if not pattern:
        raise ValueError("scenarios.generalisation.speed_profiles: every weight is 0")
    shift = 1 if -(-n // k) < len(pattern) else 0
    return [pattern[(i // k + shift * (i % k)) % len(pattern)] for i in range(n)]


#: A ``sinusoid`` profile's lowest and highest speed, a ``stop_and_go`` profile's cruise range
#: [km/h], when the spec does not say (``sinusoid_kmh``, ``cruise_kmh``): a car's.
DEFAULT_SINUSOID_KMH = (30.0, 70.0)
DEFAULT_CRUISE_KMH = (30.0, 60.0)


def draw_drives(spec: GeneralisationSpec, length_m: float) -> list[dict]:
    """The drawn conditions of every drive (plain dicts; stored with the roads).

    Class ``iso_classes[i % k]``; speed kind :func:`_profile_kinds` (every class meets every
    kind, and every set holds every kind). See the module docstring for the distributions.
    """
    spec, _ = _spec(spec)
    classes = list(spec.iso_classes)
    n = spec.drives
    kinds = _profile_kinds(spec.speed_profiles, n, len(classes))
    lo_v, hi_v = spec.speed_range_kmh
    drives = []
    for i in range(n):
        rng = _rng(spec.seed, "draw", i)
        cls = classes[i % len(classes)]
        kind = kinds[i]
        g_lo, g_hi = _road.gd_n0(cls, "lower"), _road.gd_n0(cls, "upper")
        d = {
            "iso_class": cls,
            "gd_n0_m3": float(math.exp(rng.uniform(math.log(g_lo), math.log(g_hi)))),
            "speed_profile": kind,
            "payload_fraction": float(rng.uniform(*spec.payload_range)),
            "noise_to_signal": float(rng.uniform(*spec.noise_range)),
        }
        if kind == "constant":
            d["speed"] = {"v_kmh": float(rng.uniform(lo_v, hi_v))}
        elif kind == "sinusoid":
            s_lo, s_hi = spec.sinusoid_kmh or DEFAULT_SINUSOID_KMH
            d["speed"] = {"mean_kmh": 0.5 * (s_lo + s_hi), "amplitude_kmh": 0.5 * (s_hi - s_lo),
                          "wavelength_m": float(rng.uniform(300.0, 600.0)),
                          "phase_rad": float(rng.uniform(0, 2 * math.pi))}
        elif kind == "ramps":
            knots = [0.0]
            while knots[-1] < length_m + RUN_OUT_M:
                knots.append(knots[-1] + float(rng.uniform(80.0, 200.0)))
            d["speed"] = {"knots_m": knots,
                          "v_kmh": [float(v) for v in rng.uniform(lo_v + 5, hi_v - 5, len(knots))]}
        else:
            stops = int(rng.integers(1, 3))
            d["speed"] = {"cruise_kmh": float(rng.uniform(*(spec.cruise_kmh or DEFAULT_CRUISE_KMH))),
                          "slow_m": sorted(float(s) for s in rng.uniform(0.15, 0.85, stops) * length_m),
                          "slow_length_m": 80.0, "min_kmh": spec.min_speed_kmh}
        u = rng.uniform()
        p_pot, p_patch = spec.defects.pothole, spec.defects.patch
        margin = 40.0
        if u < p_pot:
            d["defect"] = {"kind": "pothole", "start_m": float(rng.uniform(margin, length_m - margin)),
                           "width_m": float(rng.uniform(*spec.pothole_width_m)),
                           "amplitude_m": -float(rng.uniform(*spec.pothole_depth_m))}
        elif u < p_pot + p_patch:
            d["defect"] = {"kind": "patch", "start_m": float(rng.uniform(margin, length_m - margin - 20.0)),
                           "length_m": float(rng.uniform(5.0, 20.0)),
                           "wavelength_m": float(rng.uniform(1.0, 3.0)),
                           "amplitude_m": float(rng.uniform(0.003, 0.008))}
        else:
            d["defect"] = {"kind": "none"}
        drives.append(d)
    return drives


def speed_profile(distance_m, speed: dict, kind: str) -> np.ndarray:
    """Speed [km/h] at each station of ``distance_m`` for one drawn profile (> 0 everywhere)."""
    x = np.asarray(distance_m, dtype=float)
    if kind == "constant":
        v = np.full(x.size, speed["v_kmh"])
    elif kind == "sinusoid":
        v = speed["mean_kmh"] + speed["amplitude_kmh"] * np.sin(
            2 * math.pi * x / speed["wavelength_m"] + speed["phase_rad"])
    elif kind == "ramps":
        v = np.interp(x, speed["knots_m"], speed["v_kmh"])
    elif kind == "stop_and_go":
        v = np.full(x.size, speed["cruise_kmh"])
        half = 0.5 * speed["slow_length_m"]
        for c in speed["slow_m"]:
            near = np.abs(x - c) < half
            dip = 0.5 * (1 + np.cos(math.pi * (x[near] - c) / half))   # 1 at c, 0 at +-half
            v[near] = np.minimum(v[near], speed["cruise_kmh"] - (speed["cruise_kmh"] - speed["min_kmh"]) * dip)
    else:
        raise ValueError(f"unknown speed profile {kind!r}; expected one of {SPEED_PROFILES}")
    return v


def _road_of(d: dict, spec: GeneralisationSpec, road: RoadSpec, i: int, length_m: float):
    """The road of drawn drive ``d`` (index ``i``), ``length_m`` long (config mappings are
    still accepted for ``spec`` and ``road``, as the survey passes them)."""
    spec, _ = _spec(spec)
    road = as_spec(road, RoadSpec)
    psd = road.psd
    x, z = _road.synthesize_profile(
        length_m, road.dx_m, d["gd_n0_m3"], _rng(spec.seed, "road", i),
        band_cpm=psd.band_cpm, n0_cpm=psd.n0_cpm, waviness=psd.waviness,
        waviness_high=psd.waviness_high, amplitudes=spec.amplitudes)
    defect = d["defect"]
    if defect["kind"] == "pothole":
        z = z + _road.pothole(x, start_m=defect["start_m"], width_m=defect["width_m"],
                              amplitude_m=defect["amplitude_m"])
    elif defect["kind"] == "patch":
        z = z + _road.damage(x, [{k: defect[k] for k in ("start_m", "length_m", "wavelength_m", "amplitude_m")}])
    return x, z


def _defect_list(defect: dict) -> list[dict]:
    """One road's defects in the form of :func:`roadpipe.applications.experiment.true_defects`."""
    if defect["kind"] == "pothole":
        return [{"kind": "pothole", "centre_m": defect["start_m"] + defect["width_m"] / 2,
                 "width_m": defect["width_m"]}]
    if defect["kind"] == "patch":
        return [{"kind": "patch", "start_m": defect["start_m"],
                 "end_m": defect["start_m"] + defect["length_m"]}]
    return []


def roads(spec: GeneralisationSpec, road: RoadSpec) -> xr.Dataset:
    """The generalisation roads, dimension ``road_case`` (one road per drive).

    Each road is synthesised ``RUN_OUT_M`` longer than ``road.length_m`` (the drive needs the
    run-out) and stored at ``road.length_m``; the full-length elevations are in
    ``elevation_runout_m``. The drawn conditions of every drive are in the attribute
    ``drives_json`` and in per-case coordinates. ``spec``: config ``scenarios.generalisation``
    (or the range drives drawn like it); ``road``: config ``road``.
    """
    import json

    spec, spec_record = _spec(spec)
    road = as_spec(road, RoadSpec)
    length = road.length_m
    drives = draw_drives(spec, length)
    n_keep = int(round(length / road.dx_m)) + 1
    full, x_full = [], None
    for i, d in enumerate(drives):
        x_full, z = _road_of(d, spec, road, i, length + RUN_OUT_M)
        full.append(z)
    full = np.array(full)
    x = x_full[:n_keep]
    defect = [d["defect"] for d in drives]

    def dval(key, kinds=("pothole", "patch")):
        return [float(f[key]) if f["kind"] in kinds and key in f else np.nan for f in defect]

    ds = xr.Dataset(
        {"elevation_m": (("road_case", "distance_m"), full[:, :n_keep]),
         "elevation_runout_m": (("road_case", "distance_runout_m"), full)},
        coords={
            "distance_m": x,
            "distance_runout_m": x_full,
            "road_case": np.arange(len(drives)),
            "iso_class": ("road_case", [d["iso_class"] for d in drives]),
            "gd_n0_m3": ("road_case", [d["gd_n0_m3"] for d in drives]),
            "repetition": ("road_case", np.arange(len(drives))),
            "defect": ("road_case", [f["kind"] for f in defect]),
            "defect_start_m": ("road_case", dval("start_m")),
            "defect_width_m": ("road_case", [float(f.get("width_m", f.get("length_m", np.nan))) for f in defect]),
            "defect_amplitude_m": ("road_case", dval("amplitude_m")),
        },
        attrs=provenance_attrs("test_roads", {"spec": spec_record, "road": road.to_dict()}, scenario="generalisation",
                               bound="drawn", drives_json=json.dumps(drives),
                               defects_json=json.dumps([_defect_list(f) for f in defect])),
    )
    meta = {
        "distance_runout_m": ("m", "position along the road, with the run-out"),
        "elevation_runout_m": ("m", "road elevation, with the run-out"),
        "road_case": ("1", "test road index (one per drive)"),
        "iso_class": ("1", "ISO 8608 class the road's Gd(n0) was drawn in"),
        "gd_n0_m3": ("m^3", "drawn Gd(n0) of the road's PSD"),
        "repetition": ("1", "drive index"),
        "defect": ("1", "defect added to the road (pothole, patch, none)"),
        "defect_start_m": ("m", "start of the defect"),
        "defect_width_m": ("m", "pothole width or patch length"),
        "defect_amplitude_m": ("m", "pothole depth (negative) or patch amplitude"),
    }
    for k, (u, ln) in meta.items():
        ds[k].attrs.update(units=u, long_name=ln)
    return annotate(ds)


def drives(roads_ds: xr.Dataset, spec: GeneralisationSpec, vehicle_cfg: dict,
           sim: SimulationSpec) -> xr.Dataset:
    """Every generalisation drive simulated in time, logged, noised and put on the road grid.

    ``spec``: the spec the roads were drawn with; ``vehicle_cfg``: the vehicle's parameters;
    ``sim``: config ``simulation`` (its ``internal_rate_hz`` and ``antialias``).
    Returns the same layout as :func:`roadpipe.applications.simulation.drive` (dimension ``record``, one per
    road case; channels on ``distance_m``) plus ``speed_at_distance_kmh`` and the coordinates
    ``speed_profile``, ``speed_min_kmh``, ``speed_max_kmh``, ``varying_speed``.
    """
    import json

    spec, spec_record = _spec(spec)
    sim = as_spec(sim, SimulationSpec)
    vehicle.validate_parameters(vehicle_cfg)
    drawn = json.loads(roads_ds.attrs["drives_json"])
    x = roads_ds["distance_m"].values
    x_full = roads_ds["distance_runout_m"].values
    dx = float(x[1] - x[0])
    log_rate = spec.log_rate_hz
    channels_out, meta, speeds_at_x = [], [], []
    attrs0 = None
    for i, d in enumerate(drawn):
        truck = vehicle.assemble_lpp(vehicle_cfg, payload_fraction=d["payload_fraction"])
        v_x = speed_profile(x_full, d["speed"], d["speed_profile"])
        z_full = roads_ds["elevation_runout_m"].isel(road_case=i).values
        out = vehicle.simulate_drive(x_full, z_full, truck, v_x, log_rate_hz=log_rate,
                                     internal_rate_hz=sim.internal_rate_hz,
                                     antialias=sim.antialias)
        attrs0 = attrs0 or out["attrs"]
        rng = _rng(spec.seed, "noise", i)
        accel = {k: v for k, v in out.items() if k.startswith("accel_")}
        for k in sorted(accel):
            rms = float(np.std(accel[k])) * d["noise_to_signal"]
            accel[k] = accel[k] + rng.standard_normal(accel[k].size) * rms
        # the logger's view: position from the logged speed, then the command's resampling
        pos = sampling.distance_from_speed(out["time_s"], out["speed_kmh"], start_m=float(out["distance_m"][0]))
        logged = dict(accel, speed_kmh=out["speed_kmh"])
        grid, on_grid, _ = sampling.to_distance_grid(pos, logged, dx, start_m=float(x[0]))
        v_on = on_grid.pop("speed_kmh")[:x.size]
        n = x.size
        if grid.size < n:
            raise ValueError(f"generalisation drive {i}: the log covers {grid[-1]:.2f} m of {x[-1]:.2f} m")
        rec = {k: v[:n] for k, v in on_grid.items()}
        rec["road_front_m"] = roads_ds["elevation_m"].isel(road_case=i).values
        rec["road_rear_m"] = np.interp(x - truck.wheelbase_m, x_full, z_full, left=z_full[0])
        channels_out.append(rec)
        t_total = float(out["time_s"][-1] - out["time_s"][0])
        speeds_at_x.append(v_on)
        mean_v = 3.6 * float(pos[-1] - pos[0]) / t_total
        meta.append((i, mean_v, d["payload_fraction"], d["noise_to_signal"], d["speed_profile"],
                     float(v_on.min()), float(v_on.max())))
    names = list(channels_out[0])
    ds = xr.Dataset(
        {k: (("record", "distance_m"), np.array([r[k] for r in channels_out])) for k in names},
        coords={
            "distance_m": x,
            "record": np.arange(len(meta)),
            "case": ("record", [m[0] for m in meta]),
            "speed_kmh": ("record", [m[1] for m in meta]),
            "payload_fraction": ("record", [m[2] for m in meta]),
            "noise_to_signal": ("record", [m[3] for m in meta]),
            "speed_profile": ("record", [m[4] for m in meta]),
            "speed_min_kmh": ("record", [m[5] for m in meta]),
            "speed_max_kmh": ("record", [m[6] for m in meta]),
            "varying_speed": ("record", np.array([m[4] != "constant" for m in meta], dtype="int8")),
        },
        attrs=provenance_attrs(
            "vehicle_responses",
            {"vehicle": vehicle_cfg, "simulation": sim.to_dict(), "spec": spec_record},
            case_dim="road_case", scenario="generalisation", log_rate_hz=log_rate,
            logged="in time at log_rate_hz; positions from the logged speed; resampled by "
                   "roadpipe.physics.sampling.to_distance_grid (as roadpipe reconstruct)",
            sensor_noise="white, rms = noise_to_signal x channel rms, at the log rate",
            antialias=str(attrs0.get("antialias")),
        ),
    )
    ds["speed_at_distance_kmh"] = (("record", "distance_m"), np.array(speeds_at_x),
                                   {"units": "km/h", "long_name": "logged speed resampled to the station "
                                                                  "(as roadpipe reconstruct does)"})
    for k in names:
        if k in attrs0["units"]:
            ds[k].attrs.update(units=attrs0["units"][k], long_name=attrs0["long_names"][k])
    ds["road_front_m"].attrs.update(units="m", long_name="road elevation under the front wheel")
    ds["road_rear_m"].attrs.update(units="m", long_name="road elevation under the rear wheel")
    meta_attrs = {
        "record": ("1", "drive index"), "case": ("1", "index along road_case of the road driven"),
        "speed_kmh": ("km/h", "mean speed of the drive (distance / time)"),
        "payload_fraction": ("1", "payload as a fraction of unladen GVW"),
        "noise_to_signal": ("1", "sensor noise rms over signal rms"),
        "speed_profile": ("1", "kind of speed profile"),
        "speed_min_kmh": ("km/h", "lowest speed of the drive"),
        "speed_max_kmh": ("km/h", "highest speed of the drive"),
        "varying_speed": ("1", "speed varies along the drive"),
    }
    for k, (u, ln) in meta_attrs.items():
        ds[k].attrs.update(units=u, long_name=ln)
    return annotate(ds)
