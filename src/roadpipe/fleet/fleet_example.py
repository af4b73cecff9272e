"""A simulated fleet written as logger files: the input of the fleet workflow, with its truth.

:func:`write_fleet` writes, under an output directory::

    network.geojson                              the links (roadpipe.fleet.network.write_network)
    vehicles.yaml                                {vehicles: {<vehicle id>: {models: <dir>}}}
    drives/<YYYY-MM-DD>/<vehicle id>/<pass id>.nc   one logger file per pass (or .csv)
    truth/spec.yaml                              the FleetSpec (and the true vehicles' sheets)
    truth/changes.csv                            the planted deterioration
    truth/bad_inputs.csv                         the deliberately bad inputs, what each is
    truth/passes/<YYYY-MM-DD>.csv                one row per pass of that day

A logger file holds the columns :func:`roadpipe.reconstruction.logger.read_logger` reads
under roadpipe's own names (so each declares its unit): ``time_s``, absolute UTC time on the
pass's date (netCDF: int64 "microseconds since 1970-01-01 00:00:00", decoded as datetimes:
read_logger's ``time_s`` then counts from the first sample and ``source["time_start_s"]`` is
the epoch second it started; CSV: ISO-8601 "2027-01-04T06:44:35.275Z"), ``accel_sprung_mps2`` and
``accel_front_axle_mps2`` [m/s^2] (gravity-free, float32) at ``log_rate_hz``, and on the
GPS rows only (NaN elsewhere) ``speed_kmh`` [km/h] (off by the pass's distance-scale error),
``lat``, ``lon`` [deg] (GPS noise). netCDF (HDF5, zlib + shuffle) by default: measured on a
218 s truck pass (43 601 rows), 0.35 MB against 1.96 MB as CSV, written in 0.11 against 0.27
CPU-s, read by read_logger in 0.07 against 0.09 s; a pass is ~0.33 CPU-s to simulate, so a
10 000-pass fleet is ~3.5 GB and ~40 min on 2 cores.

Everything is a function of the :class:`FleetSpec` alone: the network, the link profiles,
the planted changes and bad inputs, and each pass from its own seed (spec seed, day, pass
index). So a day written later (``write_fleet(spec, out, days=[d])``) is byte-identical to
the same day written with the others, and writing a day again changes nothing.

The road a pass drives is the links' base profiles (:func:`roadpipe.fleet.passes.link_profiles`)
with the changes active on its date (:func:`profiles_at`): an amplitude factor over a 100 m
segment (tapered over ``taper_m`` outside it) and half-sine potholes
(:func:`roadpipe.physics.road.pothole`). :func:`true_segment_iri` gives the truth a bench
scores a fused map against: each link's 100 m segment IRI at a date.

The true vehicles' parameter sheets are passed in (``true_vehicles``: {key: parameters});
this module does not know the survey examples (it sits below roadpipe.applications).
"""

from __future__ import annotations

import csv
import datetime as dt
import io as _io
import math
import shutil
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from roadpipe.fleet import fusion, passes, simulate
from roadpipe.fleet.network import Network, write_network
from roadpipe.io import InputError, atomic_path
from roadpipe.physics import road, vehicle

