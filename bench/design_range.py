"""Design study for reconstruction over the whole operating range (issue 11).

Simulates a training set and a VALIDATION set of range drives (speeds 15-85 km/h incl.
varying speed, payload 0-0.5 GVW, noise, random-amplitude roads inside classes A-F; seeds
disjoint from the generalisation test set) with the generalisation machinery, fits candidate
linear inverses, and prints median band R / |IRI error| on the validation drives. Numbers
quoted in config/README.md come from this script:

    .venv/bin/python bench/design_range.py [--train 100] [--val 24]

(The 40-drive rows of config/README.md's table: ``--train 40``.)
"""
import argparse
import time

import numpy as np
import yaml

from roadpipe.physics import assess, vehicle
from roadpipe.applications import generalisation, specs
from roadpipe.estimators import narx
from roadpipe.estimators import linear


def drives(cfg, n, seed, speed_range=(15.0, 85.0)):
    spec = specs.GeneralisationSpec.from_config(cfg["scenarios"]["generalisation"]).replace(
        drives=n, seed=seed, speed_range_kmh=tuple(float(v) for v in speed_range))
    roads = generalisation.roads(spec, specs.RoadSpec.from_config(cfg["road"]))
    resp = generalisation.drives(roads, spec, vehicle.load_parameters(cfg["vehicle"]),
                                 specs.SimulationSpec.from_config(cfg["simulation"]))
    return roads, resp


def channels(resp, r, basis, names=("accel_sprung_mps2",)):
    """Channels u_c s^j (j < basis) of drive r: the features of a speed-varying FIR."""
    s = (resp["speed_at_distance_kmh"].values[r] - 50.0) / 30.0
    return np.column_stack([resp[n].values[r] * s**j for n in names for j in range(basis)])


def evaluate(est, resp, dx, band=(1.0, 50.0)):
    rs, iri = [], []
    for r in range(resp.sizes["record"]):
        e, t = est[r], resp["road_front_m"].values[r]
        ok = np.isfinite(e)
        e, t = e[ok], t[ok]
        rs.append(assess.pearson_r(assess.bandpass(e, dx, band), assess.bandpass(t, dx, band)))
        ti = assess.iri(t, dx)
        iri.append(100 * abs(assess.iri(e, dx) - ti) / ti)
    rs, iri = np.array(rs), np.array(iri)
    return np.median(rs), np.percentile(rs, 10), np.median(iri), np.percentile(iri, 90)


#: (channels, terms of the speed polynomial, taps) of every design tried.
SPRUNG = ("accel_sprung_mps2",)
BOTH = ("accel_sprung_mps2", "accel_front_axle_mps2")
TAPS = {"-15..30 m": [[-15.0, -5.0, 1.0], [-5.0, 15.0, 0.25], [15.0, 30.0, 1.0]],
        "-20..40 m": [[-20.0, -5.0, 1.0], [-5.0, 20.0, 0.25], [20.0, 40.0, 1.0]]}
DESIGNS = [(SPRUNG, 1, "-15..30 m"), (SPRUNG, 2, "-15..30 m"), (SPRUNG, 3, "-15..30 m"),
           (SPRUNG, 3, "-20..40 m"), (SPRUNG, 4, "-15..30 m"), (BOTH, 3, "-15..30 m"),
           (BOTH, 4, "-15..30 m")]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--train", type=int, default=100)
    ap.add_argument("--val", type=int, default=24)
    args = ap.parse_args()
    cfg = yaml.safe_load(open("config/config.yaml"))
    dx = cfg["road"]["dx_m"]
    t0 = time.time()
    _, tr = drives(cfg, args.train, 9101)
    _, va = drives(cfg, args.val, 9202)
    print(f"simulated {args.train} + {args.val} drives in {time.time() - t0:.1f} s")
    varying = va["varying_speed"].values.astype(bool)
    for names, basis, tname in DESIGNS:
        offs = narx.lookahead_offsets(TAPS[tname], dx)
        t1 = time.time()
        ins = [channels(tr, r, basis, names) for r in range(tr.sizes["record"])]
        tg = [tr["road_front_m"].values[r] for r in range(tr.sizes["record"])]
        model, rec = linear.fit_linear([f"c{j}" for j in range(len(ins[0][0]))], offs, ins, tg, dx)
        est = np.array([model.predict(channels(va, r, basis, names)) for r in range(va.sizes["record"])])
        all_ = evaluate(est, va, dx)
        con = evaluate(est[~varying], va.isel(record=np.flatnonzero(~varying)), dx)
        var = evaluate(est[varying], va.isel(record=np.flatnonzero(varying)), dx)
        print(f"{'+'.join(n.split('_')[1] for n in names):18s} degree {basis - 1} taps {tname}: "
              f"band R median {all_[0]:.3f} p10 {all_[1]:.3f} |IRI err| median {all_[2]:.1f} % "
              f"p90 {all_[3]:.1f} % | constant R {con[0]:.3f} varying R {var[0]:.3f} | "
              f"ridge {rec.attrs['ridge_rel']:.1e} fit {time.time() - t1:.1f} s", flush=True)


if __name__ == "__main__":
    main()
