"""Map matching on simulated passes with known truth: link, direction and station of each fix,
a pass driven the other way, and controls that must fail (a wrong network, far-off fixes).
The tests use match_track's default, the fast path (the HMM on fixes ~200 m apart); the fast
path against every fix in the HMM, and the prepared map's round trip, at the end."""
import numpy as np
import pytest
from shapely.geometry import Point

from roadpipe.fleet import matching, simulate
from roadpipe.fleet import network as fnet
from roadpipe.io import InputError


@pytest.fixture(scope="module")
def net():
    # ~4 km irregular 3 x 3 grid: junctions, bends and a dead end or two
    return simulate.simulate_network(rows=3, cols=4, spacing_m=400.0, seed=11)


@pytest.fixture(scope="module")
def drive(net):
    # 5 m white GPS errors per axis, 1 Hz at 50 km/h over ~2.5 km (~180 fixes)
    return simulate.simulate_pass(net, seed=5, length_m=2500.0, noise_m=5.0, rate_hz=1.0)


@pytest.fixture(scope="module")
def matched(net, drive):
    return matching.match_track(net, drive.lat_deg, drive.lon_deg, noise_m=5.0)


def test_five_metre_pass_matched_link_direction_and_station(drive, matched):
    assert len(drive.route) >= 4   # the pass goes through junctions
    right = matched.link_id == drive.link_id
    assert right.mean() > 0.95
    assert (right & (matched.direction == drive.direction)).mean() > 0.95
    err = np.abs(matched.station_m - drive.station_m)[right]
    # the station error is the along-track part of the GPS error: |N(0, 5 m)| has median
    # 3.4 m and 90th percentile 8.2 m; a matcher that puts fixes at the wrong place along
    # the link (or a station measured from the wrong end) fails these
    assert np.median(err) < 5.0
    assert np.percentile(err, 90) < 12.0
    assert np.nanmax(matched.distance_m) < 30.0


def test_reversed_pass_gets_the_reversed_direction(net, drive, matched):
    back = simulate.reversed_pass(drive)
    m = matching.match_track(net, back.lat_deg, back.lon_deg, noise_m=5.0)
    right = m.link_id == back.link_id
    assert right.mean() > 0.95
    assert (right & (m.direction == back.direction)).mean() > 0.95
    # the same fixes, the other way: the directions are the forward match's, flipped
    assert np.mean(m.direction[::-1] == -matched.direction) > 0.95


def test_ten_hertz_fixes_keep_their_direction(net):
    # fixes 1.4 m apart with 5 m errors: the matcher alone flips direction at many fixes
    p = simulate.simulate_pass(net, seed=8, length_m=500.0, noise_m=5.0, rate_hz=10.0)
    m = matching.match_track(net, p.lat_deg, p.lon_deg, noise_m=5.0)
    right = m.link_id == p.link_id
    assert right.mean() > 0.95
    assert (right & (m.direction == p.direction)).mean() > 0.95


def test_wrong_network_fails_the_same_bounds(drive):
    # negative control: the same fixes on another network cannot score as on their own
    other = simulate.simulate_network(rows=3, cols=4, spacing_m=400.0, seed=12)
    m = matching.match_track(other, drive.lat_deg, drive.lon_deg, noise_m=5.0)
    ids_right = m.link_id == drive.link_id
    err = np.abs(m.station_m - drive.station_m)[ids_right]
    assert ids_right.mean() < 0.95 or np.median(err) > 5.0


def test_far_and_missing_fixes_are_left_unmatched(net, drive):
    lat, lon = drive.lat_deg.copy(), drive.lon_deg.copy()
    lat[10:15] = np.nan
    x, y = net.to_local(lat[40:45], lon[40:45])
    lat[40:45], lon[40:45] = net.to_wgs84(x + 2000.0, y)   # 2 km off the network
    m = matching.match_track(net, lat, lon, noise_m=5.0)
    for sl in (slice(10, 15), slice(40, 45)):
        assert (m.link_id[sl] == "").all() and (m.direction[sl] == 0).all()
        assert np.isnan(m.station_m[sl]).all()
    right = m.link_id == drive.link_id
    assert right[50:].mean() > 0.95   # matching goes on after the gap


