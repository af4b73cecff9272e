"""The ``roadpipe`` command.

Subcommands::

    roadpipe road --iso-class C [--bound mean] --length-m 512 --dx-m 0.25 --seed 3 --out road.csv
    roadpipe simulate road.csv --speed-kmh 50 --out responses.csv
    roadpipe iri profile.csv [--segment-m 20 | --segment-mile 0.1] [--right COLUMN] [--json]
                 [--threshold-m-per-km 3 [--localized-base-m 7.62]] [--sections]
                 [--elevation-units auto|m|mm]
    roadpipe classify profile.csv [--elevation-units auto|m|mm] [--json]
    roadpipe vehicle [--json] [--check FILE]
    roadpipe reconstruct accel.csv --speed-kmh 50 --out OUTDIR
    roadpipe calibrate record.csv --profile profile.csv [--vehicle haul_truck] --models DIR
                       [--profile-columns distance_m=COL,elevation_m=COL]
                       [--profile-units distance=ft,elevation=in]

Every error in the input ends the command with one line on stderr naming the problem and
exit status 2; no output file is written unless the command succeeds (files are written to
temporaries and renamed into place at the end).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from roadpipe import __version__
from roadpipe.applications.reconstruct import (check_jobs, default_jobs, expand_inputs, run,
                                               run_joined, run_many)
from roadpipe.reconstruction.methods import DEFAULT_PROTOCOLS, ROUTES, KalmanSettings
from roadpipe.reconstruction.readers import MAX_SPEED_GAP_S
from roadpipe.reconstruction.store import CALIBRATED_VEHICLE, DEFAULT_KALMAN_VEHICLE
from roadpipe import io
from roadpipe.applications import calibrate
from roadpipe.applications import simulation
from roadpipe.io import _jsonable
from roadpipe.physics import assess
from roadpipe.physics import formats
from roadpipe.physics import indices
from roadpipe.physics import road
from roadpipe.physics import vehicle


class CommandError(Exception):
    """An error to report as one line and exit status 2."""


#: Largest vehicle speed [km/h] any option or record may state (a land speed beyond road
#: vehicles: a larger value is a unit or typing mistake).
MAX_SPEED_KMH = 500.0


def positive_arg(name, maximum: float | None = None):
    """argparse type: a finite number > 0 (and <= ``maximum``), with ``name`` in the one-line
    error."""

    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {text}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"{name} must be at most {maximum:g}, got {text}")
        return value

    return parse


def _print_json(obj) -> None:
    """``obj`` on stdout as strict JSON: NaN and +-inf as null (no ``NaN`` tokens)."""
    print(json.dumps(_jsonable(obj, nan_as_none=True), indent=2, allow_nan=False))


# ----------------------------------------------------------------------------- road
def cmd_road(args) -> int:
    gd = road.gd_n0(args.iso_class, args.bound)
    band = tuple(args.band_cpm) if args.band_cpm else road.DEFAULT_BAND_CPM
    x, z = road.synthesize_profile(args.length_m, args.dx_m, gd, args.seed, band_cpm=band)
    if args.pothole_at_m is not None:
        z = z + road.pothole(x, start_m=args.pothole_at_m)
    params = {
        "iso_class": args.iso_class.upper(),
        "bound": args.bound,
        "length_m": args.length_m,
        "dx_m": args.dx_m,
        "band_cpm": list(band),
        "pothole_at_m": args.pothole_at_m,
    }
    attrs = io.provenance_attrs("road_profile", params, seed=args.seed, gd_n0_m3=gd)
    formats.write_profile(io.profile_dataset(x, z, attrs), _output_path(args.out, erd=True))
    return 0


def _output_path(out: str, erd: bool = False) -> Path:
    path = Path(out)
    allowed = (".nc", ".csv", ".erd") if erd else (".nc", ".csv")
    if path.suffix.lower() not in allowed:
        raise CommandError(f"{out}: output must end in .nc or .csv"
                           + (", or .erd (text ERD)" if erd else ""))
    return path


# ----------------------------------------------------------------------------- profile input
PROFILE_INPUT_HELP = ("profile .csv (distance_m,elevation_m), .nc, .erd (text ERD; channels = "
                      "wheel tracks) or .crg (OpenCRG surface; long section at --offset-m)")


def _add_profile_input_options(p) -> None:
    """--track (ERD channel) and --offset-m (OpenCRG lateral offset) of a profile input."""
    p.add_argument("--track", metavar="N|LABEL",
                   help="ERD channel to use: 1-based number or SHORTNAM label (default 1); "
                        "netCDF: the elevation variable (default elevation_m, else the one "
                        "1-D variable with a length unit)")
    p.add_argument("--offset-m", type=float, default=0.0, metavar="V",
                   help="OpenCRG: lateral offset of the wheel track from the reference line "
                        "[m], positive to the left (default 0)")


def _key_values(keys, choices=None):
    """argparse type of ``KEY=VALUE[,KEY=VALUE]`` (``keys``: the known keys; ``choices``: the
    values allowed per key, None: any non-empty text) -> dict; argparse names the option."""
    def parse(text: str) -> dict:
        out = {}
        for item in (i.strip() for i in str(text).split(",")):
            key, sep, value = (part.strip() for part in item.partition("="))
            if not item or not sep or not value:
                raise argparse.ArgumentTypeError(f"expected KEY=VALUE[,KEY=VALUE], got {text!r}")
            if key not in keys:
                raise argparse.ArgumentTypeError(f"unknown key {key!r} (known: {', '.join(keys)})")
            if choices is not None and value not in choices[key]:
                raise argparse.ArgumentTypeError(f"{key} must be one of "
                                                 f"{', '.join(choices[key])}, got {value!r}")
            out[key] = value
        return out
    return parse


#: ``roadpipe calibrate``'s names for a profile CSV's mapping and units (the reader's messages).
PROFILE_OPTIONS = {"columns": "--profile-columns", "distance": "--profile-units distance=UNIT",
                   "elevation": "--profile-units elevation=UNIT"}


def _add_profile_mapping_options(p) -> None:
    """--profile-columns and --profile-units: a profilometer's CSV as it comes
    (roadpipe.physics.formats.read_csv_profile; the survey config's ``profile`` block)."""
    p.add_argument("--profile-columns", metavar="distance_m=COL,elevation_m=COL",
                   type=_key_values(formats.PROFILE_COLUMNS + formats.PROFILE_POSITION_COLUMNS),
                   help="the profile CSV's column for each of distance_m and elevation_m "
                        "(default: those names), e.g. distance_m=Station,elevation_m=Elev; "
                        "and of the stations' lat/lon [WGS84 deg] if it has them (default: "
                        "lat, lon)")
    p.add_argument("--profile-units", metavar="distance=U,elevation=U",
                   type=_key_values(("distance", "elevation"),
                                    {"distance": ("auto", *formats.PROFILE_DISTANCE_UNITS),
                                     "elevation": ("auto", *formats.PROFILE_ELEVATION_UNITS)}),
                   help="units of the profile CSV's columns: distance m, mm, ft, in, km, mi; "
                        "elevation m, mm, in, ft (default auto: the unit the column's name "
                        "states, distance_m / elevation_m metres, Station_ft feet; a mapped "
                        "column that states none is refused; elevations not stated are refused "
                        "when no road in metres is that rough)")


def _read_input_profile(args, name: str, allow_irregular: bool = False):
    """The profile named by ``args.<name>`` (roadpipe.physics.formats.read_profile); notes on stderr."""
    path = getattr(args, name)
    mapped = getattr(args, "profile_units", None) or {}
    units = mapped.get("elevation", getattr(args, "elevation_units", None))
    ds = formats.read_profile(path, track=getattr(args, "track", None),
                         offset_m=getattr(args, "offset_m", 0.0), allow_irregular=allow_irregular,
                         elevation_units=None if units == "auto" else units,
                         columns=getattr(args, "profile_columns", None),
                         distance_units=mapped.get("distance"), unit_options=PROFILE_OPTIONS)
    for key in ("source_columns", "source_variables", "units_conversion", "resampling"):
        note = ds.attrs.get(key)
        if note and not str(note).startswith("none"):
            print(f"roadpipe {args.command}: note: {path}: {note}", file=sys.stderr)
    if units in (None, "auto"):   # every command's profile: no road in metres is this rough
        z = ds["elevation_m"].values
        hint = (_UNITS_HINT if hasattr(args, "elevation_units") else
                "State the unit: --profile-units elevation=mm (or convert the profile to metres)."
                if hasattr(args, "profile_units") else "Convert the profile to metres.")
        formats.check_elevation_scale(z, io.uniform_spacing(ds["distance_m"].values), path,
                                      hint=hint)
    return ds


# ----------------------------------------------------------------------------- iri / classify
ELEVATION_UNITS = ("auto", "m", "mm", "cm", "in", "ft")
ELEVATION_UNITS_HELP = (
    "unit of the profile's elevations: auto (default) takes the file's own (netCDF units "
    "attribute, ERD UNITSNAM; metres for CSV) and refuses values no road in metres has "
    f"(Gd(n0) above {formats.GD_N0_MAX_M3:.3g} m^3, 4x ISO 8608 class H's upper bound, or IRI "
    f"above {formats.IRI_MAX_M_PER_KM:g} m/km: elevations in mm?); a unit states it and is "
    "trusted (a CSV is converted; a file whose own unit differs is refused)")
_UNITS_HINT = ("State the unit: --elevation-units mm (or m to keep the values as metres).")


def _add_elevation_units_option(p) -> None:
    p.add_argument("--elevation-units", choices=ELEVATION_UNITS, default="auto",
                   help=ELEVATION_UNITS_HELP)


def _checked_profile(args, purpose: str):
    """(dataset, dx [m]) of the profile of `iri`/`classify` (``purpose``), refused when shorter
    than ``purpose`` needs or, with --elevation-units auto, rougher than a road in metres
    (:func:`_read_input_profile`, which every command's profile goes through)."""
    ds = _read_input_profile(args, "profile", allow_irregular=True)
    dx = io.uniform_spacing(ds["distance_m"].values)
    z = ds["elevation_m"].values
    formats.check_profile_length(z.size, dx, args.profile, purpose)
    return ds, dx


def _check_scale(args, z, dx, what: str = "") -> None:
    """formats.check_elevation_scale of one track unless the unit was stated."""
    if getattr(args, "elevation_units", "auto") == "auto":
        formats.check_elevation_scale(z, dx, f"{args.profile}{what}", hint=_UNITS_HINT)


def cmd_iri(args) -> int:
    ds, dx = _checked_profile(args, "iri")
    z = ds["elevation_m"].values
    if _wants_indices(args):
        return _cmd_iri_indices(args, ds, dx)
    result = assess.iri(z, dx, segment_m=args.segment_m)
    out = {
        "iri_m_per_km": result["iri_m_per_km"],
        "segments_iri_m_per_km": list(result["segments_iri_m_per_km"]),
        "segment_end_m": list(result["segment_end_m"]),
        "segment_m": args.segment_m,
    }
    if args.json:
        _print_json(out)
    else:
        print(f"IRI {out['iri_m_per_km']:.3f} m/km over {z.size * dx:g} m")
        for end, value in zip(out["segment_end_m"], out["segments_iri_m_per_km"]):
            print(f"  to {end:8.2f} m: {value:.3f} m/km")
    return 0


# Options of `iri` beyond one track's IRI (roughness indices): see _cmd_iri_indices.
_INDEX_OPTIONS = ("right", "left", "segment_mile", "localized_base_m", "threshold_m_per_km",
                  "sections", "localized_csv")


def _wants_indices(args) -> bool:
    return any(getattr(args, name, None) not in (None, False) for name in _INDEX_OPTIONS)


def _track(args, ds, column: str):
    """Elevation [m] of ``column``: a variable of the profile dataset, else a CSV column."""
    if column in ds:
        return np.asarray(ds[column].values, dtype=float)
    path = Path(args.profile)
    if path.suffix != ".csv":
        raise CommandError(f"{args.profile}: no track {column!r} (variables: "
                           f"{', '.join(map(str, ds.data_vars)) or 'none'})")
    cols = io.read_csv_columns(path, ["distance_m", column], position="distance_m")
    units = getattr(args, "elevation_units", "auto")
    if units not in (None, "auto"):      # the stated unit holds for every elevation column
        cols[column] = cols[column] * formats.length_factor(units, path, "stated elevation")
    x = ds["distance_m"].values
    if cols["distance_m"].shape == x.shape and np.allclose(cols["distance_m"], x, rtol=0,
                                                           atol=1e-9):
        return cols[column]
    if str(ds.attrs.get("resampling", "none")).startswith("none"):
        raise CommandError(f"{args.profile}: column {column} is not on the profile's stations")
    # irregular stationing resampled linearly (formats.read_profile): the same for this column
    return np.interp(x, cols["distance_m"], cols[column])


def _cmd_iri_indices(args, ds, dx) -> int:
    """`roadpipe iri` with a second track, 0.1-mile segments, localized roughness or sections.

    Segments are laid from the first station (roadpipe.physics.indices: station-based boundaries,
    last partial segment reported unless --partial drop); the one-track output without
    these options is assess.iri's, unchanged.
    """
    x = ds["distance_m"].values
    left = _track(args, ds, args.left) if args.left else ds["elevation_m"].values
    right = _track(args, ds, args.right) if args.right else None
    for name, z in ((args.left, left), (args.right, right)):
        if name and z is not None:
            _check_scale(args, z, dx, f" (track {name})")
    seg_m = args.segment_mile * indices.MILE_M if args.segment_mile else args.segment_m
    res = indices.two_track_indices(left, right, dx, segment_m=seg_m, start_m=float(x[0]),
                                    partial=args.partial)
    seg = res["segments"]
    partial_done = {"report": "reported", "drop": "dropped"}[args.partial]
    names = ["iri_left"] + (["iri_right", "mri", "hri"] if right is not None else [])
    out = {"iri_m_per_km": res["iri_left_m_per_km"], "tracks": 1 if right is None else 2}
    out.update({f"{n}_m_per_km": res[f"{n}_m_per_km"] for n in names})
    out["segment_m"] = seg_m
    out["segment_convention"] = ("from the first station; boundaries at multiples of "
                                 f"segment_m; last partial segment {partial_done}")
    out["segments"] = {"start_m": list(seg["start_m"]), "end_m": list(seg["end_m"]),
                       "length_m": list(seg["length_m"]), "partial": list(seg["partial"])}
    out["segments"].update({f"{n}_m_per_km": list(seg[n]) for n in names})
    main_index = "mri" if right is not None else "iri_left"

    local = None
    if args.localized_base_m is not None or args.threshold_m_per_km is not None \
            or args.localized_csv:
        base = args.localized_base_m or indices.LOCALIZED_BASE_M
        local = indices.localized_roughness(left, dx, args.threshold_m_per_km, right=right,
                                            base_m=base, start_m=float(x[0]),
                                            merge_gap_m=args.merge_gap_m)
        traces = [t for t in ("left", "right", "mri") if t in local]
        out["localized"] = {"base_m": local["base_m"], "window_samples": local["window_samples"],
                            "threshold_m_per_km": args.threshold_m_per_km,
                            "merge_gap_m": args.merge_gap_m}
        for t in traces:
            out["localized"][t] = {k: local[t][k] for k in ("max_m_per_km", "max_at_m", "exceedances")}

    sections = None
    if args.sections:
        sections = indices.homogeneous_sections(
            seg[main_index], lengths=seg["length_m"], start=float(x[0]),
            min_length=args.section_min_m, alpha=args.section_alpha,
            min_difference=args.section_min_difference)
        out["sections_of"] = f"{main_index} per segment"
        out["sections"] = [{"start_m": d["start"], "end_m": d["end"], "n_segments": d["n_segments"],
                            "mean_m_per_km": d["mean"], "std_m_per_km": d["std"]} for d in sections]

    if args.localized_csv:
        path = Path(args.localized_csv)
        if path.suffix != ".csv":
            raise CommandError(f"{args.localized_csv}: --localized-csv must end in .csv")
        cols = {"distance_m": local["station_m"]}
        cols.update({("continuous_mri_m_per_km" if t == "mri" else f"continuous_iri_{t}_m_per_km"):
                     local[t]["iri_m_per_km"] for t in traces})
        io.write_csv_columns(path, cols)

    if args.json:
        _print_json(out)
        return 0
    length = x.size * dx
    if right is None:
        print(f"IRI {out['iri_m_per_km']:.3f} m/km over {length:g} m")
    else:
        print(f"IRI left {out['iri_left_m_per_km']:.3f}, right {out['iri_right_m_per_km']:.3f}, "
              f"MRI {out['mri_m_per_km']:.3f}, HRI {out['hri_m_per_km']:.3f} m/km over {length:g} m")
    print(f"segments of {seg_m:g} m from station {x[0]:g} (last partial {partial_done}), m/km:")
    heads = {"iri_left": "IRI" if right is None else "left", "iri_right": "right",
             "mri": "MRI", "hri": "HRI"}
    print("  " + f"{'start':>9s} {'end':>9s} " + " ".join(f"{heads[n]:>7s}" for n in names))
    for k in range(seg["start_m"].size):
        flag = "  partial" if seg["partial"][k] else ""
        print("  " + f"{seg['start_m'][k]:9.2f} {seg['end_m'][k]:9.2f} "
              + " ".join(f"{seg[n][k]:7.3f}" for n in names) + flag)
    if local is not None:
        thr = args.threshold_m_per_km
        print(f"localized roughness: continuous IRI over {local['base_m']:g} m "
              f"({local['window_samples']} samples)"
              + (f", threshold {thr:g} m/km" if thr is not None else ""))
        for t in traces:
            loc = out["localized"][t]
            print(f"  {t}: max {loc['max_m_per_km']:.3f} m/km at {loc['max_at_m']:.2f} m"
                  + (f"; {len(loc['exceedances'])} exceedance(s)" if thr is not None else ""))
            for e in loc["exceedances"]:
                print(f"    {e['start_m']:9.2f} to {e['end_m']:9.2f} m ({e['length_m']:.2f} m), "
                      f"peak {e['peak_m_per_km']:.3f} m/km at {e['peak_at_m']:.2f} m")
    if sections is not None:
        print(f"homogeneous sections of {out['sections_of']} (AASHTO cumulative difference):")
        for d in out["sections"]:
            print(f"  {d['start_m']:9.2f} to {d['end_m']:9.2f} m: {d['n_segments']:3d} segments, "
                  f"mean {d['mean_m_per_km']:.3f} m/km (sd {d['std_m_per_km']:.3f})")
    return 0


def cmd_classify(args) -> int:
    ds, dx = _checked_profile(args, "classify")
    note = formats.classify_length_note(ds["elevation_m"].size, dx)
    if note:
        print(f"roadpipe classify: note: {args.profile}: {note}", file=sys.stderr)
    result = assess.classify_profile(ds["elevation_m"].values, dx)
    if args.json:
        _print_json(result)
    else:
        print(f"ISO 8608 class {result['iso_class']} (Gd(n0) = {result['gd_n0_m3']:.3g} m^3)")
    return 0


# ----------------------------------------------------------------------------- simulate / vehicle
def _vehicle_params(path):
    return vehicle.load_parameters(path)     # ValueError naming `path` when it is not usable


def cmd_simulate(args) -> int:
    out = _output_path(args.out)
    ds_road = _read_input_profile(args, "road")
    params = _vehicle_params(args.vehicle)
    roads = ds_road[["elevation_m"]].expand_dims(road_case=[0])
    sim_cfg = {
        "internal_rate_hz": args.internal_rate_hz,
        "antialias": not args.no_antialias,
        "extraneous_forces": args.extraneous_forces,
        "force_seed": args.seed,
    }
    ds = simulation.drive(
        roads, "road_case", [args.speed_kmh], params, sim_cfg,
        payload_fractions=[args.payload_fraction], noise_to_signal=[args.noise_to_signal],
        noise_seed=args.seed,
    ).isel(record=0, drop=True)
    ds = ds.drop_vars([v for v in ("case", "speed_kmh", "payload_fraction", "noise_to_signal") if v in ds])
    ds.attrs.update(speed_kmh=args.speed_kmh, payload_fraction=args.payload_fraction,
                    noise_to_signal=args.noise_to_signal, source_road=str(args.road))
    time = ds["distance_m"].values / (args.speed_kmh / 3.6)
    time = time - time[0]
    if out.suffix == ".nc":
        ds["time_s"] = ("distance_m", time, {"units": "s", "long_name": "time since the start"})
        io.write_netcdf(ds, out)
    else:
        columns = {"distance_m": ds["distance_m"].values, "time_s": time}
        columns.update({k: ds[k].values for k in ds.data_vars})
        io.write_csv_columns(out, columns)
    return 0


def cmd_vehicle(args) -> int:
    if args.check is not None:
        if args.vehicle is not None and args.vehicle != args.check:
            raise CommandError("give the vehicle once: --check FILE or --vehicle FILE")
        return _check_vehicle(args)
    params = _vehicle_params(args.vehicle)
    truck = vehicle.assemble_lpp(params, payload_fraction=args.payload_fraction)
    m = vehicle.modes(truck)
    result = {
        "vehicle": truck.name,
        "payload_fraction": args.payload_fraction,
        "modes_hz": [float(f) for f in m["natural_hz"]],
        "damped_hz": [float(f) for f in m["damped_hz"]],
        "damping_ratio": [float(f) for f in m["damping_ratio"]],
        "labels": list(m["label"]),
        "undamped_modes_hz": [float(f) for f in m["undamped"]["frequency_hz"]],
        "wheelbase_m": truck.wheelbase_m,
    }
    if args.json:
        _print_json(result)
    else:
        print(f"{truck.name}: {truck.n_dof} DOF, wheelbase {truck.wheelbase_m:g} m")
        for label, f, zeta in zip(result["labels"], result["modes_hz"], result["damping_ratio"]):
            print(f"  {label:<18s} {f:8.3f} Hz  damping ratio {zeta:.3f}")
    return 0


def _check_vehicle(args) -> int:
    """``roadpipe vehicle --check FILE``: the file read as the project reads it (a one-line
    refusal, exit 2, when it cannot be), and what follows from it: what was given and what
    assumed (:func:`roadpipe.physics.vehicle.with_defaults`), the derived quantities against
    their plausible ranges, where each accelerometer is, the modes empty and at
    ``--payload-fraction``, and what a payload fraction means in kg for this vehicle."""
    raw = vehicle.read_parameter_file(args.check)
    params = vehicle.load_parameters(args.check)
    _, assumed = vehicle.with_defaults(raw)
    derived = vehicle.plausibility(params)
    gvm = vehicle.gross_vehicle_mass(params)
    sensors = {"accel_sprung_mps2": float((params.get("sensors") or {}).get("accel_sprung_mps2", 0.0)),
               "accel_front_axle_mps2": "front axle", "accel_rear_axle_mps2": "rear axle"}
    loads = sorted({0.0, float(args.payload_fraction)})
    modes = {}
    for load in loads:
        m = vehicle.modes(vehicle.assemble_lpp(params, payload_fraction=load))
        modes[f"{load:g}"] = [{"label": lab, "natural_hz": float(f), "damping_ratio": float(z)}
                              for lab, f, z in zip(m["label"], m["natural_hz"], m["damping_ratio"])]
    result = {
        "vehicle": str(params.get("name")), "file": str(args.check), "ok": True,
        "assumed": assumed,
        "derived": {k: {"value": v, "plausible": list(vehicle.PLAUSIBLE[k][:2]),
                        "unit": vehicle.PLAUSIBLE[k][2]} for k, v in derived.items()},
        "sensors": sensors,
        "payload": {"definition": "payload_fraction = payload mass / unladen gross mass (body + "
                                  "axles + the seated driver); added to the body at its c.o.g.",
                    "unladen_gross_mass_kg": gvm},
        "modes": modes,
    }
    if args.json:
        _print_json(result)
        return 0
    print(f"{result['vehicle']} ({args.check}): valid")
    print("assumed (not in the file):" if assumed else "assumed: nothing (every key given)")
    for line in assumed:
        print(f"  {line}")
    print("derived (plausible range):")
    for k, d in result["derived"].items():
        lo, hi = d["plausible"]
        print(f"  {k:<26s} {d['value']:10.4g} {d['unit']:<3s} ({lo:g}-{hi:g})")
    x = sensors["accel_sprung_mps2"]
    where = "at the c.o.g." if x == 0 else f"{abs(x):g} m {'ahead of' if x > 0 else 'behind'} the c.o.g."
    print(f"sensors: accel_sprung_mps2 on the body {where}; the axle channels on their axles")
    print(f"payload: fraction of the unladen gross mass {gvm:.6g} kg (0.1 = {0.1 * gvm:.6g} kg)")
    for load, rows in modes.items():
        print(f"modes at payload {load}:")
        for r in rows:
            print(f"  {r['label']:<26s} {r['natural_hz']:8.3f} Hz  damping ratio {r['damping_ratio']:.3f}")
    return 0


# ----------------------------------------------------------------------------- parser
class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (no usage dump) and exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="roadpipe",
        description="Road-condition assessment from vehicle accelerations (Ngwangwa et al. 2010).",
    )
    parser.add_argument("--version", action="version", version=f"roadpipe {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("road", help="synthesise an ISO 8608 road profile")
    p.add_argument("--iso-class", required=True, help="ISO 8608 class A..H")
    p.add_argument("--bound", choices=["lower", "mean", "upper"], default="mean")
    p.add_argument("--length-m", type=positive_arg("--length-m"), default=512.0)
    p.add_argument("--dx-m", type=positive_arg("--dx-m"), default=0.25)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--band-cpm", type=positive_arg("--band-cpm"), nargs=2, metavar=("N_MIN", "N_MAX"))
    p.add_argument("--pothole-at-m", type=float, help="add the paper's pothole (Eq. 12) here")
    p.add_argument("--out", required=True, help="output file, .nc, .csv or .erd (text ERD, metres)")
    p.set_defaults(func=cmd_road)

    p = sub.add_parser("iri", help="International Roughness Index of a profile (ASTM E1926)")
    p.add_argument("profile", help=PROFILE_INPUT_HELP + "; irregular stationing is resampled "
                   "linearly to the mean spacing")
    _add_profile_input_options(p)
    _add_elevation_units_option(p)
    p.add_argument("--segment-m", type=positive_arg("--segment-m"), default=20.0)
    p.add_argument("--json", action="store_true")
    g = p.add_argument_group("two tracks, standard segments, localized roughness, sections "
                             "(roadpipe.physics.indices; segments from the first station)")
    g.add_argument("--right", metavar="COLUMN",
                   help="right wheel-track elevation column/variable [m]: adds MRI and HRI")
    g.add_argument("--left", metavar="COLUMN",
                   help="left wheel-track column/variable [m] (default elevation_m)")
    g.add_argument("--segment-mile", type=positive_arg("--segment-mile"), metavar="MILES",
                   help="segment length in miles (e.g. 0.1 = 160.9344 m); overrides --segment-m")
    g.add_argument("--partial", choices=["report", "drop"], default="report",
                   help="the last, shorter segment (default: report it, flagged)")
    g.add_argument("--localized-base-m", type=positive_arg("--localized-base-m"),
                   help="continuous IRI over this base [m] (default 7.62 = 25 ft)")
    g.add_argument("--threshold-m-per-km", type=positive_arg("--threshold-m-per-km"),
                   help="list where the continuous IRI (MRI with two tracks) exceeds this")
    g.add_argument("--merge-gap-m", type=float, default=0.0,
                   help="merge exceedances separated by at most this [m] (default 0: contiguous)")
    g.add_argument("--localized-csv", metavar="FILE",
                   help="write the continuous IRI traces to this .csv")
    g.add_argument("--sections", action="store_true",
                   help="homogeneous sections of the per-segment IRI (MRI with two tracks)")
    g.add_argument("--section-min-m", type=positive_arg("--section-min-m"),
                   help="shortest section [m] (default 3 segments)")
    g.add_argument("--section-alpha", type=positive_arg("--section-alpha"), default=0.05,
                   help="significance level of a section boundary (default 0.05)")
    g.add_argument("--section-min-difference", type=float, default=0.0,
                   help="smallest difference of means worth a boundary [m/km] (default 0)")
    p.set_defaults(func=cmd_iri)

    p = sub.add_parser("classify", help="ISO 8608 class of a profile from its PSD")
    p.add_argument("profile", help=PROFILE_INPUT_HELP + "; irregular stationing is resampled "
                   "linearly to the mean spacing")
    _add_profile_input_options(p)
    _add_elevation_units_option(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_classify)

    p = sub.add_parser("simulate", help="drive the paper's truck over a profile; log its accelerations")
    p.add_argument("road", help=PROFILE_INPUT_HELP)
    _add_profile_input_options(p)
    p.add_argument("--speed-kmh", type=positive_arg("--speed-kmh", MAX_SPEED_KMH), required=True)
    p.add_argument("--out", required=True, help="output file, .csv or .nc")
    p.add_argument("--vehicle", help="packaged vehicle name or parameter YAML "
                   "(default: haul_truck, the paper's truck)")
    p.add_argument("--payload-fraction", type=float, default=0.0, help="payload / unladen GVW")
    p.add_argument("--extraneous-forces", action="store_true",
                   help="add engine/driveline and tyre non-uniformity forces (seeded)")
    p.add_argument("--noise-to-signal", type=float, default=0.0,
                   help="band-limited (1-25 Hz) sensor noise, rms relative to each channel")
    p.add_argument("--seed", type=int, default=0, help="seed of forces and noise")
    p.add_argument("--internal-rate-hz", type=float, default=2000.0)
    p.add_argument("--no-antialias", action="store_true", help="sample without the low-pass")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("vehicle", help="natural frequencies of a vehicle model; --check a "
                       "parameter file")
    p.add_argument("--vehicle", help="packaged vehicle name or parameter YAML "
                   "(default: haul_truck, the paper's truck)")
    p.add_argument("--check", metavar="FILE",
                   help="check a vehicle parameter file (or packaged name): what it gives, what "
                        "is assumed, derived quantities against plausible ranges, sensors, "
                        "modes, the payload's reference mass; exit 2 with one line if invalid")
    p.add_argument("--payload-fraction", type=float, default=0.0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_vehicle)

    for register in _EXTRA_COMMANDS:
        register(sub)
    return parser


#: Functions adding further subcommands (simulate, vehicle, reconstruct) to the parser.
_EXTRA_COMMANDS: list = []


def _register_reconstruct(sub):
    add_subcommand(sub)


_EXTRA_COMMANDS.append(_register_reconstruct)


def _register_calibrate(sub):
    """``roadpipe calibrate``: a vehicle calibrated on a known road (roadpipe.estimators.selfcal)."""
    p = sub.add_parser(
        "calibrate",
        help="calibrate the vehicle on a road of known profile; save it with the models",
        description="Fit payload and vehicle factors to a calibration record driven over a "
                    "measured profile (roadpipe.estimators.selfcal.calibrate_on_known_road); write "
                    "DIR/vehicle/calibrated.yaml and list it in DIR/MANIFEST.json under "
                    "\"vehicle\" (reconstruct --method kalman uses it). The record need not "
                    "start at the profile's zero: where it lies on the profile (its offset, and "
                    "its distance scale) is found first by cross-correlation over the whole "
                    "profile, then refined with the factors within --max-offset-m; the output "
                    "says how it was found; when the profile CSV has lat/lon columns and the "
                    "record GPS fixes, the search starts where the fixes lie on the profile "
                    "(within +-15 m of it). A relative rms residual above 10 % of the record's "
                    "rms is warned as a poor fit (misalignment, a noisy speed, the wrong "
                    "profile) before any factor on its bound.")
    p.add_argument("record", help="acceleration record as `roadpipe reconstruct` reads it: "
                                  "CSV (or .nc) with distance_m, or time_s with speed_kmh, and "
                                  "accel_* columns [m/s^2]")
    p.add_argument("--profile", required=True, help="the road's measured " + PROFILE_INPUT_HELP)
    _add_profile_input_options(p)
    _add_profile_mapping_options(p)
    p.add_argument("--vehicle", help="nominal vehicle: packaged name or parameter YAML "
                   "(default: haul_truck)")
    p.add_argument("--speed-kmh", type=positive_arg("--speed-kmh", MAX_SPEED_KMH),
                   help="constant speed [km/h]; default: the record's speed_kmh column or "
                        "distance_m/time_s")
    p.add_argument("--channels", metavar="C1,C2",
                   help="acceleration columns to fit (default: those of accel_sprung_mps2, "
                        "accel_pitch_radps2, accel_front_axle_mps2, accel_rear_axle_mps2 in "
                        "the record)")
    add_unit_arguments(p)
    p.add_argument("--record-offset-m", type=float, metavar="M",
                   help="the record's start on the profile, as known [m]: its sample at "
                        "distance x is the vehicle at x + M of the profile's stationing (a log "
                        "started 30 m before the profile's zero: -30); the centre of the "
                        "search, where the fit starts when the search finds no clear peak, "
                        "and with --no-offset the offset itself (default 0)")
    p.add_argument("--search-m", type=float, metavar="M",
                   help="half-width of the search for the record's offset about "
                        "--record-offset-m [m] (default: the longer of profile and record, "
                        "the whole profile; 0: no search, the fit alone within --max-offset-m)")
    p.add_argument("--no-scale", action="store_true",
                   help="do not apply the distance scale the search finds (default: applied "
                        "to the record's distances and speeds when it moves the record's end "
                        "by more than 0.05 m)")
    p.add_argument("--no-offset", action="store_true",
                   help="do not search or fit an along-road offset of the record against the "
                        "profile (it is --record-offset-m)")
    p.add_argument("--max-offset-m", type=positive_arg("--max-offset-m"), default=5.0,
                   help="refinement window [m]: the fitted offset stays within this of the "
                        "search's estimate (default 5)")
    p.add_argument("--estimate-sensor-position", choices=calibrate.SENSOR_POSITION_CHOICES,
                   default="auto",
                   help="fit the body accelerometer's position along the body [m ahead of the "
                        "c.o.g.] with the factors and write it to the calibrated vehicle's "
                        "sensors block: yes, no, or auto (default): when the vehicle file does "
                        "not declare it (a sensor taken for being at the c.o.g. but 1.5 m "
                        "ahead left a bus's fit at 13x the noise)")
    p.add_argument("--estimate-cog", action="store_true",
                   help="fit the c.o.g.'s position along the body too (the axle distances, "
                        "wheelbase fixed); off by default: see config/README.md for how well "
                        "one body accelerometer tells it")
    p.add_argument("--allow-bounds", action="store_true",
                   help="write the vehicle even when a factor sits on its bound")
    p.add_argument("--models", required=True, metavar="DIR",
                   help="models directory: writes DIR/vehicle/calibrated.yaml, updates "
                        "DIR/MANIFEST.json")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=cmd_calibrate)


