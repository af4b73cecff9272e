"""Map matching: each GPS fix of a drive put on a link of the network, with the direction the
link was driven and the station along it.

:func:`match_track` is the one entry point. It hands the fixes, in the network's local metres,
to an existing map-matching library (by default only a fix every ~200 m, the others put on the
route it found: the fast path below) and turns the answer into per-fix arrays: the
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
At ~7 s per 1000 fixes (~0.5 s per km of road at 50 km/h and 1 Hz), matching every fix
capped a fleet workflow at ~2 km of road per CPU-second; hence the fast path below.

The fast path (the default since 2026-12-25)
--------------------------------------------
``match_track(..., hmm_spacing_m=200)``: leuvenmapmatching (the same settings) matches only
the fixes at least ``hmm_spacing_m`` apart (straight line; or 2 x that much track, at turns
and loops back), on a graph whose links are thinned to within :data:`HMM_SIMPLIFY_M` (2 m)
of their geometry; every other fix is projected (shapely, vectorised) onto the links of the
route between its two neighbouring kept fixes — theirs, the links the matcher's path runs on
between them, or (no path known, links without a common node) the links joining them at a
junction — the nearer projection, unmatched beyond ``max_distance_m``; then one direction per
run (:func:`direction_by_run`). Stations and distances are on the links' own geometry. The
same bench, 8 seeds, run on 2026-12-25 with other jobs on the machine's 2 cores (so the times
are wall clock under load, medians; "HMM every": fix = the former behaviour):

=========  ===============  =====  =====  =====  =====  =======  =======  ======  ======
HMM every  errors           link   worst  dir.   worst  st. med  st. p90  s/1000  s/km
=========  ===============  =====  =====  =====  =====  =======  =======  ======  ======
fix        3 m, 1 Hz        1.000  0.991  1.000  0.991     1.98     4.90    5.47  0.394
fix        5 m, 1 Hz        0.991  0.986  0.991  0.986     3.52     7.77    4.87  0.351
fix        10 m, 1 Hz       0.986  0.972  0.986  0.972     6.70    16.07    6.34  0.456
fix        5 m, 10 Hz       0.994  0.990  0.993  0.988     3.41     8.22    5.38  3.873
fix        5 m, corr. 20 s  0.995  0.995  0.995  0.995     3.49     8.02    5.75  0.414
fix        5 m + 30 m jump  0.995  0.981  0.995  0.981     3.50     9.27    5.46  0.393
50 m       3 m, 1 Hz        0.998  0.991  0.998  0.991     1.99     4.90    0.62  0.045
50 m       5 m, 1 Hz        0.993  0.991  0.993  0.991     3.51     7.77    0.60  0.043
50 m       10 m, 1 Hz       0.986  0.977  0.986  0.977     7.14    16.04    0.76  0.055
50 m       5 m, 10 Hz       0.995  0.994  0.995  0.991     3.36     8.21    0.13  0.090
50 m       5 m, corr. 20 s  0.995  0.991  0.995  0.991     3.49     8.04    0.70  0.050
50 m       5 m + 30 m jump  0.995  0.986  0.995  0.986     3.47     9.42    0.80  0.057
100 m      3 m, 1 Hz        0.998  0.991  0.998  0.991     1.99     4.90    0.33  0.024
100 m      5 m, 1 Hz        0.993  0.977  0.993  0.977     3.51     7.81    0.34  0.025
100 m      10 m, 1 Hz       0.981  0.972  0.981  0.972     7.12    16.07    0.41  0.030
100 m      5 m, 10 Hz       0.994  0.991  0.994  0.991     3.36     8.21    0.05  0.037
100 m      5 m, corr. 20 s  0.995  0.991  0.995  0.991     3.49     8.04    0.38  0.027
100 m      5 m + 30 m jump  0.991  0.981  0.991  0.981     3.47     9.42    0.43  0.031
200 m      3 m, 1 Hz        0.998  0.991  0.998  0.991     1.99     4.90    0.30  0.021
200 m      5 m, 1 Hz        0.993  0.986  0.993  0.986     3.51     7.77    0.26  0.019
200 m      10 m, 1 Hz       0.981  0.977  0.981  0.977     7.13    16.05    0.32  0.023
200 m      5 m, 10 Hz       0.994  0.992  0.994  0.989     3.36     8.21    0.04  0.028
200 m      5 m, corr. 20 s  0.995  0.991  0.995  0.991     3.49     8.04    0.27  0.019
200 m      5 m + 30 m jump  0.991  0.981  0.991  0.981     3.47     9.42    0.30  0.021
=========  ===============  =====  =====  =====  =====  =======  =======  ======  ======

At 200 m the shares are the full HMM's within 0.005 in the median (10 m: 0.981 against
0.986; 5 m: 0.993 against 0.991) and within 0.004 in the worst pass (corr.: 0.991 against
0.995; 10 m: 0.977 against 0.972), the stations' p90 the same (median at 10 m 7.1 against
6.7 m), at ~1/20 of the time: ~0.02 s per km of road on these 3 km passes,
0.012 s per km (CPU) on 30 km drives (a drive's fixed cost is ~0.04 s). Without the thinned
graph the sparse fixes cost as much per km as every fix (the matcher's non-emitting states
walk every 25 m segment between them): 200 m cut the time only 3x. Decision: the fast path at
200 m is the default (:data:`HMM_SPACING_M`); ``hmm_spacing_m=None`` matches every fix.
The spacing is capped at half the network's median link length (:func:`hmm_spacing`): on a
simulated grid of 120 m links, sparse fixes at 200 m put 0.44-0.57 of a pass on the true
link and direction (the matcher chose wrong routes between them; 3 passes), capped at 63 m
0.92-0.97 (every fix: 0.96-0.97). Dense urban networks therefore match slower (~0.05 s per
km at 50 m).

The map: building leuvenmapmatching's graph of the 120 km network takes ~0.6 s of CPU with
every vertex, ~0.08 s thinned (cached per Network object in-process); a workflow that runs
one process per job pays it per process. :func:`prepare_map` writes both graphs to a file
(0.8 MB) and :func:`load_map` reads them in ~0.05 s CPU (the bench's wall-clock figures under
load: built in 1.2 s, loaded in 0.23 s). With the fast path the build is ~5 km of matching;
the import of this module and its libraries (~1.4 s CPU) costs more: group many drives per
job, and prepare the map once where jobs match every fix.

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

import hashlib
import logging
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from leuvenmapmatching.map.inmem import InMemMap
from leuvenmapmatching.matcher.distance import DistanceMatcher
from shapely.geometry import Point

from roadpipe.fleet.network import Network
from roadpipe.io import InputError

#: The map-matching libraries :func:`match_track` can use; the first is the default.
LIBRARIES = ("leuvenmapmatching", "mappymatch")

#: Default spacing [m] of the fixes the library matches (:func:`match_track`'s fast path;
#: chosen on the bench of 2026-12-25, see the module's docstring); ``None``: all fixes.
HMM_SPACING_M: float | None = 200.0

#: On the fast path, leuvenmapmatching's graph has each link's vertices thinned to within this
#: [m] of the link (below the GPS error; 2.5x fewer segments on the simulated networks): the
#: sparse fixes' hidden Markov model otherwise walks a chain of non-emitting states over every
#: 25 m segment between them, and costs as much per km as matching every fix.
HMM_SIMPLIFY_M = 2.0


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
                max_distance_m: float = 50.0, library: str = LIBRARIES[0],
                hmm_spacing_m: float | None = HMM_SPACING_M) -> MatchedTrack:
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
    hmm_spacing_m : float or None
        The fast path [m] (default :data:`HMM_SPACING_M`, 200 m): the library matches only
        fixes at least this far apart (straight line in the network's local metres, or twice
        as much track; the first and last fix always; at most half the median link length,
        :func:`hmm_spacing`), leuvenmapmatching on links thinned to :data:`HMM_SIMPLIFY_M`,
        and every other fix is projected onto the route it found (:func:`_fill_from_route`);
        stations and distances are then on the links' own geometry. ``None`` (or 0): every
        fix goes to the library (the behaviour before 2026-12-25, ~20x slower).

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
    if hmm_spacing_m is not None and not hmm_spacing_m >= 0:
        raise InputError(f"match_track: hmm_spacing_m must be >= 0 or None, not {hmm_spacing_m}")
    n = lat.size
    link = np.full(n, "", dtype=object)
    direction = np.zeros(n, np.int8)
    station = np.full(n, np.nan)
    distance = np.full(n, np.nan)
    ok = np.flatnonzero(np.isfinite(lat) & np.isfinite(lon))
    if ok.size:
        x, y = network.to_local(lat[ok], lon[ok])
        if hmm_spacing_m:
            kept = _spaced_fixes(x, y, hmm_spacing(network, hmm_spacing_m))
            if library == "leuvenmapmatching":
                got = _match_leuven(network, x[kept], y[kept], noise_m, max_distance_m,
                                    HMM_SIMPLIFY_M)
            else:
                got = _match_mappymatch(network, x[kept], y[kept], noise_m, max_distance_m)
            got = _fill_from_route(network, x, y, kept, got, max_distance_m)
        else:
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
def _leuven_map(network: Network, simplify_m: float = 0.0):
    """The network as a leuvenmapmatching in-memory graph of straight segments, both ways;
    and per directed segment (node a, node b) -> (link id, direction, station at a [m],
    segment length [m]). With ``simplify_m`` > 0 [m] each link's vertices are thinned first
    (Douglas-Peucker, a subset of its vertices within ``simplify_m`` of the line; stations
    and lengths stay those along the link's own geometry). Cached on the network."""
    key = "leuven" if not simplify_m else f"leuven@{simplify_m:g}"
    if key in network._cache:
        return network._cache[key]
    graph = InMemMap("roadpipe", use_latlon=False, use_rtree=True, index_edges=True)
    segments: dict[tuple[int, int], tuple[str, int, float, float]] = {}
    next_label = max(network.nodes) + 1
    for node, (x, y) in network.nodes.items():
        graph.add_node(int(node), (y, x))
    for link in network.links.values():
        full = np.asarray(link.geometry.coords, float)
        cum_full = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(full, axis=0).T))])
        if simplify_m:
            index = {tuple(p): k for k, p in enumerate(full.tolist())}
            thin = link.geometry.simplify(simplify_m, preserve_topology=False).coords
            pick = sorted({index[tuple(p)] for p in thin} | {0, len(full) - 1})
        else:
            pick = list(range(len(full)))
        xy, cum = full[pick], cum_full[pick]
        labels = [link.from_node]
        for px, py in xy[1:-1]:
            graph.add_node(next_label, (py, px))
            labels.append(next_label)
            next_label += 1
        labels.append(link.to_node)
        for k in range(len(labels) - 1):
            a, b, seg = labels[k], labels[k + 1], float(cum[k + 1] - cum[k])
            if (a, b) in segments:      # two links between the same two nodes, straight:
                continue                # the first one keeps the segment
            graph.add_edge(a, b)
            graph.add_edge(b, a)
            segments[(a, b)] = (link.id, 1, float(cum[k]), seg)
            segments[(b, a)] = (link.id, -1, float(cum[k + 1]), seg)
    network._cache[key] = (graph, segments)
    return graph, segments


