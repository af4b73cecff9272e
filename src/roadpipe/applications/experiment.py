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

import dataclasses
import json

import numpy as np
import xarray as xr

from roadpipe.reconstruction import methods, pipeline
from roadpipe.reconstruction.readers import DriveRecord
from roadpipe.io import InputError, annotate, parameters_of, provenance_attrs, uniform_spacing
from roadpipe.estimators import select
from roadpipe.estimators import selfcal
from roadpipe.estimators.kalman import conformal_iri_calibration
from roadpipe.physics import assess
from roadpipe.physics import defects
from roadpipe.physics import vehicle
from roadpipe.physics.assess import iri
from roadpipe.reconstruction import store


# ----------------------------------------------------------------------------- driving


# ----------------------------------------------------------------------------- networks


#: Posterior draws per drive and the central probability of the IRI interval of the Kalman
#: route: the command's defaults (:class:`roadpipe.reconstruction.methods.KalmanSettings`).
KALMAN_SETTINGS = methods.KalmanSettings()


#: Variables and coordinates of a workflow responses dataset that are the truth or the
#: generator's conditions: never in what a reconstruction step receives (:func:`record_view`).
TRUTH_VARIABLES = ("road_front_m", "road_rear_m")
#: Per-drive coordinates a logger records (kept by :func:`record_view`); every other one is
#: the generator's.
RECORD_COORDS = ("distance_m", "record", "case", "speed_kmh")


def record_view(responses: xr.Dataset) -> xr.Dataset:
    """What a reconstruction step receives of a workflow responses dataset: the accelerations,
    the logged speed (``speed_kmh`` per drive, ``speed_at_distance_kmh`` per station) and the
    logger's anti-alias filter (attribute ``antialias``); not the road, the payload, the noise
    level, the speed-profile kind or the generator's parameters. The assessment alone reads
    the full dataset."""
    keep = [k for k in responses.data_vars
            if str(k).startswith("accel_") or k == "speed_at_distance_kmh"]
    ds = responses[keep]
    ds = ds.drop_vars([c for c in ds.coords if c not in RECORD_COORDS])
    antialias = (responses.attrs.get("antialias") or
                 parameters_of(responses).get("simulation", {}).get("antialias") or "zero_phase")
    ds.attrs = provenance_attrs("drive_records", {"antialias": str(antialias)},
                                scenario=responses.attrs.get("scenario", ""), antialias=str(antialias),
                                note="the drives as a logger gives them; the truth stays in the "
                                     "responses file, which only the assessment reads")
    return annotate(ds)


def drive_records(records: xr.Dataset, truth: xr.Dataset | None = None) -> list[DriveRecord]:
    """Every drive of a workflow records dataset (:func:`record_view`, or a full responses
    dataset) as the record the pipeline takes.

    The accelerations (every ``accel_*`` variable) on the dataset's stations; the speed at
    every station (``speed_at_distance_kmh`` where it varies along the drive, else the
    drive's constant ``speed_kmh``); its stated speed, at which the per-class methods apply
    their networks: the constant speed, or the harmonic mean of the speed at the stations (the
    mean speed in time, as :func:`roadpipe.reconstruction.readers.read_record` states a
    distance-sampled speed column: the same drive exported as a CSV gets the same); the
    logger's anti-alias filter (``antialias``). ``truth`` (the full responses dataset) gives
    the drive's TRUE payload, which only the ``kalman_true_vehicle`` bound reads.
    """
    x = records["distance_m"].values
    names = [k for k in records.data_vars if str(k).startswith("accel_")]
    antialias = (records.attrs.get("antialias")
                 or parameters_of(records).get("simulation", {}).get("antialias") or "zero_phase")
    pays = (truth["payload_fraction"].values if truth is not None and "payload_fraction" in truth.coords
            else None)
    out = []
    for r in range(records.sizes["record"]):
        speed = float(records["speed_kmh"].values[r])
        v = np.full(x.size, speed)
        if "speed_at_distance_kmh" in records:
            at = records["speed_at_distance_kmh"].values[r]
            if np.ptp(at) > 0:                    # varies along the drive
                v = at
                speed = float(1.0 / np.mean(1.0 / v))   # the reader's rule for a distance-sampled speed
        pay = float(pays[r]) if pays is not None else None
        out.append(DriveRecord(x, {k: records[k].values[r] for k in names}, v,
                               payload_fraction=pay, nominal_speed_kmh=speed,
                               antialias=str(antialias),
                               source={"dataset": records.attrs.get("kind", "vehicle_responses"),
                                       "record": r}))
    return out


