"""Config strictness: an unknown key at any level of the main config, the survey config or a
vehicle file is refused in one line naming its path and the nearest known key; a user
config's `key: null` removes the default's key; a logger without GPS works or is refused
before any job runs. Regression tests of a careless user's findings."""
import copy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from snakemake.utils import update_config

from roadpipe.applications import cli, specs, survey, survey_example
from roadpipe.io import InputError
from roadpipe.physics import vehicle
from roadpipe.reconstruction import logger

ROOT = Path(__file__).resolve().parents[1]
SURVEY_SCHEMA = ROOT / "workflow" / "schemas" / "survey.schema.yaml"
MAIN_SCHEMA = ROOT / "workflow" / "schemas" / "config.schema.yaml"


def _load(name):
    return yaml.safe_load((ROOT / "config" / name).read_text())


def _merged(default, *users):
    """The config as Snakemake makes it: each --configfile merged over the workflow's
    configfile: key by key (snakemake.utils.update_config)."""
    cfg = copy.deepcopy(_load(default))
    for user in users:
        update_config(cfg, copy.deepcopy(user))
    return cfg


def _survey(user=None):
    return _merged("survey.yaml", *([user] if user else []))


def _refusal(cfg, schema, label):
    with pytest.raises(InputError) as err:
        specs.validate_config(cfg, schema, label)
    message = str(err.value)
    assert "\n" not in message and "Failed validating" not in message, message
    return message


# ----------------------------------------------------------------------------- valid configs
@pytest.mark.parametrize("users", [[], ["ci.yaml"]])
def test_the_main_configs_pass(users):
    cfg = _merged("config.yaml", *(_load(u) for u in users))
    assert specs.validate_config(cfg, MAIN_SCHEMA) == []


@pytest.mark.parametrize("users", [[], ["survey_unknown.yaml"]])
def test_the_survey_configs_pass(users):
    cfg = _merged("survey.yaml", *(_load(u) for u in users))
    assert specs.validate_config(cfg, SURVEY_SCHEMA, "survey config") == []
    survey.check_logger(cfg)
    assert cfg["survey_files"] is None and cfg["road"]["psd"]["waviness_high"] is None


def test_the_schema_defaults_are_filled():
    cfg = _survey()
    del cfg["localized"], cfg["profile_format"], cfg["calibration"]["max_offset_m"]
    specs.validate_config(cfg, SURVEY_SCHEMA, "survey config")
    assert cfg["profile_format"] == "csv" and cfg["calibration"]["max_offset_m"] == 5.0
    assert cfg["localized"] == survey.LOCALIZED_DEFAULTS


# ----------------------------------------------------------------------------- unknown keys
@pytest.mark.parametrize("user, line", [
    ({"methd": "range"}, "survey config: unknown key methd (did you mean method?)"),
    ({"localized": {"treshold_m_per_km": 3}},
     "survey config: unknown key localized.treshold_m_per_km (did you mean threshold_m_per_km?)"),
    ({"logger": {"mapping": {"latt": "gps_lat"}}},
     "survey config: unknown key logger.mapping.latt (did you mean lat?)"),
    ({"logger": {"speed_unit": "kmh"}},
     "survey config: unknown key logger.speed_unit (did you mean speed_units?)"),
    ({"road": {"psd": {"n00_cpm": 0.1}}},
     "survey config: unknown key road.psd.n00_cpm (did you mean n0_cpm?)"),
    ({"simulation": {"antialiasing": "causal"}},
     "survey config: unknown key simulation.antialiasing (did you mean antialias?)"),
    ({"drive_conditions": {"defects": {"potholes": 0.1}}},
     "survey config: unknown key drive_conditions.defects.potholes (did you mean pothole?)"),
    ({"training": {"drive": 5}}, "survey config: unknown key training.drive (did you mean drives?)"),
    ({"range_linear": {"speed_basis": {"degre": 2}}},
     "survey config: unknown key range_linear.speed_basis.degre (did you mean degree?)"),
    ({"example": {"gps": {"rate": 5.0}}},
     "survey config: unknown key example.gps.rate (did you mean rate_hz?)"),
    ({"example": {"route": {"heading": 3.0}}},
     "survey config: unknown key example.route.heading (did you mean heading_deg?)"),
    ({"example": {"true_vehicle": {"uncertainity": 0.1}}},
     "survey config: unknown key example.true_vehicle.uncertainity (did you mean uncertainty?)"),
    ({"calibration": {"runs": [{"speed_kmh": [40.0], "payload": 0.1}]}},
     "survey config: unknown key calibration.runs[0].payload (did you mean payload_fraction?)"),
    ({"repeatability": {"tolerance": 5.0}},
     "survey config: unknown key repeatability.tolerance (did you mean tolerance_m?)"),
    ({"reconstruction": {"methd": "range"}}, "survey config: unknown key reconstruction ("),
])
def test_the_survey_config_refuses_an_unknown_key_at_every_level(user, line):
    message = _refusal(_survey(user), SURVEY_SCHEMA, "survey config")
    assert message.startswith(line), message


