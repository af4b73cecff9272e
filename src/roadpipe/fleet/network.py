"""A road network for the fleet map: links (line strings in local metres), the nodes at their
ends, and the junctions where three or more links meet.

Coordinates
-----------
Positions come in as WGS84 latitude/longitude [deg]. A network works in one local projected
CRS centred on its data: the azimuthal equidistant projection (pyproj, ``+proj=aeqd`` on the
WGS84 ellipsoid) at an origin (lat0, lon0) [deg], x east and y north in metres. Distances from
the origin are exact; others are off by about (d / R)^2 / 6 — 4e-7 at 10 km, 2.5e-5 at 80 km
from the origin — so link lengths and stations [m] are metres on the ground for any network a
fleet drives in a day. (:mod:`roadpipe.physics.geodesy`'s tangent plane agrees with it to
~(d / a)^2 over a few km; the fleet uses pyproj so a user's file in any CRS comes in the same way.)

Links and nodes
---------------
A link is one line string with an id; its *station* runs from 0 at its first vertex (its
``from_node``) to its length at its last (``to_node``). Every link can be driven both ways: a
pass *along* the link has direction +1, a pass *against* it -1 (its stations then decrease).
Nodes are the links' end points, merged when closer than a tolerance (1 m by default); the
links of a user's file must be split where roads meet (as a routable network is), because
only end points become nodes — two lines that cross without a shared end point do not meet
(a bridge over a road is then right, an unsplit junction is missed).

Building a network
------------------
* :func:`read_network` — a user's GeoJSON or GeoPackage of (multi)line strings, any CRS.
* :func:`network_from_lines` — line strings already in local metres (simulations, tracks).
* :func:`network_from_tracks` — without a user network, links made from the drives' own GPS
  tracks (see its docstring for the method and its limits).
* :func:`write_network` — the links back to GeoJSON/GeoPackage in WGS84.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyproj
import shapely
from scipy.spatial import cKDTree
from shapely.geometry import LineString, MultiPoint, Point
from shapely.ops import nearest_points

from roadpipe.io import InputError

#: Default distance [m] within which link end points are one node.
NODE_TOLERANCE_M = 1.0

#: Length [m] of the pieces a track is added in by :func:`network_from_tracks`.
CHUNK_M = 300.0

#: File suffixes :func:`read_network` / :func:`write_network` know, and their GDAL drivers.
DRIVERS = {".geojson": "GeoJSON", ".json": "GeoJSON", ".gpkg": "GPKG"}


def local_crs(lat0_deg: float, lon0_deg: float) -> pyproj.CRS:
    """The local metric CRS of a network: azimuthal equidistant on WGS84 at (lat0, lon0) [deg]
    (x east, y north, metres)."""
    return pyproj.CRS.from_proj4(f"+proj=aeqd +lat_0={lat0_deg:.9f} +lon_0={lon0_deg:.9f} "
                                 "+x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs")


def _transformers(origin: tuple[float, float]):
    crs = local_crs(*origin)
    fwd = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    inv = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    return fwd, inv


@dataclass(frozen=True, eq=False)
class Link:
    """One link: ``id``, its line string in the network's local metres, its end nodes."""

    id: str
    geometry: LineString
    from_node: int
    to_node: int

    @property
    def length_m(self) -> float:
        """Length along the line string [m]."""
        return float(self.geometry.length)


