"""Profile file formats (issue 14): text ERD read/write, OpenCRG long sections, irregular
stationing, and the one-line refusals of bad files (from the library and the CLI)."""
from pathlib import Path

import numpy as np
import pytest

from roadpipe.physics import assess, formats
from roadpipe.applications import cli
from roadpipe import io

DATA = Path(__file__).parent / "data" / "formats"
ERPUG = Path(__file__).parent / "data" / "erpug"


def _erpug(name="medium"):
    d = np.loadtxt(ERPUG / f"{name}_dx_50mm.txt")
    return d[:, 0], d[:, 1] / 1000.0          # m, mm -> m


def _fails(capsys, argv, *needles):
    """The CLI ends with status 2 and one stderr line naming the file and the problem."""
    assert cli.main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err
    return err


# ----------------------------------------------------------------------------- ERD read
def test_erd_ltpp_style_header_mm_three_channels():
    tp = formats.read_erd(DATA / "ltpp_style_mm.erd")
    assert len(tp.tracks) == 3 and tp.labels == ["ch1", "ch2", "ch3"]
    np.testing.assert_allclose(tp.distance_m, 0.025 * np.arange(12))
    np.testing.assert_allclose(tp.tracks[0], 1e-3 * np.arange(12))
    np.testing.assert_allclose(tp.tracks[2], -0.5e-3 * np.arange(12))
    assert tp.attrs["erd_layout"] == "one row per sample"
    assert tp.attrs["units_conversion"] == "elevation mm x 0.001 -> m"
    assert tp.attrs["erd_title"].startswith("roadpipe test: LTPP-style")


def test_erd_feet_inches_wrapped_rows_labels_and_start():
    tp = formats.read_erd(DATA / "feet_inches_wrapped.erd")
    assert tp.labels == ["Left", "Right"]
    assert tp.attrs["erd_layout"].startswith("free format")
    np.testing.assert_allclose(tp.distance_m, (2.0 + 0.5 * np.arange(12)) * 0.3048)
    np.testing.assert_allclose(tp.tracks[0], 0.0254 * (0.1 + 0.2 * np.arange(12)))
    np.testing.assert_allclose(tp.tracks[1], 0.0254 * (0.2 + 0.2 * np.arange(12)))
    assert "distance ft x 0.3048 -> m" in tp.attrs["units_conversion"]
    assert "elevation in x 0.0254 -> m" in tp.attrs["units_conversion"]
    z, label = tp.select("Right")
    assert label == "Right" and z is tp.tracks[1]
    assert tp.select("1")[1] == "Left"
    with pytest.raises(io.InputError, match="no track 'middle'"):
        tp.select("middle")


@pytest.mark.parametrize("name, problem", [
    ("bad_nsample.erd", "header says NSAMPLE = 13 samples x NCHAN = 3 channel(s) = 39 numbers, "
                        "the data after END have 36"),
    ("bad_units.erd", "units 'furlong' not recognised"),
    ("bad_no_end.erd", "ERD header has no END line"),
])
def test_erd_bad_files_one_line_naming_file(name, problem):
    with pytest.raises(io.InputError) as info:
        formats.read_erd(DATA / name)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and msg.startswith(str(DATA / name)) and problem in msg


def test_erd_binary_companion_refused(tmp_path):
    head = (DATA / "ltpp_style_mm.erd").read_text().split("END\n")[0] + "END\n"
    (tmp_path / "p.erd").write_text(head)
    (tmp_path / "p.bin").write_bytes(b"\0" * 16)
    with pytest.raises(io.InputError, match="binary .bin companion"):
        formats.read_erd(tmp_path / "p.erd")


