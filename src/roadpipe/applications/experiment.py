"""The paper's experiment as functions on datasets: the layer the workflow scripts call.

Each function takes plain config dictionaries (the subtrees a rule passes as ``params``) and
returns an :class:`xarray.Dataset` ready for :func:`roadpipe.io.write_netcdf`.

Dimensions used throughout:

``bound``       training roads of one class at its lower/upper PSD bound
``road_case``   one test road of a scenario (class, repetition, defect)
``record``      one drive: a road at a speed (and payload, noise level)
``distance_m``  position along the road [m]; every record is sampled at the road's spacing
"""

from __future__ import annotations

import json
import time

import numpy as np
import xarray as xr

from roadpipe.applications import simulation
from roadpipe.reconstruction import methods
from roadpipe.io import annotate, provenance_attrs


# ----------------------------------------------------------------------------- driving


# ----------------------------------------------------------------------------- networks
#: The protocols each network family is run under (``open_loop`` is the paper's: it feeds
#: the TRUE profile back and is for reproducing the paper only).
FAMILY_PROTOCOLS = {
    "persistence": ("persistence",),
    "narx": ("open_loop", "closed_loop"),
    "lookahead": ("lookahead",),
    "linear": ("linear",),
    "kalman": ("kalman", "kalman_true_vehicle", "kalman_selfcal"),
    "range_linear": ("range_linear",),
}


def reconstruct(family: str, responses: xr.Dataset, models: dict) -> xr.Dataset:
    """Every class network of ``family`` applied to every drive of a scenario.

    ``models`` maps class -> model (NARX) or class -> {grid speed: model}; per-speed families
    blend the two grid speeds bracketing a drive's (mean) speed and use the nearest grid speed
    outside the grid. ``open_loop``
    (narx family) is given the TRUE profile in its feedback taps: the paper's protocol, for
    reproducing the paper only; ``closed_loop`` and ``lookahead`` see the accelerations alone.

    Returns
    -------
    xarray.Dataset
        ``elevation_est_m(protocol, network, record, distance_m)``; the record coordinates
        of ``responses``; NaN where a network's window is incomplete.
    """
    protocols = FAMILY_PROTOCOLS[family]
    classes = sorted(models)
    truth = responses["road_front_m"].values
    speeds = responses["speed_kmh"].values
    n_rec = responses.sizes["record"]
    est = np.full((len(protocols), len(classes), n_rec, responses.sizes["distance_m"]), np.nan)
    seconds = np.zeros(len(protocols))
    for j, cls in enumerate(classes):
        for r in range(n_rec):
            def inputs_of(model, r=r):
                return simulation.response_channels(responses, model.channels, r)

            for i, protocol in enumerate(protocols):
                true = truth[r] if protocol == "open_loop" else None
                t0 = time.perf_counter()
                est[i, j, r] = methods.predict_record(models[cls], inputs_of, speeds[r], protocol, true,
                                              extrapolate=True)
                seconds[i] += time.perf_counter() - t0
    metadata = {}
    for cls in classes:
        entry = models[cls]
        metadata[cls] = ({f"{g:g}": m.metadata for g, m in entry.items()} if isinstance(entry, dict)
                         else entry.metadata)
    coords = {k: v for k, v in responses.coords.items() if "record" in v.dims or k == "distance_m"}
    ds = xr.Dataset(
        {"elevation_est_m": (("protocol", "network", "record", "distance_m"), est,
                             {"units": "m", "long_name": "reconstructed road profile"})},
        coords={**coords, "protocol": list(protocols), "network": classes},
        attrs=provenance_attrs(
            "reconstructions",
            {"models": metadata},
            seconds_per_record=json.dumps(dict(zip(protocols, (seconds / max(n_rec, 1)).tolist()))),
            family=family,
            open_loop_note="open_loop used the true profile in the feedback taps (paper's protocol)",
        ),
    )
    ds["protocol"].attrs.update(units="1", long_name="reconstruction protocol")
    ds["network"].attrs.update(units="1", long_name="ISO class the network was trained on")
    return annotate(ds)


def rec_and_truth(est: np.ndarray, true: np.ndarray):
    """The finite span of an estimate and the same span of the truth."""
    span = _finite_span(est)
    return est[span], true[span]


