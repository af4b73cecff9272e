"""fleet.change: deterioration test, trend and new localized events, on stand-in passes whose
100 m log-IRI spread is the one measured on real reconstructions (fusion.PASS_SPREAD_LOG_SD)."""

import numpy as np
import pytest

from roadpipe.fleet import change, fusion
from roadpipe.fleet.passes import PassPiece
from roadpipe.fleet.registration import register_link
from roadpipe.io import InputError
from roadpipe.physics import road

SD = fusion.PASS_SPREAD_LOG_SD[100.0]      # 0.026: one pass, biases removed, real figure
DX = 0.25


def _windows(rng, ratio, n=10, sd=SD, mu=np.log(2.0)):
    return mu + rng.normal(0, sd, n), mu + np.log(ratio) + rng.normal(0, sd, n)


def test_planted_20_percent_detected_with_10_and_10_passes():
    rng = np.random.default_rng(1)
    flags = [change.deterioration_test(*_windows(rng, 1.2)).flagged for _ in range(300)]
    assert np.mean(flags) >= 0.99
    # and it is more than 10 % worse, at the same alpha
    flags = [change.deterioration_test(*_windows(rng, 1.2), min_ratio=1.1).flagged
             for _ in range(300)]
    assert np.mean(flags) >= 0.9
    # negative control: a +2 % change is mostly not flagged as "more than 10 %"
    flags = [change.deterioration_test(*_windows(rng, 1.02), min_ratio=1.1).flagged
             for _ in range(300)]
    assert np.mean(flags) < 0.01


def test_unchanged_segment_flagged_at_about_alpha():
    rng = np.random.default_rng(2)
    for alpha in (0.05, 0.01):
        flags = [change.deterioration_test(*_windows(rng, 1.0), alpha=alpha).flagged
                 for _ in range(3000)]
        assert abs(np.mean(flags) - alpha) < 4 * np.sqrt(alpha * (1 - alpha) / 3000) + 0.005


def test_link_pooling_holds_alpha_when_passes_scatter_twice_the_prior():
    # the prior alone would be too narrow; pooling over a link's 8 segments corrects it
    rng = np.random.default_rng(3)
    flags = []
    for _ in range(500):
        b, a = rng.normal(0, 2 * SD, (10, 8)), rng.normal(0, 2 * SD, (10, 8))
        sd, dof = change.pooled_pass_sd(list(b.T) + list(a.T), SD)
        flags += [change.deterioration_test(b[:, k], a[:, k], 0.05, 1.0, sd, dof).flagged
                  for k in range(8)]
    assert 0.035 < np.mean(flags) < 0.07
    naive = [change.deterioration_test(rng.normal(0, 2 * SD, 10), rng.normal(0, 2 * SD, 10),
                                       log_sd=SD, dof=1000).flagged for _ in range(2000)]
    assert np.mean(naive) > 0.12      # the control: the wrong sd fails (~0.20 expected)


def test_trend_sign_and_se():
    rng = np.random.default_rng(4)
    days = np.sort(rng.uniform(0, 3 * 365.25, 30))
    slopes, ses = [], []
    for _ in range(400):
        y = np.log(2.0) + 0.05 * days / 365.25 + rng.normal(0, SD, days.size)
        tr = change.iri_trend(days, y, SD)
        slopes.append(tr.slope_per_year)
        ses.append(tr.se)
    assert abs(np.mean(slopes) - 0.05) < 0.003
    assert np.std(slopes) == pytest.approx(np.median(ses), rel=0.15)
    down = change.iri_trend(days, np.log(2.0) - 0.05 * days / 365.25, SD)
    assert down.slope_per_year == pytest.approx(-0.05, abs=1e-9) and down.se > 0
    dates = np.datetime64("2025-01-01") + (days * 86400).astype("timedelta64[s]")
    same = change.iri_trend(dates, np.log(2.0) - 0.05 * days / 365.25, SD)
    assert same.slope_per_year == pytest.approx(down.slope_per_year, rel=1e-9)


