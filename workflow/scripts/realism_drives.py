"""The realism drives: each as the CSV a logger writes, its truth in a separate file
(rule realism_drives)."""
from pathlib import Path

from roadpipe import io
from roadpipe.applications import realism
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    spec = realism.settings(params.spec)
    drawn = realism.draw_drives(spec)
    folder = Path(outputs.records)
    folder.mkdir(parents=True, exist_ok=True)
    truths = []
    for d in drawn:
        cols, truth = realism.simulate_drive(d, spec, dict(params.vehicle), float(params.dx_m))
        realism.write_drive(folder / f"drive_{d['drive']:03d}.csv", cols)
        truths.append(truth)
        print(f"drive {d['drive']}: {d['kind']}, {truth['length_m']:.0f} m, "
              f"{cols['time_s'][-1]:.0f} s, channels {', '.join(d['channels'])}", flush=True)
    io.write_netcdf(realism.truth_dataset(drawn, truths, spec, dict(params.vehicle)), outputs.truth)


run(main, globals())
