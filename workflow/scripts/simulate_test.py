"""The truck over one scenario's test roads: speeds, payloads, sensor noise (rule test_responses)."""
from roadpipe.applications import generalisation
from roadpipe.applications import simulation
from roadpipe.applications.specs import SimulationSpec, scenario_spec
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    roads = io.read_netcdf(inputs.road, kind="test_roads")
    # the roads file names its scenario, and so which block params.spec is
    spec = scenario_spec(roads.attrs["scenario"], params.spec)
    sim = SimulationSpec.from_config(params.simulation)
    if roads.attrs["scenario"] == "generalisation":
        ds = generalisation.drives(roads, spec, params.vehicle, sim)
    else:
        ds = simulation.drive(
            roads,
            "road_case",
            spec.speeds_kmh,
            params.vehicle,
            sim,
            payload_fractions=spec.payload_fraction or (0.0,),
            noise_to_signal=spec.noise_to_signal or (0.0,),
            noise_band_hz=spec.noise_band_hz or (1.0, 25.0),
            noise_seed=spec.seed,
        )
    ds.attrs["scenario"] = roads.attrs["scenario"]
    io.write_netcdf(ds, outputs[0])


run(main, globals())
