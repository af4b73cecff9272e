"""A network from the reference days' GPS tracks (rule fleet_network, config network: null)."""
from roadpipe.applications import fleet
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    fleet.network_from_drives(list(inputs.files), outputs[0], params.cfg)


run(main, globals())