def reconstruct_range(family: str, responses: xr.Dataset, model) -> xr.Dataset:
    """A range reconstructor on every drive, with the speed at every sample
    (``speed_at_distance_kmh`` where the drive varies its speed). Same layout as
    :func:`reconstruct`, one ``network`` entry ``"ALL"``."""
    from roadpipe.reconstruction import reconstructors

    protocols = FAMILY_PROTOCOLS[family]
    est = np.full((1, 1) + (responses.sizes["record"], responses.sizes["distance_m"]), np.nan)
    payload_est = np.full((1, responses.sizes["record"]), np.nan)
    proxy = getattr(model, "payload", None)
    t0 = time.perf_counter()
    for r, rec in enumerate(reconstructors.records_from_responses(responses)):
        est[0, 0, r] = model.reconstruct(rec)
        if proxy is not None:
            payload_est[0, r] = proxy.estimate(rec)
    seconds = (time.perf_counter() - t0) / max(responses.sizes["record"], 1)
    coords = {k: v for k, v in responses.coords.items() if "record" in v.dims or k == "distance_m"}
    ds = xr.Dataset(
        {"elevation_est_m": (("protocol", "network", "record", "distance_m"), est,
                             {"units": "m", "long_name": "reconstructed road profile"}),
         "payload_est": (("protocol", "record"), payload_est,
                         {"units": "1", "long_name": "payload / unladen GVW read from the record "
                                                     "(reconstructors.PayloadProxy; NaN: none)"})},
        coords={**coords, "protocol": list(protocols), "network": ["ALL"]},
        attrs=provenance_attrs("reconstructions", {"model": model.info()}, family=family,
                               seconds_per_record=json.dumps({protocols[0]: seconds})),
    )
    ds["protocol"].attrs.update(units="1", long_name="reconstruction protocol")
    ds["network"].attrs.update(units="1", long_name="model used (one for every class and speed)")
    return annotate(ds)


def reconstruct_persistence(responses: xr.Dataset) -> xr.Dataset:
    """The trap's baseline: ``z_hat(x_k) = z(x_{k-1})``, the TRUE profile one sample late.

    It sees no acceleration at all. The paper's series-parallel NARX (``open_loop``) is fed
    the same true past profile and scores like this one (DESIGN: the trap); beside it in
    every table, it shows what such a correlation is worth. Same layout as
    :func:`reconstruct`, with one ``network`` entry ``"true_profile"``.
    """
    truth = responses["road_front_m"].values
    est = np.full((1, 1) + truth.shape, np.nan)
    t0 = time.perf_counter()
    est[0, 0, :, 1:] = truth[:, :-1]
    seconds = (time.perf_counter() - t0) / max(truth.shape[0], 1)
    coords = {k: v for k, v in responses.coords.items() if "record" in v.dims or k == "distance_m"}
    ds = xr.Dataset(
        {"elevation_est_m": (("protocol", "network", "record", "distance_m"), est,
                             {"units": "m", "long_name": "true profile delayed by one sample"})},
        coords={**coords, "protocol": ["persistence"], "network": ["true_profile"]},
        attrs=provenance_attrs("reconstructions", {}, family="persistence",
                               seconds_per_record=json.dumps({"persistence": seconds}),
                               persistence_note="persistence is the TRUE profile one sample late "
                                                "(baseline of the paper's open_loop protocol)"),
    )
    ds["protocol"].attrs.update(units="1", long_name="reconstruction protocol")
    ds["network"].attrs.update(units="1", long_name="model used")
    return annotate(ds)


def _speed_of(responses: xr.Dataset, r: int):
    """Speed of drive ``r`` for a model-based method: per station [km/h] where the drive varies
    its speed (``varying_speed`` and ``speed_at_distance_kmh``, the logged speed resampled),
    else the constant ``speed_kmh``."""
    if "speed_at_distance_kmh" in responses and "varying_speed" in responses.coords \
            and bool(responses["varying_speed"].values[r]):
        return responses["speed_at_distance_kmh"].values[r]
    return float(responses["speed_kmh"].values[r])


#: Posterior draws per drive for the IRI interval of ``kalman_selfcal`` and its level.
SELFCAL_DRAWS = 100
SELFCAL_IRI_LEVEL = 0.9