#: Keys of the workflow's ``baselines.kalman`` the Kalman route takes (besides the
#: workflow-only ``selfcal_scenarios``, which stays in the rules).
KALMAN_CONFIG_KEYS = ("channels", "nominal", "noise_to_signal", "corner_cpm", "selfcal_segment_m")


def kalman_settings(kalman_cfg: dict) -> tuple[methods.KalmanSettings, tuple, dict]:
    """The Kalman route's settings from config ``baselines.kalman``: ``(settings, channels,
    nominal)``, ``nominal`` the keyword arguments of
    :func:`roadpipe.physics.vehicle.nominal_parameters` (default ``uncertainty`` 0.10, ``seed``
    11). Every other setting is the command's default; an unknown key is a ValueError naming
    it."""
    unknown = sorted(set(kalman_cfg) - set(KALMAN_CONFIG_KEYS))
    if unknown:
        raise ValueError(f"config baselines.kalman: unknown key(s) {', '.join(map(repr, unknown))} "
                         f"(known: {', '.join(KALMAN_CONFIG_KEYS)}, selfcal_scenarios)")
    given = {k: float(kalman_cfg[k]) for k in ("noise_to_signal", "corner_cpm", "selfcal_segment_m")
             if k in kalman_cfg}
    settings = dataclasses.replace(KALMAN_SETTINGS, **given)
    channels = tuple(kalman_cfg.get("channels", methods.KALMAN_CHANNELS))
    nominal = dict(kalman_cfg.get("nominal", {"uncertainty": 0.10, "seed": 11}))
    return settings, channels, nominal


def workflow_reconstructors(family: str, protocols, *, model_files=(), assessment: dict | None = None,
                            vehicle_cfg: dict | None = None, kalman_cfg: dict | None = None,
                            iri_calibration: dict | None = None) -> dict:
    """``{protocol: Reconstructor}`` of one family as the workflow runs it, built by
    :func:`roadpipe.reconstruction.methods.build` as the command builds it.

    * Trained families: the model files (:func:`roadpipe.reconstruction.store.model_set_from_files`,
      ``assessment``: the class selection's band and Welch segments), with
      ``allow_extrapolation`` (the survey's default): a drive outside the trained range is
      reconstructed with the speed clipped (per-class: the nearest grid speed), with a warning.
    * ``kalman`` and ``kalman_selfcal``: the NOMINAL vehicle a user believes in
      (:func:`roadpipe.physics.vehicle.nominal_parameters` of ``vehicle_cfg`` with
      ``baselines.kalman.nominal``: every mass, inertia, stiffness and damping off by a seeded
      factor), unladen; ``kalman_selfcal`` with the conformal ``iri_calibration`` when given.
    * ``kalman_true_vehicle``: the simulator's exact vehicle (``vehicle_cfg``) — a bound.
    """
    protocols = list(protocols)
    if family in methods.MODEL_FREE_FAMILIES and family != "kalman":
        return {p: methods.build(p) for p in protocols}
    if family != "kalman":
        ms = store.model_set_from_files(family, model_files, assessment)
        return {p: methods.build(p, model_set=ms, allow_extrapolation=True) for p in protocols}
    settings, channels, nominal_cfg = kalman_settings(kalman_cfg or {})
    nominal = vehicle.nominal_parameters(vehicle_cfg, **nominal_cfg)
    out = {}
    for p in protocols:
        exact = methods.method(p).true_vehicle
        info = ({"source": "the simulator's exact vehicle (a bound)"} if exact else
                {"source": "nominal vehicle (data sheet x U(1 - u, 1 + u) per parameter)",
                 **{f"nominal_{k}": v for k, v in nominal_cfg.items()}})
        out[p] = methods.KalmanRoute(p, vehicle_cfg if exact else nominal, 0.0, settings,
                                     iri_calibration if p == "kalman_selfcal" else None,
                                     info, channels)
    return out


