"""The example survey against its simulated truth: accuracy.csv/.md/.json (rule survey_accuracy)."""
from roadpipe.applications import survey_example
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    s = survey_example.accuracy(list(inputs.statuses), list(inputs.truths), params.cfg, outputs.csv,
                        outputs.md, outputs.summary, outputs.segments,
                        inputs.vehicle or None)   # vehicle: unknown has no calibrated car
    print(f"median band R {s['median_band_r']}, p90 |IRI error| {s['p90_abs_iri_error_percent']} % "
          f"over {s['segments']} segments of {s['ok']} drives")


run(main, globals())