def _match_leuven(network, x, y, noise_m, max_distance_m, simplify_m: float = 0.0):
    """leuvenmapmatching on the fixes (x, y) [m]: per fix link id, direction, station [m],
    distance [m]; and the ids of the other links its route runs on before the next fix
    (the path's non-emitting states; :func:`_fill_from_route` uses them)."""
    quiet = logging.getLogger("be.kuleuven.cs.dtai.mapmatching")
    if quiet.level == logging.NOTSET:   # its INFO lines (one per restart) are not ours to show
        quiet.setLevel(logging.WARNING)
    graph, segments = _leuven_map(network, simplify_m)
    n = len(x)
    link = np.full(n, "", dtype=object)
    direction = np.zeros(n, np.int8)
    station, distance = np.full(n, np.nan), np.full(n, np.nan)
    between: list[list[str]] = [[] for _ in range(n)]
    path = list(zip(y.tolist(), x.tolist()))
    start = 0
    while start < n:
        matcher = DistanceMatcher(graph, max_dist=max_distance_m, max_dist_init=max_distance_m,
                                  obs_noise=noise_m, obs_noise_ne=2 * noise_m,
                                  dist_noise=noise_m, non_emitting_states=True,
                                  max_lattice_width=5)
        _, last = matcher.match(path[start:])
        states = matcher.lattice_best or []
        best = [m for m in states if m.is_emitting()]
        for m in states:
            if not m.is_emitting() and (m.edge_m.l1, m.edge_m.l2) in segments:
                ids = between[start + m.obs]
                link_id = segments[(m.edge_m.l1, m.edge_m.l2)][0]
                if not ids or ids[-1] != link_id:
                    ids.append(link_id)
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
    return link, direction, station, distance, between