#: Run-in [m] simulated before a pass's first fix (the vehicle starts at rest there).
LEAD_M = 30.0
#: File formats :func:`write_fleet` writes.
FORMATS = ("nc", "csv")


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle id of the fleet.

    ``vehicle_id`` (its directory name), ``sheet``: the key of its true parameters in
    ``true_vehicles`` (one physical vehicle may have several ids: the truck loaded and
    empty), ``models``: its models directory (None: uncalibrated, absent from vehicles.yaml),
    ``share`` of the day's passes, ``speed_kmh`` (lo, hi) [km/h] a pass's constant speed is
    drawn from (inside the model's trained range), ``payload_fraction`` (lo, hi) of the
    unladen gross mass (:func:`roadpipe.physics.vehicle.assemble_lpp`), ``gain``: its
    accelerometers' gain error (one sensor per physical vehicle)."""

    vehicle_id: str
    sheet: str
    models: str | None
    share: float
    speed_kmh: tuple[float, float]
    payload_fraction: tuple[float, float] = (0.0, 0.0)
    gain: float = 1.0


#: The example fleet: the haul truck loaded and empty (payload_fraction ~1.0 / 0.0 of the
#: unladen gross mass, 83 t: its rated payload), the survey example's car and bus. The van
#: (uncalibrated) appears only as a bad input.
DEFAULT_VEHICLES = (
    VehicleSpec("truck_loaded", "truck", "results/survey_truck/models", 0.25, (25.0, 50.0),
                (0.9, 1.0), 0.98),
    VehicleSpec("truck_empty", "truck", "results/survey_truck/models", 0.25, (30.0, 55.0),
                (0.0, 0.02), 0.98),
    VehicleSpec("car", "car", "results/survey/models", 0.3, (40.0, 90.0), (0.0, 0.3), 1.03),
    VehicleSpec("bus", "bus", "results/survey_bus/models", 0.2, (20.0, 50.0), (0.0, 0.4), 1.0),
)
#: The uncalibrated vehicle of the bad inputs (not in vehicles.yaml).
VAN = VehicleSpec("van", "van", None, 0.0, (40.0, 80.0), (0.0, 0.3), 1.05)


@dataclass(frozen=True)
class FleetSpec:
    """Everything a simulated fleet is made from (units in the names).

    Network: ``network_rows`` x ``network_cols`` nodes ``network_spacing_m`` apart
    (:func:`roadpipe.fleet.simulate.simulate_network`, ~120 km at the default), seeded by
    ``network_seed``; link profiles by ``profile_seed`` at ``dx_m``. Calendar: ``days`` from
    ``start_date`` (ISO), ``passes_per_day`` each, started between ``day_start_h`` and
    ``day_end_h`` UTC (one slot each, in order: no two passes of a day overlap). A pass: a
    vehicle by share, length uniform in ``pass_length_m``, GPS fixes at ``gps_rate_hz`` with
    ``gps_noise_m`` per axis, the IMU at ``log_rate_hz``, noise ``noise_to_signal`` (lo, hi) x
    each channel's rms, distance-scale error ~ N(0, ``distance_scale_sd``), GPS speed noise
    ``gps_speed_noise_kmh`` (sd). Deterioration (:func:`planted_changes`):
    ``roughened_segments`` 100 m segments x ``roughening_factor`` (tapered over ``taper_m``)
    from ``roughening_day`` on, ``potholes`` of depth ``pothole_depth_m`` and width
    ``pothole_width_m`` appearing on days spread over the period. ``bad_inputs``: the bad
    inputs of :func:`bad_inputs`. ``file_format``: "nc" or "csv". ``seed``: the passes'."""

    network_rows: int = 9
    network_cols: int = 9
    network_spacing_m: float = 1000.0
    network_seed: int = 0
    profile_seed: int = 0
    dx_m: float = 0.25
    start_date: str = "2027-01-04"
    days: int = 3
    passes_per_day: int = 20
    day_start_h: float = 6.0
    day_end_h: float = 18.0
    vehicles: tuple[VehicleSpec, ...] = DEFAULT_VEHICLES
    pass_length_m: tuple[float, float] = (2000.0, 3000.0)
    gps_rate_hz: float = 1.0
    gps_noise_m: float = 5.0
    gps_speed_noise_kmh: float = 0.1
    log_rate_hz: float = 200.0
    noise_to_signal: tuple[float, float] = (0.0, 0.05)
    distance_scale_sd: float = 0.003
    roughened_segments: int = 10
    roughening_factor: float = 1.2
    roughening_day: int | None = None
    taper_m: float = 5.0
    potholes: int = 10
    pothole_depth_m: tuple[float, float] = (0.03, 0.06)
    pothole_width_m: tuple[float, float] = (0.5, 1.5)
    bad_inputs: bool = True
    file_format: str = "nc"
    seed: int = 0

    def date(self, day: int) -> dt.date:
        """The calendar date of day index ``day`` (0 = ``start_date``)."""
        return dt.date.fromisoformat(self.start_date) + dt.timedelta(days=int(day))

    def to_dict(self) -> dict:
        """The spec as plain YAML-able data (tuples as lists)."""
        return _plain(asdict(self))


def _plain(x):
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def spec_from_dict(d: dict) -> FleetSpec:
    """A :class:`FleetSpec` from :meth:`FleetSpec.to_dict`'s data; an unknown key fails."""
    d = dict(d)
    if "vehicles" in d:
        d["vehicles"] = tuple(VehicleSpec(**{k: tuple(v) if isinstance(v, list) else v
                                             for k, v in vs.items()}) for vs in d["vehicles"])
    d = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    return FleetSpec(**d)


# --------------------------------------------------------------------------- the world
def network_of(spec: FleetSpec) -> Network:
    """The spec's road network."""
    return simulate.simulate_network(rows=spec.network_rows, cols=spec.network_cols,
                                     spacing_m=spec.network_spacing_m, seed=spec.network_seed)


def base_profiles(spec: FleetSpec, network: Network) -> dict:
    """The links' true profiles before any change (classes mixed,
    :func:`roadpipe.fleet.passes.link_profiles`)."""
    return passes.link_profiles(network, seed=spec.profile_seed, dx_m=spec.dx_m)


@dataclass(frozen=True)
class Change:
    """A planted change: ``kind`` "roughening" (the profile x ``factor`` over ``start_m`` to
    ``end_m`` [m] of ``link``, ramped from 1 over ``taper_m`` [m] outside both ends) or
    "pothole" (a half-sine of ``depth_m`` [m] and width ``end_m - start_m`` [m] from
    ``start_m``), active from ``date`` (ISO) on."""

    kind: str
    link: str
    start_m: float
    end_m: float
    date: str
    factor: float = 1.0
    depth_m: float = 0.0
    taper_m: float = 0.0


def planted_changes(spec: FleetSpec, network: Network) -> list[Change]:
    """The spec's deterioration plan, seeded (spec seed, 5150).

    Roughening: ``roughened_segments`` distinct links of >= 300 m, on each one interior 100 m
    segment (segment k covers k x 100 to (k+1) x 100 m from the link's first vertex, so it is
    one of the segments :func:`true_segment_iri` scores), from ``roughening_day`` (default:
    a third into the period). Potholes: on other links, >= 20 m from a link's end, appearing
    on days spread evenly over the period (the first on day 1: before it the road is whole).
    """
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, 5150]))
    ids = sorted(network.links, key=lambda i: int(i[1:]) if i[1:].isdigit() else i)
    long_ = [i for i in ids if network.links[i].length_m >= 300.0]
    n_r = min(spec.roughened_segments, len(long_))
    chosen = list(rng.choice(long_, size=n_r, replace=False)) if n_r else []
    day_r = spec.roughening_day if spec.roughening_day is not None else max(1, spec.days // 3)
    out = []
    for link in chosen:
        n_seg = int(network.links[link].length_m // 100.0)
        k = int(rng.integers(1, n_seg - 1)) if n_seg >= 3 else 0
        out.append(Change("roughening", str(link), 100.0 * k, 100.0 * (k + 1),
                          spec.date(min(day_r, spec.days - 1)).isoformat(),
                          factor=spec.roughening_factor, taper_m=spec.taper_m))
    others = [i for i in ids if i not in chosen and network.links[i].length_m >= 100.0] or ids
    for j in range(spec.potholes):
        link = str(others[int(rng.integers(len(others)))])
        L = network.links[link].length_m
        w = float(rng.uniform(*spec.pothole_width_m))
        s0 = float(rng.uniform(min(20.0, L / 3), max(L - 20.0 - w, L / 3)))
        day = 1 + (j * max(spec.days - 1, 1)) // max(spec.potholes, 1)
        out.append(Change("pothole", link, round(s0, 3), round(s0 + w, 3),
                          spec.date(min(day, spec.days - 1)).isoformat(),
                          depth_m=round(float(rng.uniform(*spec.pothole_depth_m)), 4)))
    return out


def _taper(s, start_m, end_m, taper_m):
    """1 over [start, end], a raised-cosine ramp to 0 over ``taper_m`` outside, 0 beyond."""
    s = np.asarray(s, float)
    w = ((s >= start_m) & (s <= end_m)).astype(float)
    if taper_m > 0:
        for lo, hi, rising in ((start_m - taper_m, start_m, True), (end_m, end_m + taper_m, False)):
            sel = (s > lo) & (s < hi)
            u = (s[sel] - lo) / taper_m
            w[sel] = 0.5 - 0.5 * np.cos(np.pi * (u if rising else 1 - u))
    return w


def profiles_at(base: dict, changes: list[Change], date) -> dict:
    """The links' profiles on ``date`` (ISO str or date): ``base`` with every change whose
    date is on or before it applied (roughening multiplies, a pothole adds). Links without
    an active change are ``base``'s own objects."""
    day = dt.date.fromisoformat(str(date))
    out = dict(base)
    for link in sorted({c.link for c in changes}):
        active = [c for c in changes if c.link == link and dt.date.fromisoformat(c.date) <= day]
        if not active:
            continue
        lp = base[link]
        z = lp.elevation_m.copy()
        for c in active:
            if c.kind == "roughening":
                z = z * (1.0 + (c.factor - 1.0) * _taper(lp.station_m, c.start_m, c.end_m,
                                                          c.taper_m))
        for c in active:
            if c.kind == "pothole":
                z = z + road.pothole(lp.station_m, c.start_m, c.end_m - c.start_m, -c.depth_m)
        out[link] = passes.LinkProfile(lp.station_m, z, lp.iso_class, lp.gd_n0_m3, lp.length_m)
    return out


def true_segment_iri(spec: FleetSpec, date, segment_m: float = 100.0, network=None,
                     base=None) -> list[dict]:
    """The true IRI [m/km] of every whole ``segment_m`` [m] segment of every link on ``date``:
    rows ``link``, ``segment``, ``start_m``, ``end_m``, ``iri_m_per_km``, ``iso_class``.

    The profile of :func:`profiles_at` on the link's grid from station 0 at ``dx_m``, IRI per
    segment as the fusion computes it (:func:`roadpipe.fleet.fusion.segment_iri`, one
    Golden-Car run over the link). ``network``/``base`` may be passed to save rebuilding."""
    network = network_of(spec) if network is None else network
    base = base_profiles(spec, network) if base is None else base
    prof = profiles_at(base, planted_changes(spec, network), date)
    rows = []
    for link_id, link in network.links.items():
        grid = np.arange(0.0, link.length_m + 0.5 * spec.dx_m, spec.dx_m)
        iri = fusion.segment_iri(prof[link_id].at(grid), spec.dx_m, segment_m)
        for k, v in enumerate(iri):
            rows.append({"link": link_id, "segment": k, "start_m": k * segment_m,
                         "end_m": (k + 1) * segment_m, "iri_m_per_km": float(v),
                         "iso_class": prof[link_id].iso_class})
    return rows


def true_pass_road(spec: FleetSpec, row: dict, network=None, base=None):
    """The road a pass drove (:class:`roadpipe.fleet.passes.RoadUnderPass`, from its first
    fix), from its truth row (truth/passes/<date>.csv: route, start link/direction/station,
    length) and the profiles of its date."""
    network = network_of(spec) if network is None else network
    base = base_profiles(spec, network) if base is None else base
    prof = profiles_at(base, planted_changes(spec, network), row["date"])
    route = [(r[:-1], 1 if r[-1] == "+" else -1) for r in str(row["route"]).split(";")]
    start = passes.pass_start_m(network, str(row["start_link"]), int(row["start_direction"]),
                                float(row["start_station_m"]))
    return passes.road_under_pass(prof, network, route, start, float(row["length_m"]),
                                  dx_m=spec.dx_m)


# --------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class PassPlan:
    """One pass as planned: ``day`` index, ``index`` in the day, ``pass_id``,
    ``vehicle`` (a :class:`VehicleSpec`), ``seed`` of its own stream, ``bad`` (a bad-input
    kind or ""), ``copy_of`` (a duplicate's source pass id)."""

    day: int
    index: int
    pass_id: str
    vehicle: VehicleSpec
    seed: int
    bad: str = ""
    copy_of: str = ""


#: Bad inputs (kind: what it is), as bad_inputs.csv describes them.
BAD_KINDS = {
    "gps_jump": "a 300 m GPS jump for 20 s in the middle third of the pass",
    "off_network": "every fix moved east beyond the network: >= 2 km from any link",
    "duplicate": "a byte copy of another pass of the same day under another pass id",
    "uncalibrated": "vehicle 'van': not in vehicles.yaml (no models)",
    "truncated": "the file cut half way (corrupt day)",
    "garbage": "the file's bytes replaced by random bytes (corrupt day)",
}


def _bad_day(spec: FleetSpec) -> int:
    """The day of the pass-level bad inputs (the first)."""
    return 0


def corrupt_day(spec: FleetSpec) -> int | None:
    """The corrupt day's index (the middle day; None without bad inputs or with one day)."""
    if not spec.bad_inputs or spec.days < 2:
        return None
    return spec.days // 2


def day_plan(spec: FleetSpec, day: int) -> list[PassPlan]:
    """The passes of day ``day``: vehicles drawn by share from the day's own stream (spec
    seed, 1, day); on the bad-input day passes 0-2 are the GPS jump, the drive off the
    network and the van, and one more pass id is a duplicate of the last pass."""
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, 1, int(day)]))
    shares = np.array([v.share for v in spec.vehicles], float)
    picks = rng.choice(len(spec.vehicles), size=spec.passes_per_day, p=shares / shares.sum())
    date = spec.date(day)
    out = []
    for k in range(spec.passes_per_day):
        seed = int(np.random.SeedSequence([spec.seed, 2, int(day), k]).generate_state(1)[0])
        out.append(PassPlan(day, k, f"p{date:%Y%m%d}_{k:04d}", spec.vehicles[picks[k]], seed))
    if spec.bad_inputs and day == _bad_day(spec):
        kinds = ["gps_jump", "off_network", "uncalibrated"]
        for k, kind in enumerate(kinds[:len(out)]):
            vs = VAN if kind == "uncalibrated" else out[k].vehicle
            out[k] = replace(out[k], bad=kind, vehicle=vs)
        if out:
            src = out[-1]
            out.append(replace(src, index=len(out), pass_id=f"p{date:%Y%m%d}_{len(out):04d}",
                               bad="duplicate", copy_of=src.pass_id))
    if day == corrupt_day(spec):
        out = [replace(p, bad="truncated" if p.index % 2 == 0 else "garbage") for p in out]
    return out


