"""Figure functions for the paper's Figs 3-17: dataset(s) in, :class:`matplotlib.figure.Figure` out.

Ngwangwa et al. (2010), Sections 3-5 and the figure captions. No file I/O here except
:func:`save`, and no pyplot global state: every figure is a fresh
:class:`~matplotlib.figure.Figure` with constrained layout.

Conventions
-----------
- PSD panels are log-log Gd(n) [m^3] against n [cycles/m] over the ISO 8608 class bands
  (:func:`iso_chart`);
- every panel that shows the ``open_loop`` protocol carries :data:`OPEN_LOOP_NOTE`, because
  that protocol fed the *true* profile back into the network (DESIGN: the trap);
- the network selection shown is :func:`selection_for` the protocol ("oracle" for
  ``open_loop``, the paper's choice; "psd_consistency", the honest one, for all others)
  and is stated in the panel title or legend;
- protocols are whatever the dataset's ``protocol`` coordinate holds, in its order.

Assessment datasets (``results/assessments/<scenario>.nc``) have dimensions ``record``,
``protocol``, ``selection``, ``distance_m``, ``n_cpm`` and record coordinates ``case``,
``speed_kmh``, ``payload_fraction``, ``noise_to_signal``, ``iso_class``, ``repetition``,
``defect``.
"""

from __future__ import annotations

import contextlib
import math
from typing import Iterator, Mapping

import matplotlib
import matplotlib.lines
import matplotlib.ticker
import numpy as np
import scipy.signal
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

from roadpipe.reconstruction import methods
from roadpipe.io import atomic_path

from roadpipe.estimators.select import selection_for
from roadpipe.physics.road import ISO_CLASSES, ISO_N0_CPM, class_bounds_table, displacement_psd
from roadpipe.applications.report import _iri_true
from roadpipe.applications.report import drive_metrics

__all__ = [
    "OPEN_LOOP_NOTE",
    "selection_for",
    "apply_style",
    "save",
    "iso_chart",
    "fig03_iso_chart",
    "fig04_protocols",
    "fig05_step_responses",
    "fig06_profiles",
    "fig07_class_psds",
    "fig08_pothole",
    "fig09_damage_profiles",
    "fig10_damage_psds",
    "fig11_damage_metrics",
    "fig12_speed_metrics",
    "fig13_damage_true_psds",
    "fig14_noise_error",
    "fig15_noise_psds",
    "fig16_payload_profiles",
    "fig17_payload_psds",
]

#: Shown on every panel that contains an ``open_loop`` result.
OPEN_LOOP_NOTE = "open_loop: true profile fed back (paper's protocol)"

GD_LABEL = "Displacement PSD Gd(n) [m$^3$]"
N_LABEL = "Spatial frequency n [cycles/m]"
DIST_LABEL = "Distance [m]"
ELEV_LABEL = "Elevation [m]"

#: Each method's line style, from the registry of methods.
_PROTOCOL_STYLE = {m.name: dict(m.style) for m in methods.REGISTRY}
_EXTRA_COLORS = ["tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"]
_TRUE_STYLE = {"color": "black", "linestyle": "-", "linewidth": 0.7, "zorder": 3}


# --------------------------------------------------------------------------- helpers
def _protocol_style(protocol: str, i: int = 0) -> dict:
    style = _PROTOCOL_STYLE.get(str(protocol))
    if style is None:
        style = {"color": _EXTRA_COLORS[i % len(_EXTRA_COLORS)], "linestyle": (0, (5, 1, 1, 1))}
    return dict(style)


def _protocols(ds) -> list[str]:
    return [str(p) for p in ds["protocol"].values]


#: Protocols of one model for every class: no class selection to name.
_SINGLE_MODEL = tuple(m.name for m in methods.REGISTRY if m.layout in ("range", "vehicle"))


def _plabel(protocol: str) -> str:
    if protocol == "persistence":
        return "persistence (true profile, 1 sample late)"
    if protocol in _SINGLE_MODEL:
        return f"{protocol} (one model)"
    return f"{protocol} ({selection_for(protocol)})"


def _note_open_loop(ax, loc: str = "lower left") -> None:
    """Add :data:`OPEN_LOOP_NOTE` inside ``ax`` (boxed, at ``loc``: "lower left" or "upper right")."""
    x, ha = (0.01, "left") if "left" in loc else (0.99, "right")
    y, va = (0.02, "bottom") if "lower" in loc else (0.98, "top")
    ax.text(x, y, OPEN_LOOP_NOTE.replace(" (", "\n("), transform=ax.transAxes, fontsize="xx-small",
            color="tab:red", ha=ha, va=va, zorder=10, in_layout=False,
            bbox={"facecolor": "white", "edgecolor": "tab:red", "alpha": 0.8, "pad": 1.0,
                  "linewidth": 0.5})


def _est(ds, var: str, protocol: str, record: int):
    """Value(s) of an estimate variable for ``protocol`` at its :func:`selection_for`."""
    return ds[var].sel(protocol=protocol, selection=selection_for(protocol)).isel(record=record).values


def _records(ds, **conditions) -> np.ndarray:
    """Indices of records whose coordinates equal ``conditions`` (floats compared with isclose)."""
    mask = np.ones(ds.sizes["record"], dtype=bool)
    for name, value in conditions.items():
        vals = ds[name].values
        if isinstance(value, str):
            mask &= vals.astype(str) == value
        else:
            mask &= np.isclose(vals.astype(float), float(value))
    return np.flatnonzero(mask)


def _first(ds, **conditions) -> int | None:
    idx = _records(ds, **conditions)
    return int(idx[0]) if idx.size else None


def _uniq(ds, name: str) -> list:
    vals = ds[name].values
    if vals.dtype.kind in "USO":
        seen = []
        for v in vals.astype(str):
            if v not in seen:
                seen.append(v)
        return seen
    return sorted(np.unique(vals.astype(float)).tolist())


def _first_repetition(ds) -> float:
    return float(np.min(ds["repetition"].values)) if "repetition" in ds.coords or "repetition" in ds else 0.0


def _figure(width_in: float, nrows: int, ncols: int, height_per_row: float = 1.9,
            sharex=False, sharey=False, squeeze=False):
    fig = Figure(figsize=(width_in, max(2.2, height_per_row * nrows + 0.4)), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=squeeze, sharex=sharex, sharey=sharey)
    return fig, axes


def _profile_axes(ax) -> None:
    ax.set_xlabel(DIST_LABEL)
    ax.set_ylabel(ELEV_LABEL)
    ax.grid(True, linewidth=0.3, alpha=0.5)


def _zoom(ds, lo_hi):
    x = ds["distance_m"].values
    if lo_hi is None:
        return slice(None), x
    sel = (x >= lo_hi[0]) & (x <= lo_hi[1])
    return sel, x[sel]


def _iso_context(ds) -> dict:
    """ISO chart parameters (n0, waviness) stored in an assessment's attributes, if any."""
    out = {}
    for key in ("n0_cpm", "waviness", "waviness_high"):
        if key in ds.attrs:
            try:
                out[key] = float(ds.attrs[key])
            except (TypeError, ValueError):
                pass
    return out


def _psd_axes(ax, ds, ylim=None, **kwargs) -> None:
    n = ds["n_cpm"].values
    iso_chart(ax, n_range=(float(n.min()), float(n.max())), ylim=ylim or _psd_ylim(ds),
              **{**_iso_context(ds), **kwargs})


