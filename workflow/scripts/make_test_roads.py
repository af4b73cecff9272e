"""Held-out test roads of one scenario (rule test_roads)."""
from roadpipe.applications import generalisation
from roadpipe.applications import simulation
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    if params.scenario == "generalisation":
        ds = generalisation.roads(params.spec, params.road)
    else:
        ds = simulation.scenario_roads(params.scenario, params.spec, params.road, params.damage)
    io.write_netcdf(ds, outputs[0])


run(main, globals())
