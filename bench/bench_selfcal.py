"""Self-calibration on drives like the generalisation set (issue 12): time on one core,
likelihood evaluations, payload error, and what the calibrated model buys the smoother.

Seed 9505 (disjoint from every workflow set); 512 m drives, half at constant speed and half
at varying speed (sinusoid, ramps, stop-and-go). For each drive, from the NOMINAL truck
(config baselines.kalman.nominal: ±10 % on every parameter, seed 11) on the two default
channels: `roadpipe.reconstruction.methods.KalmanRoute` (kalman_selfcal: self-calibration, smoother, 100 posterior
draws — what `kalman_selfcal` and `roadpipe reconstruct --method kalman` run), timed as a
whole and by part; the payload error (estimated minus true, unladen-GVW fractions) and the
sprung-mass error (nominal body + estimated payload against the true body + payload: what the
accelerations can tell, since a nominal body-mass error and a payload are the same thing to
them); band R (1-50 m) of the smoother with the nominal, the calibrated and the exact truck.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_selfcal.py [--drives 12]
"""
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")        # one core, as the target is stated

import argparse
import time
from types import SimpleNamespace
from pathlib import Path

import numpy as np
import yaml

from roadpipe.physics import assess, vehicle
from roadpipe.applications import generalisation, specs
from roadpipe.reconstruction import methods
from roadpipe.reconstruction.readers import DriveRecord
from roadpipe.estimators.kalman import KalmanSmoother


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drives", type=int, default=12, help="drives (half constant, half varying speed)")
    args = ap.parse_args()
    root = Path(__file__).resolve().parents[1]
    cfg = yaml.safe_load(open(root / "config" / "config.yaml"))
    exact = vehicle.load_parameters(cfg["vehicle"])
    nom_cfg = cfg["baselines"]["kalman"]["nominal"]
    nominal = vehicle.nominal_parameters(exact, nom_cfg["uncertainty"], nom_cfg["seed"])
    spec = specs.GeneralisationSpec.from_config(cfg["scenarios"]["generalisation"]).replace(
        drives=max(36, 3 * args.drives), seed=9505)
    roads = generalisation.roads(spec, specs.RoadSpec.from_config(cfg["road"]))
    resp = generalisation.drives(roads, spec, exact, specs.SimulationSpec.from_config(cfg["simulation"]))
    kinds = resp["speed_profile"].values.astype(str)
    const = [r for r in range(len(kinds)) if kinds[r] == "constant"][: args.drives // 2]
    vary = [r for r in range(len(kinds)) if kinds[r] != "constant"][: args.drives - len(const)]
    channels = ("accel_sprung_mps2", "accel_front_axle_mps2")
    gvw = vehicle.gross_vehicle_mass(exact)
    selfcal_method = methods.KalmanRoute("kalman_selfcal", nominal, 0.0, methods.KalmanSettings(),
                                         None, {}, channels)
    rows = []
    for r in const + vary:
        u = np.column_stack([resp[c].values[r] for c in channels])
        v = resp["speed_at_distance_kmh"].values[r]
        t0 = time.perf_counter()
        x = resp["distance_m"].values
        rc = selfcal_method.with_seed(r).reconstruct(
            DriveRecord(x, {c: resp[c].values[r] for c in channels}, v))
        total = time.perf_counter() - t0
        cal = SimpleNamespace(payload_fraction=rc.payload_fraction, **rc.calibration)
        out = {"mean": rc.elevation_m}
        pay = float(resp["payload_fraction"].values[r])
        ms_est = nominal["body"]["sprung_mass_kg"] + cal.payload_fraction * vehicle.gross_vehicle_mass(nominal)
        ms_true = exact["body"]["sprung_mass_kg"] + pay * gvw
        true = resp["road_front_m"].values[r]
        band = {}
        for name, params, p in (("nominal", nominal, 0.0), ("exact", exact, pay)):
            est = KalmanSmoother(params, payload_fraction=p, channels=channels).predict(u, v, 0.25)
            band[name] = assess.pearson_r(assess.bandpass(est, 0.25), assess.bandpass(true, 0.25))
        band["calibrated"] = assess.pearson_r(assess.bandpass(out["mean"], 0.25), assess.bandpass(true, 0.25))
        row = {"kind": kinds[r], "total": total, "selfcal": cal.seconds, "evals": cal.evaluations,
               "per_eval_ms": 1000 * cal.seconds_per_evaluation, "payload_err": cal.payload_fraction - pay,
               "mass_err": (ms_est - ms_true) / gvw, **band}
        rows.append(row)
        print(f"drive {r:2d} {kinds[r]:11s} payload {pay:.2f} est {cal.payload_fraction:.2f} "
              f"(sprung mass {row['mass_err']:+.3f} GVW) | band R nominal {band['nominal']:.3f} "
              f"calibrated {band['calibrated']:.3f} exact {band['exact']:.3f} | total {total:.2f} s: "
              f"self-calibration {cal.seconds:.2f} s = {cal.evaluations} evaluations x "
              f"{row['per_eval_ms']:.2f} ms{' | ' + cal.warnings[0] if cal.warnings else ''}", flush=True)
    for name, sel in (("constant speed", [x for x in rows if x["kind"] == "constant"]),
                      ("varying speed", [x for x in rows if x["kind"] != "constant"]), ("all", rows)):
        if not sel:
            continue
        med = {k: float(np.median([x[k] for x in sel])) for k in ("total", "selfcal", "evals", "per_eval_ms",
                                                                   "nominal", "calibrated", "exact")}
        pe = np.abs([x["payload_err"] for x in sel])
        me = np.abs([x["mass_err"] for x in sel])
        print(f"{name} ({len(sel)} drives of 512 m, one core): median total {med['total']:.2f} s "
              f"(max {max(x['total'] for x in sel):.2f} s; target <= 2 s), self-calibration {med['selfcal']:.2f} s, "
              f"{med['evals']:.0f} likelihood evaluations x {med['per_eval_ms']:.2f} ms | |payload error| median "
              f"{np.median(pe):.3f} GVW, within 0.05 on {100 * np.mean(pe <= 0.05):.0f} %; |sprung-mass error| "
              f"median {np.median(me):.3f}, within 0.05 on {100 * np.mean(me <= 0.05):.0f} % | band R nominal "
              f"{med['nominal']:.3f}, calibrated {med['calibrated']:.3f}, exact {med['exact']:.3f}")


if __name__ == "__main__":
    main()