@contextlib.contextmanager
def apply_style(style: Mapping | None = None) -> Iterator[dict]:
    """Matplotlib rcParams for the paper's figures, as a context.

    Parameters
    ----------
    style : mapping, optional
        ``font_size`` [pt], ``line_width`` [pt] (other keys, e.g. ``width_in`` and ``dpi``,
        are ignored here and used by the caller).

    Yields
    ------
    dict
        The style with defaults filled in (``font_size`` 9, ``line_width`` 1.0,
        ``width_in`` 7.0, ``dpi`` 150).
    """
    full = {"font_size": 9, "line_width": 1.0, "width_in": 7.0, "dpi": 150, **dict(style or {})}
    rc = {
        "font.size": float(full["font_size"]),
        "lines.linewidth": float(full["line_width"]),
        "axes.titlesize": "small",
        "axes.labelsize": "small",
        "xtick.labelsize": "small",
        "ytick.labelsize": "small",
        "legend.fontsize": "x-small",
        "legend.framealpha": 0.85,
        "pdf.fonttype": 42,
    }
    with matplotlib.rc_context(rc):
        yield full


def save(fig: Figure, png_path, pdf_path, dpi: float = 150) -> None:
    """Write ``fig`` as PNG and PDF, each atomically (nothing is left behind on error).

    Both are rendered to temporary files first; the targets are replaced only once both
    renderings succeeded.
    """
    engine = fig.get_layout_engine()
    with atomic_path(png_path) as png_tmp, atomic_path(pdf_path) as pdf_tmp:
        fig.savefig(png_tmp, format="png", dpi=dpi)
        # the layout is in figure-relative units: reuse it for the PDF instead of solving again
        if engine is not None:
            fig.set_layout_engine(None)
        try:
            fig.savefig(pdf_tmp, format="pdf")
        finally:
            if engine is not None:
                fig.set_layout_engine(engine)


def iso_chart(ax, n0_cpm: float = ISO_N0_CPM, waviness: float = 2.0, n_range=(0.01, 10.0),
              waviness_high: float | None = None, label_letters: bool = True,
              compact: bool = False, ylim=None) -> None:
    """Draw the ISO 8608 classes A..H on a log-log Gd(n) [m^3] vs n [cycles/m] axis (Eq. 7).

    Class limits are dashed, geometric means thin solid, alternate bands lightly shaded,
    each class letter on its band at the right-hand edge (or where the band leaves the
    bottom of the axes).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    n0_cpm : float, default 0.1
        Datum n0 [cycles/m] at which the class values Gd(n0) apply.
    waviness : float, default 2.0
        Slope w (w1 below n0) [-].
    n_range : (float, float)
        Spatial frequencies drawn [cycles/m].
    waviness_high : float, optional
        Slope above n0 (the paper's n2 = 1.5); default one slope.
    label_letters : bool, default True
    compact : bool, default False
        Short axis labels (``n [cycles/m]``, ``Gd(n) [m^3]``) for multi-panel figures.
    ylim : (float, float), optional
        Gd limits [m^3]; default the whole chart (A lower at the highest n to H upper at the
        lowest).
    """
    lo, hi = float(n_range[0]), float(n_range[1])
    n = np.geomspace(lo, hi, 64)
    bounds = class_bounds_table()
    kw = {"n0_cpm": n0_cpm, "waviness": waviness, "waviness_high": waviness_high}
    for i, c in enumerate(ISO_CLASSES):
        g_lo, g_mean, g_hi = bounds[c]
        psd_lo = displacement_psd(n, g_lo, **kw)
        psd_hi = displacement_psd(n, g_hi, **kw)
        if i % 2 == 0:
            ax.fill_between(n, psd_lo, psd_hi, color="0.85", alpha=0.45, linewidth=0, zorder=0)
        ax.plot(n, psd_lo, color="0.45", linestyle="--", linewidth=0.6, zorder=1)
        ax.plot(n, displacement_psd(n, g_mean, **kw), color="0.7", linestyle="-", linewidth=0.4,
                zorder=1)
    ax.plot(n, displacement_psd(n, bounds[ISO_CLASSES[-1]][2], **kw), color="0.45",
            linestyle="--", linewidth=0.6, zorder=1)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(lo, hi)
    if ylim is None:
        ymin = float(displacement_psd(np.array([hi]), bounds["A"][0], **kw)[0]) / 2.0
        ymax = float(displacement_psd(np.array([lo]), bounds[ISO_CLASSES[-1]][2], **kw)[0]) * 2.0
    else:
        ymin, ymax = map(float, ylim)
    ax.set_ylim(ymin, ymax)
    if label_letters:
        ng = np.geomspace(lo, hi, 256)
        x_edge = lo * (hi / lo) ** 0.95
        for c in ISO_CLASSES:
            mean = displacement_psd(ng, bounds[c][1], **kw)
            y_edge = float(displacement_psd(np.array([x_edge]), bounds[c][1], **kw)[0])
            if y_edge > ymax / 1.5:
                continue                      # the class lies above the axes
            if y_edge >= ymin * 1.5:
                x, y = x_edge, y_edge         # on the right-hand edge
            else:                             # where it leaves the bottom of the axes
                k = int(np.argmax(mean < ymin * 2.0))
                x, y = ng[k], mean[k]
                if not (lo < x < hi and y < ymax):
                    continue
            ax.text(x, y, c, fontsize="small", color="0.25", ha="center", va="center",
                    zorder=5, in_layout=False)
    # a decade every other major tick and no minor ticks on the many-decade Gd axis: readable,
    # and it keeps the layout and rendering of many-panel figures fast
    ax.yaxis.set_major_locator(matplotlib.ticker.LogLocator(numticks=7))
    ax.yaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    ax.set_xlabel("n [cycles/m]" if compact else N_LABEL)
    ax.set_ylabel("Gd(n) [m$^3$]" if compact else GD_LABEL)


def _psd_ylim(ds, variables=("psd_true_m3", "psd_est_m3"), margin: float = 30.0):
    """Gd limits [m^3] around the dataset's PSDs (all records and protocols), ``margin`` either side."""
    vals = np.concatenate([np.ravel(ds[v].values) for v in variables if v in ds])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    if vals.size == 0:
        return None
    return float(vals.min()) / margin, float(vals.max()) * margin


# --------------------------------------------------------------------------- Figs 3-5
def fig03_iso_chart(psd: Mapping | None = None, *, width_in: float = 7.0) -> Figure:
    """Fig. 3: ISO 8608 classification chart by Eq. (7), with a top axis n/n0.

    Parameters
    ----------
    psd : mapping, optional
        The config's ``road.psd``: ``n0_cpm`` [cycles/m], ``waviness``, ``waviness_high``
        (None = one slope), ``band_cpm`` (the synthesised band, marked by dotted verticals).
    """
    psd = dict(psd or {})
    n0 = float(psd.get("n0_cpm") or ISO_N0_CPM)
    w = float(psd.get("waviness") or 2.0)
    wh = psd.get("waviness_high")
    band = psd.get("band_cpm")
    lo, hi = 0.01 * n0, 10.0 * n0          # the paper: k/k0 from 0.01 to 10
    if band is not None:
        lo, hi = min(lo, float(band[0])), max(hi, float(band[1]))
    fig = Figure(figsize=(width_in, 0.75 * width_in), layout="constrained")
    ax = fig.subplots()
    iso_chart(ax, n0_cpm=n0, waviness=w, n_range=(lo, hi),
              waviness_high=None if wh is None else float(wh))
    ax.axvline(n0, color="k", linewidth=0.6, linestyle="-.")
    ax.text(n0, ax.get_ylim()[0] * 3, f" n0 = {n0:g} cycles/m", fontsize="x-small", rotation=90,
            va="bottom", ha="right")
    if band is not None:
        for b in band:
            ax.axvline(float(b), color="tab:blue", linewidth=0.6, linestyle=":")
    slope = f"w = {w:g}" if wh is None else f"w1 = {w:g} (n <= n0), w2 = {float(wh):g} (n > n0)"
    handles = [
        matplotlib.lines.Line2D([], [], color="0.45", linestyle="--", label="class limits"),
        matplotlib.lines.Line2D([], [], color="0.7", linestyle="-", label="class geometric means"),
        matplotlib.lines.Line2D([], [], color="k", linestyle="-.", label="datum n0"),
    ]
    if band is not None:
        handles.append(matplotlib.lines.Line2D([], [], color="tab:blue", linestyle=":",
                                               label="synthesised band"))
    ax.legend(handles=handles, loc="lower left", title=f"Gd(n) = Gd(n0)(n/n0)^-w, {slope}",
              title_fontsize="x-small")
    top = ax.secondary_xaxis("top", functions=(lambda x: x / n0, lambda r: r * n0))
    top.set_xlabel("Wave-number ratio n/n0 [-]")
    ax.grid(True, which="major", linewidth=0.3, alpha=0.5)
    return fig