def cmd_calibrate(args) -> int:
    return calibrate.calibrate_command(args, _read_input_profile, CommandError, _print_json)


_EXTRA_COMMANDS.append(_register_calibrate)


def _register_fleet(sub):
    """``roadpipe fleet run`` / ``roadpipe fleet simulate``: the fleet map's workflow and its
    simulated example fleet (roadpipe.applications.fleet, fleet_simulate)."""
    p = sub.add_parser(
        "fleet", help="a road-condition map from a fleet's passes, kept up to date day by day",
        description="run: the fleet workflow (workflow/Snakefile.fleet) on config/fleet.yaml "
                    "and the --configfile overlays; only the days not yet processed (and the "
                    "map) run. simulate: write a simulated fleet's pass files.")
    fsub = p.add_subparsers(dest="fleet_command", required=True)
    r = fsub.add_parser("run", help="run the fleet workflow; print its summary line",
                        description="Runs snakemake on the fleet workflow's target all: each "
                                    "day's pass files, the link references, each day's "
                                    "summary, the map. Exit status: snakemake's.")
    r.add_argument("--configfile", nargs="+", default=[], metavar="FILE",
                   help="config overlays on config/fleet.yaml (e.g. your drives_dir, network, "
                        "vehicles)")
    r.add_argument("-j", "--jobs", type=int, default=2, help="cores (default 2)")
    r.add_argument("-n", "--dry-run", action="store_true",
                   help="list the jobs that would run (e.g. after adding a day)")
    r.add_argument("snakemake_args", nargs="*", metavar="-- SNAKEMAKE_ARG",
                   help="further snakemake options after --, e.g. -- --executor slurm "
                        "--group-components drives=10 summaries=30")
    r.set_defaults(func=cmd_fleet_run)
    # parsed by roadpipe.applications.fleet_simulate.main (cli.main hands it the arguments)
    fsub.add_parser("simulate", help="write a simulated fleet (network, vehicles, pass files "
                                     "by day, truth): roadpipe fleet simulate --help")


