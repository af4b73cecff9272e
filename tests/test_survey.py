"""The survey workflow (workflow/Snakefile.survey, issue 13) on a tiny config."""
import csv
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from roadpipe.applications import survey_example, survey_model

pytestmark = pytest.mark.workflow
ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = [sys.executable, "-m", "snakemake", "-s", "workflow/Snakefile.survey"]
COLUMNS = ["drive", "segment", "start_m", "end_m", "start_lat", "start_lon", "end_lat",
           "end_lon", "iri_m_per_km", "iso_class", "gd_n0_m3", "section", "method", "partial", "flag"]


def _smk(configfile, *args):
    return subprocess.run([*SNAKEMAKE, "--configfile", str(configfile), "-j2", "--nolock", *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)   # ~3 min; a busy machine: more


@pytest.fixture(scope="module")
def tiny(survey_tiny):
    """The tiny survey run (tests/conftest.py: shared with the fleet workflow's tests)."""
    return survey_tiny


def test_table_and_geojson(tiny):
    _, path, res, _ = tiny
    with open(res / "survey" / "segments.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == COLUMNS
    assert {r["drive"] for r in rows} == set(GOOD)
    assert {r["flag"] for r in rows} <= {"", "masked", "extrapolated"}
    iri = [float(r["iri_m_per_km"]) for r in rows if r["flag"] == ""]
    assert iri and all(math.isfinite(v) and 0 < v < 50 for v in iri), iri
    assert all(r["iso_class"] in "ABCDEFGH" and r["iso_class"] for r in rows if r["flag"] == "")
    # a drive outside the trained speed range on a stretch is "partial", never "ok", and its
    # segments over that stretch are flagged; none is "extrapolated" (allow_extrapolation off)
    with open(res / "survey" / "drives.csv", newline="") as fh:
        drives = {r["file"]: r for r in csv.DictReader(fh)}
    for name, d in drives.items():
        flagged = [r for r in rows if r["drive"] == Path(name).stem and r["flag"]]
        assert d["status"] in ("ok", "partial", "refused"), d
        assert (d["status"] == "partial") == bool(flagged), (d, flagged)
        if d["status"] == "partial":
            assert "masked: speed below the" in d["reason"] and "trained for" in d["reason"], d
    assert all(r["method"] == "range_linear" for r in rows)
    for r in rows:
        assert -90 <= float(r["start_lat"]) <= 90 and -180 <= float(r["end_lon"]) <= 180
        assert float(r["end_m"]) > float(r["start_m"])
        # roadpipe.physics.indices' convention: only a drive's last segment may be partial
        last = r is [q for q in rows if q["drive"] == r["drive"]][-1]
        short = float(r["end_m"]) - float(r["start_m"]) < 100.0 - 1e-6
        assert r["partial"] == str(short) and (last or not short), r
    # segment ends where the car was: the example's route at the chainage (exact GPS)
    from roadpipe.applications import survey_example
    cfg = yaml.safe_load(path.read_text())
    first = [r for r in rows if r["drive"] == "drive_000"]
    for r in first:
        for end in ("start", "end"):
            lat, lon = survey_example._route(cfg["example"]["route"], float(r[f"{end}_m"]))
            north = (float(r[f"{end}_lat"]) - lat) * 111195.0
            east = (float(r[f"{end}_lon"]) - lon) * 111195.0 * math.cos(math.radians(lat))
            assert math.hypot(north, east) < 1.0, (r, end)
    gj = json.loads((res / "survey" / "segments.geojson").read_text())
    assert gj["type"] == "FeatureCollection" and len(gj["features"]) == len(rows)
    f = gj["features"][0]
    assert f["geometry"]["type"] == "LineString" and len(f["geometry"]["coordinates"]) == 2
    assert set(f["properties"]) == set(COLUMNS)
    manifest = json.loads((res / "models" / "MANIFEST.json").read_text())
    assert "range_linear" in manifest["families"]


def test_calibrated_vehicle_in_manifest(tiny):
    """The models directory lists the vehicle calibrated on the known road; it is not the
    nominal one (the calibration moved it) and not the example's true car either."""
    from roadpipe.reconstruction import store
    from roadpipe.physics import vehicle

    _, path, res, _ = tiny
    cfg = yaml.safe_load(path.read_text())
    models = res / "models"
    manifest = json.loads((models / "MANIFEST.json").read_text())
    assert manifest["vehicle"]["file"] == "vehicle/calibrated.yaml"
    assert "range_linear" in manifest["families"]          # both survive the manifest rewrite
    params, _, info, warnings = store.kalman_vehicle(models_dir=models)
    assert info["source"] == "calibrated vehicle of the models directory" and not warnings
    nominal = vehicle.load_parameters(cfg["vehicle"])
    true = survey_example.true_vehicle(cfg)
    for blk, key in (("front_axle", "suspension_stiffness_npm"), ("rear_axle", "unsprung_mass_kg"),
                     ("front_axle", "tyre_stiffness_npm")):
        assert abs(params[blk][key] / nominal[blk][key] - 1) > 0.01, (blk, key)
        assert params[blk][key] != true[blk][key]
    cal = json.loads((res / "survey" / "calibration.json").read_text())
    # estimate_sensor_position auto: the car's file declares no sensors, so its body
    # accelerometer's position is fitted too (the example's car has it at the c.o.g.)
    assert set(cal["factors"]) == set(cfg["calibration"]["factors"]) | {"accel_sprung_mps2_position_m"}
    assert abs(cal["sensor_position_m"]["accel_sprung_mps2"]) < 0.05, cal["sensor_position_m"]
    assert cal["warnings"] == [] and cal["vehicle_sha256"] == manifest["vehicle"]["sha256"]
    for c, r in cal["relative_rms_residual"].items():      # the fit explains the record
        assert r < 0.1 and cal["rms_residual"][c] < cal["nominal_rms_residual"][c], c
    # the training drives were simulated with the calibrated vehicle
    from roadpipe import io
    ds = io.read_netcdf(res / "training" / "responses.nc")
    assert json.loads(ds.attrs["parameters_json"])["vehicle"]["name"].endswith("_calibrated")


def test_calibration_drive_in_training_set(tiny, tmp_path):
    """training.include_calibration_drives (default true): the range model's training set is
    the 20 simulated drives plus the calibration drive, aligned by the calibration's offset_m;
    its target is the measured profile at the record's stations + offset_m."""
    import numpy as np

    from roadpipe.reconstruction import reconstructors

    _, path, res, _ = tiny
    cfg = yaml.safe_load(path.read_text())
    model = reconstructors.RangeLinear.load(res / "models" / "range_linear" / "ALL.npz")
    td = model.metadata["training_drives"]
    assert td["simulated"] == cfg["training"]["drives"] and len(td["calibration"]) == 1
    info = td["calibration"][0]
    cal = json.loads((res / "survey" / "calibration.json").read_text())
    logger, profile = (res / "example" / "calibration" / f"{n}.csv" for n in ("logger", "profile"))
    assert info["logger"] == str(logger) and info["offset_m"] == cal["offset_m"]
    assert 0.9 * cfg["calibration"]["length_m"] < info["length_m"] <= cfg["calibration"]["length_m"]
    drive, target, again = survey_model.calibration_training_drive(cfg, logger, profile, 0.75,
                                                             tmp_path / "norm.csv")
    assert abs(drive.dx_m - cfg["road"]["dx_m"]) < 1e-9 and drive.payload_fraction == 0.0
    prof = survey_model.read_measured_profile(profile)
    assert np.allclose(target, np.interp(drive.distance_m + 0.75, prof["distance_m"],
                                         prof["elevation_m"]))
    assert drive.distance_m[-1] + 0.75 <= prof["distance_m"][-1] + 1e-9


GOOD = ["drive_000", "drive_001", "drive_002", "drive_003"]   # drive_003 re-drives drive_000's road
BAD = "drive_004"          # example.malformed_files: 1, after the survey and repeat files


def test_one_folder_per_logger_file(tiny):
    _, _, res, _ = tiny
    loggers = sorted(p.stem for p in (res / "example" / "logger").glob("*.csv"))
    drives = sorted(p.name for p in (res / "drives").iterdir() if p.is_dir())
    assert loggers == drives == GOOD + [BAD]
    for d in GOOD:
        for name in ("profile.csv", "summary.json", "segments.csv", "status.json"):
            assert (res / "drives" / d / name).is_file()
        # write_normalised is off: the record went to the reconstruction in memory, its
        # reader's notes into summary.json
        assert not (res / "drives" / d / "normalised.csv").exists()
        summary = json.loads((res / "drives" / d / "summary.json").read_text())
        source = summary["source"]
        assert source["input_file"].endswith(f"{d}.csv")
        assert any("gravity" in n for n in source["logger_notes"])
        assert source["logger"]["accel_units"] == "g"
        # the GPS-timed record low-passed onto the grid is routine: a note, not a warning
        assert summary["resampling"] in summary["notes"], summary["notes"]
        assert summary["resampling"] not in summary["warnings"], summary["warnings"]
    header = (res / "example" / "logger" / "drive_000.csv").read_text().splitlines()[0]
    assert header == "t_s,imu_body_az,imu_hub_fl_az,gps_speed,gps_lat,gps_lon"


def test_drives_run_in_batches(tiny):
    """drives_per_job: 2 -> the 5 files in three jobs (survey_drive_0000..0002), in file
    order, the malformed file's batch among them: each batch's log has a line per file."""
    _, _, res, proc = tiny
    from roadpipe.applications import survey

    names = sorted(p.stem for p in (res / "example" / "logger").glob("*.csv"))
    batches = survey.drive_batches(names, 2)
    assert list(batches) == ["survey_drive_0000", "survey_drive_0001", "survey_drive_0002"]
    assert [len(v) for v in batches.values()] == [2, 2, 1]
    for rule, drives in batches.items():
        assert f"rule {rule}:" in proc.stdout + proc.stderr
        log = (res / "logs" / f"{rule}.log").read_text()
        for d in drives:
            assert f"{d}.csv" in log, (rule, log)
    for bad in (0, -1, 2.5, True, "3"):
        with pytest.raises(ValueError, match="drives_per_job must be an integer >= 1"):
            survey.drive_batches(names, bad)
    assert list(survey.drive_batches(names, 1).values()) == [[n] for n in names]


def _drives_csv(res):
    with open(res / "survey" / "drives.csv", newline="") as fh:
        return {Path(r["file"]).stem: r for r in csv.DictReader(fh)}


def test_malformed_file_refused_alone(tiny):
    """The example's malformed file is refused with its reason in drives.csv; the workflow
    succeeds (the fixture's run exits 0) and every other file completes."""
    _, _, res, proc = tiny
    drives = _drives_csv(res)
    assert set(drives) == set(GOOD) | {BAD}
    bad = drives[BAD]
    assert bad["status"] == "refused" and bad["segments"] == "0" and bad["km"] == ""
    assert "'overflow' is not a number" in bad["reason"] and f"{BAD}.csv" in bad["reason"]
    status = json.loads((res / "drives" / BAD / "status.json").read_text())
    assert status == {"file": status["file"], "status": "refused", "reason": bad["reason"]}
    assert not (res / "drives" / BAD / "segments.csv").exists()
    for d in GOOD:
        assert drives[d]["status"] in ("ok", "partial") and int(drives[d]["segments"]) >= 2
        assert 0.2 < float(drives[d]["km"]) < 0.3
        assert (drives[d]["reason"] == "") == (drives[d]["status"] == "ok"), drives[d]
    refused = [ln for ln in proc.stderr.splitlines() if ln.startswith("survey_drive:")]
    assert len(refused) == 1 and f"{BAD}.csv" in refused[0], proc.stderr[-3000:]
    print(refused[0])


def test_repeatability(tiny):
    """The repeat file is found by lat/lon alone: its segments pair with drive_000's, and no
    other pair of drives (different stretches) matches."""
    _, _, res, _ = tiny
    with open(res / "survey" / "repeatability.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and {(r["drive_a"], r["drive_b"]) for r in rows} == {("drive_000", "drive_003")}
    assert len(rows) <= 3                                  # every segment of the 300 m road
    with open(res / "survey" / "segments.csv", newline="") as fh:   # but a masked one (no IRI)
        masked = [r for r in csv.DictReader(fh) if r["drive"] in ("drive_000", "drive_003")
                  and not math.isfinite(float(r["iri_m_per_km"]))]
    assert len(rows) + len({r["segment"] for r in masked}) >= 3
    for r in rows:
        assert r["segment_a"] == r["segment_b"]
        assert float(r["start_offset_m"]) < 1.0 and float(r["end_offset_m"]) < 1.0
        a, b = float(r["iri_a_m_per_km"]), float(r["iri_b_m_per_km"])
        assert math.isclose(float(r["difference_percent"]), 200 * (b - a) / (a + b), rel_tol=1e-9)
    s = json.loads((res / "survey" / "repeatability.json").read_text())
    assert s["segments"] == len(rows) and s["drive_pairs"] == 1
    assert s["median_abs_difference_percent"] < 30
    # R needs three pairs; a masked segment (the repeat's stop-and-go) may leave two
    assert (s["correlation"] > 0.5) if len(rows) > 2 else s["correlation"] is None
    print(f"repeatability (tiny): median |difference| {s['median_abs_difference_percent']:.1f} %, "
          f"R {s['correlation']}")


def test_figures_accuracy_and_report(tiny):
    """The three figures, the accuracy table against the truth (the refused file listed
    without numbers), and an HTML report with the survey section."""
    _, path, res, _ = tiny
    for name in ("iri_along", "iri_by_class", "map"):
        png = res / "survey" / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000, name
    with open(res / "survey" / "accuracy.csv", newline="") as fh:
        acc = {r["drive"]: r for r in csv.DictReader(fh)}
    assert set(acc) == set(GOOD) | {BAD}
    assert acc[BAD]["status"] == "refused" and acc[BAD]["band_r"] == ""
    assert acc["drive_003"]["kind"] == "repeat"
    for d in GOOD:
        assert 0.5 < float(acc[d]["band_r"]) <= 1.0, acc[d]
        assert float(acc[d]["median_abs_iri_error_percent"]) < 30, acc[d]
    s = json.loads((res / "survey" / "accuracy.json").read_text())
    assert s["ok"] == len(GOOD) and s["segments"] == 3 * len(GOOD)
    # CI-scale floor (the per-drive > 0.5 above misses a real regression): measured band R
    # 0.793 / 0.949 / 0.980 / 0.925 (drive_000 and its repeat drive_003 are the smooth class A
    # road), median 0.937; floor = median - 2 robust standard errors of the median,
    # 1.2533 x 1.4826 MAD / sqrt(4) = 0.025 (MAD 0.027), so a drop of 0.1 fails.
    assert s["median_band_r"] >= 0.886, s["median_band_r"]
    cal = s["calibration_vs_true_car"]                    # calibrated = true x one scale
    assert cal["max_abs_deviation_percent"] < 5.0, cal
    assert "median band R" in (res / "survey" / "accuracy.md").read_text()
    print(f"accuracy (tiny): median band R {s['median_band_r']:.3f}, p90 |IRI error| "
          f"{s['p90_abs_iri_error_percent']:.1f} %; calibrated/true {cal['scale']:.4f} "
          f"+- {cal['max_abs_deviation_percent']:.2f} %")
    html = res.parent / "survey.html"
    proc = _smk(path, "--report", str(html))
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = html.read_text(errors="replace")
    assert "Survey" in text and "iri_by_class.png" in text


def test_profile_erd_and_localized(tiny):
    """profile_format: erd (the fixture's): every ok drive folder has profile.erd, which
    formats.read_erd reads back as profile.csv's stations and elevations. Localized roughness:
    drive_000 and its repeat drive_003 drive a class A road with an 18.8 m patch (1.9 m
    corrugation of 6.7 mm) from 238.8 m (the example's draw): each has an exceedance over the
    patch; survey/localized.csv holds every drive's rows, localized.json counts them."""
    import numpy as np

    from roadpipe.physics import formats
    from roadpipe import io
    from roadpipe.applications import survey

    _, _, res, _ = tiny
    for d in GOOD:
        erd = formats.read_erd(res / "drives" / d / "profile.erd")
        p = io.read_csv_columns(res / "drives" / d / "profile.csv", ["distance_m", "elevation_m"],
                                gappy=["elevation_m"])
        if not np.isfinite(p["elevation_m"]).all():   # masked stations: the longest unmasked run
            (run,) = [r for r in survey.assess.finite_runs(p["elevation_m"])
                      if r.stop - r.start == erd.distance_m.size][:1]
            p = {k: v[run] for k, v in p.items()}
        # the ERD has the reconstruction's own numbers, profile.csv 9 significant digits
        assert np.allclose(erd.tracks[0], p["elevation_m"], rtol=1e-8, atol=1e-15), d
        assert np.allclose(erd.distance_m, p["distance_m"], rtol=0, atol=1e-9), d
    assert not (res / "drives" / BAD / "profile.erd").exists()
    per = {d: survey._read_rows(res / "drives" / d / "localized.csv") for d in GOOD}
    rows = survey._read_rows(res / "survey" / "localized.csv")
    assert rows == [r for d in GOOD for r in per[d]] and tuple(rows[0]) == survey.LOCALIZED_COLUMNS
    for d in ("drive_000", "drive_003"):
        on = [r for r in per[d] if float(r["start_m"]) < 257.7 and float(r["end_m"]) > 238.8]
        assert len(on) == 1 and 238.8 - 8 < float(on[0]["peak_at_m"]) < 257.7 + 8, per[d]
        print(f"{d}: patch 238.8-257.7 m, exceedance {float(on[0]['start_m']):.1f}-"
              f"{float(on[0]['end_m']):.1f} m, peak {float(on[0]['peak_m_per_km']):.1f} m/km")
    s = json.loads((res / "survey" / "localized.json").read_text())
    assert s["exceedances"] == len(rows) and s["drives_ok"] == len(GOOD)


def test_file_turned_bad_is_refused_on_rerun(tiny):
    """A good file broken after a run: its job reruns, records the refusal, removes its stale
    segments; the table drops its segments and the workflow still exits 0."""
    _, path, res, _ = tiny
    bad = res / "example" / "logger" / "drive_001.csv"
    lines = bad.read_text().splitlines()
    cells = lines[50].split(",")
    cells[1] = "overflow"                       # a non-numeric accelerometer cell
    lines[50] = ",".join(cells)
    bad.write_text("\n".join(lines) + "\n")
    # mtime only: a roadpipe module edited since the first run (the code hash in every rule's
    # params) would otherwise rerun survey_logs too and rewrite the broken file
    proc = _smk(path, "all", "--keep-going", "--rerun-triggers", "mtime")
    assert proc.returncode == 0, proc.stderr[-4000:]
    drives = _drives_csv(res)
    assert drives["drive_001"]["status"] == "refused" and "line 51" in drives["drive_001"]["reason"]
    assert all(drives[d]["status"] in ("ok", "partial") for d in ("drive_000", "drive_002", "drive_003"))
    assert not (res / "drives" / "drive_001" / "segments.csv").exists()
    assert not (res / "drives" / "drive_001" / "localized.csv").exists()
    with open(res / "survey" / "segments.csv", newline="") as fh:
        assert {r["drive"] for r in csv.DictReader(fh)} == {"drive_000", "drive_002", "drive_003"}


def test_several_calibration_runs(tiny, tmp_path):
    """A named vehicle with calibration.runs: the example drives two runs over its known
    stretch (40 and 75 km/h); each is calibrated on its own, the factors are combined by
    inverse-variance weighting into the calibrated vehicle, both runs are training drives
    (each aligned by its own offset) and the manifest lists both."""
    import numpy as np

    from roadpipe.reconstruction import reconstructors
    from roadpipe.estimators import selfcal
    from roadpipe.physics import vehicle

    _, path, _, _ = tiny
    cfg = yaml.safe_load(path.read_text())
    res = tmp_path / "results"
    cfg["results_dir"] = str(res)
    cfg["calibration"]["runs"] = [{"speed_kmh": [40.0]}, {"speed_kmh": [75.0]}]
    user = tmp_path / "runs.yaml"
    user.write_text(yaml.safe_dump(cfg))
    proc = _smk(user, str(res / "models" / "MANIFEST.json"))
    assert proc.returncode == 0, proc.stderr[-4000:]
    cal = json.loads((res / "survey" / "calibration.json").read_text())
    runs = cal["runs"]
    assert [Path(r["record"]).name for r in runs] == ["run_00.csv", "run_01.csv"]
    assert [round(r["speed_kmh"]) for r in runs] == [40, 75]
    assert all(r["warnings"] == [] for r in runs) and set(cal["combination"]["chi2"]) == set(cal["factors"])
    for name, value in cal["factors"].items():
        f = np.array([r["factors"][name] for r in runs])
        w = 1.0 / np.array([r["std_error"][name] for r in runs]) ** 2
        assert value == pytest.approx(float(np.sum(w * f) / w.sum()), rel=1e-12), name
        assert min(f) <= value <= max(f)
    calibrated = vehicle.load_parameters(str(res / "models" / "vehicle" / "calibrated.yaml"))
    expected = selfcal.calibrated_parameters(vehicle.load_parameters(cfg["vehicle"]), cal["factors"])
    for blk, key in (("front_axle", "tyre_stiffness_npm"), ("body", "pitch_inertia_kgm2")):
        assert calibrated[blk][key] == pytest.approx(expected[blk][key], rel=1e-12)
    model = reconstructors.RangeLinear.load(res / "models" / "range_linear" / "ALL.npz")
    used = model.metadata["training_drives"]["calibration"]
    assert [d["offset_m"] for d in used] == [r["offset_m"] for r in runs]
    manifest = json.loads((res / "models" / "MANIFEST.json").read_text())
    assert [r["offset_m"] for r in manifest["vehicle"]["runs"]] == [r["offset_m"] for r in runs]
    assert "calibration run 1" in (res / "logs" / "survey_calibration_logs.log").read_text()


def test_own_files(tiny, tmp_path):
    """survey_files (a glob of the user's logger files: two of the example's and its malformed
    one, copied) and calibration_files (the example's simulated stretch): drives named by the
    files' stems, the malformed one refused, the others' segments in the table, no accuracy
    target. Runs last: it rewrites the fixture's survey table."""
    import shutil

    _, path, res, _ = tiny
    own = tmp_path / "fleet"
    own.mkdir()
    for d in ("drive_000", "drive_002", BAD):
        shutil.copy(res / "example" / "logger" / f"{d}.csv", own / f"run_{d[-3:]}.csv")
    cfg = yaml.safe_load(path.read_text())
    cfg["survey_files"] = str(own / "*.csv")
    cfg["calibration_files"] = [{"logger": str(res / "example" / "calibration" / "logger.csv"),
                                 "profile": str(res / "example" / "calibration" / "profile.csv")}]
    user = tmp_path / "own.yaml"
    user.write_text(yaml.safe_dump(cfg))
    dry = _smk(user, "all", "-n")
    assert dry.returncode == 0, dry.stderr[-3000:]
    assert "survey_accuracy" not in dry.stdout and "survey_logs" not in dry.stdout
    assert "survey_calibrate" not in dry.stdout     # same calibration files: the models stand
    proc = _smk(user, "all")
    assert proc.returncode == 0, proc.stderr[-4000:]
    drives = _drives_csv(res)
    assert set(drives) == {"run_000", "run_002", "run_004"}
    assert drives["run_004"]["status"] == "refused" and "run_004.csv" in drives["run_004"]["reason"]
    assert drives["run_000"]["status"] == drives["run_002"]["status"] == "ok"
    with open(res / "survey" / "segments.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["drive"] for r in rows} == {"run_000", "run_002"}
    assert sum(r["drive"] == "run_000" for r in rows) == int(drives["run_000"]["segments"]) >= 2


def test_own_files_refused_at_start(tiny, tmp_path):
    """An empty glob, or two files with one stem, fail when the DAG is built, with one line;
    so do vehicle: unknown with the one calibration run (it needs at least 3 drives) and a value
    the schema refuses."""
    _, path, _, _ = tiny
    base = yaml.safe_load(path.read_text())
    (tmp_path / "dup").mkdir()
    for name in ("a.csv", "a.nc"):
        (tmp_path / "dup" / name).write_text("t_s\n")
    for change, says in (({"survey_files": str(tmp_path / "none" / "*.csv")}, "matches no logger file"),
                         ({"survey_files": str(tmp_path / "dup")}, "share the stem 'a'"),
                         ({"vehicle": "unknown"}, "needs at least 3 (the example's "
                                                  "calibration.runs gives 1)"),
                         ({"profile_format": "pdf"}, "profile_format: 'pdf' is not one of"),
                         ({"drives_per_job": 0}, "drives_per_job: 0 is less than the minimum")):
        cfg = {**base, **change}
        user = tmp_path / "bad.yaml"
        user.write_text(yaml.safe_dump(cfg))
        proc = _smk(user, "all", "-n")
        assert proc.returncode != 0
        out = proc.stdout + proc.stderr                 # snakemake prints it on stdout
        lines = [ln for ln in out.splitlines() if says in ln]
        assert len(lines) == 1 and lines[0].startswith("survey config: "), out[-2000:]
        print(lines[0])


def test_own_files_of_one_trip_joined(tiny, tmp_path):
    """survey_files holding one example drive split into three back-to-back files (a logger
    rotating its file) and another drive: logger.join: consecutive (the default) makes the three
    one drive, named by the first, with the one file's km and segment IRIs; drives.csv lists its
    files in its last column. Runs after test_own_files (it rewrites the survey table too)."""
    import shutil

    _, path, res, _ = tiny
    own = tmp_path / "trip"
    own.mkdir()
    lines = (res / "example" / "logger" / "drive_000.csv").read_text().splitlines()
    n = len(lines) - 1
    cut = [1, 1 + n // 3, 1 + 2 * n // 3, 1 + n]
    for k in range(3):
        (own / f"part_{k}.csv").write_text("\n".join([lines[0], *lines[cut[k]:cut[k + 1]]]) + "\n")
    shutil.copy(res / "example" / "logger" / "drive_002.csv", own / "other.csv")
    whole = tmp_path / "whole"
    whole.mkdir()
    shutil.copy(res / "example" / "logger" / "drive_000.csv", whole / "part_0.csv")
    cfg = yaml.safe_load(path.read_text())
    cfg["calibration_files"] = [{"logger": str(res / "example" / "calibration" / "logger.csv"),
                                 "profile": str(res / "example" / "calibration" / "profile.csv")}]
    out = {}
    for name, folder in (("whole", whole), ("trip", own)):
        user = tmp_path / f"{name}.yaml"
        user.write_text(yaml.safe_dump({**cfg, "survey_files": str(folder)}))
        proc = _smk(user, "all")
        assert proc.returncode == 0, proc.stderr[-4000:]
        with open(res / "survey" / "drives.csv", newline="") as fh:
            drives = list(csv.DictReader(fh))
        with open(res / "survey" / "segments.csv", newline="") as fh:
            out[name] = (drives, list(csv.DictReader(fh)))
    drives, rows = out["trip"]
    assert list(drives[0]) == ["file", "status", "reason", "km", "segments", "files"]
    by = {d["file"]: d for d in drives}
    assert set(by) == {"part_0.csv", "other.csv"}
    assert by["part_0.csv"]["files"] == "part_0.csv;part_1.csv;part_2.csv"
    assert by["other.csv"]["files"] == "other.csv"
    one = out["whole"][0][0]
    assert by["part_0.csv"]["km"] == one["km"] and by["part_0.csv"]["status"] == one["status"]
    joined = [r for r in rows if r["drive"] == "part_0"]
    assert [r["start_m"] for r in joined] == [r["start_m"] for r in out["whole"][1]]
    for a, b in zip(joined, out["whole"][1]):
        assert float(a["iri_m_per_km"]) == pytest.approx(float(b["iri_m_per_km"]), rel=1e-9,
                                                         nan_ok=True)
