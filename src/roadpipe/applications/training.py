"""Training the workflow's models: the class networks and linear inverses of the paper's
grid (:func:`train_network`) and the range reconstructors (:func:`train_range`)."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from roadpipe import io as _io
from roadpipe.applications import simulation
from roadpipe.applications.specs import (NETWORK_SPECS, LinearSpec, LookaheadSpec, NarxSpec, RangeLinearSpec,
                                         TrainingSpec, as_spec, network_spec, range_model_spec)
from roadpipe.estimators import narx
from roadpipe.io import annotate, parameters_of
from roadpipe.physics import assess
from roadpipe.reconstruction import pipeline, reconstructors


def network_from_config(family: str, network: NarxSpec | LookaheadSpec, dx_m: float,
                        metadata: dict | None = None):
    """An untrained network of ``family`` (``narx`` or ``lookahead``) from its spec
    (:class:`~roadpipe.applications.specs.NarxSpec`, :class:`~roadpipe.applications.specs.LookaheadSpec`)."""

    if family not in ("narx", "lookahead"):
        raise ValueError(f"unknown network family {family!r}: expected 'narx' or 'lookahead'")
    network = _network_spec(family, network)
    if family == "narx":
        return narx.narx_network(
            network.channels,
            input_delays=network.input_delays,
            feedback_delays=network.feedback_delays,
            n_hidden=network.hidden,
            dx_m=dx_m,
            metadata=metadata,
        )
    offsets = narx.lookahead_offsets(network.taps_m, dx_m)
    return narx.TappedDelayNetwork(
        "lookahead", tuple(network.channels), tuple(-k for k in offsets), (),
        n_hidden=network.hidden, dx_m=dx_m,
        metadata=dict(metadata or {}, taps_m=network.to_dict()["taps_m"]),
    )


def _network_spec(family: str, network):
    """``network`` as the spec of ``family``'s block; a config mapping (a caller not yet
    passing specs) is checked by its ``from_config``; a spec of another family is refused."""
    if family not in NETWORK_SPECS:
        raise ValueError(f"unknown network family {family!r}: expected one of {', '.join(NETWORK_SPECS)}")
    if not isinstance(network, NETWORK_SPECS[family]):
        if not isinstance(network, (NarxSpec, LookaheadSpec, LinearSpec)):
            return network_spec(family, network)
        raise ValueError(f"family {family!r} needs a {NETWORK_SPECS[family].__name__}, "
                         f"got a {type(network).__name__}")
    return network


def train_network(family: str, roads: xr.Dataset, responses: xr.Dataset,
                  network: NarxSpec | LookaheadSpec | LinearSpec, training: TrainingSpec,
                  speeds_kmh=None):
    """Train one class network on the class's drives (bounds x speeds).

    Each drive is one record (no delay line spans two drives); the target is the road under
    the front wheel at the logged samples. ``speeds_kmh`` restricts the drives to those
    speeds (the per-speed families); None uses every speed (the paper's NARX).
    ``network``: the family's spec (``networks.narx``, ``networks.lookahead``,
    ``baselines.linear``); ``training``: config ``training`` (config mappings are still
    accepted, checked by their ``from_config``).
    Returns ``(model, record)``: the trained :class:`roadpipe.estimators.narx.TappedDelayNetwork`
    (metadata: class, speeds, vehicle and training config) and the trainbr training record
    with Table 4's summary in its attributes.
    """

    network = _network_spec(family, network)
    training = as_spec(training, TrainingSpec)
    dx = _io.uniform_spacing(responses["distance_m"].values)
    speeds = responses["speed_kmh"].values
    records = [r for r in range(responses.sizes["record"])
               if speeds_kmh is None or any(abs(speeds[r] - s) < 1e-9 for s in speeds_kmh)]
    if not records:
        raise ValueError(f"no training drive at speed(s) {speeds_kmh} km/h")
    inputs = [simulation.response_channels(responses, network.channels, r) for r in records]
    targets = [responses["road_front_m"].isel(record=r).values for r in records]
    meta = {
        "family": family,
        "iso_class": roads.attrs.get("iso_class"),
        "speeds_kmh": sorted(set(float(speeds[r]) for r in records)),
        "bounds": [str(b) for b in roads["bound"].values],
        "network": network.to_dict(),
        "training": training.to_dict(),
        "responses_parameters": _io.parameters_of(responses),
        "roads_parameters": _io.parameters_of(roads),
    }
    if family == "linear":
        from roadpipe.estimators import linear

        offsets = narx.lookahead_offsets(network.taps_m, dx)
        model, rec = linear.fit_linear(list(network.channels), offsets, inputs, targets, dx,
                                       ridge=network.ridge, metadata=meta)
        rec.attrs.update(family=family, iso_class=str(meta["iso_class"]),
                         channels=json.dumps(list(network.channels)), kind="training_record")
        return model, rec
    model = network_from_config(family, network, dx, meta)
    epochs = training.epochs
    if isinstance(network, LookaheadSpec) and network.epochs is not None:
        epochs = network.epochs          # networks.lookahead.epochs overrides training.epochs
    model, result = narx.fit(model, inputs, targets, seed=training.seed, epochs=epochs, mu=training.mu,
                             mu_dec=training.mu_dec, mu_inc=training.mu_inc, mu_max=training.mu_max,
                             min_grad=training.min_grad)
    rec = result.record
    rec.attrs.update(
        family=family,
        iso_class=str(meta["iso_class"]),
        channels=json.dumps(list(network.channels)),
        delays=network.input_delays if isinstance(network, NarxSpec) else 0,
        gamma=float(rec.attrs["gamma_final"]),
        r_train=float(rec.attrs["pearson_r_train"]),
        ssw_percent=float(100.0 * rec.attrs["ssw"] / max(rec.attrs["ssw"] + rec.attrs["sse"], 1e-300)),
        epochs=int(rec.sizes["epoch"] - 1),
        kind="training_record",
        roadpipe_version=model.metadata.get("roadpipe_version", ""),
    )
    return model, rec


def train_range(kind: str, train: xr.Dataset, validation: xr.Dataset, spec: RangeLinearSpec,
                observable_band_m):
    """Fit one range reconstructor (:mod:`roadpipe.reconstruction.reconstructors`) on the training drives and
    score it on the validation drives (band R and |IRI error| per drive in the record).

    ``spec``: config ``range_models.<kind>`` (a config mapping is still accepted, checked by
    :func:`~roadpipe.applications.specs.range_model_spec`); ``observable_band_m``: config
    ``assessment.observable_band_m``, the wavelength band [m] of the validation R.

    Returns ``(model, record)``; the record's attributes hold the validation medians
    (``val_r_band_median``, ``val_r_band_p10``, ``val_iri_error_pct_median``,
    ``val_iri_error_pct_p90``), the numbers the design was tuned on.
    """

    if not isinstance(spec, RangeLinearSpec):
        spec = range_model_spec(kind, spec)
    spec_dict = spec.to_dict()
    recs = reconstructors.records_from_responses(train, with_payload=True)
    targets = [train["road_front_m"].values[r] for r in range(train.sizes["record"])]
    model, record = reconstructors.fit(kind, recs, targets, spec_dict)
    model.metadata.update(training_parameters=parameters_of(train), spec=spec_dict)
    band = tuple(float(b) for b in observable_band_m)
    rs, errs = [], []
    dx = model.dx_m
    for r, rec in enumerate(reconstructors.records_from_responses(validation)):
        est, true = _rec_and_truth(model.reconstruct(rec), validation["road_front_m"].values[r])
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
                        spec_json=json.dumps(spec_dict, sort_keys=True))
    return model, annotate(record)


def save_model(model, path) -> None:
    """Write a trained model (network or linear inverse) in its own loadable-without-code format."""
    if getattr(model, "kind", None) == "linear":
        from roadpipe.estimators import linear

        linear.save_linear(model, path)
    else:
        from roadpipe.estimators import narx

        narx.save_model(model, path)


def _rec_and_truth(est: np.ndarray, true: np.ndarray):
    """The finite span of an estimate and the same span of the truth."""
    span = pipeline.finite_span(est)
    return est[span], true[span]