@dataclass(frozen=True, eq=False)
class Network:
    """Links (by id, in file order), nodes (id -> (x [m], y [m])) and the WGS84 origin
    (lat0, lon0) [deg] of the local CRS they are in (:func:`local_crs`)."""

    links: dict[str, Link]
    nodes: dict[int, tuple[float, float]]
    origin: tuple[float, float]
    _cache: dict = field(default_factory=dict, repr=False)   # matchers' prepared maps

    @property
    def crs(self) -> pyproj.CRS:
        """The local projected CRS of the links' coordinates."""
        return local_crs(*self.origin)

    @property
    def length_m(self) -> float:
        """Total length of the links [m]."""
        return float(sum(link.length_m for link in self.links.values()))

    def degree(self, node: int) -> int:
        """Number of link ends at ``node`` (a loop link counts twice)."""
        return sum((l.from_node == node) + (l.to_node == node) for l in self.links.values())

    def links_at(self, node: int) -> list[str]:
        """Ids of the links with an end at ``node``."""
        return [i for i, link in self.links.items() if node in (link.from_node, link.to_node)]

    @property
    def junctions(self) -> list[int]:
        """Nodes where three or more link ends meet."""
        count: dict[int, int] = {}
        for link in self.links.values():
            for n in (link.from_node, link.to_node):
                count[n] = count.get(n, 0) + 1
        return sorted(n for n, c in count.items() if c >= 3)

    def _transformers(self):
        if "transformers" not in self._cache:
            self._cache["transformers"] = _transformers(self.origin)
        return self._cache["transformers"]

    def to_local(self, lat_deg, lon_deg) -> tuple[np.ndarray, np.ndarray]:
        """WGS84 (lat, lon) [deg] -> local (x east [m], y north [m])."""
        fwd, _ = self._transformers()
        x, y = fwd.transform(np.asarray(lon_deg, float), np.asarray(lat_deg, float))
        return np.asarray(x, float), np.asarray(y, float)

    def to_wgs84(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """Local (x [m], y [m]) -> WGS84 (lat, lon) [deg]."""
        _, inv = self._transformers()
        lon, lat = inv.transform(np.asarray(x_m, float), np.asarray(y_m, float))
        return np.asarray(lat, float), np.asarray(lon, float)


# --------------------------------------------------------------------------- building
def network_from_lines(lines: Sequence[LineString], origin: tuple[float, float],
                       ids: Sequence[str] | None = None,
                       node_tolerance_m: float = NODE_TOLERANCE_M) -> Network:
    """A network from line strings in the local metres of ``origin`` (lat0, lon0) [deg].

    End points closer than ``node_tolerance_m`` [m] (transitively) become one node, at their
    mean position, and the lines' end vertices are moved onto it; ``ids`` default to "0",
    "1", ... Refused (:class:`InputError`): no lines, duplicate ids, a line shorter than the
    node tolerance (it would be a node, not a link)."""
    lines = [shapely.force_2d(g) for g in lines]
    if not lines:
        raise InputError("network: no line strings")
    ids = [str(i) for i in (range(len(lines)) if ids is None else ids)]
    if len(ids) != len(lines):
        raise InputError(f"network: {len(ids)} ids for {len(lines)} lines")
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})[:3]
        raise InputError(f"network: duplicate link ids {dup}")
    for i, g in zip(ids, lines):
        if not isinstance(g, LineString) or g.is_empty or g.length < node_tolerance_m:
            raise InputError(f"network: link {i!r} is not a line string longer than "
                             f"{node_tolerance_m:g} m")
    ends = np.array([[g.coords[0], g.coords[-1]] for g in lines], float).reshape(-1, 2)
    label = _clusters(ends, node_tolerance_m)
    nodes: dict[int, tuple[float, float]] = {}
    for lab in np.unique(label):
        p = ends[label == lab].mean(axis=0)
        nodes[int(lab)] = (float(p[0]), float(p[1]))
    links: dict[str, Link] = {}
    for k, (i, g) in enumerate(zip(ids, lines)):
        a, b = int(label[2 * k]), int(label[2 * k + 1])
        xy = np.asarray(g.coords, float)
        xy[0], xy[-1] = nodes[a], nodes[b]
        links[i] = Link(i, LineString(xy), a, b)
    return Network(links, nodes, (float(origin[0]), float(origin[1])))


def _clusters(points: np.ndarray, tol: float) -> np.ndarray:
    """Labels 0..k-1 of the points' connected groups within ``tol`` [m], in order of first
    appearance."""
    pairs = cKDTree(points).query_pairs(tol, output_type="ndarray")
    parent = np.arange(len(points))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in pairs:
        ri, rj = root(i), root(j)
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)
    roots = np.array([root(i) for i in range(len(points))])
    _, first = np.unique(roots, return_index=True)
    order = {r: k for k, r in enumerate(roots[np.sort(first)])}
    return np.array([order[r] for r in roots])


