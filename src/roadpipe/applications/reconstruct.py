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
from roadpipe.io import InputError
from roadpipe.physics import defects
from roadpipe.physics.vehicle import parameters_sha256
from roadpipe.reconstruction import methods, pipeline
from roadpipe.reconstruction.methods import (DEFAULT_METHOD, DEFAULT_PROTOCOLS, KALMAN_CHANNELS,
                                             KALMAN_DX_M, RANGE_FAMILIES,
                                             ROUTES, KalmanSettings)
from roadpipe.reconstruction.readers import (_record_names, _sensor_delay, read_record,
                                             record_from_logger)
from roadpipe.reconstruction.store import (ASSESSMENT_DEFAULTS, KALMAN_IRI_CALIBRATION,
                                           cached_model_set, kalman_iri_calibration_of,
                                           kalman_vehicle)


def resolve_method(method: str | None, protocol: str | None, selfcal: bool = True) -> tuple[str, str]:
    """``(--method, --protocol)`` of the command, completed and checked against
    :data:`roadpipe.reconstruction.methods.ROUTES`: neither given, the default ``--method
    range``; ``protocol`` alone implies its method; ``method`` alone takes its default
    protocol; ``selfcal=False`` (``--no-selfcal``) is ``--protocol kalman``."""
    if method is None:
        method = next((m for m, p in ROUTES if p == protocol), DEFAULT_METHOD)
    if method == "kalman" and protocol is None and not selfcal:
        protocol = "kalman"
    if method not in DEFAULT_PROTOCOLS:
        raise InputError(f"unknown --method {method!r}; choose from {', '.join(DEFAULT_PROTOCOLS)}")
    if protocol is None:
        protocol = DEFAULT_PROTOCOLS[method]
    entry = None
    try:
        entry = methods.method(protocol)
    except KeyError:
        pass
    if entry is not None and entry.reads_true_profile:
        raise InputError(f"protocol {protocol} is refused: it feeds the TRUE road profile back "
                         "into the network (the paper's protocol, for reproducing the paper "
                         "only); a measured record has none. Use lookahead or closed_loop")
    if (method, protocol) not in ROUTES:
        raise InputError(f"no {method} models run the {protocol} protocol; choose from "
                         + ", ".join(f"--method {m} --protocol {p}" for m, p in ROUTES))
    if protocol == "kalman_selfcal" and not selfcal:
        raise InputError("--no-selfcal contradicts --protocol kalman_selfcal; use "
                         "--protocol kalman (or drop one of them)")
    return method, protocol