# ----------------------------------------------------------------------------- ERD write
def test_erd_round_trip_bit_exact(tmp_path):
    x, z = _erpug("high")
    a, b = tmp_path / "a.erd", tmp_path / "b.erd"
    formats.write_erd(a, x, [z, -z], labels=["left", "right"], title="ERPUG high")
    tp = formats.read_erd(a)
    np.testing.assert_array_equal(tp.tracks[0], z)             # elevations exact
    np.testing.assert_allclose(tp.distance_m, x, rtol=0, atol=1e-9)
    formats.write_erd(b, tp.distance_m, tp.tracks, labels=tp.labels, title=tp.attrs["erd_title"])
    assert a.read_bytes() == b.read_bytes()


def test_road_out_erd_and_cli_reads_it(tmp_path, capsys):
    erd, csv = tmp_path / "road.erd", tmp_path / "road.csv"
    common = ["road", "--iso-class", "D", "--length-m", "64", "--seed", "5"]
    assert cli.main(common + ["--out", str(erd)]) == 0
    assert cli.main(common + ["--out", str(csv)]) == 0
    assert erd.read_text().startswith("ERDFILEV2.00\n")
    a, b = formats.read_profile(erd), formats.read_profile(csv)
    np.testing.assert_allclose(a["elevation_m"].values, b["elevation_m"].values, rtol=0, atol=1e-9)
    capsys.readouterr()
    assert cli.main(["iri", str(erd)]) == 0
    out_erd = capsys.readouterr().out
    assert cli.main(["iri", str(csv)]) == 0
    assert out_erd == capsys.readouterr().out                  # same IRI from either file
    assert cli.main(["classify", str(erd)]) == 0
    assert "ISO 8608 class" in capsys.readouterr().out
    sim = tmp_path / "sim.csv"
    assert cli.main(["simulate", str(erd), "--speed-kmh", "40", "--internal-rate-hz", "1000",
                     "--out", str(sim)]) == 0
    assert sim.read_text().startswith("distance_m,time_s,")


def test_cli_iri_of_erpug_erd_in_mm_matches_reference(tmp_path, capsys):
    """A two-track ERD in mm (written by hand here) gives ERPUG's 20 m reference values."""
    _, zl = _erpug("low")
    _, zm = _erpug("medium")
    path = tmp_path / "erpug.erd"
    body = "\n".join(f"{1000 * a:.6f} {1000 * b:.6f}" for a, b in zip(zl, zm))
    path.write_text("ERDFILEV2.00\n      2,  20000,     -1,      1,      5,        0.05,     -1,\n"
                    "TITLE   ERPUG low and medium\nSHORTNAMlow     medium\nUNITSNAMmm      mm\n"
                    "XUNITS  m\nXSTART  0.05\nEND\n" + body + "\n")
    ref = np.loadtxt(ERPUG / "reference_iri_20m.txt", skiprows=3)
    for track, col in (("low", 7), ("2", 8)):
        assert cli.main(["iri", str(path), "--track", track, "--json"]) == 0
        import json

        captured = capsys.readouterr()
        out = json.loads(captured.out)
        assert "mm x 0.001 -> m" in captured.err                # the conversion is stated
        np.testing.assert_allclose(out["segments_iri_m_per_km"], ref[:, col], rtol=0, atol=0.01)
    ds = formats.read_profile(path)
    assert {"low", "medium"} <= set(ds.data_vars)               # every track as a variable


@pytest.mark.parametrize("name, needle", [
    ("bad_nsample.erd", "header says NSAMPLE = 13"),
    ("bad_units.erd", "not recognised"),
    ("bad_no_end.erd", "no END line"),
    ("no_reference_line.crg", "no reference line"),
])
@pytest.mark.parametrize("command", ["iri", "classify", "simulate"])
def test_cli_bad_files_exit_2_one_line_nothing_written(tmp_path, capsys, name, needle, command):
    argv = [command, DATA / name]
    out = tmp_path / "resp.csv"
    if command == "simulate":
        argv += ["--speed-kmh", "40", "--out", out]
    err = _fails(capsys, argv, str(DATA / name), needle)
    assert err.startswith(f"roadpipe {command}: error: ")
    assert list(tmp_path.iterdir()) == []