def test_benjamini_hochberg_and_rate_per_km():
    p = np.array([0.001, 0.008, 0.039, 0.041, 0.6, np.nan])
    assert change.benjamini_hochberg(p, 0.05).tolist() == [True, True, False, False, False, False]
    assert change.expected_false_alarms_per_km(0.05, 100.0) == pytest.approx(0.5)


def test_refusals():
    with pytest.raises(InputError, match="alpha"):
        change.deterioration_test([0.1, 0.2], [0.3, 0.4], alpha=1.5)
    with pytest.raises(InputError, match="samples differ"):
        change.localized_events(np.arange(10.0), np.zeros(9), np.zeros((2, 10)))


def _link(seed, changes=None, n_before=10, n_after=10, L=500.0, gd=16e-6):
    """Stand-in passes over one link: the truth x a gain (sd 0.02) + an ISO-shaped error
    profile of 0.05 x the road's Gd (100 m log-IRI spread ~0.028, as measured 0.026), GPS
    stations off by up to 3 m and 0.3 % in scale."""
    rng = np.random.default_rng(seed)
    g = np.arange(0.0, L + 1e-9, DX)
    _, z = road.synthesize_profile(g.size * DX, DX, gd, rng)
    z = z[:g.size]
    z_after = z if changes is None else changes(g, z)
    pieces, dates = [], {}
    for q in range(n_before + n_after):
        truth = z if q < n_before else z_after
        _, noise = road.synthesize_profile(g.size * DX, DX, 0.05 * gd, rng)
        prof = truth * np.exp(rng.normal(0, 0.02)) + noise[:g.size]
        sel = (g >= 5) & (g <= L - 5)
        st = (g[sel] - rng.uniform(-3, 3)) * (1 + rng.normal(0, 0.003))
        pid = f"p{q}"
        pieces.append(PassPiece("L", 1, st, prof[sel], pid, f"car{q % 4}"))
        dates[pid] = np.datetime64("2025-03-01") + np.timedelta64(30 * q, "D")
    split = np.datetime64("2025-03-01") + np.timedelta64(30 * n_before - 15, "D")
    return pieces, dates, split, g, z


def _pothole(at_m, depth_m):
    return lambda g, z: z + road.pothole(g, at_m - 0.5, 1.0, -depth_m)


def test_5cm_pothole_found_within_2m_and_its_segment_flagged():
    pieces, dates, split, g, z = _link(5, _pothole(263.0, 0.05))
    reg = register_link(pieces, 500.0)
    assert len(reg.aligned) == len(pieces)
    events = change.link_events(reg, pieces, dates, split)
    assert len(events) == 1
    e = events[0]
    assert abs(e.station_m - 263.0) <= 2.0 and e.passes >= 5
    assert 0.02 < e.apparent_depth_m < 0.07
    ch = change.link_change(reg, pieces, dates, split)
    assert ch.flagged[2] and len(ch.before) == len(ch.after) == 10


def test_unchanged_link_has_no_event_and_few_flags():
    flags = []
    for seed in range(4):
        pieces, dates, split, g, z = _link(10 + seed)
        reg = register_link(pieces, 500.0)
        assert change.link_events(reg, pieces, dates, split) == []
        flags += list(change.link_change(reg, pieces, dates, split).flagged)
    assert np.mean(flags) <= 0.2     # alpha 0.05 over ~16 segments


def test_planted_segment_flagged_through_registration():
    def worse(g, z):
        ramp = np.clip(np.minimum(g - 300, 400 - g) / 2.0, 0, 1)
        return z * (1 + 0.2 * np.sin(0.5 * np.pi * ramp) ** 2)
    pieces, dates, split, g, z = _link(7, worse)
    reg = register_link(pieces, 500.0)
    ch = change.link_change(reg, pieces, dates, split)
    assert ch.flagged[3]
    assert ch.tests[3].ratio == pytest.approx(1.19, abs=0.05)
    assert ch.trends[3].slope_per_year > 3 * ch.trends[3].se
