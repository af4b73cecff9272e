"""The survey's figures: IRI along each drive, IRI per ISO class, lat/lon map (rule survey_figures)."""
from roadpipe.applications import survey
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    survey.survey_figures(inputs.table, {name: outputs[name] for name in params.figures})


run(main, globals())
