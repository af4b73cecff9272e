"""Metrics of one scenario's reconstructions, with both class selections (rule assess)."""
from roadpipe.applications import experiment
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    roads = io.read_netcdf(inputs.roads, kind="test_roads")
    responses = io.read_netcdf(inputs.responses, kind="vehicle_responses")
    recs = [io.read_netcdf(p, kind="reconstructions") for p in inputs.reconstructions]
    ds = experiment.assess_scenario(roads, responses, recs, params.assessment)
    io.write_netcdf(ds, outputs[0])


run(main, globals())
