"""The paper's experiment, simulated: training and test roads, drives of the truck over them,
step responses. Typed config (:mod:`roadpipe.applications.specs`) and plain numbers in,
:class:`xarray.Dataset` out, ready for :func:`roadpipe.io.write_netcdf`.

Dimensions used throughout:

``bound``       training roads of one class at its lower/upper PSD bound
``road_case``   one test road of a scenario (class, repetition, defect)
``record``      one drive: a road at a speed (and payload, noise level)
``distance_m``  position along the road [m]; every record is sampled at the road's spacing
"""

from __future__ import annotations

import json

import numpy as np
import scipy.signal
import xarray as xr

from roadpipe.applications.specs import (DamageScenariosSpec, RoadSpec, ScenarioSpec, SimulationSpec,
                                         as_spec)
from roadpipe.io import annotate, provenance_attrs
from roadpipe.physics import road as _road
from roadpipe.physics import vehicle


def _seed(*parts: int) -> np.random.Generator:
    """A generator from several integers (seed, case index, ...), independent streams."""
    return np.random.default_rng(np.random.SeedSequence([int(p) for p in parts]))


def training_roads(iso_class: str, bounds: list[str], seed: int, road: RoadSpec) -> xr.Dataset:
    """The training roads of one class: one profile per PSD bound (paper Section 5.1).

    Bound ``i`` uses the random stream ``SeedSequence([seed, i])``. ``road``: config ``road``
    (a config mapping is still accepted and checked by :meth:`RoadSpec.from_config`).
    """
    road = as_spec(road, RoadSpec)
    psd = road.psd
    profiles = []
    for i, bound in enumerate(bounds):
        x, z = _road.synthesize_profile(
            road.length_m, road.dx_m, _road.gd_n0(iso_class, bound), _seed(seed, i),
            band_cpm=psd.band_cpm, n0_cpm=psd.n0_cpm, waviness=psd.waviness, waviness_high=psd.waviness_high)
        profiles.append(z)
    ds = xr.Dataset(
        {"elevation_m": (("bound", "distance_m"), np.array(profiles))},
        coords={
            "distance_m": x,
            "bound": ("bound", list(bounds)),
            "gd_n0_m3": ("bound", [_road.gd_n0(iso_class, b) for b in bounds]),
        },
        attrs=provenance_attrs(
            "training_roads", {"road": road.to_dict()}, iso_class=iso_class, seed=seed
        ),
    )
    ds["bound"].attrs.update(units="1", long_name="ISO 8608 class bound of the PSD")
    ds["gd_n0_m3"].attrs.update(units="m^3", long_name="Gd(n0) of the target PSD")
    return annotate(ds)