def cmd_fleet_run(args) -> int:
    import subprocess

    import yaml

    from roadpipe.applications import fleet

    cmd = fleet.workflow_command(args.configfile, args.jobs, args.dry_run, args.snakemake_args)
    proc = subprocess.run(cmd)
    if proc.returncode != 0 or args.dry_run:
        return proc.returncode
    cfg = yaml.safe_load((fleet.workflow_file().parents[1] / "config" / "fleet.yaml").read_text())
    for f in args.configfile:
        cfg.update(yaml.safe_load(Path(f).read_text()) or {})
    out = Path(cfg["results_dir"]) / "map"
    summary = json.loads((out / fleet.MAP_FILES["summary"]).read_text())
    print(fleet.summary_line(summary, out / fleet.MAP_FILES["map"]))
    return 0


_EXTRA_COMMANDS.append(_register_fleet)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:2] == ["fleet", "simulate"]:   # its own parser (roadpipe.applications.fleet_simulate)
        from roadpipe.applications import fleet_simulate

        return int(fleet_simulate.main(argv[2:]) or 0)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (CommandError, ValueError, OSError) as exc:
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else exc.__class__.__name__
        print(f"roadpipe {args.command}: error: {message}", file=sys.stderr)
        return 2




# ----------------------------------------------------------------------------- reconstruct
def _result_line(summary: dict, out) -> str:
    """The command's one-line result on stdout."""
    sel = summary["selection"]
    if summary["model"]["family"] == "kalman":
        iv, p = summary["iri_interval_m_per_km"], summary["class_probabilities"]
        return (f"ISO 8608 class {summary['iso_class']} (probability "
                f"{p[summary['iso_class']]:.2f}), IRI {iv['median']:.2f} m/km "
                f"({100 * iv['level']:.0f} % interval {iv['low']:.2f}-{iv['high']:.2f}) over "
                f"{summary['samples']} samples; {summary['protocol']}, payload "
                f"{summary['model']['payload_fraction']:.3f} GVW; "
                f"{len(summary['defects'])} depression(s) -> {out}")
    if sel["confidence"] is None:
        how = (f"{summary['model']['family']}, one model for every class, speed "
               f"{summary['speed']['min_kmh']:.3g}-{summary['speed']['max_kmh']:.3g} km/h "
               "at every sample")
    else:
        how = (f"class {summary['model']['class']} network (confidence "
               f"{sel['confidence']:.2f})")
    return (f"ISO 8608 class {summary['iso_class']} (Gd(n0) = {summary['gd_n0_m3']:.3g} m^3), "
            f"IRI {summary['iri_m_per_km']:.2f} m/km over {summary['samples']} samples; "
            f"{summary['protocol']}, {how}; "
            f"{len(summary['defects'])} depression(s) -> {out}")