def read_network(path, id_field: str | None = None, layer: str | int | None = None,
                 node_tolerance_m: float = NODE_TOLERANCE_M) -> Network:
    """A user's road network from a GeoJSON or GeoPackage file of line strings.

    Parameters
    ----------
    path : path
        ``.geojson``/``.json`` or ``.gpkg`` (any file GDAL reads as vector data works).
    id_field : str, optional
        Attribute holding the link ids; default the ``id`` attribute if there is one, else
        the feature's position ("0", "1", ...).
    layer : str or int, optional
        The layer of a multi-layer file (GeoPackage); default the first.
    node_tolerance_m : float
        End points closer than this [m] are one node (:func:`network_from_lines`).

    Any CRS is read (GeoJSON is WGS84 by definition) and reprojected to the local CRS centred
    on the bounding box of the lines (:func:`local_crs`). A multi-part line string becomes one
    link per part, with ids ``<id>.0``, ``<id>.1``, ...; z coordinates are dropped. Refused in
    one line (:class:`InputError`): a missing or unreadable file, no CRS, features that are not
    line strings (or have no geometry), no line strings at all, an unknown ``id_field``,
    duplicate ids.
    """
    import pyogrio   # noqa: PLC0415 -- ~1.5 s to import (pandas); only readers need it

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        frame = pyogrio.read_dataframe(path, layer=layer)
    except Exception as exc:    # GDAL's errors are many types; name the file and the cause
        raise InputError(f"{path}: not a readable vector file ({str(exc).splitlines()[0]})") \
            from None
    if len(frame) == 0 or getattr(frame, "geometry", None) is None:   # a table, no geometry
        raise InputError(f"{path}: no line strings (no features with a geometry)")
    if frame.crs is None:
        raise InputError(f"{path}: no coordinate reference system; write the file with one "
                         "(e.g. EPSG:4326)")
    kinds = frame.geometry.geom_type.fillna("none")
    bad = ~kinds.isin(["LineString", "MultiLineString"]) | frame.geometry.is_empty
    if bad.all():
        raise InputError(f"{path}: no line strings (found {sorted(set(kinds))})")
    if bad.any():
        k = int(np.flatnonzero(bad.to_numpy())[0])
        raise InputError(f"{path}: feature {k} is a {kinds.iloc[k]}, not a line string "
                         f"({int(bad.sum())} such of {len(frame)})")
    if id_field is not None and id_field not in frame.columns:
        raise InputError(f"{path}: no attribute {id_field!r} for the link ids "
                         f"(has {[c for c in frame.columns if c != 'geometry']})")
    field_name = id_field or ("id" if "id" in frame.columns else None)
    base_ids = ([str(v) for v in frame[field_name]] if field_name
                else [str(k) for k in range(len(frame))])
    wgs = frame.geometry.to_crs("EPSG:4326")
    x0, y0, x1, y1 = wgs.total_bounds
    origin = (0.5 * (y0 + y1), 0.5 * (x0 + x1))
    local = wgs.to_crs(local_crs(*origin))
    lines, ids = [], []
    for base, geom in zip(base_ids, local):
        parts = list(geom.geoms) if geom.geom_type == "MultiLineString" else [geom]
        parts = [p for p in parts if not p.is_empty]
        for k, part in enumerate(parts):
            lines.append(part)
            ids.append(base if len(parts) == 1 else f"{base}.{k}")
    try:
        return network_from_lines(lines, origin, ids, node_tolerance_m)
    except InputError as exc:
        raise InputError(f"{path}: {str(exc).removeprefix('network: ')}") from None


def write_network(network: Network, path) -> Path:
    """Write the links to ``path`` (``.geojson`` or ``.gpkg``) in WGS84 with the attributes
    ``id``, ``from_node``, ``to_node``, ``length_m`` [m]; returns the path."""
    import geopandas as gpd   # noqa: PLC0415 -- see read_network
    import pyogrio   # noqa: PLC0415

    path = Path(path)
    driver = DRIVERS.get(path.suffix.lower())
    if driver is None:
        raise InputError(f"{path}: unknown network format (use one of {sorted(DRIVERS)})")
    links = list(network.links.values())
    frame = gpd.GeoDataFrame(
        {"id": [l.id for l in links], "from_node": [l.from_node for l in links],
         "to_node": [l.to_node for l in links], "length_m": [l.length_m for l in links]},
        geometry=[l.geometry for l in links], crs=network.crs).to_crs("EPSG:4326")
    pyogrio.write_dataframe(frame, path, driver=driver)
    return path


