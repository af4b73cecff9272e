"""Design study of the look-ahead NETWORK over the whole operating range (issue 11).

The counterpart of bench/design_range.py for :class:`roadpipe.reconstruction.reconstructors.RangeNetwork`:
the same training (seed 9101) and validation (seed 9202) range drives, the same metrics
(``design_range.evaluate``: median / p10 band R 1-50 m, median / p90 |IRI error| on the
validation drives), and the linear default (``RangeLinear``, both channels, cubic in speed)
refitted on the SAME training drives as the reference row.

Each network design is trained ONCE per initialisation seed up to the largest epoch count;
the weights after every epoch count asked for are taken from trainbr's state during that run
(trainbr is deterministic, so the weights after 20 epochs of a 100-epoch run are those of a
20-epoch run) and evaluated on the validation drives.

    .venv/bin/python bench/design_range_network.py [--train 30] [--val 24]
        [--designs channel:4:default basis:4:short ...] [--epochs 20 50 100] [--seeds 1 2]

A design is ``speed_input:hidden:taps`` (taps: ``default`` = -15..+30 m as the config,
``short`` = -10..+20 m, 0.5 m near the axles). Simulated drives are cached in ``--cache``
(netCDF) so several invocations share them. Prints one line per (design, seed, epochs) and
a summary per (design, epochs) over the seeds.
"""
import argparse
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
import design_range  # noqa: E402  (same drives and metrics)
import range_network  # noqa: E402  (the network studied)

from roadpipe.estimators import narx
from roadpipe.reconstruction import reconstructors

BOTH = ("accel_sprung_mps2", "accel_front_axle_mps2")
TAPS = {"default": [[-15.0, -5.0, 1.0], [-5.0, 15.0, 0.25], [15.0, 30.0, 1.0]],
        "short": [[-10.0, -4.0, 1.0], [-4.0, 12.0, 0.5], [12.0, 20.0, 1.0]],
        "sparse": [[-15.0, -5.0, 1.5], [-5.0, 15.0, 0.5], [15.0, 30.0, 1.5]]}
BASIS = {"centre_kmh": 50.0, "scale_kmh": 30.0, "degree": 3}


def cached_drives(cfg, n, seed, cache):
    path = Path(cache) / f"drives_{seed}_{n}.nc"
    if path.exists():
        return xr.load_dataset(path)
    _, resp = design_range.drives(cfg, n, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    resp.to_netcdf(path)
    return resp


class _Snapshots:
    """Wraps narx's MLPProblem so trainbr's callback can read the weights of every epoch
    (the problem caches the weights of its last forward pass: at callback(k) those after k
    accepted epochs)."""

    def __init__(self, epochs):
        self.epochs, self.weights, self.problem = set(epochs), {}, None
        self.original = narx.MLPProblem
        snap = self

        class Problem(self.original):
            def __init__(self, *a, **kw):
                super().__init__(*a, **kw)
                snap.problem = self

        self.cls = Problem

    def __enter__(self):
        narx.MLPProblem = self.cls
        return self

    def __exit__(self, *exc):
        narx.MLPProblem = self.original

    def callback(self, epoch, row):
        if epoch in self.epochs:
            self.weights[epoch] = self.problem._last[0].numpy().copy()


def line(name, m, extra=""):
    return (f"{name:34s} band R median {m[0]:.3f} p10 {m[1]:.3f} |IRI err| median {m[2]:5.1f} % "
            f"p90 {m[3]:5.1f} %{extra}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--train", type=int, default=30)
    ap.add_argument("--val", type=int, default=24)
    ap.add_argument("--designs", nargs="+", default=["channel:4:default"])
    ap.add_argument("--epochs", type=int, nargs="+", default=[20, 50, 100])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-linear", action="store_true")
    ap.add_argument("--linear-taps", nargs="+", default=["default"], help="taps of the linear reference rows")
    ap.add_argument("--cache", default="/tmp/roadpipe_design_range_network")
    args = ap.parse_args()
    cfg = yaml.safe_load(open("config/config.yaml"))
    dx = cfg["road"]["dx_m"]
    t0 = time.time()
    tr = cached_drives(cfg, args.train, 9101, args.cache)
    va = cached_drives(cfg, args.val, 9202, args.cache)
    print(f"{args.train} training + {args.val} validation drives ready in {time.time() - t0:.1f} s", flush=True)
    recs = reconstructors.records_from_responses(tr)
    targets = [tr["road_front_m"].values[r] for r in range(tr.sizes["record"])]
    vrecs = reconstructors.records_from_responses(va)

    def score(model):
        est = np.array([model.reconstruct(r) for r in vrecs])
        return design_range.evaluate(est, va, dx)

    for taps in [] if args.no_linear else args.linear_taps:
        t1 = time.time()
        lin, _ = reconstructors.RangeLinear.fit(recs, targets, channels=list(BOTH), taps_m=TAPS[taps],
                                                speed_basis=BASIS)
        print(line(f"linear both cubic {taps}", score(lin), f" | fit {time.time() - t1:.1f} s"), flush=True)
    summary = []
    for design in args.designs:
        speed_input, hidden, taps = design.split(":")
        per_epoch = {e: [] for e in args.epochs}
        for seed in args.seeds:
            with _Snapshots(args.epochs) as snap:
                t1 = time.time()
                model, rec = range_network.RangeNetwork.fit(
                    recs, targets, channels=list(BOTH), taps_m=TAPS[taps], speed_input=speed_input,
                    hidden=int(hidden), epochs=max(args.epochs), seed=seed, speed_basis=BASIS,
                    training={"threads": args.threads, "callback": snap.callback})
                fit_s = time.time() - t1
            t_epoch = rec["time_s"].values
            stop = rec.attrs["stop_reason"]
            for e in args.epochs:
                k = min(e, rec.sizes["epoch"] - 1)
                w = model.net.weights if k == rec.sizes["epoch"] - 1 else snap.weights[e]
                if k in snap.weights and k == rec.sizes["epoch"] - 1:
                    assert np.array_equal(snap.weights[k], model.net.weights)  # snapshots are exact
                net = model.net
                saved = net.weights
                net.weights = w
                m = score(model)
                net.weights = saved
                per_epoch[e].append(m)
                print(line(f"{speed_input} H{hidden} {taps} seed {seed} ep {e}", m,
                           f" | {t_epoch[k]:.0f} s to epoch {k}, gamma {rec['gamma'].values[k]:.0f}/"
                           f"{rec.attrs['n_weights']}, E_D {rec['E_D'].values[k]:.3g}"), flush=True)
            print(f"  {design} seed {seed}: {rec.attrs['n_weights']} weights, {rec.attrs['n_samples']} rows, "
                  f"stop {stop}, fit {fit_s:.0f} s", flush=True)
        for e in args.epochs:
            ms = np.array(per_epoch[e])
            summary.append(line(f"{design} ep {e} mean of {len(ms)} seeds", ms.mean(axis=0),
                                f" | band R median per seed {', '.join(f'{v:.3f}' for v in ms[:, 0])}"))
    print("summary", *summary, sep="\n")


if __name__ == "__main__":
    main()
