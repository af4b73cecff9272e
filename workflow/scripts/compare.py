"""One scenario's method comparison as a table and a figure (rule compare)."""
import pandas as pd

from roadpipe import io
from roadpipe.applications import plots, report
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    ds = io.read_netcdf(inputs[0], kind="assessment")
    rows = report.comparison_rows(ds)
    with io.atomic_path(outputs.csv) as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False, float_format="%.6g")
    with io.atomic_path(outputs.md) as tmp:
        tmp.write_text(f"# Methods compared: {ds.attrs['scenario']}\n\n" + report.comparison_markdown(rows)
                       + "\n\n## The 5 worst drives of every method\n\n"
                       + report.worst_markdown(report.worst_drives(ds)) + "\n")
    with plots.apply_style(params.style) as style:
        fig = plots.comparison_figure(rows, ds.attrs["scenario"], width_in=float(style["width_in"]))
        plots.save(fig, outputs.png, outputs.pdf, dpi=float(style["dpi"]))


run(main, globals())
