"""Masking instead of refusing: stations below a range model's trained speed (slow-downs,
stops) and the record's own masked stretches are reconstructed around and reported as NaN;
the assessment of a profile with gaps (IRI over the finite runs, PSD over the runs)."""
import json

import numpy as np
import pytest

import test_reconstruct as tr
from roadpipe import io
from roadpipe.applications import cli, experiment, reconstruct
from roadpipe.io import InputError
from roadpipe.physics import assess, road, vehicle
from roadpipe.reconstruction import methods, pipeline, readers


@pytest.fixture(scope="session")
def tr_range_models(tmp_path_factory):
    """The range model of tests/test_reconstruct.py (trained 21.7-77 km/h, taps -6..+8 m)."""
    return tr.build_range_models(tmp_path_factory.mktemp("range_models_masking"))


# ----------------------------------------------------------------------------- assessment
@pytest.fixture(scope="module")
def profile():
    return road.synthesize_profile(512.0, 0.25, road.gd_n0("C"), 3)


def test_iri_refuses_nan_instead_of_returning_it(profile):
    _, z = profile
    z = z.copy()
    z[500] = np.nan
    with pytest.raises(ValueError, match="1 non-finite value"):
        assess.iri(z, 0.25)


def test_iri_of_runs_is_iri_without_gaps_and_masks_segments_with_them(profile):
    _, z = profile
    a, b = assess.iri(z, 0.25, segment_m=20.0), assess.iri_of_runs(z, 0.25, segment_m=20.0)
    assert b["iri_m_per_km"] == a["iri_m_per_km"]
    np.testing.assert_allclose(b["segments_iri_m_per_km"], a["segments_iri_m_per_km"], rtol=1e-12)
    np.testing.assert_array_equal(b["segment_end_m"], a["segment_end_m"])
    g = z.copy()
    g[800:900] = np.nan           # 200-225 m: segments 10 and 11 (200-220, 220-240 m)
    g[1500:1530] = np.nan         # 375-382.5 m, leaving a 9.5 m run 382.5-392 m: dropped
    g[1568:1600] = np.nan
    c = assess.iri_of_runs(g, 0.25, segment_m=20.0)
    assert c["runs"] == [(0, 800), (900, 1500), (1600, 2048)]
    seg = np.asarray(c["segments_iri_m_per_km"])
    assert np.isnan(seg[[10, 11, 18, 19]]).all() and np.isfinite(np.delete(seg, [10, 11, 18, 19])).all()
    # overall: the runs' IRI weighted by their steps
    parts = [(assess.iri(g[a:b], 0.25), b - a - 1) for a, b in c["runs"]]
    want = sum(i * n for i, n in parts) / sum(n for _, n in parts)
    assert c["iri_m_per_km"] == pytest.approx(want, rel=1e-12)
    assert abs(c["iri_m_per_km"] - a["iri_m_per_km"]) / a["iri_m_per_km"] < 0.05
    assert np.isnan(assess.iri_of_runs(np.where(np.arange(z.size) % 40 == 0, np.nan, z), 0.25)["iri_m_per_km"])


def test_welch_over_runs(profile):
    _, z = profile
    n, g = assess.welch_psd(z, 0.25)
    n2, g2 = assess.welch_psd_runs(z, 0.25)
    np.testing.assert_array_equal(g, g2)
    gap = z.copy()
    gap[1000:1100] = np.nan
    n3, g3 = assess.welch_psd_runs(gap, 0.25)
    np.testing.assert_array_equal(n3, n)
    gd, gd3 = assess.fit_gd_n0(n, g), assess.fit_gd_n0(n3, g3)
    assert abs(np.log(gd3 / gd)) < 0.2
    with pytest.raises(ValueError, match="no finite run of 256 samples"):
        assess.welch_psd_runs(np.where(np.arange(z.size) % 200 == 0, np.nan, z), 0.25)


