"""The survey vehicle's range model and manifest, listing the calibrated vehicle (rule survey_model).

With training.include_calibration_drives (default true) each calibration drive (the real logger
record over its measured stretch, aligned by its run's fitted offset_m and distance scale) is one more training
drive beside the simulated ones (roadpipe.applications.survey_model.calibration_training_drive)."""
import json
import tempfile
from pathlib import Path

from roadpipe import io
from roadpipe.applications import survey_model
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    responses = io.read_netcdf(inputs.responses, kind="vehicle_responses")
    calibration = json.loads(Path(inputs.calibration).read_text())
    drives = []
    if params.cfg["training"].get("include_calibration_drives", True):
        runs = survey_model.calibration_runs_of(calibration)
        with tempfile.TemporaryDirectory() as tmp:
            for k, (logger, profile, r) in enumerate(zip(inputs.cal_loggers, inputs.cal_profiles,
                                                         runs, strict=True)):
                drive = survey_model.calibration_training_drive(
                    params.cfg, logger, profile, r["offset_m"],
                    Path(tmp, f"calibration_normalised_{k}.csv"),
                    distance_scale=r.get("distance_scale", 1.0),
                    scale_origin_m=r.get("scale_origin_m", 0.0))
                info = drive[2]
                print(f"  calibration drive in the training set: {info['length_m']:.0f} m, "
                      f"offset {info['offset_m']:+.3f} m ({info['logger']})")
                drives.append(drive)
    survey_model.fit_range_model(responses, params.cfg, Path(outputs.manifest).parent, calibration,
                           calibration_drives=drives)


run(main, globals())