def run(input_path, out_dir, *, speed_kmh=None, models_dir="results/models",
        method=None, protocol=None, segment_m: float = 20.0,
        allow_extrapolation: bool = False, sensor_delay_s: float = 0.0, progress=None,
        profile_format: str = "csv", vehicle=None, selfcal: bool = True,
        samples: int = KalmanSettings.samples, seed: int = 0, figures: bool = True,
        record=None, profile_out: dict | None = None, netcdf: bool = True,
        noise_to_signal: float = KalmanSettings.noise_to_signal,
        selfcal_segment_m: float = KalmanSettings.selfcal_segment_m,
        units: dict | None = None, distance_scale=None) -> dict:
    """The whole command: returns the summary dict; writes the five files of OUTDIR or none.

    One function because the command's steps in order (method, model or vehicle, record, grid,
    pipeline, outputs), each a call; splitting it would scatter the order only it knows.

    Steps: :func:`resolve_method`; the method's :class:`roadpipe.reconstruction.methods.Reconstructor`
    (:func:`roadpipe.reconstruction.methods.build`) from the model set of ``models_dir``
    (:func:`roadpipe.reconstruction.store.cached_model_set`: loaded and checked once per
    process, so a batch or a survey reuses it) or, for ``--method kalman``, from the vehicle
    (:func:`roadpipe.reconstruction.store.kalman_vehicle`: ``--vehicle``, else the models
    directory's calibrated vehicle, else the packaged truck); the record
    (:func:`roadpipe.reconstruction.readers.read_record`, or ``record``: a
    :class:`roadpipe.reconstruction.logger.LoggerRecord` already read, the survey's); the
    pipeline (:func:`roadpipe.reconstruction.pipeline.to_grid`,
    :func:`~roadpipe.reconstruction.pipeline.reconstruct_record`,
    :func:`~roadpipe.reconstruction.pipeline.assess_reconstruction`) — the same calls the
    workflow's rule ``reconstruct`` makes; then :func:`roadpipe.applications.outputs.write_outputs`.

    ``sensor_delay_s`` [s] is a known logger delay (``--sensor-delay-s``). ``samples``,
    ``seed``, ``noise_to_signal`` and ``selfcal_segment_m`` are the Kalman route's
    :class:`roadpipe.reconstruction.methods.KalmanSettings`. ``profile_format="erd"`` also
    writes ``profile.erd``; ``figures=False`` leaves out the PNGs, ``netcdf=False`` profile.nc.
    ``profile_out``: a dict that gets the written profile's arrays (``distance_m``,
    ``elevation_m``, ``speed_kmh``) and the record's stationed distance at each of its
    samples (``record_distance_m``: the fleet puts its GPS fixes on the profile with it). ``units``: the record's forced units
    (``--accel-units`` ... ``--gravity``; :func:`roadpipe.reconstruction.readers.read_record`).
    ``distance_scale`` (``--distance-scale``): None / "none", a number multiplying the
    record's distances, or "auto" (:func:`roadpipe.reconstruction.stationing.estimate_record_scale`
    with the Kalman route's vehicle; skipped when the GPS track stations the record).
    """
    say = progress or (lambda msg: None)
    method, protocol = resolve_method(method, protocol, selfcal)
    if not (math.isfinite(segment_m) and segment_m > 0):
        raise InputError(f"--segment-m must be > 0, got {segment_m}")
    sensor_delay_s = _sensor_delay(sensor_delay_s)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"{out_dir}: exists and is not a directory")
    input_path = Path(input_path)
    if not input_path.is_file():
        raise InputError(f"{input_path}: no such file")
    family = ROUTES[(method, protocol)]
    entry = methods.method(protocol)
    warnings: list = []
    if entry.needs_models:
        if vehicle is not None:
            raise InputError("--vehicle is for --method kalman only (the trained models "
                             "carry their own vehicle)")
        say(f"loading the {family} models from {models_dir}")
        try:
            ms = cached_model_set(models_dir, family)
        except InputError as exc:
            if family in RANGE_FAMILIES and f"no {family} models" in str(exc):
                others = ", ".join(f"--method {m} --protocol {p}" for (m, p), f in ROUTES.items()
                                   if f != family)
                raise InputError(f"{exc} (--method {method} needs them; for older "
                                 f"model sets: {others})") from None
            raise
        reconstructor = methods.build(protocol, model_set=ms, allow_extrapolation=allow_extrapolation)
        channels, dx, assessment = list(ms.channels), ms.dx_m, ms.assessment
        if family in RANGE_FAMILIES:   # the channel set the record has (RangeModel picks its model)
            names = _record_names(input_path) if record is None else list(record.channels)
            channels = [c for c in channels if c in names] or channels
        per_sample = family in RANGE_FAMILIES
    else:
        settings = KalmanSettings(samples=int(samples), seed=int(seed), segment_m=float(segment_m),
                                  noise_to_signal=float(noise_to_signal),
                                  selfcal_segment_m=float(selfcal_segment_m))
        names = _record_names(input_path) if record is None else list(record.channels)
        channels = [c for c in KALMAN_CHANNELS if c in names]
        if not channels:
            raise InputError(f"{input_path}: no acceleration column the Kalman route uses: need "
                             f"{' and/or '.join(KALMAN_CHANNELS)}; found {', '.join(names) or 'none'}")
        params, payload0, vinfo, warnings = kalman_vehicle(vehicle, models_dir)
        conformal = kalman_iri_calibration_of(models_dir) if protocol == "kalman_selfcal" else None
        fitted_for = (conformal or {}).get("vehicle_sha256")
        if fitted_for and fitted_for != parameters_sha256(params):
            warnings.append(f"{KALMAN_IRI_CALIBRATION} in {models_dir} was fitted for another "
                            f"vehicle ({conformal.get('vehicle', 'its own')}), not the one used "
                            f"here ({vinfo.get('source', 'given')}): not applied; the IRI "
                            "interval is the posterior's alone (too narrow)")
            conformal = None
        elif protocol == "kalman_selfcal" and conformal is None:
            warnings.append(f"no {KALMAN_IRI_CALIBRATION} in {models_dir}: the IRI interval is "
                            "the posterior's alone, which does not include the vehicle model's "
                            "error (too narrow; `make all` writes the calibration)")
        reconstructor = methods.build(protocol, vehicle_params=params, payload_fraction=payload0,
                                      vehicle_info=vinfo, kalman_settings=settings,
                                      conformal=conformal)
        dx, assessment, per_sample = KALMAN_DX_M, dict(ASSESSMENT_DEFAULTS), True
    say(f"reading {input_path}")
    from roadpipe.reconstruction import stationing
    scale = stationing.distance_factor(distance_scale)
    given = scale if scale != "auto" else None
    rec = (read_record(input_path, channels, speed_kmh, sensor_delay_s, per_sample_speed=per_sample,
                       units=units, distance_scale=given)
           if record is None else
           record_from_logger(record, channels, speed_kmh, sensor_delay_s, per_sample_speed=per_sample,
                              distance_scale=given))
    if scale == "auto":
        _auto_distance_scale(rec, vehicle, models_dir, input_path, say)
    warnings += list(rec.warnings)
    notes = list(rec.notes)
    grid, note = pipeline.to_grid(rec, dx)
    if note:   # low-passed onto the grid: routine; interpolated only (coarser): a warning
        (notes if pipeline.resampling_is_routine(rec, dx) else warnings).append(note)
    if entry.needs_models:
        past, future = ms.window_samples
        need = past + future + max(int(assessment["welch_nperseg"]), int(math.ceil(11.0 / dx)) + 2)
        if grid.distance_m.size < need:
            one = family in RANGE_FAMILIES
            raise InputError(
                f"{input_path}: record is {(grid.distance_m.size - 1) * dx:g} m at {dx:g} m "
                f"spacing; the {family} {'model needs' if one else 'networks need'} "
                f"{(past + future) * dx:g} m of tap window (back {past * dx:g} m, ahead "
                f"{future * dx:g} m) plus {(need - past - future) * dx:g} m to assess: at least "
                f"{(need - 1) * dx:g} m")
    say({"per_class": f"reconstructing with the class networks ({protocol})",
         "per_speed": f"reconstructing with the class networks ({protocol}, blended in speed)",
         "range": f"reconstructing with the {family} model (one for every class, the speed at "
                  "every sample)",
         "vehicle": f"reconstructing with the vehicle model ({protocol})"}[entry.layout])
    try:
        rc = pipeline.reconstruct_record(grid, reconstructor)
    except InputError as exc:
        msg = str(exc)
        raise InputError(msg if msg.startswith(str(input_path)) else f"{input_path}: {msg}") from None
    warnings += rc.warnings
    say("assessing")
    span, result = pipeline.assess_reconstruction(grid, rc, segment_m, assessment)
    xs, zs, vs = grid.distance_m[span], rc.elevation_m[span], grid.speed_kmh[span]
    if not entry.needs_models:      # the Kalman route's provenance: the directory it looked in
        rc.model.update(models_dir=str(models_dir),
                        manifest_sha256=rc.model["vehicle"].get("manifest_sha256", ""))
    summary = summary_of(rc, result, method=method, segment_m=segment_m, record=rec, grid=grid,
                         span=span, resampling=note, assessment=assessment, warnings=warnings,
                         notes=notes)
    if profile_out is not None:
        profile_out.update(distance_m=xs, elevation_m=zs, speed_kmh=vs,
                           record_distance_m=np.asarray(rec.distance_m, float))
    say(f"writing {out_dir}/")
    std = rc.elevation_std_m[span] if rc.elevation_std_m is not None else None
    write_outputs(out_dir, xs, zs, result, summary, speed_kmh=vs, profile_format=profile_format,
                  elevation_std=std, figures=figures, netcdf=netcdf)
    return summary


