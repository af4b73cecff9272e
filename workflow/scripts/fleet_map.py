"""Every day fused into the map and its tables (rule fleet_map)."""
from pathlib import Path

from roadpipe.applications import fleet
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    s = fleet.make_map(list(inputs.days), inputs.network, Path(outputs[0]).parent, params.cfg,
                       params.ignored)
    print(f"{s['days']} days, {s['drives']} drives {s['drives_by_status']}, "
          f"{s['segments_with_iri']} of {s['segments']} segments with an IRI")


run(main, globals())
