"""Honest first numbers (issue 3): class C networks, fresh class C test road, 20/50/80 km/h.

Trains the paper's NARX (all speeds) and the per-speed look-ahead networks on class C's
lower/upper-bound training roads with the settings of config/config.yaml, then reconstructs
a fresh class C road (seed never used in training) under each protocol and prints R and
error on the raw and on the band-passed (observable waveband) profile, and the IRI of the
reconstructed vs the true profile. `open_loop` feeds the TRUE profile back (paper's protocol).

    .venv/bin/python bench/honest_first_numbers.py [--epochs N]
"""
import argparse
import time
from pathlib import Path

import torch
import yaml

from roadpipe.physics import assess, vehicle
from roadpipe.applications import experiment
from roadpipe.reconstruction import methods, store
from roadpipe.applications import simulation, specs, training

ROOT = Path(__file__).resolve().parents[1]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, help="override training.epochs")
    parser.add_argument("--test-seed", type=int, default=987654)
    parser.add_argument("--models", help="use the workflow's trained class C models from this "
                        "directory (e.g. results/models) instead of training them here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = yaml.safe_load((ROOT / "config/config.yaml").read_text())
    truck = vehicle.load_parameters(cfg["vehicle"])
    train_spec = specs.TrainingSpec.from_config(cfg["training"])
    if args.epochs:
        train_spec = train_spec.replace(epochs=args.epochs)
    road = specs.RoadSpec.from_config(cfg["road"])
    sim = specs.SimulationSpec.from_config(cfg["simulation"])
    roads = simulation.training_roads("C", cfg["train_bounds"], cfg["classes"]["C"]["train_seed"], road)
    drives = simulation.drive(roads, "bound", cfg["speeds_kmh"], truck, sim)
    spec = specs.ScenarioSpec.from_config({"iso_classes": ["C"], "bound": "mean", "speeds_kmh": [20, 50, 80],
                                           "repetitions": 1, "seed": args.test_seed})
    test_roads = simulation.scenario_roads("classes", spec, road)
    test = simulation.drive(test_roads, "road_case", spec.speeds_kmh, truck, sim)

    models = {}
    if args.models:
        folder = Path(args.models)
        models["narx"] = store.model_set_from_files("narx", [folder / "narx" / "C.npz"]).models["C"]
        models["lookahead"] = store.model_set_from_files(
            "lookahead", sorted((folder / "lookahead").glob("C_*kmh.npz"))).models["C"]
        print(f"models from {folder}")
    else:
        train_here(models, roads, drives, cfg, train_spec)
    report(models, test, cfg)


def train_here(models, roads, drives, cfg, train_spec):
    t0 = time.perf_counter()
    narx_spec = specs.network_spec("narx", cfg["networks"]["narx"])
    lookahead_spec = specs.network_spec("lookahead", cfg["networks"]["lookahead"])
    models["narx"], rec = training.train_network("narx", roads, drives, narx_spec, train_spec)
    print(f"narx: {rec.attrs['n_weights']} weights, {rec.attrs['epochs']} epochs ({rec.attrs['stop_reason']}), "
          f"gamma {rec.attrs['gamma']:.0f}, {time.perf_counter() - t0:.0f} s")
    per_speed = {}
    t0 = time.perf_counter()
    for speed in cfg["speeds_kmh"]:
        per_speed[float(speed)], rec = training.train_network(
            "lookahead", roads, drives, lookahead_spec, train_spec, [float(speed)])
    print(f"lookahead: {len(per_speed)} networks of {rec.attrs['n_weights']} weights, {time.perf_counter() - t0:.0f} s")
    models["lookahead"] = per_speed


def report(models, test, cfg):
    dx = cfg["road"]["dx_m"]
    band = tuple(cfg["assessment"]["observable_band_m"])
    print(f"\n{'protocol':12s} {'km/h':>5s} {'R raw':>6s} {'err raw%':>9s} {'R band':>7s} {'err band%':>10s} {'IRI true':>9s} {'IRI est':>8s}")
    for family, protocols in methods.FAMILY_PROTOCOLS.items():
        if family not in models:
            continue
        for protocol in protocols:
            for r in range(test.sizes["record"]):
                def inputs_of(model, r=r):
                    return simulation.response_channels(test, model.channels, r)

                truth = test["road_front_m"].values[r] if protocol == "open_loop" else None
                est = methods.predict_record(models[family], inputs_of, float(test["speed_kmh"].values[r]),
                                             protocol, truth, extrapolate=True)
                m = experiment.profile_metrics(est, test["road_front_m"].values[r], dx, cfg["assessment"])
                true_iri = assess.iri(test["road_front_m"].values[r], dx)
                print(f"{protocol:12s} {test['speed_kmh'].values[r]:5.0f} {m['r_raw']:6.3f} {m['error_raw_pct']:9.1f} "
                      f"{m['r_band']:7.3f} {m['error_band_pct']:10.1f} {true_iri:9.2f} {m['iri_est_m_per_km']:8.2f}")
    print(f"\nband = wavelengths {band[0]:g}-{band[1]:g} m; error % = 100 mse / mean(true^2); "
          "open_loop = TRUE profile in the feedback taps (paper's protocol)")


if __name__ == "__main__":
    main()
