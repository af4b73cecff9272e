"""Roads of the range training/validation drives (rule range_roads)."""
from roadpipe.applications import generalisation
from roadpipe.applications.specs import GeneralisationSpec, RoadSpec
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    # the range drives: scenarios.generalisation on range_models' drives, seed and speeds
    spec = GeneralisationSpec.from_config(params.spec, block="scenarios.generalisation (range drives)")
    road = RoadSpec.from_config(params.road)
    ds = generalisation.roads(spec, road)
    ds.attrs["scenario"] = "range"
    io.write_netcdf(ds, outputs[0])


run(main, globals())