def add_unit_arguments(p) -> None:
    """The record's unit options (``--accel-units``, ``--time-units``, ``--speed-units``,
    ``--gravity``): each decided from the file by default (the rules of
    :mod:`roadpipe.reconstruction.units`), stated here when the data cannot tell."""
    from roadpipe.reconstruction import units

    p.add_argument("--accel-units", choices=units.ACCEL_UNIT_CHOICES, default="auto",
                   help="unit of the acceleration columns (default auto: m/s^2 as the names "
                        "say, refused with the evidence when the data look like g)")
    p.add_argument("--time-units", choices=units.TIME_UNIT_CHOICES, default="auto",
                   help="unit of time_s (default auto: seconds, refused when the sampling "
                        "rate says milliseconds or microseconds)")
    p.add_argument("--speed-units", choices=units.SPEED_UNIT_CHOICES, default="auto",
                   help="unit of speed_kmh (default auto: km/h, refused when a distance_m "
                        "column says m/s)")
    p.add_argument("--gravity", choices=units.GRAVITY_CHOICES, default="auto",
                   help="auto (default): subtract a channel's mean when it sits at the gravity "
                        "level (9.81 m/s^2), refuse another static level; remove: always "
                        "subtract the mean; keep: never")


def unit_choices(args) -> dict:
    """The unit options of :func:`add_unit_arguments` as ``read_record``'s ``units``."""
    return {k: getattr(args, k) for k in ("accel_units", "time_units", "speed_units", "gravity")}


