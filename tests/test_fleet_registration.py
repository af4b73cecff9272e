"""Registration of fleet passes to each other: a pass shifted and stretched by known amounts is
put back within 0.5 m (and the GPS stationing alone would not be); a pass over another road is
reported, not aligned; the road under a simulated pass is the links' profiles along its route."""
import numpy as np
import pytest

from roadpipe.fleet import passes, registration, simulate
from roadpipe.io import InputError
from roadpipe.physics import assess


@pytest.fixture(scope="module")
def world():
    net = simulate.simulate_network(rows=3, cols=3, spacing_m=650.0, seed=0)
    return net, passes.link_profiles(net, seed=0)


def _long_link(net):
    return max(net.links, key=lambda i: net.links[i].length_m)


def noisy_piece(lp, length_m, offset_m, scale, rng, noise_share=0.3, pass_id="p",
                vehicle_id="v", link_id="L", lo_m=5.0):
    """A pass's piece: GPS station s maps to the true station centre + offset + scale (s - c);
    its elevations the truth there plus band-limited noise of ``noise_share`` x the band rms."""
    c = 0.5 * length_m
    s = np.arange(lo_m, length_m - 5.0, 0.25)
    true = c + offset_m + scale * (s - c)
    z = lp.at(true)
    band = assess.bandpass(z, 0.25, (1.0, 50.0))
    noise = assess.bandpass(rng.standard_normal(s.size), 0.25, (0.6, 50.0))
    z = z + noise / np.std(noise) * noise_share * np.std(band)
    return passes.PassPiece(link_id, 1, s, z, pass_id, vehicle_id, s.copy()), true


def test_a_shifted_and_stretched_pass_is_registered_within_half_a_metre(world):
    net, prof = world
    link_id = _long_link(net)
    L = net.links[link_id].length_m
    assert L >= 200
    rng = np.random.default_rng(1)
    ref_grid = np.arange(0.0, L + 0.125, 0.25)
    ref = prof[link_id].at(ref_grid)
    piece, true = noisy_piece(prof[link_id], L, 7.3, 1.004, rng, link_id=link_id)
    gps_error = np.sqrt(np.mean((piece.station_m - true) ** 2))
    assert gps_error > 2.0          # negative control: the stationing alone is metres off
    al = registration.align_profiles(ref_grid, ref, piece.station_m, piece.elevation_m)
    err = np.sqrt(np.mean((al.station(piece.station_m) - true) ** 2))
    assert err < 0.5, err
    assert abs(al.scale - 1.004) < 5e-4
    assert al.correlation > 0.8 and al.sharpness > registration.MIN_SHARPNESS


def test_passes_registered_to_each_other_within_half_a_metre(world):
    net, prof = world
    link_id = _long_link(net)
    L = net.links[link_id].length_m
    rng = np.random.default_rng(2)
    pieces, truths = [], []
    for k in range(6):
        pc, tr = noisy_piece(prof[link_id], L, rng.normal(0, 3), 1 + rng.normal(0, 0.003), rng,
                             pass_id=f"p{k}", link_id=link_id, lo_m=5.0 + 40 * (k % 2))
        pieces.append(pc)
        truths.append(tr)
    reg = registration.register_link(pieces, L)
    assert all(r.aligned for r in reg.registrations)
    errors = [r.station(p.station_m) - t for p, r, t in zip(pieces, reg.registrations, truths)]
    common = np.mean([e.mean() for e in errors])
    relative = np.sqrt(np.mean(np.concatenate([e - common for e in errors]) ** 2))
    assert relative < 0.5, relative
    gps = np.sqrt(np.mean(np.concatenate([p.station_m - t for p, t in zip(pieces, truths)]) ** 2))
    assert gps > 1.0                # negative control