def _auto_distance_scale(rec, vehicle, models_dir, input_path, say) -> None:
    """``--distance-scale auto``: the record's distance scale from its accelerations (the
    wheelbase delay, :func:`roadpipe.estimators.selfcal.estimate_distance_scale`) with the
    Kalman route's vehicle; the distances divided by it, reported in
    ``source["stationing_info"]`` with its standard error. Not applied over a GPS track."""
    from roadpipe.reconstruction import stationing

    if rec.source.get("stationing_info", {}).get("method") == "gps_track":
        rec.warnings.append("--distance-scale auto not applied: the GPS track stations the record")
        return
    chans = [c for c in KALMAN_CHANNELS if c in rec.channels]
    if not chans:
        raise InputError(f"{input_path}: --distance-scale auto needs {' and/or '.join(KALMAN_CHANNELS)}")
    params = kalman_vehicle(vehicle, models_dir)[0]
    say("estimating the distance scale from the wheelbase delay")
    est = stationing.estimate_record_scale(rec, params, chans)
    rec.warnings.extend(est.warnings)
    if not math.isfinite(est.scale) or est.warnings:
        rec.warnings.append("--distance-scale auto: no scale applied (not identifiable from this record)")
        return
    stationing.scale_record(rec, 1.0 / est.scale, {
        "scale_from": "--distance-scale auto: the wheelbase delay in the accelerations",
        "scale": est.scale, "scale_std_error": est.std_error})


