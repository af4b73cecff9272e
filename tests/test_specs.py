"""Typed configuration (roadpipe.applications.specs): every spec builds from config/config.yaml
and config/ci.yaml, knows exactly the schema's keys, refuses an unknown key naming it and its
block, and round-trips through to_dict()."""
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from roadpipe.applications import generalisation, simulation, specs

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = yaml.safe_load((ROOT / "workflow/schemas/config.schema.yaml").read_text())


def _load(name):
    return yaml.safe_load((ROOT / "config" / name).read_text())


def _merge(base, extra):
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _config(extra):
    cfg = _load("config.yaml")
    if extra:
        cfg = _merge(cfg, _load(extra))
    return json.loads(json.dumps(cfg))     # as the rules' plain() hands blocks to the scripts


def _range_drive_spec(cfg, split):
    """workflow/rules/common.smk's range_drive_spec."""
    rm = cfg["range_models"]
    return {**cfg["scenarios"]["generalisation"], "drives": rm[split]["drives"],
            "seed": rm[split]["seed"], "speed_range_kmh": rm["speed_range_kmh"]}


def _blocks(cfg):
    """(spec class or builder, config block, dotted block name) of every block with a spec."""
    out = [(specs.RoadSpec.from_config, cfg["road"], "road"),
           (specs.SimulationSpec.from_config, cfg["simulation"], "simulation"),
           (specs.DamageScenariosSpec.from_config, cfg["damage_scenarios"], "damage_scenarios"),
           (specs.TrainingSpec.from_config, cfg["training"], "training"),
           (specs.RangeModelsSpec.from_config, cfg["range_models"], "range_models"),
           (lambda m: specs.range_model_spec("range_linear", m), cfg["range_models"]["range_linear"],
            "range_models.range_linear")]
    for name, block in cfg["scenarios"].items():
        out.append((lambda m, name=name: specs.scenario_spec(name, m), block, f"scenarios.{name}"))
    for family, block in (("narx", cfg["networks"]["narx"]), ("lookahead", cfg["networks"]["lookahead"]),
                          ("linear", cfg["baselines"]["linear"])):
        out.append((lambda m, family=family: specs.network_spec(family, m), block, family))
    for combo, c in cfg["table4"]["combos"].items():       # rule train_table4's network block
        block = {**cfg["networks"]["narx"], "channels": c["channels"], "input_delays": c["delays"],
                 "feedback_delays": c["delays"]}
        out.append((specs.NarxSpec.from_config, block, f"table4.{combo}"))
    for split in ("train", "validation"):
        out.append((lambda m: specs.GeneralisationSpec.from_config(m), _range_drive_spec(cfg, split),
                    f"range drives {split}"))
    return out


CONFIGS = [None, "ci.yaml"]


@pytest.mark.parametrize("extra", CONFIGS)
def test_every_spec_builds_and_round_trips(extra):
    cfg = _config(extra)
    for build, block, name in _blocks(cfg):
        spec = build(block)
        assert spec.to_dict() == block, name                 # the provenance: the block as given
        again = type(spec).from_config(spec.to_dict())
        assert again == spec and hash(again) == hash(spec), name
        assert json.loads(json.dumps(spec.to_dict())) == block, name   # JSON-able
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(spec, dataclasses.fields(spec)[0].name, None)


@pytest.mark.parametrize("extra", CONFIGS)
def test_specs_convert_types(extra):
    cfg = _config(extra)
    road = specs.RoadSpec.from_config(cfg["road"])
    assert isinstance(road.psd.band_cpm, tuple) and all(isinstance(v, float) for v in road.psd.band_cpm)
    classes = specs.scenario_spec("classes", cfg["scenarios"]["classes"])
    assert classes.speeds_kmh == tuple(float(v) for v in cfg["scenarios"]["classes"]["speeds_kmh"])
    assert all(type(v) is float for v in classes.speeds_kmh)
    assert classes.classes == tuple(cfg["scenarios"]["classes"]["iso_classes"])
    assert specs.scenario_spec("payload", cfg["scenarios"]["payload"]).classes == (
        cfg["scenarios"]["payload"]["iso_class"],)
    look = specs.network_spec("lookahead", cfg["networks"]["lookahead"])
    assert isinstance(look.taps_m, tuple) and all(isinstance(t, tuple) and len(t) == 3 for t in look.taps_m)
    training = specs.TrainingSpec.from_config(cfg["training"])
    assert type(training.epochs) is int and type(training.mu_max) is float
    rm = specs.RangeModelsSpec.from_config(cfg["range_models"])
    gen = specs.GeneralisationSpec.from_config(cfg["scenarios"]["generalisation"])
    for split in ("train", "validation"):
        assert rm.drive_spec(split, gen) == specs.GeneralisationSpec.from_config(_range_drive_spec(cfg, split))
    # hashable: equal configs give one dict key
    assert len({specs.RoadSpec.from_config(cfg["road"]), road}) == 1