def test_a_misspelt_required_key_is_refused_as_unknown_not_as_missing():
    cfg = _survey()
    cfg["repeatability"] = {"tolerence_m": 10.0}        # the user's file replaced the block
    assert _refusal(cfg, SURVEY_SCHEMA, "survey config") == (
        "survey config: unknown key repeatability.tolerence_m (did you mean tolerance_m?)")


def test_two_unknown_keys_are_one_line():
    message = _refusal(_survey({"methd": "range", "localized": {"bse_m": 5.0}}), SURVEY_SCHEMA,
                       "survey config")
    assert message == ("survey config: unknown key methd (did you mean method?); "
                       "unknown key localized.bse_m (did you mean base_m?)")


def test_nothing_near_lists_the_known_keys():
    message = _refusal(_survey({"repeatability": {"zzz": 1}}), SURVEY_SCHEMA, "survey config")
    assert message == "survey config: unknown key repeatability.zzz (known: tolerance_m)"


@pytest.mark.parametrize("user, line", [
    ({"assessment": {"welch_npseg": 256}},
     "config: unknown key assessment.welch_npseg (did you mean welch_nperseg?)"),
    ({"scenarios": {"noise": {"noise_band": [1, 25]}}},
     "config: unknown key scenarios.noise.noise_band (did you mean noise_band_hz?)"),
    ({"figures": {"per_figure": {"fig08": {"font_sze": 9}}}},
     "config: unknown key figures.per_figure.fig08.font_sze (did you mean font_size?)"),
    ({"results_dri": "x"}, "config: unknown key results_dri (did you mean results_dir?)"),
    ({"road": {"length_m": "long"}}, "config: road.length_m: 'long' is not of type 'number'"),
])
def test_the_main_config_refusal_is_one_line(user, line):
    assert _refusal(_merged("config.yaml", user), MAIN_SCHEMA, "config") == line


# ----------------------------------------------------------------------------- key: null
def test_null_removes_a_default_key():
    cfg = _survey({"logger": {"mapping": {"lat": None, "lon": None}, "speed_units": "mps"}})
    assert cfg["logger"]["mapping"]["lat"] is None           # Snakemake's merge keeps the null
    removed = specs.validate_config(cfg, SURVEY_SCHEMA, "survey config")
    assert removed == ["logger.mapping.lat", "logger.mapping.lon"]
    assert "lat" not in cfg["logger"]["mapping"] and "lon" not in cfg["logger"]["mapping"]
    assert cfg["logger"]["mapping"]["speed_kmh"] == "gps_speed"
    survey.check_logger(cfg)


def test_null_of_a_key_with_a_default_gives_the_schema_default():
    cfg = _survey({"profile_format": None, "localized": {"base_m": None}})
    specs.validate_config(cfg, SURVEY_SCHEMA, "survey config")
    assert cfg["profile_format"] == "csv" and cfg["localized"]["base_m"] == 7.62


def test_null_stays_where_it_is_a_value():
    cfg = _survey({"survey_files": None, "road": {"psd": {"waviness_high": None}}})
    assert specs.validate_config(cfg, SURVEY_SCHEMA, "survey config") == []
    assert cfg["survey_files"] is None and cfg["road"]["psd"]["waviness_high"] is None


