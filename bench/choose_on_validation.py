"""Three settings re-chosen on VALIDATION data only: drives simulated on seeds no test set uses.

    .venv/bin/python bench/choose_on_validation.py [--quick] [--only calibration|localized|payload]

About 4-6 minutes on 2 idle cores (235 s with 3 cars and 40 localized drives; the shipped
sizes ran 956 s beside a workflow test at load average 6-9).

Prints, per choice, a table candidate -> validation score and the value the rule picks. The
rules are fixed here before the numbers are seen; none of the drives below is a test drive
(the survey example's files, seed 9300, its true car, seed 9400, and its known stretch, seed
9500, are the survey's test; config/config.yaml's scenarios are the main workflow's).

Validation seeds (:data:`SEEDS`):

- true cars ``nominal_parameters(passenger_car, 0.10, seed)`` for seeds 9601-9605
  (the survey's example car is 9400);
- their known calibration stretches: config/survey.yaml's ``calibration`` block (2 km, class B,
  60 km/h, empty, 2 % noise) on seeds 9611-9615 (the example's is 9500);
- survey-like drives of each true car for the IRI check of the calibration: the example's
  simulator (:func:`roadpipe.applications.survey_example.example_logger_file`) with
  ``example.seed`` 9641 (the example's is 9300);
- drives with planted localized defects for the threshold and merge gap: the example's
  simulator with ``example.seed`` 9651, more of them over a defect (pothole 0.4, patch 0.2 of
  the drives instead of 0.2 / 0.1, so that 80 drives hold about 48 defects; the rest is the
  example's draw: classes A-D, speed profiles, payload, noise);
- the range model's training drives (config/config.yaml ``range_models.train``, seed 8100) and
  validation drives (``range_models.validation``, seed 8200, "for tuning; never a test set").

Training drives of the survey's range model are the survey's own training seed (9100; training,
not test), fewer and shorter than the survey's 100 x 500 m to keep the run short (:data:`SIZES`).

1. Localized roughness (config/survey.yaml ``localized``): on the drives of car 9601, its range
   model trained as the survey's (100 x 500 m training drives + the calibration drive) on the
   car calibrated with the factor set chosen in 2. A planted defect is
   FOUND when an exceedance no longer than :data:`LOCALIZED_MAX_LENGTH_M` overlaps it within
   4 m (a flag that locates it; a whole rough road above the threshold does not). FALSE ALARMS
   are exceedances overlapping no defect, per km, on the class A and B roads (on C and D the
   road's own roughness exceeds any threshold worth having, as config/survey.yaml says).
   Rule, over the grid of thresholds x merge gaps: among the pairs with at most
   :data:`FALSE_ALARMS_PER_KM` false alarms per km and every found defect ONE exceedance (a
   defect in pieces is listed twice), the most defects found; ties go to fewer false alarms,
   then to the smaller gap (a larger gap only joins distinct spots and blurs where they are).
   (A first run with 40 drives chose the threshold at the old gap and then the gap; the
   grid and the 80 drives replace it.)
2. Held parameters of the known-road calibration (config/survey.yaml ``calibration.factors``):
   each candidate factor set calibrates the data sheet on each car's stretch
   (:func:`roadpipe.applications.survey_model.calibrate`, ``allow_bounds`` on so a factor on its
   bound still gives numbers; such runs are counted as refused, which is what the survey does
   with them). Parameter error: every mass, inertia, stiffness and damping of body and axles
   (tyre damping, ~0, left out), calibrated / true, over the median of those ratios (the mass
   scale no accelerometer sees) -- rms and max of that deviation [%]. IRI error (car 9601
   only, for time): a range model trained on each calibrated car (simulated training drives +
   the calibration drive, as rule survey_model does, fewer of them) and one trained alike on
   the TRUE car reconstruct the true car's validation drives; per 100 m segment, |IRI of the
   calibrated car's model / IRI of the true car's model - 1| (what the calibration costs; the
   small training set's own error cancels) and, for information, the error against the truth.
   Rule: no refused run, then the lowest p90 of that calibration IRI error; within 0.5
   percentage points, the lower rms parameter error.
3. ``range_models.range_linear.payload_basis`` (config/config.yaml): the range model fitted
   with and without it on the range training drives (the first :data:`SIZES` ``range_train``
   of seed 8100, 512 m as config.yaml's road) and scored on the 30 validation drives (seed 8200)
   by :func:`roadpipe.applications.training.train_range`. Rule: the lower p90 |IRI error| unless
   the median band R falls by more than 0.005. Reported only (workflow/ and reconstructors.py
   are edited elsewhere).
"""
from __future__ import annotations