def reconstruct_scenario(family: str, responses: xr.Dataset, reconstructors: dict,
                         true_vehicle: dict | None = None, truth: xr.Dataset | None = None) -> xr.Dataset:
    """The methods of one family on every drive of a scenario, through the pipeline the
    command runs (:func:`roadpipe.reconstruction.pipeline.reconstruct_record`).

    One function because one loop over (method, drive) and the dataset it fills; the per-drive
    work is the pipeline's.

    Parameters
    ----------
    family : str
        A family of :data:`roadpipe.reconstruction.methods.FAMILIES`.
    responses : xarray.Dataset
        :func:`roadpipe.applications.simulation.drive` output.
    reconstructors : dict
        ``{protocol: Reconstructor}`` (:func:`roadpipe.reconstruction.methods.build`), in the
        registry's order; each drive's posterior draws are seeded with the drive's index
        (:meth:`~roadpipe.reconstruction.methods.Reconstructor.with_seed`). Only the
        methods that read the truth (``open_loop``, ``persistence``) are given the true
        profile.
    true_vehicle : dict, optional
        The simulator's exact vehicle: the estimated sprung mass is scored against it.
    truth : xarray.Dataset, optional
        The full responses dataset (road, payload), given only to a family with a method that
        reads the truth (``open_loop``, ``persistence``, the ``kalman_true_vehicle`` bound);
        ``responses`` may then be its :func:`record_view`. Without it a full ``responses``
        dataset serves as its own truth.

    Returns
    -------
    xarray.Dataset
        ``elevation_est_m(protocol, network, record, distance_m)``: every class network's
        profile for the per-class methods (``network`` = the classes), else one entry (``ALL``,
        ``vehicle_model`` or ``true_profile``); NaN where a window is incomplete. Per protocol
        and record: ``chosen_network`` (the class the method chose from the accelerations),
        ``iri_reported_m_per_km`` (the IRI the method reports when it is not the profile's:
        the Kalman route's posterior median; NaN: the profile's), ``payload_est``, the IRI
        interval (``iri_low/high``, conformal ``iri_cal_low/high``), ``sprung_mass_error``,
        ``warnings``; ``selfcal_factor(record, selfcal_parameter)``.
    """
    protocols = list(reconstructors)
    unknown = [p for p in protocols if p not in methods.FAMILY_PROTOCOLS[family]]
    if unknown:
        raise ValueError(f"{family} does not run {', '.join(unknown)}")
    if truth is None and "road_front_m" in responses:
        truth = responses
    records = drive_records(responses, truth)
    true_profile = truth["road_front_m"].values if truth is not None else None
    n_rec, n_x = len(records), responses.sizes["distance_m"]
    results = {p: [] for p in protocols}
    refusals = np.full((len(protocols), n_rec), "", dtype=object)
    seconds = dict.fromkeys(protocols, 0.0)
    for i, (p, rec_obj) in enumerate(reconstructors.items()):
        for r, record in enumerate(records):
            if rec_obj.method.reads_true_profile and true_profile is None:
                raise ValueError(f"{p} reads the true profile: pass the truth dataset")
            truth_r = true_profile[r] if rec_obj.method.reads_true_profile else None
            try:
                rc = pipeline.reconstruct_record(record, rec_obj.with_seed(r), true_profile=truth_r)
            except InputError as exc:    # refused as the command refuses it: scored as missing
                refusals[i, r] = str(exc).splitlines()[0]
                rc = None
            results[p].append(rc)
            seconds[p] += rc.seconds if rc is not None else 0.0
    networks = list(reconstructors[protocols[0]].networks)
    first = {p: next((rc for rc in results[p] if rc is not None), None) for p in protocols}
    est = np.full((len(protocols), len(networks), n_rec, n_x), np.nan)
    per = {k: np.full((len(protocols), n_rec), np.nan) for k in (
        "iri_reported_m_per_km", "payload_est", "sprung_mass_error", "iri_low_m_per_km",
        "iri_high_m_per_km", "iri_cal_low_m_per_km", "iri_cal_high_m_per_km", "warnings")}
    chosen = np.full((len(protocols), n_rec), "", dtype=object)
    class_reported = np.full((len(protocols), n_rec), "", dtype=object)
    names = list(selfcal.PARAMETERS)
    factors = np.full((n_rec, len(names)), np.nan)
    for i, p in enumerate(protocols):
        for r, rc in enumerate(results[p]):
            if rc is None:
                continue
            profiles = rc.candidates or {rc.network: rc.elevation_m}
            for j, net in enumerate(networks):
                est[i, j, r] = profiles[net]
            chosen[i, r] = rc.network
            per["payload_est"][i, r] = rc.payload_fraction if p == "kalman_selfcal" or p.startswith("range") else np.nan
            per["warnings"][i, r] = len(rc.warnings)
            if rc.iri is not None:
                per["iri_reported_m_per_km"][i, r] = rc.iri["iri_m_per_km"]
                class_reported[i, r] = rc.selection["class"]
                lo, hi = rc.iri.get("posterior_low", rc.iri["low"]), rc.iri.get("posterior_high", rc.iri["high"])
                per["iri_low_m_per_km"][i, r], per["iri_high_m_per_km"][i, r] = lo, hi
                if "calibration" in rc.iri:
                    per["iri_cal_low_m_per_km"][i, r] = rc.iri["low"]
                    per["iri_cal_high_m_per_km"][i, r] = rc.iri["high"]
            if rc.calibration is not None:
                factors[r] = [rc.calibration["factors"][k] for k in names]
                if true_vehicle is not None:
                    nominal = reconstructors[p].vehicle_params
                    gvw = vehicle.gross_vehicle_mass(true_vehicle)
                    per["sprung_mass_error"][i, r] = (
                        float(nominal["body"]["sprung_mass_kg"])
                        + rc.payload_fraction * vehicle.gross_vehicle_mass(nominal)
                        - float(true_vehicle["body"]["sprung_mass_kg"])
                        - float(records[r].payload_fraction) * gvw) / gvw
    level = f"{100 * KALMAN_SETTINGS.iri_level:g} %"
    long = {
        "iri_reported_m_per_km": ("m/km", "IRI the method reports when it is not the profile's "
                                  "(posterior draws' median; NaN: the profile's)"),
        "payload_est": ("1", "payload / unladen GVW the method read from the record (NaN: none)"),
        "sprung_mass_error": ("1", "(nominal body + estimated payload) - (true body + true "
                              "payload), per unladen GVW: the mass the accelerations determine "
                              "(NaN: none)"),
        "iri_low_m_per_km": ("m/km", f"lower end of the posterior {level} IRI interval (NaN: none)"),
        "iri_high_m_per_km": ("m/km", f"upper end of the posterior {level} IRI interval (NaN: none)"),
        "iri_cal_low_m_per_km": ("m/km", f"lower end of the conformally calibrated {level} IRI "
                                 "interval (NaN: none)"),
        "iri_cal_high_m_per_km": ("m/km", f"upper end of the conformally calibrated {level} IRI "
                                  "interval (NaN: none)"),
        "warnings": ("1", "warnings the method gave for the record"),
    }
    data = {"elevation_est_m": (("protocol", "network", "record", "distance_m"), est,
                                {"units": "m", "long_name": "reconstructed road profile"}),
            "chosen_network": (("protocol", "record"), chosen.astype(str),
                               {"units": "1", "long_name": "model the method chose from the accelerations"}),
            "class_reported": (("protocol", "record"), class_reported.astype(str),
                               {"units": "1", "long_name": "ISO class the method reports when it "
                                "is not the profile's (the posterior draws' most probable; '': "
                                "the profile's)"}),
            "refusal": (("protocol", "record"), refusals.astype(str),
                        {"units": "1", "long_name": "why the method refused the record, as the "
                         "command would ('': reconstructed)"})}
    data.update({k: (("protocol", "record"), v, {"units": long[k][0], "long_name": long[k][1]})
                 for k, v in per.items()})
    coords = {k: v for k, v in responses.coords.items() if "record" in v.dims or k == "distance_m"}
    if np.isfinite(factors).any():
        data["selfcal_factor"] = (("record", "selfcal_parameter"), factors,
                                  {"units": "1", "long_name": "kalman_selfcal: estimated payload "
                                   "fraction (of unladen GVW) and factors on the nominal vehicle"})
        coords["selfcal_parameter"] = ("selfcal_parameter", names,
                                       {"units": "1", "long_name": "self-calibrated parameter"})
    notes = {p: methods.method(p).label for p in protocols}
    ds = xr.Dataset(
        data,
        coords={**coords, "protocol": protocols, "network": networks},
        attrs=provenance_attrs(
            "reconstructions", {"methods": {p: _provenance(first[p], reconstructors[p])
                                            for p in protocols}},
            family=family,
            seconds_per_record=json.dumps({p: seconds[p] / max(n_rec, 1) for p in protocols}),
            protocol_notes=json.dumps(notes),
            open_loop_note="open_loop used the true profile in the feedback taps (paper's protocol)"),
    )
    ds["protocol"].attrs.update(units="1", long_name="reconstruction protocol")
    ds["network"].attrs.update(units="1", long_name="model used (per-class methods: the class it "
                               "was trained on)")
    return annotate(ds)


