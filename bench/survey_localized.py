"""Localized roughness of the example survey against its simulated truth: the numbers behind
config/survey.yaml's ``localized`` defaults (threshold 10 m/km, merge gap 7.62 m).

Plain script, after the example survey has run::

    python bench/survey_localized.py [results/survey] [config/survey.yaml] [thresholds] [gaps]

Per ISO class, the 7.62 m continuous IRI (:func:`roadpipe.physics.indices.continuous_iri`) of the
reconstructed profiles and of the truth on the same stations, away from the drawn defects
(10 m either side); per drive over a pothole or patch (:func:`roadpipe.applications.generalisation.draw_drives`,
the example's draws) the peak there; and for each threshold and merge gap the exceedances, how
many of them lie off a defect per class, and how many defects an exceedance overlaps (within 4 m).
"""
import json
import sys
from pathlib import Path

import numpy as np
import yaml

from roadpipe.applications import generalisation, survey
from roadpipe.physics import indices
from roadpipe import io

res = Path(sys.argv[1] if len(sys.argv) > 1 else "results/survey")
cfg = yaml.safe_load(Path(sys.argv[2] if len(sys.argv) > 2 else "config/survey.yaml").read_text())
thresholds = [float(t) for t in (sys.argv[3] if len(sys.argv) > 3 else "8,10,12,15").split(",")]
gaps = [float(g) for g in (sys.argv[4] if len(sys.argv) > 4 else "0,7.62").split(",")]
base = float(survey.localized_config(cfg)["base_m"])

files = survey.example_files(cfg)
spec = survey.drive_spec(cfg, "example")
spec["drives"] = len(files)
draws = generalisation.draw_drives(spec, float(cfg["example"]["length_m"]))
drives = []
for f in files:
    d = res / "drives" / f["name"]
    if json.loads((d / "status.json").read_text())["status"] != "ok":
        continue
    p = io.read_csv_columns(d / "profile.csv", ["distance_m", "elevation_m"])
    t = io.read_csv_columns(res / "example" / "truth" / f"{f['name']}.csv",
                            ["distance_m", "elevation_m"])
    x, z = p["distance_m"], p["elevation_m"]
    dx = io.uniform_spacing(x)
    s, v = indices.continuous_iri(z, dx, base, start_m=x[0])
    _, vt = indices.continuous_iri(np.interp(x, t["distance_m"], t["elevation_m"]), dx, base,
                                   start_m=x[0])
    draw = draws[f["road"]]
    de = draw["defect"]
    span = None if de["kind"] == "none" else (
        de["start_m"], de["start_m"] + (de["width_m"] if de["kind"] == "pothole" else de["length_m"]))
    near = np.zeros(s.size, bool) if span is None else (s > span[0] - 10) & (s < span[1] + 10)
    drives.append({"name": f["name"], "cls": draw["iso_class"], "kind": de["kind"], "span": span,
                   "s": s, "v": v, "vt": vt, "near": near, "dx": dx, "km": (x[-1] - x[0]) / 1e3})

print(f"{len(drives)} drives, {sum(d['km'] for d in drives):.2f} km; continuous IRI over "
      f"{base:g} m away from defects, percentiles 50/90/99/max [m/km]:")
for c in sorted({d["cls"] for d in drives}):
    e = np.concatenate([d["v"][~d["near"]] for d in drives if d["cls"] == c])
    tr = np.concatenate([d["vt"][~d["near"]] for d in drives if d["cls"] == c])
    print(f"  class {c}: reconstruction {np.round(np.percentile(e, [50, 90, 99, 100]), 2)}, "
          f"truth {np.round(np.percentile(tr, [50, 90, 99, 100]), 2)}")
print("drives over a defect: drive class kind start_m peak_reconstruction peak_truth")
for d in drives:
    if d["span"]:
        print(f"  {d['name']} {d['cls']} {d['kind']} {d['span'][0]:.1f} "
              f"{d['v'][d['near']].max():.2f} {d['vt'][d['near']].max():.2f}")
for g in gaps:
    for th in thresholds:
        off = {}
        found = {"pothole": [0, 0], "patch": [0, 0]}
        total, length = 0, 0.0
        for d in drives:
            ex = indices.exceedances(d["s"], d["v"], th, d["dx"], g)
            total += len(ex)
            length += sum(e["length_m"] for e in ex)
            on = [e for e in ex if d["span"] and e["start_m"] < d["span"][1] + 4
                  and e["end_m"] > d["span"][0] - 4]
            off[d["cls"]] = off.get(d["cls"], 0) + len(ex) - len(on)
            if d["span"]:
                found[d["kind"]][1] += 1
                found[d["kind"]][0] += bool(on)
        print(f"threshold {th:g} m/km, merge gap {g:g} m: {total} exceedances ({length:.0f} m), "
              f"off a defect per class {dict(sorted(off.items()))}; potholes found "
              f"{found['pothole'][0]}/{found['pothole'][1]}, patches {found['patch'][0]}/{found['patch'][1]}")
