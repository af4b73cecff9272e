"""The survey's model of its vehicle: calibration on a known road (a named vehicle: its
data sheet corrected, :func:`calibrate`) or from calibration drives (``vehicle: unknown``:
:func:`fit_calibration_model`), and the range model fitted for it (:func:`fit_range_model`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from roadpipe import io
from roadpipe.applications import calibrate as calibrate_cmd
from roadpipe.applications.survey import (ALIGNMENT_ROUNDS, MIN_UNKNOWN_CALIBRATION_DRIVES, NO_VEHICLE_ENTRY, UNKNOWN_VEHICLE, example_speed_span, save_range_model)
from roadpipe.estimators import selfcal
from roadpipe.io import sha256_file as _sha256_file
from roadpipe.physics import assess
from roadpipe.physics import formats
from roadpipe.reconstruction import logger
from roadpipe.reconstruction import readers
from roadpipe.reconstruction import reconstructors
from roadpipe.reconstruction import store
import os



def fit_range_model(responses, cfg: dict, models_dir, calibration: dict | None = None,
                    calibration_drives=()) -> Path:
    """RangeLinear on the training responses -> ``models_dir/range_linear/ALL.npz`` + manifest.

    ``calibration_drives``: ``(DriveRecord, target, info)`` of real drives over measured roads
    (:func:`calibration_training_drive`; config ``training.include_calibration_drives``),
    appended to the simulated drives, each one drive of the training set (the least squares
    weighs every station alike, so a 2 km calibration drive counts as much as four 500 m
    simulated ones). The model's metadata ``training_drives`` lists them (``calibration``:
    their ``info``) beside the count of simulated ones.

    ``calibration`` (the summary of :func:`calibrate`, whose vehicle file lies in
    ``models_dir/vehicle/calibrated.yaml``): the calibrated vehicle the training drives were
    simulated with is then listed in the manifest (:func:`register_calibrated_vehicle`) AFTER
    :func:`roadpipe.reconstruction.store.write_manifest`, which rewrites the manifest and would drop it.
    """
    recs = reconstructors.records_from_responses(responses, with_payload=True)
    targets = [responses["road_front_m"].values[r] for r in range(responses.sizes["record"])]
    n_sim = len(recs)
    for drive, target, _ in calibration_drives:
        recs.append(drive)
        targets.append(np.asarray(target, float))
    spec = dict(cfg["range_linear"])
    model, _ = reconstructors.RangeLinear.fit(recs, targets, **spec)
    vehicle = (f"{cfg['vehicle']} calibrated on the known road (vehicle/calibrated.yaml)"
               if calibration is not None else cfg["vehicle"])
    model.metadata.update(training_parameters=io.parameters_of(responses), spec=spec,
                          vehicle=vehicle,
                          training_drives={"simulated": n_sim,
                                           "calibration": [info for *_, info in calibration_drives]})
    path = save_range_model(model, models_dir, cfg["assessment"])
    if calibration is not None:
        register_calibrated_vehicle(models_dir, calibration)
    return path


def calibration_runs(cfg: dict) -> list[dict]:
    """The example's calibration runs over its known stretch, each ``{"speed_kmh": [knots],
    "payload_fraction", "noise_to_signal"}``: ``calibration.runs`` (several runs, their own
    speeds: ``vehicle: unknown``'s training drives, or a named vehicle's calibration runs,
    combined by :func:`calibrate`), or the one run at ``calibration.speed_kmh``.
    ``speed_kmh`` knots lie evenly spaced from the start to the end of the drive (stretch +
    run-out), the speed linear between them (one knot: constant); a run's ``payload_fraction``
    and ``noise_to_signal`` default to ``calibration``'s."""
    c = cfg["calibration"]
    runs = c.get("runs") or [{"speed_kmh": [float(c["speed_kmh"])]}]
    return [{"speed_kmh": [float(v) for v in np.atleast_1d(r["speed_kmh"])],
             "payload_fraction": float(r.get("payload_fraction", c["payload_fraction"])),
             "noise_to_signal": float(r.get("noise_to_signal", c["noise_to_signal"]))}
            for r in runs]