def summary_of(rc, result: dict, *, method: str, segment_m: float, record, grid, span,
               resampling, assessment: dict, warnings: list, notes: list | None = None) -> dict:
    """summary.json of one reconstruction (its keys are what users' scripts read: keep them).

    ``warnings``: what a user should act on (a speed gap's position uncertainty, speeds
    outside the trained range, a record coarser than the grid, a vehicle or calibration that
    does not fit, ...). ``notes``: the routine conversions behind the result -- a record
    finer than the grid low-passed onto it (``resampling`` holds the same text), units the
    data confirmed, gravity removed at its level -- each one sentence, a list (empty when
    nothing was converted). Decision: a routine note among the warnings hid the real ones
    (every survey drive's only warning was its resampling).

    ``masked``: the stations reported as NaN (``stations``, ``length_m``, ``share`` and the
    ``stretches`` with their reasons: below the model's trained speed, a stop, the record's
    own gaps); ``channel_set``: the range model used (``name`` both/body/front_axle,
    ``channels``, ``file``, its ``validation`` accuracy on the range validation drives;
    None for other methods).

    A method that reports its own IRI (the Kalman route's posterior draws) adds
    ``iri_interval_m_per_km``, ``segments_iri_interval_m_per_km``, ``class_probabilities``
    and ``mean_profile`` (the mean profile's own class and IRI), and its ``iso_class`` is the
    draws' most probable class.
    """
    xs = grid.distance_m[span]
    model = dict(rc.model)
    model.pop("unladen_gvw_kg", None)
    summary = {
        "iso_class": result["iso_class"],
        "gd_n0_m3": result["gd_n0_m3"],
        "iri_m_per_km": result["iri_m_per_km"],
    }
    if rc.iri is not None:
        iv = rc.iri
        interval = {"median": iv["iri_m_per_km"], "low": iv["low"], "high": iv["high"],
                    "level": iv["level"], "n_samples": iv["n_samples"], "kind": iv["kind"]}
        interval.update({k: iv[k] for k in ("posterior_low", "posterior_high", "calibration") if k in iv})
        summary.update(iso_class=rc.selection["class"], iri_interval_m_per_km=interval)
    summary.update({
        "segments_iri_m_per_km": result["segments_iri_m_per_km"],
    })
    if rc.iri is not None:
        summary["segments_iri_interval_m_per_km"] = rc.iri["segments"]
    summary.update({
        "segment_end_m": result["segment_end_m"],
        "segment_m": float(segment_m),
    })
    if rc.iri is not None:
        summary.update(class_probabilities=rc.class_probabilities, mean_profile=result["mean_profile"])
    if rc.calibration is not None:
        model["smoothing_seconds"] = rc.seconds - float(rc.calibration["seconds"])
    elif rc.iri is not None:
        model["smoothing_seconds"] = rc.seconds
    summary.update({
        "protocol": rc.protocol,
        "method": method,
        "model": model,
    })
    if rc.iri is not None:
        summary["calibration"] = rc.calibration
    summary.update({
        "selection": rc.selection,
        "speed_kmh": record.speed_kmh,
        "speed": rc.speed,
        "samples": int(xs.size),
        "dx_m": grid.dx_m if rc.iri is None else float(KALMAN_DX_M),
        "reconstructed_span_m": [float(xs[0]), float(xs[-1])],
        "channels": list(rc.model.get("channels") or grid.channels),
        "channel_set": rc.model.get("channel_set"),
        "masked": rc.masked or methods.masked_summary(grid.distance_m, None, []),
        "resampling": resampling,
        "defects": result["defects"],
        "defect_detector": {"function": "roadpipe.physics.defects.detect_depressions"
                                        + (" (on the mean)" if rc.iri is not None else ""),
                            "highpass_m": defects.HIGHPASS_M, "k_robust_rms": defects.K_ROBUST_RMS,
                            "max_width_m": defects.MAX_WIDTH_M},
        "assessment": assessment,
        "source": record.source,
        "warnings": warnings,
        "notes": list(notes or []),
    })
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


