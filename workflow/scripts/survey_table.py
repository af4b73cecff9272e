"""Every drive's status and every segment of the drives that succeeded: segments.csv,
segments.geojson, drives.csv (rule survey_table)."""
from roadpipe.applications import survey
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    n = survey.survey_table(list(inputs), outputs.table, outputs.geojson, outputs.drives)
    print(f"{n['segments']} segments from {n['ok']} of {n['drives']} drives "
          f"({n['refused']} refused)")


run(main, globals())