def test_null_of_a_required_key_is_refused_naming_it():
    assert _refusal(_survey({"training": {"seed": None}}), SURVEY_SCHEMA, "survey config") == (
        "survey config: training.seed is required: null removes a key only where it is optional")
    # the example's keys are required only where the example is used (check_example)
    cfg = _survey({"calibration": {"seed": None}})
    assert specs.validate_config(cfg, SURVEY_SCHEMA, "survey config") == ["calibration.seed"]
    with pytest.raises(InputError, match=r"^survey config: calibration.seed is required: "
                                         "calibration_files is null"):
        survey_example.check_example(cfg)
    assert _refusal(_merged("config.yaml", {"training": {"epochs": None}}), MAIN_SCHEMA,
                    "config") == ("config: training.epochs is required: null removes a key "
                                  "only where it is optional")


def test_null_of_an_unknown_key_is_refused_as_unknown():
    assert _refusal(_survey({"logger": {"mapping": {"latitude": None}}}), SURVEY_SCHEMA,
                    "survey config").startswith("survey config: unknown key logger.mapping.latitude")


def test_a_whole_block_can_be_removed_when_it_is_optional():
    cfg = _survey({"calibration": {"runs": None}})
    assert specs.validate_config(cfg, SURVEY_SCHEMA, "survey config") == ["calibration.runs"]
    assert "runs" not in cfg["calibration"]


# ----------------------------------------------------------------------------- no GPS
def _no_gps(**logger_keys):
    cfg = _survey({"logger": {"mapping": {"lat": None, "lon": None}, **logger_keys}})
    specs.validate_config(cfg, SURVEY_SCHEMA, "survey config")
    return cfg


def test_a_logger_that_cannot_work_is_refused_before_any_job():
    with pytest.raises(InputError, match=r"^survey config: logger\.mapping has no lat/lon .*"
                                         r"set logger\.speed_units to kmh or mps$"):
        survey.check_logger(_no_gps())
    cfg = _survey({"logger": {"mapping": {"lat": None}}})
    specs.validate_config(cfg, SURVEY_SCHEMA, "survey config")
    with pytest.raises(InputError, match="maps lon but not lat"):
        survey.check_logger(cfg)
    survey.check_logger(_no_gps(speed_units="mps"))
    cfg = _no_gps()
    cfg["logger"]["mapping"]["distance_m"] = "odometer_m"   # a reference for the speed's units
    survey.check_logger(cfg)