import argparse
import copy
import math
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from roadpipe.applications import generalisation, specs, survey, survey_example, survey_model, training
from roadpipe.physics import indices, vehicle

ROOT = Path(__file__).resolve().parents[1]

SEEDS = {"true_cars": (9601, 9602, 9603, 9604, 9605),
         "calibration_stretches": (9611, 9612, 9613, 9614, 9615),
         "iri_drives": 9641, "localized_drives": 9651, "range_train": 8100, "range_validation": 8200}
#: Sizes of the runs (``--quick`` divides the drive counts).
SIZES = {"survey_train_drives": 24, "survey_train_length_m": 500.0, "iri_files": 8,
         "localized_files": 80, "localized_train_drives": 100, "range_train": 50, "range_validation": 30}

BODY_HELD = ["pitch_inertia", "front_suspension_stiffness", "rear_suspension_stiffness",
             "front_suspension_damping", "rear_suspension_damping", "front_tyre_stiffness",
             "rear_tyre_stiffness"]
#: Candidate factor sets: name -> (what is held, factors fitted).
FACTOR_SETS = {
    "body held, both unsprung masses fitted": BODY_HELD + ["front_unsprung_mass", "rear_unsprung_mass"],
    "front unsprung held, payload fitted (selfcal default)": ["payload_fraction"] + BODY_HELD
    + ["rear_unsprung_mass"],
    "rear unsprung held, payload fitted": ["payload_fraction"] + BODY_HELD + ["front_unsprung_mass"],
    "body and both unsprung masses held": list(BODY_HELD),
}
THRESHOLDS = (6.0, 8.0, 10.0, 12.0, 14.0, 16.0)
MERGE_GAPS = (0.0, 3.81, 7.62, 15.24, 30.48)
LOCALIZED_MAX_LENGTH_M = 50.0
FALSE_ALARMS_PER_KM = 0.1
NEAR_M = 4.0


def load(name):
    return yaml.safe_load((ROOT / "config" / name).read_text())


def table(header, rows):
    w = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(header)]
    print("  " + " | ".join(str(h).ljust(w[i]) for i, h in enumerate(header)))
    print("  " + "-+-".join("-" * x for x in w))
    for r in rows:
        print("  " + " | ".join(str(c).ljust(w[i]) for i, c in enumerate(r)))


# ----------------------------------------------------------------------------- survey pieces
def true_car(cfg, seed):
    return vehicle.nominal_parameters(vehicle.load_parameters(cfg["vehicle"]),
                                      uncertainty=float(cfg["example"]["true_vehicle"]["uncertainty"]),
                                      seed=int(seed))


def example_cfg(cfg, seed, files, defects=None):
    v = copy.deepcopy(cfg)
    v["example"].update(seed=int(seed), files=int(files), repeats=0, malformed_files=0)
    if defects is not None:
        v["drive_conditions"]["defects"] = dict(defects)
    return v


