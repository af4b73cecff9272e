"""The generalisation set's tables and figures (rule generalisation_summary)."""
import pandas as pd

from roadpipe import io
from roadpipe.applications import plots, report
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    ds = io.read_netcdf(inputs[0], kind="assessment")
    rows = report.generalisation_rows(ds)
    splits = report.generalisation_split_rows(ds)
    title = "# Beyond the training grid: every method on the generalisation drives\n\n"
    with io.atomic_path(outputs.csv) as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False, float_format="%.6g")
    with io.atomic_path(outputs.md) as tmp:
        tmp.write_text(title + report.generalisation_markdown(rows) + "\n\nA drive a method refused, or "
                       "whose metric could not be made, counts as a failure (R 0, error inf), not dropped.\n\n"
                       "## The 5 worst drives of every method\n\n"
                       + report.worst_markdown(report.worst_drives(ds)) + "\n")
    with io.atomic_path(outputs.splits_csv) as tmp:
        pd.DataFrame(splits).to_csv(tmp, index=False, float_format="%.6g")
    with io.atomic_path(outputs.splits_md) as tmp:
        tmp.write_text(title + report.generalisation_split_markdown(splits) + "\n")
    with plots.apply_style(params.style) as style:
        for i, name in enumerate(params.figures):
            fig = plots.GENERALISATION_FIGURES[name](ds, float(style["width_in"]))
            plots.save(fig, outputs.figures[2 * i], outputs.figures[2 * i + 1], dpi=float(style["dpi"]))


run(main, globals())