def _run_kwargs(args) -> dict:
    return dict(speed_kmh=args.speed_kmh, models_dir=args.models, method=args.method,
                protocol=args.protocol, segment_m=args.segment_m,
                allow_extrapolation=args.allow_extrapolation,
                sensor_delay_s=args.sensor_delay_s, profile_format=args.profile_format,
                vehicle=args.vehicle, selfcal=not args.no_selfcal, samples=args.samples,
                seed=args.seed, figures=not args.no_figures,
                noise_to_signal=args.noise_to_signal, selfcal_segment_m=args.selfcal_segment_m,
                units=unit_choices(args), distance_scale=getattr(args, "distance_scale", None))


def _cmd(args) -> int:
    jobs = check_jobs(default_jobs() if args.jobs is None else args.jobs)
    paths, batch = expand_inputs(args.input)
    if getattr(args, "join_max_gap_s", None) is not None and not args.join:
        raise CommandError("--join-max-gap-s is for --join only")
    if batch and not args.join:
        return _cmd_many(args, paths, jobs)
    progress = None if args.quiet else (lambda msg: print(f"roadpipe reconstruct: {msg}",
                                                          file=sys.stderr, flush=True))
    if args.join:   # the files of one trip: one record, one output as for one file
        if progress is not None:
            progress(f"joining {len(paths)} file(s) of one trip")
        summary = run_joined(paths, args.out, max_gap_s=args.join_max_gap_s, progress=progress,
                             **_run_kwargs(args))
    else:
        summary = run(paths[0], args.out, progress=progress, **_run_kwargs(args))
    if not args.quiet:
        for w in summary["warnings"]:
            print(f"roadpipe reconstruct: warning: {w}", file=sys.stderr)
        print(_result_line(summary, args.out))
    return 0