def selfcal_drive(u, speed_kmh, dx_m: float, nominal: dict, channels, *, seed: int,
                  draws: int = SELFCAL_DRAWS, level: float = SELFCAL_IRI_LEVEL,
                  segment_m: float | None = None) -> dict:
    """``kalman_selfcal`` on one drive: :func:`roadpipe.estimators.selfcal.self_calibrate` from the nominal
    vehicle, the smoother with the calibrated vehicle (measurement noise
    :func:`roadpipe.reconstruction.methods.kalman_measurement_variance`, as ``roadpipe reconstruct
    --method kalman``), ``draws`` posterior profiles and their IRI interval
    (:func:`roadpipe.estimators.kalman.iri_interval`).

    Returns a dict: ``mean`` (profile [m]), ``calibration`` (:class:`roadpipe.estimators.selfcal.Calibration`),
    ``iri`` (median, low, high [m/km] of the draws), ``seconds``. ``segment_m``: the
    likelihood's segment length (default :data:`roadpipe.estimators.selfcal.SEGMENT_M`).
    """
    from roadpipe.estimators import kalman, selfcal
    from roadpipe.reconstruction.methods import kalman_measurement_variance

    t0 = time.perf_counter()
    cal = selfcal.self_calibrate(u, speed_kmh, dx_m, nominal, channels,
                                 segment_m=segment_m or selfcal.SEGMENT_M)
    Rd, _ = kalman_measurement_variance(cal.noise_psd, {c: u[:, i] for i, c in enumerate(channels)},
                                        speed_kmh, dx_m)
    ks = kalman.KalmanSmoother(cal.vehicle_parameters(nominal), payload_fraction=cal.payload_fraction,
                               channels=tuple(channels), measurement_var_m2ps4=Rd, antialias="zero_phase")
    mean = ks.predict(u, speed_kmh, dx_m)
    iv = kalman.iri_interval(ks.posterior_samples(u, speed_kmh, dx_m, draws, seed=seed), dx_m, level=level)
    return {"mean": mean, "calibration": cal, "seconds": time.perf_counter() - t0,
            "iri": (iv["iri_m_per_km"], iv["iri_low_m_per_km"], iv["iri_high_m_per_km"])}


