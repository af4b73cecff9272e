"""The truck over the range drives (rule range_responses)."""
from roadpipe.applications import generalisation
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    roads = io.read_netcdf(inputs.road, kind="test_roads")
    ds = generalisation.drives(roads, params.spec, params.vehicle, params.simulation)
    ds.attrs["scenario"] = "range"
    io.write_netcdf(ds, outputs[0])


run(main, globals())
