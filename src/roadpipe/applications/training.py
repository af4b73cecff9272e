"""Training the workflow's models: the class networks and linear inverses of the paper's
grid (:func:`train_network`) and the range reconstructors (:func:`train_range`)."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from roadpipe import io as _io
from roadpipe.applications import experiment, simulation
from roadpipe.estimators import narx
from roadpipe.io import annotate, parameters_of
from roadpipe.physics import assess
from roadpipe.reconstruction import reconstructors


def network_from_config(family: str, network_cfg: dict, dx_m: float, metadata: dict | None = None):
    """An untrained network of ``family`` (``narx`` or ``lookahead``) from its config block."""

    if family == "narx":
        return narx.narx_network(
            network_cfg["channels"],
            input_delays=int(network_cfg["input_delays"]),
            feedback_delays=int(network_cfg["feedback_delays"]),
            n_hidden=int(network_cfg["hidden"]),
            dx_m=dx_m,
            metadata=metadata,
        )
    if family == "lookahead":
        offsets = narx.lookahead_offsets(network_cfg["taps_m"], dx_m)
        return narx.TappedDelayNetwork(
            "lookahead", tuple(network_cfg["channels"]), tuple(-k for k in offsets), (),
            n_hidden=int(network_cfg["hidden"]), dx_m=dx_m,
            metadata=dict(metadata or {}, taps_m=network_cfg["taps_m"]),
        )
    raise ValueError(f"unknown network family {family!r}: expected 'narx' or 'lookahead'")


def train_network(family: str, roads: xr.Dataset, responses: xr.Dataset, network_cfg: dict,
                  training_cfg: dict, speeds_kmh=None):
    """Train one class network on the class's drives (bounds x speeds).

    Each drive is one record (no delay line spans two drives); the target is the road under
    the front wheel at the logged samples. ``speeds_kmh`` restricts the drives to those
    speeds (the per-speed families); None uses every speed (the paper's NARX).
    Returns ``(model, record)``: the trained :class:`roadpipe.estimators.narx.TappedDelayNetwork`
    (metadata: class, speeds, vehicle and training config) and the trainbr training record
    with Table 4's summary in its attributes.
    """

    dx = _io.uniform_spacing(responses["distance_m"].values)
    speeds = responses["speed_kmh"].values
    records = [r for r in range(responses.sizes["record"])
               if speeds_kmh is None or any(abs(speeds[r] - s) < 1e-9 for s in speeds_kmh)]
    if not records:
        raise ValueError(f"no training drive at speed(s) {speeds_kmh} km/h")
    inputs = [simulation.response_channels(responses, network_cfg["channels"], r) for r in records]
    targets = [responses["road_front_m"].isel(record=r).values for r in records]
    meta = {
        "family": family,
        "iso_class": roads.attrs.get("iso_class"),
        "speeds_kmh": sorted(set(float(speeds[r]) for r in records)),
        "bounds": [str(b) for b in roads["bound"].values],
        "network": network_cfg,
        "training": training_cfg,
        "responses_parameters": _io.parameters_of(responses),
        "roads_parameters": _io.parameters_of(roads),
    }
    if family == "linear":
        from roadpipe.estimators import linear

        offsets = narx.lookahead_offsets(network_cfg["taps_m"], dx)
        model, rec = linear.fit_linear(network_cfg["channels"], offsets, inputs, targets, dx,
                                       ridge=network_cfg["ridge"], metadata=meta)
        rec.attrs.update(family=family, iso_class=str(meta["iso_class"]),
                         channels=json.dumps(list(network_cfg["channels"])), kind="training_record")
        return model, rec
    model = network_from_config(family, network_cfg, dx, meta)
    options = {k: training_cfg[k] for k in ("epochs", "mu", "mu_dec", "mu_inc", "mu_max", "min_grad")}
    options["epochs"] = int(network_cfg.get("epochs", options["epochs"]))
    model, result = narx.fit(model, inputs, targets, seed=int(training_cfg["seed"]), **options)
    rec = result.record
    rec.attrs.update(
        family=family,
        iso_class=str(meta["iso_class"]),
        channels=json.dumps(list(network_cfg["channels"])),
        delays=int(network_cfg.get("input_delays", 0)),
        gamma=float(rec.attrs["gamma_final"]),
        r_train=float(rec.attrs["pearson_r_train"]),
        ssw_percent=float(100.0 * rec.attrs["ssw"] / max(rec.attrs["ssw"] + rec.attrs["sse"], 1e-300)),
        epochs=int(rec.sizes["epoch"] - 1),
        kind="training_record",
        roadpipe_version=model.metadata.get("roadpipe_version", ""),
    )
    return model, rec


def train_range(kind: str, train: xr.Dataset, validation: xr.Dataset, spec: dict,
                assessment_cfg: dict):
    """Fit one range reconstructor (:mod:`roadpipe.reconstruction.reconstructors`) on the training drives and
    score it on the validation drives (band R and |IRI error| per drive in the record).

    Returns ``(model, record)``; the record's attributes hold the validation medians
    (``val_r_band_median``, ``val_r_band_p10``, ``val_iri_error_pct_median``,
    ``val_iri_error_pct_p90``), the numbers the design was tuned on.
    """

    recs = reconstructors.records_from_responses(train, with_payload=True)
    targets = [train["road_front_m"].values[r] for r in range(train.sizes["record"])]
    model, record = reconstructors.fit(kind, recs, targets, spec)
    model.metadata.update(training_parameters=parameters_of(train), spec=spec)
    band = tuple(assessment_cfg["observable_band_m"])
    rs, errs = [], []
    dx = model.dx_m
    for r, rec in enumerate(reconstructors.records_from_responses(validation)):
        est, true = experiment.rec_and_truth(model.reconstruct(rec), validation["road_front_m"].values[r])
        rs.append(assess.pearson_r(assess.bandpass(est, dx, band), assess.bandpass(true, dx, band)))
        t_iri = assess.iri(true, dx)
        errs.append(100.0 * abs(assess.iri(est, dx) - t_iri) / t_iri)
    rs, errs = np.array(rs), np.array(errs)
    record = record.assign(
        val_r_band=("val_record", rs, {"units": "1", "long_name": "validation drive: R, observable band"}),
        val_iri_error_pct=("val_record", errs, {"units": "%", "long_name": "validation drive: |IRI error|"}),
    )
    record = record.assign_coords(val_record=("val_record", np.arange(rs.size),
                                              {"units": "1", "long_name": "validation drive index"}))
    record.attrs.update(val_r_band_median=float(np.median(rs)), val_r_band_p10=float(np.percentile(rs, 10)),
                        val_iri_error_pct_median=float(np.median(errs)),
                        val_iri_error_pct_p90=float(np.percentile(errs, 90)),
                        spec_json=json.dumps(spec, sort_keys=True))
    return model, annotate(record)


def save_model(model, path) -> None:
    """Write a trained model (network or linear inverse) in its own loadable-without-code format."""
    if getattr(model, "kind", None) == "linear":
        from roadpipe.estimators import linear

        linear.save_linear(model, path)
    else:
        from roadpipe.estimators import narx

        narx.save_model(model, path)