# --------------------------------------------------------------------------- from tracks
def _resample(xy: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points every ``spacing_m`` [m] along the polyline ``xy`` (n, 2)."""
    step = np.hypot(*np.diff(xy, axis=0).T)
    keep = np.concatenate([[True], step > 1e-9])
    xy = xy[keep]
    if len(xy) < 2:
        return xy
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    u = np.linspace(0.0, s[-1], max(2, int(round(s[-1] / spacing_m)) + 1))
    return np.column_stack([np.interp(u, s, xy[:, 0]), np.interp(u, s, xy[:, 1])])


def _smooth(xy: np.ndarray, half_window: int) -> np.ndarray:
    """Moving average of ``2 * half_window + 1`` points, shortened at the ends (which stay)."""
    if half_window < 1 or len(xy) < 3:
        return xy
    out = xy.copy()
    for i in range(1, len(xy) - 1):
        h = min(half_window, i, len(xy) - 1 - i)
        out[i] = xy[i - h:i + h + 1].mean(axis=0)
    return out


def network_from_tracks(tracks: Iterable[tuple[Sequence[float], Sequence[float]]],
                        tolerance_m: float = 20.0, spacing_m: float = 10.0,
                        smoothing_m: float = 30.0, min_link_m: float = 40.0,
                        origin: tuple[float, float] | None = None) -> Network:
    """Links made from the drives' own GPS tracks, for a fleet without a road network.

    Parameters
    ----------
    tracks : iterable of (lat [deg], lon [deg]) arrays
        One pair per drive, fixes in time order (NaN fixes are dropped).
    tolerance_m : float
        A fix within this distance [m] of a link already made is on that link. Take ~3x the
        GPS error (sigma 3-10 m -> 10-30 m); two roads closer than it become one.
    spacing_m : float
        The tracks are resampled every ``spacing_m`` [m] along their polyline.
    smoothing_m : float
        Moving-average length [m] applied to the resampled track before it becomes a link
        (reduces white GPS errors in the geometry by up to ~sqrt(smoothing_m / the fixes'
        spacing); errors correlated over longer than it stay; cuts bends of radius below
        ~``smoothing_m``).
    min_link_m : float
        Dead ends (links with a free end) shorter than this [m] are dropped: the stubs that
        noise leaves where a track joins a link.
    origin : (lat0, lon0) [deg], optional
        Origin of the local CRS; default the mean of all fixes.

    Method: each track is projected, resampled and smoothed, then taken in pieces of
    :data:`CHUNK_M` [m], track after track; the runs of a piece's points farther than
    ``tolerance_m`` from every line made so far become new lines, each run extended at its
    ends to the nearest point of the existing lines (where a vertex is inserted so the two
    meet). All lines are then noded where they meet or cross (``shapely.node``), merged
    through points where only two meet (``shapely.line_merge``), short dead ends dropped,
    links shorter than ``tolerance_m`` between two meeting points contracted to a point, and
    made a :class:`Network` (junctions = the meeting points).

    Limits (a first network, not a surveyed one): each link's geometry is the *first* drive
    over it (smoothed), not an average over drives, so it carries that drive's GPS error
    (a bias of a few metres if the errors are correlated over the link); junctions closer
    than ``tolerance_m`` become one (the two T-junctions that an X crossing first makes are
    contracted to one, moving link ends by up to ``tolerance_m / 2``); roads closer than
    ``tolerance_m`` (dual carriageways, a bridge over a road) merge; where a drive first
    leaves a road decides where the junction is (within ~``tolerance_m``). Measured on four
    simulated 2.5 km drives with 5 m errors over 3 x 3 grids (4 network seeds): 95 % of the
    true positions within 6 m of a built link; built length -7 to +2 % of the driven links'
    whole lengths (some are driven only in part); 4 junctions where the driven links meet at
    2-3 (tests/test_fleet_network.py checks < 8 m and -15/+25 %).
    Refused: no track with two fixes.
    """
    raw = []
    for lat, lon in tracks:
        lat, lon = np.asarray(lat, float), np.asarray(lon, float)
        ok = np.isfinite(lat) & np.isfinite(lon)
        if ok.sum() >= 2:
            raw.append((lat[ok], lon[ok]))
    if not raw:
        raise InputError("network_from_tracks: no track with two or more fixes")
    if origin is None:
        lat_all = np.concatenate([r[0] for r in raw])
        lon_all = np.concatenate([r[1] for r in raw])
        origin = (float(lat_all.mean()), float(np.degrees(np.angle(
            np.mean(np.exp(1j * np.radians(lon_all)))))))
    fwd, _ = _transformers(origin)
    half = int(round(0.5 * smoothing_m / spacing_m))
    made: list[LineString] = []
    chunk = max(2, int(round(CHUNK_M / spacing_m)))
    pieces = []
    for lat, lon in raw:
        x, y = fwd.transform(lon, lat)
        pts = _smooth(_resample(np.column_stack([x, y]), spacing_m), half)
        # in chunks (sharing their end points), so a drive that comes back over its own road
        # finds the road its earlier part made
        pieces += [pts[k:k + chunk + 1] for k in range(0, max(1, len(pts) - 1), chunk)]
    for pts in pieces:
        if len(pts) < 2:
            continue
        if made:
            union = shapely.union_all(made)
            free = shapely.distance(shapely.points(pts), union) > tolerance_m
        else:
            union, free = None, np.ones(len(pts), bool)
        for run in _runs(free):
            seg = [tuple(p) for p in pts[run]]
            joins = []
            for end, at in ((0, run.start - 1), (-1, run.stop)):
                if union is not None and 0 <= at < len(pts):
                    q = nearest_points(union, Point(seg[end]))[0]
                    joins.append(q)
                    seg.insert(0 if end == 0 else len(seg), (q.x, q.y))
            if len(seg) < 2 or LineString(seg).length < spacing_m:
                continue
            if joins:   # put the join points on the lines made so far, as vertices
                made = [shapely.snap(g, MultiPoint(joins), 1e-6 + 1e-9 * tolerance_m)
                        for g in made]
            made.append(LineString(seg))
    pieces = _drop_short_dead_ends(_merge(made), min_link_m)
    pieces = _drop_short_dead_ends(_contract_short_links(pieces, tolerance_m), min_link_m)
    return network_from_lines(pieces, origin, [f"t{k}" for k in range(len(pieces))],
                              node_tolerance_m=min(NODE_TOLERANCE_M, 0.1 * spacing_m))


def _runs(mask: np.ndarray) -> list[slice]:
    """Slices of the runs of True in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return [slice(a, b) for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))]