def reconstruct_kalman(responses: xr.Dataset, vehicle_cfg: dict, kalman_cfg: dict, *,
                       selfcal: bool = False, iri_calibration: dict | None = None) -> xr.Dataset:
    """The model-based baseline: Kalman filter + RTS smoother on the 8-DOF truck.

    Protocols (DESIGN: no inverse crime):

    * ``kalman`` -- the honest use without estimation: the NOMINAL truck a user believes in,
      :func:`roadpipe.physics.vehicle.nominal_parameters` of `vehicle_cfg` (every mass, inertia,
      stiffness and damping off by a seeded factor in [1 - u, 1 + u]), unladen (the
      payload is unknown to it).
    * ``kalman_selfcal`` (when ``selfcal``) -- the same nominal truck, its payload and
      factors estimated from each record (:func:`selfcal_drive`); also per drive the
      estimated payload and factors and the IRI 90 % interval of the posterior draws, and,
      given ``iri_calibration`` (:func:`roadpipe.estimators.kalman.conformal_iri_calibration` of
      validation drives), the calibrated interval.
    * ``kalman_true_vehicle`` -- a BOUND, not a result: the simulator's exact truck
      carrying each drive's true payload (an inverse crime), labelled so in the attrs.

    None sees the road. A drive at varying speed is smoothed with the speed at every
    station (the time-varying filter of :meth:`roadpipe.estimators.kalman.KalmanSmoother.predict`), a
    constant-speed drive with the steady-state gain. The anti-alias filter the smoother models is the one the data
    went through (a user knows the logger): ``kalman_cfg["antialias"]`` if given, else the
    responses' recorded ``simulation.antialias``, else the smoother's default.

    Parameters
    ----------
    responses : xarray.Dataset
        :func:`drive` output (accelerations on ``distance_m``, ``speed_kmh`` [km/h] and
        ``payload_fraction`` [-] per record).
    vehicle_cfg : dict
        Vehicle parameters (``vehicle.load_parameters`` of config ``vehicle``): the
        simulator's exact truck.
    kalman_cfg : dict
        Config ``baselines.kalman``: ``channels``; ``nominal`` (``uncertainty`` [-], ``seed``;
        default ``{"uncertainty": 0.10, "seed": 11}``); ``selfcal_scenarios`` (read by the
        workflow), ``selfcal_segment_m``; every other key is passed to :class:`roadpipe.estimators.kalman.KalmanSmoother`
        (``noise_to_signal``, ``corner_cpm`` ...).

    Returns
    -------
    xarray.Dataset
        Same layout as :func:`reconstruct` with a single ``network`` entry
        ``"vehicle_model"``; attrs record the nominal factors drawn (``nominal_factors``,
        JSON ``{"block.key": factor}``) and the filter modelled.
    """
    from roadpipe import io as _io
    from roadpipe.estimators import selfcal as _selfcal
    from roadpipe.physics import vehicle as _vehicle
    from roadpipe.estimators.kalman import KalmanSmoother, calibrated_iri_interval

    dx = _io.uniform_spacing(responses["distance_m"].values)
    protocols = FAMILY_PROTOCOLS["kalman"] if selfcal else FAMILY_PROTOCOLS["kalman"][:2]
    n_rec = responses.sizes["record"]
    est = np.full((len(protocols), 1, n_rec, responses.sizes["distance_m"]), np.nan)
    nominal_cfg = dict(kalman_cfg.get("nominal", {"uncertainty": 0.10, "seed": 11}))
    nominal = _vehicle.nominal_parameters(vehicle_cfg, **nominal_cfg)
    # the factors drawn, for provenance: nominal / exact of every changed number
    factors = {}
    for blk, node in vehicle_cfg.items():
        if isinstance(node, dict):
            for key, val in node.items():
                if isinstance(val, (int, float)) and not isinstance(val, bool) and val != 0:
                    f = float(nominal[blk][key]) / float(val)
                    if f != 1.0:
                        factors[f"{blk}.{key}"] = f
    options = {k: v for k, v in kalman_cfg.items() if k not in ("channels", "nominal", "selfcal_scenarios", "selfcal_segment_m")}
    if "antialias" not in options:
        recorded = _io.parameters_of(responses).get("simulation", {}).get("antialias")
        if recorded is not None:
            options["antialias"] = recorded
    channels = tuple(kalman_cfg["channels"])
    smoothers: dict = {}
    seconds = np.zeros(len(protocols))
    names = list(_selfcal.PARAMETERS)
    sc = {k: np.full(n_rec, np.nan) for k in ("iri_median", "iri_low", "iri_high", "cal_low", "cal_high",
                                               "seconds", "evaluations", "warnings")}
    sc_factors = np.full((n_rec, len(names)), np.nan)
    for r in range(n_rec):
        payload = float(responses["payload_fraction"].values[r])
        for i, protocol in enumerate(protocols):
            u = simulation.response_channels(responses, channels, r)
            t0 = time.perf_counter()
            if protocol == "kalman_selfcal":
                out = selfcal_drive(u, _speed_of(responses, r), dx, nominal, channels, seed=r,
                                    segment_m=kalman_cfg.get("selfcal_segment_m"))
                est[i, 0, r] = out["mean"]
                cal = out["calibration"]
                sc_factors[r] = [cal.factors[p] for p in names]
                sc["iri_median"][r], sc["iri_low"][r], sc["iri_high"][r] = out["iri"]
                if iri_calibration is not None:
                    sc["cal_low"][r], sc["cal_high"][r] = calibrated_iri_interval(
                        out["iri"][0], out["iri"][1], out["iri"][2], iri_calibration)
                sc["evaluations"][r] = cal.evaluations
                sc["warnings"][r] = len(cal.warnings)
                sc["seconds"][r] = out["seconds"]
            else:
                # kalman: nominal truck, payload unknown; kalman_true_vehicle: exact truck, true payload
                key = (protocol, 0.0 if protocol == "kalman" else payload)
                if key not in smoothers:
                    params = nominal if protocol == "kalman" else vehicle_cfg
                    smoothers[key] = KalmanSmoother(params, payload_fraction=key[1],
                                                    channels=channels, **options)
                est[i, 0, r] = smoothers[key].predict(u, _speed_of(responses, r), dx)
            seconds[i] += time.perf_counter() - t0
    antialias = next(iter(smoothers.values())).antialias if smoothers else options.get("antialias")
    coords = {k: v for k, v in responses.coords.items() if "record" in v.dims or k == "distance_m"}
    data = {"elevation_est_m": (("protocol", "network", "record", "distance_m"), est,
                                {"units": "m", "long_name": "reconstructed road profile"})}
    if selfcal:
        level = f"{100 * SELFCAL_IRI_LEVEL:g} %"
        i_sc = protocols.index("kalman_selfcal")

        def per_protocol(values):
            out = np.full((len(protocols), n_rec), np.nan)
            out[i_sc] = values
            return out

        data.update(
            payload_est=(("protocol", "record"), per_protocol(sc_factors[:, names.index("payload_fraction")]),
                         {"units": "1", "long_name": "payload / unladen GVW the method read from the record (NaN: none)"}),
            sprung_mass_error=(("protocol", "record"), per_protocol(
                (float(nominal["body"]["sprung_mass_kg"])
                 + sc_factors[:, names.index("payload_fraction")] * _vehicle.gross_vehicle_mass(nominal)
                 - float(vehicle_cfg["body"]["sprung_mass_kg"])
                 - responses["payload_fraction"].values * _vehicle.gross_vehicle_mass(vehicle_cfg))
                / _vehicle.gross_vehicle_mass(vehicle_cfg)),
                {"units": "1", "long_name": "(nominal body + estimated payload) - (true body + true payload), "
                 "per unladen GVW: the mass the accelerations determine (NaN: none)"}),
            iri_low_m_per_km=(("protocol", "record"), per_protocol(sc["iri_low"]),
                              {"units": "m/km", "long_name": f"lower end of the posterior {level} IRI interval (NaN: none)"}),
            iri_high_m_per_km=(("protocol", "record"), per_protocol(sc["iri_high"]),
                               {"units": "m/km", "long_name": f"upper end of the posterior {level} IRI interval (NaN: none)"}),
            iri_cal_low_m_per_km=(("protocol", "record"), per_protocol(sc["cal_low"]),
                                  {"units": "m/km", "long_name": f"lower end of the conformally calibrated {level} IRI interval (NaN: none)"}),
            iri_cal_high_m_per_km=(("protocol", "record"), per_protocol(sc["cal_high"]),
                                   {"units": "m/km", "long_name": f"upper end of the conformally calibrated {level} IRI interval (NaN: none)"}),
            selfcal_factor=(("record", "selfcal_parameter"), sc_factors,
                            {"units": "1", "long_name": "kalman_selfcal: estimated payload fraction "
                             "(of unladen GVW) and factors on the nominal vehicle"}),
            selfcal_iri_median_m_per_km=("record", sc["iri_median"], {"units": "m/km", "long_name": "kalman_selfcal: median IRI of the posterior draws"}),
            seconds_per_selfcal=("record", sc["seconds"], {"units": "s", "long_name": "kalman_selfcal: self-calibration, smoothing and posterior draws"}),
            selfcal_evaluations=("record", sc["evaluations"], {"units": "1", "long_name": "kalman_selfcal: likelihood evaluations"}),
            selfcal_warnings=("record", sc["warnings"], {"units": "1", "long_name": "kalman_selfcal: warnings (bound, flat likelihood)"}),
        )
        coords["selfcal_parameter"] = names
    ds = xr.Dataset(
        data,
        coords={**coords, "protocol": list(protocols), "network": ["vehicle_model"]},
        attrs=provenance_attrs("reconstructions", {"vehicle": vehicle_cfg, "kalman": kalman_cfg},
                               family="kalman",
                               nominal_uncertainty=float(nominal_cfg.get("uncertainty", 0.10)),
                               nominal_seed=int(nominal_cfg.get("seed", 0)),
                               nominal_factors=json.dumps(factors, sort_keys=True),
                               antialias_modelled=str(antialias),
                               kalman_note="nominal vehicle (data sheet +-10 %), unladen: payload unknown",
                               kalman_selfcal_note=("nominal vehicle, payload and factors estimated "
                                                    "from each record (roadpipe.estimators.selfcal)") if selfcal else "not run",
                               iri_calibration=json.dumps(iri_calibration or {}),
                               kalman_true_vehicle_note=("BOUND, not a result: the simulator's exact "
                                                         "vehicle and each drive's true payload "
                                                         "(inverse crime)"),
                               seconds_per_record=json.dumps(dict(zip(protocols, (seconds / max(n_rec, 1)).tolist())))),
    )
    ds["protocol"].attrs.update(units="1", long_name="reconstruction protocol")
    ds["network"].attrs.update(units="1", long_name="model used")
    if selfcal:
        ds["selfcal_parameter"].attrs.update(units="1", long_name="self-calibrated parameter")
    return annotate(ds)


