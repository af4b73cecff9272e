# Figures, tables and the report: the paper's Figs 3-17 and Tables 1-4 from the assessments.


def _assessment(scenario):
    return [res("assessments", f"{scenario}.nc")]


FIGURE_INPUTS = {
    "fig03": [],
    "fig04": [],
    "fig05": [res("responses", "step_response.nc")],
    "fig06": _assessment("classes"),
    "fig07": _assessment("classes"),
    "fig08": _assessment("pothole"),
    "fig09": _assessment("damage"),
    "fig10": _assessment("damage"),
    "fig11": _assessment("damage"),
    "fig12": _assessment("damage"),
    "fig13": _assessment("damage"),
    "fig14": _assessment("noise"),
    "fig15": _assessment("noise"),
    "fig16": _assessment("payload"),
    "fig17": _assessment("payload"),
}

# The config a figure draws on besides its input files.
FIGURE_CONTEXT = {
    "fig03": lambda: {"psd": config["road"]["psd"]},
    "fig04": lambda: {"narx": config["networks"]["narx"], "lookahead": config["networks"]["lookahead"]},
}


def _figure_style(fig):
    style = dict(config["figures"]["style"])
    style.update(config["figures"]["per_figure"].get(fig, {}))
    style["dpi"] = config["figures"]["dpi"]
    return plain(style)


rule figure:
    """One of the paper's figures, PNG and PDF."""
    input:
        lambda w: FIGURE_INPUTS[w.fig],
    output:
        png=report(
            res("figures", "{fig}.png"),
            caption="../report/figure.rst",
            category="Figures",
            labels={"figure": "{fig}"},
        ),
        pdf=res("figures", "{fig}.pdf"),
    wildcard_constraints:
        fig="fig[0-9]+",
    params:
        figure="{fig}",
        style=lambda w: _figure_style(w.fig),
        context=lambda w: plain(FIGURE_CONTEXT.get(w.fig, dict)()),
        code=code("plots", "road", "assess"),
    log:
        log_("figure_{fig}"),
    benchmark:
        bench_("figure_{fig}")
    script:
        "../scripts/figure.py"


TABLE_INPUTS = {
    "table1": [],
    "table2": [],
    "table3": [],
    "table4": expand(res("models", "table4", "{combo}_record.nc"), combo=COMBOS),
}


rule table:
    """One of the paper's tables, CSV and Markdown."""
    input:
        lambda w: TABLE_INPUTS[w.table],
    output:
        csv=report(
            res("tables", "{table}.csv"),
            caption="../report/table.rst",
            category="Tables",
            labels={"table": "{table}"},
        ),
        md=res("tables", "{table}.md"),
    wildcard_constraints:
        table="table[0-9]",
    params:
        table="{table}",
        vehicle=plain(config["vehicle"]),
        combos=plain(config["table4"]["combos"]),
        code=code("tables", "vehicle"),
    log:
        log_("table_{table}"),
    benchmark:
        bench_("table_{table}")
    script:
        "../scripts/table.py"


rule report_md:
    """results/REPORT.md: the paper's numbers beside ours, per protocol."""
    input:
        assessments=expand(res("assessments", "{scenario}.nc"), scenario=SCENARIOS),
        table4=res("tables", "table4.csv"),
        table4_md=res("tables", "table4.md"),
        modes=res("responses", "step_response.nc"),
    output:
        res("REPORT.md"),
    params:
        assessment=plain(config["assessment"]),
        code=code("report", "assess"),
    log:
        log_("report"),
    benchmark:
        bench_("report")
    script:
        "../scripts/report.py"