def test_direction_by_run_takes_the_stations_trend():
    link = np.array(["a"] * 6 + ["b"] * 4 + [""] * 2, dtype=object)
    d = np.array([1, -1, 1, -1, -1, 1, 1, 1, -1, 1, 0, 0], np.int8)
    s = np.array([0, 2, 1, 5, 6, 8, 50, 40, 30, 20, np.nan, np.nan])
    out = matching.direction_by_run(link, d, s)
    assert out.tolist() == [1] * 6 + [-1] * 4 + [0, 0]


def test_direction_by_run_splits_a_u_turn():
    # a dead end: along the link to its end and back, 1 Hz, 14 m per fix, 5 m errors
    rng = np.random.default_rng(3)
    s = np.concatenate([np.arange(0, 280, 14.0), np.arange(280, 0, -14.0)]) + rng.normal(0, 5, 40)
    out = matching.direction_by_run(np.array(["a"] * 40, dtype=object), np.ones(40, np.int8), s)
    assert (out[:19] == 1).all() and (out[21:] == -1).all()
    # and a straight run is not split by its noise
    s = np.arange(0, 560, 14.0) + rng.normal(0, 5, 40)
    out = matching.direction_by_run(np.array(["a"] * 40, dtype=object), -np.ones(40, np.int8), s)
    assert (out == 1).all()


def test_dead_end_u_turn_matched_both_ways(net):
    ends = [n for n in net.nodes if net.degree(n) == 1]
    assert ends, "the test network needs a dead end"
    link = next(l for l in net.links.values() if ends[0] in (l.from_node, l.to_node))
    towards = 1 if link.to_node == ends[0] else -1
    p = simulate.simulate_pass(net, seed=4, start=(link.id, towards),
                               length_m=2 * link.length_m + 200.0, noise_m=5.0)
    assert p.route[:2] == ((link.id, towards), (link.id, -towards))
    m = matching.match_track(net, p.lat_deg, p.lon_deg, noise_m=5.0)
    right = m.link_id == p.link_id
    assert (right & (m.direction == p.direction)).mean() > 0.9


def test_bad_inputs_refused(net):
    with pytest.raises(InputError, match="3 latitudes but 2 longitudes"):
        matching.match_track(net, [1, 2, 3], [1, 2])
    with pytest.raises(InputError, match="unknown library"):
        matching.match_track(net, [1.0], [1.0], library="osrm")
    with pytest.raises(InputError, match="hmm_spacing_m must be >= 0"):
        matching.match_track(net, [1.0], [1.0], hmm_spacing_m=-5.0)


def test_drive_matched_on_a_network_built_from_tracks():
    # without a user network: links from three drives' tracks, then a fourth drive matched
    truth = simulate.simulate_network(rows=3, cols=3, spacing_m=500.0, seed=2)
    drives = [simulate.simulate_pass(truth, seed=s, length_m=2500.0, noise_m=5.0)
              for s in range(4)]
    built = fnet.network_from_tracks([(p.lat_deg, p.lon_deg) for p in drives[:3]])
    p = drives[3]
    m = matching.match_track(built, p.lat_deg, p.lon_deg, noise_m=5.0)
    x, y = built.to_local(*truth.to_wgs84(p.x_true_m, p.y_true_m))
    on_built = np.array([built.links[i].geometry.distance(Point(a, b)) < 15.0 if i else False
                         for i, a, b in zip(m.link_id, x, y)])
    covered = np.array([min(l.geometry.distance(Point(a, b)) for l in built.links.values())
                        < 15.0 for a, b in zip(x, y)])
    # where the built network has the road, the fix is put on it (its true position is within
    # 15 m of the matched link)
    assert covered.mean() > 0.3
    assert on_built[covered].mean() > 0.95


@pytest.fixture(scope="module")
def small_net():
    # ~4 km irregular 3 x 3 grid, links ~400 m: several links and junctions per pass
    return simulate.simulate_network(rows=3, cols=3, spacing_m=400.0, seed=3)


@pytest.fixture(scope="module")
def small_passes(small_net):
    # three passes, 5 m errors at 1 Hz, each with its full-HMM match
    out = []
    for seed in range(3):
        p = simulate.simulate_pass(small_net, seed=seed, length_m=2500.0, noise_m=5.0)
        out.append((p, matching.match_track(small_net, p.lat_deg, p.lon_deg, noise_m=5.0,
                                            hmm_spacing_m=None)))
    return out


