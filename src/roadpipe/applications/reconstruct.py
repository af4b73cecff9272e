"""``roadpipe reconstruct``: a user's own acceleration record in; road profile, ISO class,
IRI out. Reads the record (:mod:`roadpipe.reconstruction.readers`), runs the pipeline
(:mod:`roadpipe.reconstruction.pipeline`), writes the outputs
(:mod:`roadpipe.applications.outputs`); one file or a batch.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
import numpy as np
from roadpipe.applications.outputs import write_outputs
from roadpipe.reconstruction.methods import DEFAULT_METHOD, DEFAULT_PROTOCOLS, DEFAULT_SAMPLES, IRI_LEVEL, KALMAN_CHANNELS, KALMAN_DX_M, KALMAN_MIN_SPEED_KMH, MIN_SELFCAL_SEGMENTS, MODEL_FREE_FAMILIES, NOISE_FLOOR, RANGE_FAMILIES, ROUTES, _check_offsets, _models_at, check_speed_range, check_units, kalman_measurement_variance, reconstruct_all
from roadpipe.reconstruction.pipeline import _finite_span, assess_profile
from roadpipe.reconstruction.readers import _record_names, _sensor_delay, read_record, record_from_logger, resample
from roadpipe.reconstruction.store import ASSESSMENT_DEFAULTS, KALMAN_IRI_CALIBRATION, cached_model_set, kalman_iri_calibration_of, kalman_vehicle


def run_kalman(input_path, out_dir, *, protocol="kalman_selfcal", speed_kmh=None,
               models_dir="results/models", vehicle=None, segment_m=20.0,
               sensor_delay_s=0.0, samples=DEFAULT_SAMPLES, seed=0, progress=None,
               profile_format="csv", figures: bool = True, record=None,
               profile_out: dict | None = None, netcdf: bool = True) -> dict:
    """``roadpipe reconstruct --method kalman``: model-based, no trained models.

    1. :func:`read_record` (channels: those of :data:`KALMAN_CHANNELS` in the record) and
       :func:`resample` onto :data:`KALMAN_DX_M` with the speed per station, as the other
       routes; a station slower than :data:`KALMAN_MIN_SPEED_KMH` (a stop) is refused.
    2. The vehicle (:func:`kalman_vehicle`).
    3. ``kalman_selfcal``: :func:`roadpipe.estimators.selfcal.self_calibrate` on the record (payload,
       suspension stiffness/damping and tyre stiffness factors, road level and waviness, noise
       per channel); an estimate on its bound or not identifiable is a warning in
       summary.json. ``kalman`` (``--no-selfcal``): the vehicle as it is, noise
       :data:`NOISE_FLOOR` x each channel's rms.
    4. :class:`roadpipe.estimators.kalman.KalmanSmoother` with the (calibrated) vehicle at the speed per
       station, measurement noise :func:`kalman_measurement_variance`, road level
       moment-matched to the record (the prior is ISO w = 2; the calibration's Gd(n0) and
       waviness are reported, not imposed: with w != 2 a fixed Gd(n0) would mis-scale the
       prior in the band the accelerations carry); the smoothed mean and standard deviation.
    5. ``samples`` posterior draws (seeded), IRI 90 % interval overall and per segment
       (:func:`roadpipe.estimators.kalman.iri_interval`) and ISO class probabilities
       (:func:`roadpipe.estimators.kalman.class_probabilities`). The reported IRI and class are those of
       the draws (median, most probable class): the mean profile is shrunk where the data say
       little (DESIGN "Shrinkage"); the mean's own values are in ``mean_profile``.
    """
    import time

    from roadpipe import io
    from roadpipe.estimators import kalman, selfcal

    say = progress or (lambda msg: None)
    samples = int(samples)
    if samples < 2:
        raise io.InputError(f"--samples must be >= 2, got {samples}")
    input_path = Path(input_path)
    names = _record_names(input_path) if record is None else list(record.channels)
    chans_used = [c for c in KALMAN_CHANNELS if c in names]
    if not chans_used:
        raise io.InputError(f"{input_path}: no acceleration column the Kalman route uses: need "
                            f"{' and/or '.join(KALMAN_CHANNELS)}; found {', '.join(names) or 'none'}")
    params, payload0, vinfo, warnings = kalman_vehicle(vehicle, models_dir)
    conformal = kalman_iri_calibration_of(models_dir) if protocol == "kalman_selfcal" else None
    say(f"reading {input_path} ({', '.join(chans_used)})")
    rec = (read_record(input_path, chans_used, speed_kmh, sensor_delay_s, per_sample_speed=True)
           if record is None else
           record_from_logger(record, chans_used, speed_kmh, sensor_delay_s, per_sample_speed=True))
    warnings += list(rec.warnings)
    v_rec = np.asarray(rec.sample_speed_kmh, dtype=float)
    slow = v_rec < KALMAN_MIN_SPEED_KMH
    if slow.any():   # before resampling, which merges a stop into one station between others
        i = int(np.argmax(slow))
        raise io.InputError(
            f"{input_path}: the speed is {v_rec[i]:.3g} km/h at sample {i} ({rec.distance_m[i]:.6g} m; "
            f"{int(slow.sum())} sample(s) below {KALMAN_MIN_SPEED_KMH:g} km/h: a stop); the "
            "time-domain model needs the vehicle moving: cut the record there")
    dx = KALMAN_DX_M
    x, chans, note = resample(rec.distance_m, {**rec.channels, "speed_kmh": rec.sample_speed_kmh}, dx)
    v_grid = np.maximum(chans.pop("speed_kmh"), 0.0)
    if note:
        warnings.append(note)
    need_m = MIN_SELFCAL_SEGMENTS * selfcal.SEGMENT_M
    if (x.size - 1) * dx < need_m - 1e-9 or x.size < MIN_SELFCAL_SEGMENTS * round(selfcal.SEGMENT_M / dx):
        raise io.InputError(
            f"{input_path}: record is {(x.size - 1) * dx:g} m; the Kalman route needs at least "
            f"{need_m:g} m ({MIN_SELFCAL_SEGMENTS} segments of {selfcal.SEGMENT_M:g} m) to "
            "identify the vehicle and the road level")
    slow = v_grid < KALMAN_MIN_SPEED_KMH
    if slow.any():
        i = int(np.argmax(slow))
        raise io.InputError(
            f"{input_path}: the speed is {v_grid[i]:.3g} km/h at {x[i]:.6g} m ({int(slow.sum())} "
            f"station(s) below {KALMAN_MIN_SPEED_KMH:g} km/h: a stop); the time-domain model "
            "needs the vehicle moving: cut the record there")
    _check_offsets(chans)
    u = np.column_stack([chans[c] for c in chans_used])
    band = tuple(ASSESSMENT_DEFAULTS["classify_band_cpm"])
    nperseg = int(ASSESSMENT_DEFAULTS["welch_nperseg"])
    assessment = dict(ASSESSMENT_DEFAULTS)
    if protocol == "kalman_selfcal":
        say(f"self-calibrating {vinfo['name']} on the record ({', '.join(chans_used)})")
        try:
            cal = selfcal.self_calibrate(u, v_grid, dx, params, chans_used)
        except ValueError as exc:
            raise io.InputError(f"self-calibration: {str(exc).splitlines()[0]}") from None
        payload = cal.payload_fraction
        used_params = cal.vehicle_parameters(params)
        Rd, notes = kalman_measurement_variance(cal.noise_psd, chans, v_grid, dx)
        warnings += [f"self-calibration: {w}" for w in cal.warnings]
        calibration = {
            "method": "roadpipe.estimators.selfcal.self_calibrate (Whittle likelihood)",
            "factors": cal.factors, "std_error": cal.std_error,
            "road": {"gd_n0_m3": cal.gd_n0_m3, "waviness": cal.waviness},
            "noise_psd_per_hz": cal.noise_psd, "nll": cal.nll,
            "evaluations": cal.evaluations, "seconds": cal.seconds,
            "seconds_per_evaluation": cal.seconds_per_evaluation, "warnings": cal.warnings,
            "bounds": {p: list(selfcal.factor_bounds(p)) for p in selfcal.PARAMETERS},
            "segment_m": selfcal.SEGMENT_M, "noise_floor_notes": notes}
        say(f"payload {payload:.3f} GVW, {cal.evaluations} likelihood evaluations in "
            f"{cal.seconds:.1f} s")
    else:
        payload, used_params, notes = payload0, params, []
        Rd = [(NOISE_FLOOR * float(np.std(chans[c]))) ** 2 for c in chans_used]
        calibration = None
    say("smoothing (Kalman/RTS at the speed of every station)")
    t0 = time.perf_counter()
    try:
        ks = kalman.KalmanSmoother(used_params, payload_fraction=payload, channels=chans_used,
                                   measurement_var_m2ps4=Rd, antialias="zero_phase")
        mean, std = ks.predict(u, v_grid, dx, return_std=True)
        info = dict(ks.last_info)
        say(f"drawing {samples} profiles from the posterior")
        draws = ks.posterior_samples(u, v_grid, dx, samples, seed=seed)
    except ValueError as exc:
        raise io.InputError(f"Kalman smoother: {str(exc).splitlines()[0]}") from None
    smooth_s = time.perf_counter() - t0
    say("assessing")
    result = assess_profile(x, mean, dx, segment_m, assessment)
    iv = kalman.iri_interval(draws, dx, segment_m=segment_m, level=IRI_LEVEL)
    probs = kalman.class_probabilities(draws, dx, band_cpm=band, nperseg=nperseg)
    most = max(probs, key=lambda c: probs[c])
    seg_ends = [float(x[0] + e) for e in iv["segment_end_m"]]
    interval = {"median": iv["iri_m_per_km"], "low": iv["iri_low_m_per_km"],
                "high": iv["iri_high_m_per_km"], "level": IRI_LEVEL, "n_samples": samples,
                "kind": "posterior (the smoother's draws; model error not included)"}
    if conformal is not None:
        lo_c, hi_c = kalman.calibrated_iri_interval(iv["iri_m_per_km"], iv["iri_low_m_per_km"],
                                                    iv["iri_high_m_per_km"], conformal)
        interval.update(low=lo_c, high=hi_c, posterior_low=iv["iri_low_m_per_km"],
                        posterior_high=iv["iri_high_m_per_km"],
                        kind=(f"posterior widened by x{conformal['widening_factor']:.4g} (conformal, "
                              f"{conformal['n_drives']} validation drives: {KALMAN_IRI_CALIBRATION}); "
                              "the segments' intervals are the posterior's"),
                        calibration={k: conformal[k] for k in ("method", "level", "n_drives",
                                                               "widening_factor", "guaranteed")})
    elif protocol == "kalman_selfcal":
        warnings.append(f"no {KALMAN_IRI_CALIBRATION} in {models_dir}: the IRI interval is the "
                        "posterior's alone, which does not include the vehicle model's error "
                        "(too narrow; `make all` writes the calibration)")
    segments = [{"end_m": e, "median": float(m), "low": float(lo), "high": float(hi)}
                for e, m, lo, hi in zip(seg_ends, iv["segments_iri_m_per_km"],
                                        iv["segments_low_m_per_km"], iv["segments_high_m_per_km"])]
    mean_profile = {"iso_class": result["iso_class"], "gd_n0_m3": result["gd_n0_m3"],
                    "iri_m_per_km": result["iri_m_per_km"],
                    "segments_iri_m_per_km": result["segments_iri_m_per_km"]}
    # the figures: IRI of the draws per segment; the PSD figure keeps the mean's fit and class
    result.update(iri_m_per_km=iv["iri_m_per_km"],
                  segments_iri_m_per_km=[float(v) for v in iv["segments_iri_m_per_km"]],
                  segment_end_m=seg_ends)
    speed_info = {"per_sample": True, "min_kmh": float(v_grid.min()),
                  "max_kmh": float(v_grid.max()), "mean_kmh": float(v_grid.mean())}
    summary = {
        "iso_class": most,
        "gd_n0_m3": result["gd_n0_m3"],
        "iri_m_per_km": iv["iri_m_per_km"],
        "iri_interval_m_per_km": interval,
        "segments_iri_m_per_km": result["segments_iri_m_per_km"],
        "segments_iri_interval_m_per_km": segments,
        "segment_end_m": seg_ends,
        "segment_m": float(segment_m),
        "class_probabilities": probs,
        "mean_profile": mean_profile,
        "protocol": protocol,
        "method": "kalman",
        "model": {
            "family": "kalman", "class": None, "speeds_kmh": [], "files": [],
            "models_dir": str(models_dir), "manifest_sha256": vinfo.get("manifest_sha256", ""),
            "vehicle": vinfo, "payload_fraction": payload,
            "nominal_payload_fraction": payload0,
            "channels": chans_used, "antialias": "zero_phase",
            "measurement_var_m2ps4": dict(zip(chans_used, map(float, Rd))),
            "gd_n0_m3_prior": info.get("gd_n0_m3"), "road_prior": "ISO 8608 w = 2, "
            "moment-matched level, corner 1/(200 m) (roadpipe.estimators.kalman)",
            "smoothing_seconds": smooth_s, "seed": seed,
        },
        "calibration": calibration,
        "selection": {"method": "none: model-based (Kalman/RTS smoother)", "class": most,
                      "confidence": None, "distances": {}},
        "speed_kmh": rec.speed_kmh,
        "speed": speed_info,
        "samples": int(x.size),
        "dx_m": dx,
        "reconstructed_span_m": [float(x[0]), float(x[-1])],
        "channels": chans_used,
        "resampling": note,
        "defects": result["defects"],
        "defect_detector": None,
        "assessment": assessment,
        "source": rec.source,
        "warnings": warnings,
    }
    from roadpipe.physics import defects

    summary["defect_detector"] = {"function": "roadpipe.physics.defects.detect_depressions (on the mean)",
                                  "highpass_m": defects.HIGHPASS_M,
                                  "k_robust_rms": defects.K_ROBUST_RMS,
                                  "max_width_m": defects.MAX_WIDTH_M}
    if profile_out is not None:
        profile_out.update(distance_m=x, elevation_m=mean, speed_kmh=v_grid)
    say(f"writing {out_dir}/")
    write_outputs(out_dir, x, mean, result, summary, speed_kmh=v_grid,
                  profile_format=profile_format, elevation_std=std, figures=figures,
                  netcdf=netcdf)
    return summary


def run(input_path, out_dir, *, speed_kmh=None, models_dir="results/models",
        method=None, protocol=None, segment_m: float = 20.0,
        allow_extrapolation: bool = False, sensor_delay_s: float = 0.0, progress=None,
        profile_format: str = "csv", vehicle=None, selfcal: bool = True,
        samples: int = DEFAULT_SAMPLES, seed: int = 0, figures: bool = True,
        record=None, profile_out: dict | None = None, netcdf: bool = True) -> dict:
    """The whole command: returns the summary dict; writes the five files of OUTDIR or none.

    ``record``: a :class:`roadpipe.reconstruction.logger.LoggerRecord` of ``input_path`` already read
    (:func:`roadpipe.reconstruction.logger.read_logger`; the survey), taken through
    :func:`record_from_logger` instead of reading ``input_path`` again. ``profile_out``: a
    dict that gets the written profile's arrays (``distance_m``, ``elevation_m``,
    ``speed_kmh``), so a caller need not read profile.csv back.

    ``profile_format="erd"`` writes ``profile.erd`` (text ERD, metres, profile.csv's 9
    significant digits) besides the five;
    ``figures=False`` (``--no-figures``) leaves out profile.png and psd.png, ``netcdf=False``
    profile.nc (the survey's per-drive outputs).

    The trained models are loaded and checked once per process (:func:`cached_model_set`):
    a batch (:func:`run_many`) or a survey calling this per file reuses them.

    ``method`` and ``protocol`` pick the model family (:data:`ROUTES`): neither given, the
    default ``--method range``; ``protocol`` alone implies its method (``closed_loop`` ->
    ``network``, as before the range method existed); ``method`` alone takes its default
    protocol (:data:`DEFAULT_PROTOCOLS`). A range family
    (:data:`RANGE_FAMILIES`) is one model for every class: no class selection; the record's
    speed at every sample is resampled onto the grid with the accelerations and the model
    reconstructs with it (:class:`roadpipe.reconstruction.reconstructors.DriveRecord`), after
    :func:`check_speed_range`. The per-class families reconstruct with every class network at
    the record's mean speed and select the class from the accelerations.

    ``sensor_delay_s`` [s] is a known logger delay (``--sensor-delay-s``, default 0), applied
    by :func:`read_record` and recorded in the summary's ``source``.

    ``method="kalman"`` (:data:`MODEL_FREE_FAMILIES`) needs no trained models:
    :func:`run_kalman` with ``vehicle`` (``--vehicle``), ``samples``/``seed``
    (``--samples``/``--seed``); ``selfcal=False`` (``--no-selfcal``) is the ``kalman``
    protocol (nominal vehicle, no estimation).
    """
    from roadpipe.physics import defects
    from roadpipe import io
    from roadpipe.estimators import select

    say = progress or (lambda msg: None)
    if method is None:
        method = next((m for m, p in ROUTES if p == protocol), DEFAULT_METHOD)
    if method == "kalman" and protocol is None and not selfcal:
        protocol = "kalman"
    if method not in DEFAULT_PROTOCOLS:
        raise io.InputError(f"unknown --method {method!r}; choose from {', '.join(DEFAULT_PROTOCOLS)}")
    if protocol is None:
        protocol = DEFAULT_PROTOCOLS[method]
    if protocol == "open_loop":
        raise io.InputError("protocol open_loop is refused: it feeds the TRUE road profile back "
                            "into the network (the paper's protocol, for reproducing the paper "
                            "only); a measured record has none. Use lookahead or closed_loop")
    if (method, protocol) not in ROUTES:
        raise io.InputError(f"no {method} models run the {protocol} protocol; choose from "
                            + ", ".join(f"--method {m} --protocol {p}" for m, p in ROUTES))
    if not (math.isfinite(segment_m) and segment_m > 0):
        raise io.InputError(f"--segment-m must be > 0, got {segment_m}")
    sensor_delay_s = _sensor_delay(sensor_delay_s)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise io.InputError(f"{out_dir}: exists and is not a directory")
    input_path = Path(input_path)
    if not input_path.is_file():
        raise io.InputError(f"{input_path}: no such file")
    family = ROUTES[(method, protocol)]
    if family in MODEL_FREE_FAMILIES:
        if protocol == "kalman_selfcal" and not selfcal:
            raise io.InputError("--no-selfcal contradicts --protocol kalman_selfcal; use "
                                "--protocol kalman (or drop one of them)")
        return run_kalman(input_path, out_dir, protocol=protocol, speed_kmh=speed_kmh,
                          models_dir=models_dir, vehicle=vehicle, segment_m=segment_m,
                          sensor_delay_s=sensor_delay_s, samples=samples, seed=seed,
                          progress=say, profile_format=profile_format, figures=figures,
                          record=record, profile_out=profile_out, netcdf=netcdf)
    if vehicle is not None:
        raise io.InputError("--vehicle is for --method kalman only (the trained models "
                            "carry their own vehicle)")
    one_model = family in RANGE_FAMILIES
    say(f"loading the {family} models from {models_dir}")
    try:
        ms = cached_model_set(models_dir, family)
    except io.InputError as exc:
        if one_model and f"no {family} models" in str(exc):
            others = ", ".join(f"--method {m} --protocol {p}" for (m, p), f in ROUTES.items()
                               if f != family)
            raise io.InputError(f"{exc} (the default --method {method} needs them; for older "
                                f"model sets: {others})") from None
        raise
    say(f"reading {input_path}")
    if record is None:
        rec = read_record(input_path, ms.channels, speed_kmh, sensor_delay_s,
                          per_sample_speed=one_model)
    else:
        rec = record_from_logger(record, ms.channels, speed_kmh, sensor_delay_s,
                                 per_sample_speed=one_model)
    warnings = list(rec.warnings)
    if one_model:
        weights = None
    else:
        weights, w = _models_at(ms, rec.speed_kmh, allow_extrapolation)
        warnings += w
    speed_key = "speed_kmh"
    x, chans, note = resample(rec.distance_m, {**rec.channels, speed_key: rec.sample_speed_kmh},
                              ms.dx_m)
    # the speed on the grid, linearly (a stop merged into one position at 0 km/h)
    v_grid = np.maximum(chans.pop(speed_key), 0.0)
    if note:
        warnings.append(note)
    dx = ms.dx_m
    past, future = ms.window_samples
    nperseg = int(ms.assessment["welch_nperseg"])
    need = past + future + max(nperseg, int(math.ceil(11.0 / dx)) + 2)
    if x.size < need:
        raise io.InputError(
            f"{input_path}: record is {(x.size - 1) * dx:g} m at {dx:g} m spacing; the {family} "
            f"{'model needs' if one_model else 'networks need'} {(past + future) * dx:g} m of "
            f"tap window (back {past * dx:g} m, ahead {future * dx:g} m) plus "
            f"{(need - past - future) * dx:g} m to assess: at least {(need - 1) * dx:g} m")
    grid_speeds = [s for s, _ in weights] if weights else None
    if one_model:
        from roadpipe.reconstruction import reconstructors

        (chosen, model), = ms.models.items()
        v_used, w, speed_info = check_speed_range(v_grid, model.info()["speed_range_kmh"],
                                                  family, allow_extrapolation)
        warnings += w
        warnings += check_units(chans, ms, None, allow_extrapolation)
        say(f"reconstructing with the {family} model (one for every class, the speed at "
            f"every sample: {speed_info['min_kmh']:.3g}-{speed_info['max_kmh']:.3g} km/h)")
        drive = reconstructors.DriveRecord(x, {c: chans[c] for c in model.channels}, v_used)
        z_full = np.asarray(model.reconstruct(drive), dtype=float)
        selection = {"method": "none: one model for every class", "class": chosen,
                     "confidence": None, "distances": {}}
    else:
        warnings += check_units(chans, ms, grid_speeds, allow_extrapolation)
        estimates = reconstruct_all(ms, chans, rec.speed_kmh, protocol, weights, say)
        band = tuple(ms.assessment["classify_band_cpm"])
        chosen, confidence, distances = select.select_psd_consistency(estimates, dx, band, nperseg)
        z_full = estimates[chosen]
        speed_info = {"per_sample": False, "min_kmh": float(np.min(v_grid)),
                      "max_kmh": float(np.max(v_grid)), "mean_kmh": float(rec.speed_kmh),
                      "applied_at_kmh": float(rec.speed_kmh)}
        selection = {"method": "psd_consistency", "class": chosen, "confidence": confidence,
                     "distances": {c: float(d) for c, d in distances.items()}}
        say(f"chose the class {chosen} network (confidence {confidence:.2f})")
    span = _finite_span(z_full)
    xs, zs, vs = x[span], z_full[span], v_grid[span]
    say("assessing")
    result = assess_profile(xs, zs, dx, segment_m, ms.assessment)
    entries = [e for e in ms.entries(grid_speeds) if e["iso_class"] == chosen]
    rel = {e_rel: e for e_rel, e in ms.info["files"].items()}
    files = sorted(k for k, e in rel.items() if e in entries)
    summary = {
        "iso_class": result["iso_class"],
        "gd_n0_m3": result["gd_n0_m3"],
        "iri_m_per_km": result["iri_m_per_km"],
        "segments_iri_m_per_km": result["segments_iri_m_per_km"],
        "segment_end_m": result["segment_end_m"],
        "segment_m": float(segment_m),
        "protocol": protocol,
        "method": method,
        "model": {
            "family": family,
            "class": chosen,
            "speeds_kmh": [{"speed_kmh": s, "weight": wt} for s, wt in (weights or [])],
            "files": files,
            "trained_on": [e["trained_on"] for e in entries],
            "models_dir": str(ms.models_dir),
            "manifest_sha256": ms.manifest_sha256,
            "roadpipe_version": ms.manifest["roadpipe_version"],
        },
        "selection": selection,
        "speed_kmh": rec.speed_kmh,
        "speed": speed_info,
        "samples": int(zs.size),
        "dx_m": dx,
        "reconstructed_span_m": [float(xs[0]), float(xs[-1])],
        "channels": ms.channels,
        "resampling": note,
        "defects": result["defects"],
        "defect_detector": {"function": "roadpipe.physics.defects.detect_depressions",
                            "highpass_m": defects.HIGHPASS_M, "k_robust_rms": defects.K_ROBUST_RMS,
                            "max_width_m": defects.MAX_WIDTH_M},
        "assessment": ms.assessment,
        "source": rec.source,
        "warnings": warnings,
    }
    if one_model:
        summary["model"]["speed_range_kmh"] = list(model.info()["speed_range_kmh"])
    if profile_out is not None:
        profile_out.update(distance_m=xs, elevation_m=zs, speed_kmh=vs)
    say(f"writing {out_dir}/")
    write_outputs(out_dir, xs, zs, result, summary, speed_kmh=vs, profile_format=profile_format,
                  figures=figures, netcdf=netcdf)
    return summary


def expand_inputs(inputs) -> tuple[list[Path], bool]:
    """The files named by ``inputs`` and whether they are a batch.

    Each argument is a path, or a glob pattern the shell did not expand (quoted, or matching
    nothing there): an argument with ``*``, ``?`` or ``[`` that is not an existing path is
    expanded with :func:`glob.glob` (``**`` recursive), sorted, files only; a pattern matching
    no file is an :class:`~roadpipe.io.InputError`. Order kept, each file once (same resolved
    path). A batch is two or more arguments, or any pattern (even one matching a single
    file): its files go to ``OUT/<stem>/``; a single path is today's ``OUT`` itself.
    """
    import glob

    from roadpipe.io import InputError

    paths, seen, pattern = [], set(), False
    for arg in map(str, inputs):
        if glob.has_magic(arg) and not Path(arg).exists():
            matches = sorted(m for m in glob.glob(arg, recursive=True) if Path(m).is_file())
            if not matches:
                raise InputError(f"{arg}: no file matches this pattern")
            pattern = True
        else:
            matches = [arg]
        for m in matches:
            key = str(Path(m).resolve())
            if key not in seen:
                seen.add(key)
                paths.append(Path(m))
    return paths, pattern or len(inputs) > 1


def batch_folders(paths, out_dir) -> list[Path]:
    """``out_dir/<file stem>`` of each path; two files of the same stem are refused (one line)."""
    from roadpipe.io import InputError

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"{out_dir}: exists and is not a directory")
    first: dict[str, Path] = {}
    for p in paths:
        if p.stem in first:
            raise InputError(f"{first[p.stem]} and {p} would both write {out_dir / p.stem}/: "
                             "rename one, or run them separately")
        first[p.stem] = p
    return [out_dir / p.stem for p in paths]


def _refusal(path: Path, exc: BaseException, expected: bool) -> str:
    """One line naming the file and why it was refused."""
    text = str(exc).strip()
    msg = text.splitlines()[0] if text else exc.__class__.__name__
    if not expected:
        msg = f"unexpected {exc.__class__.__name__}: {msg} (a bug in roadpipe: please report it)"
    return msg if msg.startswith(str(path)) else f"{path}: {msg}"


def run_many(paths, out_dir, *, on_result=None, progress_bar: bool = False, **kwargs) -> list[dict]:
    """:func:`run` on each file, writing ``out_dir/<file stem>/`` (:func:`batch_folders`).

    The trained models are loaded once (:func:`cached_model_set`). A file :func:`run` refuses
    (:class:`~roadpipe.io.InputError`, ValueError, OSError; any other exception too, reported
    as unexpected) does not stop the others; its folder is not written (outputs are atomic,
    and a folder this call created for it is removed). ``kwargs`` go to :func:`run` (not
    ``progress``: with ``progress_bar`` the batch shows a tqdm bar on stderr when that is a
    terminal).
    ``on_result(item)`` is called after each file, printing through ``tqdm.write`` keeps the
    bar intact. Returns one dict per file: ``input``, ``out``, ``summary`` (None if refused),
    ``error`` (one line, None if done), ``cpu_s`` (process time of the file).
    """
    import shutil
    import time

    from tqdm import tqdm

    from roadpipe.io import InputError

    paths = [Path(p) for p in paths]
    folders = batch_folders(paths, out_dir)
    results = []
    bar = tqdm(total=len(paths), unit="file", file=sys.stderr, dynamic_ncols=True,
               disable=None if progress_bar else True, desc="roadpipe reconstruct")
    try:
        for path, folder in zip(paths, folders):
            bar.set_postfix_str(path.name, refresh=False)
            existed = folder.exists()
            start = time.process_time()
            item = {"input": path, "out": folder, "summary": None, "error": None}
            try:
                item["summary"] = run(path, folder, **kwargs)
            except (InputError, ValueError, OSError) as exc:
                item["error"] = _refusal(path, exc, expected=True)
            except Exception as exc:   # noqa: BLE001 -- one bad file must not stop a survey
                item["error"] = _refusal(path, exc, expected=False)
            if item["error"] is not None and not existed and folder.is_dir():
                shutil.rmtree(folder, ignore_errors=True)
            item["cpu_s"] = time.process_time() - start
            results.append(item)
            if on_result is not None:
                on_result(item)
            bar.update(1)
    finally:
        bar.close()
    return results
