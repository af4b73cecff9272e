"""Your own vehicle and your own roads: the survey workflow of issue 13 (``workflow/Snakefile.survey``).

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
  with the issue's targets, and the calibrated vehicle against the true car.

The example's truth is known (simulated): each logger file's road is kept beside it
(``<results>/example/truth/<name>.csv``) for the accuracy check only; nothing upstream of it
uses the truth or the true car.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import numpy as np

from roadpipe.reconstruction.logger import STANDARD_GRAVITY
from roadpipe.reconstruction import readers, store
from roadpipe import io
from roadpipe.applications import generalisation
from roadpipe.applications import reconstruct
from roadpipe.estimators import selfcal
from roadpipe.io import InputError
from roadpipe.io import sha256_file as _sha256_file
from roadpipe.physics import assess
from roadpipe.physics import indices
from roadpipe.physics import formats
from roadpipe.physics import road
from roadpipe.physics import vehicle
from roadpipe.reconstruction import logger
from roadpipe.reconstruction import reconstructors

#: Columns of the survey table (one row per segment), in order.
TABLE_COLUMNS = ("drive", "segment", "start_m", "end_m", "start_lat", "start_lon", "end_lat",
                 "end_lon", "iri_m_per_km", "iso_class", "gd_n0_m3", "section", "method",
                 "partial")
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


def true_vehicle(cfg: dict) -> dict:
    """The example's TRUE car: the config's (nominal, data-sheet) vehicle off by a tolerance.

    ``roadpipe.physics.vehicle.nominal_parameters(load_parameters(cfg["vehicle"]), uncertainty, seed)``
    with ``cfg["example"]["true_vehicle"] = {uncertainty, seed}``: every mass, inertia,
    stiffness and damping multiplied by its own factor in ``[1 - u, 1 + u]``. The function is
    the same one the main workflow uses to make a nominal truck from the true one; the relation
    is symmetric (the data sheet is the true car off by its tolerance, or the other way round),
    so here it makes the car that really drives, and ``cfg["vehicle"]`` stays what the user
    believes in. The example's logger files and the calibration run are simulated with this
    car; nothing downstream sees it (no inverse crime). With ``vehicle: unknown`` (no data
    sheet) the example's data sheet is ``example.true_vehicle.vehicle`` instead, which only the
    example's simulation sees.
    """
    tv = cfg["example"]["true_vehicle"]
    sheet = tv.get("vehicle", cfg["vehicle"])
    if sheet == UNKNOWN_VEHICLE:
        raise ValueError("vehicle: unknown: the example simulates its logger files from "
                         "example.true_vehicle.vehicle (a parameter file); give one")
    out = vehicle.nominal_parameters(vehicle.load_parameters(sheet),
                                     uncertainty=float(tv["uncertainty"]), seed=int(tv["seed"]))
    out["name"] = f"{out.get('name', 'vehicle')}_true_example"
    return out


def _route(route: dict, s_m) -> tuple[np.ndarray, np.ndarray]:
    """lat/lon [deg] at distance ``s_m`` [m] (>= 0) from the start of a synthetic route:
    from (``lat``, ``lon``) heading ``heading_deg`` + ``meander_deg`` sin(2 pi s /
    ``meander_wavelength_m``), integrated on a 1 m grid on a local flat Earth (mean radius)."""
    s = np.asarray(s_m, dtype=float)
    ds = 1.0
    grid = np.arange(0.0, float(max(s.max(), 0.0)) + 2 * ds, ds)
    heading = np.radians(route["heading_deg"] + route["meander_deg"]
                         * np.sin(2 * math.pi * grid / route["meander_wavelength_m"]))
    north = np.concatenate([[0.0], np.cumsum(np.cos(heading[:-1]) * ds)])
    east = np.concatenate([[0.0], np.cumsum(np.sin(heading[:-1]) * ds)])
    lat0, lon0 = float(route["lat"]), float(route["lon"])
    lat = lat0 + np.interp(s, grid, north) / _M_PER_DEG
    lon = lon0 + np.interp(s, grid, east) / (_M_PER_DEG * math.cos(math.radians(lat0)))
    return lat, lon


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
        raise ValueError(f"survey config: survey_files {spec!r} matches no logger file")
    out: dict[str, str] = {}
    for p in paths:
        if p.stem in out:
            raise ValueError(f"survey config: survey_files: {out[p.stem]} and {p} share the "
                             f"stem {p.stem!r} (the drive's name); rename one")
        out[p.stem] = str(p)
    return out


def simulate_logger_columns(cfg: dict, vehicle_cfg: dict, x_m, z_m, speed_kmh_at_x,
                            payload_fraction: float, noise_to_signal: float, rng,
                            route: dict, route_start_m: float = 0.0) -> dict:
    """One drive as the example's logger writes it: ``{file column: list of str}``.

    The vehicle (``vehicle_cfg`` at ``payload_fraction``, :func:`roadpipe.physics.vehicle.assemble_lpp`)
    is driven in time over the road ``x_m``/``z_m`` [m] at ``speed_kmh_at_x`` [km/h per station]
    (:func:`roadpipe.physics.vehicle.simulate_drive`, the config's ``simulation``); then, as a logger:

    - time [s] from a random clock start in [0, 1e4) s;
    - both accelerometers plus white noise of rms ``noise_to_signal`` x the channel's rms, in g
      WITH gravity (the sensor reads +1 g at rest), 6 decimals;
    - GPS speed in m/s, lat/lon at ``example.gps.rate_hz`` (empty cells between fixes, a
      fraction ``lost_fix_fraction`` of the fixes lost, never the first or last); lat/lon along
      ``route`` (:func:`_route`) at ``route_start_m`` + the distance travelled.

    Column names are the config's ``logger.mapping`` (roadpipe names where it maps none).
    """
    x = np.asarray(x_m, dtype=float)
    car = vehicle.assemble_lpp(vehicle_cfg, payload_fraction=float(payload_fraction))
    log_rate = float(cfg["drive_conditions"]["log_rate_hz"])
    sim = vehicle.simulate_drive(x, np.asarray(z_m, dtype=float), car,
                                 np.asarray(speed_kmh_at_x, dtype=float), log_rate_hz=log_rate,
                                 internal_rate_hz=cfg["simulation"]["internal_rate_hz"],
                                 antialias=cfg["simulation"]["antialias"])
    mapping = cfg["logger"]["mapping"]
    t = np.asarray(sim["time_s"], dtype=float)
    cols = {mapping.get("time_s", "time_s"): [f"{v:.4f}" for v in t + float(rng.uniform(0, 1e4))]}
    for name in ("accel_sprung_mps2", "accel_front_axle_mps2"):
        a = np.asarray(sim[name], dtype=float)
        a = a + rng.standard_normal(a.size) * float(np.std(a)) * float(noise_to_signal)
        g = (a + STANDARD_GRAVITY) / STANDARD_GRAVITY    # the sensor reads +1 g at rest
        cols[mapping.get(name, name)] = [f"{v:.6f}" for v in g]
    gps = cfg["example"]["gps"]
    step = max(1, int(round(log_rate / float(gps["rate_hz"]))))
    fix = np.zeros(t.size, dtype=bool)
    fix[::step] = True
    lost = rng.uniform(size=t.size) < float(gps["lost_fix_fraction"])
    lost[:step + 1] = False
    lost[-step - 1:] = False
    fix &= ~lost
    fix[-1] = True
    lat, lon = _route(route, float(route_start_m) + np.asarray(sim["distance_m"], dtype=float))
    v_mps = np.asarray(sim["speed_kmh"], dtype=float) / 3.6
    for name, values, fmt in (("speed_kmh", v_mps, "{:.3f}"), ("lat", lat, "{:.7f}"),
                              ("lon", lon, "{:.7f}")):
        cols[mapping.get(name, name)] = [fmt.format(v) if f else "" for v, f in zip(values, fix)]
    return cols


def write_logger_file(path, columns: dict) -> Path:
    """Write ``{column: list of str}`` as the example logger's CSV (header row, no comments),
    atomically."""
    path = Path(path)
    with io.atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(list(columns))
            w.writerows(zip(*columns.values()))
    return path


#: What a malformed example file gets: this text in one acceleration cell (as a logger that
#: wrote an overflow marker), on the data row :data:`MALFORMED_ROW`.
MALFORMED_CELL = "overflow"
MALFORMED_ROW = 50


def example_logger_file(cfg: dict, vehicle_cfg: dict, i: int, path, truth_path=None) -> Path:
    """Simulate logger file ``i`` of :func:`example_files` and write it as the logger would.

    ``vehicle_cfg`` is the car that drives (the example's :func:`true_vehicle`). Road: drawn
    class and Gd(n0), defect (:func:`roadpipe.applications.generalisation.draw_drives`, ``example`` spec,
    road stream of the file's ``road``); speed profile, payload and noise of its ``draw``. A
    ``malformed`` file gets :data:`MALFORMED_CELL` in the body accelerometer's column on data
    row :data:`MALFORMED_ROW`. ``truth_path``: the road's profile over ``length_m``
    (``distance_m, elevation_m``), for the accuracy check only.
    """
    files = example_files(cfg)
    f = files[int(i)]
    spec = drive_spec(cfg, "example")
    spec["drives"] = len(files)
    rcfg = road_cfg(cfg, "example")
    length = rcfg["length_m"]
    draws = generalisation.draw_drives(spec, length)
    road, cond = draws[f["road"]], draws[f["draw"]]
    x, z = generalisation._road_of(road, spec, rcfg, f["road"], length + generalisation.RUN_OUT_M)
    v_x = generalisation.speed_profile(x, cond["speed"], cond["speed_profile"])
    rng = np.random.default_rng(np.random.SeedSequence([int(spec["seed"]), 13, int(i)]))
    cols = simulate_logger_columns(cfg, vehicle_cfg, x, z, v_x, cond["payload_fraction"],
                                   cond["noise_to_signal"], rng, cfg["example"]["route"],
                                   route_start_m=f["stretch"] * length)
    if f["malformed"]:
        name = cfg["logger"]["mapping"].get("accel_sprung_mps2", "accel_sprung_mps2")
        cols[name][min(MALFORMED_ROW, len(cols[name]) - 1)] = MALFORMED_CELL
    path = write_logger_file(path, cols)
    if truth_path is not None:
        keep = x <= length + 1e-9
        io.write_csv_columns(truth_path, {"distance_m": x[keep], "elevation_m": z[keep]})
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


def calibration_files(cfg: dict, vehicle_cfg: dict, logger_path, profile_path,
                      run: int = 0) -> dict:
    """The example's calibration stretch: its measured profile and the true car's logger file.

    ``cfg["calibration"]``: a road of ``length_m`` [m] synthesised at Gd(n0) = the geometric
    mean of ``iso_class`` (``seed``; the config's ``road`` PSD, random amplitudes as the survey
    roads), driven as run ``run`` of :func:`calibration_runs` (by default one run at a constant
    ``speed_kmh``: a calibration run is driven steadily) with its payload and noise, along
    ``route``. ``profile_path``: the
    "profilometer" measurement, ``distance_m, elevation_m`` over ``[0, length_m]`` on the road's
    ``dx_m`` grid, exact (a profilometer's error is far below the car's; not modelled); the same
    road for every run. ``logger_path``: the logger file (:func:`simulate_logger_columns`,
    :func:`write_logger_file`, the same writer as the survey's files), its noise and clock from
    stream ``run + 1`` of the calibration seed (run 0 is the single-run example's file when
    both are driven alike). ``vehicle_cfg``: the car that drives (:func:`true_vehicle`).
    Returns the drawn conditions.
    """
    c = cfg["calibration"]
    runs = calibration_runs(cfg)
    r = runs[int(run)]
    length = float(c["length_m"])
    gd0 = road.gd_n0(str(c["iso_class"]), "mean")
    psd = cfg["road"]["psd"]
    seq = np.random.SeedSequence([int(c["seed"]), 17])
    rngs = [np.random.default_rng(s) for s in seq.spawn(max(2, len(runs) + 1))]
    road_rng, log_rng = rngs[0], rngs[int(run) + 1]
    x, z = road.synthesize_profile(
        length + generalisation.RUN_OUT_M, cfg["road"]["dx_m"], gd0, road_rng,
        band_cpm=tuple(psd["band_cpm"]), n0_cpm=psd["n0_cpm"], waviness=psd["waviness"],
        waviness_high=psd["waviness_high"], amplitudes=cfg["drive_conditions"]["amplitudes"])
    knots = r["speed_kmh"]
    v_x = np.interp(x, np.linspace(x[0], x[-1], len(knots)), knots) if len(knots) > 1 \
        else np.full(x.size, knots[0])
    cols = simulate_logger_columns(cfg, vehicle_cfg, x, z, v_x, r["payload_fraction"],
                                   r["noise_to_signal"], log_rng, c["route"])
    write_logger_file(logger_path, cols)
    keep = x <= length + 1e-9
    io.write_csv_columns(profile_path, {"distance_m": x[keep], "elevation_m": z[keep]})
    return {"gd_n0_m3": gd0, "length_m": length, "run": int(run), **r}


def calibrate(cfg: dict, nominal_params: dict, logger_path, profile_path, vehicle_path,
              summary_path=None, normalised_path=None) -> dict:
    """Calibrate the nominal vehicle on the calibration stretch -> the calibrated vehicle YAML.

    ``logger_path``/``profile_path``: one calibration run and its measured profile, or a list
    of each (several runs, same vehicle and load: other speeds, other days, other stretches).
    Each run is calibrated on its own as below (its own offset; refused as a whole when one
    run's factor sits on its bound), then the factors are combined by
    :func:`roadpipe.estimators.selfcal.combine_known_road_calibrations` (inverse-variance weighted mean,
    Birge-inflated standard errors; runs that disagree beyond their errors are warned) and the
    calibrated vehicle is made from the combination. ``normalised_path``: one path per run
    (a list for several; default beside ``vehicle_path``, numbered from the second run).

    The calibration logger file is read as every survey file is
    (:func:`roadpipe.reconstruction.logger.read_logger` with the config's ``logger`` block, then
    :meth:`~roadpipe.reconstruction.logger.LoggerRecord.to_csv` to ``normalised_path`` (default: beside
    ``vehicle_path``) and
    :func:`roadpipe.reconstruction.readers.read_record` with the speed per sample), the measured profile
    by :func:`roadpipe.io.read_csv_columns`; then, as ``roadpipe calibrate``
    (:func:`roadpipe.applications.calibrate.calibrate_command`):
    :func:`roadpipe.estimators.selfcal.calibrate_on_known_road` from ``nominal_params`` (the config's
    ``vehicle``) on the channels of ``range_linear.channels`` the record has, with the along-road
    offset fitted (``calibration.max_offset_m``); a factor on its bound refuses the calibration
    (InputError, nothing written) unless ``calibration.allow_bounds``; the calibrated vehicle
    (:meth:`~roadpipe.estimators.selfcal.KnownRoadCalibration.vehicle_parameters`: the calibration run's
    payload folded into the body, to be used at payload 0) is written by
    :func:`roadpipe.reconstruction.store.save_calibrated_vehicle` with its provenance. It is NOT registered
    in a manifest here: :func:`fit_range_model` writes the models directory's manifest and then
    registers it (:func:`roadpipe.reconstruction.store.write_manifest` rewrites the whole manifest).

    ``summary_path`` (JSON): the calibration's factors, standard errors, offset, rms residuals
    (after the fit and with the nominal vehicle) [m/s^2] and relative to the record's rms,
    condition number, warnings and notes, plus the record's own warnings and the reader's notes;
    with several runs the top level holds the combination (``factors``, ``std_error``,
    ``combination``: chi2 per factor, ``warnings``: the combination's and every run's, prefixed)
    and ``runs`` each run's summary as one run's. Returns that summary.

    Factors: ``calibration.factors`` (default :data:`roadpipe.estimators.selfcal.KNOWN_ROAD_FACTORS`). The
    example holds the body's mass and fits the front unsprung mass instead of the payload (see
    config/survey.yaml): measured on its 2 km stretch (class B, 60 km/h, 2 % noise), rms residual
    0.0142 m/s^2 body / 0.382 m/s^2 front axle (3.46 % / 5.35 % of the record's rms; nominal
    vehicle 0.0595 / 1.245 m/s^2), no warning, condition number 8.9, largest |correlation| 0.92
    (front tyre stiffness / front unsprung mass), 2.2 s for the fit; the calibrated car is the true car times
    1.0875 (the scale of the held mass) within 1.92 % for every fitted quantity.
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
    for lp, pp, npath in zip(loggers, profiles, normalised):
        npath = Path(npath)
        npath.parent.mkdir(parents=True, exist_ok=True)
        rec0, rec, channels = read_calibration_record(cfg, lp, npath)
        prof = read_measured_profile(pp)
        speed = rec.sample_speed_kmh if rec.sample_speed_kmh is not None else rec.speed_kmh
        cal = selfcal.calibrate_on_known_road(
            prof["distance_m"], prof["elevation_m"], rec.channels, rec.distance_m, speed,
            nominal_params, factors=list(c.get("factors", selfcal.KNOWN_ROAD_FACTORS)),
            fit_offset=True, max_offset_m=float(c.get("max_offset_m", 5.0)))
        on_bound = [w for w in cal.warnings if "sits on its bound" in w]
        if on_bound and not bool(c.get("allow_bounds", False)):
            raise io.InputError(f"{lp}: calibration refused: {on_bound[0]} (outside the "
                                "physical range the calibration accepts; calibration.allow_bounds "
                                "writes it anyway)")
        sha = {p: hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in (lp, pp)}
        runs.append({
            "record": str(lp), "record_sha256": sha[lp], "profile": str(pp),
            "profile_sha256": sha[pp],
            **{k: v for k, v in cal.as_dict().items() if k != "correlation"},
            "largest_abs_correlation": _largest_correlation(cal),
            "record_warnings": list(rec.warnings), "reader_notes": list(rec0.notes)})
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
           "rms_residual", "relative_rms_residual")

    def run_provenance(r, keys):
        return {("rms_residual_mps2" if k == "rms_residual" else k): r[k] for k in keys}

    command = "roadpipe.applications.survey.calibrate (workflow/Snakefile.survey, rule survey_calibrate)"
    nominal = {"nominal_vehicle": str(cfg["vehicle"])}
    if len(runs) == 1:   # the key order the single-run file has always had
        provenance = {"command": command, **run_provenance(runs[0], files), **nominal,
                      **run_provenance(runs[0], fit)}
    else:
        provenance = {"command": command, **nominal,
                      "runs": [run_provenance(r, files + fit) for r in runs],
                      "factors": factors, "std_error": std_error,
                      "combination": "inverse-variance weighted mean of the runs' factors "
                                     "(roadpipe.estimators.selfcal.combine_known_road_calibrations)"}
    provenance.update({
        "anchor": "front unsprung mass held at nominal (the overall mass scale is not "
                  "identifiable from accelerations)",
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


def read_measured_profile(profile_path) -> dict:
    """The calibration stretch's measured profile (CSV, ERD, OpenCRG, netCDF;
    :func:`roadpipe.physics.formats.read_profile`) as ``{"distance_m", "elevation_m"}``."""
    ds = formats.read_profile(profile_path, allow_irregular=True)
    return {"distance_m": np.asarray(ds["distance_m"].values, float),
            "elevation_m": np.asarray(ds["elevation_m"].values, float)}


def calibration_grid(cfg: dict, logger_path, normalised_path) -> tuple:
    """A calibration logger file on the ``road.dx_m`` grid, as
    :func:`calibration_training_drive` puts it there: ``(x, channels, speed_kmh, note,
    channel names)``."""
    _, rec, channels = read_calibration_record(cfg, logger_path, normalised_path)
    dx = float(cfg["road"]["dx_m"])
    speed = (rec.sample_speed_kmh if rec.sample_speed_kmh is not None
             else np.full(rec.distance_m.size, float(rec.speed_kmh)))
    x, chans, note = readers.resample(rec.distance_m, {**rec.channels, "speed_kmh": speed}, dx)
    v = np.maximum(chans.pop("speed_kmh"), 0.1)
    return x, chans, v, note, channels


def calibration_training_drive(cfg: dict, logger_path, profile_path, offset_m: float,
                               normalised_path, grid=None):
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
    retarget it at another offset without reading the file again."""
    x, chans, v, note, channels = grid or calibration_grid(cfg, logger_path, normalised_path)
    prof = read_measured_profile(profile_path)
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
            "offset_m": float(offset_m), "stations": int(keep.sum()),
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


def is_unknown_vehicle(cfg: dict) -> bool:
    return str(cfg["vehicle"]) == UNKNOWN_VEHICLE


def calibration_speed_span(cfg: dict) -> tuple[float, float]:
    """Lowest and highest speed [km/h] of the example's calibration runs
    (:func:`calibration_runs`; piecewise linear, so the extremes are knots)."""
    v = [k for r in calibration_runs(cfg) for k in r["speed_kmh"]]
    return float(min(v)), float(max(v))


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
    ``calibration.runs`` must share one ``payload_fraction`` (a user's files are the user's to
    drive at one load; runs that disagree are warned in the calibration's summary).
    """
    if not is_unknown_vehicle(cfg):
        if cfg["calibration"].get("runs"):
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
    if own is None:
        lo, hi = calibration_speed_span(cfg)
        slo, shi = example_speed_span(cfg)
        if slo < lo - 1e-9 or shi > hi + 1e-9:
            raise ValueError(f"survey config: vehicle: unknown: the example's survey files drive "
                             f"at {slo:.3g}-{shi:.3g} km/h, outside the calibration.runs' "
                             f"{lo:.3g}-{hi:.3g} km/h; widen the runs' speeds")


def user_calibration_set(cfg: dict) -> list[dict] | None:
    """The user's calibration drives (config ``calibration_files``, every entry ``{logger,
    profile}``) or ``None`` (the example's simulated runs: :func:`example_calibration_set`);
    missing files are refused (one line, ValueError). The count is
    :func:`check_calibration_set`'s."""
    entries = cfg.get("calibration_files")
    if entries is None:
        return None
    out = [{k: str(e[k]) for k in ("logger", "profile")} for e in entries]
    for e in out:
        for k, path in e.items():
            if not Path(path).is_file():
                raise ValueError(f"survey config: calibration_files {k} {path!r} is not a file")
    return out


def example_calibration_set(cfg: dict, results_dir) -> list[dict]:
    """The example's calibration drives under ``results_dir``: ``[{logger, profile}]``, one per
    run of :func:`calibration_runs`, all over one measured stretch. ``vehicle: unknown``:
    ``example/calibration_runs/run_<k>.csv``; a named vehicle: ``example/calibration/logger.csv``
    for the single run (no ``calibration.runs``), else ``example/calibration/run_<k>.csv``."""
    root = Path(results_dir, "example")
    n = len(calibration_runs(cfg))
    if is_unknown_vehicle(cfg):
        folder, names = root / "calibration_runs", [f"run_{k:02d}.csv" for k in range(n)]
    else:
        folder = root / "calibration"
        names = (["logger.csv"] if not cfg["calibration"].get("runs")
                 else [f"run_{k:02d}.csv" for k in range(n)])
    return [{"logger": str(folder / name), "profile": str(folder / "profile.csv")}
            for name in names]


def _uniform_profile(profile_path, dx: float) -> tuple[np.ndarray, np.ndarray]:
    prof = read_measured_profile(profile_path)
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
    a poor held-out model is noise; offsets 0 stay unless moving them helps). Only offsets RELATIVE to the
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
    profiles = [_uniform_profile(e["profile"], dx) for e in entries]
    grids = [calibration_grid(cfg, e["logger"], Path(workdir, f"calibration_{k:02d}.csv"))
             for k, e in enumerate(entries)]

    def training_set(offsets):
        return [calibration_training_drive(cfg, e["logger"], e["profile"], off, None, grid=g)
                for e, off, g in zip(entries, offsets, grids)]

    def leave_one_out(drives):
        out = []
        for k, (drive, target, _) in enumerate(drives):
            others = [d for j, d in enumerate(drives) if j != k]
            model, _ = reconstructors.RangeLinear.fit([d[0] for d in others],
                                                       [d[1] for d in others], **spec)
            z = model.reconstruct(drive)
            lag, _ = profile_lag_m(z, drive.distance_m + offsets[k], *profiles[k], dx, band,
                                   max_off)
            out.append({**_held_out_check(model, drive, target, dx, cfg), "lag_m": lag})
        return out

    offsets = np.zeros(len(entries))
    rounds, best = [], None
    for _ in range(ALIGNMENT_ROUNDS):
        drives = training_set(offsets)
        checks = leave_one_out(drives)
        lags = np.array([c["lag_m"] for c in checks])
        r_med = float(np.median([c["band_r"] for c in checks]))
        rounds.append({"offsets_m": offsets.tolist(), "held_out_lags_m": lags.tolist(),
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
                    "offset_m": float(off), "length_m": info["length_m"],
                    "speed_kmh": info["speed_kmh"],
                    "held_out": {k: v for k, v in c.items() if k != "iri_error_percent"}}
                   for e, off, (*_, info), c in zip(entries, offsets, drives, checks)],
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


#: The models manifest's ``vehicle`` entry of a ``vehicle: unknown`` survey (no file: nothing
#: to start the Kalman route from; :func:`roadpipe.reconstruction.store.kalman_vehicle` refuses it).
NO_VEHICLE_ENTRY = {"model": UNKNOWN_VEHICLE,
                    "note": "trained on calibration drives alone (survey vehicle: unknown): no "
                            "vehicle model; --method kalman needs --vehicle"}


def mark_no_vehicle(models_dir) -> dict:
    """Set ``<models_dir>/MANIFEST.json``'s ``vehicle`` to :data:`NO_VEHICLE_ENTRY` (after
    :func:`roadpipe.reconstruction.store.write_manifest`, which rewrites the manifest)."""
    manifest = store.read_manifest(models_dir)
    manifest["vehicle"] = dict(NO_VEHICLE_ENTRY)
    io.write_json(Path(models_dir, "MANIFEST.json"), manifest)
    return manifest


def _segment_rows(name: str, summary: dict, profile: dict, rec, cfg: dict) -> list[dict]:
    """Rows of segments.csv; ``profile`` the reconstruction's ``distance_m``/``elevation_m``."""
    x, z = np.asarray(profile["distance_m"]), np.asarray(profile["elevation_m"])
    dx = float(np.median(np.diff(x)))
    # roadpipe.physics.indices' segment convention, as `roadpipe iri --segment-m` with its index
    # options: from the first station at exact multiples of segment_m (no drift when it is
    # not a whole number of samples), one continuous Golden-Car run, the last (shorter)
    # segment reported and flagged partial. For 100 m at 0.25 m: reconstruct's own segments.
    table = indices.two_track_indices(z, None, dx, segment_m=float(summary["segment_m"]),
                                      start_m=float(x[0]))["segments"]
    starts, ends, iri = table["start_m"], table["end_m"], table["iri_left"]
    band = tuple(cfg["assessment"]["classify_band_cpm"])
    nper = int(cfg["assessment"]["welch_nperseg"])
    # chainage of the reconstruction -> lat/lon (the logger's fixes, interpolated by
    # read_logger). The reconstruction's stations are the record's own distance (speed
    # integrated over time from 0, as read_logger's distance_m); its profile starts later
    # (x[0] > 0: the model's past taps), so the chainage is NOT shifted to the record's start.
    start_ll, end_ll = _lat_lon_at(rec, starts), _lat_lon_at(rec, ends)
    lengths = ends - starts
    sections = indices.homogeneous_sections(iri, lengths) if iri.size > 1 else []
    sec_of = np.zeros(iri.size, dtype=int)
    for k, sec in enumerate(sections):
        sec_of[int(sec["first"]):int(sec["stop"])] = k
    segs = []
    for a, b in zip(starts, ends):
        seg = z[(x >= a - 1e-9) & (x <= b + 1e-9)]
        segs.append(seg[np.isfinite(seg)])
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
                     "method": summary["model"]["family"], "partial": bool(table["partial"][k])})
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


#: Columns of ``survey/drives.csv`` (one row per logger file), in order.
DRIVE_COLUMNS = ("file", "status", "reason", "km", "segments")
#: File name of a drive's status beside its other outputs (the rule's declared output).
STATUS_FILE = "status.json"


def process_drive(logger_path, out_dir, models_dir, cfg: dict) -> dict:
    """One logger file -> ``out_dir`` (reconstruct's profile.csv and summary.json, profile.nc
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
    rec = logger.read_logger(logger_path, lg["mapping"], accel_units=lg["accel_units"],
                             speed_units=lg["speed_units"], gravity=lg["gravity"])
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
    summary["exports"] = drive_exports(Path(logger_path).stem, out_dir, rec, cfg, profile)
    return summary


#: Logger files per survey job when the config does not say (``drives_per_job``).
DRIVES_PER_JOB = 10


def drive_batches(drives, per_job=DRIVES_PER_JOB) -> dict[str, list[str]]:
    """The survey's drives in order, in batches of ``per_job``: ``{"survey_drive_<k>": [drive,
    ...]}``, k = 0, 1, ... (four digits), the last batch shorter.

    Decision (issue 13, "Scale"): a drive's own job spends ~3 CPU-s starting Python and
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

    Decision (issue 13, "a bad file fails its own job ... and the survey table lists failed
    files and why"): a logger file that :func:`roadpipe.reconstruction.logger.read_logger` or the
    reconstruction refuses is a RESULT of the survey, not a failure of the workflow. Its status
    is ``{"file", "status": "refused", "reason"}`` (``reason`` the one-line
    :class:`roadpipe.io.InputError`, the file's path included) and no ``segments.csv`` is left;
    the job succeeds, so ``survey_table`` runs with every other file and lists it in
    ``drives.csv``. A success is ``{"file", "status": "ok", "reason": "", "km" (length of road
    reconstructed [km]), "seconds" (wall time of reading and reconstructing [s]),
    "drive_seconds" (the record's duration [s]), "segments" (rows of segments.csv)}``. Any
    other exception (a bug, a missing model) is not caught: that job fails and, under
    ``--keep-going``, the table waits for it to be fixed.
    """
    import time

    out_dir = Path(out_dir)
    start = time.perf_counter()
    try:
        summary = process_drive(logger_path, out_dir, models_dir, cfg)
    except InputError as exc:
        for stale in ("segments.csv", *DRIVE_EXPORTS):
            (out_dir / stale).unlink(missing_ok=True)
        reason = " ".join(str(exc).split())
        status = {"file": str(logger_path), "status": "refused", "reason": reason}
    else:
        span = [float(v) for v in summary["reconstructed_span_m"]]
        t = summary["record_duration_s"]
        status = {"file": str(logger_path), "status": "ok", "reason": "",
                  "km": (span[1] - span[0]) / 1000.0, "seconds": time.perf_counter() - start,
                  "drive_seconds": t, "segments": int(summary["segment_rows"])}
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
    at both ends) and ``drives_csv`` (one row per logger file, :data:`DRIVE_COLUMNS`: file,
    ``ok``/``refused``, the refusal's one-line reason, km reconstructed, segments). Returns
    ``{"segments", "drives", "ok", "refused"}`` counts.
    """
    statuses = [json.loads(Path(f).read_text()) for f in status_files]
    rows, drive_rows = [], []
    for f, st in zip(status_files, statuses):
        seg = []
        if st["status"] == "ok":
            seg = _read_rows(Path(f).with_name("segments.csv"))
        rows += seg
        drive_rows.append({"file": Path(st["file"]).name, "status": st["status"],
                           "reason": st.get("reason", ""),
                           "km": f"{st['km']:.4f}" if st["status"] == "ok" else "",
                           "segments": len(seg) if st["status"] == "ok" else 0})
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
    n_ok = sum(st["status"] == "ok" for st in statuses)
    return {"segments": len(rows), "drives": len(statuses), "ok": n_ok,
            "refused": len(statuses) - n_ok}


# ----------------------------------------------------------------------------- ERD, localized
#: A drive's files beside reconstruct's, written by :func:`drive_exports` (issue 14): the
#: reconstructed profile in text ERD for ProVAL & co. (config ``profile_format: erd``) and the
#: localized-roughness exceedances (config ``localized``).
ERD_FILE = "profile.erd"
LOCALIZED_FILE = "localized.csv"
DRIVE_EXPORTS = (ERD_FILE, LOCALIZED_FILE)
#: Columns of a drive's localized.csv and of survey/localized.csv (one row per exceedance).
LOCALIZED_COLUMNS = ("drive", "exceedance", "start_m", "end_m", "length_m", "start_lat",
                     "start_lon", "end_lat", "end_lon", "peak_m_per_km", "peak_at_m", "segment",
                     "area_m_per_km_m")
#: The config's ``localized`` block when it is absent (as workflow/schemas/survey.schema.yaml;
#: config/survey.yaml says why): base 25 ft [m], threshold [m/km], merge gap [m].
LOCALIZED_DEFAULTS = {"base_m": 7.62, "threshold_m_per_km": 10.0, "merge_gap_m": 7.62}


def _lat_lon_at(rec, s_m) -> list[tuple]:
    """lat/lon [deg] of a logger record at each of its chainages ``s_m`` [m] (its fixes
    interpolated on its distance, as read_logger's ``distance_m``); ``(None, None)`` each
    without fixes."""
    s = np.atleast_1d(np.asarray(s_m, dtype=float))
    if rec is None or rec.lat is None:
        return [(None, None)] * s.size
    ok = np.isfinite(rec.lat) & np.isfinite(rec.lon)
    if not ok.any():
        return [(None, None)] * s.size
    d0 = rec.distance_m[ok]
    return list(zip(np.interp(s, d0, rec.lat[ok]).tolist(), np.interp(s, d0, rec.lon[ok]).tolist()))


def localized_rows(name: str, x_m, z_m, rec, base_m: float, threshold_m_per_km: float,
                   merge_gap_m: float, segment_m: float) -> list[dict]:
    """Localized roughness of one drive's reconstructed profile: one row per exceedance.

    :func:`roadpipe.physics.indices.localized_roughness` on the elevation ``z_m`` [m] at the uniform
    stations ``x_m`` [m] (the survey's chainage): the continuous IRI over ``base_m`` [m]
    (window centres from the first station), its runs strictly above ``threshold_m_per_km``
    [m/km], runs at most ``merge_gap_m`` [m] apart merged. Per exceedance
    (:data:`LOCALIZED_COLUMNS`): ``start_m``/``end_m`` [m] (first centre - dx/2, last + dx/2),
    ``length_m``, lat/lon of both ends from ``rec``'s GPS fixes (None without), the peak
    continuous IRI [m/km] and its chainage, the ``segment_m`` segment of segments.csv that
    holds the peak (segments from the first station at multiples of ``segment_m``), and
    ``area_m_per_km_m``, the area above the threshold [m/km x m].
    """
    x, z = np.asarray(x_m, dtype=float), np.asarray(z_m, dtype=float)
    dx = io.uniform_spacing(x)
    res = indices.localized_roughness(z, dx, float(threshold_m_per_km), base_m=float(base_m),
                                      start_m=float(x[0]), merge_gap_m=float(merge_gap_m))
    rows = []
    found = res["left"]["exceedances"]
    ends = _lat_lon_at(rec, [e["start_m"] for e in found] + [e["end_m"] for e in found])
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


def drive_exports(name: str, out_dir, rec, cfg: dict, profile: dict | None = None) -> dict:
    """One reconstructed drive in the pavement tools' format and index (issue 14): ``profile.erd``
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

    ``rec``: the drive's :class:`roadpipe.reconstruction.logger.LoggerRecord` (its lat/lon). Returns
    ``{"erd": written or not, "exceedances": rows of localized.csv}``.
    """
    out_dir = Path(out_dir)
    p = profile or io.read_csv_columns(out_dir / "profile.csv", ["distance_m", "elevation_m"])
    x, z = np.asarray(p["distance_m"], float), np.asarray(p["elevation_m"], float)
    erd = str(cfg.get("profile_format", "csv")) == "erd"
    if erd:
        formats.write_erd(out_dir / ERD_FILE, x, [z], labels=["elevation_est"],
                          title=f"roadpipe survey {name} reconstructed profile ({cfg['method']})",
                          digits=9)
    else:
        (out_dir / ERD_FILE).unlink(missing_ok=True)
    loc = localized_config(cfg)
    rows = localized_rows(name, x, z, rec, loc["base_m"], loc["threshold_m_per_km"],
                          loc["merge_gap_m"], float(cfg["segment_m"]))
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
        if st["status"] != "ok":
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
    seg = [r for r in rows if all(str(r.get(k, "")) not in ("", "None", "nan")
                                  for k in ("start_lat", "start_lon", "end_lat", "end_lon"))]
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
#: The issue's targets (issue 13): median band R over the drives, and the 90th percentile of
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


def drive_accuracy(profile_csv, summary_json, truth_csv, cfg: dict) -> tuple[dict, list[dict]]:
    """One drive's reconstruction against the simulated truth: ``(row, segment rows)``.

    The truth (the road's profile on the ``road.dx_m`` grid from 0) is interpolated onto the
    reconstruction's stations (the same grid: exact) over the reconstructed span only, so both
    IRIs cover the same span and start their 11 m initialisation at the same station.

    - ``band_r``: Pearson's R (:func:`roadpipe.physics.assess.pearson_r`) of the two profiles
      band-passed to ``assessment.observable_band_m`` (1-50 m; :func:`roadpipe.physics.assess.bandpass`),
      the waveband a vehicle observes;
    - per segment: the estimated and the true IRI on the survey table's segments
      (:func:`roadpipe.physics.indices.two_track_indices` with ``segment_m`` from the first station,
      as segments.csv; the last, partial segment included as the table reports it) and
      ``iri_error_percent`` = 100 (estimate - true) / true.
    """
    p = io.read_csv_columns(profile_csv, ["distance_m", "elevation_m"])
    t = io.read_csv_columns(truth_csv, ["distance_m", "elevation_m"])
    x, z = np.asarray(p["distance_m"], float), np.asarray(p["elevation_m"], float)
    ok = np.isfinite(z)
    x, z = x[ok], z[ok]
    zt = np.interp(x, t["distance_m"], t["elevation_m"])
    dx = float(np.median(np.diff(x)))
    band = tuple(cfg["assessment"]["observable_band_m"])
    r = assess.pearson_r(assess.bandpass(z, dx, band), assess.bandpass(zt, dx, band))
    summary = json.loads(Path(summary_json).read_text())
    seg_m = float(summary["segment_m"])
    mine = indices.two_track_indices(z, None, dx, seg_m, start_m=float(x[0]))
    true = indices.two_track_indices(zt, None, dx, seg_m, start_m=float(x[0]))
    est, tru = mine["segments"]["iri_left"], true["segments"]["iri_left"]
    starts, ends = mine["segments"]["start_m"], mine["segments"]["end_m"]
    err = 100.0 * (est - tru) / tru
    cls = assess.classify_profile(zt, dx, band_cpm=tuple(cfg["assessment"]["classify_band_cpm"]),
                                  nperseg=int(cfg["assessment"]["welch_nperseg"]))
    name = Path(profile_csv).parent.name
    segs = [{"drive": name, "segment": k, "start_m": float(a), "end_m": float(b),
             "iri_true_m_per_km": float(v), "iri_est_m_per_km": float(e),
             "iri_error_percent": float(q)}
            for k, (a, b, v, e, q) in enumerate(zip(starts, ends, tru, est, err))]
    row = {"drive": name, "segments": int(est.size), "band_r": float(r),
           "iso_class_true": cls["iso_class"],
           "iri_true_m_per_km": float(true["iri_left_m_per_km"]),
           "iri_est_m_per_km": float(summary["iri_m_per_km"]),
           "median_abs_iri_error_percent": float(np.median(np.abs(err))),
           "p90_abs_iri_error_percent": float(np.percentile(np.abs(err), 90))}
    return row, segs


def calibration_check(nominal: dict, calibrated: dict, true: dict, factors) -> dict:
    """How close the calibrated vehicle came to the example's true car (the example knows it).

    The overall mass scale is not identifiable from accelerations (one mass is held at its
    data-sheet value), so a calibration is right when calibrated / true is ONE number for every
    fitted quantity: reported are that ratio per quantity, its median (the scale the held mass
    imposed) and each ratio's deviation from the median [%]; beside them true / nominal, the
    data sheet's error the calibration had to find.
    """
    rows = {}
    keys = [("body", "sprung_mass_kg")] + [
        (blk, k) for blk in ("body", "front_axle", "rear_axle") for k in true[blk]
        if k != "sprung_mass_kg"]
    fitted = set()
    for name in factors:
        if name == "pitch_inertia":
            fitted.add(("body", "pitch_inertia_kgm2"))
            continue
        axles = ("front_axle", "rear_axle")
        base = name
        if name.startswith(("front_", "rear_")):
            axles, base = (name.split("_", 1)[0] + "_axle",), name.split("_", 1)[1]
        fitted |= {(a, selfcal.AXLE_FACTOR_KEYS[base]) for a in axles}
    for blk, k in keys:
        if not float(true[blk][k]):
            continue
        rows[f"{blk}.{k}"] = {"true_over_nominal": float(true[blk][k]) / float(nominal[blk][k]),
                              "calibrated_over_true": float(calibrated[blk][k]) / float(true[blk][k]),
                              "fitted": (blk, k) in fitted}
    fit = [v["calibrated_over_true"] for v in rows.values() if v["fitted"]]
    scale = float(np.median(fit)) if fit else float("nan")
    for v in rows.values():
        v["deviation_from_scale_percent"] = 100.0 * (v["calibrated_over_true"] / scale - 1.0)
    dev = [abs(v["deviation_from_scale_percent"]) for v in rows.values() if v["fitted"]]
    return {"scale": scale, "max_abs_deviation_percent": float(max(dev)) if dev else None,
            "parameters": rows}


def _fmt(v, nd=3):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return f"{v:.{nd}f}" if isinstance(v, float) else str(v)


def accuracy(status_files, truth_files, cfg: dict, out_csv, out_md, out_json,
             segments_csv=None, calibrated_vehicle=None) -> dict:
    """The example survey against its simulated truth (accuracy.csv / .md / .json).

    Per logger file (:func:`example_files`' kind; refused files listed without numbers): band R
    and the per-segment |IRI error| (:func:`drive_accuracy`); over the survey: the median band R
    over the ok drives and the median and 90th percentile of |IRI error| per segment pooled over
    every segment, with the issue's targets (:data:`TARGET_MEDIAN_BAND_R`,
    :data:`TARGET_P90_IRI_ERROR_PERCENT`); ``calibrated_vehicle`` (the calibrated YAML): the
    calibration against the true car (:func:`calibration_check`). ``segments_csv``: every
    segment's true and estimated IRI.
    """
    kinds = {f["name"]: f["kind"] for f in example_files(cfg)}
    rows, segs = [], []
    for sf, tf in zip(status_files, truth_files):
        st = json.loads(Path(sf).read_text())
        name = Path(sf).parent.name
        if st["status"] != "ok":
            rows.append({"drive": name, "kind": kinds.get(name, ""), "status": st["status"]})
            continue
        row, s = drive_accuracy(Path(sf).with_name("profile.csv"),
                                Path(sf).with_name("summary.json"), tf, cfg)
        rows.append({**row, "kind": kinds.get(name, ""), "status": "ok"})
        segs += s
    ok = [r for r in rows if r["status"] == "ok"]
    r_all = np.array([r["band_r"] for r in ok], float)
    e_all = np.abs(np.array([s["iri_error_percent"] for s in segs], float))
    summary = {
        "drives": len(rows), "ok": len(ok), "refused": len(rows) - len(ok),
        "segments": int(e_all.size),
        "km": float(sum(s["end_m"] - s["start_m"] for s in segs) / 1000.0),
        "median_band_r": float(np.median(r_all)) if r_all.size else None,
        "p10_band_r": float(np.percentile(r_all, 10)) if r_all.size else None,
        "min_band_r": float(r_all.min()) if r_all.size else None,
        "median_abs_iri_error_percent": float(np.median(e_all)) if e_all.size else None,
        "p90_abs_iri_error_percent": float(np.percentile(e_all, 90)) if e_all.size else None,
        "targets": {"median_band_r": TARGET_MEDIAN_BAND_R,
                    "p90_abs_iri_error_percent": TARGET_P90_IRI_ERROR_PERCENT},
    }
    summary["meets_band_r"] = (summary["median_band_r"] is not None
                               and summary["median_band_r"] >= TARGET_MEDIAN_BAND_R)
    summary["meets_iri"] = (summary["p90_abs_iri_error_percent"] is not None
                            and summary["p90_abs_iri_error_percent"] <= TARGET_P90_IRI_ERROR_PERCENT)
    if e_all.size:
        partial = np.array([s["end_m"] - s["start_m"] < float(cfg["segment_m"]) - 1e-6 for s in segs])
        if (~partial).any():
            summary["p90_abs_iri_error_percent_full_segments"] = float(
                np.percentile(e_all[~partial], 90))
    if calibrated_vehicle is not None:
        summary["calibration_vs_true_car"] = calibration_check(
            vehicle.load_parameters(cfg["vehicle"]), vehicle.load_parameters(calibrated_vehicle),
            true_vehicle(cfg), cfg["calibration"].get("factors", ()))
    write_table(out_csv, rows, ACCURACY_COLUMNS,
                cell=lambda v: f"{v:.6g}" if isinstance(v, float) else ("" if v is None else v))
    if segments_csv is not None:
        write_table(segments_csv, segs, ACCURACY_SEGMENT_COLUMNS)
    io.write_json(out_json, summary)
    with io.atomic_path(out_md) as tmp:
        tmp.write_text(_accuracy_md(summary, rows))
    return summary


def _accuracy_md(s: dict, rows: list[dict]) -> str:
    lines = ["# Survey accuracy against the simulated truth", "",
             f"{s['ok']} of {s['drives']} logger files reconstructed ({s['refused']} refused), "
             f"{s['segments']} segments, {s['km']:.2f} km.", "",
             "| measure | value | target | met |", "|---|---|---|---|",
             f"| median band R (1-50 m) over the drives | {_fmt(s['median_band_r'])} | "
             f">= {TARGET_MEDIAN_BAND_R} | {'yes' if s['meets_band_r'] else 'no'} |",
             f"| 90th percentile \\|IRI error\\| per segment [%] | "
             f"{_fmt(s['p90_abs_iri_error_percent'], 1)} | <= {TARGET_P90_IRI_ERROR_PERCENT:g} | "
             f"{'yes' if s['meets_iri'] else 'no'} |",
             f"| median \\|IRI error\\| per segment [%] | "
             f"{_fmt(s['median_abs_iri_error_percent'], 1)} | | |",
             f"| 10th percentile band R | {_fmt(s['p10_band_r'])} | | |", ""]
    cal = s.get("calibration_vs_true_car")
    if cal:
        lines += ["## Calibrated vehicle against the true car", "",
                  f"calibrated / true = {cal['scale']:.4f} (the overall mass scale, not "
                  "identifiable: one mass is held at its data-sheet value) for every fitted "
                  f"quantity within {_fmt(cal['max_abs_deviation_percent'], 2)} %.", "",
                  "| parameter | fitted | true / nominal | calibrated / true | deviation from scale [%] |",
                  "|---|---|---|---|---|"]
        for k, v in cal["parameters"].items():
            lines.append(f"| {k} | {'yes' if v['fitted'] else 'no'} | {v['true_over_nominal']:.4f} | "
                         f"{v['calibrated_over_true']:.4f} | {v['deviation_from_scale_percent']:+.2f} |")
        lines.append("")
    lines += ["## Per drive", "", "| " + " | ".join(ACCURACY_COLUMNS) + " |",
              "|" + "---|" * len(ACCURACY_COLUMNS)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(k)) if isinstance(r.get(k), float)
                                       else str(r.get(k, "")) for k in ACCURACY_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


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
