"""One of the paper's figures as PNG and PDF (rule figure).

params: figure ("fig03".."fig17"), style (font_size, line_width, width_in, dpi), context
(config subtrees the figure draws on: fig03 {"psd"}, fig04 {"narx", "lookahead"}).
inputs: the figure's netCDF datasets (see FIGURE_INPUTS in workflow/rules/figures.smk).
"""
from roadpipe import io, plots
from roadpipe.scripting import run

FIGURES = {
    "fig03": plots.fig03_iso_chart,
    "fig04": plots.fig04_protocols,
    "fig05": plots.fig05_step_responses,
    "fig06": plots.fig06_profiles,
    "fig07": plots.fig07_class_psds,
    "fig08": plots.fig08_pothole,
    "fig09": plots.fig09_damage_profiles,
    "fig10": plots.fig10_damage_psds,
    "fig11": plots.fig11_damage_metrics,
    "fig12": plots.fig12_speed_metrics,
    "fig13": plots.fig13_damage_true_psds,
    "fig14": plots.fig14_noise_error,
    "fig15": plots.fig15_noise_psds,
    "fig16": plots.fig16_payload_profiles,
    "fig17": plots.fig17_payload_psds,
}


def _get(params, name, default=None):
    if isinstance(params, dict):
        return params.get(name, default)
    return getattr(params, name, default)


def main(inputs, outputs, params, threads):
    name = _get(params, "figure")
    if name not in FIGURES:
        raise ValueError(f"unknown figure {name!r}: expected one of {', '.join(FIGURES)}")
    datasets = [io.read_netcdf(path) for path in inputs]
    context = dict(_get(params, "context") or {})
    with plots.apply_style(_get(params, "style") or {}) as style:
        fig = FIGURES[name](*datasets, **context, width_in=float(style["width_in"]))
        plots.save(fig, outputs[0], outputs[1], dpi=float(style["dpi"]))


run(main, globals())