def batch_line(results, wall_s: float) -> str:
    """The batch's one summary line: files, done, refused, km of road [km] (the reconstructed
    spans of the files done, ``summary["reconstructed_span_m"]``) in wall time [s] and the
    rate [km/s], e.g. ``roadpipe reconstruct: 36 files, 35 done, 1 refused, 35.2 km of road in
    7.1 s (5.0 km/s)``."""
    done = [r["summary"] for r in results if r["error"] is None]
    km = sum(s["reconstructed_span_m"][1] - s["reconstructed_span_m"][0] for s in done) / 1000.0
    rate = km / wall_s if wall_s > 0 else float("inf")
    return (f"roadpipe reconstruct: {len(results)} files, {len(done)} done, "
            f"{len(results) - len(done)} refused, {km:.1f} km of road in {wall_s:.1f} s "
            f"({rate:.1f} km/s)")


def _cmd_many(args, paths, jobs: int) -> int:
    """Several files (or a pattern): one folder each under --out, ``jobs`` worker processes
    (each loads the models once), a progress bar, then the summary line (:func:`batch_line`,
    stderr; not with --quiet) and, if any file was refused, 'N of M files refused' (exit 2)."""
    import time

    from tqdm import tqdm

    def report(item):
        if item["error"] is not None:
            tqdm.write(f"roadpipe reconstruct: error: {item['error']}", file=sys.stderr)
        elif not args.quiet:
            for w in item["summary"]["warnings"]:
                tqdm.write(f"roadpipe reconstruct: warning: {item['input']}: {w}", file=sys.stderr)
            tqdm.write(_result_line(item["summary"], item["out"]), file=sys.stdout)

    start = time.perf_counter()
    results = run_many(paths, args.out, on_result=report, progress_bar=not args.quiet,
                       jobs=jobs, **_run_kwargs(args))
    wall_s = time.perf_counter() - start
    refused = sum(r["error"] is not None for r in results)
    if not args.quiet:
        print(f"{batch_line(results, wall_s)} -> {Path(args.out)}/<file stem>/", file=sys.stderr)
    if refused:
        print(f"roadpipe reconstruct: error: {refused} of {len(results)} files refused",
              file=sys.stderr)
        return 2
    return 0


