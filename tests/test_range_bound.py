"""The range model's bound (DESIGN: "No inverse crime"): range_linear is trained on drives of
the nominal truck (the one the Kalman route believes in), range_linear_true_vehicle on drives of
the simulator's exact truck, a labelled bound that users are not offered. The drives' trucks
are checked end to end in test_workflow (the CI run)."""
import argparse

import pytest

from roadpipe.applications import cli, specs
from roadpipe.reconstruction import registry


def test_the_range_bound_is_labelled_and_never_offered():
    """A family of its own, layout "range", trained like range_linear (its kind and config
    block), given no truth at run time, and no choice of `roadpipe reconstruct --method` or
    `--protocol` (whose default stays range_linear)."""
    bound = registry.method("range_linear_true_vehicle")
    assert bound.true_vehicle and not bound.honest and bound.command is None
    assert bound.layout == "range" and bound.family in registry.RANGE_FAMILIES
    assert bound.family != registry.method("range_linear").family
    assert not bound.reads_truth and registry.method("kalman_true_vehicle").reads_truth
    assert "a bound, not a result" in bound.label
    assert registry.RANGE_MODEL_KINDS == {"range_linear": "range_linear",
                                          "range_linear_true_vehicle": "range_linear"}
    assert registry.DEFAULT_PROTOCOLS[registry.DEFAULT_METHOD] != "range_linear_true_vehicle"
    assert bound.family not in registry.ROUTES.values()
    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    opts = {o: a for a in sub.choices["reconstruct"]._actions for o in a.option_strings}
    offered = set(opts["--method"].choices) | set(opts["--protocol"].choices)
    assert "range" in offered and "range_linear" in offered
    assert "range_linear_true_vehicle" not in offered


def test_range_models_vehicle_is_the_nominal_truck_only():
    """range_models.vehicle names the truck of the default's drives: "nominal" (absent: the
    same); the exact truck is the bound's, never the default's."""
    block = {"train": {"drives": 2, "seed": 1}, "validation": {"drives": 2, "seed": 2},
             "speed_range_kmh": [20.0, 80.0],
             "range_linear": {"channels": ["accel_sprung_mps2"], "taps_m": [[-5.0, 10.0, 0.25]],
                              "speed_basis": {"centre_kmh": 50.0, "scale_kmh": 30.0, "degree": 1},
                              "ridge": "gcv"}}
    assert specs.RangeModelsSpec.from_config(block).vehicle is None
    assert specs.RangeModelsSpec.from_config({**block, "vehicle": "nominal"}).vehicle == "nominal"
    with pytest.raises(ValueError, match="range_models.vehicle"):
        specs.RangeModelsSpec.from_config({**block, "vehicle": "exact"})