def _box(ax, x, y, text, w=0.16, h=0.16, color="#e8eef7"):
    ax.add_patch(FancyBboxPatch((x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.01",
                                facecolor=color, edgecolor="0.2", linewidth=0.8))
    ax.text(x, y, text, ha="center", va="center", fontsize="x-small")


def _arrow(ax, xy0, xy1, text=None, color="0.2", rad=0.0, text_xy=None):
    ax.add_patch(FancyArrowPatch(xy0, xy1, arrowstyle="-|>", mutation_scale=8, color=color,
                                 linewidth=0.8, connectionstyle=f"arc3,rad={rad}"))
    if text:
        tx, ty = text_xy or ((xy0[0] + xy1[0]) / 2, (xy0[1] + xy1[1]) / 2 + 0.05)
        ax.text(tx, ty, text, ha="center", va="bottom", fontsize="xx-small", color=color)


#: fig04's look-ahead taps when no config is given: config/config.yaml networks.lookahead.taps_m.
FIG04_DEFAULT_TAPS_M = [[-15.0, -5.0, 1.0], [-5.0, 15.0, 0.25], [15.0, 30.0, 1.0]]


def _fig04_delays(spec, start: int) -> list[int]:
    """Delays [samples] of a NARX tap spec as the network builds them (narx._delays)."""
    if isinstance(spec, (int, np.integer)):
        return list(range(start, start + int(spec)))
    return sorted(int(d) for d in spec)


def _fig04_delay_label(delays) -> str:
    """``t..t-14`` / ``t-1..t-15`` for contiguous delays, else the delays listed."""
    def term(k):
        return "t" if k == 0 else f"t-{k}"
    if not delays:
        return "none"
    if delays == list(range(delays[0], delays[-1] + 1)) and len(delays) > 1:
        return f"{term(delays[0])}..{term(delays[-1])}"
    return ", ".join(term(k) for k in delays)


def fig04_protocols(narx: Mapping | None = None, lookahead: Mapping | None = None, *,
                    dx_m: float = 0.25, width_in: float = 7.0) -> Figure:
    """Fig. 4: the three network protocols as block diagrams, with the configured taps.

    ``open_loop`` is the paper's series-parallel NARX (true profile z_r(t-1..t-d) in the
    feedback taps), ``closed_loop`` the same network fed its own estimates, ``lookahead``
    roadpipe's feed-forward network with taps over past and future accelerations. Panel (c)
    carries a ruler with one tick per look-ahead tap (``narx.lookahead_offsets``),
    its x-range the configured taps' extent.

    Parameters
    ----------
    narx : mapping, optional
        ``channels``, ``input_delays`` (int d: u(t..t-(d-1)), or a list), ``feedback_delays``
        (int d: t-1..t-d, or a list), ``hidden``.
    lookahead : mapping, optional
        ``channels``, ``taps_m`` ``[[from_m, to_m, step_m], ...]`` (positive = ahead of the
        reconstructed point), ``hidden``. Without a mapping: the default config's taps.
    dx_m : float
        Sample spacing [m] (config ``road.dx_m``) that turns ``taps_m`` into samples.
    """
    from roadpipe.estimators.narx import lookahead_offsets

    narx = dict(narx or {})
    la = dict(lookahead or {"taps_m": FIG04_DEFAULT_TAPS_M})
    if "taps_m" not in la:
        raise ValueError("fig04: lookahead config has no taps_m ([[from_m, to_m, step_m], ...])")
    ind = _fig04_delays(narx.get("input_delays", 15), 0)
    fbd = _fig04_delays(narx.get("feedback_delays", len(ind)), 1)
    hid = narx.get("hidden", 20)
    chans = ", ".join(narx.get("channels", ["accel_sprung_mps2"]))
    taps_x = np.asarray(lookahead_offsets(la["taps_m"], dx_m), float) * dx_m
    lo, hi = float(taps_x.min()), float(taps_x.max())
    la_chans = ", ".join(la.get("channels", ["accel_sprung_mps2"]))
    la_hid = la.get("hidden", 20)

    fig = Figure(figsize=(width_in, 0.9 * width_in), layout="constrained")
    axes = fig.subplots(3, 1)
    titles = ["(a) open_loop — the paper's series-parallel NARX",
              "(b) closed_loop — the same network, own estimates fed back",
              "(c) lookahead — beyond the paper: no feedback, past and future inputs"]
    for ax, title in zip(axes, titles):
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_axis_off()
        ax.set_title(title, loc="left", fontsize="small")

    for k, ax in enumerate(axes[:2]):
        _box(ax, 0.08, 0.7, f"accelerations\n{chans}", w=0.15)
        _box(ax, 0.3, 0.7, f"input taps\nu({_fig04_delay_label(ind)})", w=0.15)
        _box(ax, 0.55, 0.55, f"hidden layer\n{hid} tanh\n+ linear output", w=0.17, h=0.3,
             color="#f3e9d2")
        _box(ax, 0.82, 0.55, "estimate\n$\\hat z_r(t)$", w=0.14)
        _box(ax, 0.3, 0.3, f"feedback taps\n({_fig04_delay_label(fbd)})", w=0.15)
        _arrow(ax, (0.155, 0.7), (0.225, 0.7))
        _arrow(ax, (0.375, 0.7), (0.465, 0.6))
        _arrow(ax, (0.375, 0.3), (0.465, 0.5))
        _arrow(ax, (0.635, 0.55), (0.75, 0.55))
        if k == 0:
            _box(ax, 0.08, 0.3, "TRUE profile\n$z_r(t)$", w=0.15, color="#f7d9d9")
            _arrow(ax, (0.155, 0.3), (0.225, 0.3), color="tab:red")
            ax.text(0.08, 0.08, "true profile (paper's protocol; not available on measured data)",
                    fontsize="x-small", color="tab:red", ha="left", va="center")
            ax.text(0.99, 0.95, OPEN_LOOP_NOTE, transform=ax.transAxes, fontsize="x-small",
                    color="tab:red", ha="right", va="top")
        else:
            _arrow(ax, (0.82, 0.47), (0.375, 0.28), color="tab:blue", rad=-0.25)
            ax.text(0.62, 0.1, "own estimates $\\hat z_r(t-1..t-d)$ fed back (MATLAB closeloop)",
                    fontsize="x-small", color="tab:blue", ha="center", va="center")

    ax = axes[2]
    _box(ax, 0.08, 0.62, f"accelerations\n{la_chans}", w=0.15)
    _box(ax, 0.32, 0.62, f"taps {lo:g} m .. {hi:+g} m\n{taps_x.size} taps "
         f"(dx = {dx_m:g} m)", w=0.2, h=0.26)
    _box(ax, 0.58, 0.62, f"hidden layer\n{la_hid} tanh\n+ linear output", w=0.17, h=0.26,
         color="#f3e9d2")
    _box(ax, 0.84, 0.62, "estimate\n$\\hat z_r(x)$", w=0.14)
    _arrow(ax, (0.155, 0.62), (0.22, 0.62))
    _arrow(ax, (0.42, 0.62), (0.495, 0.62))
    _arrow(ax, (0.665, 0.62), (0.77, 0.62))
    ax.text(0.5, 0.38, "past (behind, < 0) and future (ahead, > 0) accelerations; "
            "no output feedback", fontsize="x-small", ha="center", va="center",
            color="tab:green")
    # the taps themselves: one tick per tap at its distance from the reconstructed point
    ruler = ax.inset_axes([0.04, 0.1, 0.92, 0.14])
    ruler.set_label("lookahead taps")
    ruler.vlines(taps_x, 0.0, 1.0, color="tab:green", linewidth=0.6)
    ruler.axvline(0.0, color="0.2", linewidth=1.2)
    pad = 0.02 * max(hi - lo, dx_m)
    ruler.set_xlim(lo - pad, hi + pad)
    ruler.set_ylim(0.0, 1.0)
    ruler.set_yticks([])
    ruler.tick_params(axis="x", labelsize="xx-small", length=2, pad=1)
    ruler.set_xlabel("tap position relative to the reconstructed point [m] (+ ahead)",
                     fontsize="xx-small", labelpad=1)
    return fig


def _welch(x, fs):
    x = np.asarray(x, float)
    f, p = scipy.signal.periodogram(x, fs=fs, window="hann", detrend="constant")
    return f[1:], p[1:]


def fig05_step_responses(ds, *, width_in: float = 7.0) -> Figure:
    """Fig. 5: responses to a unit road step and their PSDs.

    (a) QC displacements (sprung solid, unsprung dotted), (b) LPP sprung mass (solid),
    front (dotted) and rear (dashed) suspension deflections, (c)/(d) their PSDs (Hann-window
    periodogram of the whole record, mean removed) with the LPP's natural frequencies marked.

    Uses ``time_s``, ``qc_disp_sprung_m``, ``qc_disp_unsprung_m``, ``lpp_disp_sprung_m``,
    ``lpp_deflection_front_suspension_m``, ``lpp_deflection_rear_suspension_m`` and, when
    present, ``mode_natural_hz`` on ``mode``.
    """
    t = ds["time_s"].values
    fs = 1.0 / float(np.median(np.diff(t)))
    step = ds.attrs.get("step_m")
    fig, axes = _figure(width_in, 2, 2, height_per_row=2.4)
    (a, b), (c, d) = axes
    qc = [("qc_disp_sprung_m", "sprung mass", "-"), ("qc_disp_unsprung_m", "unsprung mass", ":")]
    lpp = [("lpp_disp_sprung_m", "sprung mass", "-"),
           ("lpp_deflection_front_suspension_m", "front suspension deflection", ":"),
           ("lpp_deflection_rear_suspension_m", "rear suspension deflection", "--")]
    for ax_t, ax_f, series, name in ((a, c, qc, "QC"), (b, d, lpp, "LPP")):
        for var, label, ls in series:
            if var not in ds:
                continue
            x = ds[var].values
            ax_t.plot(t, x, linestyle=ls, color="k", label=label)
            f, p = _welch(x, fs)
            ax_f.loglog(f, p, linestyle=ls, color="k", label=label)
        ax_t.set_xlabel("Time [s]")
        ax_t.set_ylabel("Displacement [m]")
        ax_f.set_xlabel("Frequency [Hz]")
        ax_f.set_ylabel("PSD [m$^2$/Hz]")
        ax_f.set_xlim(0.1, min(30.0, fs / 2))
        peak = max((ln.get_ydata().max() for ln in ax_f.lines), default=1.0)
        ax_f.set_ylim(peak * 1e-12, peak * 10.0)
        for ax in (ax_t, ax_f):
            ax.legend(loc="best")
            ax.grid(True, linewidth=0.3, alpha=0.5)
    if "mode_natural_hz" in ds:
        labels = ds["mode"].values.astype(str) if "mode" in ds.coords else [""] * ds.sizes["mode"]
        for k, (fn, lab) in enumerate(zip(ds["mode_natural_hz"].values, labels)):
            if 0.1 < fn < min(30.0, fs / 2) and "overdamped" not in lab:
                d.axvline(fn, color="0.6", linewidth=0.5, linestyle="-.")
                d.text(fn, 0.98 if k % 2 == 0 else 0.55, f"{lab} {fn:.2f} Hz ", rotation=90,
                       va="top", ha="right",
                       fontsize="xx-small", color="0.4", transform=d.get_xaxis_transform())
    step_txt = f" ({float(step):g} m step)" if step is not None else ""
    a.set_title(f"(a) QC displacements{step_txt}")
    b.set_title(f"(b) LPP responses{step_txt}")
    c.set_title("(c) QC PSDs")
    d.set_title("(d) LPP PSDs")
    return fig


# --------------------------------------------------------------------------- Figs 6-8
def _metric_text(ds, protocol, r) -> str:
    """"raw R 0.981, err 10.2 % | band R 0.95, err 12.0 %" for one record."""
    sel = selection_for(protocol)

    def val(v):
        return float(ds[v].sel(protocol=protocol, selection=sel).isel(record=r))

    parts = []
    for kind in ("raw", "band"):
        if f"r_{kind}" in ds and f"error_{kind}_pct" in ds:
            parts.append(f"{kind} R {val(f'r_{kind}'):.3f}, err {val(f'error_{kind}_pct'):.1f} %")
    return " | ".join(parts)


def fig06_profiles(ds, *, classes=("A", "C", "D", "F"), width_in: float = 7.0) -> Figure:
    """Fig. 6: true (solid) vs reconstructed (dotted) profiles, classes A, C, D, F.

    Repetition 0 of each class; rows = classes, columns = protocols; R and error [%] (raw and
    on the observable band) and the chosen network in each title.
    """
    protocols = _protocols(ds)
    present = [c for c in classes if _records(ds, iso_class=c).size] or _uniq(ds, "iso_class")
    rep0 = _first_repetition(ds)
    x = ds["distance_m"].values
    fig, axes = _figure(width_in, len(present), len(protocols), height_per_row=1.7)
    for i, cls in enumerate(present):
        r = _first(ds, iso_class=cls, repetition=rep0)
        if r is None:
            r = _first(ds, iso_class=cls)
        for j, p in enumerate(protocols):
            ax = axes[i, j]
            ax.plot(x, ds["elevation_true_m"].isel(record=r).values, label="true", **_TRUE_STYLE)
            style = _protocol_style(p, j)
            style["linestyle"] = ":"
            ax.plot(x, _est(ds, "elevation_est_m", p, r), label=_plabel(p), **style)
            net = str(_est(ds, "network", p, r)) if "network" in ds else "?"
            ax.set_title(f"{cls}: {_plabel(p)}, net {net}\n"
                         + _metric_text(ds, p, r).replace(" | ", "\n"), fontsize="xx-small")
            _profile_axes(ax)
            if i == 0:
                ax.legend(loc="upper right")
            if p == "open_loop":
                _note_open_loop(ax)
    return fig


def _psd_lines(ax, ds, r, protocol, color, label_prefix, true=True, est=True):
    n = ds["n_cpm"].values
    if true:
        iri_t = float(ds["iri_true_m_per_km"].isel(record=r))
        ax.loglog(n, ds["psd_true_m3"].isel(record=r).values, color=color, linestyle=":",
                  label=f"{label_prefix} true: IRI {iri_t:.2f} m/km, class {_str(ds, 'class_true', r)}")
    if est:
        iri_e = float(_est(ds, "iri_est_m_per_km", protocol, r))
        cls = str(_est(ds, "class_est", protocol, r)) if "class_est" in ds else "?"
        ax.loglog(n, _est(ds, "psd_est_m3", protocol, r), color=color, linestyle="-",
                  label=f"{label_prefix} est.: IRI {iri_e:.2f} m/km, class {cls}")


def _str(ds, var, r):
    return str(ds[var].isel(record=r).values) if var in ds else "?"


def fig07_class_psds(ds, *, classes=("A", "C", "D", "F"), width_in: float = 7.0) -> Figure:
    """Fig. 7: ISO PSD classification of the Fig. 6 roads, one panel per protocol.

    True PSDs dotted, reconstructed solid, IRI [m/km] and class of both in the legend.
    """
    protocols = _protocols(ds)
    present = [c for c in classes if _records(ds, iso_class=c).size] or _uniq(ds, "iso_class")
    rep0 = _first_repetition(ds)
    ncols = min(len(protocols), 3)
    nrows = int(np.ceil(len(protocols) / ncols))
    fig, axes = _figure(width_in, nrows, ncols, height_per_row=3.4)
    colors = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.85, len(present)))
    for k, p in enumerate(protocols):
        ax = axes.flat[k]
        _psd_axes(ax, ds, compact=len(protocols) > 2)
        for cls, color in zip(present, colors):
            r = _first(ds, iso_class=cls, repetition=rep0)
            _psd_lines(ax, ds, r, p, color, cls)
        ax.set_title(_plabel(p), fontsize="small")
        ax.legend(loc="lower left", fontsize="xx-small")
        if p == "open_loop":
            _note_open_loop(ax, "upper right")
    for ax in axes.flat[len(protocols):]:
        ax.set_axis_off()
    return fig