def write_drives(vcfg, car, folder):
    """The example simulator's logger files (and truths) of ``vcfg`` driven by ``car``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i, f in enumerate(survey.example_files(vcfg)):
        lp, tp = folder / f"{f['name']}.csv", folder / f"{f['name']}_truth.csv"
        survey_example.example_logger_file(vcfg, car, i, lp, tp)
        out.append((f, lp, tp))
    return out


def calibrate(cfg, car, stretch_seed, factors, folder):
    """One known-road calibration of the data sheet -> (summary, calibrated params, on bound)."""
    c = copy.deepcopy(cfg)
    c["calibration"].update(seed=int(stretch_seed), factors=list(factors), allow_bounds=True)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lp, pp = folder / "logger.csv", folder / "profile.csv"
    if not lp.exists():
        survey_example.calibration_files(c, car, lp, pp)
    summary = survey_model.calibrate(c, vehicle.load_parameters(cfg["vehicle"]), lp, pp,
                                     folder / f"calibrated_{abs(hash(tuple(factors)))}.yaml")
    on_bound = any("sits on its bound" in w for w in summary["warnings"])
    return summary, vehicle.load_parameters(summary["vehicle_file"]), on_bound, (lp, pp)


QUANTITIES = [("body", "sprung_mass_kg"), ("body", "pitch_inertia_kgm2")] + [
    (a, k) for a in ("front_axle", "rear_axle")
    for k in ("unsprung_mass_kg", "suspension_stiffness_npm", "suspension_damping_nspm",
              "tyre_stiffness_npm")]


def parameter_error(calibrated, true):
    """rms and max |calibrated/true over the median ratio - 1| [%] over :data:`QUANTITIES`."""
    r = np.array([float(calibrated[b][k]) / float(true[b][k]) for b, k in QUANTITIES])
    dev = 100.0 * (r / np.median(r) - 1.0)
    return float(np.sqrt(np.mean(dev**2))), float(np.max(np.abs(dev)))


def train_model(cfg, calibrated, cal_files, offset_m, models_dir, n_drives, length_m):
    """The survey's range model for ``calibrated`` (rule survey_model's path, fewer drives)."""
    t = copy.deepcopy(cfg)
    t["training"].update(drives=int(n_drives), length_m=float(length_m))
    responses = survey.training_responses(t, calibrated)
    drive = survey_model.calibration_training_drive(t, cal_files[0], cal_files[1], offset_m,
                                                    Path(models_dir) / "cal_normalised.csv")
    survey_model.fit_range_model(responses, t, models_dir, calibration_drives=[drive])


def reconstruct(cfg, drives, models_dir, out_root):
    """Each logger file through the survey's own drive step; ``[(file, out_dir)]``."""
    out = []
    for f, lp, tp in drives:
        d = Path(out_root) / f["name"]
        survey.process_drive(lp, d, models_dir, cfg)
        out.append((f, d, tp))
    return out