# --------------------------------------------------------------------------- fast path
def _spaced_fixes(x, y, spacing_m: float) -> np.ndarray:
    """Indices of the fixes (x, y) [m] kept for the matcher: each the first at least
    ``spacing_m`` [m] in a straight line from the previous one kept, or whose track from it
    reaches 2 x ``spacing_m`` (a turn or a loop back); the first and the last fix are always
    kept. The track is the length of the line through the fixes at least ``spacing_m`` / 4
    apart (through every fix, the GPS error would add to it: +60 % at 10 m and 1 Hz)."""
    n = len(x)
    if n < 3:
        return np.arange(n, dtype=np.intp)
    sub = _greedy_spaced(x, y, spacing_m / 4.0, np.zeros(n), np.inf)
    steps = np.hypot(np.diff(x[sub]), np.diff(y[sub]))
    at_sub = np.zeros(n, np.intp)
    at_sub[sub] = np.arange(len(sub))
    track = np.concatenate([[0.0], np.cumsum(steps)])[np.maximum.accumulate(at_sub)]
    return _greedy_spaced(x, y, spacing_m, track, 2.0 * spacing_m)


def _greedy_spaced(x, y, spacing_m, track, track_m) -> np.ndarray:
    """Greedy: from the first fix, the next kept is the first at least ``spacing_m`` [m] in a
    straight line or ``track_m`` [m] of ``track`` from the last kept; and the last fix."""
    n = len(x)
    keep, k, limit = [0], 0, spacing_m * spacing_m
    while k < n - 1:
        j, w, nxt = k + 1, 32, -1
        while j < n:   # search ahead in growing windows: one numpy call per kept fix
            stop = min(n, j + w)
            far = (x[j:stop] - x[k]) ** 2 + (y[j:stop] - y[k]) ** 2 >= limit
            hit = np.flatnonzero(far | (track[j:stop] - track[k] >= track_m))
            if hit.size:
                nxt = j + int(hit[0])
                break
            j, w = stop, 2 * w
        if nxt < 0:
            break
        keep.append(nxt)
        k = nxt
    if keep[-1] != n - 1:
        keep.append(n - 1)
    return np.asarray(keep, dtype=np.intp)


