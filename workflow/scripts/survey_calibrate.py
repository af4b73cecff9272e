"""The nominal vehicle calibrated on the known road (one run, or several combined) ->
models/vehicle/calibrated.yaml and survey/calibration.json (rule survey_calibrate)."""
from pathlib import Path

from roadpipe.applications import survey_model
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    s = survey_model.calibrate(params.cfg, params.vehicle, list(inputs.loggers), list(inputs.profiles),
                               outputs.vehicle, outputs.summary, list(outputs.normalised),
                               offsets_m=list(params.offsets))
    runs = survey_model.calibration_runs_of(s)
    if len(runs) > 1:
        print(f"{len(runs)} calibration runs, factors combined (inverse-variance weighted):")
    for name, value in s["factors"].items():
        print(f"  {name:28s} {value:8.4f} +- {s['std_error'][name]:.4f}")
    for k, r in enumerate(runs):
        head = f"  run {k} ({Path(r['record']).name}): " if len(runs) > 1 else "  "
        a = r.get("alignment") or {}
        c = a.get("coarse") or {}
        print(f"{head}offset {r['offset_m']:+.3f} m (refined from {a.get('start_offset_m', 0):+.3f} m, "
              f"{a.get('start', 'given')}"
              + (f"; coarse peak {c['offset_m']:+.3f} m, scale {c['distance_scale']:.6f}, "
                 f"support {c['support']:.2f}, {c['peak_ratio']:.3g}x the next peak" if c else "")
              + f"), distance scale {r.get('distance_scale', 1.0):.6f}")
        for c, rel in r["relative_rms_residual"].items():
            print(f"{head}rms residual {c}: {r['rms_residual'][c]:.4g} m/s^2 ({100 * rel:.2f} % "
                  f"of the record's rms; nominal vehicle {r['nominal_rms_residual'][c]:.4g} m/s^2)")
        for w in r["record_warnings"]:
            print(f"{head}warning: {w}")
    for w in s["warnings"]:
        print(f"  warning: {w}")


run(main, globals())
