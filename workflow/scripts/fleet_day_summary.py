"""One day's passes registered to the references and summarised (rule fleet_day_summary)."""
from pathlib import Path

from roadpipe.applications import fleet
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    day = Path(inputs.drives).name
    s = fleet.summarise_day(day, inputs.drives, inputs.references, inputs.network, outputs[0],
                            {"change": params.change})
    print(f"{day}: {len(s.pieces)} pieces, {int(s.pieces.aligned.sum())} aligned, "
          f"{len(s.events)} events")


run(main, globals())