def _provenance(rc, reconstructor) -> dict:
    """A method's model provenance for a dataset's attributes (JSON-able)."""
    # per-drive values and the results directory's path stay out: the same models in another
    # results directory (a Slurm run beside a local one) make the same dataset
    drop = ("class", "files", "trained_on", "measurement_var_m2ps4", "gd_n0_m3_prior", "models_dir",
            "manifest_sha256")
    info = {k: v for k, v in (rc.model if rc is not None else {}).items() if k not in drop}
    settings = getattr(reconstructor, "settings", None)
    if settings is not None:
        info["settings"] = dataclasses.asdict(settings)
    params = getattr(reconstructor, "vehicle_params", None)
    if params is not None:
        info["vehicle_parameters"] = params
    return info


def kalman_iri_calibration(responses: xr.Dataset, reconstructor,
                           level: float = KALMAN_SETTINGS.iri_level) -> dict:
    """The conformal calibration of ``kalman_selfcal``'s IRI interval on validation drives
    (:func:`roadpipe.estimators.kalman.conformal_iri_calibration`): the method's posterior
    interval (``reconstructor``, built without a calibration) on every drive of ``responses``
    (drives disjoint from every test set), against the IRI of its true front-wheel profile."""
    dx = uniform_spacing(responses["distance_m"].values)
    true, med, lo, hi = [], [], [], []
    for r, record in enumerate(drive_records(responses)):
        rc = pipeline.reconstruct_record(record, reconstructor.with_seed(r))
        true.append(iri(responses["road_front_m"].values[r], dx))
        med.append(rc.iri["iri_m_per_km"]), lo.append(rc.iri["low"]), hi.append(rc.iri["high"])
    return conformal_iri_calibration(true, med, lo, hi, level)