def test_assess_profile_with_gaps_and_without_any_usable_run(profile):
    x, z = profile
    gap = z.copy()
    gap[1000:1100] = np.nan
    got = pipeline.assess_profile(x, gap, 0.25, 20.0, tr.ASSESSMENT)
    ref = pipeline.assess_profile(x, z, 0.25, 20.0, tr.ASSESSMENT)
    assert np.isfinite(got["iri_m_per_km"]) and got["iso_class"] == ref["iso_class"]
    assert got["iri_runs_m"] == [[0.0, 249.75], [275.0, float(x[-1])]]
    assert np.isnan(got["segments_iri_m_per_km"][12]) and np.isnan(got["segments_iri_m_per_km"][13])
    with pytest.raises(InputError, match="masked too often"):
        pipeline.assess_profile(x, np.where(np.arange(z.size) % 40 == 0, np.nan, z), 0.25, 20.0,
                                tr.ASSESSMENT)


def test_profile_metrics_over_finite_runs(profile):
    _, z = profile
    est = z + 0.0005 * np.random.default_rng(0).standard_normal(z.size)
    cfg = dict(tr.ASSESSMENT)
    full = experiment.profile_metrics(est, z, 0.25, cfg)
    gap = est.copy()
    gap[1000:1100] = np.nan
    got = experiment.profile_metrics(gap, z, 0.25, cfg)
    for k in ("r_raw", "r_band", "iri_est_m_per_km", "iri_true_span_m_per_km", "gd_n0_est_m3"):
        assert np.isfinite(got[k]), k
    assert got["r_band"] == pytest.approx(full["r_band"], abs=0.02)
    assert got["iri_est_m_per_km"] == pytest.approx(full["iri_est_m_per_km"], rel=0.05)
    none = experiment.profile_metrics(np.where(np.arange(z.size) % 200 == 0, np.nan, est), z, 0.25, cfg)
    assert np.isnan(none["r_raw"]) and np.isnan(none["iri_est_m_per_km"]) and none["class_est"] == ""


# ----------------------------------------------------------------------------- speed range
def test_check_speed_range_masks_below_and_above():
    v = np.array([30.0, 10.0, 0.0, 40.0, 90.0])
    used, outside, warnings, info = methods.check_speed_range(v, (20.0, 80.0), "range_linear")
    np.testing.assert_array_equal(outside, [False, True, True, False, True])
    np.testing.assert_array_equal(used, [30.0, 20.0, 20.0, 40.0, 80.0])
    assert warnings == [] and info["below_samples"] == 2 and info["above_samples"] == 1
    assert not info["clipped"]
    used, below, warnings, info = methods.check_speed_range(v, (20.0, 80.0), "range_linear", allow=True)
    assert used[-1] == 80.0 and used[2] == 20.0 and not below.any()   # clipped, not masked
    assert len(warnings) == 1 and "60 % of its 5 samples (3)" in warnings[0], warnings


def test_dilate_and_stretches():
    m = np.zeros(20, dtype=bool)
    m[8:10] = True
    d = methods.dilate(m, 3, 1)
    np.testing.assert_array_equal(np.flatnonzero(d), np.arange(5, 11))
    (s,) = methods.mask_stretches(np.arange(20) * 0.25, d, "why")
    assert s == {"start_m": 1.25, "end_m": 2.5, "stations": 6, "length_m": 1.5, "reason": "why"}


# ----------------------------------------------------------------------------- a stop
def _drive(tmp, name, speed_of_x, seed):
    x, z = road.synthesize_profile(768.0, 0.25, road.gd_n0("C"), seed)
    sim = vehicle.simulate_drive(x, z, vehicle.assemble_lpp(), speed_of_x(x), log_rate_hz=200.0)
    path = tmp / f"{name}.csv"
    io.write_csv_columns(path, {"time_s": sim["time_s"], "speed_kmh": sim["speed_kmh"],
                                **{c: sim[c] for c in tr.RANGE_CHANNELS}})
    return path, sim