def test_cli_road_refuses_unknown_suffix_writes_nothing(tmp_path, capsys):
    _fails(capsys, ["road", "--iso-class", "C", "--out", tmp_path / "road.txt"], "road.txt",
           ".erd")
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- OpenCRG
def test_crg_long_section_at_offset():
    for v in (-1.0, 0.0, 0.5, 1.0):
        tp = formats.read_crg(DATA / "tiny_straight.crg", offset_m=v)
        u, z = tp.distance_m, tp.tracks[0]
        np.testing.assert_allclose(u, 0.25 * np.arange(61))
        expect = (0.005 + 0.002 * (v + 1.0)) * np.sin(2 * np.pi * u / 4.0)
        np.testing.assert_allclose(z, expect, rtol=0, atol=1e-7)   # file has 7 decimals
    with pytest.raises(io.InputError, match="outside the surface"):
        formats.read_crg(DATA / "tiny_straight.crg", offset_m=1.5)


def test_crg_without_reference_line_refused():
    with pytest.raises(io.InputError) as info:
        formats.read_crg(DATA / "no_reference_line.crg")
    assert str(info.value).startswith(str(DATA / "no_reference_line.crg"))
    assert "no reference line" in str(info.value)


def test_cli_iri_and_simulate_of_crg(tmp_path, capsys):
    crg = DATA / "tiny_straight.crg"
    assert cli.main(["iri", str(crg), "--offset-m", "0.5", "--json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    u = 0.25 * np.arange(61)
    expect = assess.iri((0.005 + 0.002 * 1.5) * np.sin(2 * np.pi * u / 4.0), 0.25, segment_m=20.0)
    assert out["iri_m_per_km"] == pytest.approx(expect["iri_m_per_km"], abs=1e-3)
    sim = tmp_path / "sim.csv"
    assert cli.main(["simulate", str(crg), "--offset-m", "-0.5", "--speed-kmh", "30",
                     "--internal-rate-hz", "1000", "--out", str(sim)]) == 0
    assert sim.is_file()


# ----------------------------------------------------------------------------- irregular
@pytest.mark.parametrize("name", ["low", "medium", "high"])
def test_irregular_stations_iri_within_erpug_tolerance(tmp_path, capsys, name):
    """ERPUG profile on jittered stations (+-30 % of dx, elevation from a cubic spline
    through the uniform samples) -> `roadpipe iri` resamples linearly; every 20 m segment
    within 0.01 m/km of the uniform result (the ERPUG acceptance tolerance per segment;
    measured: at most 0.0071 m/km, whole profile within 0.11 %)."""
    from scipy.interpolate import CubicSpline

    x, z = _erpug(name)
    rng = np.random.default_rng(14)
    xj = x + rng.uniform(-0.3, 0.3, x.size) * 0.05
    xj[0], xj[-1] = x[0], x[-1]
    path = io.write_csv_columns(tmp_path / "gps.csv", {"distance_m": xj,
                                                       "elevation_m": CubicSpline(x, z)(xj)},
                                fmt="%.10g")
    import json

    for command in ("iri", "classify"):
        assert cli.main([command, str(path), "--json"]) == 0
        captured = capsys.readouterr()
        assert "resampled by linear interpolation" in captured.err
        if command == "iri":
            out = json.loads(captured.out)
    uniform = assess.iri(z, 0.05, segment_m=20.0)
    np.testing.assert_allclose(out["segments_iri_m_per_km"], uniform["segments_iri_m_per_km"],
                               rtol=0, atol=0.01)
    assert out["iri_m_per_km"] == pytest.approx(uniform["iri_m_per_km"], rel=2e-3)


def test_irregular_refusals_stay(tmp_path, capsys):
    x = np.arange(100) * 0.25
    z = np.zeros(100)
    dup = x.copy()
    dup[50] = dup[49]
    back = x.copy()
    back[50] = back[48]
    for label, xs in (("dup", dup), ("back", back)):
        path = io.write_csv_columns(tmp_path / f"{label}.csv", {"distance_m": xs, "elevation_m": z})
        _fails(capsys, ["iri", path], str(path), "does not increase strictly")
    # simulate keeps refusing irregular spacing
    irr = x + np.r_[0, np.full(98, 0.01), 0]
    path = io.write_csv_columns(tmp_path / "irr.csv", {"distance_m": irr, "elevation_m": z})
    _fails(capsys, ["simulate", path, "--speed-kmh", "40", "--out", tmp_path / "o.csv"],
           "not uniformly spaced")


# ----------------------------------------------------------------------------- reconstruct
def test_reconstruct_writes_profile_erd_on_request(tmp_path):
    """write_outputs (what `reconstruct --profile-format erd` calls) adds profile.erd, the
    same profile as profile.csv; without it the five files are unchanged."""
    from roadpipe.applications import outputs
    from roadpipe.reconstruction import pipeline

    x, z = _erpug("medium")
    x, z = x[::5], z[::5]                                        # 0.25 m
    assessment = {"classify_band_cpm": [0.05, 1.0], "welch_nperseg": 256}
    result = pipeline.assess_profile(x, z, 0.25, 20.0, assessment)
    summary = {"source": {"input_file": "accel.csv", "input_sha256": "0" * 64},
               "model": {"models_dir": "m", "manifest_sha256": "0" * 64, "family": "range",
                         "class": "all"},
               "protocol": "lookahead", "speed_kmh": 50.0, "resampling": None,
               "iso_class": result["iso_class"], "gd_n0_m3": result["gd_n0_m3"],
               "iri_m_per_km": result["iri_m_per_km"], "selection": {"confidence": None},
               "speed": {"min_kmh": 50.0, "max_kmh": 50.0}}
    outputs.write_outputs(tmp_path / "a", x, z, result, summary, profile_format="erd")
    outputs.write_outputs(tmp_path / "b", x, z, result, summary)
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == sorted(
        [*outputs.OUTPUT_FILES, "profile.erd"])
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == sorted(outputs.OUTPUT_FILES)
    erd = formats.read_profile(tmp_path / "a" / "profile.erd")
    csv = formats.read_profile(tmp_path / "a" / "profile.csv")
    # profile.csv's 9 significant digits: the same values, not the full-precision array
    np.testing.assert_array_equal(erd["elevation_m"].values, csv["elevation_m"].values)
    np.testing.assert_allclose(erd["elevation_m"].values, z, rtol=1e-8, atol=0)
    p = cli.build_parser().parse_args(["reconstruct", "a.csv", "--out", "o",
                                       "--profile-format", "erd"])
    assert p.profile_format == "erd"


def test_erd_digits_writes_fixed_significant_digits(tmp_path):
    """digits=9: every elevation as %.9g (profile.csv's text), read back as those values; the
    default stays shortest round-trip (exact)."""
    x = np.arange(5) * 0.25
    z = np.array([1.23456789012345e-3, -0.1, 2.0 / 3.0, 0.0, 1e-7])
    formats.write_erd(tmp_path / "a.erd", x, [z, -z], digits=9)
    back = formats.read_erd(tmp_path / "a.erd")
    expect = np.array([float(f"{v:.9g}") for v in z])
    assert np.array_equal(back.tracks[0], expect) and np.array_equal(back.tracks[1], -expect)
    assert not np.array_equal(back.tracks[0], z)
    formats.write_erd(tmp_path / "b.erd", x, [z])
    assert np.array_equal(formats.read_erd(tmp_path / "b.erd").tracks[0], z)
    with pytest.raises(ValueError, match="digits must be 1-17"):
        formats.format_erd(x, [z], digits=0)