# ----------------------------------------------------------------------------- 2. held parameters
def choose_factors(cfg, tmp, sizes):
    print("\n== 2. Known-road calibration: which factors are fitted (the rest held at the data sheet)")
    print(f"   validation cars {SEEDS['true_cars']}, stretches {SEEDS['calibration_stretches']}; "
          f"IRI check on car {SEEDS['true_cars'][0]}: {sizes['iri_files']} x 1 km drives (seed "
          f"{SEEDS['iri_drives']}), range models on {sizes['survey_train_drives']} x "
          f"{sizes['survey_train_length_m']:.0f} m training drives + the calibration drive")
    vcfg = example_cfg(cfg, SEEDS["iri_drives"], sizes["iri_files"])
    results = {name: {"refused": 0, "rms": [], "max": []} for name in FACTOR_SETS}
    cal_of = {}
    for car_seed, stretch_seed in zip(SEEDS["true_cars"], SEEDS["calibration_stretches"]):
        car = true_car(cfg, car_seed)
        for name, factors in FACTOR_SETS.items():
            t0 = time.time()
            summary, cal, on_bound, files = calibrate(cfg, car, stretch_seed, factors,
                                                      tmp / f"cal_{car_seed}")
            rms, mx = parameter_error(cal, car)
            res = results[name]
            res["refused"] += on_bound
            res["rms"].append(rms)
            res["max"].append(mx)
            cal_of[(car_seed, name)] = (cal, files, summary["offset_m"])
            print(f"   car {car_seed} | {name}: on bound {on_bound}, parameter error rms "
                  f"{rms:.2f} % max {mx:.2f} % ({time.time() - t0:.0f} s)", flush=True)
    # IRI: each calibrated car's range model against the TRUE car's (same training roads, same
    # drive count, the true car's calibration drive aligned by the first set's offset), on the
    # true car's drives: what the calibration costs the IRI, beside the error against the truth.
    car_seed = SEEDS["true_cars"][0]
    car = true_car(cfg, car_seed)
    drives = write_drives(vcfg, car, tmp / f"iri_{car_seed}")
    first = next(iter(FACTOR_SETS))
    _c, files, off = cal_of[(car_seed, first)]

    def model_iri(params, offset, tag):
        mdir = tmp / f"models_{car_seed}_{tag}"
        train_model(cfg, params, files, offset, mdir, sizes["survey_train_drives"],
                    sizes["survey_train_length_m"])
        done = reconstruct(cfg, drives, mdir, mdir / "drives")
        est, tru = [], []
        for _f, d, tp in done:
            _row, segs = survey_example.drive_accuracy(d / "profile.csv", d / "summary.json", tp, cfg)
            est += [s["iri_est_m_per_km"] for s in segs]
            tru += [s["iri_true_m_per_km"] for s in segs]
        return np.array(est), np.array(tru), mdir

    ref, truth, _ = model_iri(car, off, "true")
    models = {}
    for k, name in enumerate(FACTOR_SETS):
        t0 = time.time()
        cal, _files, offset = cal_of[(car_seed, name)]
        est, _t, mdir = model_iri(cal, offset, k)
        models[name] = mdir
        r = results[name]
        rel = 100.0 * np.abs(est / ref - 1.0)
        tru = 100.0 * np.abs(est / truth - 1.0)
        r.update(cal_median=float(np.median(rel)), cal_p90=float(np.percentile(rel, 90)),
                 truth_median=float(np.median(tru)), truth_p90=float(np.percentile(tru, 90)))
        print(f"   IRI, car {car_seed} | {name}: {time.time() - t0:.0f} s", flush=True)
    e_ref = 100.0 * np.abs(ref / truth - 1.0)
    rows = []
    for name, r in results.items():
        r["rms_mean"] = float(np.mean(r["rms"]))
        rows.append([name, f"{r['refused']}/{len(SEEDS['true_cars'])}", f"{r['rms_mean']:.2f}",
                     f"{max(r['max']):.2f}", f"{r['cal_median']:.2f}", f"{r['cal_p90']:.2f}",
                     f"{r['truth_median']:.1f} / {r['truth_p90']:.1f}"])
    rows.append(["(the true car itself: a bound)", "", "", "", "0", "0",
                 f"{np.median(e_ref):.1f} / {np.percentile(e_ref, 90):.1f}"])
    table(["factor set", "refused (on bound)", "param err rms %", "param err max %",
           "IRI vs true car's model: median %", "p90 %", "|IRI err| vs truth median / p90 %"], rows)
    ok = [n for n, r in results.items() if r["refused"] == 0] or list(results)
    best = min(results[n]["cal_p90"] for n in ok)
    near = [n for n in ok if results[n]["cal_p90"] <= best + 0.5]
    chosen = min(near, key=lambda n: results[n]["rms_mean"])
    print(f"   chosen: {chosen}")
    return chosen, results, cal_of


