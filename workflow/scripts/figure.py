"""One of the paper's figures as PNG and PDF (rule figure).

params: figure ("fig03".."fig17"), style (font_size, line_width, width_in, dpi), context
(config subtrees the figure draws on: fig03 {"psd"}, fig04 {"narx", "lookahead"}).
inputs: the figure's netCDF datasets (see FIGURE_INPUTS in workflow/rules/figures.smk).
"""
from roadpipe import io
from roadpipe.applications import plots
from roadpipe.applications.scripting import run

FIGURES = plots.FIGURES


def _get(params, name, default=None):
    if isinstance(params, dict):
        return params.get(name, default)
    return getattr(params, name, default)


def main(inputs, outputs, params, threads):
    name = _get(params, "figure")
    if name not in FIGURES:
        raise ValueError(f"unknown figure {name!r}: expected one of {', '.join(FIGURES)}")
    datasets = [io.read_netcdf(path) for path in inputs]
    wanted = _get(params, "protocols")
    if wanted:
        datasets = [ds.sel(protocol=[p for p in wanted if p in ds["protocol"].values])
                    if "protocol" in ds.dims else ds for ds in datasets]
    context = dict(_get(params, "context") or {})
    with plots.apply_style(_get(params, "style") or {}) as style:
        fig = FIGURES[name](*datasets, **context, width_in=float(style["width_in"]))
        plots.save(fig, outputs[0], outputs[1], dpi=float(style["dpi"]))


run(main, globals())
