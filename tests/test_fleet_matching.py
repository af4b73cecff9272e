"""Map matching on simulated passes with known truth: link, direction and station of each fix,
a pass driven the other way, and controls that must fail (a wrong network, far-off fixes)."""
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
