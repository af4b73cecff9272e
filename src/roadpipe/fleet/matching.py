"""Map matching: each GPS fix of a drive put on a link of the network, with the direction the
link was driven and the station along it.

:func:`match_track` is the one entry point. It hands the fixes, in the network's local metres,
to an existing map-matching library and turns the library's answer into per-fix arrays: the
link id, the direction (+1 along the link's geometry, -1 against it: a pass against the link
has decreasing stations), the station along the link [m] from its first vertex, and the fix's
distance from the link [m].

The library: leuvenmapmatching (chosen) or mappymatch
-----------------------------------------------------
Both were run offline on the network given here, on the same simulated passes
(``bench/bench_map_matching.py``: per seed a ~120 km irregular grid network with ~50
junctions, one ~3 km pass at 50 km/h per scenario, starting part way along a link; medians
over 8 seeds, and the worst seed's shares). Link: share of fixes on the true link; direction:
share on the true link *and* direction; station error |station - true| [m] over the fixes on
the true link; time per 1000 fixes [s] on one core (the library's map built beforehand: 1.6 s
for leuvenmapmatching's segment graph of the 120 km network, ~0 s for mappymatch's).

==================  ===============  =====  =====  =====  =====  =======  =======  ======
library             errors           link   worst  dir.   worst  st. med  st. p90  s/1000
==================  ===============  =====  =====  =====  =====  =======  =======  ======
leuvenmapmatching   3 m, 1 Hz        1.000  0.991  1.000  0.991     1.98     4.90    5.9
leuvenmapmatching   5 m, 1 Hz        0.991  0.986  0.991  0.986     3.52     7.77    6.6
leuvenmapmatching   10 m, 1 Hz       0.986  0.972  0.986  0.972     6.70    16.07    8.0
leuvenmapmatching   5 m, 10 Hz       0.994  0.990  0.993  0.988     3.41     8.22    7.4
leuvenmapmatching   5 m, corr. 20 s  0.995  0.995  0.995  0.995     3.49     8.02    5.9
leuvenmapmatching   5 m + 30 m jump  0.995  0.981  0.995  0.981     3.50     9.27    7.7
mappymatch          3 m, 1 Hz        0.919  0.833  0.919  0.829     2.00     4.94    0.4
mappymatch          5 m, 1 Hz        0.912  0.838  0.910  0.838     3.40     7.68    0.4
mappymatch          10 m, 1 Hz       0.891  0.704  0.891  0.699     6.90    16.05    0.4
mappymatch          5 m, 10 Hz       0.974  0.856  0.972  0.856     3.36     8.21    0.3
mappymatch          5 m, corr. 20 s  0.887  0.806  0.887  0.806     3.20     8.12    0.4
mappymatch          5 m + 30 m jump  0.940  0.824  0.940  0.824     3.53     9.62    0.3
==================  ===============  =====  =====  =====  =====  =======  =======  ======

(errors: sigma per axis, white unless "corr." — Gauss-Markov with that time constant; the
jump is a 30 m offset for 10 s.) leuvenmapmatching (Meert & Verbeke 2018: a hidden Markov
model after Newson & Krumm 2009, with non-emitting states, over the network's straight
segments) kept 97 % or more of every pass on the right link and direction. mappymatch's LCSS
matcher (Zhu et al. 2017) builds its path from shortest routes between the *nodes* nearest the
trace's cut points, so the stretch of a pass that starts or ends part way along a link — as
drives do — is left off the path and unmatched (with passes that all started at a node, an
earlier run of this bench, its median was as good as leuvenmapmatching's, its worst pass
still 0.62); where it matches, its stations are as good (they are projected here: it only
names the directed road a fix snaps to). It is ~20x faster, but its other matchers call web
services (OSRM, Valhalla), and importing it configures the root logger at INFO
(``logging.basicConfig`` in its OSM reader). So: leuvenmapmatching (pure Python on numpy;
rtree for its spatial index); mappymatch stays in the ``bench`` extra for the comparison.
At ~7 s per 1000 fixes, an hour's drive at 1 Hz takes ~25 s on one core (drives are
independent: a fleet's can be matched in parallel).

Settings: emission sigma = ``noise_m``, non-emitting sigma 2 x ``noise_m``, a lattice of the
5 best states per fix (on 3 seeds at 5 and 10 m: 3 states put 0.986 of the fixes on the
right link at 3.9 s per 1000 fixes, 5 states 0.988 at 7.3 s, 10 states 0.988 at 11.2 s),
every link drivable both ways. The matcher's own direction flips when fixes are closer
together than the GPS error (10 Hz: 18 % of the fixes), so the direction of each fix is taken
from the trend of the stations along its run of fixes on a link, split at U-turns
(:func:`direction_by_run`; without the split, a dead-end U-turn cost a third of a pass's
directions).

The stations are the matched point's position along the link (the fix projected onto the
matched segment), so their error is the along-track part of the GPS error: measured median
0.66-0.70 sigma and 90th percentile 1.56-1.68 sigma, as |N(0, sigma)| has (0.67, 1.64 sigma);
registering passes to each
other is a later stage's job.

Unmatched fixes (farther than ``max_distance_m`` from any link, or where the matcher found no
path) have link id ``""``, direction 0, NaN station and distance. When the matcher stops part
way (a gap, a jump), it is started again at the next fix.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from leuvenmapmatching.map.inmem import InMemMap
from leuvenmapmatching.matcher.distance import DistanceMatcher
from shapely.geometry import Point

from roadpipe.fleet.network import Network
from roadpipe.io import InputError

#: The map-matching libraries :func:`match_track` can use; the first is the default.
LIBRARIES = ("leuvenmapmatching", "mappymatch")


@dataclass(frozen=True)
class MatchedTrack:
    """Per fix: ``link_id`` (``""`` if unmatched), ``direction`` (+1 along the link, -1
    against it, 0 unmatched), ``station_m`` [m] along the link from its first vertex,
    ``distance_m`` [m] from the fix to the link; ``library`` that matched it."""

    link_id: np.ndarray
    direction: np.ndarray
    station_m: np.ndarray
    distance_m: np.ndarray
    library: str

    @property
    def matched_share(self) -> float:
        """Share of the fixes put on a link."""
        return float(np.mean(self.direction != 0)) if len(self.direction) else 0.0


def match_track(network: Network, lat_deg, lon_deg, noise_m: float = 5.0,
                max_distance_m: float = 50.0, library: str = LIBRARIES[0]) -> MatchedTrack:
    """Match one drive's GPS fixes to the links of ``network``.

    Parameters
    ----------
    network : Network
        The links (both directions drivable).
    lat_deg, lon_deg : array_like
        The fixes [deg, WGS84] in time order; NaN fixes stay unmatched.
    noise_m : float
        Standard deviation of the GPS error [m] the matcher assumes (3-10 m typical).
    max_distance_m : float
        A fix farther than this [m] from every link is not matched.
    library : str
        One of :data:`LIBRARIES`.

    Returns
    -------
    MatchedTrack
        Per fix: link id, direction, station [m], distance from the link [m].
    """
    lat, lon = np.asarray(lat_deg, float).ravel(), np.asarray(lon_deg, float).ravel()
    if lat.shape != lon.shape:
        raise InputError(f"match_track: {lat.size} latitudes but {lon.size} longitudes")
    if library not in LIBRARIES:
        raise InputError(f"match_track: unknown library {library!r} (one of {list(LIBRARIES)})")
    if not noise_m > 0 or not max_distance_m > 0:
        raise InputError("match_track: noise_m and max_distance_m must be > 0")
    n = lat.size
    link = np.full(n, "", dtype=object)
    direction = np.zeros(n, np.int8)
    station = np.full(n, np.nan)
    distance = np.full(n, np.nan)
    ok = np.flatnonzero(np.isfinite(lat) & np.isfinite(lon))
    if ok.size:
        x, y = network.to_local(lat[ok], lon[ok])
        run = _match_leuven if library == "leuvenmapmatching" else _match_mappymatch
        got = run(network, x, y, noise_m, max_distance_m)
        for arr, val in zip((link, direction, station, distance), got):
            arr[ok] = val
        direction[ok] = direction_by_run(link[ok], direction[ok], station[ok])
    return MatchedTrack(link, direction, station, distance, library)


def direction_by_run(link_id, direction, station_m, min_span_m: float = 5.0) -> np.ndarray:
    """The direction of each fix from the trend of its run's stations, not fix by fix.

    A run is a stretch of consecutive fixes on the same link. Its stations are fitted by a
    straight line in the fix number, or — where that fits much worse — split at a turn into
    pieces fitted by lines of opposite slope (:func:`_split_at_turns`: a U-turn at a dead end or
    within the link). Each piece of 3 or more fixes spanning at least ``min_span_m`` [m] of
    stations gets the sign of its slope; a shorter one the majority of the matcher's directions
    (ties: its first fix's). Fixes with direction 0 (unmatched) stay 0.

    Why: a matcher's own direction flips at fixes closer together than the GPS error (10 Hz at
    50 km/h: 1.4 m apart, sigma 5 m; leuvenmapmatching then put 18 % of the fixes on the
    reverse segment), while a vehicle keeps its direction along a link between turns.
    """
    link_id = np.asarray(link_id, dtype=object)
    out = np.asarray(direction, np.int8).copy()
    station_m = np.asarray(station_m, float)
    n, i = len(out), 0
    while i < n:
        j = i + 1
        while j < n and link_id[j] == link_id[i] and (out[j] != 0) == (out[i] != 0):
            j += 1
        if out[i] != 0:
            for a, b in _split_at_turns(station_m[i:j], min_span_m):
                seg = station_m[i + a:i + b]
                if b - a >= 3 and np.ptp(seg) >= min_span_m:
                    out[i + a:i + b] = 1 if _slope(seg) > 0 else -1
                else:
                    total = int(np.sum(out[i + a:i + b]))
                    out[i + a:i + b] = np.sign(total) if total != 0 else out[i + a]
        i = j
    return out


def _slope(s: np.ndarray) -> float:
    k = np.arange(len(s), dtype=float)
    return float(np.sum((k - k.mean()) * (s - s.mean())))


def _line_sse(s: np.ndarray) -> np.ndarray:
    """Residual sum of squares of the least-squares line through s[:m], for every m >= 1."""
    k = np.arange(len(s), dtype=float)
    m = np.arange(1, len(s) + 1, dtype=float)
    sk, ss = np.cumsum(k), np.cumsum(s)
    skk, sss, sks = np.cumsum(k * k), np.cumsum(s * s), np.cumsum(k * s)
    vk = skk - sk * sk / m
    vs = sss - ss * ss / m
    cks = sks - sk * ss / m
    with np.errstate(invalid="ignore", divide="ignore"):
        sse = vs - np.where(vk > 0, cks * cks / vk, 0.0)
    return np.maximum(sse, 0.0)


def _split_at_turns(s: np.ndarray, min_span_m: float, gain: float = 4.0) -> list[tuple[int, int]]:
    """(start, stop) pieces of the stations ``s`` between turns: split at the fix where two
    lines of opposite slope fit ``gain`` times better (in residual sum of squares) than one,
    each piece of 3 or more fixes spanning ``min_span_m`` [m]; recursively."""
    n = len(s)
    if n < 6 or np.ptp(s) < 2 * min_span_m:
        return [(0, n)]
    left = _line_sse(s)                  # left[m - 1]: SSE of s[:m]
    right = _line_sse(s[::-1])[::-1]     # right[m]: SSE of s[m:]
    m = np.arange(3, n - 2)              # split before fix m: pieces s[:m], s[m:]
    total = left[m - 1] + right[m]
    best = int(m[np.argmin(total)])
    one = left[-1]
    a, b = s[:best], s[best:]
    if (total.min() * gain < one and _slope(a) * _slope(b) < 0
            and np.ptp(a) >= min_span_m and np.ptp(b) >= min_span_m):
        return ([p for p in _split_at_turns(a, min_span_m, gain)]
                + [(best + x, best + y) for x, y in _split_at_turns(b, min_span_m, gain)])
    return [(0, n)]


# --------------------------------------------------------------------------- leuvenmapmatching
def _leuven_map(network: Network):
    """The network as a leuvenmapmatching in-memory graph of straight segments, both ways;
    and per directed segment (node a, node b) -> (link id, direction, station at a [m],
    segment length [m]). Cached on the network."""
    if "leuven" in network._cache:
        return network._cache["leuven"]
    graph = InMemMap("roadpipe", use_latlon=False, use_rtree=True, index_edges=True)
    segments: dict[tuple[int, int], tuple[str, int, float, float]] = {}
    next_label = max(network.nodes) + 1
    for node, (x, y) in network.nodes.items():
        graph.add_node(int(node), (y, x))
    for link in network.links.values():
        xy = np.asarray(link.geometry.coords, float)
        labels = [link.from_node]
        for px, py in xy[1:-1]:
            graph.add_node(next_label, (py, px))
            labels.append(next_label)
            next_label += 1
        labels.append(link.to_node)
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        for k in range(len(labels) - 1):
            a, b, seg = labels[k], labels[k + 1], float(cum[k + 1] - cum[k])
            if (a, b) in segments:      # two links between the same two nodes, straight:
                continue                # the first one keeps the segment
            graph.add_edge(a, b)
            graph.add_edge(b, a)
            segments[(a, b)] = (link.id, 1, float(cum[k]), seg)
            segments[(b, a)] = (link.id, -1, float(cum[k + 1]), seg)
    network._cache["leuven"] = (graph, segments)
    return graph, segments


def _match_leuven(network, x, y, noise_m, max_distance_m):
    quiet = logging.getLogger("be.kuleuven.cs.dtai.mapmatching")
    if quiet.level == logging.NOTSET:   # its INFO lines (one per restart) are not ours to show
        quiet.setLevel(logging.WARNING)
    graph, segments = _leuven_map(network)
    n = len(x)
    link = np.full(n, "", dtype=object)
    direction = np.zeros(n, np.int8)
    station, distance = np.full(n, np.nan), np.full(n, np.nan)
    path = list(zip(y.tolist(), x.tolist()))
    start = 0
    while start < n:
        matcher = DistanceMatcher(graph, max_dist=max_distance_m, max_dist_init=max_distance_m,
                                  obs_noise=noise_m, obs_noise_ne=2 * noise_m,
                                  dist_noise=noise_m, non_emitting_states=True,
                                  max_lattice_width=5)
        _, last = matcher.match(path[start:])
        best = [m for m in (matcher.lattice_best or []) if m.is_emitting()]
        if not best:
            start += 1
            continue
        for m in best:
            i = start + m.obs
            link_id, d, s0, seg = segments[(m.edge_m.l1, m.edge_m.l2)]
            link[i], direction[i] = link_id, d
            station[i] = s0 + d * m.edge_m.ti * seg
            py, px = m.edge_m.pi
            distance[i] = float(np.hypot(px - x[i], py - y[i]))
        start += max(int(last), max(m.obs for m in best)) + 1
    return link, direction, station, distance


# --------------------------------------------------------------------------- mappymatch
def _mappy_map(network: Network):
    """The network as a mappymatch NxMap: one directed road per link and direction (key
    ``<id>|+1`` / ``<id>|-1``, the geometry reversed for -1). Cached on the network."""
    if "mappymatch" in network._cache:
        return network._cache["mappymatch"]
    import networkx as nx   # noqa: PLC0415 -- mappymatch is only in the bench extra
    from mappymatch.maps.nx.nx_map import NxMap   # noqa: PLC0415

    g = nx.MultiDiGraph()
    g.graph["crs"] = network.crs
    for node, (x, y) in network.nodes.items():
        g.add_node(node, x=x, y=y)
    for link in network.links.values():
        km, minutes = link.length_m / 1000.0, link.length_m / 1000.0 / 50.0 * 60.0
        g.add_edge(link.from_node, link.to_node, key=f"{link.id}|+1", geometry=link.geometry,
                   kilometers=km, minutes=minutes)
        g.add_edge(link.to_node, link.from_node, key=f"{link.id}|-1",
                   geometry=link.geometry.reverse(), kilometers=km, minutes=minutes)
    road_map = NxMap(g)
    network._cache["mappymatch"] = road_map
    return road_map


def _match_mappymatch(network, x, y, noise_m, max_distance_m):
    import geopandas as gpd   # noqa: PLC0415 -- mappymatch is only in the bench extra
    from mappymatch.constructs.trace import Trace   # noqa: PLC0415
    from mappymatch.matchers.lcss.lcss import LCSSMatcher   # noqa: PLC0415

    road_map = _mappy_map(network)
    frame = gpd.GeoDataFrame(geometry=gpd.points_from_xy(x, y), crs=network.crs)
    trace = Trace.from_geo_dataframe(frame, xy=False)
    result = LCSSMatcher(road_map).match_trace(trace)   # its defaults (distance_epsilon 50 m):
    # a distance_epsilon of 3 sigma (15 m) left whole passes unmatched
    n = len(x)
    link = np.full(n, "", dtype=object)
    direction = np.zeros(n, np.int8)
    station, distance = np.full(n, np.nan), np.full(n, np.nan)
    for i, m in enumerate(result.matches):
        if m.road is None or not np.isfinite(m.distance) or m.distance > max_distance_m:
            continue
        link_id, d = str(m.road.road_id.key).rsplit("|", 1)
        geom = network.links[link_id].geometry
        p = Point(x[i], y[i])
        link[i], direction[i] = link_id, int(d)
        station[i] = geom.project(p)
        distance[i] = geom.distance(p)
    return link, direction, station, distance
