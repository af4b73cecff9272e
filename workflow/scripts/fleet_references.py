"""The links' reference profiles from the reference days' passes (rule fleet_references)."""
from pathlib import Path

from roadpipe.applications import fleet
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    dirs = [d for day in inputs.drives for d in sorted(Path(day).glob("*/*"))
            if (d / "status.json").is_file()]
    refs = fleet.make_references(dirs, inputs.network, outputs[0],
                                 {"reference_days": params.reference_days})
    print(f"{len(refs)} link references from {len(dirs)} drives of {params.reference_days}")


run(main, globals())