def _first_pothole(ds):
    """(start, end) [m] of the first true pothole in the assessment's ``defects_json``."""
    import json

    for case in json.loads(ds.attrs.get("defects_json", "[]")):
        for d in case:
            if d["kind"] == "pothole":
                return d["centre_m"] - d["width_m"] / 2, d["centre_m"] + d["width_m"] / 2
    return None


def fig08_pothole(ds, *, zoom_m=None, pothole_m=None, width_in: float = 7.0) -> Figure:
    """Fig. 8: the pothole reconstructed at each speed (rows) by each protocol (columns).

    The true pothole span ``pothole_m`` [m] (default: from the scenario's provenance,
    ``defects_json``) is shaded; profiles zoomed to ``zoom_m`` [m] (default: 10 m either side);
    true solid, reconstructed dash-dot; the detector's ``pothole_error_m`` in the title.
    """
    pothole_m = pothole_m or _first_pothole(ds)
    if pothole_m is None:
        raise ValueError("fig08: the assessment records no pothole (defects_json) and none was given")
    zoom_m = zoom_m or (pothole_m[0] - 10.0, pothole_m[1] + 10.0)
    protocols = _protocols(ds)
    speeds = _uniq(ds, "speed_kmh")
    sel, x = _zoom(ds, zoom_m)
    fig, axes = _figure(width_in, len(speeds), len(protocols), height_per_row=1.6)
    letters = "abcdefghijklmnop"
    for i, v in enumerate(speeds):
        r = _first(ds, speed_kmh=v)
        for j, p in enumerate(protocols):
            ax = axes[i, j]
            ax.axvspan(*pothole_m, color="tab:orange", alpha=0.2, linewidth=0,
                       label=f"true pothole {pothole_m[0]:g}-{pothole_m[1]:g} m")
            ax.plot(x, ds["elevation_true_m"].isel(record=r).values[sel], label="true",
                    **_TRUE_STYLE)
            style = _protocol_style(p, j)
            style["linestyle"] = "-."
            ax.plot(x, _est(ds, "elevation_est_m", p, r)[sel], label=_plabel(p), **style)
            extra = ""
            if "pothole_error_m" in ds:
                pe = float(_est(ds, "pothole_error_m", p, r))
                if np.isfinite(pe):
                    extra = f"\npothole_error_m {pe:+.2f} m"
            ax.set_title(f"({letters[i]}) {v:g} km/h, {_plabel(p)}{extra}", fontsize="xx-small")
            _profile_axes(ax)
            if zoom_m:
                ax.set_xlim(*zoom_m)
            if i == 0:
                ax.legend(loc="upper right", fontsize="xx-small")
            if p == "open_loop":
                _note_open_loop(ax)
    return fig


