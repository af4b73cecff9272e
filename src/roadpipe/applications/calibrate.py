"""``roadpipe calibrate``: a vehicle calibrated on a profiled stretch of road
(:func:`roadpipe.estimators.selfcal.calibrate_on_known_road`), written as a vehicle file and
registered in a models directory (:mod:`roadpipe.reconstruction.store`)."""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np

from roadpipe import io
from roadpipe.estimators import selfcal
from roadpipe.physics import formats
from roadpipe.physics import vehicle as _vehicle
from roadpipe.reconstruction import readers, store


#: Channels ``roadpipe calibrate`` fits by default, those of them the record has.
CALIBRATE_DEFAULT_CHANNELS = ("accel_sprung_mps2", "accel_pitch_radps2",
                              "accel_front_axle_mps2", "accel_rear_axle_mps2")


def _record_columns(path) -> list:
    path = Path(path)
    if not path.is_file():
        raise io.InputError(f"{path}: no such file")
    if path.suffix == ".nc":
        return [str(v) for v in io.read_netcdf(path).variables]
    for line in path.read_text(errors="replace").splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            return [h.strip() for h in line.split(",")]
    raise io.InputError(f"{path}: empty file")


#: Choices of ``--estimate-sensor-position`` (and the survey's
#: ``calibration.estimate_sensor_position``: auto, true, false).
SENSOR_POSITION_CHOICES = ("auto", "yes", "no")


def estimate_sensor_position(setting, nominal_params: dict, channels) -> bool:
    """Whether a known-road calibration fits the body accelerometer's position: ``yes``/true,
    ``no``/false, or ``auto`` (None): when the vehicle file does not declare where a fitted
    body channel's accelerometer is (:func:`roadpipe.estimators.selfcal.sensor_position_declared`;
    never without a body channel)."""
    if not any(c in _vehicle.BODY_CHANNELS for c in channels):
        return False
    if setting in (True, "yes", "true"):
        return True
    if setting in (False, "no", "false"):
        return False
    if setting not in (None, "auto"):
        raise io.InputError(f"estimate_sensor_position must be auto, true or false, got {setting!r}")
    return not selfcal.sensor_position_declared(nominal_params, channels)


def record_positions(path, n_samples: int, notes: list | None = None):
    """``(lat, lon)`` [deg] of a record file's ``lat``/``lon`` columns, one per sample (NaN
    where there is no fix), or None: the file has none, no finite fix, or another number of
    rows than the record's ``n_samples`` (a note in ``notes`` then)."""
    table = io.read_table(path, ["lat", "lon"], gappy=["lat", "lon"])
    if not {"lat", "lon"} <= set(table.columns):
        return None
    lat, lon = (np.asarray(table.columns[k], float) for k in ("lat", "lon"))
    if lat.size != n_samples:
        if notes is not None:
            notes.append(f"{path}: lat/lon on {lat.size} rows, the record has {n_samples} "
                         "samples; its start on the profile is found without them")
        return None
    if not (np.isfinite(lat) & np.isfinite(lon)).any():
        return None
    return lat, lon


