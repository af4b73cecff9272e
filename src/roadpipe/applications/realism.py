"""The realism scenario: drives that break what the simulator shares with itself.

Every other test set is made by the model the methods assume: the linear point-contact 8-DOF
truck of :mod:`roadpipe.physics.vehicle`, the logged speed exactly the simulated one, roads of
one spectral law, white sensor noise, one truck. Real records differ in all of these. Each
drive here breaks one assumption (its ``kind``, :data:`KINDS`, cycled) on top of what every
real drive has:

- **its own truck**: the data sheet's every mass, inertia, stiffness and damping
  x U(1 - spread, 1 + spread), drawn afresh per drive (the methods believe the data sheet);
  a payload U(payload_range); white sensor noise U(noise_range);
- **a speed that varies in time** (cruise U(speed_range_kmh), +-15 % slow waves), logged at
  ``log_rate_hz`` by a logger whose columns are what ``roadpipe reconstruct`` reads.

Kinds (:data:`KINDS`):

``truck``       tyre enveloping (footprint filter), asymmetric digressive dampers, c.o.g.,
                wheelbase and pitch-inertia errors, another driver and seat
``forces``      engine/driveline and tyre non-uniformity forces (the paper's A11)
``odometer``    the logged speed off by a distance scale U(-2 %, 2 %) (tyre radius)
``gps``         speed from a 1-10 Hz GPS (Doppler noise, bias +-2 %), lat/lon fixes with
                errors of a few metres correlated over tens of seconds, dropouts up to 10 s
``road_law``    waviness w U(1.5, 3), or the paper's two-slope Eq. 7
``changing``    roughness changing along the road (class B, then E)
``very_rough``  class G up to its border with H, at 16-25 km/h (slower than the others:
                rougher roads are driven slower; class H at these speeds lifts the axles)
``measured``    the ERPUG profiles (``measured_profiles``), not ISO syntheses
``sensor``      coloured (pink) noise, bias and gain error
``slow``        slow-downs below 10 km/h and stops of a few seconds
``one_channel`` a logger with one accelerometer (body, or front axle)
``everything``  all of the above at once

The drives are simulated by :mod:`roadpipe.physics.realism` — not by the simulator the methods
assume (enveloping, nonlinear dampers and forces are in its structure). Each drive is written
as the CSV a logger gives (:func:`write_drive`), and its truth (road, true distance at every
sample, the truck) goes to a separate file that only the assessment reads.

Seeds: drive ``i`` draws from ``SeedSequence([seed, STREAM, i])``, one stream per purpose
(:data:`STREAMS`); the scenario's seed is its own (never a training or tuning seed).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from roadpipe.physics import realism as _sim
from roadpipe.physics import road as _road
from roadpipe.physics import vehicle as _vehicle

KINDS = ("truck", "forces", "odometer", "gps", "road_law", "changing", "very_rough", "measured",
         "sensor", "slow", "one_channel", "everything")
STREAMS = {"draw": 11, "road": 12, "truck": 13, "sim": 14, "noise": 15, "gps": 16}
#: Road simulated past the end of the drive [m] (the logger's filters, the rear axle).
RUN_OUT_M = 10.0
#: Both accelerometers a logger of the default models has.
CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")

DEFAULTS = {
    "drives": 24, "seed": 9100, "length_m": 1000.0, "gps_length_m": 2000.0,
    "kinds": list(KINDS), "log_rate_hz": 200.0, "iso_classes": ["B", "C", "D", "E"],
    "speed_range_kmh": [25.0, 75.0], "payload_range": [0.0, 0.5], "noise_range": [0.005, 0.03],
    "spread": 0.10, "measured_profiles": [],
}


def _rng(seed: int, purpose: str, i: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), STREAMS[purpose], int(i)]))


def settings(spec: dict | None) -> dict:
    """The scenario's settings: :data:`DEFAULTS` updated by config ``realism`` (an unknown key
    is a ValueError naming it)."""
    spec = dict(spec or {})
    unknown = sorted(set(spec) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"config realism: unknown key(s) {', '.join(unknown)} "
                         f"(known: {', '.join(DEFAULTS)})")
    out = {**DEFAULTS, **spec}
    bad = [k for k in out["kinds"] if k not in KINDS]
    if bad:
        raise ValueError(f"config realism.kinds: unknown kind(s) {', '.join(bad)} (known: {', '.join(KINDS)})")
    return out


def _breaks(kind: str) -> set:
    """The assumptions a drive of ``kind`` breaks (``everything``: all of them)."""
    every = {"truck", "forces", "odometer", "gps", "road_law", "changing", "sensor", "slow"}
    return every if kind == "everything" else {kind}


def draw_drive(spec: dict, i: int) -> dict:
    """The drawn conditions of drive ``i`` (a plain dict; stored with the truth)."""
    rng = _rng(spec["seed"], "draw", i)
    kinds = list(spec["kinds"])
    kind = kinds[i % len(kinds)]
    br = _breaks(kind)
    lo_v, hi_v = spec["speed_range_kmh"]
    cls = str(rng.choice(spec["iso_classes"]))
    d = {"drive": i, "kind": kind, "iso_class": cls,
         "gd_n0_m3": float(math.exp(rng.uniform(math.log(_road.gd_n0(cls, "lower")),
                                                math.log(_road.gd_n0(cls, "upper"))))),
         "payload_fraction": float(rng.uniform(*spec["payload_range"])),
         "noise_to_signal": float(rng.uniform(*spec["noise_range"])),
         "length_m": float(spec["gps_length_m"] if "gps" in br else spec["length_m"]),
         "road": {"law": "iso"}, "truck": {"spread": float(spec["spread"])},
         "structure": {}, "forces": None, "sensor": {}, "channels": list(CHANNELS),
         "logging": {"speed": "exact", "speed_scale": 0.0, "gps": None}}
    cruise = float(rng.uniform(lo_v, hi_v))
    d["speed"] = {"cruise_kmh": cruise, "variation": float(rng.uniform(0.05, 0.15)),
                  "wavelength_m": float(rng.uniform(200.0, 500.0)),
                  "phase_rad": float(rng.uniform(0, 2 * math.pi)), "slow": []}
    if "truck" in br:
        d["truck"].update(cog_shift_m=float(rng.uniform(-0.3, 0.3)),
                          wheelbase_scale=float(rng.uniform(0.97, 1.03)),
                          inertia_factor=float(rng.uniform(0.8, 1.2)),
                          driver_mass_kg=float(rng.uniform(50.0, 105.0)),
                          seat_scale=float(rng.uniform(0.7, 1.3)))
        d["structure"] = {"footprint_m": float(rng.uniform(0.3, 0.6)),
                          "rebound_ratio": float(rng.uniform(1.5, 3.0)),
                          "knee_mps": float(rng.uniform(0.1, 0.3)),
                          "high_speed_slope": float(rng.uniform(0.3, 0.7)),
                          "tyre_liftoff": True}
    if "forces" in br:
        d["forces"] = {"scale": float(rng.uniform(1.0, 3.0))}
    if "odometer" in br and "gps" not in br:
        d["logging"].update(speed="odometer", speed_scale=float(rng.uniform(-0.02, 0.02)))
    if "gps" in br:
        n_drop = int(rng.integers(1, 3))
        d["logging"].update(speed="gps", speed_scale=float(rng.uniform(-0.02, 0.02)), gps={
            "rate_hz": float(rng.choice([1.0, 2.0, 5.0, 10.0])),
            "sigma_m": float(rng.uniform(1.5, 3.0)), "tau_s": float(rng.uniform(20.0, 60.0)),
            "speed_noise_mps": float(rng.uniform(0.03, 0.15)),
            "dropouts": [{"at": float(rng.uniform(0.15, 0.85)), "duration_s": float(rng.uniform(2.0, 10.0))}
                         for _ in range(n_drop)]})
    if "road_law" in br:
        if rng.uniform() < 0.3:
            d["road"] = {"law": "two_slope", "waviness": 2.0, "waviness_high": 1.5}
        else:
            d["road"] = {"law": "waviness", "waviness": float(rng.uniform(1.5, 3.0))}
    if "changing" in br:
        first, second = ("B", "E") if rng.uniform() < 0.5 else ("E", "B")
        d["road"] = {**d["road"], "law": d["road"]["law"] if kind == "everything" else "iso",
                     "changing": {"first": first, "second": second,
                                  "at_m": float(rng.uniform(0.3, 0.7)) * d["length_m"],
                                  "blend_m": 20.0}}
        d["iso_class"] = f"{first}>{second}"
    if kind == "very_rough":               # class G up to the G/H border, slowly
        d["iso_class"] = "G"
        d["gd_n0_m3"] = float(math.exp(rng.uniform(math.log(_road.gd_n0("G", "lower")),
                                                   math.log(_road.gd_n0("G", "upper")))))
        d["speed"]["cruise_kmh"] = float(rng.uniform(16.0, 25.0))
    if kind == "measured":
        profiles = list(spec["measured_profiles"])
        if profiles:
            d["road"] = {"law": "measured", "profile": str(profiles[i // len(kinds) % len(profiles)])}
            d["iso_class"] = "measured"
        else:
            d["road"] = {"law": "waviness", "waviness": 2.5, "note": "no measured_profiles given"}
    if "sensor" in br:
        d["sensor"] = {"coloured_to_signal": float(rng.uniform(0.02, 0.08)),
                       "bias_mps2": float(rng.uniform(-0.05, 0.05)),
                       "gain": float(rng.uniform(0.95, 1.05))}
    if "slow" in br:
        n = int(rng.integers(1, 3))
        d["speed"]["slow"] = [{"at": float(a), "min_kmh": float(rng.choice([0.0, rng.uniform(2.0, 8.0)])),
                               "dwell_s": float(rng.uniform(3.0, 8.0)),
                               "decel_mps2": float(rng.uniform(0.6, 1.2))}
                              for a in sorted(rng.uniform(0.2, 0.8, n))]
    if kind == "one_channel":
        d["channels"] = [str(rng.choice(CHANNELS))]
    return d


def draw_drives(spec: dict) -> list[dict]:
    """Every drive's drawn conditions (:func:`draw_drive`)."""
    spec = settings(spec)
    return [draw_drive(spec, i) for i in range(int(spec["drives"]))]


