# Figures, tables and the report: the paper's Figs 3-17 and Tables 1-4 from the assessments.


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
        protocols=lambda w: (config["figures"]["protocols"]
                             if any("assessments" in f for f in FIGURE_INPUTS[w.fig]) else []),
        style=lambda w: _figure_style(w.fig),
        context=lambda w: plain(FIGURE_CONTEXT.get(w.fig, dict)()),
        code=script_code("figure.py"),
    log:
        log_("figure_{fig}"),
    benchmark:
        bench_("figure_{fig}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/figure.py"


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
        vehicle=lambda w: VEHICLE if w.table != "table4" else {},
        combos=lambda w: (plain({row: config["table4"]["combos"][row] for row in COMBOS})
                          if w.table == "table4" else {}),
        rows=lambda w: COMBOS if w.table == "table4" else [],
        code=script_code("table.py"),
    log:
        log_("table_{table}"),
    benchmark:
        bench_("table_{table}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/table.py"


rule report_md:
    """results/REPORT.md: the paper's numbers beside ours, per protocol."""
    input:
        assessments=expand(res("assessments", "{scenario}.nc"), scenario=SCENARIOS),
        table4=res("tables", "table4.csv"),
        table4_md=res("tables", "table4.md"),
        modes=res("responses", "step_response.nc"),
        realism=[res("tables", "realism.md")] if "realism" in config else [],
    output:
        res("REPORT.md"),
    params:
        code=script_code("report.py"),
    log:
        log_("report"),
    benchmark:
        bench_("report")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/report.py"


rule compare:
    """Every method on one scenario's drives: a table and a figure (the method comparison)."""
    input:
        res("assessments", "{scenario}.nc"),
    output:
        csv=res("tables", "compare_{scenario}.csv"),
        md=res("tables", "compare_{scenario}.md"),
        png=report(
            res("figures", "compare_{scenario}.png"),
            caption="../report/compare.rst",
            category="Method comparison",
            labels={"scenario": "{scenario}"},
        ),
        pdf=res("figures", "compare_{scenario}.pdf"),
    params:
        style=lambda w: _figure_style("compare"),
        code=script_code("compare.py"),
    log:
        log_("compare_{scenario}"),
    benchmark:
        bench_("compare_{scenario}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/compare.py"


rule generalisation_summary:
    """The generalisation set: per-method table, splits, and band R / IRI figures."""
    input:
        res("assessments", "generalisation.nc"),
    output:
        csv=report(
            res("tables", "generalisation.csv"),
            caption="../report/generalisation.rst",
            category="Beyond the training grid",
            labels={"item": "table"},
        ),
        md=res("tables", "generalisation.md"),
        splits_csv=res("tables", "generalisation_splits.csv"),
        splits_md=res("tables", "generalisation_splits.md"),
        figures=expand(res("figures", "generalisation_{fig}.{ext}"), fig=GENERALISATION_FIGURES, ext=["png", "pdf"]),
    params:
        style=lambda w: _figure_style("generalisation"),
        figures=GENERALISATION_FIGURES,
        code=script_code("generalisation_summary.py"),
    log:
        log_("generalisation_summary"),
    benchmark:
        bench_("generalisation_summary")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/generalisation_summary.py"