def test_the_example_logger_without_gps_writes_and_reads_without_positions(tmp_path):
    cfg = _no_gps(speed_units="mps")
    cfg["example"].update(files=1, length_m=150.0, repeats=0, malformed_files=0)
    car = survey_example.true_vehicle(cfg)
    path = survey_example.example_logger_file(cfg, car, 0, tmp_path / "drive_000.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert "gps_lat" not in header and "lat" not in header and "gps_speed" in header
    lg = cfg["logger"]
    rec = logger.read_logger(path, lg["mapping"], accel_units=lg["accel_units"],
                             speed_units=lg["speed_units"], gravity=lg["gravity"])
    assert rec.lat is None and rec.lon is None
    assert survey._lat_lon_at(rec, [0.0, 50.0]) == [(None, None), (None, None)]


# ----------------------------------------------------------------------------- vehicle files
@pytest.fixture
def truck():
    return vehicle.load_parameters("haul_truck")


def _vehicle_file(tmp_path, params, text=None):
    path = tmp_path / "my_truck.yaml"
    path.write_text(text if text is not None else yaml.safe_dump(params))
    return path


@pytest.mark.parametrize("change, says", [
    (lambda p: p.update(gravity=9.81), "unknown key gravity (did you mean gravity_mps2?)"),
    (lambda p: p["front_axle"].update(tyre_stifness_npm=1.0),
     "unknown key front_axle.tyre_stifness_npm (did you mean tyre_stiffness_npm?)"),
    (lambda p: p["body"].update(sprung_mass=1.0),
     "unknown key body.sprung_mass (did you mean sprung_mass_kg?)"),
    (lambda p: p["driver"].update(seated_fractoin=0.7),
     "unknown key driver.seated_fractoin (did you mean seated_fraction?)"),
    (lambda p: p.update(body=65790.0), "'body' must be a mapping of sprung_mass_kg, pitch_inertia_kgm2"),
    (lambda p: p["body"].update(sprung_mass_kg="6.5e4"),
     "'body.sprung_mass_kg' is not a number: '6.5e4' (YAML reads a number like 2.6e6 as text"),
    (lambda p: p["body"].update(sprung_mass_kg="heavy"), "'body.sprung_mass_kg' is not a number: 'heavy'"),
    (lambda p: p["geometry"].update(seat_m=True), "'geometry.seat_m' is not a number: True"),
    (lambda p: p["rear_axle"].update(suspension_damping_nspm=None),
     "'rear_axle.suspension_damping_nspm' is not a number: None"),
    (lambda p: p["seat_cushion_table"].update(preload_n=[300, "x", 500]),
     "'seat_cushion_table.preload_n[1]' is not a number: 'x'"),
    (lambda p: p["driver"].update(masses_kg=[2.0, 6.0, "2", 42.5]),
     "'driver.masses_kg[2]' is not a number: '2'"),
    (lambda p: p.update(name=7), "'name' must be text, got 7"),
    (lambda p: p["quarter_car"].update(tyre_damping_nspm=-1.0),
     "'quarter_car.tyre_damping_nspm' must be >= 0"),
])
def test_a_vehicle_file_is_refused_in_one_line_naming_the_key(truck, tmp_path, change, says):
    params = copy.deepcopy(truck)
    change(params)
    path = _vehicle_file(tmp_path, params)
    with pytest.raises(InputError) as err:
        vehicle.load_parameters(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"vehicle '{path}': "), message
    assert says in message, message


def test_a_vehicle_file_that_is_not_yaml_is_one_line(tmp_path):
    path = _vehicle_file(tmp_path, None, "body: [unclosed\ngeometry: {a: 1\n")
    with pytest.raises(InputError) as err:
        vehicle.load_parameters(path)
    assert "\n" not in str(err.value) and "not valid YAML" in str(err.value)
    assert "line " in str(err.value)
    with pytest.raises(InputError, match="must be a mapping of keys, got"):
        vehicle.load_parameters(_vehicle_file(tmp_path, None, "- 1\n- 2\n"))


@pytest.mark.parametrize("name", vehicle.packaged_vehicles())
def test_the_packaged_vehicles_pass(name):
    params = vehicle.load_parameters(name)
    assert vehicle.validate_parameters(copy.deepcopy(params)) == params


def test_the_command_prints_a_bad_vehicle_file_as_one_line(truck, tmp_path, capsys):
    params = copy.deepcopy(truck)
    params["front_axle"]["tyre_stifness_npm"] = 1.0
    path = _vehicle_file(tmp_path, params)
    assert cli.main(["vehicle", "--vehicle", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did you mean tyre_stiffness_npm?" in err[0], err


# ----------------------------------------------------------------------------- through Snakemake
def _dry_run(snakefile, configfiles, tmp_path, user):
    extra = tmp_path / "user.yaml"
    extra.write_text(yaml.safe_dump(user))
    return subprocess.run([sys.executable, "-m", "snakemake", "-n", "-s", snakefile, "--configfile",
                           *configfiles, str(extra)], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.workflow
@pytest.mark.parametrize("snakefile, configfiles, user, line", [
    ("workflow/Snakefile.survey", ["config/survey.yaml"], {"methd": "range"},
     "survey config: unknown key methd (did you mean method?)"),
    ("workflow/Snakefile.survey", ["config/survey.yaml"],
     {"logger": {"mapping": {"lat": None, "lon": None}}},
     "survey config: logger.mapping has no lat/lon"),
    ("Snakefile", ["config/ci.yaml"], {"assessment": {"welch_npseg": 256}},
     "config: unknown key assessment.welch_npseg (did you mean welch_nperseg?)"),
])
def test_a_dry_run_refuses_in_one_line(tmp_path, snakefile, configfiles, user, line):
    proc = _dry_run(snakefile, configfiles, tmp_path, user)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0
    lines = [ln for ln in out.splitlines() if ln.startswith(line)]
    assert len(lines) == 1, out[-3000:]
    assert "Failed validating" not in out


@pytest.mark.workflow
def test_a_dry_run_without_gps_plans_the_survey(tmp_path):
    proc = _dry_run("workflow/Snakefile.survey", ["config/survey.yaml"], tmp_path,
                    {"logger": {"mapping": {"lat": None, "lon": None}, "speed_units": "mps"},
                     "results_dir": str(tmp_path / "results")})
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