def _read_measured(path: str) -> tuple[np.ndarray, np.ndarray]:
    """A measured profile: ERPUG text (distance [m], elevation [mm]) or any profile
    :func:`roadpipe.physics.formats.read_profile` reads."""
    p = Path(path)
    if p.suffix == ".txt":
        data = np.loadtxt(p)
        return data[:, 0] - data[0, 0], data[:, 1] / 1000.0
    from roadpipe.physics.formats import read_profile

    ds = read_profile(p)
    x = ds["distance_m"].values
    return x - x[0], ds["elevation_m"].values


def road_of(d: dict, spec: dict, dx_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The road of drawn drive ``d``: stations [m] from 0 and elevation [m], at least
    ``d["length_m"] + RUN_OUT_M`` long (a measured profile at its own spacing)."""
    law = d["road"]
    length = d["length_m"] + RUN_OUT_M
    rng = _rng(spec["seed"], "road", d["drive"])
    if law["law"] == "measured":
        x, z = _read_measured(law["profile"])
        if x[-1] < length:
            d["length_m"] = float(x[-1] - RUN_OUT_M)
        return x, z - z[0]
    w, wh = float(law.get("waviness", 2.0)), law.get("waviness_high")
    if "changing" in law:
        ch = law["changing"]
        x, z1 = _road.synthesize_profile(length, dx_m, _road.gd_n0(ch["first"], "mean"), rng,
                                         waviness=w, waviness_high=wh, amplitudes="random")
        _, z2 = _road.synthesize_profile(length, dx_m, _road.gd_n0(ch["second"], "mean"), rng,
                                         waviness=w, waviness_high=wh, amplitudes="random")
        s = np.clip((x - ch["at_m"]) / ch["blend_m"] + 0.5, 0.0, 1.0)
        return x, (1 - s) * z1 + s * z2
    x, z = _road.synthesize_profile(length, dx_m, d["gd_n0_m3"], rng, waviness=w,
                                    waviness_high=wh, amplitudes="random")
    return x, z


def speed_in_time(d: dict, fs_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """The drive's speed in time: ``(time_s, speed_kmh)`` at ``fs_hz`` from 0 until the front
    axle has covered ``d["length_m"]``.

    Cruise with slow waves in distance; a slow-down brakes at ``decel_mps2`` to ``min_kmh``
    (0: a stop, held ``dwell_s``) and accelerates back at the same rate (v^2 linear in
    distance). Built on a 5 cm distance grid, t(x) by the trapezoidal rule, then sampled
    uniformly in time; the dwell is a flat stretch of x(t).
    """
    sp = d["speed"]
    length = d["length_m"] + 2.0
    x = np.arange(0.0, length + 0.05, 0.05)
    v = sp["cruise_kmh"] / 3.6 * (1 + sp["variation"] * np.sin(2 * math.pi * x / sp["wavelength_m"]
                                                                + sp["phase_rad"]))
    dwell = []
    for s in sp["slow"]:
        c = s["at"] * d["length_m"]
        vmin = s["min_kmh"] / 3.6
        dip = np.sqrt(vmin ** 2 + 2 * s["decel_mps2"] * np.abs(x - c))
        v = np.minimum(v, dip)
        if vmin == 0.0:
            dwell.append((c, s["dwell_s"]))
    v = np.maximum(v, 0.05)                       # the stop itself is the dwell
    t_x = np.concatenate([[0.0], np.cumsum(np.diff(x) * 2.0 / (v[1:] + v[:-1]))])
    for c, hold in dwell:
        t_x = t_x + hold * (x > c)
    t = np.arange(0.0, t_x[-1], 1.0 / fs_hz)
    pos = np.interp(t, t_x, x)
    speed = np.gradient(pos, t) * 3.6
    for c, hold in dwell:
        t0 = np.interp(c, x, t_x - hold * (x > c))
        speed[(t >= t0) & (t <= t0 + hold)] = 0.0
    return t, np.maximum(speed, 0.0)


def simulate_drive(d: dict, spec: dict, vehicle_cfg: dict, dx_m: float) -> tuple[dict, dict]:
    """One drive: ``(columns, truth)``.

    ``columns`` are what the logger writes (``time_s``, ``speed_kmh`` — empty (NaN) on rows
    without a GPS fix — ``lat``/``lon`` for a GPS drive, and the drive's accelerometers);
    ``truth`` the road (``road_x_m``, ``road_z_m``), the true front-axle position and speed at
    every row, and the drive's truck. Nothing of the truth is in the columns.
    """
    spec = settings(spec)
    i = d["drive"]
    br = _breaks(d["kind"])
    x_road, z_road = road_of(d, spec, dx_m)
    fs = float(spec["log_rate_hz"])
    t, v = speed_in_time(d, fs)
    tr = d["truck"]
    truck = _sim.true_vehicle(vehicle_cfg, _rng(spec["seed"], "truck", i), spread=tr["spread"],
                              **{k: tr[k] for k in ("cog_shift_m", "wheelbase_scale", "inertia_factor",
                                                    "driver_mass_kg", "seat_scale") if k in tr})
    st = d["structure"]
    dampers = (_sim.DamperLaw(rebound_ratio=st["rebound_ratio"], knee_mps=st["knee_mps"],
                              high_speed_slope=st["high_speed_slope"]) if st else None)
    forces = d["forces"]
    out = _sim.simulate_logged_drive(
        x_road, z_road, truck, d["payload_fraction"], t, v, log_rate_hz=fs,
        footprint_m=st.get("footprint_m"), dampers=dampers, tyre_liftoff=bool(st.get("tyre_liftoff")),
        extraneous_forces=forces is not None,
        force_levels=(None if forces is None else _force_levels(forces["scale"])),
        seed=int(np.random.SeedSequence([spec["seed"], STREAMS["sim"], i]).generate_state(1)[0]))
    rng = _rng(spec["seed"], "noise", i)
    measured = {}
    sn = d["sensor"]
    for c in d["channels"]:
        a = np.asarray(out[c], dtype=float)
        rms = float(np.std(a))
        measured[c] = _sim.sensor_errors(a, fs, rng, white_rms=d["noise_to_signal"] * rms,
                                         coloured_rms=sn.get("coloured_to_signal", 0.0) * rms,
                                         bias=sn.get("bias_mps2", 0.0), gain=sn.get("gain", 1.0))
    true_v = np.asarray(out["speed_kmh"], dtype=float)
    lg = d["logging"]
    if lg["speed"] == "gps":
        g = lg["gps"]
        centre = _sim.road_centreline(float(out["distance_m"][-1]) + 50.0, _rng(spec["seed"], "gps", i))
        dur = float(out["time_s"][-1])
        fixes = _sim.gps_fixes(out["time_s"], out["distance_m"], true_v, centre,
                               _rng(spec["seed"], "gps", 1000 + i), rate_hz=g["rate_hz"],
                               sigma_m=g["sigma_m"], tau_s=g["tau_s"],
                               dropouts=[(p["at"] * dur, p["duration_s"]) for p in g["dropouts"]],
                               speed_noise_mps=g["speed_noise_mps"], speed_bias=lg["speed_scale"])
        cols = _sim.logger_rows(out, fixes, accel=measured, channels=d["channels"])
    else:
        cols = _sim.logger_rows(out, accel=measured, channels=d["channels"],
                                speed_kmh=_sim.odometer_speed(true_v, lg["speed_scale"]))
    truth = {"time_s": out["time_s"], "distance_m": np.asarray(out["distance_m"], dtype=float),
             "speed_kmh": true_v, "road_x_m": x_road, "road_z_m": z_road,
             "vehicle": truck, "length_m": d["length_m"]}
    return cols, truth


def _force_levels(scale: float) -> dict:
    """The paper's extraneous force levels (:data:`roadpipe.physics.vehicle.DEFAULT_FORCE_LEVELS`)
    times ``scale``."""
    lev = dict(_vehicle.DEFAULT_FORCE_LEVELS)
    for k in ("engine_rms_fraction", "tyre_noise_fraction"):
        lev[k] = float(lev[k]) * scale
    lev["tyre_harmonic_fractions"] = tuple(float(f) * scale for f in lev["tyre_harmonic_fractions"])
    return lev


def write_drive(path, columns: dict) -> Path:
    """The drive as the CSV a logger writes (:func:`roadpipe.physics.realism.write_logger_csv`:
    empty cells where the GPS gave no value), atomically."""
    from roadpipe.io import atomic_path

    with atomic_path(path) as tmp:
        _sim.write_logger_csv(tmp, columns)
    return Path(path)


def truth_json(drawn: list[dict], truths: list[dict]) -> str:
    """The drives' drawn conditions and true trucks as JSON (the truth file's attribute)."""
    return json.dumps([{**d, "vehicle": t["vehicle"]} for d, t in zip(drawn, truths)])


def truth_dataset(drawn: list[dict], truths: list[dict], spec: dict, vehicle_cfg: dict):
    """The drives' truth as one dataset (dimensions ``drive``, ``sample``, ``station``; padded
    with NaN): the road under the front wheel, the true front-axle position and speed at every
    logged row, and the drawn conditions and true trucks (``drives_json``). Only the
    assessment reads it."""
    import xarray as xr

    from roadpipe.io import annotate, provenance_attrs

    n = len(truths)
    ns = max(t["time_s"].size for t in truths)
    nr = max(t["road_x_m"].size for t in truths)

    def pad(key, size):
        out = np.full((n, size), np.nan)
        for i, t in enumerate(truths):
            out[i, :t[key].size] = t[key]
        return out

    meta = {"true_distance_m": ("sample", "m", "true front-axle position at each logged row"),
            "true_speed_kmh": ("sample", "km/h", "true speed at each logged row"),
            "time_s": ("sample", "s", "time of each logged row"),
            "road_x_m": ("station", "m", "road station"),
            "road_z_m": ("station", "m", "road elevation under the front wheel (not enveloped)")}
    keys = {"true_distance_m": "distance_m", "true_speed_kmh": "speed_kmh", "time_s": "time_s",
            "road_x_m": "road_x_m", "road_z_m": "road_z_m"}
    data = {k: (("drive", dim), pad(keys[k], ns if dim == "sample" else nr), {"units": u, "long_name": ln})
            for k, (dim, u, ln) in meta.items()}
    ds = xr.Dataset(
        data,
        coords={"drive": ("drive", np.arange(n), {"units": "1", "long_name": "drive index"}),
                "kind": ("drive", [d["kind"] for d in drawn], {"units": "1", "long_name": "assumption the drive breaks"}),
                "iso_class": ("drive", [d["iso_class"] for d in drawn], {"units": "1", "long_name": "ISO 8608 class drawn"}),
                "length_m": ("drive", [float(t["length_m"]) for t in truths], {"units": "m", "long_name": "length driven"}),
                "payload_fraction": ("drive", [d["payload_fraction"] for d in drawn],
                                     {"units": "1", "long_name": "payload / unladen GVW"}),
                "channels": ("drive", [" ".join(d["channels"]) for d in drawn],
                             {"units": "1", "long_name": "accelerometers the logger has"})},
        attrs=provenance_attrs("realism_truth", {"spec": settings(spec), "vehicle": vehicle_cfg},
                               drives_json=truth_json(drawn, truths),
                               note="the truth of the realism drives: read by the assessment only"))
    return annotate(ds)
