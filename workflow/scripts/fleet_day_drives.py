"""One day's pass files -> drives/<day>/<vehicle>/<name>/ (rule fleet_day_drives;
roadpipe.applications.fleet.process_day_drives). Refused files are results: one line each."""
from pathlib import Path

from roadpipe.applications import fleet
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    for s in fleet.process_day_drives(params.rows, Path(outputs[0]), params.vehicles,
                                      inputs.network, params.cfg):
        print(f"{s['drive']}: {s['status']} {s['km']:.3f} km, {s['pieces']} pieces, "
              f"{s['cpu_s']:.2f} CPU-s {s['reason']}")


run(main, globals())