def kalman_iri_calibration(responses: xr.Dataset, vehicle_cfg: dict, kalman_cfg: dict,
                           level: float = SELFCAL_IRI_LEVEL) -> dict:
    """The conformal calibration of ``kalman_selfcal``'s IRI interval on validation drives
    (:func:`roadpipe.estimators.kalman.conformal_iri_calibration`): :func:`selfcal_drive` on every drive
    of ``responses`` (drives disjoint from every test set), against the IRI of its true
    front-wheel profile."""
    from roadpipe import io as _io
    from roadpipe.physics import vehicle as _vehicle
    from roadpipe.physics.assess import iri
    from roadpipe.estimators.kalman import conformal_iri_calibration

    dx = _io.uniform_spacing(responses["distance_m"].values)
    nominal = _vehicle.nominal_parameters(vehicle_cfg, **dict(kalman_cfg.get("nominal", {"uncertainty": 0.10, "seed": 11})))
    channels = tuple(kalman_cfg["channels"])
    true, med, lo, hi = [], [], [], []
    for r in range(responses.sizes["record"]):
        out = selfcal_drive(simulation.response_channels(responses, channels, r), _speed_of(responses, r), dx, nominal,
                            channels, seed=r, level=level, segment_m=kalman_cfg.get("selfcal_segment_m"))
        true.append(iri(responses["road_front_m"].values[r], dx))
        m, a, b = out["iri"]
        med.append(m), lo.append(a), hi.append(b)
    return conformal_iri_calibration(true, med, lo, hi, level)


