"""Held-out test roads of one scenario (rule test_roads)."""
from roadpipe.applications import experiment, generalisation
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    if params.scenario == "generalisation":
        ds = generalisation.roads(params.spec, params.road)
    else:
        ds = experiment.scenario_roads(params.scenario, params.spec, params.road, params.damage)
    io.write_netcdf(ds, outputs[0])


run(main, globals())
