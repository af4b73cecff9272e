"""The road under a fleet's wheels: a true profile per link, the profile a simulated pass drives
over (the links' profiles laid end to end along its route), and each pass's profile cut per link
by its matched stationing.

* :func:`link_profiles` — a seeded ISO 8608 profile per link, class drawn per link (mixed).
* :func:`road_under_pass` — the elevation along a :class:`~roadpipe.fleet.simulate.SimulatedPass`
  route, from where it starts, reversed on a link driven against its direction; with the true
  link and station of every sample.
* :func:`link_stationing` — from a pass's drive distance at its GPS fixes and the fixes' matched
  (link, direction, station), the map drive distance -> link station per run of fixes on a link.
* :func:`cut_by_link` — a pass's profile (on its drive distance) cut into one
  :class:`PassPiece` per link run, on the link's own stationing.

Elevations [m], distances and stations [m]. Every link's profile is 0 at both ends (its linear
trend removed: a wave longer than the link, invisible to IRI and to the accelerations), so the
road is continuous at every node, whichever links a route joins there. Between samples a
profile is a cubic spline: linear interpolation would low-pass the road a vehicle drives (and
a pass's profile put on a link's grid) by up to 30 % at 1 m wavelength.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.interpolate import CubicSpline

from roadpipe.fleet.network import Network
from roadpipe.io import InputError
from roadpipe.physics import road

#: Default mix of ISO 8608 classes drawn per link (class: probability).
CLASS_MIX = {"A": 0.35, "B": 0.35, "C": 0.2, "D": 0.1}


@dataclass(frozen=True)
class LinkProfile:
    """One link's true profile: ``station_m`` [m] every dx from 0 at its first vertex to its
    length (the last sample at most one dx beyond it), ``elevation_m`` [m] (0 at station 0 and
    at the link's length), the ISO 8608 ``iso_class`` and ``gd_n0_m3`` [m^3] it was drawn at,
    and the link's length ``_length_m`` [m]."""

    station_m: np.ndarray
    elevation_m: np.ndarray
    iso_class: str
    gd_n0_m3: float
    _length_m: float

    @property
    def dx_m(self) -> float:
        """Sample spacing [m]."""
        return float(self.station_m[1] - self.station_m[0])

    @cached_property
    def _spline(self):
        return CubicSpline(self.station_m, self.elevation_m)

    def at(self, station_m) -> np.ndarray:
        """Elevation [m] at stations [m]: the samples themselves on the grid, a cubic spline
        between them (linear interpolation would low-pass the short waves by up to 30 % at
        1 m wavelength, and so the IRI), 0 before station 0 and beyond the link's end."""
        s = np.asarray(station_m, float)
        out = np.where((s >= 0) & (s <= self.length_m), self._spline(np.clip(s, 0, None)), 0.0)
        return out

    @property
    def length_m(self) -> float:
        """The link's length [m] (the last sample lies at or up to one sample beyond it)."""
        return float(self._length_m)


def link_profiles(network: Network, seed: int = 0, dx_m: float = 0.25,
                  class_mix: dict | None = None) -> dict[str, LinkProfile]:
    """A true road profile for every link of ``network``.

    Per link (in the network's order, one seeded stream): an ISO 8608 class drawn from
    ``class_mix`` (default :data:`CLASS_MIX`), Gd(n0) uniform in log between the class's
    bounds, a random-phase profile (:func:`roadpipe.physics.road.synthesize_profile`, its
    default band 0.01-2 cycles/m) over the link's length at ``dx_m`` [m], its straight line
    between the end values removed (0 at both ends).
    """
    mix = CLASS_MIX if class_mix is None else class_mix
    classes, weights = list(mix), np.asarray(list(mix.values()), float)
    if not classes or np.any(weights < 0) or weights.sum() <= 0:
        raise InputError(f"link_profiles: class_mix needs positive weights, got {mix}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 8608]))
    out = {}
    for link_id, link in network.links.items():
        c = classes[rng.choice(len(classes), p=weights / weights.sum())]
        lo, hi = road.gd_n0(c, "lower"), road.gd_n0(c, "upper")
        gd = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        L = link.length_m
        n = max(8, int(np.ceil(L / dx_m - 1e-9)) + 1)
        _, z = road.synthesize_profile(n * dx_m, dx_m, gd, rng)
        s = np.arange(n) * dx_m
        spline = CubicSpline(s, z)
        z0, zl = float(z[0]), float(spline(L))
        z = z - (z0 + (zl - z0) * s / L)
        out[link_id] = LinkProfile(s, z, c, gd, float(L))
    return out


@dataclass(frozen=True)
class RoadUnderPass:
    """The road a pass drives over: ``distance_m`` [m] from the pass's start, ``elevation_m``
    [m], and per sample the true ``link_id``, ``direction`` (+1/-1) and ``station_m`` [m]."""

    distance_m: np.ndarray
    elevation_m: np.ndarray
    link_id: np.ndarray
    direction: np.ndarray
    station_m: np.ndarray


def road_under_pass(profiles: dict[str, LinkProfile], network: Network, route, start_m: float,
                    length_m: float, dx_m: float = 0.25, lead_m: float = 0.0) -> RoadUnderPass:
    """The elevation along ``route`` ((link id, direction) pairs, as
    :attr:`~roadpipe.fleet.simulate.SimulatedPass.route`) from ``start_m`` [m] along its first
    link (counted in the direction of travel) for ``length_m`` [m], every ``dx_m`` [m].

    A link driven against its direction (-1) is read from its last station back. ``lead_m``
    [m] of road before the start (for a vehicle simulation's run-in) are included at negative
    distances: the first link's profile before ``start_m``, 0 beyond its end.
    """
    route = list(route)
    if not route:
        raise InputError("road_under_pass: the route is empty")
    missing = [i for i, _ in route if i not in profiles]
    if missing:
        raise InputError(f"road_under_pass: no profile for link {missing[0]!r}")
    lengths = np.array([network.links[i].length_m for i, _ in route])
    begin = np.concatenate([[0.0], np.cumsum(lengths)])
    if start_m + length_m > begin[-1] + 1e-6:
        raise InputError(f"road_under_pass: the route is {begin[-1] - start_m:.1f} m from the "
                         f"start, shorter than {length_m:g} m")
    d = np.arange(-lead_m, length_m + 0.5 * dx_m, dx_m)
    s = start_m + d
    k = np.clip(np.searchsorted(begin, s, side="right") - 1, 0, len(route) - 1)
    along = s - begin[k]
    dirs = np.array([route[j][1] for j in k], np.int8)
    station = np.where(dirs > 0, along, lengths[k] - along)
    z = np.empty_like(s)
    for j in np.unique(k):
        sel = k == j
        z[sel] = profiles[route[j][0]].at(station[sel])
    ids = np.array([route[j][0] for j in k], dtype=object)
    return RoadUnderPass(d, z, ids, dirs, station)


def pass_start_m(network: Network, link_id: str, direction: int, station_m: float) -> float:
    """Where a pass starts along its first link [m], counted in its direction of travel, from
    its first (true) link, direction and station [m]."""
    return float(station_m) if direction > 0 else network.links[link_id].length_m - float(station_m)


@dataclass(frozen=True)
class LinkRun:
    """A pass's run of fixes on one link: ``link_id``, ``direction`` (+1/-1), and the straight
    line ``station = station0_m + direction * scale * (distance - distance0_m)`` fitted to the
    fixes (drive distance [m] -> link station [m]), over drive distances ``distance_lo_m`` to
    ``distance_hi_m``; ``fixes`` used, ``rms_m`` [m] of the fit's residuals."""

    link_id: str
    direction: int
    distance0_m: float
    station0_m: float
    scale: float
    distance_lo_m: float
    distance_hi_m: float
    fixes: int
    rms_m: float

    def station(self, distance_m) -> np.ndarray:
        """Link station [m] at drive distances [m]."""
        return self.station0_m + self.direction * self.scale * (np.asarray(distance_m, float)
                                                                - self.distance0_m)


def link_stationing(fix_distance_m, link_id, direction, station_m, link_length_m: dict,
                    min_fixes: int = 5) -> list[LinkRun]:
    """Runs of consecutive fixes on one link (same direction), each a :class:`LinkRun`.

    ``fix_distance_m`` [m]: the drive's distance at each GPS fix (its odometer / integrated
    speed); ``link_id``, ``direction``, ``station_m`` [m]: the fix's match
    (:func:`roadpipe.fleet.matching.match_track`). The map is a line of slope +-1 x the drive's
    distance (the distance scale is left at 1: a few metres of GPS error per fix cannot see a
    0.1 % scale over a link; registration estimates it from the profile) through the fixes'
    median offset, which keeps a multipath jump from moving it. The run covers the link from
    the first fix's station extended to the link's end where the neighbouring run is on the
    next link (the drive crossed the node between two fixes), limited to the link. Runs of
    fewer than ``min_fixes`` fixes are dropped.
    """
    d = np.asarray(fix_distance_m, float)
    ids = np.asarray(link_id, dtype=object)
    dirs = np.asarray(direction, int)
    st = np.asarray(station_m, float)
    if not d.shape == ids.shape == dirs.shape == st.shape:
        raise InputError(f"link_stationing: {d.size} distances but {ids.size} link ids, "
                         f"{dirs.size} directions, {st.size} stations")
    ok = (dirs != 0) & np.isfinite(st) & np.isfinite(d)
    runs, i, n = [], 0, d.size
    while i < n:
        if not ok[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and ok[j + 1] and ids[j + 1] == ids[i] and dirs[j + 1] == dirs[i]:
            j += 1
        if j - i + 1 >= min_fixes:
            sel = slice(i, j + 1)
            sign = int(dirs[i])
            offset = st[sel] - sign * d[sel]
            c = float(np.median(offset))
            resid = offset - c
            length = float(link_length_m[ids[i]])
            # the drive distances at which this line reaches the link's two ends
            ends = sorted(((0.0 - c) * sign, (length - c) * sign))
            lo = ends[0] if i > 0 and ok[i - 1] else max(ends[0], float(d[i]))
            hi = ends[1] if j + 1 < n and ok[j + 1] else min(ends[1], float(d[j]))
            runs.append(LinkRun(str(ids[i]), sign, 0.0, c, 1.0, float(lo), float(hi),
                                j - i + 1, float(np.sqrt(np.mean(resid ** 2)))))
        i = j + 1
    return runs


@dataclass(frozen=True)
class PassPiece:
    """A pass's profile over one link run: ``station_m`` [m] on the link by the GPS stationing
    (increasing: a piece driven against the link is reversed here), ``elevation_m`` [m], the
    run's ``direction``, ``link_id``, ``pass_id`` / ``vehicle_id`` it came from, and
    ``distance_m`` [m], the drive's own distance at each sample."""

    link_id: str
    direction: int
    station_m: np.ndarray
    elevation_m: np.ndarray
    pass_id: str
    vehicle_id: str
    distance_m: np.ndarray | None = None

    @property
    def span_m(self) -> float:
        """Length of link covered [m]."""
        return float(self.station_m[-1] - self.station_m[0]) if self.station_m.size else 0.0


def cut_by_link(distance_m, elevation_m, runs: list[LinkRun], pass_id: str,
                vehicle_id: str = "", margin_m: float = 0.0,
                min_span_m: float = 50.0) -> list[PassPiece]:
    """A pass's profile (``elevation_m`` [m] at drive ``distance_m`` [m], increasing) cut into
    one :class:`PassPiece` per run (:func:`link_stationing`), on the link's stationing.

    ``margin_m`` [m] is left off both ends of every piece (the stationing is uncertain by the
    GPS error there, and a reconstruction is weakest at a node where the road changes links).
    NaN elevations (masked stretches) are kept as NaN. Pieces shorter than ``min_span_m`` [m]
    are dropped.
    """
    x = np.asarray(distance_m, float)
    z = np.asarray(elevation_m, float)
    if x.shape != z.shape or x.size < 2:
        raise InputError("cut_by_link: distance and elevation need the same length >= 2")
    out = []
    for r in runs:
        sel = (x >= r.distance_lo_m + margin_m) & (x <= r.distance_hi_m - margin_m)
        if sel.sum() < 2:
            continue
        s, e, d = r.station(x[sel]), z[sel], x[sel]
        if r.direction < 0:
            s, e, d = s[::-1], e[::-1], d[::-1]
        piece = PassPiece(r.link_id, r.direction, s, e, pass_id, vehicle_id, d)
        if piece.span_m >= min_span_m:
            out.append(piece)
    return out


#: netCDF ``kind`` of a file of pass pieces (:func:`write_pieces`).
PIECES_KIND = "fleet_pass_pieces"


def write_pieces(pieces: list[PassPiece], path, parameters: dict | None = None, **attrs):
    """Write pass pieces to one netCDF file, atomically (:func:`read_pieces` reads it back).

    Ragged: the samples of every piece end to end along dimension ``sample``, piece ``k``'s at
    ``piece_start[k]`` for ``piece_samples[k]``; per piece its ``direction``, and its link,
    pass and vehicle ids in the attributes ``link_ids``, ``pass_ids``, ``vehicle_ids`` (JSON
    lists). ``parameters`` and ``attrs`` (scalars: the drive's file,
    date, ...) are recorded as :func:`roadpipe.io.provenance_attrs`.
    """
    import xarray as xr   # noqa: PLC0415 -- only the file stages need it

    from roadpipe.io import provenance_attrs, write_netcdf   # noqa: PLC0415

    sizes = np.array([p.station_m.size for p in pieces], np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64) if sizes.size else sizes

    def cat(name):
        vals = [np.asarray(getattr(p, name) if getattr(p, name) is not None
                           else np.full(p.station_m.size, np.nan), float) for p in pieces]
        return np.concatenate(vals) if vals else np.zeros(0)

    ds = xr.Dataset(
        {"station_m": (("sample",), cat("station_m"), {"units": "m", "long_name":
                                                        "station along the link (GPS)"}),
         "elevation_m": (("sample",), cat("elevation_m"), {"units": "m", "long_name":
                                                            "reconstructed elevation"}),
         "drive_distance_m": (("sample",), cat("distance_m"), {"units": "m", "long_name":
                                                               "the drive's own distance"}),
         "piece_start": (("piece",), starts, {"units": "1", "long_name":
                                             "first sample of the piece"}),
         "piece_samples": (("piece",), sizes, {"units": "1", "long_name":
                                              "samples of the piece"}),
         "direction": (("piece",), np.array([p.direction for p in pieces], np.int8),
                       {"units": "1", "long_name": "+1 along the link, -1 against it"})},
        # the ids as JSON attributes: string variables cost h5netcdf ~10x the numbers' time
        attrs=provenance_attrs(PIECES_KIND, parameters, **attrs,
                               link_ids=[p.link_id for p in pieces],
                               pass_ids=[p.pass_id for p in pieces],
                               vehicle_ids=[p.vehicle_id for p in pieces]))
    return write_netcdf(ds, path)


def read_pieces(path) -> tuple[list[PassPiece], dict]:
    """The pieces of a :func:`write_pieces` file and its attributes."""
    from roadpipe.io import read_netcdf   # noqa: PLC0415

    ds = read_netcdf(path, PIECES_KIND)
    s, z, d = (ds[v].values for v in ("station_m", "elevation_m", "drive_distance_m"))
    links, pass_ids, vehicles = (json.loads(ds.attrs.get(k, "[]"))
                                 for k in ("link_ids", "pass_ids", "vehicle_ids"))
    out = []
    for k in range(ds.sizes.get("piece", 0)):
        a = int(ds["piece_start"].values[k])
        b = a + int(ds["piece_samples"].values[k])
        out.append(PassPiece(str(links[k]), int(ds["direction"].values[k]), s[a:b].copy(),
                             z[a:b].copy(), str(pass_ids[k]), str(vehicles[k]), d[a:b].copy()))
    return out, dict(ds.attrs)
