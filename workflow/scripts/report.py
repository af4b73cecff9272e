"""results/REPORT.md from the assessments, Table 4 and the vehicle modes (rule report_md)."""
from pathlib import Path

from roadpipe import io
from roadpipe.applications import report
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    assessments = {}
    for path in inputs.assessments:
        ds = io.read_netcdf(path, kind="assessment")
        assessments[ds.attrs["scenario"]] = ds
    table4_md = Path(inputs.table4).with_suffix(".md").read_text()
    modes = io.read_netcdf(inputs.modes, kind="step_response")
    text = report.build_report(assessments, table4_md, modes)
    if len(inputs.realism):
        text += "\n" + report.realism_section(Path(inputs.realism[0]).read_text())
    with io.atomic_path(outputs[0]) as tmp:
        tmp.write_text(text)


run(main, globals())