def calibrate(cfg: dict, nominal_params: dict, logger_path, profile_path, vehicle_path,
              summary_path=None, normalised_path=None, offsets_m=None) -> dict:
    """Calibrate the nominal vehicle on the calibration stretch -> the calibrated vehicle YAML.

    One function because one calibration run's checks, fit and provenance, whose order matters
    (refuse before anything is written).

    ``logger_path``/``profile_path``: one calibration run and its measured profile, or a list
    of each (several runs, same vehicle and load: other speeds, other days, other stretches).
    Each run is calibrated on its own as below (its own offset; refused as a whole when one
    run's factor sits on its bound), then the factors are combined by
    :func:`roadpipe.estimators.selfcal.combine_known_road_calibrations` (inverse-variance weighted mean,
    Birge-inflated standard errors; runs that disagree beyond their errors are warned) and the
    calibrated vehicle is made from the combination. ``normalised_path``: one path per run
    (a list for several; default beside ``vehicle_path``, numbered from the second run).
    ``offsets_m``: one per run, the run's start on its profile as known (a
    ``calibration_files`` entry's ``offset_m``; None: not known), or None for none known.

    The calibration logger file is read as every survey file is
    (:func:`roadpipe.reconstruction.logger.read_logger` with the config's ``logger`` block, then
    :meth:`~roadpipe.reconstruction.logger.LoggerRecord.to_csv` to ``normalised_path`` (default: beside
    ``vehicle_path``) and
    :func:`roadpipe.reconstruction.readers.read_record` with the speed per sample), the measured profile
    by :func:`roadpipe.io.read_csv_columns`; then, as ``roadpipe calibrate``
    (:func:`roadpipe.applications.calibrate.calibrate_command`):
    :func:`roadpipe.estimators.selfcal.calibrate_on_known_road` from ``nominal_params`` (the config's
    ``vehicle``) on the channels of ``range_linear.channels`` the record has, with the record's
    offset on the profile searched over the whole profile (about the run's known offset,
    within ``calibration.search_m``; its distance scale applied unless
    ``calibration.fit_scale`` is false) and refined within ``calibration.max_offset_m``; a
    factor on its bound refuses the calibration (InputError, nothing written, the poor-fit and
    weak-alignment warnings named first: :meth:`~roadpipe.estimators.selfcal.KnownRoadCalibration.refusal`)
    unless ``calibration.allow_bounds``; the calibrated vehicle
    (:meth:`~roadpipe.estimators.selfcal.KnownRoadCalibration.vehicle_parameters`: the calibration run's
    payload folded into the body, to be used at payload 0) is written by
    :func:`roadpipe.reconstruction.store.save_calibrated_vehicle` with its provenance. It is NOT registered
    in a manifest here: :func:`fit_range_model` writes the models directory's manifest and then
    registers it (:func:`roadpipe.reconstruction.store.write_manifest` rewrites the whole manifest).

    ``summary_path`` (JSON): the calibration's factors, standard errors, offset (and
    ``alignment``: how it was found, the coarse peak and its quality, the refined value;
    ``distance_scale``; ``poor_fit``), rms residuals
    (after the fit and with the nominal vehicle) [m/s^2] and relative to the record's rms,
    condition number, warnings and notes, plus the record's own warnings and the reader's notes
    (``reader_notes``) and what reading the profile converted (``profile_notes``);
    with several runs the top level holds the combination (``factors``, ``std_error``,
    ``combination``: chi2 per factor, ``warnings``: the combination's and every run's, prefixed)
    and ``runs`` each run's summary as one run's. Returns that summary.

    Factors: ``calibration.factors`` (default :data:`roadpipe.estimators.selfcal.KNOWN_ROAD_FACTORS`). The
    example holds the body's mass and fits the front unsprung mass instead of the payload (see
    config/survey.yaml): measured on its 2 km stretch (class B, 60 km/h, 2 % noise), rms residual
    0.0142 m/s^2 body / 0.382 m/s^2 front axle (3.46 % / 5.35 % of the record's rms; nominal
    vehicle 0.0595 / 1.245 m/s^2), no warning, condition number 8.9, largest |correlation| 0.92
    (front tyre stiffness / front unsprung mass), 2.2 s for the fit; the calibrated car is the true car times
    1.0875 (the scale of the held mass) within 1.92 % for every fitted quantity. The held set was
    chosen on validation data by ``bench/choose_on_validation.py`` (five other true cars, seeds
    9601-9605, on their own stretches, seeds 9611-9615): body held, refused on 0 of 5 cars,
    0.25 % rms parameter error; front unsprung mass held (payload fitted) refused on 2 of 5,
    rear unsprung mass held on 3 of 5; all three masses held 4.6 % (config/README.md).
    The calibrated vehicle's provenance names the held masses (:func:`held_masses`).
    """
    import hashlib

    def as_list(v):
        return [v] if v is None or isinstance(v, (str, os.PathLike)) else list(v)

    loggers, profiles = as_list(logger_path), as_list(profile_path)
    if len(loggers) != len(profiles) or not loggers:
        raise ValueError(f"calibrate: {len(loggers)} logger files and {len(profiles)} profiles; "
                         "give one profile per calibration run")
    default = Path(vehicle_path).with_name("calibration_normalised.csv")
    normalised = as_list(normalised_path)
    if normalised == [None]:
        normalised = [default.with_name(f"{default.stem}{'' if k == 0 else f'_{k}'}.csv")
                      for k in range(len(loggers))]
    if len(normalised) != len(loggers):
        raise ValueError(f"calibrate: {len(normalised)} normalised paths for {len(loggers)} runs")
    c = cfg["calibration"]
    runs, cals = [], []
    offsets = [None] * len(loggers) if offsets_m is None else list(offsets_m)
    if len(offsets) != len(loggers):
        raise ValueError(f"calibrate: {len(offsets)} offsets for {len(loggers)} runs")
    search = c.get("search_m")
    for lp, pp, npath, known in zip(loggers, profiles, normalised, offsets):
        npath = Path(npath)
        npath.parent.mkdir(parents=True, exist_ok=True)
        rec0, rec, channels = read_calibration_record(cfg, lp, npath)
        prof = read_measured_profile(pp, cfg.get("profile"))
        speed = rec.sample_speed_kmh if rec.sample_speed_kmh is not None else rec.speed_kmh
        popts = cfg.get("profile") or {}
        punits = popts.get("units") or {}
        prof_pos = formats.read_profile_positions(
            pp, columns=popts.get("columns"), distance_units=punits.get("distance", "auto"),
            elevation_units=punits.get("elevation", "auto"), options=PROFILE_OPTIONS)
        rec_pos = (calibrate_cmd.record_positions(npath, rec.distance_m.size, prof["notes"])
                   if prof_pos is not None else None)
        cal = selfcal.calibrate_on_known_road(
            prof["distance_m"], prof["elevation_m"], rec.channels, rec.distance_m, speed,
            nominal_params, factors=list(c.get("factors", selfcal.KNOWN_ROAD_FACTORS)),
            fit_offset=True, max_offset_m=float(c.get("max_offset_m", 5.0)),
            offset_m=None if known is None else float(known),
            align=search is None or float(search) > 0,
            search_m=None if search is None else float(search),
            fit_scale=bool(c.get("fit_scale", True)),
            fit_sensor_position=calibrate_cmd.estimate_sensor_position(
                c.get("estimate_sensor_position", "auto"), nominal_params, channels),
            fit_cog=bool(c.get("estimate_cog", False)),
            profile_positions=None if rec_pos is None else prof_pos, record_positions=rec_pos)
        refusal = cal.refusal()
        if refusal and not bool(c.get("allow_bounds", False)):
            raise io.InputError(f"{lp}: calibration refused: {refusal}; calibration.allow_bounds "
                                "writes it anyway")
        sha = {p: hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in (lp, pp)}
        runs.append({
            "record": str(lp), "record_sha256": sha[lp], "profile": str(pp),
            "profile_sha256": sha[pp],
            **{k: v for k, v in cal.as_dict().items() if k != "correlation"},
            "largest_abs_correlation": _largest_correlation(cal),
            "record_warnings": list(rec.warnings), "reader_notes": list(rec0.notes),
            "profile_notes": prof["notes"]})
        cals.append(cal)
    if len(cals) == 1:
        factors, std_error, combination = cals[0].factors, cals[0].std_error, None
        warnings = list(cals[0].warnings)
    else:
        combination = selfcal.combine_known_road_calibrations(cals)
        factors, std_error = combination.pop("factors"), combination.pop("std_error")
        warnings = combination.pop("warnings") + [f"run {k} ({Path(r['record']).name}): {w}"
                                                   for k, r in enumerate(runs)
                                                   for w in r["warnings"]]
    calibrated = selfcal.calibrated_parameters(nominal_params, factors)
    calibrated["name"] = f"{nominal_params.get('name', 'vehicle')}_calibrated"

    files = ("record", "record_sha256", "profile", "profile_sha256")
    fit = ("channels", "speed_kmh", "stretch_m", "factors", "std_error", "offset_m",
           "distance_scale", "alignment", "rms_residual", "relative_rms_residual",
           "sensor_position_m", "sensor_position_std_m", "cog_shift_m", "cog_shift_std_m")
    compact = {k: cal.alignment_summary() for k, cal in enumerate(cals)}

    def run_provenance(r, keys, k=0):
        return {("rms_residual_mps2" if key == "rms_residual" else key):
                (compact[k] if key == "alignment" else r[key]) for key in keys}

    command = "roadpipe.applications.survey_model.calibrate (workflow/Snakefile.survey, rule survey_calibrate)"
    nominal = {"nominal_vehicle": str(cfg["vehicle"])}
    if len(runs) == 1:   # the key order the single-run file has always had
        provenance = {"command": command, **run_provenance(runs[0], files), **nominal,
                      **run_provenance(runs[0], fit)}
    else:
        provenance = {"command": command, **nominal,
                      "runs": [run_provenance(r, files + fit, k) for k, r in enumerate(runs)],
                      "factors": factors, "std_error": std_error,
                      "combination": "inverse-variance weighted mean of the runs' factors "
                                     "(roadpipe.estimators.selfcal.combine_known_road_calibrations)"}
    provenance.update({
        "anchor": f"{held_masses(c.get('factors', selfcal.KNOWN_ROAD_FACTORS))} held at nominal "
                  "(the overall mass scale is not identifiable from accelerations)",
        "warnings": warnings})
    path = store.save_calibrated_vehicle(calibrated, vehicle_path, provenance)
    head = {"vehicle_file": str(path),
            "vehicle_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            "nominal_vehicle": str(cfg["vehicle"])}
    if len(runs) == 1:
        summary = {**head, **runs[0]}
    else:
        summary = {**head, "factors": factors, "std_error": std_error,
                   "combination": combination, "warnings": warnings, "runs": runs}
    if summary_path is not None:
        io.write_json(summary_path, summary)
    return summary


def held_masses(factors) -> str:
    """The masses a known-road calibration with ``factors`` keeps at their data-sheet values,
    in words (the body's is fitted through ``payload_fraction``, an axle's through
    ``[front_|rear_]unsprung_mass``), e.g. ``"sprung mass"``."""
    f = set(factors)
    held = [] if "payload_fraction" in f else ["sprung mass"]
    held += [f"{axle} unsprung mass" for axle in ("front", "rear")
             if not f & {f"{axle}_unsprung_mass", "unsprung_mass"}]
    return " and ".join(held) or "no mass"


def calibration_runs_of(summary: dict) -> list[dict]:
    """The runs of a :func:`calibrate` summary (``summary["runs"]``, or the summary itself for
    one run): each with ``record``, ``profile``, their hashes, ``offset_m``, residuals."""
    return list(summary.get("runs") or [summary])


def read_calibration_record(cfg: dict, logger_path, normalised_path):
    """The calibration logger file read as every survey file is: ``(logger record, distance
    record, channels)`` -- :func:`roadpipe.reconstruction.logger.read_logger` with the config's ``logger``
    block, :meth:`~roadpipe.reconstruction.logger.LoggerRecord.to_csv` to ``normalised_path``, then
    :func:`roadpipe.reconstruction.readers.read_record` (speed per sample) on the channels of
    ``range_linear.channels`` the file has (InputError, one line, when it has none)."""
    lg = cfg["logger"]
    rec0 = logger.read_logger(logger_path, lg["mapping"], accel_units=lg["accel_units"],
                              speed_units=lg["speed_units"], gravity=lg["gravity"])
    channels = [ch for ch in cfg["range_linear"]["channels"] if ch in rec0.channels]
    if not channels:
        raise io.InputError(f"{logger_path}: none of the channels {cfg['range_linear']['channels']} "
                            "to calibrate on")
    Path(normalised_path).parent.mkdir(parents=True, exist_ok=True)
    norm = rec0.to_csv(normalised_path)
    return rec0, readers.read_record(norm, channels, per_sample_speed=True), channels


#: How the survey config states a measured profile's columns and units (the messages of
#: :func:`roadpipe.physics.formats.read_csv_profile` name these keys).
PROFILE_OPTIONS = {"columns": "the survey config's profile.columns",
                   "distance": "the survey config's profile.units.distance",
                   "elevation": "the survey config's profile.units.elevation"}


def read_measured_profile(profile_path, options: dict | None = None) -> dict:
    """The calibration stretch's measured profile (CSV, ERD, OpenCRG, netCDF;
    :func:`roadpipe.physics.formats.read_profile`) as ``{"distance_m", "elevation_m"}``.

    ``options``: the survey config's ``profile`` block, ``{"columns": {"distance_m": ...,
    "elevation_m": ...}, "units": {"distance": ..., "elevation": ...}}`` (None or absent keys:
    roadpipe's column names, units ``auto``) for a profilometer's CSV
    (:func:`roadpipe.physics.formats.read_csv_profile`: a mapped column's unit is stated here
    or by its name, else refused). Unless the elevation unit is stated, refused when no road
    in metres is as rough (:func:`roadpipe.physics.formats.check_elevation_scale`: elevations
    in mm), as every command's profile is; a stated unit is trusted, as ``--elevation-units``
    is."""
    opts = options or {}
    units = opts.get("units") or {}
    elevation = units.get("elevation", "auto")
    ds = formats.read_profile(profile_path, allow_irregular=True, columns=opts.get("columns"),
                              distance_units=units.get("distance", "auto"),
                              elevation_units=elevation, unit_options=PROFILE_OPTIONS)
    if elevation in (None, "auto"):
        formats.check_elevation_scale(
            ds["elevation_m"].values, io.uniform_spacing(ds["distance_m"].values), profile_path,
            hint=f"State the unit: {PROFILE_OPTIONS['elevation']}: mm, or convert the profile "
                 "to metres.")
    notes = [f"{k}: {ds.attrs[k]}" for k in ("source_columns", "source_variables",
                                            "units_conversion", "resampling")
             if ds.attrs.get(k) and not str(ds.attrs[k]).startswith("none")]
    return {"distance_m": np.asarray(ds["distance_m"].values, float),
            "elevation_m": np.asarray(ds["elevation_m"].values, float), "notes": notes}


def calibration_grid(cfg: dict, logger_path, normalised_path, distance_scale: float = 1.0,
                     scale_origin_m: float = 0.0) -> tuple:
    """A calibration logger file on the ``road.dx_m`` grid, as
    :func:`calibration_training_drive` puts it there: ``(x, channels, speed_kmh, note,
    channel names)``; its distances ``x0 + s (x - x0)`` and speeds ``s v`` first
    (``s = distance_scale``, ``x0 = scale_origin_m``: a calibration's found scale)."""
    _, rec, channels = read_calibration_record(cfg, logger_path, normalised_path)
    dx = float(cfg["road"]["dx_m"])
    k, x0 = float(distance_scale), float(scale_origin_m)
    speed = k * (rec.sample_speed_kmh if rec.sample_speed_kmh is not None
                 else np.full(rec.distance_m.size, float(rec.speed_kmh)))
    dist = rec.distance_m if k == 1.0 else x0 + k * (rec.distance_m - x0)
    x, chans, note = readers.resample(dist, {**rec.channels, "speed_kmh": speed}, dx)
    v = np.maximum(chans.pop("speed_kmh"), 0.1)
    return x, chans, v, note, channels


def calibration_training_drive(cfg: dict, logger_path, profile_path, offset_m: float,
                               normalised_path, grid=None, distance_scale: float = 1.0,
                               scale_origin_m: float = 0.0):
    """The calibration drive as a TRAINING drive of the range model: ``(DriveRecord, target,
    info)``.

    The record is read as :func:`calibrate` reads it (:func:`read_calibration_record`) and put
    on the ``road.dx_m`` grid as ``roadpipe reconstruct`` puts every survey record on the
    model's grid (:func:`roadpipe.reconstruction.readers.resample`, the speed resampled with the
    accelerations; zero-phase anti-alias as the simulated training drives). Its target is the
    measured profile at the record's stations shifted by the calibration's fitted
    ``offset_m`` (the record's sample at x is the vehicle at x + offset_m of the profile's
    stationing; :func:`roadpipe.estimators.selfcal.calibrate_on_known_road`), linearly interpolated;
    stations whose shifted position lies outside the measured profile are dropped (the
    logger's run-out past the measured stretch). ``payload_fraction`` 0: the calibrated
    vehicle has the calibration run's payload folded into its body (it is used at payload 0).
    A speed at or below 0 on the grid (a stop, the spline's undershoot beside it) is raised to
    0.1 km/h (a DriveRecord needs a speed > 0; the range model's speed basis sees the stop as
    its slowest speed). ``grid``: the record already read (:func:`calibration_grid`), to
    retarget it at another offset without reading the file again. ``distance_scale`` and
    ``scale_origin_m``: the calibration's (:class:`roadpipe.estimators.selfcal.KnownRoadCalibration`):
    the record's sample at x is at ``x + offset_m + (distance_scale - 1) (x - scale_origin_m)``
    of the profile, and its speed is ``distance_scale`` times the logged one; the record's
    distances and speeds are corrected so before it goes on the grid (a training drive's
    wavelengths are the road's; ignored with ``grid``)."""
    x, chans, v, note, channels = grid or calibration_grid(cfg, logger_path, normalised_path,
                                                          distance_scale, scale_origin_m)
    prof = read_measured_profile(profile_path, cfg.get("profile"))
    pos = x + float(offset_m)
    px, pz = prof["distance_m"], prof["elevation_m"]
    keep = (pos >= px[0] - 1e-9) & (pos <= px[-1] + 1e-9)
    if keep.sum() < 2:
        raise io.InputError(f"{logger_path}: the record does not overlap the measured profile "
                            f"{profile_path} (offset {offset_m:+.3f} m)")
    target = np.interp(pos[keep], px, pz)
    drive = readers.DriveRecord(x[keep], {c: chans[c][keep] for c in channels}, v[keep],
                                       payload_fraction=0.0)
    info = {"logger": str(logger_path), "profile": str(profile_path),
            "offset_m": float(offset_m), "distance_scale": float(distance_scale),
            "stations": int(keep.sum()),
            "length_m": float(x[keep][-1] - x[keep][0]),
            "speed_kmh": [float(v[keep].min()), float(v[keep].max())],
            "resample_note": note}
    return drive, target, info


def _largest_correlation(cal) -> dict | None:
    """The most correlated pair of a calibration's estimates (NaN entries skipped)."""
    corr = np.asarray(cal.correlation, dtype=float)
    best = None
    for i in range(corr.shape[0]):
        for j in range(i + 1, corr.shape[1]):
            if np.isfinite(corr[i, j]) and (best is None or abs(corr[i, j]) > abs(best[2])):
                best = (cal.parameters[i], cal.parameters[j], float(corr[i, j]))
    return None if best is None else {"pair": [best[0], best[1]], "correlation": best[2]}


def register_calibrated_vehicle(models_dir, calibration: dict) -> dict:
    """List the calibrated vehicle in ``<models_dir>/MANIFEST.json`` (after
    :func:`roadpipe.reconstruction.store.write_manifest`, which rewrites it):
    :func:`roadpipe.reconstruction.store.register_vehicle` with the calibration's nominal vehicle, record and
    profile hashes, factors, standard errors, offset and relative residuals, as ``roadpipe
    calibrate`` lists them (several runs: each run's under ``runs``); ``roadpipe reconstruct
    --method kalman --models <dir>`` then starts from it
    (:func:`roadpipe.reconstruction.store.kalman_vehicle`)."""

    path = Path(models_dir, store.CALIBRATED_VEHICLE_FILE)
    info = {k: calibration[k] for k in ("nominal_vehicle", "factors", "std_error")}
    runs = calibration_runs_of(calibration)
    per_run = ("record_sha256", "profile_sha256", "offset_m", "relative_rms_residual")
    if "runs" in calibration:   # several runs: each its own record, offset and residuals
        info["runs"] = [{k: r[k] for k in per_run} for r in runs]
    else:
        info.update({k: calibration[k] for k in per_run})
    return store.register_vehicle(models_dir, path, info=info)


def is_unknown_vehicle(cfg: dict) -> bool:
    return str(cfg["vehicle"]) == UNKNOWN_VEHICLE


def calibration_speed_span(cfg: dict) -> tuple[float, float]:
    """Lowest and highest speed [km/h] of the example's calibration runs
    (:func:`calibration_runs`; piecewise linear, so the extremes are knots)."""
    v = [k for r in calibration_runs(cfg) for k in r["speed_kmh"]]
    return float(min(v)), float(max(v))


def check_calibration_set(cfg: dict) -> None:
    """Refuse, when the workflow starts (ValueError, one line), a calibration set the vehicle
    choice cannot use.

    ``vehicle: unknown``: at least :data:`MIN_UNKNOWN_CALIBRATION_DRIVES` calibration drives
    (``calibration_files`` entries, or the example's ``calibration.runs``); no
    ``range_linear.payload_basis`` (it is fitted on each training drive's known payload, which
    only a vehicle model's simulated drives have); and, for the example, every survey file's
    speed within the calibration runs' span (:func:`example_speed_span`,
    :func:`calibration_speed_span`). A user's survey files are checked drive by drive when they
    are reconstructed: a speed outside the calibration drives' range is refused, or clipped with
    a warning under ``allow_extrapolation`` (:func:`roadpipe.reconstruction.methods.check_speed_range`).
    A named vehicle: any number of calibration drives (each calibrated on its own, the factors
    combined as one vehicle at one load: :func:`calibrate`), so the example's
    ``calibration.runs`` (when used: no ``calibration_files``) must share one
    ``payload_fraction`` (a user's files are the user's to drive at one load; runs that
    disagree are warned in the calibration's summary)."""
    if not is_unknown_vehicle(cfg):
        if cfg.get("calibration_files") is None and (cfg.get("calibration") or {}).get("runs"):
            loads = sorted({r["payload_fraction"] for r in calibration_runs(cfg)})
            if len(loads) > 1:
                raise ValueError(
                    f"survey config: calibration.runs: with a vehicle parameter file the runs "
                    f"are combined as one vehicle at one load, but their payload_fraction "
                    f"differ ({', '.join(f'{p:g}' for p in loads)}); drive them at one load")
        return
    own = cfg.get("calibration_files")
    n = len(own) if own is not None else len(calibration_runs(cfg))
    if n < MIN_UNKNOWN_CALIBRATION_DRIVES:
        where = "calibration_files has" if own is not None else "the example's calibration.runs gives"
        raise ValueError(
            f"survey config: vehicle: unknown trains the range model on the calibration drives "
            f"alone and needs at least {MIN_UNKNOWN_CALIBRATION_DRIVES} ({where} {n}), over "
            "measured stretches at speeds spanning the survey's (every survey speed must lie "
            "within the calibration drives' range); add drives or name a vehicle parameter file")
    if cfg["range_linear"].get("payload_basis", False):
        raise ValueError("survey config: vehicle: unknown: range_linear.payload_basis needs every "
                         "training drive's payload, which only simulated drives of a vehicle "
                         "model have; set it false")
    if own is None and cfg.get("survey_files") is None:   # the example's files and runs
        lo, hi = calibration_speed_span(cfg)
        slo, shi = example_speed_span(cfg)
        if slo < lo - 1e-9 or shi > hi + 1e-9:
            raise ValueError(f"survey config: vehicle: unknown: the example's survey files drive "
                             f"at {slo:.3g}-{shi:.3g} km/h, outside the calibration.runs' "
                             f"{lo:.3g}-{hi:.3g} km/h; widen the runs' speeds")


def user_calibration_set(cfg: dict) -> list[dict] | None:
    """The user's calibration drives (config ``calibration_files``, every entry ``{logger,
    profile}`` with an optional ``offset_m``, the log's start on the profile as known) or
    ``None`` (the example's simulated runs: :func:`example_calibration_set`); missing files are
    refused (one line, ValueError). The count is :func:`check_calibration_set`'s."""
    entries = cfg.get("calibration_files")
    if entries is None:
        return None
    out = [{**{k: str(e[k]) for k in ("logger", "profile")},
            **({"offset_m": float(e["offset_m"])} if e.get("offset_m") is not None else {})}
           for e in entries]
    for e in out:
        for k in ("logger", "profile"):
            path = e[k]
            if not Path(path).is_file():
                raise ValueError(f"survey config: calibration_files {k} {path!r} is not a file"
                                 + _relative_to_cwd(path))
    return out


def _relative_to_cwd(path) -> str:
    """`` (relative paths are from the working directory <cwd>)`` for a relative path: where
    snakemake looked for it (the directory it runs in, or --directory)."""
    return "" if Path(path).is_absolute() else (
        f" (relative paths are from the working directory {Path.cwd()})")


def _uniform_profile(profile_path, dx: float, options=None) -> tuple[np.ndarray, np.ndarray]:
    prof = read_measured_profile(profile_path, options)
    px = np.arange(prof["distance_m"][0], prof["distance_m"][-1] + 1e-9, dx)
    return px, np.interp(px, prof["distance_m"], prof["elevation_m"])


def profile_lag_m(estimate, distance_m, profile_x, profile_z, dx: float, band_m,
                  max_offset_m: float) -> tuple[float, float]:
    """The shift d [m] within +-``max_offset_m`` that best lines a reconstruction up with a
    measured profile: ``(d, band R at d)``, the estimate at x matching the profile at x + d.

    Both band-passed to ``band_m`` (the observable waveband); the band R is evaluated every
    dx/5 over the stations whose shifted positions stay inside the profile for every d, and its
    peak refined by a parabola through the three best points."""
    z = np.asarray(estimate, float)
    x = np.asarray(distance_m, float)
    ok = np.isfinite(z)
    x, z = x[ok], z[ok]
    zb = assess.bandpass(z, dx, band_m)
    pb = assess.bandpass(profile_z, dx, band_m)
    inside = (x - max_offset_m >= profile_x[0]) & (x + max_offset_m <= profile_x[-1])
    step = dx / 5.0
    d = np.arange(-max_offset_m, max_offset_m + step / 2, step)
    r = np.array([assess.pearson_r(zb[inside], np.interp(x[inside] + di, profile_x, pb))
                  for di in d])
    k = int(np.nanargmax(r))
    best = float(d[k])
    if 0 < k < d.size - 1:
        den = r[k - 1] - 2 * r[k] + r[k + 1]
        if den < 0:
            best += float(0.5 * step * (r[k - 1] - r[k + 1]) / den)
    return best, float(r[k])


def _held_out_check(model, drive, target, dx: float, cfg: dict) -> dict:
    """Band R and per-segment IRI error of ``model`` on a drive it was not trained on."""
    z = np.asarray(model.reconstruct(drive), float)
    ok = np.isfinite(z)
    z, t = z[ok], np.asarray(target, float)[ok]
    band = tuple(cfg["assessment"]["observable_band_m"])
    seg = float(cfg["segment_m"])
    est = np.asarray(assess.iri(z, dx, segment_m=seg)["segments_iri_m_per_km"], float)
    tru = np.asarray(assess.iri(t, dx, segment_m=seg)["segments_iri_m_per_km"], float)
    err = 100.0 * (est - tru) / tru
    return {"band_r": assess.pearson_r(assess.bandpass(z, dx, band), assess.bandpass(t, dx, band)),
            "iri_error_percent": [float(e) for e in err],
            "median_abs_iri_error_percent": float(np.median(np.abs(err))),
            "p90_abs_iri_error_percent": float(np.percentile(np.abs(err), 90))}


def fit_calibration_model(cfg: dict, calibration_set, models_dir, summary_path=None,
                          workdir=None) -> dict:
    """``vehicle: unknown``: the range model trained on the calibration drives alone.

    One function because the leave-one-out alignment rounds and the final fit share the drives'
    grids and offsets.

    No vehicle model, so no model-based calibration and no simulated drives: each calibration
    drive (``calibration_set``: ``[{logger, profile}]``) becomes one training drive as
    :func:`calibration_training_drive` makes one (the record on the ``road.dx_m`` grid, its
    target the measured profile at the record's stations + the drive's offset), and one
    :class:`roadpipe.reconstruction.reconstructors.RangeLinear` (config ``range_linear``, without the payload
    basis) is fitted on all of them -> ``models_dir/range_linear/ALL.npz`` + ``MANIFEST.json``,
    whose ``vehicle`` entry says there is no vehicle model (:data:`NO_VEHICLE_ENTRY`; ``roadpipe
    reconstruct --method kalman --models`` then asks for ``--vehicle``). Its trained speed range
    is the drives' (per sample): a survey drive outside it is refused or clipped
    (:func:`roadpipe.reconstruction.methods.check_speed_range`).

    Offsets. Without a vehicle model the along-road misregistration of a record and its profile
    cannot be fitted as :func:`calibrate` fits it; it is fitted from the data instead, leave one
    out: for each drive a model is trained on the OTHER drives, reconstructs the drive, and the
    shift that best lines that reconstruction up with the drive's profile
    (:func:`profile_lag_m`, within +-``calibration.max_offset_m``) moves its offset (by
    (n - 1) / n of its lag less the mean lag: the held-out model carries the mean
    misregistration of the drives it was trained on); repeated
    (at most :data:`ALIGNMENT_ROUNDS` rounds) until no offset moves by more than dx/4, and the
    offsets of the round with the highest median held-out band R are kept (a lag measured with
    a poor held-out model is noise; offsets 0 stay unless moving them helps; an entry's
    ``offset_m``, its start on the profile as known, is where its offset starts and what the
    offset moves from). Only offsets RELATIVE to the
    other drives are identifiable (a shift common to all is absorbed by the model's taps: the
    reconstruction is then on the record's own stationing, as every survey record is), so the
    offsets keep a zero mean; a drive's offset is absolute only as far as its
    record's stationing is. The same held-out models give the truth-free check the summary
    reports, per drive and pooled: band R and |IRI error| per ``segment_m`` segment of each
    drive reconstructed by the model of the others (a model trained on one drive fewer than the
    one saved, so a slightly pessimistic estimate of the saved model on a new drive of the
    same kind).

    Raises ValueError (one line) with fewer than :data:`MIN_UNKNOWN_CALIBRATION_DRIVES` drives.
    Returns the summary (``summary_path``: JSON).
    """
    import tempfile

    entries = list(calibration_set)
    if len(entries) < MIN_UNKNOWN_CALIBRATION_DRIVES:
        raise ValueError(f"vehicle: unknown needs at least {MIN_UNKNOWN_CALIBRATION_DRIVES} "
                         f"calibration drives; got {len(entries)}")
    spec = {**cfg["range_linear"], "payload_basis": False}
    dx = float(cfg["road"]["dx_m"])
    band = tuple(cfg["assessment"]["observable_band_m"])
    max_off = float(cfg["calibration"].get("max_offset_m", 5.0))
    tmp = None
    if workdir is None:
        tmp = tempfile.TemporaryDirectory()
        workdir = tmp.name
    profiles = [_uniform_profile(e["profile"], dx, cfg.get("profile")) for e in entries]
    grids = [calibration_grid(cfg, e["logger"], Path(workdir, f"calibration_{k:02d}.csv"))
             for k, e in enumerate(entries)]

    # an entry's offset_m (its start on the profile, as known) is where its offset starts
    base = np.array([float(e.get("offset_m") or 0.0) for e in entries])

    def training_set(offsets):
        return [calibration_training_drive(cfg, e["logger"], e["profile"], b + off, None, grid=g)
                for e, b, off, g in zip(entries, base, offsets, grids)]

    def leave_one_out(drives):
        out = []
        for k, (drive, target, _) in enumerate(drives):
            others = [d for j, d in enumerate(drives) if j != k]
            model, _ = reconstructors.RangeLinear.fit([d[0] for d in others],
                                                       [d[1] for d in others], **spec)
            z = model.reconstruct(drive)
            lag, _ = profile_lag_m(z, drive.distance_m + base[k] + offsets[k], *profiles[k], dx,
                                   band, max_off)
            out.append({**_held_out_check(model, drive, target, dx, cfg), "lag_m": lag})
        return out

    offsets = np.zeros(len(entries))
    rounds, best = [], None
    for _ in range(ALIGNMENT_ROUNDS):
        drives = training_set(offsets)
        checks = leave_one_out(drives)
        lags = np.array([c["lag_m"] for c in checks])
        r_med = float(np.median([c["band_r"] for c in checks]))
        rounds.append({"offsets_m": (base + offsets).tolist(), "held_out_lags_m": lags.tolist(),
                       "median_band_r": r_med})
        if best is None or r_med > best[0]:
            best = (r_med, offsets.copy(), drives, checks)
        # a held-out model carries the mean misregistration of the drives it was trained on:
        # lag_k = d_k - mean_{j != k} d_j, so with sum d = 0, d_k = (n - 1) / n (lag_k - mean lag)
        n = len(entries)
        step = (n - 1) / n * (lags - lags.mean())
        if np.max(np.abs(step)) <= dx / 4:
            break
        offsets = np.clip(offsets + step, -max_off, max_off)
    _, offsets, drives, checks = best
    model, _ = reconstructors.RangeLinear.fit([d[0] for d in drives], [d[1] for d in drives],
                                               **spec)
    model.metadata.update(spec=spec, vehicle="unknown (no vehicle model: trained on the "
                                             "calibration drives alone)",
                          training_drives={"simulated": 0,
                                           "calibration": [info for *_, info in drives]})
    save_range_model(model, models_dir, cfg["assessment"])
    mark_no_vehicle(models_dir)
    if tmp is not None:
        tmp.cleanup()
    errs = np.abs([e for c in checks for e in c["iri_error_percent"]])
    summary = {
        "vehicle": UNKNOWN_VEHICLE,
        "method": "range model trained on the calibration drives alone (no vehicle model, no "
                  "simulated drives); offsets and check leave one out",
        "drives": [{"logger": e["logger"], "profile": e["profile"],
                    "logger_sha256": _sha256_file(e["logger"]),
                    "profile_sha256": _sha256_file(e["profile"]),
                    "offset_m": float(b + off), "length_m": info["length_m"],
                    "speed_kmh": info["speed_kmh"],
                    "held_out": {k: v for k, v in c.items() if k != "iri_error_percent"}}
                   for e, b, off, (*_, info), c in zip(entries, base, offsets, drives, checks)],
        "trained_speed_range_kmh": list(model.speed_range_kmh),
        "held_out": {"median_band_r": float(np.median([c["band_r"] for c in checks])),
                     "min_band_r": float(np.min([c["band_r"] for c in checks])),
                     "segments": int(errs.size),
                     "median_abs_iri_error_percent": float(np.median(errs)),
                     "p90_abs_iri_error_percent": float(np.percentile(errs, 90))},
        "alignment_rounds": rounds,
    }
    if summary_path is not None:
        io.write_json(summary_path, summary)
    return summary


def mark_no_vehicle(models_dir) -> dict:
    """Set ``<models_dir>/MANIFEST.json``'s ``vehicle`` to :data:`NO_VEHICLE_ENTRY` (after
    :func:`roadpipe.reconstruction.store.write_manifest`, which rewrites the manifest)."""
    manifest = store.read_manifest(models_dir)
    manifest["vehicle"] = dict(NO_VEHICLE_ENTRY)
    io.write_json(Path(models_dir, "MANIFEST.json"), manifest)
    return manifest