def calibrate_command(args, read_profile, command_error, print_json) -> int:
    """``roadpipe calibrate`` (registered in :mod:`roadpipe.applications.cli`): every check before anything
    is written; then ``<models>/vehicle/calibrated.yaml`` (:func:`save_calibrated_vehicle`) and
    its manifest entry (:func:`register_vehicle`)."""
    models = Path(args.models)
    if models.exists() and not models.is_dir():
        raise command_error(f"{models}: --models must be a directory")
    store.read_manifest(models)                                     # unreadable manifest: refuse now
    params = _vehicle.load_parameters(args.vehicle)
    ds = read_profile(args, "profile", allow_irregular=True)
    px = np.asarray(ds["distance_m"].values, float)
    pz = np.asarray(ds["elevation_m"].values, float)
    found = _record_columns(args.record)
    if args.channels:
        channels = [c.strip() for c in args.channels.split(",") if c.strip()]
    else:
        channels = [c for c in CALIBRATE_DEFAULT_CHANNELS if c in found]
        if not channels:
            raise command_error(f"{args.record}: no acceleration column to fit (looked for "
                                f"{', '.join(CALIBRATE_DEFAULT_CHANNELS)}; found "
                                f"{', '.join(found) or 'none'}); name them with --channels")
    rec = readers.read_record(args.record, channels, speed_kmh=args.speed_kmh,
                              per_sample_speed=True,
                              units={k: getattr(args, k, "auto") for k in readers.UNIT_DEFAULTS})
    speed = rec.sample_speed_kmh if rec.sample_speed_kmh is not None else rec.speed_kmh
    search = getattr(args, "search_m", None)
    fit_sensor = estimate_sensor_position(getattr(args, "estimate_sensor_position", "auto"),
                                          params, list(rec.channels))
    mapped = getattr(args, "profile_units", None) or {}
    prof_pos = formats.read_profile_positions(
        args.profile, columns=getattr(args, "profile_columns", None),
        distance_units=mapped.get("distance"), elevation_units=mapped.get("elevation"),
        options=getattr(args, "profile_options", None))
    pos_notes = []
    rec_pos = (record_positions(args.record, rec.distance_m.size, pos_notes)
               if prof_pos is not None else None)
    for note in pos_notes:
        print(f"roadpipe calibrate: note: {note}", file=sys.stderr)
    try:
        cal = selfcal.calibrate_on_known_road(px, pz, rec.channels, rec.distance_m, speed, params,
                                              fit_offset=not args.no_offset,
                                              max_offset_m=args.max_offset_m,
                                              offset_m=getattr(args, "record_offset_m", None),
                                              align=search is None or search > 0,
                                              search_m=search,
                                              fit_scale=not getattr(args, "no_scale", False),
                                              fit_sensor_position=fit_sensor,
                                              fit_cog=bool(getattr(args, "estimate_cog", False)),
                                              profile_positions=(None if rec_pos is None
                                                                 else prof_pos),
                                              record_positions=rec_pos)
    except ValueError as exc:   # the record against the profile: name both files
        raise command_error(f"{args.record} on {args.profile}: {' '.join(str(exc).split())}") from None
    refusal = cal.refusal()
    if refusal and not args.allow_bounds:
        raise command_error(f"{args.record} on {args.profile}: {refusal}; nothing written "
                            "(--allow-bounds writes it anyway)")
    calibrated = cal.vehicle_parameters(params)
    calibrated["name"] = f"{params.get('name', 'vehicle')}_calibrated"
    profile_sha = hashlib.sha256(Path(args.profile).read_bytes()).hexdigest()
    provenance = {
        "command": "roadpipe calibrate",
        "record": rec.source.get("input_file"), "record_sha256": rec.source.get("input_sha256"),
        "profile": str(args.profile), "profile_sha256": profile_sha,
        "nominal_vehicle": args.vehicle or _vehicle.DEFAULT_VEHICLE,
        "channels": cal.channels, "speed_kmh": cal.speed_kmh,
        "stretch_m": list(cal.stretch_m), "factors": cal.factors, "std_error": cal.std_error,
        "offset_m": cal.offset_m, "distance_scale": cal.distance_scale,
        "alignment": cal.alignment_summary(), "rms_residual_mps2": cal.rms_residual,
        "sensor_position_m": cal.sensor_position_m,
        "sensor_position_std_m": cal.sensor_position_std_m,
        "cog_shift_m": cal.cog_shift_m, "cog_shift_std_m": cal.cog_shift_std_m,
        "relative_rms_residual": cal.relative_rms_residual,
        "anchor": "front unsprung mass held at nominal (the overall mass scale is not "
                  "identifiable from accelerations)",
        "warnings": cal.warnings,
    }
    path = store.save_calibrated_vehicle(calibrated, models / store.CALIBRATED_VEHICLE_FILE, provenance)
    store.register_vehicle(models, path, info={
        "nominal_vehicle": provenance["nominal_vehicle"], "record_sha256": provenance["record_sha256"],
        "profile_sha256": profile_sha, "factors": cal.factors, "std_error": cal.std_error,
        "offset_m": cal.offset_m, "distance_scale": cal.distance_scale,
        "relative_rms_residual": cal.relative_rms_residual})
    for w in rec.warnings + cal.warnings:
        print(f"roadpipe calibrate: warning: {w}", file=sys.stderr)
    if args.json:
        print_json({**cal.as_dict(), "file": str(path)})
        return 0
    print(f"calibrated on {cal.stretch_m[0]:.2f}-{cal.stretch_m[1]:.2f} m ({cal.samples} samples "
          f"at {cal.dx_m:g} m, {cal.speed_kmh:.3g} km/h), {cal.evaluations} simulations, "
          f"{cal.seconds:.1f} s")
    for name, value in cal.factors.items():
        print(f"  {name:28s} {value:8.4f} +- {cal.std_error[name]:.4f}")
    if np.isfinite(cal.offset_std_m):
        print(f"  {'offset_m':28s} {cal.offset_m:8.4f} +- {cal.offset_std_m:.4f}")
    print(f"  offset: {cal.alignment_line()}")
    declared = params.get("sensors") or {}
    for c, x in cal.sensor_position_m.items():
        print(f"  accelerometer {c}: {x:+.3f} +- {cal.sensor_position_std_m[c]:.3f} m ahead of "
              f"the c.o.g. (the vehicle file: "
              + (f"{declared[c]:+.3f} m)" if c in declared else "not declared, the c.o.g.)"))
    if cal.cog_shift_m is not None:
        print(f"  c.o.g.: {cal.cog_shift_m:+.3f} +- {cal.cog_shift_std_m:.3f} m ahead of the "
              "vehicle file's")
    for c in cal.channels:
        print(f"  rms residual {c}: {cal.rms_residual[c]:.4g} m/s^2 "
              f"({100 * cal.relative_rms_residual[c]:.2f} % of the record's rms; nominal "
              f"vehicle {cal.nominal_rms_residual[c]:.4g})")
    print(f"-> {path} (listed in {models / 'MANIFEST.json'})")
    return 0