def read_joined(paths, *, units: dict | None = None, max_gap_s: float | None = None):
    """The logger files ``paths`` of one trip as one record: each read by
    :func:`roadpipe.reconstruction.logger.read_logger` (roadpipe's column names; ``units``
    the command's forced units, as :func:`run`'s) and joined in time order by
    :func:`roadpipe.reconstruction.logger.join_records` (``max_gap_s``: its largest gap
    between files [s]; default 3 sample steps). An :class:`~roadpipe.io.InputError` (one
    line naming the file) for files that do not abut, a time that starts at 0 (relative to its
    file), different channels, or any file the reader refuses."""
    from roadpipe.reconstruction import logger

    opts = {k: v for k, v in dict(units or {}).items()
            if k in ("accel_units", "speed_units", "gravity", "time_units")}
    records = []
    for path in map(Path, paths):
        if not path.is_file():
            raise InputError(f"{path}: no such file")
        records.append(logger.read_logger(path, None, **opts))
    return logger.join_records(records, max_gap_s=max_gap_s)


def run_joined(paths, out_dir, *, max_gap_s: float | None = None, **kwargs) -> dict:
    """``roadpipe reconstruct --join``: back-to-back logger files of one trip (a logger that
    rotates its file every few minutes) reconstructed as one record (:func:`read_joined`),
    written to ``out_dir`` as :func:`run` writes one file's outputs.

    Decision: joined, the range model's tap window is lost once at each end of the trip
    instead of at both ends of every file (~45 m of road unreported at each boundary). The
    files may be given in any order (they are sorted by their start time); the summary's
    ``source.input_file`` is the first file in time, ``source.logger.files`` lists every file
    with its SHA-256 and where it starts (time, distance). ``kwargs`` go to :func:`run`
    (``units`` also to the reader)."""
    joined = read_joined(paths, units=kwargs.get("units"), max_gap_s=max_gap_s)
    return run(joined.source["file"], out_dir, record=joined, **kwargs)


def _refusal(path: Path, exc: BaseException, expected: bool) -> str:
    """One line naming the file and why it was refused."""
    text = str(exc).strip()
    msg = text.splitlines()[0] if text else exc.__class__.__name__
    if not expected:
        msg = f"unexpected {exc.__class__.__name__}: {msg} (a bug in roadpipe: please report it)"
    return msg if msg.startswith(str(path)) else f"{path}: {msg}"


def default_jobs() -> int:
    """The CPUs this process may use (``os.process_cpu_count``, else the affinity mask, else
    ``os.cpu_count``): ``--jobs``' default."""
    import os

    count = getattr(os, "process_cpu_count", None)
    if count is not None:
        return max(1, count() or 1)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def check_jobs(jobs) -> int:
    """``jobs`` as a number of worker processes >= 1; else an :class:`~roadpipe.io.InputError`."""
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise InputError(f"--jobs must be a whole number >= 1 (1: in this process), got {jobs!r}")
    return int(jobs)


def _run_item(path: Path, folder: Path, kwargs: dict) -> dict:
    """:func:`run` on one file of a batch, as a result dict; never raises (see :func:`run_many`).

    Module level so that a worker process can run it (it is pickled by name).
    """
    import shutil
    import time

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
    return item


def _pool_context():
    """The multiprocessing context of :func:`run_many`'s workers.

    Decision: ``fork`` where the platform has it and it is safe -- no thread but this one
    and torch not imported (a forked child of a process whose torch/OpenMP thread pool ran can
    hang) -- because a forked worker starts with roadpipe, numpy, scipy and xarray already
    imported (~2 CPU-s per worker saved; a batch of 36 files of 1 km has ~7 s of work).
    Otherwise ``forkserver`` (its server imports this module once) or ``spawn``.
    """
    import multiprocessing as mp
    import threading

    methods_ = mp.get_all_start_methods()
    if "fork" in methods_ and "torch" not in sys.modules and threading.active_count() == 1:
        return mp.get_context("fork")
    if "forkserver" in methods_:
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload([__name__])
        return ctx
    return mp.get_context("spawn")


