"""A profilometer's CSV as it comes: its own column names and units (roadpipe.physics.formats
.read_csv_profile), through the survey's measured-profile reader (config ``profile`` block)
and ``roadpipe calibrate --profile-columns/--profile-units``."""
import json
from pathlib import Path

import numpy as np
import pytest

from roadpipe import io
from roadpipe.applications import cli, survey_model
from roadpipe.io import InputError
from roadpipe.physics import formats, road, vehicle

FT, IN = 0.3048, 0.0254
MAP = {"distance_m": "Station", "elevation_m": "Elev"}


@pytest.fixture(scope="module")
def road_m():
    x, z = road.synthesize_profile(300.0, 0.25, road.gd_n0("B", "mean"), np.random.default_rng(1))
    return x, z


def _write(path: Path, header: str, x, z) -> Path:
    path.write_text(header + "\n" + "\n".join(f"{a!r},{b!r}" for a, b in
                                               zip(np.asarray(x).tolist(), np.asarray(z).tolist())) + "\n")
    return path


def test_feet_and_inches_mapped_and_stated_or_named(tmp_path, road_m):
    """Stationing in ft and elevations in in, the columns named by the profilometer: the
    same profile in metres whether the units are stated or carried by the names."""
    x, z = road_m
    ref = _write(tmp_path / "m.csv", "distance_m,elevation_m", x, z)
    stated = _write(tmp_path / "ftin.csv", "Station,Elev", x / FT, z / IN)
    named = _write(tmp_path / "named.csv", "Station_ft,Elev (in)", x / FT, z / IN)
    want = survey_model.read_measured_profile(ref)
    assert want["notes"] == []
    for path, opts in ((stated, {"columns": MAP, "units": {"distance": "ft", "elevation": "in"}}),
                       (named, {"columns": {"distance_m": "Station_ft", "elevation_m": "Elev (in)"}})):
        got = survey_model.read_measured_profile(path, opts)
        assert np.allclose(got["distance_m"], want["distance_m"], rtol=0, atol=1e-9), path
        assert np.allclose(got["elevation_m"], want["elevation_m"], rtol=1e-12, atol=1e-15), path
        assert any("distance ft x 0.3048 -> m" in n and "elevation in x 0.0254 -> m" in n
                   for n in got["notes"]), got["notes"]
    assert formats.unit_in_name("distance_m") == "m" and formats.unit_in_name("z [mm]") == "mm"
    assert formats.unit_in_name("Station") is None and formats.unit_in_name("Elev_mm") == "mm"


def test_what_states_no_unit_is_refused_with_the_evidence(tmp_path, road_m):
    """A mapped column without a unit (stated or in its name) is refused in one line with the
    evidence and the config key that fixes it: the spacing of a distance; the elevations' rms
    and, for elevations in mm, the roughness no road in metres has."""
    x, z = road_m
    ftin = _write(tmp_path / "ftin.csv", "Station,Elev", x / FT, z / IN)
    mm = _write(tmp_path / "mm.csv", "Station,Elev", x, 1e3 * z)
    mm_named_m = _write(tmp_path / "mm_m.csv", "distance_m,elevation_m", x, 1e3 * z)
    rms = formats.detrended_rms(1e3 * z)
    for path, opts, says in (
            (ftin, {"columns": MAP}, ["distance column 'Station' states no unit",
                                      "median spacing 0.8202", "profile.units.distance, one of m"]),
            (mm, {"columns": MAP, "units": {"distance": "m"}},
             ["elevation column 'Elev' states no unit", f"rms about the linear trend is {rms:.4g}",
              "above ISO 8608 class H's upper bound", "in mm?", "profile.units.elevation, one of m, mm"]),
            (ftin, {"columns": MAP, "units": {"distance": "ft"}},
             ["elevation column 'Elev' states no unit", "in feet and in inches alike"]),
            (mm_named_m, None, ["Gd(n0) =", f"rms about the linear trend {rms:.4g} as read",
                                "elevations in mm?", "profile.units.elevation: mm"]),
            (ftin, {"columns": {"distance_m": "Station_ft", "elevation_m": "Elev"}},
             ["missing column(s) 'Station_ft' (for distance_m, the survey config's profile.columns)",
              "found Station, Elev"]),
            (_write(tmp_path / "named.csv", "Station_ft,Elev_in", x / FT, z / IN),
             {"columns": {"distance_m": "Station_ft", "elevation_m": "Elev_in"},
              "units": {"distance": "m"}},
             ["distance column 'Station_ft' is in ft by its name", "contradicts it"])):
        with pytest.raises(InputError) as exc:
            survey_model.read_measured_profile(path, opts)
        msg = str(exc.value)
        assert "\n" not in msg and msg.startswith(str(path)), msg
        for s in says:
            assert s in msg, (s, msg)
    print(f"mm as metres: rms {rms:.4g}")
    erd = tmp_path / "p.erd"
    formats.write_erd(erd, x, [z])
    with pytest.raises(InputError, match="applies to CSV profiles"):
        survey_model.read_measured_profile(erd, {"columns": MAP})
    assert survey_model.read_measured_profile(      # the shipped identity mapping: fine
        erd, {"columns": dict(zip(formats.PROFILE_COLUMNS, formats.PROFILE_COLUMNS)),
              "units": {"distance": "auto", "elevation": "auto"}})["notes"] == []