def scenario_roads(name: str, spec: ScenarioSpec, road: RoadSpec,
                   damage: DamageScenariosSpec | None = None) -> xr.Dataset:
    """The held-out test roads of one scenario (fresh seeds), dimension ``road_case``.

    Scenarios (config ``scenarios``): ``classes`` (each of ``iso_classes`` x ``repetitions``,
    Section 5.1), ``pothole`` (Eq. 12 added, Section 5.2), ``damage`` (each damage scenario
    of ``damage`` added to the same base road, Section 5.3), ``noise`` and ``payload``
    (one base road per repetition; noise and payload are applied in :func:`drive`).
    Case ``i`` uses the random stream ``SeedSequence([spec.seed, i])``. Config mappings are
    still accepted for ``spec``, ``road`` and ``damage`` (checked by their ``from_config``).
    """
    spec = as_spec(spec, ScenarioSpec, f"scenarios.{name}")
    road = as_spec(road, RoadSpec)
    damage = as_spec(damage or {}, DamageScenariosSpec)
    classes = list(spec.classes)
    cases = []  # (iso_class, repetition, defect label, sections or None)
    for cls in classes:
        for rep in range(spec.repetitions):
            if name == "damage":
                for dam in damage.names:
                    cases.append((cls, rep, dam))
            else:
                cases.append((cls, rep, "pothole" if spec.pothole is not None else "none"))
    profiles, base_seed = [], int(spec.seed)
    x = None
    psd, pothole = road.psd, spec.pothole
    for cls, rep, defect in cases:
        # the base road depends on (class, repetition) only: damage scenarios share it
        stream = classes.index(cls) * 10_000 + rep
        x, z = _road.synthesize_profile(
            road.length_m, road.dx_m, _road.gd_n0(cls, spec.bound), _seed(base_seed, stream),
            band_cpm=psd.band_cpm, n0_cpm=psd.n0_cpm, waviness=psd.waviness, waviness_high=psd.waviness_high)
        if defect == "pothole":
            z = z + _road.pothole(x, start_m=pothole.start_m, width_m=pothole.width_m,
                                  amplitude_m=pothole.amplitude_m)
        elif defect != "none":
            z = z + _road.damage(x, [sec.to_dict() for sec in damage.sections(defect)])
        profiles.append(z)
    defects = []
    for cls, rep, defect in cases:
        if defect == "pothole":
            defects.append([{"kind": "pothole", "centre_m": pothole.start_m + pothole.width_m / 2,
                             "width_m": pothole.width_m}])
        elif defect != "none":
            defects.append([{"kind": "patch", "start_m": sec.start_m,
                             "end_m": sec.start_m + sec.length_m} for sec in damage.sections(defect)])
        else:
            defects.append([])
    ds = xr.Dataset(
        {"elevation_m": (("road_case", "distance_m"), np.array(profiles))},
        coords={
            "distance_m": x,
            "road_case": np.arange(len(cases)),
            "iso_class": ("road_case", [c[0] for c in cases]),
            "repetition": ("road_case", [c[1] for c in cases]),
            "defect": ("road_case", [c[2] for c in cases]),
        },
        attrs=provenance_attrs(
            "test_roads",
            {"spec": spec.to_dict(), "road": road.to_dict(), "damage": damage.to_dict()},
            scenario=name,
            bound=spec.bound,
            defects_json=json.dumps(defects),
        ),
    )
    ds["road_case"].attrs.update(units="1", long_name="test road index")
    ds["iso_class"].attrs.update(units="1", long_name="ISO 8608 class of the test road's PSD")
    ds["repetition"].attrs.update(units="1", long_name="repetition (fresh seed)")
    ds["defect"].attrs.update(units="1", long_name="defect added to the road")
    return annotate(ds)


def band_limited_noise(rng, n: int, fs_hz: float, band_hz, rms: float) -> np.ndarray:
    """Gaussian white noise band-passed to ``band_hz`` [Hz] and scaled to ``rms``.

    The upper edge is capped at 0.45 of the sampling rate (the logger cannot record above its
    Nyquist rate: at 20 km/h and 0.25 m spacing the record is sampled at 22.2 Hz, so the
    paper's 1-25 Hz band becomes 1-10 Hz there).
    """
    lo, hi = float(band_hz[0]), min(float(band_hz[1]), 0.45 * fs_hz)
    white = rng.standard_normal(n)
    if lo < hi:
        sos = scipy.signal.butter(4, [lo, hi], btype="bandpass", fs=fs_hz, output="sos")
        white = scipy.signal.sosfiltfilt(sos, white)
    return white * (rms / max(np.std(white), 1e-300))


