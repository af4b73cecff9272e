"""The truck over one scenario's test roads: speeds, payloads, sensor noise (rule test_responses)."""
from roadpipe.applications import generalisation
from roadpipe.applications import simulation
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    roads = io.read_netcdf(inputs.road, kind="test_roads")
    spec = params.spec
    if roads.attrs["scenario"] == "generalisation":
        ds = generalisation.drives(roads, spec, params.vehicle, params.simulation)
    else:
        ds = simulation.drive(
            roads,
            "road_case",
            spec["speeds_kmh"],
            params.vehicle,
            params.simulation,
            payload_fractions=spec.get("payload_fraction", [0.0]),
            noise_to_signal=spec.get("noise_to_signal", [0.0]),
            noise_band_hz=spec.get("noise_band_hz", [1.0, 25.0]),
            noise_seed=spec["seed"],
        )
    ds.attrs["scenario"] = roads.attrs["scenario"]
    io.write_netcdf(ds, outputs[0])


run(main, globals())
