"""A careless user's road profiles: netCDF variables found by role, units honoured or stated,
elevations in mm caught from the data, profiles too short for an IRI or an ISO 8608 class.

Every refusal is one InputError line naming the file (the commands: one stderr line, exit 2).
"""
import json

import numpy as np
import pytest
import xarray as xr

from roadpipe import io
from roadpipe.applications import cli
from roadpipe.physics import assess, formats, road

DX = 0.25


@pytest.fixture(scope="module")
def profile():
    """A 512 m class-C road at 0.25 m [m]."""
    return road.synthesize_profile(512.0, DX, road.gd_n0("C"), 3)


def _csv(path, x, z, **extra):
    return io.write_csv_columns(path, {"distance_m": x, "elevation_m": z, **extra})


def _nc(path, data_vars, coords=None):
    xr.Dataset(data_vars, coords=coords or {}).to_netcdf(path, engine="h5netcdf")
    return path


def _run(capsys, *argv):
    """(status, stdout, stderr) of the command."""
    code = cli.main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def _fails(capsys, argv, *needles):
    """Exit 2 and one stderr line holding every needle."""
    code, _, err = _run(capsys, *argv)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err
    return err.strip()


def _iri_json(capsys, *argv):
    code, out, err = _run(capsys, "iri", *argv, "--json")
    assert code == 0, err
    return json.loads(out)


def _same_iri(out, z, rel=1e-12):
    """The command's --json IRI equals assess.iri of the exact elevations ``z`` [m]."""
    ref = assess.iri(z, DX, segment_m=20.0)
    assert out["iri_m_per_km"] == pytest.approx(ref["iri_m_per_km"], rel=rel)
    np.testing.assert_allclose(out["segments_iri_m_per_km"], ref["segments_iri_m_per_km"], rtol=rel)


def _refused(call, *needles):
    with pytest.raises(io.InputError) as info:
        call()
    msg = str(info.value)
    assert len(msg.splitlines()) == 1, msg
    for needle in needles:
        assert needle in msg, msg
    return msg


# ----------------------------------------------------------------------------- netCDF by role
@pytest.mark.parametrize("coord", ["station", "chainage", "x"])
def test_nc_coordinate_of_any_name_found_by_role(tmp_path, capsys, profile, coord):
    """Was a KeyError traceback (exit 1) for a coordinate not named distance_m."""
    x, z = profile
    path = _nc(tmp_path / "p.nc", {"elevation_m": (coord, z, {"units": "m"})},
               {coord: (coord, x, {"units": "m"})})
    _same_iri(_iri_json(capsys, path), z)
    ds = formats.read_profile(path)
    np.testing.assert_array_equal(ds["distance_m"].values, x)
    np.testing.assert_array_equal(ds["elevation_m"].values, z)


def test_nc_elevation_found_by_role_and_named_in_a_note(tmp_path, capsys, profile):
    x, z = profile
    path = _nc(tmp_path / "p.nc", {"z": ("station", z, {"units": "m"}),
                                   "quality": ("station", np.ones(x.size))},   # no unit: not it
               {"station": ("station", x, {"units": "m"})})
    code, out, err = _run(capsys, "iri", path, "--json")
    assert code == 0
    _same_iri(json.loads(out), z)
    assert "elevation 'z' on distance 'station'" in err


def test_nc_distance_m_variable_on_an_index_dimension(tmp_path, profile):
    """pandas' to_xarray: distance_m and elevation_m as variables on an 'index' dimension."""
    x, z = profile
    path = _nc(tmp_path / "p.nc", {"elevation_m": ("index", z), "distance_m": ("index", x)})
    np.testing.assert_array_equal(formats.read_profile(path)["distance_m"].values, x)


def test_nc_several_candidates_refused_naming_them_then_picked(tmp_path, capsys, profile):
    x, z = profile
    path = _nc(tmp_path / "p.nc", {"left": ("x", z, {"units": "m"}),
                                   "right": ("x", 1e3 * z, {"units": "mm"})},
               {"x": ("x", x, {"units": "m"})})
    _fails(capsys, ["iri", path], str(path), "2 variables could be the elevation", "left (x: 2048; m)",
           "right (x: 2048; mm)", "--track NAME")
    _same_iri(_iri_json(capsys, path, "--track", "right"), z)      # mm converted
    _same_iri(_iri_json(capsys, path, "--track", "left"), z)
    _fails(capsys, ["iri", path, "--track", "middle"], str(path), "no variable 'middle'")


