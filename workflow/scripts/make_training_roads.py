"""Training roads of one ISO class at each PSD bound (rule training_roads)."""
from roadpipe.applications import simulation
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    ds = simulation.training_roads(params.iso_class, params.bounds, params.seed, params.road)
    io.write_netcdf(ds, outputs[0])


run(main, globals())