def _merge(lines: list[LineString]) -> list[LineString]:
    """Lines noded at every meeting or crossing, then merged through degree-2 points."""
    if not lines:
        return []
    noded = shapely.node(shapely.MultiLineString(lines))
    merged = shapely.line_merge(noded)
    parts = list(merged.geoms) if hasattr(merged, "geoms") else [merged]
    return [p for p in parts if p.length > 0]


def _contract_short_links(lines: list[LineString], max_m: float) -> list[LineString]:
    """Links shorter than ``max_m`` [m] joining two meeting points (the two T-junctions of an
    X crossing, a join next to a junction) contracted: the link removed and the ends of the
    lines at its two points moved to its midpoint (by at most ``max_m / 2``); re-merged."""
    for _ in range(20):
        ends = np.array([[g.coords[0], g.coords[-1]] for g in lines], float).reshape(-1, 2)
        label = _clusters(ends, 1e-6)
        count = np.bincount(label)
        short = [k for k, g in enumerate(lines)
                 if g.length < max_m and label[2 * k] != label[2 * k + 1]
                 and count[label[2 * k]] > 1 and count[label[2 * k + 1]] > 1]
        if not short:
            break
        k = min(short, key=lambda j: lines[j].length)
        a, b = label[2 * k], label[2 * k + 1]
        mid = 0.5 * (ends[2 * k] + ends[2 * k + 1])
        out = []
        for j, g in enumerate(lines):
            if j == k:
                continue
            xy = np.asarray(g.coords, float)
            if label[2 * j] in (a, b):
                xy[0] = mid
            if label[2 * j + 1] in (a, b):
                xy[-1] = mid
            out.append(LineString(xy))
        lines = _merge(out)
    return lines


def _drop_short_dead_ends(lines: list[LineString], min_m: float) -> list[LineString]:
    """Drop lines shorter than ``min_m`` [m] with an end no other line touches; re-merge."""
    for _ in range(3):
        ends = np.array([[g.coords[0], g.coords[-1]] for g in lines], float).reshape(-1, 2)
        label = _clusters(ends, 1e-6)
        count = np.bincount(label)
        keep = [g for k, g in enumerate(lines)
                if g.length >= min_m or (count[label[2 * k]] > 1 and count[label[2 * k + 1]] > 1)]
        if len(keep) == len(lines):
            break
        lines = _merge(keep)
    return lines