def _schema_keys(*path):
    node = SCHEMA
    for p in path:
        node = node["properties"][p] if "properties" in node else node[p]
        if "$ref" in node:
            node = SCHEMA["definitions"][node["$ref"].split("/")[-1]]
    return tuple(node["properties"])


@pytest.mark.parametrize("spec_cls, path", [
    (specs.RoadSpec, ("road",)),
    (specs.PsdSpec, ("road", "psd")),
    (specs.SimulationSpec, ("simulation",)),
    (specs.TrainingSpec, ("training",)),
    (specs.NarxSpec, ("networks", "narx")),
    (specs.LookaheadSpec, ("networks", "lookahead")),
    (specs.LinearSpec, ("baselines", "linear")),
    (specs.RangeModelsSpec, ("range_models",)),
    (specs.RangeLinearSpec, ("range_models", "range_linear")),
    (specs.SpeedBasisSpec, ("range_models", "range_linear", "speed_basis")),
    (specs.ScenarioSpec, ("scenarios", "classes")),
    (specs.GeneralisationSpec, ("scenarios", "generalisation")),
    (specs.SpeedProfilesSpec, ("scenarios", "generalisation", "speed_profiles")),
    (specs.DefectRatesSpec, ("scenarios", "generalisation", "defects")),
])
def test_specs_know_exactly_the_schemas_keys(spec_cls, path):
    assert set(spec_cls.keys()) == set(_schema_keys(*path))


def test_section_and_pothole_specs_know_the_schemas_keys():
    assert set(specs.SectionSpec.keys()) == set(SCHEMA["definitions"]["section"]["properties"])
    assert set(specs.PotholeSpec.keys()) == set(SCHEMA["definitions"]["pothole"]["properties"])
    assert set(specs.DriveSetSpec.keys()) == set(SCHEMA["definitions"]["drive_set"]["properties"])


def _with(block, path, key, value=1):
    """A deep copy of ``block`` with ``key`` added in the sub-block at ``path``."""
    out = json.loads(json.dumps(block))
    node = out
    for p in path:
        node = node[p]
    node[key] = value
    return out


@pytest.mark.parametrize("build, key, path, block, where", [
    (specs.RoadSpec.from_config, "road", ("psd",), "n00", "road.psd"),
    (specs.RoadSpec.from_config, "road", (), "lenght_m", "road"),
    (specs.SimulationSpec.from_config, "simulation", (), "force_sed", "simulation"),
    (specs.TrainingSpec.from_config, "training", (), "mu_inc_", "training"),
    (lambda m: specs.network_spec("narx", m), ("networks", "narx"), (), "epochs", "networks.narx"),
    (lambda m: specs.network_spec("lookahead", m), ("networks", "lookahead"), (), "delays", "networks.lookahead"),
    (lambda m: specs.network_spec("linear", m), ("baselines", "linear"), (), "hidden", "baselines.linear"),
    (lambda m: specs.scenario_spec("noise", m), ("scenarios", "noise"), (), "noise_band", "scenarios.noise"),
    (lambda m: specs.scenario_spec("pothole", m), ("scenarios", "pothole"), ("pothole",), "depth_m",
     "scenarios.pothole.pothole"),
    (lambda m: specs.scenario_spec("generalisation", m), ("scenarios", "generalisation"), ("speed_profiles",),
     "walk", "scenarios.generalisation.speed_profiles"),
    (lambda m: specs.scenario_spec("generalisation", m), ("scenarios", "generalisation"), ("defects",),
     "crack", "scenarios.generalisation.defects"),
    (specs.RangeModelsSpec.from_config, "range_models", ("range_linear", "speed_basis"), "order",
     "range_models.range_linear.speed_basis"),
    (specs.RangeModelsSpec.from_config, "range_models", ("train",), "length_m", "range_models.train"),
    (specs.DamageScenariosSpec.from_config, "damage_scenarios", ("dam1", 0), "depth_m",
     "damage_scenarios.dam1[0]"),
])
def test_an_unknown_key_fails_naming_it_and_its_block(build, key, path, block, where):
    cfg = _config(None)
    base = cfg
    for k in (key,) if isinstance(key, str) else key:
        base = base[k]
    with pytest.raises(ValueError) as err:
        build(_with(base, path, block))
    message = str(err.value)
    assert message.startswith(f"config {where}: unknown key {block!r} (known: ")
    assert "\n" not in message


