"""The links' reference profiles from the reference days' passes (rule fleet_references)."""

from roadpipe.applications import fleet
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    refs = fleet.make_references(list(inputs.drives), inputs.network, outputs[0],
                                 {"reference_days": params.reference_days})
    print(f"{len(refs)} link references from the drives of {params.reference_days}")


run(main, globals())
