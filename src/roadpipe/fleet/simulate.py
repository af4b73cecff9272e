"""Simulated road networks and GPS passes over them, with the truth known: the ground on which
map matching (and the later fleet stages) are measured.

* :func:`simulate_network` — a seeded, irregular grid of curved links with junctions; at the
  default size (9 x 9 nodes, 1 km apart, a fifth of the links dropped) about 120 km of links.
* :func:`simulate_pass` — a drive from part way along a link, on a random route (no U-turns
  except at dead ends), GPS fixes at ``rate_hz`` [Hz] with Gaussian errors of ``noise_m`` [m]
  per axis (white, or correlated in time), optionally a multipath jump; the true link,
  direction and station of every fix.
* :func:`reversed_pass` — the same fixes in reverse order (a pass the other way).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from shapely.geometry import LineString

from roadpipe.fleet.network import Network, network_from_lines
from roadpipe.io import InputError

#: Default origin of simulated networks (lat, lon) [deg]: Pretoria, South Africa.
DEFAULT_ORIGIN = (-25.7479, 28.2293)


def simulate_network(rows: int = 9, cols: int = 9, spacing_m: float = 1000.0,
                     drop_share: float = 0.2, jitter_share: float = 0.2,
                     bend_share: float = 0.08, vertex_spacing_m: float = 25.0,
                     seed: int = 0, origin: tuple[float, float] = DEFAULT_ORIGIN) -> Network:
    """A seeded irregular grid network.

    Nodes on a ``rows`` x ``cols`` grid ``spacing_m`` [m] apart, each moved by up to
    ``jitter_share`` x spacing in x and y; grid neighbours joined by links bent sideways by a
    smooth random curve (two sine harmonics, amplitude up to ``bend_share`` x the link's chord),
    vertices every ``vertex_spacing_m`` [m]; then ``drop_share`` of the links removed at random,
    each only if the network stays connected. Link ids are ``"L0"``, ``"L1"``, ...; the nodes
    are the grid's (junctions where three or four links remain, bends where two, dead ends
    where one). The default is ~120 km of links; ``rows=cols=3, spacing_m=400`` gives a
    ~4 km network for tests.
    """
    if rows < 2 or cols < 2 or spacing_m <= 0:
        raise InputError(f"simulate_network: need rows, cols >= 2 and spacing > 0 "
                         f"(got {rows}, {cols}, {spacing_m})")
    rng = np.random.default_rng(seed)
    pos = np.array([[c * spacing_m, r * spacing_m] for r in range(rows) for c in range(cols)])
    pos = pos - pos.mean(axis=0) + rng.uniform(-jitter_share, jitter_share, pos.shape) * spacing_m
    edges = [(r * cols + c, r * cols + c + 1) for r in range(rows) for c in range(cols - 1)]
    edges += [(r * cols + c, (r + 1) * cols + c) for r in range(rows - 1) for c in range(cols)]
    n_drop = int(round(drop_share * len(edges)))
    kept = list(edges)
    for k in rng.permutation(len(edges)):
        if n_drop == 0:
            break
        trial = [e for e in kept if e != edges[k]]
        if _connected(trial, rows * cols):
            kept, n_drop = trial, n_drop - 1
    lines = []
    for a, b in kept:
        pa, pb = pos[a], pos[b]
        chord = np.hypot(*(pb - pa))
        n = max(2, int(np.ceil(chord / vertex_spacing_m)) + 1)
        u = np.linspace(0.0, 1.0, n)
        amp = rng.uniform(-bend_share, bend_share, 2) * chord
        off = amp[0] * np.sin(np.pi * u) + amp[1] * np.sin(2 * np.pi * u)
        normal = np.array([-(pb - pa)[1], (pb - pa)[0]]) / chord
        xy = pa + np.outer(u, pb - pa) + np.outer(off, normal)
        lines.append(LineString(xy))
    return network_from_lines(lines, origin, [f"L{k}" for k in range(len(lines))])


def _connected(edges, n_nodes) -> bool:
    adj = {i: [] for i in range(n_nodes)}
    for a, b in edges:
        adj[a].append(b)
        adj[b].append(a)
    seen, todo = {0}, [0]
    while todo:
        for j in adj[todo.pop()]:
            if j not in seen:
                seen.add(j)
                todo.append(j)
    return len(seen) == n_nodes


@dataclass(frozen=True)
class SimulatedPass:
    """A simulated drive: the fixes, and the truth at each of them.

    ``time_s`` [s], ``lat_deg``/``lon_deg`` [deg] the GPS fixes (with errors); ``x_true_m``,
    ``y_true_m`` [m] the vehicle's true local position; ``link_id`` the true link,
    ``direction`` +1 along the link's geometry / -1 against it, ``station_m`` [m] the true
    station along the link (from its first vertex); ``route`` the (link id, direction)
    sequence driven; the parameters that made it."""

    time_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    x_true_m: np.ndarray
    y_true_m: np.ndarray
    link_id: np.ndarray
    direction: np.ndarray
    station_m: np.ndarray
    route: tuple[tuple[str, int], ...]
    noise_m: float
    rate_hz: float
    speed_kmh: float
    seed: int


def simulate_pass(network: Network, seed: int = 0, length_m: float = 3000.0,
                  speed_kmh: float = 50.0, rate_hz: float = 1.0, noise_m: float = 5.0,
                  noise_correlation_s: float = 0.0, jump_m: float = 0.0, jump_s: float = 10.0,
                  start: tuple[str, int] | None = None,
                  start_offset_m: float | None = None) -> SimulatedPass:
    """A drive of about ``length_m`` [m] through ``network`` at a constant ``speed_kmh``.

    The route starts ``start_offset_m`` [m] along ``start`` = (link id, direction), counted
    in the direction of travel (defaults: a random link and direction, a random offset — drives
    start part way along a link), and at each node goes on along a random other link (back
    along the same link only at a dead end), until ``length_m`` is driven. Fixes every
    1 / ``rate_hz`` [s] carry errors of standard deviation ``noise_m`` [m] in x and in y: white if
    ``noise_correlation_s`` is 0, else a first-order Gauss-Markov process of that time
    constant [s] (real GPS errors are correlated over tens of seconds). ``jump_m`` > 0 adds a
    multipath jump: an offset of ``jump_m`` [m] in a random direction for ``jump_s`` [s],
    starting at a random time in the middle third of the drive.
    """
    if not (rate_hz > 0 and speed_kmh > 0 and length_m > 0 and noise_m >= 0):
        raise InputError("simulate_pass: rate, speed and length must be > 0, noise >= 0")
    rng = np.random.default_rng(seed)
    ids = list(network.links)
    if start is None:
        start = (ids[rng.integers(len(ids))], int(rng.choice([-1, 1])))
    route = [start]
    first = network.links[start[0]].length_m
    offset = rng.uniform(0.0, first) if start_offset_m is None else float(start_offset_m)
    if not 0.0 <= offset < first:
        raise InputError(f"simulate_pass: start_offset_m {offset:g} is not within the first "
                         f"link's {first:.1f} m")
    driven = first - offset
    while driven < length_m:
        link_id, d = route[-1]
        link = network.links[link_id]
        node = link.to_node if d > 0 else link.from_node
        nxt = [i for i in network.links_at(node) if i != link_id] or [link_id]
        i = nxt[rng.integers(len(nxt))]
        nl = network.links[i]
        route.append((i, 1 if nl.from_node == node else -1))
        driven += nl.length_m
    lengths = np.array([network.links[i].length_m for i, _ in route])
    begin = np.concatenate([[0.0], np.cumsum(lengths)])
    speed = speed_kmh / 3.6
    t = np.arange(0.0, length_m / speed, 1.0 / rate_hz)
    s = offset + speed * t
    k = np.clip(np.searchsorted(begin, s, side="right") - 1, 0, len(route) - 1)
    along = s - begin[k]
    dirs = np.array([route[j][1] for j in k], np.int8)
    station = np.where(dirs > 0, along, lengths[k] - along)
    x, y = np.empty_like(s), np.empty_like(s)
    for j in np.unique(k):
        sel = k == j
        geom = network.links[route[j][0]].geometry
        p = [geom.interpolate(v) for v in station[sel]]
        x[sel] = [q.x for q in p]
        y[sel] = [q.y for q in p]
    err = rng.standard_normal((len(t), 2))
    if noise_correlation_s > 0:
        a = np.exp(-1.0 / (rate_hz * noise_correlation_s))
        for i in range(1, len(t)):
            err[i] = a * err[i - 1] + np.sqrt(1 - a * a) * err[i]
    err *= noise_m
    if jump_m > 0:
        t0 = rng.uniform(t[-1] / 3, 2 * t[-1] / 3)
        ang = rng.uniform(0, 2 * np.pi)
        on = (t >= t0) & (t < t0 + jump_s)
        err[on] += jump_m * np.array([np.cos(ang), np.sin(ang)])
    lat, lon = network.to_wgs84(x + err[:, 0], y + err[:, 1])
    link_ids = np.array([route[j][0] for j in k], dtype=object)
    return SimulatedPass(t, lat, lon, x, y, link_ids, dirs, station, tuple(route),
                         float(noise_m), float(rate_hz), float(speed_kmh), int(seed))


def reversed_pass(p: SimulatedPass) -> SimulatedPass:
    """The same fixes driven the other way: order reversed, time from 0 again, directions
    flipped, stations unchanged (a station is the link's, whichever way it is driven)."""
    rev = slice(None, None, -1)
    return replace(p, time_s=p.time_s[-1] - p.time_s[rev], lat_deg=p.lat_deg[rev],
                   lon_deg=p.lon_deg[rev], x_true_m=p.x_true_m[rev], y_true_m=p.y_true_m[rev],
                   link_id=p.link_id[rev], direction=(-p.direction[rev]).astype(np.int8),
                   station_m=p.station_m[rev],
                   route=tuple((i, -d) for i, d in reversed(p.route)))