def test_missing_keys_and_wrong_types_fail_naming_them():
    cfg = _config(None)
    psd = dict(cfg["road"]["psd"])
    del psd["waviness"]
    with pytest.raises(ValueError, match=r"^config road\.psd: missing key 'waviness'$"):
        specs.RoadSpec.from_config({**cfg["road"], "psd": psd})
    with pytest.raises(ValueError, match=r"^config training\.epochs: expected an integer, got 4\.5$"):
        specs.TrainingSpec.from_config({**cfg["training"], "epochs": 4.5})
    with pytest.raises(ValueError, match=r"^config road\.psd\.band_cpm: expected a list of 2"):
        specs.RoadSpec.from_config({**cfg["road"], "psd": {**cfg["road"]["psd"], "band_cpm": [0.1]}})
    with pytest.raises(ValueError, match=r"^config simulation\.extraneous_forces: expected true or false"):
        specs.SimulationSpec.from_config({**cfg["simulation"], "extraneous_forces": "no"})
    with pytest.raises(ValueError, match="exactly one of 'iso_class' and 'iso_classes'"):
        specs.scenario_spec("classes", {**cfg["scenarios"]["classes"], "iso_class": "A"})
    with pytest.raises(ValueError, match="unknown network family 'gru'"):
        specs.network_spec("gru", cfg["networks"]["narx"])


def test_the_functions_refuse_a_config_dict_with_an_unknown_key():
    """A caller still passing the config dict gets it checked as the script's spec would be."""
    cfg = _config("ci.yaml")
    road = _with(cfg["road"], ("psd",), "n00")
    with pytest.raises(ValueError, match=r"config road\.psd: unknown key 'n00'"):
        simulation.training_roads("C", ["lower"], 1, road)
    with pytest.raises(ValueError, match=r"config scenarios\.noise: unknown key 'noise_band'"):
        simulation.scenario_roads("noise", _with(cfg["scenarios"]["noise"], (), "noise_band"), cfg["road"])


def test_a_dict_and_its_spec_make_the_same_roads():
    cfg = _config("ci.yaml")
    road = specs.RoadSpec.from_config(cfg["road"])
    a = simulation.training_roads("C", ["lower", "upper"], 3, road)
    b = simulation.training_roads("C", ["lower", "upper"], 3, cfg["road"])
    np.testing.assert_array_equal(a["elevation_m"].values, b["elevation_m"].values)
    assert a.attrs["parameters_json"] == b.attrs["parameters_json"]
    assert json.loads(a.attrs["parameters_json"]) == {"road": cfg["road"]}


def test_generalisation_dicts_with_keys_of_their_own_keep_them_in_the_provenance():
    """The survey passes its drive specs as dicts with keys of its own
    (training.include_calibration_drives): the drives are the spec's, the provenance the dict's."""
    cfg = _config("ci.yaml")
    block = {**cfg["scenarios"]["generalisation"], "drives": 2}
    spec = specs.GeneralisationSpec.from_config(block)
    road = specs.RoadSpec.from_config(cfg["road"])
    a = generalisation.roads(spec, road)
    b = generalisation.roads({**block, "include_calibration_drives": True}, cfg["road"])
    np.testing.assert_array_equal(a["elevation_runout_m"].values, b["elevation_runout_m"].values)
    assert json.loads(a.attrs["parameters_json"])["spec"] == block
    assert json.loads(b.attrs["parameters_json"])["spec"] == {**block, "include_calibration_drives": True}