def bad_inputs(spec: FleetSpec) -> list[dict]:
    """Every bad input of the spec: rows ``date``, ``vehicle``, ``pass_id``, ``file``,
    ``kind``, ``what``."""
    if not spec.bad_inputs:
        return []
    days = sorted({_bad_day(spec), *([corrupt_day(spec)] if corrupt_day(spec) is not None
                                      else [])})
    rows = []
    for d in days:
        for p in day_plan(spec, d):
            if p.bad:
                what = BAD_KINDS[p.bad] + (f" ({p.copy_of})" if p.copy_of else "")
                rows.append({"date": spec.date(d).isoformat(), "vehicle": p.vehicle.vehicle_id,
                             "pass_id": p.pass_id, "file": pass_file(spec, p), "kind": p.bad,
                             "what": what})
    return rows


def pass_file(spec: FleetSpec, p: PassPlan) -> str:
    """A pass's logger file, relative to the output directory."""
    return f"drives/{spec.date(p.day).isoformat()}/{p.vehicle.vehicle_id}/{p.pass_id}." \
           f"{spec.file_format}"


# --------------------------------------------------------------------------- one pass
def simulate_logged_pass(spec: FleetSpec, p: PassPlan, network: Network, profiles: dict,
                         true_vehicles: dict) -> tuple[dict, dict]:
    """One pass simulated as its logger records it: ``(columns, truth row)``.

    The pass's stream (``p.seed``) draws its speed, length, payload, noise and distance-scale
    error; :func:`roadpipe.fleet.simulate.simulate_pass` gives its route and fixes (a GPS
    jump for a "gps_jump" pass); the road under it (``profiles``: those of its date,
    :func:`profiles_at`) is driven from ``LEAD_M`` before the first fix
    (:func:`roadpipe.physics.vehicle.simulate_drive` at the constant speed) and logged from the
    first fix to the last: time UTC epoch seconds from the pass's slot in the day, the
    accelerations x the vehicle's gain + noise, speed and lat/lon on the rows nearest each fix.
    """
    vs = p.vehicle
    rng = np.random.default_rng(p.seed)
    speed = float(rng.uniform(*vs.speed_kmh))
    length = float(rng.uniform(*spec.pass_length_m))
    payload = float(rng.uniform(*vs.payload_fraction))
    noise = float(rng.uniform(*spec.noise_to_signal))
    scale_err = float(rng.normal(0.0, spec.distance_scale_sd))
    slot_s = 3600.0 * (spec.day_end_h - spec.day_start_h) / spec.passes_per_day
    start_s = 3600.0 * spec.day_start_h + slot_s * (p.index % spec.passes_per_day) \
        + float(rng.uniform(0.0, 0.3 * slot_s))
    start_s = round(start_s, 3)   # on the millisecond: every sample's time is exact
    jump = p.bad == "gps_jump"
    sp = simulate.simulate_pass(network, seed=int(rng.integers(2 ** 31)), length_m=length,
                                speed_kmh=speed, rate_hz=spec.gps_rate_hz,
                                noise_m=spec.gps_noise_m, jump_m=300.0 if jump else 0.0,
                                jump_s=20.0)
    start = passes.pass_start_m(network, sp.link_id[0], int(sp.direction[0]), sp.station_m[0])
    v = speed / 3.6
    driven = v * sp.time_s[-1]
    rd = passes.road_under_pass(profiles, network, sp.route, start, driven, dx_m=spec.dx_m,
                                lead_m=LEAD_M)
    car = vehicle.assemble_lpp(true_vehicles[vs.sheet], payload_fraction=payload)
    x0 = rd.distance_m - rd.distance_m[0]
    sim = vehicle.simulate_drive(x0, rd.elevation_m, car, np.full(x0.size, speed),
                                 log_rate_hz=spec.log_rate_hz, internal_rate_hz=2000.0,
                                 antialias="zero_phase")
    t_sim = np.asarray(sim["time_s"], float)
    t_lead = LEAD_M / v
    keep = (t_sim >= t_lead - 0.5 / spec.log_rate_hz) & (t_sim <= t_lead + sp.time_s[-1]
                                                          + 0.5 / spec.log_rate_hz)
    t_rel = t_sim[keep] - t_sim[keep][0]
    epoch0 = dt.datetime.combine(spec.date(p.day), dt.time(), dt.timezone.utc).timestamp()
    cols = {"time_s": epoch0 + start_s + t_rel}
    for name in ("accel_sprung_mps2", "accel_front_axle_mps2"):
        a = np.asarray(sim[name], float)[keep] * vs.gain
        cols[name] = a + rng.standard_normal(a.size) * float(np.std(a)) * noise
    fix_rows = np.clip(np.rint((sp.time_s + t_lead - t_sim[keep][0]) * spec.log_rate_hz)
                       .astype(int), 0, t_rel.size - 1)
    lat, lon = sp.lat_deg, sp.lon_deg
    if p.bad == "off_network":
        x, y = network.to_local(lat, lon)
        bounds = np.array([link.geometry.bounds for link in network.links.values()])
        width = bounds[:, 2].max() - bounds[:, 0].min()   # every fix lands >= 2 km east of all
        lat, lon = network.to_wgs84(x + width + 2000.0, y)
    n = t_rel.size
    for name, vals in (("speed_kmh", speed * (1 + scale_err)
                        + rng.normal(0.0, spec.gps_speed_noise_kmh, fix_rows.size)),
                       ("lat", lat), ("lon", lon)):
        col = np.full(n, np.nan)
        col[fix_rows] = vals
        cols[name] = col
    cols["speed_kmh"] = np.maximum(cols["speed_kmh"], 0.0)
    route = ";".join(f"{i}{'+' if d > 0 else '-'}" for i, d in sp.route)
    truth = {"pass_id": p.pass_id, "date": spec.date(p.day).isoformat(),
             "vehicle": vs.vehicle_id, "file": pass_file(spec, p),
             "start_utc": dt.datetime.fromtimestamp(cols["time_s"][0], dt.timezone.utc)
             .isoformat(timespec="milliseconds"),
             "duration_s": round(float(t_rel[-1]), 3), "speed_kmh": round(speed, 4),
             "length_m": round(float(driven), 3), "payload_fraction": round(payload, 4),
             "noise_to_signal": round(noise, 5), "distance_scale_error": round(scale_err, 6),
             "gain": vs.gain, "start_link": str(sp.link_id[0]),
             "start_direction": int(sp.direction[0]),
             "start_station_m": round(float(sp.station_m[0]), 3), "route": route,
             "bad": p.bad, "copy_of": p.copy_of}
    return cols, truth


