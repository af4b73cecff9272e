"""Tests of roadpipe.physics.indices against the definitions: MRI/HRI, segments, localized roughness,
homogeneous sections; and the `roadpipe iri` options that use them."""
import json

import numpy as np
import pytest

from roadpipe.physics import assess, indices, road
from roadpipe.applications import cli
from roadpipe import io
from roadpipe.physics import formats

DX = 0.25
MILE_TENTH = 160.9344


def _iso(seed, length=1000.0, cls="C", dx=DX):
    return road.synthesize_profile(length, dx, road.gd_n0(cls), seed)


# ----------------------------------------------------------------------------- MRI / HRI
def test_identical_tracks_hri_equals_mri_equals_iri():
    x, z = _iso(0)
    out = indices.two_track_indices(z, z.copy(), DX, segment_m=100.0)
    ref = assess.iri(z, DX)
    for key in ("iri_left_m_per_km", "iri_right_m_per_km", "mri_m_per_km", "hri_m_per_km"):
        assert out[key] == pytest.approx(ref, rel=1e-12)
    seg = out["segments"]
    np.testing.assert_allclose(seg["hri"], seg["mri"], rtol=1e-12)
    np.testing.assert_allclose(seg["mri"], seg["iri_left"], rtol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_uncorrelated_tracks_hri_below_mri(seed):
    _, zl = _iso(seed)
    _, zr = _iso(seed + 100)
    out = indices.two_track_indices(zl, zr, DX, segment_m=20.0)
    assert out["iri_left_m_per_km"] == pytest.approx(assess.iri(zl, DX), rel=1e-12)
    assert out["iri_right_m_per_km"] == pytest.approx(assess.iri(zr, DX), rel=1e-12)
    assert out["mri_m_per_km"] == pytest.approx(
        0.5 * (out["iri_left_m_per_km"] + out["iri_right_m_per_km"]), rel=1e-12)
    assert out["hri_m_per_km"] < out["mri_m_per_km"]
    # the Golden Car is linear: per step |(a + b) / 2| <= (|a| + |b|) / 2, so per segment too
    seg = out["segments"]
    assert np.all(seg["hri"] <= seg["mri"] * (1 + 1e-12))
    # independent Gaussian-like tracks of equal PSD: the average has 1/sqrt(2) of the rms,
    # and a mean rectified value scales with the rms (seeds 0-4 measured 0.68..0.74)
    assert 0.6 < out["hri_m_per_km"] / out["mri_m_per_km"] < 0.8


def test_tracks_must_share_stations():
    with pytest.raises(ValueError, match="same stations"):
        indices.two_track_indices(np.zeros(400), np.zeros(401), DX)


# ----------------------------------------------------------------------------- segments
def test_segments_equal_assess_iri_when_length_is_whole_samples():
    _, z = _iso(1, length=512.0)
    ref = assess.iri(z, DX, segment_m=20.0)
    out = indices.two_track_indices(z, None, DX, segment_m=20.0)
    seg = out["segments"]
    np.testing.assert_allclose(seg["iri_left"], ref["segments_iri_m_per_km"], rtol=1e-12)
    np.testing.assert_allclose(seg["end_m"], ref["segment_end_m"])
    assert seg["partial"].tolist() == [False] * 25 + [True]     # 512 = 25 x 20 + 12
    assert seg["length_m"][-1] == pytest.approx(12.0)
    assert out["iri_left_m_per_km"] == pytest.approx(ref["iri_m_per_km"], rel=1e-12)


def _ramp_with_bump(length_m, bump_start_m, dx=DX, bump_m=0.5, height_m=0.01):
    """A constant 1 % grade (IRI exactly 0: the Golden Car starts in its steady state) with one
    raised-cosine bump; the car is causal, so nothing before the bump is rough."""
    x = np.arange(int(round(length_m / dx))) * dx
    z = 0.01 * x
    m = (x >= bump_start_m) & (x <= bump_start_m + bump_m)
    z[m] += height_m * 0.5 * (1 - np.cos(2 * np.pi * (x[m] - bump_start_m) / bump_m))
    return x, z


def test_tenth_mile_segments_on_stations_do_not_drift():
    # 0.1 mile at dx = 0.25 m is 643.74 samples; whole-sample segments (assess.iri's 644)
    # would be 161.0 m and the 9th boundary at 1449.0 m instead of 9 x 160.9344 = 1448.41 m.
    # A bump starting at 1448.75 m lies after the true boundary: segment 8 (1287.48..1448.41)
    # must be exactly smooth and segment 9 rough.
    bump = 1448.75
    assert 9 * MILE_TENTH < bump < 9 * 161.0
    x, z = _ramp_with_bump(1700.0, bump)
    out = indices.two_track_indices(z, None, DX, segment_m=0.1 * indices.MILE_M)
    seg = out["segments"]
    assert indices.STANDARD_SEGMENTS_M["0.1mi"] == pytest.approx(MILE_TENTH, abs=1e-12)
    np.testing.assert_allclose(seg["start_m"], np.arange(11) * MILE_TENTH, atol=1e-9)
    np.testing.assert_allclose(seg["end_m"][:10], np.arange(1, 11) * MILE_TENTH, atol=1e-9)
    assert seg["end_m"][-1] == pytest.approx(1700.0)               # N dx, the road's end
    assert seg["partial"].tolist() == [False] * 10 + [True]
    assert seg["length_m"][-1] == pytest.approx(1700.0 - 10 * MILE_TENTH)
    assert seg["n_values"].sum() == z.size - 1                     # base = 1 sample at 0.25 m
    assert np.all(seg["iri_left"][:9] < 1e-9)                      # up to 1448.41 m: smooth
    assert seg["iri_left"][9] > 0.01       # measured 0.099 m/km
    # the whole sample-count segment convention of assess.iri puts the bump in segment 8
    old = assess.iri(z, DX, segment_m=MILE_TENTH)["segments_iri_m_per_km"]
    assert old[8] > 0.01
    # drop the partial segment on request; the whole-profile IRI is that of assess.iri
    dropped = indices.two_track_indices(z, None, DX, 0.1 * indices.MILE_M, partial="drop")
    assert dropped["segments"]["partial"].tolist() == [False] * 10
    assert out["iri_left_m_per_km"] == pytest.approx(assess.iri(z, DX), rel=1e-12)


def test_segments_start_at_the_given_station():
    x, z = _ramp_with_bump(400.0, 250.0)
    out = indices.two_track_indices(z, z, DX, segment_m=100.0, start_m=1000.0)
    np.testing.assert_allclose(out["segments"]["start_m"], [1000, 1100, 1200, 1300])
    assert np.all(out["segments"]["mri"][:2] < 1e-9) and out["segments"]["mri"][2] > 0


def test_standard_segments_has_the_three_lengths():
    _, zl = _iso(2, length=400.0)
    _, zr = _iso(3, length=400.0)
    out = indices.standard_segments(zl, zr, DX)
    assert set(out) == {"whole", "20m", "100m", "0.1mi"}
    assert [out[k]["segment_m"] for k in ("20m", "100m", "0.1mi")] == [20.0, 100.0, MILE_TENTH]
    assert out["0.1mi"]["segments"]["partial"].tolist() == [False, False, True]
    for k in ("20m", "100m", "0.1mi"):
        assert out[k]["mri_m_per_km"] == pytest.approx(out["whole"]["mri_m_per_km"], rel=1e-12)


# ----------------------------------------------------------------------------- localized
def _flat_with_bump(bump_start=100.0, bump_m=1.0, height=0.02, dx=0.1, length=200.0):
    x = np.arange(int(round(length / dx))) * dx
    z = np.zeros_like(x)
    m = (x >= bump_start) & (x <= bump_start + bump_m)
    z[m] = height * 0.5 * (1 - np.cos(2 * np.pi * (x[m] - bump_start) / bump_m))
    return x, z


def test_continuous_iri_over_segment_length_tiles_into_segment_iri():
    _, z = _iso(4, length=400.0)
    st, v = indices.continuous_iri(z, DX, base_m=20.0)
    seg = indices.two_track_indices(z, None, DX, segment_m=20.0)["segments"]
    np.testing.assert_allclose(v[::80][:19], seg["iri_left"][:19], rtol=1e-12)
    np.testing.assert_allclose(st[::80][:19], seg["start_m"][:19] + 10.0)  # window centres


def test_localized_roughness_of_a_single_bump():
    dx, base = 0.1, indices.LOCALIZED_BASE_M
    bump_start, bump_m = 100.0, 1.0
    x, z = _flat_with_bump(bump_start, bump_m, dx=dx)
    out = indices.localized_roughness(z, dx, threshold_m_per_km=None, start_m=x[0])
    assert out["window_samples"] == 76 and base == pytest.approx(7.62)
    v, st = out["left"]["iri_m_per_km"], out["station_m"]
    peak = out["left"]["max_m_per_km"]
    # flat before the bump: the continuous IRI is exactly 0 until a window reaches the bump,
    # i.e. for centres before bump_start - base / 2 (to one 0.3 m slope base)
    assert np.all(v[st < bump_start - base / 2 - 0.35] < 1e-12)
    assert v[np.argmin(np.abs(st - (bump_start - base / 2 + 0.5)))] > 0
    # low threshold (1 % of the peak): the exceedance starts half a base before the bump
    ex = indices.exceedances(st, v, 0.01 * peak, dx)
    assert len(ex) == 1
    assert ex[0]["start_m"] == pytest.approx(bump_start - base / 2, abs=0.5)
    # half the peak: one exceedance over the bump, about one base long (measured 7.60 m):
    # windows of the base that hold the bump and the Golden Car's reaction to it
    ex = indices.exceedances(st, v, 0.5 * peak, dx)
    assert len(ex) == 1
    e = ex[0]
    assert e["start_m"] < bump_start + bump_m / 2 < e["end_m"]
    assert base - 2.0 < e["length_m"] < base + bump_m + 2.0
    assert e["peak_m_per_km"] == pytest.approx(peak)
    assert bump_start - base / 2 < e["peak_at_m"] < bump_start + bump_m + base / 2
    assert e["area"] > 0
    # translation: the same bump 50 m later gives the same exceedance 50 m later
    x2, z2 = _flat_with_bump(bump_start + 50.0, bump_m, dx=dx)
    st2, v2 = indices.continuous_iri(z2, dx, start_m=x2[0])
    e2 = indices.exceedances(st2, v2, 0.5 * peak, dx)[0]
    assert e2["start_m"] == pytest.approx(e["start_m"] + 50.0, abs=1e-6)
    assert e2["length_m"] == pytest.approx(e["length_m"], abs=1e-6)
    assert e2["peak_m_per_km"] == pytest.approx(peak, rel=1e-9)


def test_exceedances_merge_contiguous_and_near_runs():
    x = np.arange(20) * 1.0
    v = np.zeros(20)
    v[3:6] = [5, 7, 6]       # run 1: stations 3..5
    v[6:8] = [8, 5]          # adjacent: the same run
    v[10:12] = [9, 6]        # 2 stations below threshold in between
    ex = indices.exceedances(x, v, 4.0, 1.0)
    assert [(e["start_m"], e["end_m"], e["peak_m_per_km"], e["peak_at_m"]) for e in ex] == [
        (2.5, 7.5, 8.0, 6.0), (9.5, 11.5, 9.0, 10.0)]
    assert ex[0]["area"] == pytest.approx(1 + 3 + 2 + 4 + 1)
    merged = indices.exceedances(x, v, 4.0, 1.0, merge_gap_m=2.0)
    assert [(e["start_m"], e["end_m"], e["peak_m_per_km"]) for e in merged] == [(2.5, 11.5, 9.0)]
    assert indices.exceedances(x, v, 10.0, 1.0) == []


def test_two_track_localized_has_mri_trace():
    _, zl = _iso(5, length=300.0)
    _, zr = _iso(6, length=300.0)
    out = indices.localized_roughness(zl, DX, 5.0, right=zr)
    np.testing.assert_allclose(out["mri"]["iri_m_per_km"],
                               0.5 * (out["left"]["iri_m_per_km"] + out["right"]["iri_m_per_km"]))
    for t in ("left", "right", "mri"):
        for e in out[t]["exceedances"]:
            assert e["peak_m_per_km"] > 5.0 and e["end_m"] > e["start_m"]


# ----------------------------------------------------------------------------- sections
def test_cumulative_difference_definition():
    v = np.array([2.0, 2.0, 4.0, 4.0])
    x, z = indices.cumulative_difference(v, lengths=10.0)
    np.testing.assert_allclose(x, [0, 10, 20, 30, 40])
    # mean 3: Z falls by 10 per segment over the low ones, rises back over the high ones
    np.testing.assert_allclose(z, [0, -10, -20, -10, 0])


def test_sections_without_noise_are_the_pieces():
    v = np.repeat([2.0, 3.5, 2.5, 4.0], [30, 25, 35, 30])
    s = indices.homogeneous_sections(v, lengths=100.0, start=500.0)
    assert [d["first"] for d in s] == [0, 30, 55, 90]
    assert [d["start"] for d in s] == [500.0, 3500.0, 6000.0, 9500.0]
    assert [d["mean"] for d in s] == pytest.approx([2.0, 3.5, 2.5, 4.0])


@pytest.mark.parametrize("seed", range(10))
def test_sections_recover_change_points_with_noise(seed):
    rng = np.random.default_rng(seed)
    truth = [0, 30, 55, 90]
    v = np.repeat([2.0, 3.5, 2.5, 4.0], [30, 25, 35, 30]) + rng.normal(0.0, 0.3, 120)
    s = indices.homogeneous_sections(v, lengths=100.0)
    found = [d["first"] for d in s]
    assert len(found) == 4, found
    assert np.max(np.abs(np.array(found) - truth)) <= 2, found


def test_sections_rarely_split_white_noise():
    splits = sum(len(indices.homogeneous_sections(np.random.default_rng(1000 + k).normal(3, 0.3, 120))) > 1
                 for k in range(200))
    assert splits / 200 < 0.1   # alpha = 0.05


def test_sections_respect_min_length_and_min_difference():
    v = np.repeat([2.0, 5.0, 2.0], [20, 6, 20])
    assert [(d["first"], d["stop"]) for d in indices.homogeneous_sections(v)] == [
        (0, 20), (20, 26), (26, 46)]
    s = indices.homogeneous_sections(v, min_length=7)
    assert all(d["n_segments"] >= 7 for d in s)
    v = np.repeat([2.0, 2.2], [20, 20])
    assert len(indices.homogeneous_sections(v)) == 2
    assert len(indices.homogeneous_sections(v, min_difference=0.5)) == 1


# ----------------------------------------------------------------------------- CLI
def _two_track_csv(tmp_path, identical=False):
    x, zl = _iso(7, length=600.0)
    _, zr = _iso(8, length=600.0)
    path = tmp_path / "two.csv"
    io.write_csv_columns(path, {"distance_m": x, "elevation_m": zl,
                                "right_m": zl if identical else zr})
    return path, x, zl, zr


def test_cli_one_track_output_unchanged(tmp_path, capsys):
    path, x, zl, _ = _two_track_csv(tmp_path)
    assert cli.main(["iri", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ref = assess.iri(formats.read_profile(path)["elevation_m"].values, DX, segment_m=20.0)
    assert set(out) == {"iri_m_per_km", "segments_iri_m_per_km", "segment_end_m", "segment_m"}
    assert out["iri_m_per_km"] == pytest.approx(ref["iri_m_per_km"])


def test_cli_two_tracks_identical_gives_hri_equal_mri(tmp_path, capsys):
    path, *_ = _two_track_csv(tmp_path, identical=True)
    assert cli.main(["iri", str(path), "--right", "right_m", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["tracks"] == 2
    assert out["hri_m_per_km"] == pytest.approx(out["mri_m_per_km"], rel=1e-9)
    assert out["mri_m_per_km"] == pytest.approx(out["iri_m_per_km"], rel=1e-9)


def test_cli_tenth_mile_localized_sections(tmp_path, capsys):
    path, x, zl, zr = _two_track_csv(tmp_path)
    trace = tmp_path / "loc.csv"
    args = ["iri", str(path), "--right", "right_m", "--segment-mile", "0.1",
            "--threshold-m-per-km", "4", "--sections", "--localized-csv", str(trace), "--json"]
    assert cli.main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["segment_m"] == pytest.approx(MILE_TENTH)
    assert out["segments"]["start_m"][:4] == pytest.approx(np.arange(4) * MILE_TENTH)
    assert out["segments"]["partial"] == [False, False, False, True]
    ref = indices.two_track_indices(zl, zr, DX)
    assert out["hri_m_per_km"] == pytest.approx(ref["hri_m_per_km"], rel=1e-6)
    loc = out["localized"]
    assert loc["base_m"] == pytest.approx(7.62) and loc["threshold_m_per_km"] == 4.0
    assert all(e["peak_m_per_km"] > 4 for e in loc["mri"]["exceedances"])
    assert out["sections"][0]["start_m"] == 0.0 and out["sections"][-1]["end_m"] == pytest.approx(600.0)
    cols = io.read_csv_columns(trace, ["distance_m", "continuous_mri_m_per_km"])
    assert cols["continuous_mri_m_per_km"].max() == pytest.approx(loc["mri"]["max_m_per_km"])
    # text form runs too
    assert cli.main(args[:-1]) == 0
    text = capsys.readouterr().out
    assert "MRI" in text and "partial" in text and "homogeneous sections" in text


def test_cli_missing_track_is_one_line_and_writes_nothing(tmp_path, capsys):
    path, *_ = _two_track_csv(tmp_path)
    trace = tmp_path / "loc.csv"
    assert cli.main(["iri", str(path), "--right", "nope", "--localized-csv", str(trace)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope" in err
    assert not trace.exists()


def test_cli_right_track_from_an_erd_channel(tmp_path, capsys):
    formats = pytest.importorskip("roadpipe.physics.formats")
    x, zl = _iso(9, length=300.0)
    _, zr = _iso(10, length=300.0)
    path = tmp_path / "two.erd"
    formats.write_erd(path, x, [zl, zr], labels=["LEFT", "RIGHT"])
    assert cli.main(["iri", str(path), "--right", "RIGHT", "--segment-m", "100", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ref = indices.two_track_indices(zl, zr, DX)
    for key in ("iri_left_m_per_km", "iri_right_m_per_km", "mri_m_per_km", "hri_m_per_km"):
        assert out[key] == pytest.approx(ref[key], rel=1e-6)   # ERD text keeps ~9 digits


def test_cli_right_column_follows_resampled_irregular_stations(tmp_path, capsys):
    x, z = _iso(11, length=300.0)
    jitter = np.r_[0.0, np.random.default_rng(0).uniform(-0.05, 0.05, x.size - 2), 0.0]
    path = tmp_path / "irregular.csv"
    io.write_csv_columns(path, {"distance_m": x + jitter, "elevation_m": z, "right_m": z})
    assert cli.main(["iri", str(path), "--right", "right_m", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["hri_m_per_km"] == pytest.approx(out["mri_m_per_km"], rel=1e-12)
    assert out["mri_m_per_km"] == pytest.approx(out["iri_m_per_km"], rel=1e-12)


@pytest.mark.parametrize("j,name", list(enumerate(["low", "medium", "high"])))
def test_segments_reproduce_erpug_with_start_one_sample_before(j, name):
    from pathlib import Path

    erpug = Path(__file__).resolve().parent / "data" / "erpug"
    if not (erpug / "reference_iri_20m.txt").exists():
        pytest.skip("ERPUG reference set not found")
    ref = np.loadtxt(erpug / "reference_iri_20m.txt", skiprows=3)
    data = np.loadtxt(erpug / f"{name}_dx_50mm.txt")
    x, z = data[:, 0], data[:, 1] / 1000.0
    seg = indices.two_track_indices(z, z, 0.05, 20.0, start_m=x[0] - 0.05)["segments"]
    np.testing.assert_allclose(seg["end_m"], ref[:, 0])
    assert np.abs(seg["mri"] - ref[:, 7 + j]).max() < 0.01   # measured <= 0.0037 m/km
    assert np.abs(seg["hri"] - ref[:, 7 + j]).max() < 0.01