def hmm_spacing(network: Network, spacing_m: float) -> float:
    """The spacing [m] :func:`match_track`'s fast path uses: ``spacing_m``, at most half the
    network's median link length (the matcher needs fixes on nearly every link: with sparse
    fixes over links shorter than their spacing it chose wrong routes — a 120 m grid at 200 m
    spacing put 0.43 of a pass on the true link, at 60 m 0.95 as with every fix)."""
    if "median_link_m" not in network._cache:
        network._cache["median_link_m"] = float(np.median(
            [link.length_m for link in network.links.values()]))
    return float(min(spacing_m, 0.5 * network._cache["median_link_m"]))


def _link_ends(network: Network) -> dict[str, tuple[int, int]]:
    """Link id -> (from node, to node), and node -> ids of the links with an end there.
    Cached on the network."""
    if "ends" not in network._cache:
        at: dict[int, list[str]] = {}
        for link in network.links.values():
            for node in {link.from_node, link.to_node}:
                at.setdefault(node, []).append(link.id)
        network._cache["ends"] = ({l.id: (l.from_node, l.to_node)
                                   for l in network.links.values()}, at)
    return network._cache["ends"]


def _candidates(network: Network, a: str, b: str,
                route: tuple[str, ...] = ()) -> list[tuple[str, int]]:
    """(link id, first-guess direction) the fixes between a kept fix on link ``a`` and the
    next on link ``b`` may be on: ``a`` and ``b`` (direction 0: taken from the kept fix), the
    links of the matcher's ``route`` between them, and, if ``a`` and ``b`` share no node and
    no route is known, every link with an end at each of them (a junction in between). A link
    in between gets the direction it is entered by from ``a``'s side. ``""`` is unmatched."""
    ends, at = _link_ends(network)
    out = [(l, 0) for l in dict.fromkeys((a, b)) if l]
    if not (a and b):
        return out
    if route:
        chain = [c for c in dict.fromkeys(route) if c not in (a, b)]
    elif not set(ends[a]) & set(ends[b]):
        chain = [c for node in dict.fromkeys(ends[a]) for c in at[node]
                 if c not in (a, b) and set(ends[c]) & set(ends[b])]
    else:
        chain = []
    prev = set(ends[a])
    for c in dict.fromkeys(chain):
        f, t = ends[c]
        out.append((c, -1 if (t in prev and f not in prev) else 1))
        prev = set(ends[c])
    return out