#: netCDF attributes of the logger variables (units as read_logger recognises them).
_ATTRS = {"time_s": ("microseconds since 1970-01-01 00:00:00", "UTC time"),
          "accel_sprung_mps2": ("m/s2", "body vertical acceleration, gravity removed"),
          "accel_front_axle_mps2": ("m/s2", "front axle vertical acceleration, gravity removed"),
          "speed_kmh": ("km/h", "GPS speed (NaN between fixes)"),
          "lat": ("degrees_north", "GPS latitude, WGS84 (NaN between fixes)"),
          "lon": ("degrees_east", "GPS longitude, WGS84 (NaN between fixes)")}


def logger_bytes(cols: dict, file_format: str, title: str = "") -> bytes:
    """A pass's logger file as bytes: netCDF4/HDF5 (time int64 microseconds since the epoch,
    CF units, which xarray decodes as datetimes; accelerations and speed float32, lat/lon
    float64; zlib level 4 with shuffle) or CSV (header row; time ISO-8601 UTC to the
    millisecond; empty cells between fixes; accelerations 5 significant digits, lat/lon 7
    decimals). ``cols["time_s"]``: UTC epoch seconds [s]."""
    if file_format == "nc":
        import h5netcdf   # noqa: PLC0415 -- only the netCDF writer needs it

        buf = _io.BytesIO()
        with h5netcdf.File(buf, "w", track_order=True) as f:
            f.dimensions = {"time": len(cols["time_s"])}
            f.attrs["title"] = title
            f.attrs["Conventions"] = "roadpipe logger (roadpipe.reconstruction.logger.read_logger)"
            for name, values in cols.items():
                dtype = "f8" if name in ("lat", "lon") else "f4"
                if name == "time_s":
                    dtype, values = "i8", epoch_microseconds(values)
                var = f.create_variable(name, ("time",), dtype, data=np.asarray(values, dtype),
                                        compression="gzip", compression_opts=4, shuffle=True,
                                        fillvalue=np.nan if name in ("speed_kmh", "lat", "lon")
                                        else None)
                var.attrs["units"], var.attrs["long_name"] = _ATTRS[name]
        return buf.getvalue()
    if file_format == "csv":
        fmts = {"accel_sprung_mps2": "{:.5g}",
                "accel_front_axle_mps2": "{:.5g}", "speed_kmh": "{:.3f}", "lat": "{:.7f}",
                "lon": "{:.7f}"}
        out = _io.StringIO()
        out.write(",".join(cols) + "\n")
        arrays = [np.asarray(v, float) for v in cols.values()]
        fs = [fmts[n] for n in list(cols)[1:]]
        stamps = iso_stamps(cols["time_s"])
        for stamp, *row in zip(stamps, *arrays[1:]):
            out.write(",".join([stamp, *("" if math.isnan(v) else f.format(v)
                                         for v, f in zip(row, fs))]) + "\n")
        return out.getvalue().encode()
    raise InputError(f"fleet: file_format must be one of {FORMATS}, got {file_format!r}")


