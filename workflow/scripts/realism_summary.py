"""The realism scenario's tables and figures (rule realism_summary)."""
import pandas as pd

from roadpipe import io
from roadpipe.applications import plots
from roadpipe.applications import realism_assessment as ra
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    df = pd.read_csv(inputs[0], keep_default_na=False, na_values=["nan", "NaN", ""])
    df["error"] = df["error"].fillna("")
    tables = {"summary": ra.summary_rows(df), "kinds": ra.kind_rows(df), "worst": ra.worst_rows(df),
              "stationing": ra.stationing_rows(df)}
    titles = {"summary": "Every method on the realism drives (failures count as the worst value)",
              "kinds": "Per kind of drive (the assumption it breaks)",
              "worst": "The 5 worst drives of every method",
              "stationing": "Stationing of the records (largest |reported - true| / distance travelled)"}
    for name, rows in tables.items():
        with io.atomic_path(getattr(outputs, f"{name}_csv")) as tmp:
            pd.DataFrame(rows).to_csv(tmp, index=False, float_format="%.6g")
    with io.atomic_path(outputs.md) as tmp:
        tmp.write_text("\n".join(f"## {titles[k]}\n\n{ra.markdown(tables[k])}" for k in tables))
    with plots.apply_style(params.style) as style:
        figs = ra.figures(df, float(style["width_in"]))
        for i, name in enumerate(("r", "iri")):
            plots.save(figs[name], outputs.figures[2 * i], outputs.figures[2 * i + 1], dpi=float(style["dpi"]))


run(main, globals())
