"""The workflow config: valid against its schema, the vehicle block equal to the library default."""
from pathlib import Path

import pytest
import yaml

from roadpipe import vehicle

ROOT = Path(__file__).resolve().parents[1]


def _load(name):
    return yaml.safe_load((ROOT / "config" / name).read_text())


def _merge(base, extra):
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def test_config_vehicle_block_is_the_packaged_default():
    assert _load("config.yaml")["vehicle"] == vehicle.load_parameters()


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
