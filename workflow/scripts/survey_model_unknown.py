"""vehicle: unknown: the range model trained on the calibration drives alone, with the
leave-one-out offsets and check (rule survey_model_unknown; roadpipe.applications.survey_model.fit_calibration_model)."""
import tempfile
from pathlib import Path

from roadpipe.applications import survey_model
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    entries = [{"logger": lg, "profile": pr, **({"offset_m": off} if off is not None else {})}
               for lg, pr, off in zip(inputs.loggers, inputs.profiles, params.offsets)]
    with tempfile.TemporaryDirectory() as tmp:
        s = survey_model.fit_calibration_model(params.cfg, entries, Path(outputs.manifest).parent,
                                         outputs.summary, tmp)
    for d in s["drives"]:
        h = d["held_out"]
        print(f"  {d['logger']}: {d['length_m']:.0f} m at {d['speed_kmh'][0]:.0f}-"
              f"{d['speed_kmh'][1]:.0f} km/h, offset {d['offset_m']:+.3f} m; held out: band R "
              f"{h['band_r']:.3f}, |IRI error| median {h['median_abs_iri_error_percent']:.1f} %")
    h = s["held_out"]
    print(f"held out (leave one out): median band R {h['median_band_r']:.3f}, |IRI error| "
          f"median {h['median_abs_iri_error_percent']:.1f} %, p90 {h['p90_abs_iri_error_percent']:.1f} % "
          f"over {h['segments']} segments; trained speeds {s['trained_speed_range_kmh']} km/h")


run(main, globals())
