"""Quarter-car and pitch-plane step responses and modes, for Fig. 5 (rule step_response)."""
from roadpipe.applications import simulation
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    io.write_netcdf(simulation.step_responses(params.vehicle, params.speed_kmh), outputs[0])


run(main, globals())