def _fill_from_route(network: Network, x, y, kept, got, max_distance_m: float):
    """Every fix (x, y) [m] put on the route the library found at the fixes ``kept``
    (``got``: their link, direction, station [m], distance [m], optionally the links the
    route runs on after each): a fix between two kept fixes
    is projected onto the candidate links of :func:`_candidates` (shapely, vectorised over
    all fix-link pairs) and put on the nearest; unmatched if that is farther than
    ``max_distance_m`` [m]. Returns the four per-fix arrays; the kept fixes keep the
    library's link and direction, their station and distance are recomputed on the link's
    geometry. The direction is a first guess (:func:`direction_by_run` sets it)."""
    n = len(x)
    k_link, k_dir, k_st, k_dist = got[:4]
    k_route = got[4] if len(got) > 4 else [()] * len(kept)
    link = np.full(n, "", dtype=object)
    direction = np.zeros(n, np.int8)
    station, distance = np.full(n, np.nan), np.full(n, np.nan)
    link[kept], direction[kept], station[kept], distance[kept] = k_link, k_dir, k_st, k_dist
    fix_idx, pair_link, pair_dir = [], [], []
    memo: dict[tuple, list[tuple[str, int]]] = {}
    for q in range(len(kept) - 1):
        i0, i1 = int(kept[q]), int(kept[q + 1])
        if i1 - i0 < 2:
            continue
        a, b, route = str(k_link[q]), str(k_link[q + 1]), tuple(k_route[q])
        cands = memo.get((a, b, route))
        if cands is None:
            cands = memo[(a, b, route)] = _candidates(network, a, b, route)
        for c, d in cands:
            if d == 0:   # a kept fix's link: its direction
                d = int(k_dir[q]) if c == a else int(k_dir[q + 1])
            fix_idx.append(np.arange(i0 + 1, i1))
            pair_link.append(c)
            pair_dir.append((d, i1 - i0 - 1))
    on = np.flatnonzero(link != "")   # the kept fixes: station and distance on the link itself
    geoms = np.array([network.links[c].geometry for c in link[on]], dtype=object)
    points = shapely.points(x[on], y[on])
    station[on] = shapely.line_locate_point(geoms, points)
    distance[on] = shapely.distance(geoms, points)
    if not fix_idx:
        return link, direction, station, distance
    counts = np.array([m for _, m in pair_dir])
    fixes = np.concatenate(fix_idx)
    links = np.repeat(np.array(pair_link, dtype=object), counts)
    dirs = np.repeat(np.array([d for d, _ in pair_dir], np.int8), counts)
    geoms = np.array([network.links[c].geometry for c in pair_link], dtype=object)
    geoms = np.repeat(geoms, counts)
    points = shapely.points(x[fixes], y[fixes])
    dist = shapely.distance(geoms, points)
    order = np.lexsort((dist, fixes))                        # per fix, the nearest link first
    first = order[np.r_[True, fixes[order][1:] != fixes[order][:-1]]]
    first = first[dist[first] <= max_distance_m]
    i = fixes[first]
    link[i], direction[i], distance[i] = links[first], dirs[first], dist[first]
    station[i] = shapely.line_locate_point(geoms[first], points[first])
    return link, direction, station, distance


# --------------------------------------------------------------------------- prepared map
def _fingerprint(network: Network) -> str:
    """A hash of the links' ids, end nodes and coordinates [m]: a prepared map is refused for
    any other network."""
    h = hashlib.sha256()
    for link in network.links.values():
        h.update(f"{link.id}|{link.from_node}|{link.to_node}|".encode())
        h.update(np.asarray(link.geometry.coords, float).tobytes())
    return h.hexdigest()


def prepare_map(network: Network, path) -> Path:
    """Build leuvenmapmatching's graphs of ``network`` (all vertices, and thinned for the fast
    path) and write them to ``path`` (a pickle, with a fingerprint of the network), so that
    other processes load them with :func:`load_map` instead of building them (measured on the
    120 km network: see the module's docstring). Returns the path."""
    maps = {}
    for simplify_m in (0.0, HMM_SIMPLIFY_M):
        graph, segments = _leuven_map(network, simplify_m)
        maps[simplify_m] = (graph.serialize(), segments)
    path = Path(path)
    with path.open("wb") as f:
        pickle.dump({"fingerprint": _fingerprint(network), "maps": maps}, f,
                    protocol=pickle.HIGHEST_PROTOCOL)
    return path


def load_map(network: Network, path) -> Network:
    """Read the graphs written by :func:`prepare_map` for ``network`` into its cache (the
    later :func:`match_track` calls use them); returns ``network``. Refused
    (:class:`InputError`) if the file is missing or was prepared for another network. A
    pickle: load only files your own workflow wrote."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such prepared map")
    with path.open("rb") as f:
        data = pickle.load(f)   # noqa: S301 -- the workflow's own file
    if not isinstance(data, dict) or data.get("fingerprint") != _fingerprint(network):
        raise InputError(f"{path}: the map was prepared for another network")
    for simplify_m, (graph, segments) in data["maps"].items():
        key = "leuven" if not simplify_m else f"leuven@{simplify_m:g}"
        network._cache[key] = (InMemMap.deserialize(graph), segments)
    return network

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