def drive(
    roads: xr.Dataset,
    case_dim: str,
    speeds_kmh,
    vehicle_cfg: dict,
    sim: SimulationSpec,
    payload_fractions=(0.0,),
    noise_to_signal=(0.0,),
    noise_band_hz=(1.0, 25.0),
    noise_seed: int = 0,
) -> xr.Dataset:
    """The truck driven over every road of ``roads`` at every speed, payload and noise level.

    One function because the loops over road cases, speeds and payloads share one simulated
    truck per payload and one dataset.

    Parameters
    ----------
    roads : xarray.Dataset
        ``elevation_m`` with dims ``(case_dim, "distance_m")``.
    case_dim : str
        ``"bound"`` (training roads) or ``"road_case"`` (test roads).
    speeds_kmh : sequence of float
        Constant speeds [km/h].
    vehicle_cfg : dict
        The vehicle's parameters (:func:`roadpipe.physics.vehicle.validate_parameters`).
    sim : SimulationSpec
        Config ``simulation`` (``internal_rate_hz``, ``antialias``, ``extraneous_forces``,
        ``force_seed``; a config mapping is still accepted, checked by
        :meth:`SimulationSpec.from_config`).
    payload_fractions : sequence of float
        Payload added to the sprung mass as a fraction of the unladen GVW (Section 5.6).
    noise_to_signal : sequence of float
        Sensor noise (band-limited white, ``noise_band_hz``) added to every acceleration
        channel with rms = ratio x the channel's rms (Section 5.5; the paper calls the ratio
        "SNR"). Each record's noise has its own stream ``SeedSequence([noise_seed, record])``.

    Returns
    -------
    xarray.Dataset
        Dimension ``record`` with coordinates ``case`` (index into ``case_dim``),
        ``speed_kmh``, ``payload_fraction``, ``noise_to_signal``; every acceleration channel
        (``accel_sprung_mps2`` ...) and the road under each wheel, all on ``distance_m``
        (every record is sampled at the road's spacing whatever the speed).
    """
    sim = as_spec(sim, SimulationSpec)
    if sim.extraneous_forces is None or sim.force_seed is None:
        raise ValueError("config simulation: drive() needs 'extraneous_forces' and 'force_seed'")
    vehicle.validate_parameters(vehicle_cfg)
    x = roads["distance_m"].values
    records, meta = [], []
    attrs0 = None
    for pay in payload_fractions:
        truck = vehicle.assemble_lpp(vehicle_cfg, payload_fraction=float(pay))
        for case in range(roads.sizes[case_dim]):
            z = roads["elevation_m"].isel({case_dim: case}).values
            for speed in speeds_kmh:
                out = vehicle.simulate(
                    x, z, float(speed), truck,
                    internal_rate_hz=sim.internal_rate_hz,
                    antialias=sim.antialias,
                    extraneous_forces=sim.extraneous_forces,
                    seed=sim.force_seed + case,
                )
                attrs0 = attrs0 or out["attrs"]
                for nsr in noise_to_signal:
                    rec = {k: v for k, v in out.items() if k.startswith("accel_") or k.startswith("road_")}
                    if nsr > 0:
                        rng = _seed(noise_seed, len(records))
                        fs = out["attrs"]["output_rate_hz"]
                        for k in list(rec):
                            if k.startswith("accel_"):
                                rms = float(np.std(rec[k])) * float(nsr)
                                rec[k] = rec[k] + band_limited_noise(rng, x.size, fs, noise_band_hz, rms)
                    records.append(rec)
                    meta.append((case, float(speed), float(pay), float(nsr)))
    names = list(records[0])
    ds = xr.Dataset(
        {k: (("record", "distance_m"), np.array([r[k] for r in records])) for k in names},
        coords={
            "distance_m": x,
            "record": np.arange(len(records)),
            "case": ("record", [m[0] for m in meta]),
            "speed_kmh": ("record", [m[1] for m in meta]),
            "payload_fraction": ("record", [m[2] for m in meta]),
            "noise_to_signal": ("record", [m[3] for m in meta]),
        },
        attrs=provenance_attrs(
            "vehicle_responses",
            {"vehicle": vehicle_cfg, "simulation": sim.to_dict(),
             "noise_band_hz": list(noise_band_hz)},
            case_dim=case_dim,
            noise_seed=noise_seed,
            antialias_group_delay_s=attrs0.get("antialias_group_delay_s"),
            internal_rate_hz_at_first_speed=attrs0["internal_rate_hz"],
        ),
    )
    for k in names:
        ds[k].attrs.update(units=attrs0["units"][k], long_name=attrs0["long_names"][k])
    ds["record"].attrs.update(units="1", long_name="drive index")
    ds["case"].attrs.update(units="1", long_name=f"index along {case_dim} of the road driven")
    ds["payload_fraction"].attrs.update(units="1", long_name="payload as a fraction of unladen GVW")
    ds["noise_to_signal"].attrs.update(units="1", long_name="sensor noise rms over signal rms")
    return annotate(ds)


