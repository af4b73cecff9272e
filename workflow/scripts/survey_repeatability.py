"""Segments covered by two drives: repeatability.csv + repeatability.json (rule survey_repeatability)."""
from roadpipe.applications import survey
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    s = survey.repeatability(inputs.table, outputs.csv, outputs.summary, params.tolerance_m)
    print(f"{s['segments']} repeated segments in {s['drive_pairs']} pairs of drives; median "
          f"|difference| {s['median_abs_difference_percent']} %, R {s['correlation']}")


run(main, globals())