# ----------------------------------------------------------------------------- 1. localized
def choose_localized(cfg, tmp, sizes, models_dir, car):
    print("\n== 1. Localized roughness: threshold and merge gap")
    defects = {"pothole": 0.4, "patch": 0.2}
    vcfg = example_cfg(cfg, SEEDS["localized_drives"], sizes["localized_files"], defects)
    print(f"   {sizes['localized_files']} x 1 km drives, seed {SEEDS['localized_drives']}, car "
          f"{SEEDS['true_cars'][0]}, defects {defects}")
    base = float(survey.localized_config(cfg)["base_m"])
    drives = write_drives(vcfg, car, tmp / "localized")
    done = reconstruct(cfg, drives, models_dir, tmp / "localized_out")
    spec = survey.drive_spec(vcfg, "example")
    draws = generalisation.draw_drives(spec, float(vcfg["example"]["length_m"]))
    prof = []
    from roadpipe import io
    for f, d, _tp in done:
        p = io.read_csv_columns(d / "profile.csv", ["distance_m", "elevation_m"])
        x, z = np.asarray(p["distance_m"]), np.asarray(p["elevation_m"])
        ok = np.isfinite(z)
        x, z = x[ok], z[ok]
        dx = io.uniform_spacing(x)
        s, v = indices.continuous_iri(z, dx, base, start_m=float(x[0]))
        de = draws[f["road"]]["defect"]
        span = None if de["kind"] == "none" else (
            de["start_m"], de["start_m"] + (de["width_m"] if de["kind"] == "pothole" else de["length_m"]))
        prof.append({"cls": draws[f["road"]]["iso_class"], "kind": de["kind"], "span": span,
                     "s": s, "v": v, "dx": dx, "km": (x[-1] - x[0]) / 1e3})
    n_def = sum(p["span"] is not None for p in prof)
    n_pot = sum(p["kind"] == "pothole" for p in prof)
    km_ab = sum(p["km"] for p in prof if p["cls"] in ("A", "B"))
    print(f"   {n_def} planted defects ({sum(p['kind'] == 'pothole' for p in prof)} potholes), "
          f"{km_ab:.1f} km of class A/B road, {sum(p['km'] for p in prof):.1f} km in all")

    def score(th, gap):
        found = {"A/B": 0, "C/D": 0}
        pot, fa, frag, total, km = 0, 0, [], 0, sum(p["km"] for p in prof)
        for p in prof:
            ex = indices.exceedances(p["s"], p["v"], th, p["dx"], gap)
            total += len(ex)
            on = [e for e in ex if p["span"] and e["start_m"] < p["span"][1] + NEAR_M
                  and e["end_m"] > p["span"][0] - NEAR_M]
            ab = p["cls"] in ("A", "B")
            if ab:
                fa += len(ex) - len(on)
            if p["span"] and any(e["length_m"] <= LOCALIZED_MAX_LENGTH_M for e in on):
                found["A/B" if ab else "C/D"] += 1
                pot += p["kind"] == "pothole"
                frag.append(len(on))
        return {"found": sum(found.values()), "by_class": found, "pot": pot, "fa_km": fa / km_ab,
                "frag": frag, "one_piece": bool(frag) and all(x == 1 for x in frag),
                "per_km": total / km}

    n_ab = sum(p["span"] is not None and p["cls"] in ("A", "B") for p in prof)
    grid = {(th, g): score(th, g) for th in THRESHOLDS for g in MERGE_GAPS}
    for g in MERGE_GAPS:
        print(f"   merge gap {g:g} m:")
        rows = []
        for th in THRESHOLDS:
            r = grid[(th, g)]
            rows.append([f"{th:g}", f"{r['found']}/{n_def}",
                         f"{r['by_class']['A/B']}/{n_ab}, {r['by_class']['C/D']}/{n_def - n_ab}",
                         f"{r['pot']}/{n_pot}, {r['found'] - r['pot']}/{n_def - n_pot}",
                         f"{sum(x == 1 for x in r['frag'])}/{len(r['frag'])}",
                         f"{r['fa_km']:.3f}", f"{r['per_km']:.1f}"])
        table(["threshold m/km", "defects found", "on A/B, C/D roads", "potholes, patches",
               "found as one exceedance", "false alarms /km (A, B)", "exceedances /km"], rows)
    ok = [k for k, r in grid.items() if r["fa_km"] <= FALSE_ALARMS_PER_KM and r["one_piece"]]
    if not ok:
        ok = list(grid)
    th_c, g_c = min(ok, key=lambda k: (-grid[k]["found"], grid[k]["fa_km"], k[1]))
    r = grid[(th_c, g_c)]
    print(f"   chosen: threshold {th_c:g} m/km, merge gap {g_c:g} m ({r['found']}/{n_def} defects "
          f"found, {r['fa_km']:.3f} false alarms per km of class A/B road)")
    sc, gs = grid, None
    return th_c, g_c, sc, gs