# --------------------------------------------------------------------------- Figs 9-13 (damage)
def fig09_damage_profiles(ds, *, stages=("dam1", "dam3", "dam4"), zoom_m=(70.0, 150.0),
                          width_in: float = 7.0) -> Figure:
    """Fig. 9: reconstructions for three damage stages (columns) at each speed (rows).

    True profile dashed black, one line per protocol, zoomed on ``zoom_m`` [m].
    """
    protocols = _protocols(ds)
    speeds = _uniq(ds, "speed_kmh")
    stages = [s for s in stages if _records(ds, defect=s).size]
    sel, x = _zoom(ds, zoom_m)
    fig, axes = _figure(width_in, len(speeds), len(stages), height_per_row=1.6)
    for i, v in enumerate(speeds):
        for j, s in enumerate(stages):
            ax = axes[i, j]
            r = _first(ds, speed_kmh=v, defect=s)
            if r is None:
                ax.set_axis_off()
                continue
            ax.plot(x, ds["elevation_true_m"].isel(record=r).values[sel], color="k",
                    linestyle="--", linewidth=0.8, label="true")
            for k, p in enumerate(protocols):
                style = _protocol_style(p, k)
                style["linestyle"] = ":"
                ax.plot(x, _est(ds, "elevation_est_m", p, r)[sel], label=_plabel(p), **style)
            ax.set_title(f"{s} at {v:g} km/h", fontsize="x-small")
            _profile_axes(ax)
            if i == 0 and j == 0:
                ax.legend(loc="upper right", fontsize="xx-small")
            if "open_loop" in protocols:
                _note_open_loop(ax)
    return fig


def fig10_damage_psds(ds, *, width_in: float = 7.0) -> Figure:
    """Fig. 10: ISO PSDs of the reconstructions for growing defects; rows = protocols,
    columns = speeds, one line per damage scenario, IRI [m/km] (est. and true) in the legend."""
    protocols = _protocols(ds)
    speeds = _uniq(ds, "speed_kmh")
    defects = [d for d in _uniq(ds, "defect")]
    colors = matplotlib.colormaps["plasma"](np.linspace(0.0, 0.8, len(defects)))
    fig, axes = _figure(width_in, len(protocols), len(speeds), height_per_row=2.3)
    n = ds["n_cpm"].values
    for i, p in enumerate(protocols):
        for j, v in enumerate(speeds):
            ax = axes[i, j]
            _psd_axes(ax, ds, compact=True)
            for d, color in zip(defects, colors):
                r = _first(ds, speed_kmh=v, defect=d)
                if r is None:
                    continue
                iri_e = float(_est(ds, "iri_est_m_per_km", p, r))
                iri_t = float(ds["iri_true_m_per_km"].isel(record=r))
                ax.loglog(n, _est(ds, "psd_est_m3", p, r), color=color,
                          label=f"{d}: {iri_e:.2f} ({iri_t:.2f})")
            ax.set_title(f"{_plabel(p)}\n{v:g} km/h", fontsize="xx-small")
            ax.legend(loc="lower left", fontsize="xx-small", title="IRI est. (true) [m/km]",
                      title_fontsize="xx-small")
            if p == "open_loop":
                _note_open_loop(ax, "upper right")
    return fig


def _metric_vs(ds, protocol, var, group, fixed=None):
    """Mean of ``var`` (at the protocol's selection) over records grouped by coordinate ``group``."""
    vals = ds[var].sel(protocol=protocol, selection=selection_for(protocol)).values.astype(float)
    keys = _uniq(ds, group)
    out = []
    base = np.ones(ds.sizes["record"], dtype=bool)
    if fixed:
        base[:] = False
        base[_records(ds, **fixed)] = True
    for key in keys:
        m = np.zeros_like(base)
        m[_records(ds, **{group: key})] = True
        m &= base
        out.append(float(np.nanmean(vals[m])) if m.any() else np.nan)
    return keys, np.asarray(out)


