"""The truck over one class's training roads at every grid speed (rule training_responses)."""
from roadpipe.applications import simulation
from roadpipe.applications.specs import SimulationSpec
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    sim = SimulationSpec.from_config(params.simulation)
    speeds_kmh = [float(v) for v in params.speeds_kmh]
    roads = io.read_netcdf(inputs.road, kind="training_roads")
    ds = simulation.drive(roads, "bound", speeds_kmh, params.vehicle, sim)
    ds.attrs["iso_class"] = roads.attrs["iso_class"]
    io.write_netcdf(ds, outputs[0])


run(main, globals())
