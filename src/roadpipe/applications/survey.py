"""Your own vehicle and your own roads: the survey workflow (``workflow/Snakefile.survey``).

A survey config (``config/survey.yaml``) names a vehicle as its data sheet gives it (the
NOMINAL vehicle the user believes in: a packaged parameter file such as ``passenger_car``, or a
path), a calibration stretch, the logger's column mapping and how the example's drives are
drawn. The pieces, each reusing the library:

- :func:`true_vehicle` -- the example's TRUE car, the data sheet off by a tolerance
  (:func:`roadpipe.physics.vehicle.nominal_parameters`); only the example's simulation sees it;
- :func:`calibration_files` -- the calibration stretch: a known ("profilometer") profile and
  the true car's logger file over it;
- :func:`calibrate` -- the nominal vehicle calibrated on that stretch
  (:func:`roadpipe.estimators.selfcal.calibrate_on_known_road`, as ``roadpipe calibrate``) ->
  ``<models>/vehicle/calibrated.yaml`` and a summary (factors, residuals, warnings);
- :func:`training_responses` -- simulated drives of the CALIBRATED vehicle across its operating
  range, drawn and simulated like the main workflow's generalisation set
  (:func:`roadpipe.applications.generalisation.roads` / :func:`~roadpipe.applications.generalisation.drives`);
- :func:`fit_range_model` -- one :class:`roadpipe.reconstruction.reconstructors.RangeLinear` fitted on them,
  saved as ``<models>/range_linear/ALL.npz`` with ``MANIFEST.json``
  (:func:`roadpipe.reconstruction.store.write_manifest`), the calibrated vehicle then listed in it
  (:func:`register_calibrated_vehicle`), so ``roadpipe reconstruct --models`` uses both;
- :func:`example_files` / :func:`example_logger_file` -- the example survey's "logger files",
  simulated from the true car in time (:func:`roadpipe.physics.vehicle.simulate_drive`) and written as
  a logger writes them (:func:`simulate_logger_columns`, :func:`write_logger_file`): IMU at
  ``log_rate_hz`` in g WITH gravity, GPS speed in m/s at ``gps_rate_hz`` with empty cells
  between fixes (and a few lost fixes), ``lat``/``lon`` along a synthetic route, the logger's
  own column names (the config's ``logger.mapping``);
- :func:`process_drive` -- one logger file as it comes: :func:`roadpipe.reconstruction.logger.read_logger` ->
  :meth:`~roadpipe.reconstruction.logger.LoggerRecord.to_csv` -> :func:`roadpipe.applications.reconstruct.run` (profile.csv,
  summary.json, ...) -> ``segments.csv`` (IRI per segment, its ISO class, lat/lon of its ends,
  homogeneous section from :func:`roadpipe.physics.indices.homogeneous_sections`) -> :func:`drive_exports`
  (``profile.erd`` for ProVAL with ``profile_format: erd``; ``localized.csv``, the
  localized-roughness exceedances of :func:`roadpipe.physics.indices.localized_roughness`);
- :func:`group_files` / :func:`user_survey_drives` -- the user's files as drives: back-to-back
  files of one trip (a logger rotating its file) one drive, decided from each file's first
  and last time rows (config ``logger.join``);
- :func:`run_drive` -- :func:`process_drive` with a refused file recorded (``status.json``:
  ``ok`` or ``refused`` with the one-line reason) instead of failing the job;
- :func:`survey_table` -- every drive's status (``drives.csv``), every segment of the ok drives
  in one CSV, and GeoJSON LineStrings;
- :func:`localized_table` -- every localized-roughness exceedance of the ok drives in one CSV;
- :func:`repeatability` -- segments two drives cover alike (ends matched by lat/lon within a
  tolerance): both IRIs, their median |difference| %, correlation, ISO 5725 repeatability limit;
- :func:`survey_figures` -- IRI along each drive, IRI per ISO class, lat/lon map coloured by
  IRI (:data:`roadpipe.applications.plots.SURVEY_FIGURES`);
- :func:`accuracy` -- the example only: band R and |IRI error| per segment against the truth,
  with the survey's accuracy targets, and the calibrated vehicle against the true car.

The example's truth is known (simulated): each logger file's road is kept beside it
(``<results>/example/truth/<name>.csv``) for the accuracy check only; nothing upstream of it
uses the truth or the true car.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from roadpipe.reconstruction import store
from roadpipe import io
from roadpipe.applications import generalisation
from roadpipe.applications import reconstruct
from roadpipe.io import InputError
from roadpipe.physics import assess
from roadpipe.physics import indices
from roadpipe.physics import formats
from roadpipe.reconstruction import logger

#: Columns of the survey table (one row per segment), in order.
TABLE_COLUMNS = ("drive", "segment", "start_m", "end_m", "start_lat", "start_lon", "end_lat",
                 "end_lon", "iri_m_per_km", "iso_class", "gd_n0_m3", "section", "method",
                 "partial", "flag")
#: ``flag`` of a segment (empty: every station reported inside the trained speed range):
#: ``masked`` (some stations not reported: outside the operating range, a stop, a gap; the
#: IRI is then empty when the masked part breaks its run) or ``extrapolated`` (some stations
#: reconstructed at a speed outside the range the models were trained for, clipped).
SEGMENT_FLAGS = ("", "masked", "extrapolated")
#: Metres per degree of latitude (mean Earth radius, as roadpipe.reconstruction.logger's track length).
_M_PER_DEG = 6371008.8 * math.pi / 180.0


#: Keys of the ``training``/``example`` blocks that are not drive conditions.
_NOT_DRIVE_KEYS = ("files", "length_m", "route", "gps", "true_vehicle", "repeats",
                   "malformed_files")


def drive_spec(cfg: dict, which: str) -> dict:
    """The generalisation-style drive spec of ``training`` or ``example``: the shared
    ``drive_conditions`` with the set's own keys over them (``drives``/``files``, ``seed``,
    speeds, ...)."""
    block = dict(cfg[which])
    spec = {**cfg["drive_conditions"], **{k: v for k, v in block.items()
                                          if k not in _NOT_DRIVE_KEYS}}
    spec["drives"] = int(block.get("drives", block.get("files", 0)))
    return spec


def road_cfg(cfg: dict, which: str) -> dict:
    return {**cfg["road"], "length_m": float(cfg[which]["length_m"])}


def training_responses(cfg: dict, vehicle_cfg: dict):
    """The vehicle over the training drives, logged in time and resampled (responses dataset).

    In the workflow ``vehicle_cfg`` is the CALIBRATED vehicle (:func:`calibrate`), at the
    training drives' payloads (``drive_conditions.payload_range``, fractions of its own gross
    mass), never the example's true car.
    """
    spec = drive_spec(cfg, "training")
    roads = generalisation.roads(spec, road_cfg(cfg, "training"))
    ds = generalisation.drives(roads, spec, vehicle_cfg, cfg["simulation"])
    ds.attrs["scenario"] = "survey_training"
    return ds


def save_range_model(model, models_dir, assessment: dict) -> Path:
    """Save a fitted :class:`roadpipe.reconstruction.reconstructors.RangeLinear` as the models directory's one
    range model (``range_linear/ALL.npz``, atomically) and rewrite its ``MANIFEST.json``."""
    path = Path(models_dir, "range_linear", "ALL.npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    with io.atomic_path(path) as tmp:
        model.save(tmp)
    store.write_manifest(models_dir, assessment)
    return path


#: What a ``survey_files`` directory contributes: its files with these suffixes (a glob takes
#: every file it matches; :func:`roadpipe.reconstruction.logger.read_logger` tells CSV from netCDF).
LOGGER_SUFFIXES = (".csv", ".nc", ".nc4", ".netcdf")


def schema_error(exc: BaseException) -> str:
    """The one line for a config the survey schema refuses: ``survey config: <key>: <why>``
    (``<key>`` dotted, e.g. ``localized.threshold_m_per_km``).

    ``exc``: what :func:`snakemake.utils.validate` raised, a WorkflowError raised while
    handling jsonschema's ValidationError (found through ``__cause__``/``__context__``);
    without one, the first line of ``exc``.
    """
    err = exc
    while err is not None and not hasattr(err, "absolute_path"):
        err = err.__cause__ or err.__context__
    if err is None:
        lines = str(exc).strip().splitlines()
        return "survey config: " + (lines[0] if lines else exc.__class__.__name__)
    key = ".".join(str(k) for k in err.absolute_path) or "(top level)"
    return f"survey config: {key}: {err.message}"


def check_logger(cfg: dict) -> None:
    """Refuse, in one line before any job runs, a ``logger`` block that cannot work.

    A logger without GPS (``logger.mapping`` without ``lat`` and ``lon``: a user config's
    ``lat: null``, ``lon: null``) works through calibration and drives: positions are only
    ever reported (the segment table's and exceedances' lat/lon are empty, the GeoJSON has no
    features, the map is empty and repeatability, which matches segments by position, finds
    no pairs). Refused: one of lat/lon without the other, and, with neither and no
    ``distance_m`` column, ``speed_units: auto`` -- it checks the speed's units against the GPS
    track or the distance column, and without them would refuse every file whose speed stays
    below 144 km/h (30 km/h and 30 m/s are both road speeds): say ``kmh`` or ``mps``.
    """
    lg = cfg.get("logger") or {}
    mapping = lg.get("mapping") or {}
    gps = [k for k in ("lat", "lon") if k in mapping]
    if len(gps) == 1:
        other = "lon" if gps[0] == "lat" else "lat"
        raise InputError(f"survey config: logger.mapping maps {gps[0]} but not {other}: map both "
                         f"(GPS positions) or set both to null (a logger without GPS)")
    if not gps and "distance_m" not in mapping and lg.get("speed_units", "auto") == "auto":
        raise InputError("survey config: logger.mapping has no lat/lon (a logger without GPS) "
                         "and no distance_m, so logger.speed_units: auto has nothing to check "
                         "the speed column's units against; set logger.speed_units to kmh or mps")


def user_survey_files(cfg: dict) -> dict[str, str] | None:
    """The user's logger files (config ``survey_files``: a directory or a glob), as
    ``{drive: path}`` with the drive named by the file's stem, sorted; ``None`` when the key is
    absent or null (the simulated example). Raises ValueError (one line) for a glob or
    directory with no file, or two files with one stem (their drive folders would collide)."""
    import glob as _glob

    spec = cfg.get("survey_files")
    if spec is None:
        return None
    spec = str(spec)
    if Path(spec).is_dir():
        paths = [p for p in sorted(Path(spec).iterdir())
                 if p.is_file() and p.suffix.lower() in LOGGER_SUFFIXES]
    else:
        paths = [Path(p) for p in sorted(_glob.glob(spec, recursive=True)) if Path(p).is_file()]
    if not paths:
        where = "" if Path(spec).is_absolute() else (
            f" (relative paths are from the working directory {Path.cwd()})")
        raise ValueError(f"survey config: survey_files {spec!r} matches no logger file{where}")
    out: dict[str, str] = {}
    for p in paths:
        if p.stem in out:
            raise ValueError(f"survey config: survey_files: {out[p.stem]} and {p} share the "
                             f"stem {p.stem!r} (the drive's name); rename one")
        out[p.stem] = str(p)
    return out


#: ``logger.join`` of the survey config: ``consecutive`` (the default) makes back-to-back files
#: of one trip (a logger that rotates its file every few minutes) one drive; ``none`` keeps
#: every file its own drive. Decision (config/README.md, "logger.join"): each file alone loses
#: the range model's tap window at both its ends, ~45 m of road at every boundary of a
#: rotating logger's trip; files are joined only when their clocks abut to within 3 sample
#: steps, with the same columns and rate and, with GPS, positions that follow on, so files
#: that are not one trip stay separate.
JOIN_CHOICES = ("consecutive", "none")
DEFAULT_JOIN = "consecutive"


def join_mode(cfg: dict) -> str:
    """``logger.join`` of the config (:data:`JOIN_CHOICES`; absent: :data:`DEFAULT_JOIN`)."""
    mode = (cfg.get("logger") or {}).get("join", DEFAULT_JOIN) or DEFAULT_JOIN
    if mode not in JOIN_CHOICES:
        raise ValueError(f"survey config: logger.join must be one of {', '.join(JOIN_CHOICES)}, "
                         f"got {mode!r}")
    return mode


def group_files(paths, logger_cfg: dict | None = None) -> dict[str, list[str]]:
    """Logger files as drives: ``{drive: [file, ...]}``, back-to-back files of one trip in one
    drive (in time order) named by its first file's stem, every other file a drive of its own.

    Decided cheaply, for the workflow's DAG: each file's first and last time rows
    (:func:`roadpipe.reconstruction.logger.time_span`, with ``logger_cfg``'s ``mapping``
    and ``time_units``), then :func:`roadpipe.reconstruction.logger.consecutive_groups`
    (``join_max_gap_s``: its largest gap [s], default 3 sample steps). A file whose time cannot
    be read there, or starts at 0 (relative to its file), is a drive alone (its job reads it
    in full and refuses it with the reader's message if it must). The drive's job joins the
    files again with every check (:func:`roadpipe.reconstruction.logger.join_records`).
    Drives are ordered by their first file's place in ``paths``.
    """
    lg = logger_cfg or {}
    paths = [str(p) for p in paths]
    spans = []
    for p in paths:
        try:
            spans.append(logger.time_span(p, lg.get("mapping"), lg.get("time_units", "auto")))
        except (InputError, ValueError, OSError, IndexError):   # a drive alone
            spans.append(logger.TimeSpan(p, math.nan, math.nan, math.nan, "unreadable", ()))
    groups = logger.consecutive_groups(spans, lg.get("join_max_gap_s"))
    out = {}
    for g in sorted(groups, key=lambda g: min(g)):
        out[Path(paths[g[0]]).stem] = [paths[k] for k in g]
    return out


def user_survey_drives(cfg: dict) -> dict[str, list[str]] | None:
    """The user's drives: :func:`user_survey_files` grouped by :func:`group_files` when
    ``logger.join`` is ``consecutive`` (each file a drive of its own with ``none``); ``None``
    for the simulated example (no ``survey_files``: its files are separate drives, never
    joined)."""
    files = user_survey_files(cfg)
    if files is None:
        return None
    if join_mode(cfg) == "none":
        return {d: [f] for d, f in files.items()}
    return group_files(list(files.values()), cfg.get("logger") or {})


#: What a malformed example file gets: this text in one acceleration cell (as a logger that
#: wrote an overflow marker), on the data row :data:`MALFORMED_ROW`.
MALFORMED_CELL = "overflow"
MALFORMED_ROW = 50


# ----------------------------------------------------------------------------- vehicle: unknown
#: The config's ``vehicle`` when there is no vehicle model: the range model is trained on the
#: calibration drives alone (:func:`fit_calibration_model`).
UNKNOWN_VEHICLE = "unknown"
#: The fewest calibration drives ``vehicle: unknown`` accepts. Decision: every drive is also
#: checked by a model trained on the OTHER drives (leave-one-out, :func:`fit_calibration_model`),
#: and a model trained on one drive (one speed profile, one payload) is the case the speed basis
#: cannot fit, so each of those models needs two drives: three in all.
MIN_UNKNOWN_CALIBRATION_DRIVES = 3
#: Most leave-one-out alignment rounds of :func:`fit_calibration_model` (each trains one model
#: per drive).
ALIGNMENT_ROUNDS = 3


def example_speed_span(cfg: dict) -> tuple[float, float]:
    """Lowest and highest speed [km/h] of every example survey file, from the drawn speed
    profiles (:func:`roadpipe.applications.generalisation.draw_drives`, as :func:`example_logger_file`
    draws them; 1 m steps over each drive with its run-out). Wider than
    ``example.speed_range_kmh``: the sinusoid and stop-and-go profiles have their own speeds."""
    spec = drive_spec(cfg, "example")
    spec["drives"] = len(example_files(cfg))
    length = float(cfg["example"]["length_m"])
    x = np.arange(0.0, length + generalisation.RUN_OUT_M, 1.0)
    v = [generalisation.speed_profile(x, d["speed"], d["speed_profile"])
         for d in generalisation.draw_drives(spec, length)]
    return float(min(a.min() for a in v)), float(max(a.max() for a in v))


#: The models manifest's ``vehicle`` entry of a ``vehicle: unknown`` survey (no file: nothing
#: to start the Kalman route from; :func:`roadpipe.reconstruction.store.kalman_vehicle` refuses it).
NO_VEHICLE_ENTRY = {"model": UNKNOWN_VEHICLE,
                    "note": "trained on calibration drives alone (survey vehicle: unknown): no "
                            "vehicle model; --method kalman needs --vehicle"}


def _segment_iri_of_runs(z, x, dx, starts, ends) -> np.ndarray:
    """Segment IRI [m/km] of a profile with masked (NaN) stations: each finite run its own
    continuous Golden-Car run with its own 11 m start (as a profilometer restarts after a
    gap; :func:`roadpipe.physics.assess.rectified_slope_of_runs`), a segment the mean rectified
    slope of its steps, NaN where any of its stations is masked or in a run too short to start.
    (On the table's segment boundaries, exact multiples of ``segment_m``, not
    :func:`~roadpipe.physics.assess.iri_of_runs`' whole-sample ones.)"""
    steps, usable, _ = assess.rectified_slope_of_runs(z, dx)
    steps = np.concatenate([steps, np.full(z.size - steps.size, np.nan)])   # one per station
    out = np.full(len(starts), np.nan)
    for k, (a, b) in enumerate(zip(starts, ends)):
        inside = (x >= a - 1e-9) & (x <= b + 1e-9)
        step = inside & (x < b - 1e-9)
        have = steps[step][np.isfinite(steps[step])]   # a run's last 250 mm has no step
        if usable[inside].all() and have.size:
            out[k] = 1000.0 * float(have.mean())
    return out


def _segment_rows(name: str, summary: dict, profile: dict, rec, cfg: dict) -> list[dict]:
    """Rows of segments.csv; ``profile`` the reconstruction's ``distance_m``/``elevation_m``."""
    x, z = np.asarray(profile["distance_m"]), np.asarray(profile["elevation_m"])
    dx = float(np.median(np.diff(x)))
    # roadpipe.physics.indices' segment convention, as `roadpipe iri --segment-m` with its index
    # options: from the first station at exact multiples of segment_m (no drift when it is
    # not a whole number of samples), one continuous Golden-Car run, the last (shorter)
    # segment reported and flagged partial. For 100 m at 0.25 m: reconstruct's own segments.
    gaps = ~np.isfinite(z)
    filled = np.interp(x, x[~gaps], z[~gaps]) if gaps.any() else z
    table = indices.two_track_indices(filled, None, dx, segment_m=float(summary["segment_m"]),
                                      start_m=float(x[0]))["segments"]
    starts, ends, iri = table["start_m"], table["end_m"], table["iri_left"]
    if gaps.any():
        iri = _segment_iri_of_runs(z, x, dx, starts, ends)
    band = tuple(cfg["assessment"]["classify_band_cpm"])
    nper = int(cfg["assessment"]["welch_nperseg"])
    # chainage of the reconstruction -> lat/lon (the logger's fixes, interpolated by
    # read_logger). The reconstruction's stations are the record's own distance (speed
    # integrated over time from 0, as read_logger's distance_m); its profile starts later
    # (x[0] > 0: the model's past taps), so the chainage is NOT shifted to the record's start.
    info = (summary.get("source") or {}).get("stationing_info")
    start_ll, end_ll = _lat_lon_at(rec, starts, info), _lat_lon_at(rec, ends, info)
    lengths = ends - starts
    # homogeneous sections of the segments with an IRI; a masked segment (no IRI) joins the
    # section of the segment before it
    fin = np.flatnonzero(np.isfinite(iri))
    sections = indices.homogeneous_sections(iri[fin], lengths[fin]) if fin.size > 1 else []
    sec_of = np.zeros(iri.size, dtype=int)
    for k, sec in enumerate(sections):
        sec_of[fin[int(sec["first"])]:] = k
    segs, flags = [], []
    speed = summary.get("speed") or {}
    lo_hi = speed.get("trained_range_kmh") if speed.get("clipped") else None
    v = np.asarray(profile.get("speed_kmh", np.full(x.size, np.nan)), float)
    for a, b in zip(starts, ends):
        inside = (x >= a - 1e-9) & (x <= b + 1e-9)
        seg = z[inside]
        segs.append(seg[np.isfinite(seg)])
        if not np.isfinite(seg).all():
            flags.append("masked")
        elif lo_hi is not None and ((v[inside] < lo_hi[0] - 1e-9) | (v[inside] > lo_hi[1] + 1e-9)).any():
            flags.append("extrapolated")
        else:
            flags.append("")
    classes = [{"iso_class": "", "gd_n0_m3": float("nan")}] * len(segs)   # too short to classify
    for m in {seg.size for seg in segs if seg.size >= 8}:   # equal lengths: one Welch call
        idx = [k for k, seg in enumerate(segs) if seg.size == m]
        try:
            got = assess.classify_profiles(np.stack([segs[k] for k in idx]), dx, band_cpm=band,
                                           nperseg=min(nper, m))
        except ValueError:   # no PSD bin in the band at this length: left unclassified
            continue
        for k, cls in zip(idx, got):
            classes[k] = cls
    rows = []
    for k, (a, b, v) in enumerate(zip(starts, ends, iri)):
        cls = classes[k]
        (la, lo), (lb, lob) = start_ll[k], end_ll[k]
        rows.append({"drive": name, "segment": k, "start_m": float(a), "end_m": float(b),
                     "start_lat": la, "start_lon": lo, "end_lat": lb, "end_lon": lob,
                     "iri_m_per_km": float(v), "iso_class": cls["iso_class"],
                     "gd_n0_m3": float(cls["gd_n0_m3"]), "section": int(sec_of[k]),
                     "method": summary["model"]["family"], "partial": bool(table["partial"][k]),
                     "flag": flags[k]})
    return rows


def write_table(path, rows, columns, cell=None) -> Path:
    """Rows (dicts) as a CSV with the header ``columns``, atomically; ``cell(value)`` formats
    each value (default: None -> empty, others as they are; missing keys empty)."""
    cell = cell or (lambda v: "" if v is None else v)
    with io.atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(columns))
            w.writeheader()
            for r in rows:
                w.writerow({k: cell(r.get(k)) for k in columns})
    return Path(path)


def _write_rows(path: Path, rows: list[dict]) -> Path:
    return write_table(path, rows, TABLE_COLUMNS)


#: Columns of ``survey/drives.csv`` (one row per drive: a logger file, or the back-to-back
#: files of one trip joined, ``logger.join``), in order; ``files`` last (added after the others).
DRIVE_COLUMNS = ("file", "status", "reason", "km", "segments", "files")
#: Separator of the ``files`` column of drives.csv (the drive's logger files, by name).
FILES_SEPARATOR = ";"
#: Statuses of a reconstructed drive (its segments are in the survey table): ``ok`` (every
#: station reported, inside the range the models were trained for), ``partial`` (stretches
#: masked: outside the vehicle's operating range, a stop, a gap; their segments' IRI empty),
#: ``extrapolated`` (``allow_extrapolation``: reported with the speed clipped where it left
#: the range). ``refused``: nothing reconstructed.
RECONSTRUCTED = ("ok", "partial", "extrapolated")


def drive_status(summary: dict) -> tuple[str, str]:
    """``(status, reason)`` of a reconstructed drive from its summary (:data:`RECONSTRUCTED`):
    a drive is ``ok`` only when nothing was masked and no speed was clipped."""
    speed = summary.get("speed") or {}
    masked = summary.get("masked") or {}
    lo_hi = speed.get("trained_range_kmh")
    seen = f"{speed.get('min_kmh', float('nan')):.3g}-{speed.get('max_kmh', float('nan')):.3g} km/h"
    if speed.get("clipped"):
        return "extrapolated", (f"speed {seen} left the {lo_hi[0]:.3g}-{lo_hi[1]:.3g} km/h the "
                                f"models were trained for on {100 * speed['outside_share']:.3g} % "
                                "of the drive: reconstructed there with the speed clipped "
                                "(allow_extrapolation)")
    if masked.get("stations"):
        why = "; ".join(dict.fromkeys(st.get("reason", "") for st in masked.get("stretches", [])))
        return "partial", (f"{masked['length_m']:.4g} m ({100 * masked['share']:.3g} %) masked: "
                           f"{why}")
    return "ok", ""
#: File name of a drive's status beside its other outputs (the rule's declared output).
STATUS_FILE = "status.json"


def _drive_files(logger_path) -> list[str]:
    """A drive's logger files: one path, or a list of the back-to-back files of one trip."""
    if isinstance(logger_path, (str, Path)):
        return [str(logger_path)]
    paths = [str(p) for p in logger_path]
    if not paths:
        raise ValueError("a drive needs at least one logger file")
    return paths


def process_drive(logger_path, out_dir, models_dir, cfg: dict) -> dict:
    """One logger file (or the back-to-back files of one trip, a list: read each, joined by
    :func:`roadpipe.reconstruction.logger.join_records` with ``logger.join_max_gap_s``, named
    by the first in time) -> ``out_dir`` (reconstruct's profile.csv and summary.json, profile.nc
    when ``cfg["drive_netcdf"]``, profile.png/psd.png when ``cfg["drive_figures"]``;
    segments.csv; normalised.csv when ``cfg["write_normalised"]``; :func:`drive_exports`'
    profile.erd and localized.csv).

    The logger record goes to the reconstruction in memory
    (:func:`roadpipe.reconstruction.readers.record_from_logger`; its notes land in summary.json's
    ``source.logger_notes``): the normalised.csv round trip was ~40 % of a drive's CPU time
    (bench/bench_survey.py), so it is written only on request — for re-running
    ``roadpipe reconstruct`` on one drive by hand.

    A ``segments.csv`` (and any of the optional files not asked for) left from an earlier run
    is removed first, so what
    the folder holds is this run's. Raises :class:`roadpipe.io.InputError` (one line) for a
    file read_logger or the reconstruction refuses. The returned summary also has
    ``segment_rows`` and ``record_duration_s`` (the logger record's time span [s]).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = bool(cfg.get("drive_figures", False))
    netcdf = bool(cfg.get("drive_netcdf", False))
    normalised = bool(cfg.get("write_normalised", False))
    stale = (("segments.csv",) + (() if figures else ("profile.png", "psd.png"))
             + (() if netcdf else ("profile.nc",)) + (() if normalised else ("normalised.csv",)))
    for name in stale:
        (out_dir / name).unlink(missing_ok=True)
    lg = cfg["logger"]
    paths = _drive_files(logger_path)
    records = [logger.read_logger(p, lg["mapping"], accel_units=lg["accel_units"],
                                  speed_units=lg["speed_units"], gravity=lg["gravity"],
                                  time_units=lg.get("time_units", "auto")) for p in paths]
    rec = records[0] if len(records) == 1 else logger.join_records(
        records, max_gap_s=lg.get("join_max_gap_s"))
    logger_path = paths[0] if len(records) == 1 else rec.source["file"]
    if normalised:
        rec.to_csv(out_dir / "normalised.csv")
    profile = {}
    summary = reconstruct.run(logger_path, out_dir, models_dir=str(models_dir),
                              method=cfg["method"], segment_m=float(cfg["segment_m"]),
                              allow_extrapolation=bool(cfg["allow_extrapolation"]),
                              figures=figures, netcdf=netcdf, record=rec, profile_out=profile)
    rows = _segment_rows(Path(logger_path).stem, summary, profile, rec, cfg)
    _write_rows(out_dir / "segments.csv", rows)
    summary["segment_rows"] = len(rows)
    summary["record_duration_s"] = float(rec.time_s[-1] - rec.time_s[0])
    summary["exports"] = drive_exports(Path(logger_path).stem, out_dir, rec, cfg, profile,
                                       (summary.get("source") or {}).get("stationing_info"))
    return summary


#: Logger files per survey job when the config does not say (``drives_per_job``).
DRIVES_PER_JOB = 10


def drive_batches(drives, per_job=DRIVES_PER_JOB) -> dict[str, list[str]]:
    """The survey's drives in order, in batches of ``per_job``: ``{"survey_drive_<k>": [drive,
    ...]}``, k = 0, 1, ... (four digits), the last batch shorter.

    Decision (throughput): a drive's own job spends ~3 CPU-s starting Python and
    importing numpy/scipy/roadpipe and loading the model for ~0.05 CPU-s of work on a 1 km
    file (bench/bench_survey.py), so one process reconstructs ``per_job`` files in turn
    (:func:`run_drive` each: a refused file is still its own result). 10 keeps a batch's job
    well under a minute and a 2-core machine busy on the 61-file example; ``1`` is one job per
    file. ``ValueError`` (one line) unless ``per_job`` is an integer >= 1.
    """
    if isinstance(per_job, bool) or not isinstance(per_job, (int, np.integer)) or per_job < 1:
        raise ValueError(f"survey config: drives_per_job must be an integer >= 1, got {per_job!r}")
    drives = list(drives)
    return {f"survey_drive_{k:04d}": drives[i:i + int(per_job)]
            for k, i in enumerate(range(0, len(drives), int(per_job)))}


def run_drive(logger_path, out_dir, models_dir, cfg: dict) -> dict:
    """:func:`process_drive` with a refused file recorded instead of raised; writes and returns
    ``out_dir/status.json``.

    Decision ("a bad file fails its own job ... and the survey table lists failed
    files and why"): a logger file that :func:`roadpipe.reconstruction.logger.read_logger` or the
    reconstruction refuses is a RESULT of the survey, not a failure of the workflow. Its status
    is ``{"file", "status": "refused", "reason"}`` (``reason`` the one-line
    :class:`roadpipe.io.InputError`, the file's path included) and no ``segments.csv`` is left;
    the job succeeds, so ``survey_table`` runs with every other file and lists it in
    ``drives.csv``. A success is ``{"file", "status": "ok", "reason": "", "km" (length of road
    reconstructed [km]), "seconds" (wall time of reading and reconstructing [s]),
    "drive_seconds" (the record's duration [s]), "segments" (rows of segments.csv)}``; both
    have ``files`` when the drive joins several (its logger files in time order; ``file``
    is the first). ``logger_path``: one file, or a drive's list of files (:func:`process_drive`). Any
    other exception (a bug, a missing model) is not caught: that job fails and, under
    ``--keep-going``, the table waits for it to be fixed.
    """
    import time

    out_dir = Path(out_dir)
    files = _drive_files(logger_path)
    start = time.perf_counter()
    try:
        summary = process_drive(files, out_dir, models_dir, cfg)
    except InputError as exc:
        for stale in ("segments.csv", *DRIVE_EXPORTS):
            (out_dir / stale).unlink(missing_ok=True)
        reason = " ".join(str(exc).split())
        status = {"file": files[0], "status": "refused", "reason": reason}
    else:
        span = [float(v) for v in summary["reconstructed_span_m"]]
        t = summary["record_duration_s"]
        kind, why = drive_status(summary)
        joined = (summary.get("source") or {}).get("logger", {}).get("files")
        files = [f["file"] for f in joined] if joined else files
        status = {"file": files[0], "status": kind, "reason": why,
                  "km": (span[1] - span[0]) / 1000.0, "seconds": time.perf_counter() - start,
                  "drive_seconds": t, "segments": int(summary["segment_rows"])}
    if len(files) > 1:   # a joined drive (a single file's status stays as it was)
        status["files"] = files
    io.write_json(out_dir / STATUS_FILE, status)
    return status


def _read_rows(path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def survey_table(status_files, table_csv, geojson, drives_csv=None) -> dict:
    """Every drive's status and every segment of the drives that succeeded.

    ``status_files``: each drive's ``status.json`` (:func:`run_drive`); the segments of an
    ``ok`` drive are read from the ``segments.csv`` beside it. Writes ``table_csv`` (one row
    per segment, :data:`TABLE_COLUMNS`), ``geojson`` (one LineString per segment with lat/lon
    at both ends) and ``drives_csv`` (one row per drive, :data:`DRIVE_COLUMNS`: its first
    file, ``ok``/``refused``, the refusal's one-line reason, km reconstructed, segments, and
    last its logger files by name, :data:`FILES_SEPARATOR`-separated: one unless joined,
    ``logger.join``). Returns
    ``{"segments", "drives", "ok", "refused"}`` counts.
    """
    statuses = [json.loads(Path(f).read_text()) for f in status_files]
    rows, drive_rows = [], []
    for f, st in zip(status_files, statuses):
        seg = []
        done = st["status"] in RECONSTRUCTED
        if done:
            seg = _read_rows(Path(f).with_name("segments.csv"))
        rows += seg
        drive_rows.append({"file": Path(st["file"]).name, "status": st["status"],
                           "reason": st.get("reason", ""),
                           "km": f"{st['km']:.4f}" if done else "",
                           "segments": len(seg) if done else 0,
                           "files": FILES_SEPARATOR.join(Path(p).name for p in
                                                         st.get("files") or [st["file"]])})
    _write_rows(Path(table_csv), rows)
    if drives_csv is not None:
        write_table(drives_csv, drive_rows, DRIVE_COLUMNS)
    features = []
    for r in rows:
        props = {k: r[k] for k in TABLE_COLUMNS}
        for k in ("segment", "section"):
            props[k] = int(props[k])
        props["partial"] = props["partial"] == "True"
        for k in ("start_m", "end_m", "iri_m_per_km", "gd_n0_m3", "start_lat", "start_lon",
                  "end_lat", "end_lon"):
            props[k] = float(props[k]) if props[k] != "" else None
        if props["start_lat"] is None or props["end_lat"] is None:
            continue
        features.append({"type": "Feature", "properties": props, "geometry": {
            "type": "LineString", "coordinates": [[props["start_lon"], props["start_lat"]],
                                                  [props["end_lon"], props["end_lat"]]]}})
    io.write_json(geojson, {"type": "FeatureCollection", "features": features})
    count = {k: sum(st["status"] == k for st in statuses) for k in RECONSTRUCTED}
    return {"segments": len(rows), "drives": len(statuses), **count,
            "refused": len(statuses) - sum(count.values())}


# ----------------------------------------------------------------------------- ERD, localized
#: A drive's files beside reconstruct's, written by :func:`drive_exports`: the
#: reconstructed profile in text ERD for ProVAL & co. (config ``profile_format: erd``) and the
#: localized-roughness exceedances (config ``localized``).
ERD_FILE = "profile.erd"
LOCALIZED_FILE = "localized.csv"
DRIVE_EXPORTS = (ERD_FILE, LOCALIZED_FILE)
#: Columns of a drive's localized.csv and of survey/localized.csv (one row per exceedance).
LOCALIZED_COLUMNS = ("drive", "exceedance", "start_m", "end_m", "length_m", "start_lat",
                     "start_lon", "end_lat", "end_lon", "peak_m_per_km", "peak_at_m", "segment",
                     "area_m_per_km_m")
#: The config's ``localized`` block when it is absent (as workflow/schemas/survey.schema.yaml):
#: base 25 ft [m], threshold [m/km], merge gap [m]: threshold 14 m/km and gap 3.81 m, chosen
#: on validation drives by bench/choose_on_validation.py (30/37 planted defects found, no false
#: alarm on 38.5 km of class A/B road; config/README.md, "localized").
LOCALIZED_DEFAULTS = {"base_m": 7.62, "threshold_m_per_km": 14.0, "merge_gap_m": 3.81}


def _lat_lon_at(rec, s_m, stationing_info: dict | None = None) -> list[tuple]:
    """lat/lon [deg] of a logger record at each of its chainages ``s_m`` [m] (its fixes
    interpolated on its distance, as read_logger's ``distance_m``, the chainage taken back
    through the reconstruction's stationing ``stationing_info``, summary.json's
    ``source.stationing_info``: the GPS track or a distance scale moved the stations off the
    integrated speed); ``(None, None)`` each without fixes."""
    from roadpipe.reconstruction.stationing import logged_distance

    s = np.atleast_1d(np.asarray(s_m, dtype=float))
    if rec is not None and rec.distance_m is not None and len(rec.distance_m):
        s = logged_distance(s, stationing_info, float(rec.distance_m[0]))
    if rec is None or rec.lat is None:
        return [(None, None)] * s.size
    ok = np.isfinite(rec.lat) & np.isfinite(rec.lon)
    if not ok.any():
        return [(None, None)] * s.size
    d0 = rec.distance_m[ok]
    return list(zip(np.interp(s, d0, rec.lat[ok]).tolist(), np.interp(s, d0, rec.lon[ok]).tolist()))


def localized_rows(name: str, x_m, z_m, rec, base_m: float, threshold_m_per_km: float,
                   merge_gap_m: float, segment_m: float,
                   stationing_info: dict | None = None) -> list[dict]:
    """Localized roughness of one drive's reconstructed profile: one row per exceedance.

    :func:`roadpipe.physics.indices.localized_roughness` on the elevation ``z_m`` [m] at the uniform
    stations ``x_m`` [m] (the survey's chainage): the continuous IRI over ``base_m`` [m]
    (window centres from the first station), its runs strictly above ``threshold_m_per_km``
    [m/km], runs at most ``merge_gap_m`` [m] apart merged. Per exceedance
    (:data:`LOCALIZED_COLUMNS`): ``start_m``/``end_m`` [m] (first centre - dx/2, last + dx/2),
    ``length_m``, lat/lon of both ends from ``rec``'s GPS fixes (None without; through the
    reconstruction's ``stationing_info``, :func:`_lat_lon_at`), the peak
    continuous IRI [m/km] and its chainage, the ``segment_m`` segment of segments.csv that
    holds the peak (segments from the first station at multiples of ``segment_m``), and
    ``area_m_per_km_m``, the area above the threshold [m/km x m].
    """
    x, z = np.asarray(x_m, dtype=float), np.asarray(z_m, dtype=float)
    dx = io.uniform_spacing(x)
    found = []
    # masked (NaN) stations: each unmasked run on its own, as a profilometer restarts
    for run in assess.finite_runs(z, assess.iri_min_samples(dx) + int(math.ceil(float(base_m) / dx))):
        res = indices.localized_roughness(z[run], dx, float(threshold_m_per_km), base_m=float(base_m),
                                          start_m=float(x[run.start]), merge_gap_m=float(merge_gap_m))
        found += res["left"]["exceedances"]
    rows = []
    ends = _lat_lon_at(rec, [e["start_m"] for e in found] + [e["end_m"] for e in found],
                       stationing_info)
    for k, e in enumerate(found):
        (la, lo), (lb, lob) = ends[k], ends[len(found) + k]
        rows.append({"drive": name, "exceedance": k, "start_m": e["start_m"],
                     "end_m": e["end_m"], "length_m": e["length_m"], "start_lat": la,
                     "start_lon": lo, "end_lat": lb, "end_lon": lob,
                     "peak_m_per_km": e["peak_m_per_km"], "peak_at_m": e["peak_at_m"],
                     "segment": int(math.floor((e["peak_at_m"] - x[0]) / float(segment_m)
                                               * (1 + 1e-12))),
                     "area_m_per_km_m": e["area"]})
    return rows


def localized_config(cfg: dict) -> dict:
    """The config's ``localized`` block over :data:`LOCALIZED_DEFAULTS`."""
    return {**LOCALIZED_DEFAULTS, **(cfg.get("localized") or {})}


def drive_exports(name: str, out_dir, rec, cfg: dict, profile: dict | None = None,
                  stationing_info: dict | None = None) -> dict:
    """One reconstructed drive in the pavement tools' format and index: ``profile.erd``
    and ``localized.csv`` beside its ``out_dir/profile.csv``; ``profile`` the reconstruction's
    ``distance_m``/``elevation_m`` in memory (:func:`process_drive`), else read from profile.csv.

    - ``profile.erd`` when ``cfg["profile_format"]`` is ``"erd"`` (as ``roadpipe reconstruct
      --profile-format erd``; ``csv``, the default, removes one an earlier run left): text ERD
      (:func:`roadpipe.physics.formats.write_erd`: metres, one channel ``elevation_est``, the first
      station in roadpipe's ``XSTART`` keyword) of the profile's stations and elevations
      at profile.csv's 9 significant digits (:func:`roadpipe.physics.formats.read_erd` gives back
      profile.csv's values exactly; a third of the formatting time of shortest round-trip
      numbers);
    - ``localized.csv``: :func:`localized_rows` with :func:`localized_config` and the table's
      ``segment_m`` (a header alone when nothing exceeds).

    ``rec``: the drive's :class:`roadpipe.reconstruction.logger.LoggerRecord` (its lat/lon),
    ``stationing_info`` the reconstruction's stationing (summary.json's
    ``source.stationing_info``). Returns
    ``{"erd": written or not, "exceedances": rows of localized.csv}``.
    """
    out_dir = Path(out_dir)
    p = profile or io.read_csv_columns(out_dir / "profile.csv", ["distance_m", "elevation_m"],
                                       gappy=["elevation_m"])
    x, z = np.asarray(p["distance_m"], float), np.asarray(p["elevation_m"], float)
    erd = str(cfg.get("profile_format", "csv")) == "erd"
    if erd:
        formats.write_profile_erd(out_dir / ERD_FILE, x, z,
                                  title=f"roadpipe survey {name} reconstructed profile ({cfg['method']})")
    else:
        (out_dir / ERD_FILE).unlink(missing_ok=True)
    loc = localized_config(cfg)
    rows = localized_rows(name, x, z, rec, loc["base_m"], loc["threshold_m_per_km"],
                          loc["merge_gap_m"], float(cfg["segment_m"]), stationing_info)
    write_table(out_dir / LOCALIZED_FILE, rows, LOCALIZED_COLUMNS)
    return {"erd": erd, "exceedances": len(rows)}


def localized_table(status_files, out_csv, summary_json, localized: dict) -> dict:
    """Every exceedance of every drive that succeeded (each one's localized.csv beside its
    ``status.json``) in one table ``out_csv`` (:data:`LOCALIZED_COLUMNS`), and a summary
    ``summary_json``: the ``localized`` settings, drives ok and with an exceedance, the count
    of exceedances, their total length [m] and share of the km reconstructed [%], the
    highest peak (drive, chainage). Returns the summary."""
    rows, km, ok, with_any = [], 0.0, 0, 0
    for f in status_files:
        st = json.loads(Path(f).read_text())
        if st["status"] not in RECONSTRUCTED:
            continue
        ok += 1
        km += float(st["km"])
        mine = _read_rows(Path(f).with_name(LOCALIZED_FILE))
        with_any += bool(mine)
        rows += mine
    write_table(out_csv, rows, LOCALIZED_COLUMNS)
    length = float(sum(float(r["length_m"]) for r in rows))
    top = max(rows, key=lambda r: float(r["peak_m_per_km"]), default=None)
    summary = {**localized_config({"localized": localized}), "drives_ok": ok,
               "drives_with_exceedances": with_any, "exceedances": len(rows),
               "km_reconstructed": km, "length_m": length,
               "percent_of_length": 100.0 * length / (1000.0 * km) if km > 0 else None,
               "max_peak_m_per_km": float(top["peak_m_per_km"]) if top else None,
               "max_peak_drive": top["drive"] if top else None,
               "max_peak_at_m": float(top["peak_at_m"]) if top else None}
    io.write_json(summary_json, summary)
    return summary


# ----------------------------------------------------------------------------- repeatability
#: Columns of ``survey/repeatability.csv`` (one row per matched pair of segments), in order.
REPEATABILITY_COLUMNS = ("drive_a", "segment_a", "drive_b", "segment_b", "start_lat",
                         "start_lon", "end_lat", "end_lon", "length_m", "start_offset_m",
                         "end_offset_m", "iri_a_m_per_km", "iri_b_m_per_km", "difference_percent")
#: ISO 5725-6 repeatability limit factor: two results differ by less than r = 2.8 s_r in 95 %
#: of cases (1.96 sqrt 2 = 2.77, rounded to 2.8 by the standard).
REPEATABILITY_LIMIT_FACTOR = 2.8


def _local_xy_m(lat, lon, lat0: float) -> tuple[np.ndarray, np.ndarray]:
    """lat/lon [deg] -> local east/north [m] (equirectangular at ``lat0``; exact to well under
    0.1 % over a survey's extent of tens of km)."""
    return (np.radians(np.asarray(lon, float)) * 6371008.8 * math.cos(math.radians(lat0)),
            np.radians(np.asarray(lat, float)) * 6371008.8)


def repeated_segments(rows: list[dict], tolerance_m: float) -> list[dict]:
    """Every pair of segments of two different drives that cover the same stretch.

    Two segments match when their start points lie within ``tolerance_m`` [m] of each other and
    so do their end points (lat/lon of the segment table, same direction of travel: a drive the
    other way is on the other wheel path, not a repeat); each segment of drive a is paired with
    the matching segment of drive b whose ends are nearest (largest end offset smallest). Rows
    without lat/lon are skipped. Returned rows have :data:`REPEATABILITY_COLUMNS`, drive a
    before drive b in the table's order, ``difference_percent`` = 100 (b - a) / ((a + b) / 2):
    the symmetric relative difference (neither run is the reference).
    """
    seg = [r for r in rows if all(str(r.get(k, "")) not in ("", "None", "nan")   # masked: no IRI
                                  for k in ("start_lat", "start_lon", "end_lat", "end_lon",
                                            "iri_m_per_km"))]
    if not seg:
        return []
    f = {k: np.array([float(r[k]) for r in seg]) for k in ("start_lat", "start_lon", "end_lat",
                                                           "end_lon", "iri_m_per_km", "start_m",
                                                           "end_m")}
    drive = np.array([r["drive"] for r in seg])
    lat0 = float(np.mean(f["start_lat"]))
    sx, sy = _local_xy_m(f["start_lat"], f["start_lon"], lat0)
    ex, ey = _local_xy_m(f["end_lat"], f["end_lon"], lat0)
    order = {d: i for i, d in enumerate(dict.fromkeys(drive))}
    rank = np.array([order[d] for d in drive])
    out = []
    tol = float(tolerance_m)
    for i in range(len(seg)):
        ds = np.hypot(sx - sx[i], sy - sy[i])
        de = np.hypot(ex - ex[i], ey - ey[i])
        ok = (ds <= tol) & (de <= tol) & (rank > rank[i])
        for d in dict.fromkeys(drive[ok]):
            cand = np.flatnonzero(ok & (drive == d))
            j = int(cand[np.argmin(np.maximum(ds[cand], de[cand]))])
            a, b = float(f["iri_m_per_km"][i]), float(f["iri_m_per_km"][j])
            out.append({"drive_a": drive[i], "segment_a": int(seg[i]["segment"]),
                        "drive_b": drive[j], "segment_b": int(seg[j]["segment"]),
                        "start_lat": float(f["start_lat"][i]), "start_lon": float(f["start_lon"][i]),
                        "end_lat": float(f["end_lat"][i]), "end_lon": float(f["end_lon"][i]),
                        "length_m": float(f["end_m"][i] - f["start_m"][i]),
                        "start_offset_m": float(ds[j]), "end_offset_m": float(de[j]),
                        "iri_a_m_per_km": a, "iri_b_m_per_km": b,
                        "difference_percent": 100.0 * (b - a) / (0.5 * (a + b))})
    return out


def repeatability_summary(pairs: list[dict], tolerance_m: float) -> dict:
    """Agreement of repeated runs, as profilers are judged on repeated runs of one section.

    A network survey uses the IRI per segment, so that is what is compared (the profiles'
    cross-correlation, which AASHTO R 56 uses to certify a profiler, would need the runs'
    profiles aligned sample by sample; not done here). Statistics over every matched pair of
    segments (:func:`repeated_segments`):

    - ``median_abs_difference_percent`` (and the 90th percentile): the typical |relative
      difference| between two runs, robust to the odd segment with a misregistered defect;
      comparable with the accuracy table's per-100 m |IRI error| %;
    - ``correlation``: Pearson's R of the two runs' segment IRIs (pairs pooled; drive a on one
      axis, drive b on the other): whether repeated runs rank the segments alike, which is what
      a maintenance priority list needs; it depends on the spread of IRI over the network, so it
      is reported with the difference, not instead of it;
    - ``repeatability_limit_percent``: ISO 5725-6's r = 2.8 s_r of the relative differences,
      s_r^2 = mean(d^2) / 2 for pairs (each difference carries two runs' errors): two runs'
      segment IRIs differ by less than this in 95 % of cases, if the differences are normal.

    Also the count of matched segments and of pairs of drives, and one line per pair of drives
    (its count, median |difference| %, R).
    """
    d = np.array([p["difference_percent"] for p in pairs], dtype=float)
    a = np.array([p["iri_a_m_per_km"] for p in pairs], dtype=float)
    b = np.array([p["iri_b_m_per_km"] for p in pairs], dtype=float)
    by_pair: dict = {}
    for p, di in zip(pairs, d):
        by_pair.setdefault((p["drive_a"], p["drive_b"]), []).append(
            (di, p["iri_a_m_per_km"], p["iri_b_m_per_km"]))

    def corr(x, y):
        return float(np.corrcoef(x, y)[0, 1]) if len(x) > 2 and np.std(x) > 0 and np.std(y) > 0 \
            else None

    return {
        "tolerance_m": float(tolerance_m), "segments": int(d.size), "drive_pairs": len(by_pair),
        "median_abs_difference_percent": float(np.median(np.abs(d))) if d.size else None,
        "p90_abs_difference_percent": float(np.percentile(np.abs(d), 90)) if d.size else None,
        "mean_difference_percent": float(np.mean(d)) if d.size else None,
        "correlation": corr(a, b),
        "repeatability_limit_percent": (float(REPEATABILITY_LIMIT_FACTOR * math.sqrt(np.mean(d ** 2) / 2))
                                        if d.size else None),
        "pairs": [{"drive_a": k[0], "drive_b": k[1], "segments": len(v),
                   "median_abs_difference_percent": float(np.median(np.abs([x[0] for x in v]))),
                   "correlation": corr([x[1] for x in v], [x[2] for x in v])}
                  for k, v in by_pair.items()],
    }


def repeatability(table_csv, out_csv, summary_json, tolerance_m: float) -> dict:
    """Segments of the survey table (:func:`survey_table`) covered by two drives ->
    ``out_csv`` (:func:`repeated_segments`) and ``summary_json``
    (:func:`repeatability_summary`); returns the summary."""
    pairs = repeated_segments(_read_rows(table_csv), tolerance_m)
    write_table(out_csv, pairs, REPEATABILITY_COLUMNS)
    summary = repeatability_summary(pairs, tolerance_m)
    io.write_json(summary_json, summary)
    return summary


# ----------------------------------------------------------------------------- accuracy
#: The survey's accuracy targets: median band R over the drives, and the 90th percentile of
#: |IRI error| per segment [%] over every segment of every drive.
TARGET_MEDIAN_BAND_R = 0.95
TARGET_P90_IRI_ERROR_PERCENT = 15.0
#: Columns of ``survey/accuracy.csv`` (one row per logger file) and of
#: ``survey/accuracy_segments.csv`` (one row per segment of an ok drive).
ACCURACY_COLUMNS = ("drive", "kind", "status", "iso_class_true", "segments", "band_r",
                    "iri_true_m_per_km", "iri_est_m_per_km", "median_abs_iri_error_percent",
                    "p90_abs_iri_error_percent")
ACCURACY_SEGMENT_COLUMNS = ("drive", "segment", "start_m", "end_m", "iri_true_m_per_km",
                            "iri_est_m_per_km", "iri_error_percent")


# ----------------------------------------------------------------------------- figures
def survey_figures(table_csv, outputs: dict, dpi: float = 150) -> dict:
    """The survey's figures from its segment table: ``outputs = {name: png path}`` for names
    of :data:`roadpipe.applications.plots.SURVEY_FIGURES` (IRI along each drive, IRI per ISO class, the
    lat/lon map coloured by IRI), each written atomically; returns the paths."""
    from roadpipe.applications import plots

    rows = _read_rows(table_csv)
    out = {}
    with plots.apply_style():
        for name, path in outputs.items():
            fig = plots.SURVEY_FIGURES[name](rows)
            with io.atomic_path(path) as tmp:
                fig.savefig(tmp, format="png", dpi=dpi)
            out[name] = Path(path)
    return out


def example_files(cfg: dict) -> list[dict]:
    """Every logger file of the example survey, in order: ``name`` (``drive_NNN``), ``kind``,
    ``road`` (index of the drawn road: class, Gd(n0), defect, profile), ``stretch`` (its stretch
    of the route, ``stretch x length_m`` from the route's start), ``draw`` (index of the drawn
    speed profile, payload and noise), ``malformed``.

    - ``survey``: ``example.files`` drives, file i on road i = route stretch i (the files
      follow one winding road end to end, each ``length_m`` long);
    - ``repeat``: ``example.repeats`` files re-driving roads 0, 1, ... (cycling over the survey
      files): the same profile and the same lat/lon, with the speed profile, payload and noise
      of a draw of their own (as a fleet re-drives a road on another day);
    - ``malformed``: ``example.malformed_files`` files on roads (and stretches) of their own
      past the survey's, written like the others and then broken (:func:`example_logger_file`),
      so the example shows a refused file.

    The names do not say which is which (a fleet's files do not): the repeatability check finds
    the repeated stretches by lat/lon alone.
    """
    ex = cfg["example"]
    n, r, m = int(ex["files"]), int(ex.get("repeats", 0)), int(ex.get("malformed_files", 0))
    out = [{"kind": "survey", "road": i, "stretch": i, "draw": i, "malformed": False}
           for i in range(n)]
    out += [{"kind": "repeat", "road": k % n, "stretch": k % n, "draw": n + k, "malformed": False}
            for k in range(r)]
    out += [{"kind": "malformed", "road": n + r + j, "stretch": n + j, "draw": n + r + j,
             "malformed": True} for j in range(m)]
    for i, f in enumerate(out):
        f["name"] = f"drive_{i:03d}"
    return out