_METRICS = {
    "raw": (("r_raw", "Correlation R (raw) [-]"), ("error_raw_pct", "Error (raw) [%]")),
    "band": (("r_band", "Correlation R (observable band) [-]"),
             ("error_band_pct", "Error (observable band) [%]")),
}


def fig11_damage_metrics(ds, *, measure: str = "raw", width_in: float = 7.0) -> Figure:
    """Fig. 11: R (top) and error [%] (bottom) against damage scenario, per protocol (columns).

    One line per speed, dash-dotted black the mean over speeds. ``measure`` "raw" or "band"
    (on the observable waveband).
    """
    protocols = _protocols(ds)
    speeds = _uniq(ds, "speed_kmh")
    defects = [d for d in _uniq(ds, "defect") if d.startswith("dam")] or _uniq(ds, "defect")
    fig, axes = _figure(width_in, 2, len(protocols), height_per_row=2.3)
    xs = np.arange(len(defects))
    markers = "osd^v<>"
    for j, p in enumerate(protocols):
        for row, (var, ylabel) in enumerate(_METRICS[measure]):
            ax = axes[row, j]
            vals = ds[var].sel(protocol=p, selection=selection_for(p)).values.astype(float)
            grid = np.full((len(speeds), len(defects)), np.nan)
            for a, v in enumerate(speeds):
                for b, d in enumerate(defects):
                    idx = _records(ds, speed_kmh=v, defect=d)
                    if idx.size:
                        grid[a, b] = np.nanmean(vals[idx])
                ax.plot(xs, grid[a], marker=markers[a % len(markers)], markersize=3,
                        label=f"{v:g} km/h")
            ax.plot(xs, np.nanmean(grid, axis=0), color="k", linestyle="-.", label="mean over speeds")
            ax.set_xticks(xs, defects)
            ax.set_xlabel("Damage scenario")
            ax.set_ylabel(ylabel)
            ax.set_title(_plabel(p), fontsize="x-small")
            ax.grid(True, linewidth=0.3, alpha=0.5)
            if j == 0:
                ax.legend(loc="best", fontsize="xx-small")
            if p == "open_loop":
                _note_open_loop(ax)
    return fig


def fig12_speed_metrics(ds, *, width_in: float = 7.0) -> Figure:
    """Fig. 12: R and error [%] averaged over damage scenarios against speed, one line per
    protocol; raw solid, on the observable band dashed."""
    protocols = _protocols(ds)
    fig, axes = _figure(width_in, 1, 2, height_per_row=2.8)
    for k, p in enumerate(protocols):
        color = _protocol_style(p, k)["color"]
        for col in range(2):
            ax = axes[0, col]
            for measure, ls in (("raw", "-"), ("band", "--")):
                var = _METRICS[measure][col][0]
                if var not in ds:
                    continue
                speeds, mean = _metric_vs(ds, p, var, "speed_kmh")
                ax.plot(speeds, mean, color=color, linestyle=ls, marker="o", markersize=3,
                        label=f"{_plabel(p)}, {measure}")
    for col, ylabel in enumerate(("Correlation R [-]", "Error [%]")):
        ax = axes[0, col]
        ax.set_xlabel("Speed [km/h]")
        ax.set_ylabel(ylabel)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.set_title("mean over damage scenarios", fontsize="x-small")
        ax.legend(loc="best", fontsize="xx-small")
        if "open_loop" in protocols:
            _note_open_loop(ax)
    return fig


def fig13_damage_true_psds(ds, *, width_in: float = 7.0) -> Figure:
    """Fig. 13: displacement PSDs of the true damaged roads on the ISO chart, IRI [m/km]."""
    defects = _uniq(ds, "defect")
    colors = matplotlib.colormaps["plasma"](np.linspace(0.0, 0.8, len(defects)))
    fig = Figure(figsize=(width_in, 0.65 * width_in), layout="constrained")
    ax = fig.subplots()
    _psd_axes(ax, ds)
    n = ds["n_cpm"].values
    for d, color in zip(defects, colors):
        r = _first(ds, defect=d)
        iri_t = float(ds["iri_true_m_per_km"].isel(record=r))
        ax.loglog(n, ds["psd_true_m3"].isel(record=r).values, color=color,
                  label=f"{d}: IRI {iri_t:.2f} m/km, class {_str(ds, 'class_true', r)}")
    ax.set_title("True damaged roads", fontsize="small")
    ax.legend(loc="lower left")
    return fig


# --------------------------------------------------------------------------- Figs 14-17
def fig14_noise_error(ds, *, measure: str = "raw", width_in: float = 7.0) -> Figure:
    """Fig. 14: error [%] against noise-to-signal ratio, mean over repetitions, one line per
    speed, one panel per protocol."""
    protocols = _protocols(ds)
    speeds = _uniq(ds, "speed_kmh")
    var, ylabel = _METRICS[measure][1]
    fig, axes = _figure(width_in, 1, len(protocols), height_per_row=2.8)
    for j, p in enumerate(protocols):
        ax = axes[0, j]
        for a, v in enumerate(speeds):
            nsr, mean = _metric_vs(ds, p, var, "noise_to_signal", fixed={"speed_kmh": v})
            ax.plot(nsr, mean, marker="o", markersize=3, label=f"{v:g} km/h")
        ax.set_xlabel("Noise-to-signal ratio [-]")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{_plabel(p)}\nmean over repetitions", fontsize="x-small")
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.legend(loc="upper left", fontsize="xx-small")
        if p == "open_loop":
            _note_open_loop(ax)
    return fig


def fig15_noise_psds(ds, *, noise_to_signal: float = 0.2, width_in: float = 7.0) -> Figure:
    """Fig. 15: ISO PSD classification at noise-to-signal ``noise_to_signal`` (nearest
    available), one panel per speed, repetition 0; true dotted, each protocol solid,
    IRI [m/km] in the legend."""
    protocols = _protocols(ds)
    speeds = _uniq(ds, "speed_kmh")
    levels = np.asarray(_uniq(ds, "noise_to_signal"))
    nsr = float(levels[np.argmin(np.abs(levels - noise_to_signal))])
    rep0 = _first_repetition(ds)
    ncols = 2 if len(speeds) > 1 else 1
    nrows = int(np.ceil(len(speeds) / ncols))
    fig, axes = _figure(width_in, nrows, ncols, height_per_row=3.0)
    n = ds["n_cpm"].values
    for k, v in enumerate(speeds):
        ax = axes.flat[k]
        _psd_axes(ax, ds)
        r = _first(ds, speed_kmh=v, noise_to_signal=nsr, repetition=rep0)
        if r is None:
            r = _first(ds, speed_kmh=v, noise_to_signal=nsr)
        ax.loglog(n, ds["psd_true_m3"].isel(record=r).values, color="k", linestyle=":",
                  label=f"true: IRI {float(ds['iri_true_m_per_km'].isel(record=r)):.2f} m/km")
        for j, p in enumerate(protocols):
            color = _protocol_style(p, j)["color"]
            ax.loglog(n, _est(ds, "psd_est_m3", p, r), color=color, linestyle="-",
                      label=f"{_plabel(p)}: IRI {float(_est(ds, 'iri_est_m_per_km', p, r)):.2f} m/km")
        ax.set_title(f"{v:g} km/h, noise-to-signal {nsr:g}", fontsize="x-small")
        ax.legend(loc="lower left", fontsize="xx-small")
        if "open_loop" in protocols:
            _note_open_loop(ax, "upper right")
    for ax in axes.flat[len(speeds):]:
        ax.set_axis_off()
    return fig


