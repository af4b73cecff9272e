"""The truck over the range drives (rule range_responses)."""
from roadpipe.applications import generalisation
from roadpipe.applications.specs import GeneralisationSpec, SimulationSpec
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    spec = GeneralisationSpec.from_config(params.spec, block="scenarios.generalisation (range drives)")
    sim = SimulationSpec.from_config(params.simulation)
    roads = io.read_netcdf(inputs.road, kind="test_roads")
    ds = generalisation.drives(roads, spec, params.vehicle, sim)
    ds.attrs["scenario"] = "range"
    io.write_netcdf(ds, outputs[0])


run(main, globals())
