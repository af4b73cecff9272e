"""The fleet map kept up to date by day (roadpipe.fleet.incremental): passes registered to fixed
references find their true offset; the fused IRI from day summaries is as close to the truth as
fusing every pass at once; a day's summary does not depend on the other days; a planted +30 %
segment is flagged and the unchanged ones mostly are not; the files round-trip."""
import numpy as np
import pandas as pd
import pytest

from roadpipe.fleet import fusion, incremental, passes, simulate
from roadpipe.physics import assess


@pytest.fixture(scope="module")
def world():
    net = simulate.simulate_network(rows=3, cols=3, spacing_m=650.0, seed=2)
    prof = passes.link_profiles(net, seed=2)
    # the five longest links (of ~10): enough to pool, quick to run
    lengths = dict(sorted(((k, link.length_m) for k, link in net.links.items()),
                          key=lambda kv: -kv[1])[:5])
    return net, prof, lengths


def piece(lp, link_id, L, rng, k, vehicle="v", gain=1.0, offset_m=0.0, factor=None):
    """A pass over the whole link: the truth at stations off by ``offset_m``, times ``gain``,
    plus band-limited noise of 5 % of the profile's band rms; ``factor`` (start_m, end_m,
    ratio): that stretch's amplitude scaled."""
    s = np.arange(2.0, L - 2.0, 0.25)
    z = lp.at(s + offset_m)
    if factor is not None:
        a, b, r = factor
        z = np.where((s + offset_m >= a) & (s + offset_m < b), r * z, z)
    band = np.std(assess.bandpass(z, 0.25, (1.0, 50.0)))
    noise = assess.bandpass(rng.standard_normal(s.size), 0.25, (0.6, 50.0))
    z = gain * z + noise / np.std(noise) * 0.05 * band
    return passes.PassPiece(link_id, 1, s, z, f"{link_id}p{k}", vehicle, s.copy())


def day_pieces(world, day, n, rng, **kw):
    net, prof, lengths = world
    return [piece(prof[l], l, lengths[l], rng, f"{day}_{k}", offset_m=rng.normal(0, 1.5), **kw)
            for l in lengths for k in range(n)]


def test_registered_to_the_reference_finds_the_offset(world):
    net, prof, lengths = world
    rng = np.random.default_rng(0)
    refs = incremental.build_references(
        {l: [piece(prof[l], l, lengths[l], rng, k) for k in range(3)] for l in lengths}, lengths)
    errs = []
    for l, ref in refs.items():
        for off in (-12.0, 4.0, 9.0):
            al, reason = incremental.register_to_reference(
                piece(prof[l], l, lengths[l], rng, 9, offset_m=off), ref)
            assert not reason, reason
            errs.append(al.station(lengths[l] / 2) - (lengths[l] / 2 + off))
    assert np.sqrt(np.mean(np.square(errs))) < 0.3, errs


def test_a_piece_of_another_road_is_not_registered(world):
    net, prof, lengths = world
    rng = np.random.default_rng(1)
    a, b = list(lengths)[:2]
    refs = incremental.build_references({a: [piece(prof[a], a, lengths[a], rng, 0)]}, lengths)
    other = piece(prof[b], a, min(lengths[a], lengths[b]), rng, 1)   # b's road, said to be a
    day = incremental.register_day([other], refs, lengths, "2026-01-01")
    assert not day.pieces.aligned.iloc[0]
    assert "correlation" in day.pieces.reason.iloc[0] or "sharp" in day.pieces.reason.iloc[0]


@pytest.mark.slow
def test_fused_by_day_as_close_as_all_at_once_and_days_independent(world, tmp_path):
    net, prof, lengths = world
    rng = np.random.default_rng(2)
    days = {f"2026-01-{d:02d}": day_pieces(world, d, 2, rng) for d in range(1, 6)}
    refs = incremental.build_references(
        {l: [p for p in days["2026-01-01"] if p.link_id == l] for l in lengths}, lengths)
    summaries = [incremental.register_day(p, refs, lengths, d) for d, p in days.items()]
    ff = incremental.fuse_days(summaries, lengths)
    allp = {l: [p for ps in days.values() for p in ps if p.link_id == l] for l in lengths}
    nf = fusion.fuse_network(allp, lengths)

    def err(links):
        e = []
        for l, lf in links.items():
            seg = lf.segments[100.0]
            t = fusion.segment_iri(prof[l].at(lf.grid_m), 0.25, 100.0)[:seg.iri_m_per_km.size]
            ok = np.isfinite(seg.iri_m_per_km)
            e += list(np.abs(np.log(seg.iri_m_per_km[ok] / t[ok])))
        return np.median(e)

    assert err(ff.links) < 0.03 and err(ff.links) < 1.5 * err(nf.links) + 0.005, \
        (err(ff.links), err(nf.links))
    assert set(ff.links) == set(lengths)
    # a day's summary is the same whatever other days exist
    again = incremental.register_day(days["2026-01-03"], refs, lengths, "2026-01-03")
    pd.testing.assert_frame_equal(again.pieces, summaries[2].pieces)
    # files round-trip
    incremental.write_day(summaries[2], tmp_path / "d3")
    back = incremental.read_day(tmp_path / "d3")
    assert back.date == "2026-01-03" and len(back.pieces) == len(summaries[2].pieces)
    np.testing.assert_allclose(back.segments.log_iri, summaries[2].segments.log_iri, rtol=1e-12)
    assert set(back.sums) == set(summaries[2].sums)
    incremental.write_references(refs, tmp_path / "refs.nc")
    r2 = incremental.read_references(tmp_path / "refs.nc")
    assert all(np.array_equal(r2[k].elevation_m, refs[k].elevation_m, equal_nan=True)
               for k in refs)


@pytest.mark.slow
def test_vehicle_bias_removed_and_deterioration_flagged(world):
    net, prof, lengths = world
    rng = np.random.default_rng(3)
    link = max(lengths, key=lengths.get)
    days = {}
    for d in range(1, 31):
        date = (pd.Timestamp("2026-02-01") + pd.Timedelta(days=d - 1)).date().isoformat()
        # from day 17 on, the link's second 100 m segment is 30 % rougher
        fac = (100.0, 200.0, 1.3) if d >= 17 else None
        days[date] = [piece(prof[l], l, lengths[l], rng, f"{d}_{k}", vehicle=v, gain=g,
                            offset_m=rng.normal(0, 1.5), factor=fac if l == link else None)
                      for l in lengths for k, (v, g) in enumerate((("a", 1.0), ("b", 1.12)))]
    first = sorted(days)[:2]
    refs = incremental.build_references(
        {l: [p for d in first for p in days[d] if p.link_id == l] for l in lengths}, lengths)
    ff = incremental.fuse_days([incremental.register_day(p, refs, lengths, d)
                                for d, p in days.items()], lengths, change_window_days=14)
    ratio = ff.vehicle_bias["b"].factor / ff.vehicle_bias["a"].factor
    assert abs(ratio - 1.12) < 0.03, ratio
    ch = ff.change.set_index(["link_id", "segment"])
    assert ch.loc[(link, 1), "flagged"] and ch.loc[(link, 1), "ratio"] > 1.15
    others = ch.drop(index=(link, 1))
    assert others.flagged.mean() <= 0.15, others.flagged.mean()
    assert ff.last_pass[link][1] == sorted(days)[-1]