def load_models(paths) -> dict:
    """Model files -> ``{class: model}`` or ``{class: {grid speed: model}}`` by file name
    (``C.npz``; ``C_20kmh.npz``)."""
    from pathlib import Path

    from roadpipe.estimators import linear

    out: dict = {}
    for p in paths:
        stem = Path(p).stem
        model = linear.load_any(p)
        if "_" in stem:
            cls, speed = stem.split("_", 1)
            out.setdefault(cls, {})[float(speed.removesuffix("kmh"))] = model
        else:
            out[stem] = model
    return out


# ----------------------------------------------------------------------------- assessment
def _finite_span(z: np.ndarray) -> slice:
    """The contiguous span of finite samples (a network's window leaves NaN at the ends)."""
    ok = np.flatnonzero(np.isfinite(z))
    if ok.size == 0:
        return slice(0, 0)
    return slice(int(ok[0]), int(ok[-1]) + 1)


def true_defects(roads: xr.Dataset, case: int) -> tuple[list, list]:
    """``(potholes, patches)`` of one test road from its ``defects_json`` attribute:
    ``[(centre_m, width_m)]`` and ``[(start_m, end_m)]`` (see :mod:`roadpipe.physics.defects`)."""
    listed = json.loads(roads.attrs.get("defects_json", "[]"))
    if not listed:
        return [], []
    items = listed[int(case)]
    potholes = [(d["centre_m"], d["width_m"]) for d in items if d["kind"] == "pothole"]
    patches = [(d["start_m"], d["end_m"]) for d in items if d["kind"] == "patch"]
    return potholes, patches


def defect_metrics(est: np.ndarray, distance_m: np.ndarray, dx_m: float, potholes, patches) -> dict:
    """Defects found in a reconstruction by :func:`roadpipe.physics.defects.detect_depressions` (the
    command's detector, over the whole record, from the reconstruction alone), scored against
    the true defects: location error of the first pothole [m] (NaN if missed or none), missed
    potholes and false detections (counts)."""
    from roadpipe.physics import defects

    found = defects.detect_depressions(distance_m, est, dx_m)
    score = defects.score_detections([d["position_m"] for d in found], potholes, patches)
    errors = score["location_error_m"]
    return {"pothole_error_m": errors[0] if errors else np.nan,
            "potholes_missed": float(score["missed"]),
            "false_detections": float(score["false_detections"])}


def profile_metrics(est: np.ndarray, true: np.ndarray, dx_m: float, assessment_cfg: dict) -> dict:
    """R and error (raw and in the observable band), IRI, ISO class and PSD of one estimate.

    Metrics use the finite span of ``est`` only and the same span of the truth (also for the
    true IRI, ``iri_true_span_m_per_km``). The band-passed
    comparison filters both profiles over that span with the same zero-phase filter.
    """
    from roadpipe.physics import assess

    span = _finite_span(est)
    e, t = est[span], true[span]
    out = {"r_raw": np.nan, "error_raw_pct": np.nan, "r_band": np.nan, "error_band_pct": np.nan,
           "iri_est_m_per_km": np.nan, "iri_true_span_m_per_km": np.nan, "gd_n0_est_m3": np.nan,
           "class_est": "", "psd_est_m3": None}
    if e.size < max(64, assessment_cfg["welch_nperseg"]):
        return out
    band = tuple(assessment_cfg["observable_band_m"])
    eb, tb = assess.bandpass(e, dx_m, band), assess.bandpass(t, dx_m, band)
    cls = assess.classify_profile(e, dx_m, band_cpm=tuple(assessment_cfg["classify_band_cpm"]),
                                  nperseg=assessment_cfg["welch_nperseg"])
    _, psd = assess.welch_psd(e, dx_m, nperseg=assessment_cfg["welch_nperseg"])
    out.update(
        r_raw=assess.pearson_r(e, t), error_raw_pct=assess.error_percent(e, t),
        r_band=assess.pearson_r(eb, tb), error_band_pct=assess.error_percent(eb, tb),
        iri_est_m_per_km=assess.iri(e, dx_m), iri_true_span_m_per_km=assess.iri(t, dx_m),
        gd_n0_est_m3=cls["gd_n0_m3"],
        class_est=cls["iso_class"], psd_est_m3=psd,
    )
    return out