def test_nc_elevation_m_preferred_over_other_candidates(tmp_path, profile):
    x, z = profile
    path = _nc(tmp_path / "p.nc", {"elevation_m": ("x", z, {"units": "m"}),
                                   "other": ("x", 2 * z, {"units": "m"})},
               {"x": ("x", x, {"units": "m"})})
    np.testing.assert_array_equal(formats.read_profile(path)["elevation_m"].values, z)


@pytest.mark.parametrize("name", ["elevation_m", "z"])
def test_nc_two_dimensional_elevation_one_line(tmp_path, capsys, profile, name):
    x, z = profile
    path = _nc(tmp_path / "p.nc", {name: (("x", "track"), np.c_[z, z], {"units": "m"})},
               {"x": ("x", x, {"units": "m"})})
    for command in ("iri", "classify"):
        _fails(capsys, [command, path], str(path), f"elevation variable {name!r} has 2 dimensions",
               "(x: 2048, track: 2)")


@pytest.mark.parametrize("make, needle", [
    (lambda x, z: ({"z": ("x", z, {"units": "m"})}, None),
     "dimension 'x' of the elevation has no coordinate variable"),
    (lambda x, z: ({"z": ("x", z, {"units": "m"})}, {"x": ("x", x)}),
     "coordinate 'x' has no units attribute"),
    (lambda x, z: ({"z": ("x", z, {"units": "m"})}, {"x": ("x", x, {"units": "s"})}),
     "coordinate 'x' has units 's', not a length"),
    (lambda x, z: ({"z": ("x", z, {"units": "m"})}, {"x": ("x", x, {"units": "furlong"})}),
     "coordinate 'x' has units 'furlong', not a length"),
    (lambda x, z: ({"z": ("x", z)}, {"x": ("x", x, {"units": "m"})}),
     "variable 'z' has no units attribute"),
    (lambda x, z: ({"z": ("x", z, {"units": "furlong"})}, {"x": ("x", x, {"units": "m"})}),
     "units 'furlong' not recognised"),
    (lambda x, z: ({"elevation_m": ("x", z, {"units": "furlong"})}, {"x": ("x", x, {"units": "m"})}),
     "units 'furlong' not recognised"),
    (lambda x, z: ({"a": ("x", z, {"units": "s"}), "b": ("x", z, {"units": "K"})},
                   {"x": ("x", x, {"units": "m"})}),
     "no elevation variable"),
    (lambda x, z: ({"elevation_m": ("x", z, {"units": "m"})}, {"x": ("x", x[::-1], {"units": "m"})}),
     "x does not increase strictly"),
])
def test_nc_without_usable_roles_refused_in_one_line(tmp_path, capsys, profile, make, needle):
    x, z = profile
    data_vars, coords = make(x, z)
    path = _nc(tmp_path / "p.nc", data_vars, coords)
    _refused(lambda: formats.read_profile(path), str(path), needle)
    for command in ("iri", "classify"):
        _fails(capsys, [command, path], str(path), needle)


