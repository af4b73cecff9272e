"""Accuracy of `roadpipe reconstruct` on roads the models never saw (issue 5).

For classes A-F at 20/50/80 km/h on fresh seeds: simulate the truck, write the accelerations
as a user's CSV (no true-road columns), run the command's library entry point
(`roadpipe.applications.reconstruct.run`) with each protocol, and compare with the true road: R in the
observable band (1-50 m), |IRI error|, ISO class hit. Needs the workflow's models
(`make all` → results/models).

    .venv/bin/python bench/reconstruct_accuracy.py [--models results/models] [--seeds 2]
"""
import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from roadpipe.physics import assess, road, vehicle
from roadpipe import io
from roadpipe.physics import formats
from roadpipe.applications import reconstruct

ROUTES = [("network", "lookahead"), ("network", "closed_loop"), ("linear", "linear")]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default="results/models")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--classes", default="ABCDEF")
    parser.add_argument("--speeds", default="20,50,80")
    args = parser.parse_args()
    truck = vehicle.assemble_lpp(vehicle.load_parameters())
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for cls in args.classes:
            for seed in range(args.seeds):
                x, z = road.synthesize_profile(512, 0.25, road.gd_n0(cls), 900_000 + 97 * seed + ord(cls))
                for speed in map(float, args.speeds.split(",")):
                    sim = vehicle.simulate(x, z, speed, truck)
                    csv = tmp / "accel.csv"
                    io.write_csv_columns(csv, {"distance_m": x, "accel_sprung_mps2": sim["accel_sprung_mps2"]})
                    for method, protocol in ROUTES:
                        out = tmp / f"out_{method}_{protocol}"
                        summary = reconstruct.run(csv, out, speed_kmh=speed, models_dir=args.models,
                                                  method=method, protocol=protocol)
                        prof = formats.read_profile(out / "profile.csv")
                        xs = prof["distance_m"].values
                        est = prof["elevation_m"].values
                        true = np.interp(xs, x, z)
                        r_band = assess.pearson_r(assess.bandpass(est, 0.25), assess.bandpass(true, 0.25))
                        rows.append({
                            "class": cls, "seed": seed, "speed_kmh": speed, "protocol": protocol,
                            "r_band": r_band,
                            "iri_true": assess.iri(true, 0.25), "iri_est": summary["iri_m_per_km"],
                            "class_est": summary["iso_class"],
                        })
    print(f"{'protocol':12s} {'km/h':>5s} {'R band':>7s} {'|IRI err|':>10s} {'IRI err %':>9s} {'class hit':>9s}  (classes {args.classes}, {args.seeds} seeds each)")
    for _, protocol in ROUTES:
        for speed in map(float, args.speeds.split(",")):
            sel = [r for r in rows if r["protocol"] == protocol and r["speed_kmh"] == speed]
            err = np.array([abs(r["iri_est"] - r["iri_true"]) for r in sel])
            rel = np.array([abs(r["iri_est"] - r["iri_true"]) / r["iri_true"] for r in sel])
            hit = np.mean([r["class_est"] == r["class"] for r in sel])
            print(f"{protocol:12s} {speed:5.0f} {np.mean([r['r_band'] for r in sel]):7.3f} {err.mean():10.2f} "
                  f"{100 * rel.mean():9.0f} {100 * hit:8.0f}%")
    print(json.dumps({"n_records": len(rows)}))


if __name__ == "__main__":
    main()