#: Per-drive values a reconstruction may carry for some protocols, copied into the assessment.
CARRIED_PER_RECORD = {
    "payload_est": ("1", "payload / unladen GVW the method read from the record (NaN: none)"),
    "sprung_mass_error": ("1", "estimated minus true sprung mass (body + payload) per unladen GVW (NaN: none)"),
    "iri_low_m_per_km": ("m/km", "lower end of the method's posterior 90 % IRI interval (NaN: none)"),
    "iri_high_m_per_km": ("m/km", "upper end of the method's posterior 90 % IRI interval (NaN: none)"),
    "iri_cal_low_m_per_km": ("m/km", "lower end of the conformally calibrated 90 % IRI interval (NaN: none)"),
    "iri_cal_high_m_per_km": ("m/km", "upper end of the conformally calibrated 90 % IRI interval (NaN: none)"),
}


def assess_scenario(roads: xr.Dataset, responses: xr.Dataset, reconstructions: list[xr.Dataset],
                    assessment_cfg: dict, pothole: dict | None = None) -> xr.Dataset:
    """Metrics of every drive under every protocol, with two ways of choosing the class network.

    ``psd_consistency`` uses the accelerations only (:mod:`roadpipe.estimators.select`); ``oracle`` is
    the paper's choice (minimum error against the TRUE profile) and is labelled as such.
    ``open_loop`` rows used the true profile in the network's feedback taps (the paper's
    protocol). Defects are found by the command's detector over the whole record and scored
    against the roads' ``defects_json`` (:func:`defect_metrics`); ``pothole`` is kept in the
    provenance only.
    """
    from roadpipe.physics import assess
    from roadpipe.estimators import select

    dx = float(roads["distance_m"].values[1] - roads["distance_m"].values[0])
    x = roads["distance_m"].values
    truth = responses["road_front_m"].values
    n_rec = truth.shape[0]
    protocols = [p for rc in reconstructions for p in rc["protocol"].values.tolist()]
    selections = list(select.SELECTIONS)
    nperseg = assessment_cfg["welch_nperseg"]
    n_cpm, _ = assess.welch_psd(truth[0], dx, nperseg=nperseg)
    shape = (len(protocols), len(selections), n_rec)
    scalar = {k: np.full(shape, np.nan) for k in
              ("r_raw", "error_raw_pct", "r_band", "error_band_pct", "iri_est_m_per_km",
               "iri_true_span_m_per_km", "gd_n0_est_m3", "pothole_error_m", "potholes_missed",
               "false_detections")}
    case = responses["case"].values
    truth_defects = [true_defects(roads, c) for c in case]
    class_est = np.full(shape, "", dtype=object)
    network = np.full(shape, "", dtype=object)
    confidence = np.full((len(protocols), n_rec), np.nan)
    est_sel = np.full(shape + (x.size,), np.nan)
    psd_est = np.full(shape + (n_cpm.size,), np.nan)
    band_cpm = tuple(assessment_cfg["classify_band_cpm"])
    p_index = 0
    seconds = np.full(len(protocols), np.nan)
    carried = {k: np.full((len(protocols), n_rec), np.nan) for k in CARRIED_PER_RECORD}
    for rc in reconstructions:
        per_record = json.loads(rc.attrs.get("seconds_per_record", "{}"))
        for protocol in rc["protocol"].values.tolist():
            seconds[p_index] = per_record.get(protocol, np.nan)
            for k in carried:
                if k in rc:
                    carried[k][p_index] = rc[k].sel(protocol=protocol).values
            block = rc["elevation_est_m"].sel(protocol=protocol)
            classes = block["network"].values.tolist()
            for r in range(n_rec):
                estimates = {c: block.sel(network=c).isel(record=r).values for c in classes}
                honest, conf, _ = select.select_psd_consistency(estimates, dx, band_cpm, nperseg)
                confidence[p_index, r] = conf
                chosen = {"psd_consistency": honest, "oracle": select.select_oracle(estimates, truth[r])}
                for s, sel in enumerate(selections):
                    est = estimates[chosen[sel]]
                    m = profile_metrics(est, truth[r], dx, assessment_cfg)
                    network[p_index, s, r] = chosen[sel]
                    class_est[p_index, s, r] = m.pop("class_est")
                    psd = m.pop("psd_est_m3")
                    if psd is not None:
                        psd_est[p_index, s, r] = psd
                    for k, v in m.items():
                        scalar[k][p_index, s, r] = v
                    est_sel[p_index, s, r] = est
                    for k, v in defect_metrics(est, x, dx, *truth_defects[r]).items():
                        scalar[k][p_index, s, r] = v
            p_index += 1
    true_cls = [assess.classify_profile(t, dx, band_cpm=band_cpm, nperseg=nperseg) for t in truth]
    dims3 = ("protocol", "selection", "record")
    units = {"r_raw": ("1", "Pearson R, raw profile"), "r_band": ("1", "Pearson R, observable band"),
             "error_raw_pct": ("%", "100 mse / mean(true^2), raw profile"),
             "error_band_pct": ("%", "100 mse / mean(true^2), observable band"),
             "iri_est_m_per_km": ("m/km", "IRI of the reconstructed profile"),
             "gd_n0_est_m3": ("m^3", "fitted Gd(n0) of the reconstructed profile"),
             "iri_true_span_m_per_km": ("m/km", "IRI of the true profile over the reconstruction's span"),
             "pothole_error_m": ("m", "detected minus true pothole centre (NaN: missed or none)"),
             "potholes_missed": ("1", "true potholes with no detection within tolerance"),
             "false_detections": ("1", "detected depressions matching no true defect")}
    data = {k: (dims3, v, {"units": units[k][0], "long_name": units[k][1]}) for k, v in scalar.items()}
    data.update({k: (("protocol", "record"), v, {"units": CARRIED_PER_RECORD[k][0],
                                                 "long_name": CARRIED_PER_RECORD[k][1]})
                 for k, v in carried.items()})
    data.update(
        network=(dims3, network.astype(str), {"units": "1", "long_name": "class of the chosen network"}),
        class_est=(dims3, class_est.astype(str), {"units": "1", "long_name": "ISO class of the reconstruction"}),
        confidence=(("protocol", "record"), confidence, {"units": "1", "long_name": "psd_consistency selection confidence"}),
        seconds_per_record=(("protocol",), seconds, {"units": "s", "long_name": "time to reconstruct one drive with every class network of the method"}),
        elevation_est_m=(dims3 + ("distance_m",), est_sel, {"units": "m", "long_name": "reconstruction by the chosen network"}),
        psd_est_m3=(dims3 + ("n_cpm",), psd_est, {"units": "m^3", "long_name": "Welch PSD of the reconstruction"}),
        elevation_true_m=(("record", "distance_m"), truth, {"units": "m", "long_name": "true road profile"}),
        psd_true_m3=(("record", "n_cpm"), np.array([assess.welch_psd(t, dx, nperseg=nperseg)[1] for t in truth]),
                     {"units": "m^3", "long_name": "Welch PSD of the true profile"}),
        iri_true_m_per_km=(("record",), np.array([assess.iri(t, dx) for t in truth]),
                           {"units": "m/km", "long_name": "IRI of the true profile"}),
        gd_n0_true_m3=(("record",), np.array([c["gd_n0_m3"] for c in true_cls]),
                       {"units": "m^3", "long_name": "fitted Gd(n0) of the true profile"}),
        class_true=(("record",), np.array([c["iso_class"] for c in true_cls]),
                    {"units": "1", "long_name": "ISO class of the true profile (fitted)"}),
    )
    coords = {k: v for k, v in responses.coords.items() if "record" in v.dims or k == "distance_m"}
    for name in ("iso_class", "repetition", "defect", "gd_n0_m3"):
        if name in roads.coords and roads[name].dims == ("road_case",):
            attrs = dict(roads[name].attrs)
            coords["drawn_gd_n0_m3" if name == "gd_n0_m3" else name] = ("record", roads[name].values[case], attrs)
    coords["n_potholes"] = ("record", np.array([len(d[0]) for d in truth_defects]),
                            {"units": "1", "long_name": "true potholes on the road"})
    ds = xr.Dataset(
        data,
        coords={**coords, "protocol": protocols, "selection": selections, "n_cpm": n_cpm},
        attrs=provenance_attrs(
            "assessment",
            {"assessment": assessment_cfg, "pothole": pothole or {}},
            scenario=roads.attrs.get("scenario", ""),
            observable_band_m=list(assessment_cfg["observable_band_m"]),
            open_loop_note="open_loop used the true profile in the feedback taps (paper's protocol)",
            persistence_note="persistence is the TRUE profile one sample late (the trap's baseline)",
            defects_json=roads.attrs.get("defects_json", "[]"),
            defect_detector="roadpipe.physics.defects.detect_depressions over the whole record",
            oracle_note="selection 'oracle' chose the network by its error against the true profile (paper's choice)",
        ),
    )
    ds["protocol"].attrs.update(units="1", long_name="reconstruction protocol")
    ds["selection"].attrs.update(units="1", long_name="how the class network was chosen")
    return annotate(ds)
