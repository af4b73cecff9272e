"""Speed of the default reconstructor over 10 km (issue 11 target: <= 2 s on one core).

Loads ``results/models/range_linear/ALL.npz`` when the workflow has made it (else fits one on
12 simulated drives, same config), synthesises a 10 km class C road driven at 30-70 km/h
(sinusoidal), and times ``RangeLinear.reconstruct`` (features, FIR) on one thread. Prints the
median of 7 runs and km/s.

    .venv/bin/python bench/bench_reconstruct_range.py [--models results/models]
"""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from roadpipe.reconstruction import reconstructors
from roadpipe.reconstruction import readers
from roadpipe.physics import road, vehicle


def _model(models: Path, cfg: dict):
    path = models / "range_linear" / "ALL.npz"
    if path.is_file():
        return reconstructors.load(path), str(path)
    spec = cfg["range_models"]["range_linear"]
    truck = vehicle.assemble_lpp()
    recs, targets = [], []
    for i, v in enumerate(np.random.default_rng(0).uniform(20, 80, 12)):
        x, z = road.synthesize_profile(512.0, 0.25, road.gd_n0("C"), 500 + i)
        sim = vehicle.simulate(x, z, v, truck)
        recs.append(readers.DriveRecord(x, {c: sim[c] for c in spec["channels"]}, v))
        targets.append(z)
    model, _ = reconstructors.RangeLinear.fit(recs, targets, **spec)
    return model, "fitted here on 12 drives"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default="results/models")
    args = ap.parse_args()
    cfg = yaml.safe_load(open(Path(__file__).resolve().parents[1] / "config" / "config.yaml"))
    model, source = _model(Path(args.models), cfg)
    length = 10_000.0
    x, z = road.synthesize_profile(length, model.dx_m, road.gd_n0("C"), 77)
    speed = 50.0 + 20.0 * np.sin(2 * np.pi * x / 700.0)
    rng = np.random.default_rng(1)
    rec = readers.DriveRecord(x, {c: rng.standard_normal(x.size) for c in model.channels}, speed)
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        out = model.reconstruct(rec)
        times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    print(f"model: {source}; {len(model.channels)} channels, {len(model.offsets)} taps, "
          f"speed degree {model.degree}")
    print(f"10 km ({x.size} samples): median {med * 1000:.1f} ms over 7 runs "
          f"(min {min(times) * 1000:.1f} ms), {length / 1000 / med:.0f} km/s on one thread; "
          f"target <= 2 s: {'met' if med <= 2.0 else 'NOT met'}; finite outputs {np.isfinite(out).mean():.3f}")


if __name__ == "__main__":
    main()