def add_subcommand(sub) -> None:
    """Register ``roadpipe reconstruct`` on the CLI's subparsers (``cli._EXTRA_COMMANDS``)."""
    from roadpipe.applications.cli import positive_arg

    p = sub.add_parser(
        "reconstruct",
        help="road profile, ISO 8608 class and IRI from an acceleration record",
        description="Reconstruct the road profile from a vehicle's accelerations with the "
                    "workflow's trained models; write profile.csv, profile.nc, summary.json, "
                    "profile.png and psd.png to OUTDIR (all or nothing). One input file: "
                    "OUTDIR is its folder. Several files or a glob pattern (quoted, e.g. "
                    "'logs/*.csv', or expanded by the shell): --jobs worker processes (default "
                    "one per CPU) each load the models once, a progress bar runs on a "
                    "terminal, and each file goes to OUTDIR/<file stem>/; the command ends "
                    "with one summary line (files, done, refused, km of road, wall time, "
                    "km/s); a refused file gets one error line naming it and no folder, the "
                    "others go on, and the command ends with 'N of M files refused' and exit "
                    "status 2. With --join the files are back-to-back parts of one trip: "
                    "joined into one record, OUTDIR is its folder as for one file.")
    p.add_argument("input", nargs="+",
                   help="CSV with a header (or .nc): distance_m or time_s, and the "
                        "acceleration columns as `roadpipe simulate` writes them "
                        "[m/s^2]; time_s with a speed_kmh column (empty on rows without "
                        f"a GPS value, gaps up to {MAX_SPEED_GAP_S:g} s bridged) is a "
                        "time-logged drive. Several files, or glob patterns (*, ?, [..], "
                        "** recursive) expanded here when the shell did not")
    p.add_argument("--speed-kmh", type=positive_arg("--speed-kmh", MAX_SPEED_KMH),
                   help="constant speed [km/h]; default: a speed_kmh column, or distance_m/time_s")
    p.add_argument("--models", default="results/models",
                   help="models directory with MANIFEST.json (default: results/models, relative "
                        "to the current directory)")
    p.add_argument("--method", choices=list(DEFAULT_PROTOCOLS), default=None,
                   help="model kind (default: kalman, model-based, needs no trained models, "
                        "self-calibrates the vehicle on the record and gives IRI intervals and "
                        "class probabilities; range is one learned model for every speed and "
                        "class, with the speed at every sample, fast; network and linear are per "
                        "class and grid speed; a --protocol alone implies its method)")
    p.add_argument("--protocol", choices=sorted({p_ for _, p_ in ROUTES} | {"open_loop"}),
                   default=None,
                   help="default per method: " + ", ".join(
                       f"{m} -> {p_}" for m, p_ in DEFAULT_PROTOCOLS.items())
                   + "; --method network also runs closed_loop; open_loop is refused (needs "
                     "the true profile)")
    p.add_argument("--segment-m", type=positive_arg("--segment-m"), default=20.0,
                   help="IRI segment length [m] (default 20)")
    p.add_argument("--sensor-delay-s", type=float, default=0.0,
                   help="known delay of the logger's accelerations [s], >= 0 (default 0): a "
                        "sample logged at t is taken as the vehicle at t - delay, i.e. moved "
                        "back by delay x speed")
    p.add_argument("--distance-scale", default="none",
                   help="none (default): the stations are the integrated speed, corrected by "
                        "the GPS track when the record has lat/lon; a number: multiply the "
                        "record's distances and speed by it (an odometer's known factor); "
                        "auto: estimate the scale from the accelerations (the wheelbase delay, "
                        "with the vehicle of --method kalman), reported with its standard error")
    add_unit_arguments(p)
    p.add_argument("--join", action="store_true",
                   help="the files given are back-to-back parts of ONE trip (a logger that "
                        "rotates its file): joined in time order (sorted by their start "
                        "time) into one record and written to --out as one file's outputs, "
                        "so no road is lost at the boundaries (each file alone loses the "
                        "model's tap window at both its ends). Needs absolute times (epoch "
                        "seconds or ISO-8601 date-times in time_s); files that do not abut, "
                        "a time starting at 0 or different columns are refused in one line")
    p.add_argument("--join-max-gap-s", type=positive_arg("--join-max-gap-s"), default=None,
                   metavar="S",
                   help="--join: largest gap [s] between one file's last sample and the next "
                        "file's first (default: 3 sample steps; a seamless rotation is 1)")
    p.add_argument("--allow-extrapolation", action="store_true",
                   help="outside the trained speed range use the nearest trained speed (range "
                        "models: report the stretches outside with the speed clipped instead "
                        "of masking them), and accept amplitudes outside the trained range, "
                        "with a warning")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--no-figures", action="store_true",
                   help="write profile.csv, profile.nc and summary.json only (no profile.png, "
                        "psd.png: ~3/4 of the time of a survey drive)")
    p.add_argument("--profile-format", choices=["csv", "erd"], default="csv",
                   help="erd: also write the profile as profile.erd (text ERD, metres, for "
                        "ProVAL & co.); profile.csv stays (default csv)")
    p.add_argument("--vehicle", default=None,
                   help="--method kalman: the vehicle, a packaged name or a YAML file (default: "
                        f"the models directory's {CALIBRATED_VEHICLE} when MANIFEST.json lists "
                        f"it, else the packaged {DEFAULT_KALMAN_VEHICLE})")
    p.add_argument("--no-selfcal", action="store_true",
                   help="--method kalman: do not estimate payload and vehicle factors from the "
                        "record (= --protocol kalman)")
    p.add_argument("--samples", type=int, default=KalmanSettings.samples,
                   help=f"--method kalman: posterior draws for the IRI interval and the class "
                        f"probabilities (default {KalmanSettings.samples})")
    p.add_argument("--seed", type=int, default=0,
                   help="--method kalman: seed of the posterior draws (default 0)")
    p.add_argument("--noise-to-signal", type=positive_arg("--noise-to-signal"),
                   default=KalmanSettings.noise_to_signal,
                   help="--method kalman --no-selfcal: sensor noise rms the smoother assumes, "
                        f"relative to each channel's rms (default {KalmanSettings.noise_to_signal:g})")
    p.add_argument("--selfcal-segment-m", type=positive_arg("--selfcal-segment-m"),
                   default=KalmanSettings.selfcal_segment_m,
                   help="--method kalman: segment length of the self-calibration's likelihood "
                        f"[m] (default {KalmanSettings.selfcal_segment_m:g}; the record needs two)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="several files: worker processes running them side by side, each "
                        "loading the models once (default: the CPUs this process may use; 1: "
                        "one after the other in this process); the outputs are the same")
    p.add_argument("-o", "--out", required=True,
                   help="output directory: one input file -> its outputs in OUT itself; "
                        "several files or a pattern -> OUT/<file stem>/ for each (two files "
                        "of the same stem are refused)")
    p.set_defaults(func=_cmd)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
