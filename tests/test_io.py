"""Storage: netCDF round trip with units and provenance, CSV validation, atomic writes."""

import os
import stat

import numpy as np
import pytest
import xarray as xr

from roadpipe import io
from roadpipe.physics import formats


def test_netcdf_round_trip_keeps_values_units_and_parameters(tmp_path):
    x = np.arange(16) * 0.25
    z = np.sin(x)
    attrs = io.provenance_attrs("road_profile", {"b": {"y": 2, "x": [1, 2]}, "a": 1}, seed=3, ok=True)
    ds = io.profile_dataset(x, z, attrs)
    path = io.write_netcdf(ds, tmp_path / "p.nc")
    back = io.read_netcdf(path, kind="road_profile")
    xr.testing.assert_identical(ds, back)
    assert back["elevation_m"].attrs["units"] == "m"
    assert back["distance_m"].attrs["units"] == "m"
    assert io.parameters_of(back) == {"a": 1, "b": {"x": [1, 2], "y": 2}}
    assert back.attrs["seed"] == 3 and back.attrs["ok"] == "true"


def test_write_netcdf_refuses_unannotated_variables(tmp_path):
    ds = xr.Dataset({"mystery": ("t", np.zeros(3))})
    with pytest.raises(ValueError, match="mystery"):
        io.write_netcdf(ds, tmp_path / "x.nc")
    assert not list(tmp_path.iterdir())


def test_read_netcdf_of_wrong_kind_or_garbage(tmp_path):
    ds = io.profile_dataset(np.arange(8.0), np.zeros(8), io.provenance_attrs("road_profile"))
    io.write_netcdf(ds, tmp_path / "p.nc")
    with pytest.raises(io.InputError, match="expected 'model'"):
        io.read_netcdf(tmp_path / "p.nc", kind="model")
    (tmp_path / "bad.nc").write_text("not netcdf")
    with pytest.raises(io.InputError, match="not a readable netCDF"):
        io.read_netcdf(tmp_path / "bad.nc")


def test_atomic_path_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError):
        with io.atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_atomic_outputs_all_or_nothing(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.csv"
    with pytest.raises(RuntimeError):
        with io.atomic_outputs([a, b]) as (ta, tb):
            ta.write_text("{}")
            raise RuntimeError("second output failed")
    assert list(tmp_path.iterdir()) == []
    with io.atomic_outputs([a, b]) as (ta, tb):
        ta.write_text("{}")
        tb.write_text("x")
    assert a.read_text() == "{}" and b.read_text() == "x"


@pytest.fixture
def set_umask():
    old = os.umask(0o022)
    yield lambda mask: os.umask(mask)
    os.umask(old)


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_writes_honour_umask(tmp_path, set_umask, mask, mode):
    set_umask(mask)
    assert io._umask() == mask
    plain = tmp_path / "plain.txt"
    plain.write_text("x")  # what any other tool would create
    assert stat.S_IMODE(plain.stat().st_mode) == mode
    target = tmp_path / "one.txt"
    with io.atomic_path(target) as tmp:
        tmp.write_text("x")
    a, b = tmp_path / "a.json", tmp_path / "b.csv"
    with io.atomic_outputs([a, b]) as (ta, tb):
        ta.write_text("{}")
        tb.write_text("x")
    nc = io.write_netcdf(xr.Dataset({"v": ("x", np.arange(3.0), {"units": "m", "long_name": "v"})},
                                    coords={"x": ("x", np.arange(3.0), {"units": "m", "long_name": "x"})}),
                         tmp_path / "d.nc")
    for p in (target, a, b, nc):
        assert stat.S_IMODE(p.stat().st_mode) == mode, (p.name, oct(p.stat().st_mode))


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty file"),
        ("distance_m,height\n0,1\n", "missing column"),
        ("distance_m,elevation_m\n", "no data rows"),
        ("distance_m,elevation_m\n0,1\n0.25,abc\n", "line 3, column 'elevation_m'"),
        ("distance_m,elevation_m\n0,1\n0.25,nan\n", "NaN/inf"),
        ("distance_m,elevation_m\n0,1\n0.5,1\n0.25,1\n", "does not increase"),
        ("distance_m,elevation_m\n0,1\n0.25\n", "fields"),
    ],
)
def test_csv_errors_name_the_problem(tmp_path, text, message):
    path = tmp_path / "p.csv"
    path.write_text(text)
    with pytest.raises(io.InputError, match=message):
        io.read_csv_columns(path, ["distance_m", "elevation_m"], position="distance_m")


def test_csv_round_trip(tmp_path):
    x = np.arange(40) * 0.25
    z = 1e-3 * np.cos(x)
    formats.write_profile(io.profile_dataset(x, z), tmp_path / "p.csv")
    back = formats.read_profile(tmp_path / "p.csv")
    np.testing.assert_allclose(back["elevation_m"].values, z, rtol=1e-8)
    assert io.uniform_spacing(back["distance_m"].values) == pytest.approx(0.25)


def test_read_profile_refuses_uneven_spacing(tmp_path):
    x = np.r_[np.arange(10) * 0.25, 5.0]
    io.write_csv_columns(tmp_path / "p.csv", {"distance_m": x, "elevation_m": np.zeros_like(x)})
    with pytest.raises(io.InputError, match="not uniformly spaced"):
        formats.read_profile(tmp_path / "p.csv")


def test_write_csv_columns_is_savetxt_text(tmp_path):
    """The block-formatted text equals numpy.savetxt's, constant and NaN columns included."""
    import io as _io

    rng = np.random.default_rng(0)
    cases = [{"a": rng.normal(size=20000), "v": np.full(20000, 70.7976),
              "x": np.arange(20000) * 0.25},
             {"a": np.full(5, np.nan), "b": np.ones(5)}, {"only": np.full(3, 1.5)},
             {"a": np.array([np.nan, 2.0]), "b": np.array([1e-300, -0.0])}]
    for cols in cases:
        io.write_csv_columns(tmp_path / "c.csv", cols)
        want = _io.StringIO()
        np.savetxt(want, np.column_stack(list(cols.values())), delimiter=",", fmt="%.9g",
                   header=",".join(cols), comments="")
        assert (tmp_path / "c.csv").read_text() == want.getvalue()