# ----------------------------------------------------------------------------- 3. payload basis
def choose_payload_basis(sizes):
    print("\n== 3. range_models.range_linear.payload_basis (config/config.yaml)")
    cfg = load("config.yaml")
    rm = cfg["range_models"]

    def responses(n, seed):
        spec = specs.GeneralisationSpec.from_config(
            {**cfg["scenarios"]["generalisation"], "drives": int(n), "seed": int(seed),
             "speed_range_kmh": rm["speed_range_kmh"]})
        roads = generalisation.roads(spec, specs.RoadSpec.from_config(cfg["road"]))
        return generalisation.drives(roads, spec, vehicle.load_parameters(cfg["vehicle"]),
                                     specs.SimulationSpec.from_config(cfg["simulation"]))

    t0 = time.time()
    tr = responses(sizes["range_train"], SEEDS["range_train"])
    va = responses(sizes["range_validation"], SEEDS["range_validation"])
    print(f"   {sizes['range_train']} training drives (seed {SEEDS['range_train']}), "
          f"{sizes['range_validation']} validation drives (seed {SEEDS['range_validation']}), "
          f"{cfg['road']['length_m']:g} m, simulated in {time.time() - t0:.0f} s")
    band = tuple(cfg["assessment"]["observable_band_m"])
    rows, res = [], {}
    for flag in (False, True):
        t0 = time.time()
        spec = {**rm["range_linear"], "payload_basis": flag}
        _model, rec = training.train_range("range_linear", tr, va, spec, band)
        a = rec.attrs
        res[flag] = a
        rows.append([str(flag).lower(), f"{a['val_r_band_median']:.4f}", f"{a['val_r_band_p10']:.4f}",
                     f"{a['val_iri_error_pct_median']:.2f}", f"{a['val_iri_error_pct_p90']:.2f}",
                     f"{time.time() - t0:.0f}"])
    table(["payload_basis", "band R median", "band R p10", "|IRI err| median %",
           "|IRI err| p90 %", "fit+score s"], rows)
    # the lower p90 |IRI error|, unless it loses more than 0.005 of median band R to the other
    a, b = sorted((True, False), key=lambda f: res[f]["val_iri_error_pct_p90"])
    keep = a if res[a]["val_r_band_median"] >= res[b]["val_r_band_median"] - 0.005 else b
    print(f"   chosen: payload_basis: {str(keep).lower()}")
    return keep, res


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer drives (a smoke run)")
    ap.add_argument("--only", choices=("calibration", "localized", "payload"), action="append")
    args = ap.parse_args()
    sizes = dict(SIZES)
    if args.quick:
        sizes.update(survey_train_drives=8, iri_files=3, localized_files=8,
                     localized_train_drives=12, range_train=12,
                     range_validation=9)
    parts = set(args.only or ("calibration", "localized", "payload"))
    cfg = load("survey.yaml")
    t_all = time.time()
    with tempfile.TemporaryDirectory(prefix="choose_val_") as tmp:
        tmp = Path(tmp)
        if parts & {"calibration", "localized"}:
            t0 = time.time()
            chosen, _res, cal_of = choose_factors(
                cfg, tmp, sizes if "calibration" in parts else {**sizes, "iri_files": 1})
            print(f"   ({time.time() - t0:.0f} s)")
        if "localized" in parts:
            t0 = time.time()
            car = true_car(cfg, SEEDS["true_cars"][0])
            cal, files, offset = cal_of[(SEEDS["true_cars"][0], chosen)]
            mdir = tmp / "models_localized"
            train_model(cfg, cal, files, offset, mdir, sizes["localized_train_drives"],
                        float(cfg["training"]["length_m"]))
            print(f"   (range model: {sizes['localized_train_drives']} training drives, "
                  f"{time.time() - t0:.0f} s)")
            choose_localized(cfg, tmp, sizes, mdir, car)
            print(f"   ({time.time() - t0:.0f} s)")
    if "payload" in parts:
        t0 = time.time()
        choose_payload_basis(sizes)
        print(f"   ({time.time() - t0:.0f} s)")
    print(f"\nall in {time.time() - t_all:.0f} s")


if __name__ == "__main__":
    main()
