"""The truck over one class's training roads at every grid speed (rule training_responses)."""
from roadpipe.applications import simulation
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    roads = io.read_netcdf(inputs.road, kind="training_roads")
    ds = simulation.drive(roads, "bound", params.speeds_kmh, params.vehicle, params.simulation)
    ds.attrs["iso_class"] = roads.attrs["iso_class"]
    io.write_netcdf(ds, outputs[0])


run(main, globals())
