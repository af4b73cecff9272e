"""Held-out test roads of one scenario (rule test_roads)."""
from roadpipe.applications import generalisation
from roadpipe.applications import simulation
from roadpipe.applications.specs import DamageScenariosSpec, RoadSpec, scenario_spec
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    spec = scenario_spec(params.scenario, params.spec)
    road = RoadSpec.from_config(params.road)
    damage = DamageScenariosSpec.from_config(params.damage)
    if params.scenario == "generalisation":
        ds = generalisation.roads(spec, road)
    else:
        ds = simulation.scenario_roads(params.scenario, spec, road, damage)
    io.write_netcdf(ds, outputs[0])


run(main, globals())