def epoch_microseconds(time_s) -> np.ndarray:
    """UTC epoch seconds [s] (float) as whole microseconds (int64), the netCDF time's
    encoding: exact steps (float64 epoch seconds resolve only 0.24 us, and their steps at
    200 Hz read as 199.995 Hz)."""
    return np.rint(np.asarray(time_s, float) * 1e6).astype(np.int64)


def iso_stamps(time_s) -> list[str]:
    """UTC epoch seconds [s] as ISO-8601 stamps to the millisecond with "Z" (the CSV's time
    column)."""
    us = epoch_microseconds(time_s)
    ms = (us + 500) // 1000
    base = dt.datetime(1970, 1, 1)
    return [(base + dt.timedelta(milliseconds=int(m))).isoformat(timespec="milliseconds")
            + "Z" for m in ms]


def corrupt_bytes(data: bytes, kind: str, seed: int) -> bytes:
    """A corrupt day's file: ``kind`` "truncated" (the first half of ``data``) or "garbage"
    (as many seeded random bytes)."""
    if kind == "truncated":
        return data[: len(data) // 2]
    return np.random.default_rng(seed).integers(0, 256, len(data), dtype=np.uint8).tobytes()


# --------------------------------------------------------------------------- writing
_WORLD: dict = {}


def _init_world(spec: FleetSpec, true_vehicles: dict) -> None:
    """Build (once per process) the network and base profiles a worker simulates on."""
    if _WORLD.get("spec") != spec:
        net = network_of(spec)
        _WORLD.update(spec=spec, network=net, base=base_profiles(spec, net),
                      changes=planted_changes(spec, net), at={}, vehicles=true_vehicles)


def _write_pass(out_dir: str, p: PassPlan) -> dict:
    """Simulate pass ``p`` in this process's world and write its file; its truth row."""
    spec = _WORLD["spec"]
    date = spec.date(p.day).isoformat()
    if date not in _WORLD["at"]:
        _WORLD["at"] = {date: profiles_at(_WORLD["base"], _WORLD["changes"], date)}
    cols, truth = simulate_logged_pass(spec, p, _WORLD["network"], _WORLD["at"][date],
                                       _WORLD["vehicles"])
    data = logger_bytes(cols, spec.file_format, title=f"{p.pass_id} {p.vehicle.vehicle_id}")
    if p.bad in ("truncated", "garbage"):
        data = corrupt_bytes(data, p.bad, p.seed)
    _write_bytes(Path(out_dir) / pass_file(spec, p), data)
    return truth


def _write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (parents made)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)


