"""Roads of the range training/validation drives (rule range_roads)."""
from roadpipe.applications import generalisation
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    ds = generalisation.roads(params.spec, params.road)
    ds.attrs["scenario"] = "range"
    io.write_netcdf(ds, outputs[0])


run(main, globals())