def run_many(paths, out_dir, *, on_result=None, progress_bar: bool = False, jobs: int = 1,
             **kwargs) -> list[dict]:
    """:func:`run` on each file, writing ``out_dir/<file stem>/`` (:func:`batch_folders`).

    ``jobs`` (``--jobs``; :func:`check_jobs`): 1 runs the files here, one after the other;
    N > 1 runs them in a pool of ``min(N, files)`` worker processes (:func:`_pool_context`),
    each loading the trained models once (:func:`cached_model_set` caches per process). Each
    file is computed the same way in either case (the same outputs, byte for byte: tested).
    The results come back in input order, and ``on_result`` is called in input order, each
    as soon as it and every file before it are done (so what it prints is the serial run's);
    the progress bar counts files as they finish.

    A file :func:`run` refuses (:class:`~roadpipe.io.InputError`, ValueError, OSError; any
    other exception too, reported as unexpected; a worker that died) does not stop the
    others; its folder is not written (outputs are atomic, and a folder this call created for
    it is removed). ``kwargs`` go to :func:`run` (not ``progress``: with ``progress_bar`` the
    batch shows a tqdm bar on stderr when that is a terminal). ``on_result(item)`` printing
    through ``tqdm.write`` keeps the bar intact. Returns one dict per file: ``input``,
    ``out``, ``summary`` (None if refused), ``error`` (one line, None if done), ``cpu_s``
    (process time of the file, in the process that ran it).
    """
    from tqdm import tqdm

    jobs = check_jobs(jobs)
    paths = [Path(p) for p in paths]
    folders = batch_folders(paths, out_dir)
    workers = min(jobs, len(paths))
    pool = None
    futures = []
    if workers > 1:   # started before the bar: no thread but this one when the workers fork
        from concurrent.futures import ProcessPoolExecutor

        existed = [f.exists() for f in folders]
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=_pool_context())
        futures = [pool.submit(_run_item, p, f, kwargs) for p, f in zip(paths, folders)]
    bar = tqdm(total=len(paths), unit="file", file=sys.stderr, dynamic_ncols=True,
               disable=None if progress_bar else True, desc="roadpipe reconstruct")
    results = []
    try:
        if pool is None:
            for path, folder in zip(paths, folders):
                bar.set_postfix_str(path.name, refresh=False)
                results.append(_run_item(path, folder, kwargs))
                if on_result is not None:
                    on_result(results[-1])
                bar.update(1)
        else:
            results = _collect(pool, futures, paths, folders, existed, bar, on_result, kwargs)
    finally:
        bar.close()
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    return results


def _collect(pool, futures, paths, folders, existed, bar, on_result, kwargs) -> list[dict]:
    """The pool's results in input order: the bar ticks as each file finishes, ``on_result``
    runs in input order.

    A worker that dies outside :func:`_run_item` (killed, out of memory, a crash in a C
    library) breaks the whole pool: every file still running or waiting fails with it. Those
    files are then run again (after ``pool`` is shut down) one at a time, each in a process of
    its own (:func:`_run_alone`), so that only the file that kills its process is refused (its
    folder removed unless it ``existed`` before) and the others are done.
    """
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    index = {fut: i for i, fut in enumerate(futures)}
    results: list = [None] * len(futures)
    reported = 0

    def finished(i, item):
        nonlocal reported
        results[i] = item
        bar.set_postfix_str(paths[i].name, refresh=False)
        bar.update(1)
        while reported < len(results) and results[reported] is not None:
            if on_result is not None:
                on_result(results[reported])
            reported += 1

    broken = []
    for fut in as_completed(futures):
        try:
            finished(index[fut], fut.result())
        except BrokenProcessPool:
            broken.append(index[fut])
    if broken:
        pool.shutdown(wait=True)
    for i in sorted(broken):
        finished(i, _run_alone(paths[i], folders[i], existed[i], kwargs))
    return results


def _run_alone(path: Path, folder: Path, existed: bool, kwargs: dict) -> dict:
    """:func:`_run_item` in a worker process of its own; the process dying is the file's
    refusal (one line), its folder removed unless it ``existed`` before."""
    import shutil
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=1, mp_context=_pool_context()) as pool:
        try:
            return pool.submit(_run_item, path, folder, kwargs).result()
        except Exception as exc:   # noqa: BLE001 -- BrokenProcessPool and the like
            if not existed and folder.is_dir():
                shutil.rmtree(folder, ignore_errors=True)
            return {"input": path, "out": folder, "summary": None, "cpu_s": float("nan"),
                    "error": _refusal(path, RuntimeError("its worker process died (killed, out "
                                                         "of memory or crashed)"), expected=False)}