def test_survey_calibration_reads_the_mapped_profile(tmp_path):
    """The survey's calibration (survey_model.calibrate) on the example's stretch with its
    profile rewritten as a profilometer's ft/in CSV and the config's profile block: the same
    factors as from the metres file, and the conversion in the run's profile_notes."""
    import yaml

    from roadpipe.applications import survey_example

    cfg = yaml.safe_load((Path(__file__).resolve().parents[1] / "config" / "survey.yaml").read_text())
    cfg["calibration"]["length_m"] = 300.0
    car = survey_example.true_vehicle(cfg)
    survey_example.calibration_files(cfg, car, tmp_path / "run.csv", tmp_path / "profile.csv")
    p = io.read_csv_columns(tmp_path / "profile.csv", ["distance_m", "elevation_m"])
    _write(tmp_path / "ftin.csv", "Station,Elev", p["distance_m"] / FT, p["elevation_m"] / IN)
    nominal = vehicle.load_parameters(cfg["vehicle"])
    ref = survey_model.calibrate(cfg, nominal, tmp_path / "run.csv", tmp_path / "profile.csv",
                                 tmp_path / "ref" / "calibrated.yaml")
    cfg["profile"] = {"columns": MAP, "units": {"distance": "ft", "elevation": "in"}}
    got = survey_model.calibrate(cfg, nominal, tmp_path / "run.csv", tmp_path / "ftin.csv",
                                 tmp_path / "ftin" / "calibrated.yaml")
    worst = max(abs(got["factors"][k] / ref["factors"][k] - 1) for k in ref["factors"])
    assert worst < 1e-6, (got["factors"], ref["factors"])
    assert got["offset_m"] == pytest.approx(ref["offset_m"], abs=1e-6)
    assert any("elevation in x 0.0254" in n for n in got["profile_notes"]), got["profile_notes"]
    print(f"ft/in profile vs metres: largest relative factor difference {worst:.2e}")


def test_calibrate_command_options(tmp_path, road_m, capsys):
    """roadpipe calibrate --profile-columns/--profile-units: the profile is read before the
    record (a missing record is the next error), an undeclared one is refused in one line
    naming the option, a bad option value is a usage error."""
    x, z = road_m
    ftin = _write(tmp_path / "ftin.csv", "Station,Elev", x / FT, z / IN)
    base = ["calibrate", str(tmp_path / "none.csv"), "--profile", str(ftin),
            "--models", str(tmp_path / "models")]
    assert cli.main([*base, "--profile-columns", "distance_m=Station,elevation_m=Elev",
                     "--profile-units", "distance=ft,elevation=in"]) == 2
    err = capsys.readouterr().err
    assert "distance ft x 0.3048 -> m (stated); elevation in x 0.0254 -> m (stated)" in err
    assert err.strip().splitlines()[-1].endswith("none.csv: no such file"), err
    assert cli.main([*base, "--profile-columns", "distance_m=Station,elevation_m=Elev"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--profile-units distance=UNIT, one of m" in err, err
    for bad, says in ((["--profile-units", "distance=yd"], "distance must be one of auto, m"),
                      (["--profile-columns", "dist=Station"], "unknown key 'dist'")):
        with pytest.raises(SystemExit) as exc:
            cli.main([*base, *bad])
        assert exc.value.code == 2 and says in capsys.readouterr().err
    assert not (tmp_path / "models").exists()


def test_survey_config_profile_block():
    """The schema takes the profile block of a user config (merged over the defaults) and
    refuses a unit it does not know in one line naming the key."""
    import copy

    import yaml

    from roadpipe.applications.specs import validate_config

    root = Path(__file__).resolve().parents[1]
    base = yaml.safe_load((root / "config" / "survey.yaml").read_text())
    schema = root / "workflow" / "schemas" / "survey.schema.yaml"
    cfg = copy.deepcopy(base)
    cfg["profile"] = {"columns": MAP, "units": {"distance": "ft"}}
    validate_config(cfg, schema, "survey config")
    assert cfg["profile"]["units"] == {"distance": "ft", "elevation": "auto"}
    cfg = copy.deepcopy(base)
    cfg["profile"]["units"]["distance"] = "yd"
    with pytest.raises(InputError, match=r"^survey config: profile.units.distance: 'yd' is not one of"):
        validate_config(cfg, schema, "survey config")
