"""`roadpipe reconstruct` on logger files it never saw: drives logged IN TIME (issue 11).

Draws drives like the generalisation set (seed 9404: disjoint from training, validation and
the workflow's test sets), simulates each in time with `vehicle.simulate_drive`, and writes what
a GPS + IMU logger gives: ``time_s`` at 200 Hz, the accelerations, and ``speed_kmh`` only every
40th row (a 5 Hz GPS; the other cells empty). Then runs the command's entry point
(`roadpipe.applications.reconstruct.run`) on each file with every route and compares with the true road over
the reconstructed span: band R (1-50 m), |IRI error| %, ISO class hit. Needs the workflow's
models (`make all` -> results/models).

    .venv/bin/python bench/reconstruct_logger_accuracy.py [--models results/models] [--drives 24]
"""
import argparse
import copy
import tempfile
from pathlib import Path

import numpy as np
import yaml

from roadpipe.physics import assess, vehicle
from roadpipe.applications import generalisation
from roadpipe import io
from roadpipe.physics import formats
from roadpipe.applications import reconstruct

ROUTES = [("range", "range_linear"), ("network", "lookahead"), ("linear", "linear")]


def _write_log(path, sim, channels, gps_every=40):
    speed = np.full(sim["time_s"].size, np.nan)
    speed[::gps_every] = sim["speed_kmh"][::gps_every]
    speed[-1] = sim["speed_kmh"][-1]
    cols = {"time_s": sim["time_s"], "speed_kmh": speed, **{c: sim[c] for c in channels}}
    names = list(cols)
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for i in range(sim["time_s"].size):
            f.write(",".join("" if not np.isfinite(cols[k][i]) else f"{cols[k][i]:.9g}" for k in names) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="results/models")
    ap.add_argument("--drives", type=int, default=24)
    args = ap.parse_args()
    root = Path(__file__).resolve().parents[1]
    cfg = yaml.safe_load(open(root / "config" / "config.yaml"))
    params = vehicle.load_parameters(cfg["vehicle"])
    spec = copy.deepcopy(cfg["scenarios"]["generalisation"])
    spec.update(drives=args.drives, seed=9404)
    roads = generalisation.roads(spec, cfg["road"])
    drawn = generalisation.draw_drives(spec, cfg["road"]["length_m"])
    x_full = roads["distance_runout_m"].values
    channels = ["accel_sprung_mps2", "accel_front_axle_mps2"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for i, d in enumerate(drawn):
            z_full = roads["elevation_runout_m"].values[i]
            truck = vehicle.assemble_lpp(params, payload_fraction=d["payload_fraction"])
            v = generalisation.speed_profile(x_full, d["speed"], d["speed_profile"])
            sim = vehicle.simulate_drive(x_full, z_full, truck, v, log_rate_hz=200.0)
            rng = np.random.default_rng(i)
            for c in channels:
                sim[c] = sim[c] + rng.standard_normal(sim[c].size) * np.std(sim[c]) * d["noise_to_signal"]
            log = tmp / f"drive{i:03d}.csv"
            _write_log(log, sim, channels)
            for method, protocol in ROUTES:
                out = tmp / f"out{i}_{method}"
                try:
                    summary = reconstruct.run(log, out, models_dir=args.models, method=method,
                                              protocol=protocol, allow_extrapolation=True)
                except io.InputError as exc:
                    print(f"drive {i} {method}: refused: {exc}")
                    continue
                prof = formats.read_profile(out / "profile.csv")
                xs, est = prof["distance_m"].values, prof["elevation_m"].values
                true = np.interp(xs, x_full, z_full)
                r = assess.pearson_r(assess.bandpass(est, 0.25), assess.bandpass(true, 0.25))
                t_iri = assess.iri(true, 0.25)
                cls_true = assess.classify_profile(true, 0.25)["iso_class"]
                rows.append({"route": method, "varying": d["speed_profile"] != "constant", "r_band": r,
                             "iri_err_pct": 100 * abs(summary["iri_m_per_km"] - t_iri) / t_iri,
                             "class_hit": summary["iso_class"] == cls_true})
    print(f"{len(drawn)} drives logged in time (200 Hz IMU, 5 Hz GPS speed), seed 9404; models {args.models}")
    print(f"{'route':8s} {'speed':9s} {'n':>3s} {'R band med':>10s} {'R band p10':>10s} {'IRI err med':>11s} "
          f"{'IRI err p90':>11s} {'class hit':>9s}")
    for method, _ in ROUTES:
        for label, sel in (("all", None), ("constant", False), ("varying", True)):
            rs = [r for r in rows if r["route"] == method and (sel is None or r["varying"] == sel)]
            if not rs:
                continue
            rb = np.array([r["r_band"] for r in rs])
            ie = np.array([r["iri_err_pct"] for r in rs])
            hit = 100 * np.mean([r["class_hit"] for r in rs])
            print(f"{method:8s} {label:9s} {len(rs):3d} {np.median(rb):10.3f} {np.percentile(rb, 10):10.3f} "
                  f"{np.median(ie):10.1f}% {np.percentile(ie, 90):10.1f}% {hit:8.0f}%")


if __name__ == "__main__":
    main()
