"""Fusion of registered passes: the fused IRI of many noisy passes is closer to the truth than
one pass's; its interval covers the truth about as often as it says; a vehicle 10 % high is
found and its bias removed; an outlier pass is rejected with a reason."""
import numpy as np
import pytest

from roadpipe.fleet import fusion, passes, simulate
from roadpipe.physics import assess


@pytest.fixture(scope="module")
def world():
    net = simulate.simulate_network(rows=3, cols=3, spacing_m=650.0, seed=1)
    return net, passes.link_profiles(net, seed=1)


def noisy_pieces(lp, link_id, length_m, n, rng, noise_share=0.1, gains=None, vehicles=None,
                 offset_sd_m=1.0, gain_sd=0.04):
    """n passes over a link: the truth at stations off by a GPS offset, times the vehicle's
    gain and a pass's own random gain (sd ``gain_sd``: payload, speed, the reconstruction's
    error), plus band-limited noise of ``noise_share`` x the profile's band rms."""
    out = []
    for k in range(n):
        s = np.arange(2.0, length_m - 2.0, 0.25)
        off = rng.normal(0, offset_sd_m)
        z = lp.at(0.5 * length_m + off + (s - 0.5 * length_m))
        band = np.std(assess.bandpass(z, 0.25, (1.0, 50.0)))
        noise = assess.bandpass(rng.standard_normal(s.size), 0.25, (0.6, 50.0))
        g = (1.0 if gains is None else gains[k]) * np.exp(rng.normal(0.0, gain_sd))
        z = g * z + noise / np.std(noise) * noise_share * band
        v = "v" if vehicles is None else vehicles[k]
        out.append(passes.PassPiece(link_id, 1, s, z, f"{link_id}p{k}", v, s.copy()))
    return out


def truth_iri(lp, length_m, segment_m=100.0):
    grid = np.arange(0.0, length_m + 0.125, 0.25)
    return fusion.segment_iri(lp.at(grid), 0.25, segment_m)


def _errors(net, prof, n, rng, links=6, **kw):
    errs, covered = [], []
    for link_id, link in list(net.links.items())[:links]:
        L = link.length_m
        pcs = noisy_pieces(prof[link_id], link_id, L, n, rng, **kw)
        nf = fusion.fuse_network({link_id: pcs}, {link_id: L})
        seg = nf.links[link_id].segments[100.0]
        t = truth_iri(prof[link_id], L)[:seg.iri_m_per_km.size]
        ok = np.isfinite(seg.iri_m_per_km)
        errs += list(np.log(seg.iri_m_per_km[ok] / t[ok]))
        covered += list((seg.lower[ok] <= t[ok]) & (t[ok] <= seg.upper[ok]))
    return np.abs(errs), np.array(covered)


def test_fused_iri_of_ten_passes_is_closer_to_the_truth_than_one_pass(world):
    net, prof = world
    one, _ = _errors(net, prof, 1, np.random.default_rng(10), noise_share=0.03)
    ten, _ = _errors(net, prof, 10, np.random.default_rng(11), noise_share=0.03)
    assert np.median(ten) < 0.6 * np.median(one), (np.median(ten), np.median(one))
    assert np.median(ten) < 0.02


def test_interval_coverage_is_in_a_sane_band(world):
    net, prof = world
    _, cov = _errors(net, prof, 5, np.random.default_rng(12), links=10)
    assert cov.size >= 30
    assert 0.7 <= cov.mean() <= 1.0, cov.mean()


def test_interval_narrows_with_more_passes(world):
    net, prof = world
    link_id = max(net.links, key=lambda i: net.links[i].length_m)
    L = net.links[link_id].length_m
    widths = []
    for n in (2, 10):
        pcs = noisy_pieces(prof[link_id], link_id, L, n, np.random.default_rng(13))
        # without the floor (the error no number of passes removes) the width goes as 1/sqrt(n)
        nf = fusion.fuse_network({link_id: pcs}, {link_id: L}, floor_log_sd=0.0)
        seg = nf.links[link_id].segments[100.0]
        widths.append(np.nanmedian(np.log(seg.upper / seg.lower)))
    assert widths[1] < 0.7 * widths[0], widths


def test_a_vehicle_ten_percent_high_is_detected_and_removed(world):
    net, prof = world
    rng = np.random.default_rng(14)
    vehicles = ["a", "b", "c"] * 3
    gains = [1.10 if v == "c" else 1.0 for v in vehicles]
    pieces, lengths = {}, {}
    for link_id, link in list(net.links.items())[:6]:
        lengths[link_id] = link.length_m
        pieces[link_id] = noisy_pieces(prof[link_id], link_id, link.length_m, len(vehicles), rng,
                                       noise_share=0.05, gains=gains, vehicles=vehicles,
                                       gain_sd=0.015)
    nf = fusion.fuse_network(pieces, lengths)
    b = nf.vehicle_bias
    assert b["c"].factor / b["a"].factor == pytest.approx(1.10, abs=0.02)
    assert b["b"].factor / b["a"].factor == pytest.approx(1.00, abs=0.02)
    assert b["c"].log_se < 0.02
    # anchored on the calibrated vehicles, the biased one's factor is its own, and removed
    anchored = fusion.fuse_network(pieces, lengths, reference_vehicles=["a", "b"])
    raw = fusion.fuse_network(pieces, lengths, remove_vehicle_bias=False)
    assert anchored.vehicle_bias["c"].factor == pytest.approx(1.10, abs=0.02)

    def bias(nf_):
        e = []
        for link_id, lf in nf_.links.items():
            seg = lf.segments[100.0]
            t = truth_iri(prof[link_id], lengths[link_id])[:seg.iri_m_per_km.size]
            e += list(np.log(seg.iri_m_per_km / t)[np.isfinite(seg.iri_m_per_km)])
        return float(np.median(e))

    assert abs(bias(anchored)) < abs(bias(raw)) - 0.015, (bias(anchored), bias(raw))


def test_an_outlier_pass_is_rejected_with_a_reason(world):
    net, prof = world
    link_id = max(net.links, key=lambda i: net.links[i].length_m)
    L = net.links[link_id].length_m
    rng = np.random.default_rng(15)
    pcs = noisy_pieces(prof[link_id], link_id, L, 6, rng)
    bad = pcs[2]
    pcs[2] = passes.PassPiece(bad.link_id, 1, bad.station_m, 1.8 * bad.elevation_m,
                              bad.pass_id, "other", bad.distance_m)
    lf = fusion.fuse_network({link_id: pcs}, {link_id: L}, remove_vehicle_bias=False).links[link_id]
    reasons = dict(lf.rejected)
    assert bad.pass_id in reasons and "outlier" in reasons[bad.pass_id]
    assert bad.pass_id not in lf.weights and len(lf.weights) == 5


def test_vehicle_biases_without_shared_segments_are_unknown():
    b = fusion.vehicle_biases([("a", ("L", 0), 2.0), ("b", ("L", 1), 3.0)])
    assert b["a"].factor == 1.0 and not np.isfinite(b["a"].log_se)