def test_a_pass_over_another_road_is_reported_not_aligned(world):
    net, prof = world
    ids = sorted(net.links, key=lambda i: -net.links[i].length_m)
    link_id, other = ids[0], ids[1]
    L = net.links[link_id].length_m
    rng = np.random.default_rng(3)
    pieces = [noisy_piece(prof[link_id], L, rng.normal(0, 2), 1.0, rng, pass_id=f"p{k}",
                          link_id=link_id)[0] for k in range(4)]
    # a pass labelled with this link whose profile is another link's road
    wrong, _ = noisy_piece(prof[other], min(L, net.links[other].length_m), 0.0, 1.0, rng,
                           pass_id="wrong", link_id=link_id)
    reg = registration.register_link(pieces + [wrong], L)
    by_id = {r.pass_id: r for r in reg.registrations}
    assert not by_id["wrong"].aligned
    assert "correlation" in by_id["wrong"].reason or "sharp" in by_id["wrong"].reason
    assert all(by_id[f"p{k}"].aligned for k in range(4))


def test_register_link_refuses_pieces_of_several_links(world):
    net, prof = world
    a = passes.PassPiece("A", 1, np.arange(100.0), np.zeros(100), "p", "v")
    b = passes.PassPiece("B", 1, np.arange(100.0), np.zeros(100), "q", "v")
    with pytest.raises(InputError, match="one link"):
        registration.register_link([a, b], 100.0)


def test_road_under_a_pass_is_the_links_profiles_along_its_route(world):
    net, prof = world
    p = simulate.simulate_pass(net, seed=4, length_m=2000.0, noise_m=0.0)
    start = passes.pass_start_m(net, p.link_id[0], int(p.direction[0]), p.station_m[0])
    road = passes.road_under_pass(prof, net, p.route, start, 1900.0)
    # the simulator's own truth at its fixes agrees with the road's per-sample truth
    d_fix = p.speed_kmh / 3.6 * p.time_s
    inside = d_fix <= 1900.0
    k = np.searchsorted(road.distance_m, d_fix[inside])
    k = np.clip(k, 0, road.distance_m.size - 1)
    same = road.link_id[k] == p.link_id[inside]
    assert same.mean() > 0.97
    assert np.max(np.abs(road.station_m[k][same] - p.station_m[inside][same])) < 0.3
    # elevations are the link's profile at that station, reversed links included
    for j in range(0, road.distance_m.size, 997):
        lp = prof[road.link_id[j]]
        assert road.elevation_m[j] == pytest.approx(float(lp.at(road.station_m[j])), abs=1e-12)
    assert set(road.direction) <= {-1, 1}
    # continuous at the nodes: every link's profile is 0 at both ends
    for lp in prof.values():
        assert lp.elevation_m[0] == pytest.approx(0.0, abs=1e-12)
        assert float(lp.at(lp.length_m)) == pytest.approx(0.0, abs=1e-12)
    assert len({lp.iso_class for lp in prof.values()}) >= 2      # classes are mixed


def test_cut_by_link_puts_a_pass_on_its_links(world):
    net, prof = world
    p = simulate.simulate_pass(net, seed=5, length_m=2500.0, noise_m=0.0)
    d_fix = p.speed_kmh / 3.6 * p.time_s
    lengths = {i: l.length_m for i, l in net.links.items()}
    runs = passes.link_stationing(d_fix, p.link_id, p.direction, p.station_m, lengths)
    assert {r.link_id for r in runs} <= {i for i, _ in p.route}
    x = np.arange(0.0, d_fix[-1], 0.25)
    start = passes.pass_start_m(net, p.link_id[0], int(p.direction[0]), p.station_m[0])
    road = passes.road_under_pass(prof, net, p.route, start, float(x[-1]))
    pieces = passes.cut_by_link(road.distance_m, road.elevation_m, runs, "p")
    assert pieces
    for pc in pieces:
        # with exact fixes the stationing is exact: the piece is its link's profile
        assert np.all(np.diff(pc.station_m) > 0)
        np.testing.assert_allclose(pc.elevation_m, prof[pc.link_id].at(pc.station_m), atol=2e-4)