def _csv_bytes(rows: list[dict], fields: list[str]) -> bytes:
    out = _io.StringIO()
    w = csv.DictWriter(out, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return out.getvalue().encode()


PASS_FIELDS = ["pass_id", "date", "vehicle", "file", "start_utc", "duration_s", "speed_kmh",
               "length_m", "payload_fraction", "noise_to_signal", "distance_scale_error",
               "gain", "start_link", "start_direction", "start_station_m", "route", "bad",
               "copy_of"]
CHANGE_FIELDS = ["kind", "link", "start_m", "end_m", "date", "factor", "depth_m", "taper_m"]


def write_static(spec: FleetSpec, out_dir, true_vehicles: dict) -> None:
    """The files that depend on the spec alone: network.geojson, vehicles.yaml,
    truth/spec.yaml, truth/changes.csv, truth/bad_inputs.csv (rewritten identically)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    net = network_of(spec)
    if not (out / "network.geojson").exists():
        write_network(net, out / "network.geojson")
    models = {v.vehicle_id: {"models": str(Path(v.models).resolve())}
              for v in spec.vehicles if v.models}
    _write_bytes(out / "vehicles.yaml",
                 yaml.safe_dump({"vehicles": models}, sort_keys=False).encode())
    sheets = {k: true_vehicles[k] for k in sorted({v.sheet for v in (*spec.vehicles, VAN)})
              if k in true_vehicles}
    _write_bytes(out / "truth" / "spec.yaml",
                 yaml.safe_dump({"spec": spec.to_dict(), "true_vehicles": _plain(sheets)},
                                sort_keys=False).encode())
    _write_bytes(out / "truth" / "changes.csv",
                 _csv_bytes([asdict(c) for c in planted_changes(spec, net)], CHANGE_FIELDS))
    _write_bytes(out / "truth" / "bad_inputs.csv",
                 _csv_bytes(bad_inputs(spec), ["date", "vehicle", "pass_id", "file", "kind",
                                               "what"]))


def write_fleet(spec: FleetSpec, out_dir, true_vehicles: dict, days=None, jobs: int = 1,
                progress=None) -> list[Path]:
    """Write the fleet of ``spec`` under ``out_dir`` (layout: module docstring); returns the
    per-day truth files written.

    ``true_vehicles``: {sheet key: vehicle parameters} for every :attr:`VehicleSpec.sheet`
    (and "van" with bad inputs). ``days``: day indices to write (default all); each day is
    written whole (its passes, then its duplicate, then truth/passes/<date>.csv), so a day
    written alone is byte-identical to the same day written with the others. ``jobs`` > 1
    simulates passes in that many processes; ``progress``: a callable run after each pass
    (e.g. a tqdm bar's ``update``). A directory already holding another spec's fleet is
    refused (days of two specs would mix). vehicles.yaml names each models directory
    resolved against the current directory.
    """
    if spec.file_format not in FORMATS:
        raise InputError(f"fleet: file_format must be one of {FORMATS}, got "
                         f"{spec.file_format!r}")
    need = {v.sheet for v in spec.vehicles} | ({VAN.sheet} if spec.bad_inputs else set())
    missing = sorted(need - set(true_vehicles))
    if missing:
        raise InputError(f"fleet: no true vehicle parameters for {', '.join(missing)}")
    days = list(range(spec.days)) if days is None else sorted({int(d) for d in days})
    bad_days = [d for d in days if not 0 <= d < spec.days]
    if bad_days:
        raise InputError(f"fleet: day(s) {bad_days} outside 0-{spec.days - 1}")
    out = Path(out_dir)
    if (out / "truth" / "spec.yaml").is_file() and read_spec(out) != spec:
        raise InputError(f"fleet: {out} holds a fleet of another spec (truth/spec.yaml); "
                         "write to another directory")
    write_static(spec, out, true_vehicles)
    written = []
    pool = None
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor   # noqa: PLC0415

        pool = ProcessPoolExecutor(jobs, initializer=_init_world,
                                   initargs=(spec, true_vehicles))
    else:
        _init_world(spec, true_vehicles)
    try:
        for d in days:
            plan = day_plan(spec, d)
            todo = [p for p in plan if not p.copy_of]
            if pool is None:
                rows = []
                for p in todo:
                    rows.append(_write_pass(str(out), p))
                    if progress:
                        progress()
            else:
                futs = [pool.submit(_write_pass, str(out), p) for p in todo]
                rows = []
                for f in futs:
                    rows.append(f.result())
                    if progress:
                        progress()
            by_id = {r["pass_id"]: r for r in rows}
            for p in plan:
                if p.copy_of:
                    src = next(q for q in plan if q.pass_id == p.copy_of)
                    dst = out / pass_file(spec, p)
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(out / pass_file(spec, src), dst)
                    rows.append({**by_id[p.copy_of], "pass_id": p.pass_id,
                                 "file": pass_file(spec, p), "bad": p.bad,
                                 "copy_of": p.copy_of})
            path = out / "truth" / "passes" / f"{spec.date(d).isoformat()}.csv"
            _write_bytes(path, _csv_bytes(rows, PASS_FIELDS))
            written.append(path)
    finally:
        if pool is not None:
            pool.shutdown()
    return written


def read_spec(out_dir) -> FleetSpec:
    """The :class:`FleetSpec` a fleet directory was written from (truth/spec.yaml)."""
    with open(Path(out_dir) / "truth" / "spec.yaml", encoding="utf-8") as fh:
        return spec_from_dict(yaml.safe_load(fh)["spec"])
