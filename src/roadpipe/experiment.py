"""The paper's experiment as functions on datasets: the layer the workflow scripts call.

Each function takes plain config dictionaries (the subtrees a rule passes as ``params``) and
returns an :class:`xarray.Dataset` ready for :func:`roadpipe.io.write_netcdf`.

Dimensions used throughout:

``bound``       training roads of one class at its lower/upper PSD bound
``road_case``   one test road of a scenario (class, repetition, defect)
``record``      one drive: a road at a speed (and payload, noise level)
``distance_m``  position along the road [m]; every record is sampled at the road's spacing
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from roadpipe import road as _road
from roadpipe.io import annotate, provenance_attrs

#: Acceleration channels a network may use, and the DOF they come from.
CHANNELS = {
    "accel_sprung_mps2": ("zs", "m/s^2", "sprung mass (c.o.g.) vertical acceleration"),
    "accel_pitch_radps2": ("theta", "rad/s^2", "sprung mass pitch acceleration"),
    "accel_front_axle_mps2": ("zuf", "m/s^2", "front axle vertical acceleration"),
    "accel_rear_axle_mps2": ("zur", "m/s^2", "rear axle vertical acceleration"),
    "accel_seat_mps2": ("z0", "m/s^2", "seat and lower torso vertical acceleration"),
    "accel_torso_mps2": ("z1", "m/s^2", "driver upper torso vertical acceleration"),
}


def _seed(*parts: int) -> np.random.Generator:
    """A generator from several integers (seed, case index, ...), independent streams."""
    return np.random.default_rng(np.random.SeedSequence([int(p) for p in parts]))


def _profile(road_cfg: dict, iso_class: str, bound: str, rng) -> tuple[np.ndarray, np.ndarray]:
    psd = road_cfg["psd"]
    return _road.synthesize_profile(
        road_cfg["length_m"],
        road_cfg["dx_m"],
        _road.gd_n0(iso_class, bound),
        rng,
        band_cpm=tuple(psd["band_cpm"]),
        n0_cpm=psd["n0_cpm"],
        waviness=psd["waviness"],
        waviness_high=psd["waviness_high"],
    )


def training_roads(iso_class: str, bounds: list[str], seed: int, road_cfg: dict) -> xr.Dataset:
    """The training roads of one class: one profile per PSD bound (paper Section 5.1).

    Bound ``i`` uses the random stream ``SeedSequence([seed, i])``.
    """
    profiles = []
    for i, bound in enumerate(bounds):
        x, z = _profile(road_cfg, iso_class, bound, _seed(seed, i))
        profiles.append(z)
    ds = xr.Dataset(
        {"elevation_m": (("bound", "distance_m"), np.array(profiles))},
        coords={
            "distance_m": x,
            "bound": ("bound", list(bounds)),
            "gd_n0_m3": ("bound", [_road.gd_n0(iso_class, b) for b in bounds]),
        },
        attrs=provenance_attrs(
            "training_roads", {"road": road_cfg}, iso_class=iso_class, seed=seed
        ),
    )
    ds["bound"].attrs.update(units="1", long_name="ISO 8608 class bound of the PSD")
    ds["gd_n0_m3"].attrs.update(units="m^3", long_name="Gd(n0) of the target PSD")
    return annotate(ds)


def scenario_roads(name: str, spec: dict, road_cfg: dict, damage_cfg: dict | None = None) -> xr.Dataset:
    """The held-out test roads of one scenario (fresh seeds), dimension ``road_case``.

    Scenarios (config ``scenarios``): ``classes`` (each of ``iso_classes`` x ``repetitions``,
    Section 5.1), ``pothole`` (Eq. 12 added, Section 5.2), ``damage`` (each damage scenario
    of ``damage_cfg`` added to the same base road, Section 5.3), ``noise`` and ``payload``
    (one base road per repetition; noise and payload are applied in :func:`drive`).
    Case ``i`` uses the random stream ``SeedSequence([spec["seed"], i])``.
    """
    classes = spec.get("iso_classes") or [spec["iso_class"]]
    cases = []  # (iso_class, repetition, defect label, sections or None)
    for cls in classes:
        for rep in range(spec["repetitions"]):
            if name == "damage":
                for dam in sorted(damage_cfg or {}):
                    cases.append((cls, rep, dam))
            else:
                cases.append((cls, rep, "pothole" if "pothole" in spec else "none"))
    profiles, base_seed = [], int(spec["seed"])
    x = None
    for cls, rep, defect in cases:
        # the base road depends on (class, repetition) only: damage scenarios share it
        stream = classes.index(cls) * 10_000 + rep
        x, z = _profile(road_cfg, cls, spec["bound"], _seed(base_seed, stream))
        if defect == "pothole":
            z = z + _road.pothole(x, **spec["pothole"])
        elif defect != "none":
            z = z + _road.damage(x, damage_cfg[defect])
        profiles.append(z)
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
            {"spec": spec, "road": road_cfg, "damage": damage_cfg or {}},
            scenario=name,
            bound=spec["bound"],
        ),
    )
    ds["road_case"].attrs.update(units="1", long_name="test road index")
    ds["iso_class"].attrs.update(units="1", long_name="ISO 8608 class of the test road's PSD")
    ds["repetition"].attrs.update(units="1", long_name="repetition (fresh seed)")
    ds["defect"].attrs.update(units="1", long_name="defect added to the road")
    return annotate(ds)