def fig16_payload_profiles(ds, *, zoom_m=None, width_in: float = 7.0) -> Figure:
    """Fig. 16: reconstructions for each payload fraction of GVM (panels a-f), the protocols
    as line styles, true profile solid black."""
    protocols = _protocols(ds)
    payloads = _uniq(ds, "payload_fraction")
    sel, x = _zoom(ds, zoom_m)
    ncols = 2 if len(payloads) > 1 else 1
    nrows = int(np.ceil(len(payloads) / ncols))
    fig, axes = _figure(width_in, nrows, ncols, height_per_row=1.8)
    letters = "abcdefghijklmnop"
    for k, w in enumerate(payloads):
        ax = axes.flat[k]
        r = _first(ds, payload_fraction=w)
        ax.plot(x, ds["elevation_true_m"].isel(record=r).values[sel], label="true", **_TRUE_STYLE)
        for j, p in enumerate(protocols):
            ax.plot(x, _est(ds, "elevation_est_m", p, r)[sel], label=_plabel(p),
                    **_protocol_style(p, j))
        load = "no added payload" if w == 0 else f"{w:g} GVM"
        ax.set_title(f"({letters[k]}) {load}", fontsize="x-small")
        _profile_axes(ax)
        if k == 0:
            ax.legend(loc="upper right", fontsize="xx-small")
        if "open_loop" in protocols:
            _note_open_loop(ax)
    for ax in axes.flat[len(payloads):]:
        ax.set_axis_off()
    return fig


def fig17_payload_psds(ds, *, width_in: float = 7.0) -> Figure:
    """Fig. 17: ISO PSDs of the Fig. 16 reconstructions, one panel per protocol, one line per
    payload, the true road dotted, IRI [m/km] in the legend."""
    protocols = _protocols(ds)
    payloads = _uniq(ds, "payload_fraction")
    colors = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.85, len(payloads)))
    ncols = min(len(protocols), 3)
    nrows = int(np.ceil(len(protocols) / ncols))
    fig, axes = _figure(width_in, nrows, ncols, height_per_row=3.4)
    n = ds["n_cpm"].values
    for k, p in enumerate(protocols):
        ax = axes.flat[k]
        _psd_axes(ax, ds, compact=len(protocols) > 2)
        r0 = _first(ds, payload_fraction=payloads[0])
        ax.loglog(n, ds["psd_true_m3"].isel(record=r0).values, color="k", linestyle=":",
                  label=f"true: IRI {float(ds['iri_true_m_per_km'].isel(record=r0)):.2f} m/km")
        for w, color in zip(payloads, colors):
            r = _first(ds, payload_fraction=w)
            ax.loglog(n, _est(ds, "psd_est_m3", p, r), color=color,
                      label=f"{w:g} GVM: IRI {float(_est(ds, 'iri_est_m_per_km', p, r)):.2f} m/km")
        ax.set_title(_plabel(p), fontsize="small")
        ax.legend(loc="lower left", fontsize="xx-small")
        if p == "open_loop":
            _note_open_loop(ax, "upper right")
    for ax in axes.flat[len(protocols):]:
        ax.set_axis_off()
    return fig