def step_responses(vehicle_cfg: dict, speed_kmh: float, step_m: float = 0.1,
                   duration_s: float = 10.0) -> xr.Dataset:
    """Quarter-car (QC) and pitch-plane (LPP) responses to a road step, and the LPP modes (Fig. 5).

    Variables are prefixed ``qc_`` and ``lpp_``; ``time_s`` is shared. The LPP's modes are
    in ``mode_*`` variables on dimension ``mode``.
    """
    vehicle.validate_parameters(vehicle_cfg)
    models = {
        "qc": vehicle.assemble_quarter_car(vehicle_cfg),
        "lpp": vehicle.assemble_lpp(vehicle_cfg),
    }
    data, time = {}, None
    for prefix, model in models.items():
        out = vehicle.step_response(model, step_m=step_m, speed_kmh=speed_kmh, duration_s=duration_s)
        time = out.pop("time_s")
        out.pop("attrs")
        for key, values in out.items():
            unit = "rad" if key.endswith("_rad") else "m"
            data[f"{prefix}_{key}"] = ("time_s", values, {"units": unit, "long_name": f"{prefix.upper()} {key}"})
    m = vehicle.modes(models["lpp"])
    data["mode_natural_hz"] = ("mode", m["natural_hz"], {"units": "Hz", "long_name": "natural frequency"})
    data["mode_damped_hz"] = ("mode", m["damped_hz"], {"units": "Hz", "long_name": "damped natural frequency"})
    data["mode_damping_ratio"] = ("mode", m["damping_ratio"], {"units": "1", "long_name": "damping ratio"})
    data["undamped_mode_hz"] = ("undamped_mode", m["undamped"]["frequency_hz"], {"units": "Hz", "long_name": "undamped natural frequency (eig(K, M))"})
    q = vehicle.modes(models["qc"])
    data["qc_mode_natural_hz"] = ("qc_mode", q["natural_hz"], {"units": "Hz", "long_name": "quarter-car natural frequency"})
    ds = xr.Dataset(
        data,
        coords={
            "time_s": time,
            "mode": ("mode", list(m["label"])),
            "undamped_mode": ("undamped_mode", list(m["undamped"]["label"])),
            "qc_mode": ("qc_mode", list(q["label"])),
        },
        attrs=provenance_attrs("step_response", {"vehicle": vehicle_cfg}, speed_kmh=speed_kmh, step_m=step_m),
    )
    ds["mode"].attrs.update(units="1", long_name="mode label (dominant DOF)")
    ds["undamped_mode"].attrs.update(units="1", long_name="undamped mode label (dominant DOF)")
    ds["qc_mode"].attrs.update(units="1", long_name="quarter-car mode label")
    ds["time_s"].attrs.update(units="s", long_name="time since the front wheel met the step")
    return annotate(ds)


def response_channels(responses: xr.Dataset, channels, record: int) -> np.ndarray:
    """The accelerations ``channels`` of one drive of a responses dataset, (T, n_channels)."""
    missing = [c for c in channels if c not in responses]
    if missing:
        raise ValueError(f"responses lack channel(s) {', '.join(missing)}")
    return np.column_stack([responses[c].isel(record=record).values for c in channels])
