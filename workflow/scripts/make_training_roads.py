"""Training roads of one ISO class at each PSD bound (rule training_roads)."""
from roadpipe.applications import simulation
from roadpipe.applications.specs import RoadSpec
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    road = RoadSpec.from_config(params.road)
    ds = simulation.training_roads(params.iso_class, list(params.bounds), int(params.seed), road)
    io.write_netcdf(ds, outputs[0])


run(main, globals())