@pytest.mark.parametrize("spacing_m", [100.0, 200.0])
def test_fast_path_puts_fixes_on_the_hmm_route(small_net, small_passes, spacing_m):
    # the HMM on fixes >= spacing apart, the others projected onto its route: as right as the
    # full HMM, and on the same links at most fixes
    for p, full in small_passes:
        fast = matching.match_track(small_net, p.lat_deg, p.lon_deg, noise_m=5.0,
                                    hmm_spacing_m=spacing_m)
        right = fast.link_id == p.link_id
        assert (right & (fast.direction == p.direction)).mean() >= 0.97
        assert np.mean(fast.link_id == full.link_id) >= 0.95
        err = np.abs(fast.station_m - p.station_m)[right]
        assert np.median(err) < 5.0   # |N(0, 5 m)|: median 3.4 m
        assert np.nanmax(fast.distance_m) < 30.0


def test_fast_path_leaves_far_fixes_unmatched(small_net):
    p = simulate.simulate_pass(small_net, seed=1, length_m=2500.0, noise_m=5.0)
    lat, lon = p.lat_deg.copy(), p.lon_deg.copy()
    x, y = small_net.to_local(lat[60:64], lon[60:64])
    lat[60:64], lon[60:64] = small_net.to_wgs84(x + 2000.0, y)   # 2 km off the network
    m = matching.match_track(small_net, lat, lon, noise_m=5.0, hmm_spacing_m=100.0)
    assert (m.link_id[60:64] == "").all() and (m.direction[60:64] == 0).all()
    right = m.link_id == p.link_id
    assert right[70:].mean() > 0.95


def test_spaced_fixes_are_the_spacing_apart():
    x, y = np.arange(0.0, 1000.0, 14.0), np.zeros(72)
    kept = matching._spaced_fixes(x, y, 100.0)
    assert kept[0] == 0 and kept[-1] == 71
    gaps = np.diff(x[kept])
    assert (gaps[:-1] >= 100.0).all() and (gaps[:-1] < 114.0).all()


def test_spaced_fixes_kept_around_a_loop():
    # a 100 m circle driven four times (2.5 km), 14 m steps: never 300 m from a kept fix in a
    # straight line, so fixes are kept by the track rule (600 m of track, ~680 m of circle)
    ang = np.arange(0.0, 2513.0, 14.0) / 50.0
    kept = matching._spaced_fixes(50.0 * np.cos(ang), 50.0 * np.sin(ang), 300.0)
    assert kept[0] == 0 and kept[-1] == len(ang) - 1
    assert 3 <= len(kept) - 2 <= 4   # interior kept fixes, one per ~680 m of the 2.5 km


def test_fast_path_spacing_at_most_half_the_median_link(small_net):
    short = simulate.simulate_network(rows=4, cols=4, spacing_m=120.0, seed=4)
    median = np.median([l.length_m for l in short.links.values()])
    assert matching.hmm_spacing(short, 200.0) == pytest.approx(0.5 * median)
    assert matching.hmm_spacing(small_net, 100.0) == 100.0


def test_prepared_map_round_trip(tmp_path, net, drive):
    path = matching.prepare_map(net, tmp_path / "net.map.pkl")
    fresh = simulate.simulate_network(rows=3, cols=4, spacing_m=400.0, seed=11)  # same network
    assert matching.load_map(fresh, path) is fresh
    lat, lon = drive.lat_deg[:60], drive.lon_deg[:60]
    for spacing_m in (None, 100.0):   # both graphs: all vertices and the fast path's
        a = matching.match_track(net, lat, lon, hmm_spacing_m=spacing_m)
        b = matching.match_track(fresh, lat, lon, hmm_spacing_m=spacing_m)
        assert (a.link_id == b.link_id).all() and (a.direction == b.direction).all()
        np.testing.assert_allclose(a.station_m, b.station_m, equal_nan=True)
    # negative controls: another network's map, and no file
    other = simulate.simulate_network(rows=3, cols=4, spacing_m=400.0, seed=12)
    with pytest.raises(InputError, match="prepared for another network"):
        matching.load_map(other, path)
    with pytest.raises(InputError, match="no such prepared map"):
        matching.load_map(other, tmp_path / "missing.pkl")
