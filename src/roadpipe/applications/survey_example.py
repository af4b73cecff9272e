"""The survey's example: a simulated vehicle's logger files over simulated roads (with the
truth beside them), its calibration drives, and the accuracy of the survey against that truth."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from roadpipe import io
from roadpipe.applications import generalisation
from roadpipe.applications.survey import (ACCURACY_COLUMNS, ACCURACY_SEGMENT_COLUMNS, MALFORMED_CELL, MALFORMED_ROW, RECONSTRUCTED, TARGET_MEDIAN_BAND_R, TARGET_P90_IRI_ERROR_PERCENT, UNKNOWN_VEHICLE, drive_spec, example_files, road_cfg, write_table)
from roadpipe.estimators import selfcal
from roadpipe.physics import assess
from roadpipe.physics import indices
from roadpipe.physics import road
from roadpipe.physics import vehicle
from roadpipe.reconstruction.logger import STANDARD_GRAVITY
import csv
from roadpipe.applications import survey_model


#: Keys of ``example`` its simulated logger files need (used when ``survey_files`` is null).
EXAMPLE_KEYS = ("files", "length_m", "seed", "speed_range_kmh", "gps", "route", "true_vehicle")
#: Keys of ``calibration`` the example's simulated stretch needs (used when
#: ``calibration_files`` is null); ``speed_kmh``, ``payload_fraction`` and ``noise_to_signal``
#: only where ``calibration.runs`` does not give them.
CALIBRATION_EXAMPLE_KEYS = ("length_m", "iso_class", "seed", "route")


def example_use(cfg: dict) -> dict:
    """Which parts of the simulated example a survey config uses: ``{"survey": bool,
    "calibration": bool}`` -- the example's logger files when ``survey_files`` is absent or
    null, its calibration stretch (driven by the example's true car) when ``calibration_files``
    is."""
    return {"survey": cfg.get("survey_files") is None,
            "calibration": cfg.get("calibration_files") is None}


def check_example(cfg: dict) -> None:
    """Refuse, when the workflow starts (one line, InputError), an example block the config
    uses but cannot run; say nothing of one it does not use.

    Decision: the example's keys (``example``; ``calibration``'s ``length_m``, ``iso_class``,
    ``seed``, ``speed_kmh``, ``payload_fraction``, ``noise_to_signal``, ``route``, ``runs``) are
    not required by the schema, and neither are its cross-checks: with your own
    ``survey_files`` and ``calibration_files`` nothing is simulated from them, so an example
    speed range outside a narrowed ``training.speed_range_kmh``, or an example seed equal to
    a training seed, must not refuse the run. Where the example is used:

    - its logger files (``survey_files`` null): every key of :data:`EXAMPLE_KEYS`; with a
      vehicle parameter file ``example.speed_range_kmh`` inside ``training.speed_range_kmh``
      (the range model is trained there) and ``example.seed`` other than ``training.seed``
      (the survey's test roads are not its training roads);
    - its calibration stretch (``calibration_files`` null): :data:`CALIBRATION_EXAMPLE_KEYS`,
      ``speed_kmh`` without ``calibration.runs`` and ``payload_fraction``/``noise_to_signal``
      unless every run gives its own, and ``example.true_vehicle`` (the car that drives it);
      ``calibration.seed`` other than the used example's and the training's seeds.
    """
    from roadpipe.io import InputError
    from roadpipe.applications import survey_model

    use = example_use(cfg)
    ex = cfg.get("example") or {}
    cal = cfg.get("calibration") or {}
    tr = cfg.get("training") or {}
    named = not survey_model.is_unknown_vehicle(cfg)

    def need(block: str, keys, why: str) -> None:
        have = ex if block == "example" else cal
        missing = [k for k in keys if have.get(k) is None]
        if missing:
            raise InputError(f"survey config: {block}.{missing[0]} is required: {why}")

    if use["survey"]:
        need("example", EXAMPLE_KEYS, "survey_files is null, so the survey's logger files are "
             "the example's, simulated from the example block (give survey_files, your own "
             "logger files, to do without it)")
        lo, hi = ex["speed_range_kmh"]
        trained = tr.get("speed_range_kmh")
        if named and trained and (lo < trained[0] or hi > trained[1]):
            raise InputError(f"survey config: example.speed_range_kmh [{lo:g}, {hi:g}] must lie "
                             f"inside training.speed_range_kmh [{trained[0]:g}, {trained[1]:g}] "
                             "(the range model is trained there; the example's files are "
                             "simulated because survey_files is null)")
        if named and "seed" in tr and ex["seed"] == tr["seed"]:
            raise InputError("survey config: example.seed must differ from training.seed (the "
                             "example's roads would be the training roads)")
    if use["calibration"]:
        why = ("calibration_files is null, so the calibration drives are the example's, "
               "simulated over its known stretch (give calibration_files, your own logger "
               "files and measured profiles, to do without it)")
        runs = cal.get("runs") or []
        keys = list(CALIBRATION_EXAMPLE_KEYS)
        if not runs:
            keys.append("speed_kmh")
        keys += [k for k in ("payload_fraction", "noise_to_signal")
                 if not runs or any(k not in r for r in runs)]
        need("calibration", keys, why)
        need("example", ("true_vehicle",), why + "; the example's true car drives them")
        seeds = [("example.seed", ex.get("seed")) if use["survey"] else None,
                 ("training.seed", tr.get("seed")) if named else None]
        clash = [name for name, seed in filter(None, seeds) if seed == cal["seed"]]
        if clash:
            raise InputError(f"survey config: calibration.seed must differ from {clash[0]} (the "
                             "known stretch would be one of its roads)")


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

    ``cog_shift_m`` (default 0): the true car's c.o.g. that far [m] ahead of the data sheet's,
    the body and its sensors where they are
    (:func:`roadpipe.estimators.selfcal.shifted_cog_parameters`): a data sheet's c.o.g. is a
    design value, the loaded car's is not.
    """
    from roadpipe.estimators.selfcal import shifted_cog_parameters

    tv = cfg["example"]["true_vehicle"]
    sheet = tv.get("vehicle", cfg["vehicle"])
    if sheet == UNKNOWN_VEHICLE:
        raise ValueError("vehicle: unknown: the example simulates its logger files from "
                         "example.true_vehicle.vehicle (a parameter file); give one")
    out = vehicle.nominal_parameters(vehicle.load_parameters(sheet),
                                     uncertainty=float(tv["uncertainty"]), seed=int(tv["seed"]))
    out = shifted_cog_parameters(out, float(tv.get("cog_shift_m", 0.0)))
    out["name"] = f"{out.get('name', 'vehicle')}_true_example"
    return out


def _route(route: dict, s_m) -> tuple[np.ndarray, np.ndarray]:
    """lat/lon [deg] at distance ``s_m`` [m] (>= 0) from the start of a synthetic route:
    from (``lat``, ``lon``) heading ``heading_deg`` + ``meander_deg`` sin(2 pi s /
    ``meander_wavelength_m``), integrated on a 1 m grid on the plane tangent to the WGS84
    ellipsoid at the start (:func:`roadpipe.physics.geodesy.geodetic_from_local`, the
    inverse of the map the readers station a GPS track with: a spherical Earth would make the
    track 0.3-0.7 % short at these latitudes)."""
    from roadpipe.physics.geodesy import geodetic_from_local

    s = np.asarray(s_m, dtype=float)
    ds = 1.0
    grid = np.arange(0.0, float(max(s.max(), 0.0)) + 2 * ds, ds)
    heading = np.radians(route["heading_deg"] + route["meander_deg"]
                         * np.sin(2 * math.pi * grid / route["meander_wavelength_m"]))
    north = np.concatenate([[0.0], np.cumsum(np.cos(heading[:-1]) * ds)])
    east = np.concatenate([[0.0], np.cumsum(np.sin(heading[:-1]) * ds)])
    origin = (float(route["lat"]), float(route["lon"]))
    return geodetic_from_local(np.interp(s, grid, east), np.interp(s, grid, north), origin)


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

    Column names are the config's ``logger.mapping`` (roadpipe names where it maps none); a
    mapping without ``lat``/``lon`` (a user config's ``lat: null``, ``lon: null``) is a logger
    without GPS: no position columns, the speed still logged at the GPS rate.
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
        if name in ("lat", "lon") and name not in mapping:
            continue          # a logger without GPS (the config's mapping.lat/lon: null)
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
    runs = survey_model.calibration_runs(cfg)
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


def example_calibration_set(cfg: dict, results_dir) -> list[dict]:
    """The example's calibration drives under ``results_dir``: ``[{logger, profile}]``, one per
    run of :func:`calibration_runs`, all over one measured stretch. ``vehicle: unknown``:
    ``example/calibration_runs/run_<k>.csv``; a named vehicle: ``example/calibration/logger.csv``
    for the single run (no ``calibration.runs``), else ``example/calibration/run_<k>.csv``."""
    root = Path(results_dir, "example")
    n = len(survey_model.calibration_runs(cfg))
    if survey_model.is_unknown_vehicle(cfg):
        folder, names = root / "calibration_runs", [f"run_{k:02d}.csv" for k in range(n)]
    else:
        folder = root / "calibration"
        names = (["logger.csv"] if not cfg["calibration"].get("runs")
                 else [f"run_{k:02d}.csv" for k in range(n)])
    return [{"logger": str(folder / name), "profile": str(folder / "profile.csv")}
            for name in names]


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

    A drive with masked stretches (status ``partial``) is scored on its reported stations
    only, the estimate and the truth spliced alike across each masked stretch.
    """
    p = io.read_csv_columns(profile_csv, ["distance_m", "elevation_m"], gappy=["elevation_m"])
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
    every segment, with the survey's accuracy targets (:data:`TARGET_MEDIAN_BAND_R`,
    :data:`TARGET_P90_IRI_ERROR_PERCENT`); ``calibrated_vehicle`` (the calibrated YAML): the
    calibration against the true car (:func:`calibration_check`). ``segments_csv``: every
    segment's true and estimated IRI.
    """
    kinds = {f["name"]: f["kind"] for f in example_files(cfg)}
    rows, segs = [], []
    for sf, tf in zip(status_files, truth_files):
        st = json.loads(Path(sf).read_text())
        name = Path(sf).parent.name
        if st["status"] not in RECONSTRUCTED:
            rows.append({"drive": name, "kind": kinds.get(name, ""), "status": st["status"]})
            continue
        row, s = drive_accuracy(Path(sf).with_name("profile.csv"),
                                Path(sf).with_name("summary.json"), tf, cfg)
        rows.append({**row, "kind": kinds.get(name, ""), "status": st["status"]})
        segs += s
    ok = [r for r in rows if r["status"] in RECONSTRUCTED]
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
