"""Every method's command output on the realism drives scored against the truth (rule realism_assess)."""
import json
from pathlib import Path

import numpy as np
import pandas as pd

from roadpipe import io
from roadpipe.applications import realism_assessment as ra
from roadpipe.reconstruction import readers
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    truth = io.read_netcdf(inputs.truth, kind="realism_truth")
    dx = float(params.dx_m)
    records = Path(inputs.records)
    stationing = {}
    for i in truth["drive"].values:
        path = records / f"drive_{i:03d}.csv"
        chans = truth["channels"].values[i].split()
        try:
            rec = readers.read_record(path, chans, per_sample_speed=True)
            n = rec.distance_m.size
            stationing[i] = ra.stationing_error(rec.distance_m, truth["true_distance_m"].values[i, :n])
        except Exception as exc:  # noqa: BLE001 -- a record the reader refuses has no stationing
            print(f"{path}: not stationed ({exc})", flush=True)
            stationing[i] = float("nan")
    rows = []
    for folder in inputs.routes:
        route = Path(folder).name
        status = pd.read_csv(Path(folder) / "drives.csv", keep_default_na=False)
        errors = dict(zip(status["drive"], status["error"]))
        for i in truth["drive"].values:
            name = f"drive_{i:03d}"
            rx = truth["road_x_m"].values[i]
            ok = np.isfinite(rx)
            m = ra.score_drive(ra.read_output(Path(folder) / name), rx[ok], truth["road_z_m"].values[i][ok],
                               dx, tuple(params.band_m), dict(params.assessment))
            rows.append({"route": route, "drive": name, "kind": str(truth["kind"].values[i]),
                         "iso_class": str(truth["iso_class"].values[i]),
                         "length_m": float(truth["length_m"].values[i]),
                         "logger_channels": str(truth["channels"].values[i]),
                         "has_gps": "gps" in str(truth["kind"].values[i]) or str(truth["kind"].values[i]) == "everything",
                         "stationing_error_pct": stationing[i], "error": errors.get(name, ""),
                         **{k: (json.dumps(v) if k == "segment_errors_pct" else v) for k, v in m.items()}})
            print(f"{route} {name}: {m['status']} R {m['r_band_reported']:.3f} / {m['r_band_registered']:.3f}, "
                  f"IRI {m['iri_error_pct']:+.1f} %", flush=True)
    with io.atomic_path(outputs[0]) as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False, float_format="%.6g")


run(main, globals())