def comparison_figure(rows, scenario: str = "", width_in: float = 7.0) -> Figure:
    """All methods side by side on one scenario's held-out drives.

    ``rows`` as from :func:`roadpipe.applications.report.comparison_rows`: band-limited R and error,
    IRI error, ISO class hit rate and pothole location error per protocol.
    """
    metrics = [("r_band_pct", "R, observable band [%]"), ("error_band_pct", "Error, observable band [%]"),
               ("iri_abs_error_m_per_km", "|IRI error| [m/km]"), ("class_hit_pct", "ISO class hit rate [%]"),
               ("pothole_abs_error_m", "|Pothole location error| [m]"), ("seconds_per_512m", "Time per drive [s]")]
    fig = Figure(figsize=(width_in, width_in * 0.62), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    names = [r["protocol"] for r in rows]
    colors = [_protocol_style(p, i)["color"] for i, p in enumerate(names)]
    for ax, (key, label) in zip(axes, metrics):
        values = np.array([r[key] for r in rows], dtype=float)
        ax.bar(range(len(rows)), np.nan_to_num(values, nan=0.0), color=colors)
        for i, v in enumerate(values):
            if not np.isfinite(v):
                ax.text(i, 0, "n/a", ha="center", va="bottom", fontsize="x-small")
        ax.set_xticks(range(len(rows)), names, rotation=45, ha="right", fontsize="x-small")
        ax.set_ylabel(label)
        ax.set_xlabel("Method / protocol")
        ax.grid(True, axis="y", alpha=0.3)
    if "open_loop" in names:
        _note_open_loop(axes[0], "lower left")
    fig.suptitle(f"Methods compared on the '{scenario}' drives (open_loop: oracle selection; others: psd_consistency)",
                 fontsize="small")
    return fig


def generalisation_r_figure(ds, by: str = "speed_kmh", width_in: float = 7.0) -> Figure:
    """Band-limited R of every drive against its mean speed (``by="speed_kmh"``) or payload
    (``by="payload_fraction"``), one panel per method; varying-speed drives hollow."""
    protocols = ds["protocol"].values.tolist()
    ncols = min(4, len(protocols))
    nrows = int(np.ceil(len(protocols) / ncols))
    fig = Figure(figsize=(width_in, 1.9 * nrows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, sharex=True, sharey=True)).ravel()
    xval = ds[by].values * (100.0 if by == "payload_fraction" else 1.0)
    varying = ds["varying_speed"].values.astype(bool) if "varying_speed" in ds else np.zeros(xval.size, bool)
    for i, (ax, p) in enumerate(zip(axes, protocols)):
        r = drive_metrics(ds, p)["r_band"]
        color = _protocol_style(p, i)["color"]
        ax.scatter(xval[~varying], r[~varying], s=9, color=color, label="constant speed")
        ax.scatter(xval[varying], r[varying], s=11, facecolors="none", edgecolors=color, label="varying speed")
        ax.set_title(_plabel(p), fontsize="x-small")
        ax.set_ylim(-0.2, 1.02)
        ax.grid(True, alpha=0.3)
        if p in ("open_loop", "persistence"):
            ax.text(0.98, 0.04, "true profile fed in", transform=ax.transAxes, fontsize="xx-small",
                    ha="right")
    for ax in axes[len(protocols):]:
        ax.set_axis_off()
    fig.legend(*axes[0].get_legend_handles_labels(), fontsize="x-small", loc="outside lower center", ncols=2)
    label = "mean speed [km/h]" if by == "speed_kmh" else "payload [% of unladen GVW]"
    for ax in axes[(nrows - 1) * ncols:]:
        ax.set_xlabel(label)
    for ax in axes[::ncols]:
        ax.set_ylabel("R, observable band")
    fig.suptitle(f"Generalisation drives: band R against {label.split(' [')[0]}", fontsize="small")
    return fig


def generalisation_iri_figure(ds, width_in: float = 7.0) -> Figure:
    """IRI estimated against true (same span), log-log, per method, with 1:1 and ±10 % lines."""
    protocols = ds["protocol"].values.tolist()
    ncols = min(4, len(protocols))
    nrows = int(np.ceil(len(protocols) / ncols))
    fig = Figure(figsize=(width_in, 1.9 * nrows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, sharex=True, sharey=True)).ravel()
    t_all = ds["iri_true_m_per_km"].values
    lo, hi = np.nanmin(t_all) / 2, np.nanmax(t_all) * 2
    line = np.geomspace(lo, hi, 8)
    for i, (ax, p) in enumerate(zip(axes, protocols)):
        sub = ds.sel(protocol=p, selection=selection_for(p))
        t, e = _iri_true(sub), sub["iri_est_m_per_km"].values
        ax.plot(line, line, color="0.2", linewidth=0.8, label="1:1")
        ax.plot(line, 1.1 * line, color="0.5", linewidth=0.6, linestyle="--", label="±10 %")
        ax.plot(line, 0.9 * line, color="0.5", linewidth=0.6, linestyle="--")
        ax.scatter(t, np.clip(e, lo, hi), s=9, color=_protocol_style(p, i)["color"])
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        ax.set_title(_plabel(p), fontsize="x-small")
        ax.grid(True, which="both", alpha=0.2)
    for ax in axes[len(protocols):]:
        ax.set_axis_off()
    axes[0].legend(fontsize="xx-small", loc="upper left")
    for ax in axes[(nrows - 1) * ncols:]:
        ax.set_xlabel("true IRI [m/km]")
    for ax in axes[::ncols]:
        ax.set_ylabel("estimated IRI [m/km]")
    fig.suptitle("Generalisation drives: IRI estimated vs true (values outside the axes clipped)", fontsize="small")
    return fig


#: Generalisation figure name -> function (rule generalisation_summary).
GENERALISATION_FIGURES = {
    "r_speed": lambda ds, width_in: generalisation_r_figure(ds, "speed_kmh", width_in),
    "r_payload": lambda ds, width_in: generalisation_r_figure(ds, "payload_fraction", width_in),
    "iri": lambda ds, width_in: generalisation_iri_figure(ds, width_in),
}


#: Figure name -> function, for the workflow's ``figure`` rule.
FIGURES = {
    "fig03": fig03_iso_chart,
    "fig04": fig04_protocols,
    "fig05": fig05_step_responses,
    "fig06": fig06_profiles,
    "fig07": fig07_class_psds,
    "fig08": fig08_pothole,
    "fig09": fig09_damage_profiles,
    "fig10": fig10_damage_psds,
    "fig11": fig11_damage_metrics,
    "fig12": fig12_speed_metrics,
    "fig13": fig13_damage_true_psds,
    "fig14": fig14_noise_error,
    "fig15": fig15_noise_psds,
    "fig16": fig16_payload_profiles,
    "fig17": fig17_payload_psds,
}


# ----------------------------------------------------------------------------- survey figures
#: IRI axis label of the survey figures.
IRI_LABEL = "IRI [m/km]"


def _plain_log_axis(axis) -> None:
    """Plain numbers (2, 5, 10) instead of powers of ten on a log axis (IRI spans ~1-30)."""
    axis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    axis.set_minor_formatter(matplotlib.ticker.FuncFormatter(
        lambda v, _: f"{v:g}" if f"{v:g}"[0] in "25" else ""))


def _float_or_nan(value) -> float:
    """A table cell as a number; empty (a masked segment's IRI) is NaN."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def _survey_segments(rows):
    """Segment rows of the survey table (dicts of str or numbers) -> per-drive arrays."""
    by = {}
    for r in rows:
        d = by.setdefault(str(r["drive"]), {"start": [], "end": [], "iri": []})
        d["start"].append(float(r["start_m"]))
        d["end"].append(float(r["end_m"]))
        d["iri"].append(_float_or_nan(r["iri_m_per_km"]))
    return {k: {n: np.asarray(v, float) for n, v in d.items()} for k, d in by.items()}


def survey_iri_along_figure(rows, *, width_in: float = 7.0, legend_max: int = 12) -> Figure:
    """IRI per segment along each drive of the survey table: one step line per drive, the
    segment's IRI [m/km] held over its chainage [m] (the drive's own distance from its start),
    drives coloured in table order; a legend up to ``legend_max`` drives."""
    drives = _survey_segments(rows)
    fig, axes = _figure(width_in, 1, 1, height_per_row=3.2)
    ax = axes[0, 0]
    cmap = matplotlib.colormaps["viridis"]
    n = max(len(drives), 1)
    for i, (name, d) in enumerate(drives.items()):
        x = np.concatenate([d["start"], d["end"][-1:]])
        y = np.concatenate([d["iri"], d["iri"][-1:]])
        ax.step(x, y, where="post", color=cmap(i / max(n - 1, 1)), linewidth=0.8, alpha=0.8,
                label=name)
    ax.set_xlabel("Chainage along the drive [m]")
    ax.set_ylabel(IRI_LABEL)
    ax.set_yscale("log")
    _plain_log_axis(ax.yaxis)
    ax.grid(True, which="both", linewidth=0.3, alpha=0.5)
    if len(drives) <= legend_max:
        ax.legend(ncol=4, loc="lower center", bbox_to_anchor=(0.5, 1.06), frameon=False)
    ax.set_title(f"IRI per segment along each of {len(drives)} drives", fontsize="small",
                 pad=28 if len(drives) <= legend_max else None)
    return fig


def survey_iri_by_class_figure(rows, *, width_in: float = 7.0) -> Figure:
    """Distribution of the segments' IRI [m/km] per ISO 8608 class (the class each segment's
    reconstructed profile was classified in): one box per class present (median, quartiles,
    whiskers at 1.5 IQR, outliers as points), the segment count under each."""
    by = {}
    for r in rows:
        if r.get("iso_class") and math.isfinite(_float_or_nan(r["iri_m_per_km"])):
            by.setdefault(str(r["iso_class"]), []).append(float(r["iri_m_per_km"]))
    classes = [c for c in ISO_CLASSES if c in by]
    fig, axes = _figure(width_in, 1, 1, height_per_row=3.0)
    ax = axes[0, 0]
    if classes:
        ax.boxplot([by[c] for c in classes], tick_labels=[f"{c}\n(n={len(by[c])})" for c in classes],
                   flierprops={"markersize": 2})
    ax.set_xlabel("ISO 8608 class of the segment (reconstructed profile)")
    ax.set_ylabel(IRI_LABEL)
    ax.set_yscale("log")
    _plain_log_axis(ax.yaxis)
    ax.grid(True, axis="y", which="both", linewidth=0.3, alpha=0.5)
    ax.set_title("IRI per segment by ISO class", fontsize="small")
    return fig


def survey_map_figure(rows, *, width_in: float = 7.0) -> Figure:
    """The survey's segments on a lat/lon plot, each a line from its start to its end
    coloured by its IRI [m/km] (log colour scale, where repeated drives overlap the later one
    is drawn on top); equal metres on both axes at the mean latitude; no base map."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LogNorm

    seg, iri = [], []
    for r in rows:
        vals = [r.get(k) for k in ("start_lon", "start_lat", "end_lon", "end_lat")]
        if any(v in (None, "", "None") for v in vals) or \
                not math.isfinite(_float_or_nan(r["iri_m_per_km"])):
            continue                                 # no position, or masked (no IRI)
        a, b, c, d = (float(v) for v in vals)
        seg.append([(a, b), (c, d)])
        iri.append(float(r["iri_m_per_km"]))
    fig, axes = _figure(width_in, 1, 1, height_per_row=5.0)
    ax = axes[0, 0]
    if seg:
        iri = np.asarray(iri)
        lc = LineCollection(seg, cmap="plasma", linewidths=2.5,
                            norm=LogNorm(vmin=max(float(iri.min()), 1e-3), vmax=float(iri.max())))
        lc.set_array(iri)
        ax.add_collection(lc)
        pts = np.asarray(seg).reshape(-1, 2)
        pad = 0.03 * max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]), 1e-4)
        ax.set_xlim(pts[:, 0].min() - pad, pts[:, 0].max() + pad)
        ax.set_ylim(pts[:, 1].min() - pad, pts[:, 1].max() + pad)
        ax.set_aspect(1.0 / np.cos(np.radians(float(pts[:, 1].mean()))))
        cb = fig.colorbar(lc, ax=ax, label=IRI_LABEL, shrink=0.8)
        _plain_log_axis(cb.ax.yaxis)
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.set_xlabel("Longitude [deg]")
    ax.set_ylabel("Latitude [deg]")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.set_title(f"{len(seg)} segments coloured by IRI", fontsize="small")
    return fig


#: Survey figure name -> function of the survey table's rows (rule survey_figures).
SURVEY_FIGURES = {
    "iri_along": survey_iri_along_figure,
    "iri_by_class": survey_iri_by_class_figure,
    "map": survey_map_figure,
}
