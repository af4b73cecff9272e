"""The workflow config: valid against its schema; its vehicle names a valid parameter file."""
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from roadpipe.physics import vehicle

ROOT = Path(__file__).resolve().parents[1]


def _load(name):
    return yaml.safe_load((ROOT / "config" / name).read_text())


def _merge(base, extra):
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def test_config_vehicle_names_the_packaged_default():
    name = _load("config.yaml")["vehicle"]
    assert name in vehicle.packaged_vehicles()
    params = vehicle.load_parameters(name)
    assert vehicle.validate_parameters(params) == vehicle.load_parameters()


@pytest.mark.slow
def test_an_unknown_vehicle_fails_at_parse_time_naming_it(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("vehicle: no_such_truck\n")
    proc = subprocess.run([sys.executable, "-m", "snakemake", "-n", "--configfile",
                           str(ROOT / "config" / "ci.yaml"), str(bad)],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode != 0
    out = proc.stdout + proc.stderr
    assert "no_such_truck" in out and "no packaged parameter file" in out


@pytest.mark.parametrize("extra", [None, "ci.yaml"])
def test_configs_validate(extra):
    from snakemake.utils import validate

    cfg = _load("config.yaml")
    if extra:
        cfg = _merge(cfg, _load(extra))
    validate(cfg, str(ROOT / "workflow/schemas/config.schema.yaml"))


def test_every_config_key_is_documented():
    text = (ROOT / "config" / "README.md").read_text()
    for key in _load("config.yaml"):
        assert f"`{key}`" in text, key


def test_yaml_numbers_are_numbers():
    # PyYAML reads 1.0e10 (no sign in the exponent) as a string; the schema would catch it in
    # the workflow, this catches it in the vehicle file too.
    def walk(obj, path=""):
        if isinstance(obj, dict):
            for k, v in obj.items():
                walk(v, f"{path}.{k}")
        elif isinstance(obj, list):
            for i, v in enumerate(obj):
                walk(v, f"{path}[{i}]")
        elif isinstance(obj, str):
            try:
                float(obj)
            except ValueError:
                return
            raise AssertionError(f"{path} is the string {obj!r}, not a number")

    walk(_load("config.yaml"))
    walk(vehicle.load_parameters())