# ----------------------------------------------------------------------------- assessment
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
    comparison filters both profiles over that span with the same zero-phase filter. An
    estimate masked inside its span (NaN stretches) is scored over its finite runs of at
    least ``welch_nperseg`` samples: R and error over their samples (band-passed run by run),
    the IRI of estimate and truth over the same runs (:func:`roadpipe.physics.assess.iri_of_runs`),
    class and PSD by Welch over the runs (:func:`roadpipe.physics.assess.welch_psd_runs`);
    NaN metrics when no run is that long.
    """
    span = pipeline.finite_span(est)
    e, t = est[span], true[span]
    out = {"r_raw": np.nan, "error_raw_pct": np.nan, "r_band": np.nan, "error_band_pct": np.nan,
           "iri_est_m_per_km": np.nan, "iri_true_span_m_per_km": np.nan, "gd_n0_est_m3": np.nan,
           "class_est": "", "psd_est_m3": None}
    if e.size < max(64, assessment_cfg["welch_nperseg"]):
        return out
    if not np.isfinite(e).all():   # masked stretches: over the finite runs of >= nperseg
        nper = int(assessment_cfg["welch_nperseg"])
        runs = assess.finite_runs(e, nper)
        if not runs:
            return out
        t = np.asarray(t, dtype=float)
        keep = np.zeros(e.size, dtype=bool)
        for r in runs:
            keep[r] = True
        ee, tt = np.where(keep, e, np.nan), np.where(keep, t, np.nan)
        band = tuple(assessment_cfg["observable_band_m"])
        eb = np.concatenate([assess.bandpass(e[r], dx_m, band) for r in runs])
        tb = np.concatenate([assess.bandpass(t[r], dx_m, band) for r in runs])
        er, tr = e[keep], t[keep]
        n, psd = assess.welch_psd_runs(ee, dx_m, nperseg=nper)
        gd = assess.fit_gd_n0(n, psd, band_cpm=tuple(assessment_cfg["classify_band_cpm"]))
        out.update(
            r_raw=assess.pearson_r(er, tr), error_raw_pct=assess.error_percent(er, tr),
            r_band=assess.pearson_r(eb, tb), error_band_pct=assess.error_percent(eb, tb),
            iri_est_m_per_km=assess.iri_of_runs(ee, dx_m)["iri_m_per_km"],
            iri_true_span_m_per_km=assess.iri_of_runs(tt, dx_m)["iri_m_per_km"],
            gd_n0_est_m3=gd, class_est=assess.iso_class_of(gd), psd_est_m3=psd)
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
                    assessment_cfg: dict) -> xr.Dataset:
    """Metrics of every drive under every protocol, with two ways of choosing the class network.

    One function because every metric of one (protocol, selection, drive) cell is filled in the
    same pass over the reconstructions, and the dataset's layout is stated once.

    ``psd_consistency`` uses the accelerations only (:mod:`roadpipe.estimators.select`): the
    class the pipeline chose (``chosen_network``), as the command chooses it; ``oracle`` is
    the paper's choice (minimum error against the TRUE profile) and is labelled as such. The
    IRI of a method that reports its own (the Kalman route's posterior median,
    ``iri_reported_m_per_km``, ``class_reported``) is that IRI and class, as the command
    reports them; a drive the method
    refused (``refusal``) has no metrics (NaN).
    ``open_loop`` rows used the true profile in the network's feedback taps (the paper's
    protocol). Defects are found by the command's detector over the whole record and scored
    against the roads' ``defects_json`` (:func:`defect_metrics`), which the roads' own
    provenance describes.
    """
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
            made = {k: (rc[k].sel(protocol=protocol).values if k in rc else None)
                    for k in ("chosen_network", "iri_reported_m_per_km", "class_reported", "refusal")}
            for r in range(n_rec):
                if made["refusal"] is not None and made["refusal"][r]:
                    continue                 # refused as the command refuses it: no metrics
                estimates = {c: block.sel(network=c).isel(record=r).values for c in classes}
                honest, conf, _ = select.select_psd_consistency(estimates, dx, band_cpm, nperseg)
                if made["chosen_network"] is not None:
                    honest = str(made["chosen_network"][r])   # the pipeline's choice (the same rule)
                confidence[p_index, r] = conf
                chosen = {"psd_consistency": honest, "oracle": select.select_oracle(estimates, truth[r])}
                for s, sel in enumerate(selections):
                    est = estimates[chosen[sel]]
                    m = profile_metrics(est, truth[r], dx, assessment_cfg)
                    reported = (made["iri_reported_m_per_km"][r]
                                if made["iri_reported_m_per_km"] is not None else np.nan)
                    if np.isfinite(reported) and chosen[sel] == honest:
                        m["iri_est_m_per_km"] = float(reported)   # what the command reports
                        m["class_est"] = str(made["class_reported"][r]) or m["class_est"]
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
            {"assessment": assessment_cfg},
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