def _with_stop(sim, at_s: float, standing_s: float = 3.0):
    """The drive's columns with the vehicle standing still for ``standing_s`` at ``at_s``."""
    t = sim["time_s"]
    i = int(np.searchsorted(t, at_s))
    dt = t[1] - t[0]
    n = int(round(standing_s / dt))
    out = {"time_s": np.concatenate([t[:i + 1], t[i] + dt * np.arange(1, n + 1), t[i + 1:] + n * dt]),
           "speed_kmh": np.concatenate([sim["speed_kmh"][:i + 1], np.zeros(n), sim["speed_kmh"][i + 1:]])}
    for c in tr.RANGE_CHANNELS:
        a = sim[c]
        out[c] = np.concatenate([a[:i + 1], 0.01 * np.std(a) * np.sin(np.arange(n)), a[i + 1:]])
    return out


def test_a_drive_with_a_stop_is_masked_around_it_and_its_iri_outside_matches(tr_range_models, tmp_path):
    """A drive slowing from 45 km/h to a 3 s stop at 380 m (below the 21.7 km/h minimum from
    about 345 to 415 m) reconstructs; the summary masks the slow stretch plus the tap window
    around it; the IRI outside the mask is within 3 % of the same road driven at a constant
    45 km/h, over the same stations (measured 0.1-0.8 % on three roads with the dip alone)."""
    dip = lambda x: 45.0 - 43.0 * np.exp(-((x - 380.0) / 40.0) ** 2)  # noqa: E731
    _, sim = _drive(tmp_path, "dip", dip, 4343)
    stop = tr._table(tmp_path / "stop.csv", _with_stop(sim, float(np.interp(380.0, sim["distance_m"], sim["time_s"]))))
    const, _ = _drive(tmp_path, "const", lambda x: np.full(x.size, 45.0), 4343)
    got, ref = {}, {}
    out = tmp_path / "out"
    assert cli.main(["reconstruct", "--quiet", str(stop), "--method", "range", "--models",
                     str(tr_range_models), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    reconstruct.run(stop, tmp_path / "again", models_dir=tr_range_models, method="range", figures=False,
                    profile_out=got)
    reconstruct.run(const, tmp_path / "ref", models_dir=tr_range_models, method="range", figures=False,
                    profile_out=ref)
    m = s["masked"]
    assert len(m["stretches"]) == 1, m
    (st,) = m["stretches"]
    assert "below the 21.7 km/h" in st["reason"] and "tap window" in st["reason"]
    assert 330.0 < st["start_m"] < 360.0 and 400.0 < st["end_m"] < 430.0, st
    assert m["stations"] == st["stations"] and m["length_m"] == pytest.approx(0.25 * m["stations"])
    assert s["speed"]["below_samples"] > 0 and s["speed"]["min_kmh"] < 3.0
    assert s["resampling"].startswith("merged"), s["resampling"]   # the stop: one station
    x, z = got["distance_m"], got["elevation_m"]
    inside = (x >= st["start_m"]) & (x <= st["end_m"])
    assert np.isnan(z[inside]).all() and np.isfinite(z[~inside]).all()
    zr = np.interp(x, ref["distance_m"], ref["elevation_m"])
    iri_ref = assess.iri_of_runs(np.where(inside, np.nan, zr), 0.25)["iri_m_per_km"]
    assert s["iri_m_per_km"] == pytest.approx(iri_ref, rel=0.03), (s["iri_m_per_km"], iri_ref)
    seg = np.asarray(s["segments_iri_m_per_km"], dtype=float)
    ends = np.asarray(s["segment_end_m"])
    hit = (ends > st["start_m"]) & (ends - 20.0 < st["end_m"])
    assert np.isnan(seg[hit]).all() and np.isfinite(seg[~hit][:-1]).all()
    import csv

    with open(out / "profile.csv") as fh:
        rows = [r for r in csv.DictReader(line for line in fh if not line.startswith("#"))]
    assert sum(r["elevation_m"].lower() == "nan" for r in rows) == m["stations"]


def test_a_record_below_the_range_everywhere_is_refused_in_one_line(tr_range_models, tmp_path, capsys):
    path, _ = _drive(tmp_path, "crawl", lambda x: np.full(x.size, 12.0), 4344)
    status, err = tr.fails(capsys, path, "--method", "range", "--models", tr_range_models,
                           "--out", tmp_path / "out")
    assert status == 2 and "nothing to reconstruct" in err and "below the 21.7-77 km/h" in err, err
    tr.assert_nothing_written(tmp_path / "out")


def test_a_stretch_above_the_range_is_masked_not_reported(tr_range_models, tmp_path):
    """Faster than the training drives on a stretch: masked as a slow-down is (a profile
    computed at a speed the model never saw is not reported); --allow-extrapolation reports
    it with the speed clipped and says so."""
    path, _ = _drive(tmp_path, "fast", lambda x: 45.0 + 40.0 * np.exp(-((x - 380.0) / 40.0) ** 2), 4345)
    s = reconstruct.run(path, tmp_path / "out", models_dir=tr_range_models, method="range")
    (st,) = s["masked"]["stretches"]
    assert "above the 77 km/h" in st["reason"] and st["start_m"] < 380.0 < st["end_m"], st
    assert s["speed"]["above_samples"] > 0 and not s["speed"]["clipped"]
    s = reconstruct.run(path, tmp_path / "clip", models_dir=tr_range_models, method="range",
                        allow_extrapolation=True)
    assert s["masked"]["stations"] == 0 and s["speed"]["clipped"]


def test_every_method_honours_the_records_mask(tr_range_models):
    """A reader's masked stretch is NaN in the result of the range model and the Kalman route."""
    from roadpipe.reconstruction import store

    x, z = road.synthesize_profile(512.0, 0.25, road.gd_n0("C"), 4346)
    sim = vehicle.simulate(x, z, 45.0, vehicle.assemble_lpp(), antialias="zero_phase")
    chans = {c: sim[c] for c in tr.RANGE_CHANNELS}
    mask = (x >= 200.0) & (x <= 230.0)
    reasons = [{"start_m": 200.0, "end_m": 230.0, "reason": "speed gap too long to bridge"}]
    rec = readers.DriveRecord(x, chans, np.full(x.size, 45.0), mask=mask, mask_reasons=reasons)
    ms = store.load_model_set(tr_range_models, "range_linear")
    rc = methods.build("range_linear", model_set=ms).reconstruct(rec)
    assert np.isnan(rc.elevation_m[mask]).all()
    assert rc.masked["stretches"][0]["reason"] == "speed gap too long to bridge"
    params = vehicle.load_parameters("haul_truck")
    k = methods.build("kalman", vehicle_params=params,
                      kalman_settings=methods.KalmanSettings(samples=8)).reconstruct(rec)
    assert np.isnan(k.elevation_m[mask]).all() and np.isfinite(k.elevation_m[~mask]).all()
    assert np.isfinite(k.iri["iri_m_per_km"]) and k.masked["stations"] == int(mask.sum())
    span, res = pipeline.assess_reconstruction(rec, k, 20.0)
    assert np.isfinite(res["mean_profile"]["iri_m_per_km"])


def test_kalman_masks_a_stop_instead_of_refusing_it():
    """A record whose speed falls to 0 at 200 m: smoothed with the speed clipped to 5 km/h,
    masked there and KALMAN_MASK_MARGIN_M either side, its IRI from the rest."""
    x, z = road.synthesize_profile(400.0, 0.25, road.gd_n0("C"), 4347)
    sim = vehicle.simulate(x, z, 40.0, vehicle.assemble_lpp(), antialias="zero_phase")
    v = np.maximum(40.0 - 42.0 * np.exp(-((x - 200.0) / 15.0) ** 2), 0.0)
    rec = readers.DriveRecord(x, {c: sim[c] for c in tr.RANGE_CHANNELS}, v)
    params = vehicle.load_parameters("haul_truck")
    k = methods.build("kalman", vehicle_params=params,
                      kalman_settings=methods.KalmanSettings(samples=8)).reconstruct(rec)
    slow = v < methods.KALMAN_MIN_SPEED_KMH
    assert slow.any() and np.isnan(k.elevation_m[slow]).all()
    (st,) = k.masked["stretches"]
    assert "below 5 km/h" in st["reason"]
    assert st["start_m"] == pytest.approx(x[slow][0] - methods.KALMAN_MASK_MARGIN_M)
    assert np.isfinite(k.iri["iri_m_per_km"]) and k.speed["below_samples"] == int(slow.sum())
