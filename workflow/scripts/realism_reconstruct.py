"""``roadpipe reconstruct`` on every realism drive, as a user runs it (rule realism_reconstruct)."""
import csv
import os
from pathlib import Path

from roadpipe.applications import reconstruct
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    paths = sorted(Path(inputs.records).glob("drive_*.csv"))
    out = Path(outputs[0])
    items = reconstruct.run_many(paths, out, models_dir=os.path.dirname(inputs.manifest),
                                 figures=False, **dict(params.options))
    with open(out / "drives.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["drive", "status", "error", "cpu_s"])
        for it in items:
            w.writerow([Path(it["input"]).stem, "ok" if it["error"] is None else "refused",
                        it["error"] or "", f"{it['cpu_s']:.3f}"])
            print(f"{Path(it['input']).stem}: {it['error'] or 'ok'} ({it['cpu_s']:.1f} s)", flush=True)


run(main, globals())