# ----------------------------------------------------------------------------- units
def test_nc_units_attributes_honoured(tmp_path, capsys, profile):
    """Elevation in mm was read as metres: IRI 8,489 m/km instead of 8.5."""
    x, z = profile
    assert assess.iri(z, DX) == pytest.approx(8.5, abs=0.1)
    mm = _nc(tmp_path / "mm.nc", {"elevation_m": ("distance_m", 1e3 * z, {"units": "mm"})},
             {"distance_m": x})
    code, out, err = _run(capsys, "iri", mm, "--json")
    assert code == 0 and "elevation mm x 0.001 -> m" in err
    _same_iri(json.loads(out), z)
    km = _nc(tmp_path / "km.nc", {"z": ("s", 100 * z, {"units": "cm"})},
             {"s": ("s", x / 1e3, {"units": "km"})})
    ds = formats.read_profile(km)
    np.testing.assert_allclose(ds["distance_m"].values, x, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(ds["elevation_m"].values, z, rtol=1e-12)
    assert ds.attrs["units_conversion"] == "distance km x 1000 -> m; elevation cm x 0.01 -> m"
    code, out, _ = _run(capsys, "classify", mm, "--json")
    assert code == 0
    got, ref = json.loads(out), assess.classify_profile(z, DX)
    assert got["iso_class"] == ref["iso_class"] == "C"
    assert got["gd_n0_m3"] == pytest.approx(ref["gd_n0_m3"], rel=1e-12)


@pytest.mark.parametrize("command", ["iri", "classify"])
def test_csv_in_mm_refused_with_the_evidence(tmp_path, capsys, profile, command):
    """A CSV in mm was classified H (and given an IRI in the thousands)."""
    x, z = profile
    path = _csv(tmp_path / "mm.csv", x, 1e3 * z)
    err = _fails(capsys, [command, path], str(path), "Gd(n0) = 255 m^3", "times above ISO 8608 "
                 "class H's upper bound", "elevations in mm?", "--elevation-units mm")
    assert err.startswith(f"roadpipe {command}: error: ")


def test_csv_in_mm_stated_gives_the_metre_numbers(tmp_path, capsys, profile):
    x, z = profile
    ref_csv = _csv(tmp_path / "ref.csv", x, z)
    mm = _csv(tmp_path / "mm.csv", x, 1e3 * z)
    ref = _iri_json(capsys, ref_csv)
    code, out, err = _run(capsys, "iri", mm, "--elevation-units", "mm", "--json")
    assert code == 0 and "elevation mm x 0.001 -> m (stated)" in err
    got = json.loads(out)
    np.testing.assert_allclose(got["segments_iri_m_per_km"], ref["segments_iri_m_per_km"],
                               rtol=1e-6)
    code, out, _ = _run(capsys, "classify", mm, "--elevation-units", "mm", "--json")
    assert code == 0
    assert json.loads(out)["gd_n0_m3"] == pytest.approx(assess.classify_profile(z, DX)["gd_n0_m3"],
                                                        rel=1e-6)
    # a stated unit is trusted: metres stated for the mm file computes what it is told
    code, out, _ = _run(capsys, "iri", mm, "--elevation-units", "m", "--json")
    assert code == 0 and json.loads(out)["iri_m_per_km"] > 1000


def test_short_profile_in_mm_caught_by_the_iri_limit(tmp_path, capsys, profile):
    """40 m: too short to classify, so the IRI is the evidence."""
    x, z = profile
    n = int(40 / DX)
    path = _csv(tmp_path / "mm40.csv", x[:n], 1e3 * z[:n])
    _fails(capsys, ["iri", path], str(path), "IRI = ", f"{formats.IRI_MAX_M_PER_KM:g} m/km",
           "elevations in mm?")


def test_right_track_in_mm_checked_and_converted(tmp_path, capsys, profile):
    x, z = profile
    path = _csv(tmp_path / "two.csv", x, z, right_mm=1e3 * z)
    _fails(capsys, ["iri", path, "--right", "right_mm"], str(path), "(track right_mm)",
           "elevations in mm?")
    mm = _csv(tmp_path / "mm.csv", x, 1e3 * z, right_mm=1e3 * z)
    out = _iri_json(capsys, mm, "--right", "right_mm", "--elevation-units", "mm")
    assert out["hri_m_per_km"] == pytest.approx(out["mri_m_per_km"], rel=1e-12)
    assert out["mri_m_per_km"] == pytest.approx(assess.iri(z, DX), rel=1e-6)


def test_stated_unit_contradicting_the_file_refused(tmp_path, capsys, profile):
    x, z = profile
    nc = _nc(tmp_path / "mm.nc", {"elevation_m": ("distance_m", 1e3 * z, {"units": "mm"})},
             {"distance_m": x})
    _fails(capsys, ["iri", nc, "--elevation-units", "m"], str(nc),
           "gives its elevations in 'mm'", "stated elevation unit 'm'")
    assert _iri_json(capsys, nc, "--elevation-units", "mm")["iri_m_per_km"] == pytest.approx(
        assess.iri(z, DX), rel=1e-12)
    erd = formats.write_erd(tmp_path / "p.erd", x, [z])             # UNITSNAM m
    _fails(capsys, ["classify", erd, "--elevation-units", "mm"], str(erd),
           "gives its elevations in 'm'")
    _refused(lambda: formats.read_profile(erd, elevation_units="furlong"), str(erd),
             "units 'furlong' not recognised")


def test_elevation_units_documented_in_help(capsys):
    for command in ("iri", "classify"):
        with pytest.raises(SystemExit) as info:
            cli.main([command, "--help"])
        assert info.value.code == 0
        text = " ".join(capsys.readouterr().out.split())
        assert "--elevation-units {auto,m,mm" in text
        assert "elevations in mm?" in text and "IRI above 500 m/km" in text


# ----------------------------------------------------------------------------- limits, measured
def test_limits_are_above_a_class_h_road_and_below_class_a_in_mm():
    """The stated maxima against the project's own synthesis: class H's upper bound in metres
    passes both, class A's lower bound in mm fails both (docstrings of the constants)."""
    h = road.gd_n0("H", "upper")
    iris, gds = [], []
    for seed in range(4):
        _, z = road.synthesize_profile(512.0, DX, h, seed)
        iris.append(assess.iri(z, DX))
        gds.append(assess.classify_profile(z, DX)["gd_n0_m3"])
        assert formats.check_elevation_scale(z, DX, "h.csv")["iri_m_per_km"] == iris[-1]
    assert 370 < min(iris) and max(iris) < 400 < formats.IRI_MAX_M_PER_KM   # measured 379-390
    assert formats.IRI_MAX_M_PER_KM <= 1.3 * max(iris)
    assert max(gds) < 1.1 * h and formats.GD_N0_MAX_M3 == pytest.approx(4 * h)
    _, za = road.synthesize_profile(512.0, DX, road.gd_n0("A", "lower"), 0)
    assert assess.iri(1e3 * za, DX) > 2.5 * formats.IRI_MAX_M_PER_KM             # 1491 m/km
    assert assess.classify_profile(1e3 * za, DX)["gd_n0_m3"] > 3 * formats.GD_N0_MAX_M3
    _refused(lambda: formats.check_elevation_scale(1e3 * za, DX, "a.csv"), "a.csv: Gd(n0) = ")
    _refused(lambda: formats.check_elevation_scale(1e3 * za[:160], DX, "a.csv"), "a.csv: IRI = ")


# ----------------------------------------------------------------------------- lengths
@pytest.mark.parametrize("command, need", [("iri", "11.5 m"), ("classify", "64 m")])
def test_five_metre_profile_refused(tmp_path, capsys, profile, command, need):
    """A 5 m profile was classified C."""
    x, z = profile
    path = _csv(tmp_path / "short.csv", x[:20], z[:20])
    _fails(capsys, [command, path], str(path), "the profile is 5 m long (20 samples at 0.25 m)",
           f"needs at least {need} at this spacing")


def test_minimum_lengths_at_their_boundary(tmp_path, capsys, profile):
    x, z = profile
    n_iri = formats.min_iri_samples(DX)
    n_cls = formats.min_classify_samples(DX)
    assert (n_iri, n_cls) == (46, 256)
    assert formats.min_classify_samples(0.05) == 1000            # 5 wavelengths of 10 m
    assert formats.min_classify_samples(DX, formats.CLASSIFY_RELIABLE_WELCH_SEGMENTS) == 512
    assert formats.min_iri_samples(0.1) == 112
    ok = _csv(tmp_path / "iri_ok.csv", x[:n_iri], z[:n_iri])
    assert _iri_json(capsys, ok)["iri_m_per_km"] == pytest.approx(assess.iri(z[:n_iri], DX))
    short = _csv(tmp_path / "iri_short.csv", x[:n_iri - 1], z[:n_iri - 1])
    _fails(capsys, ["iri", short], str(short), "needs at least 11.5 m")
    _fails(capsys, ["classify", ok], str(ok), "needs at least 64 m")
    ok = _csv(tmp_path / "cls_ok.csv", x[:n_cls], z[:n_cls])
    code, out, err = _run(capsys, "classify", ok, "--json")
    assert code == 0
    ref = assess.classify_profile(z[:n_cls], DX)
    assert json.loads(out)["gd_n0_m3"] == pytest.approx(ref["gd_n0_m3"], rel=1e-6)
    assert "from which the class is reliable" in err               # 64 m: one Welch segment
    short = _csv(tmp_path / "cls_short.csv", x[:n_cls - 1], z[:n_cls - 1])
    _fails(capsys, ["classify", short], str(short), "the profile is 63.75 m long")
    code, _, err = _run(capsys, "classify", _csv(tmp_path / "long.csv", x[:512], z[:512]))
    assert code == 0 and "reliable" not in err
    _refused(lambda: formats.check_profile_length(20, DX, "f.nc", "classify"), "f.nc: ")
    with pytest.raises(ValueError, match="unknown purpose"):
        formats.check_profile_length(20, DX, "f.nc", "psd")
