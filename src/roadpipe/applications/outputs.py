"""The files of a reconstruction: profile.csv / profile.nc / profile.erd, summary.json and
the two figures, written all or nothing.
"""

from __future__ import annotations

from pathlib import Path
import numpy as np
from roadpipe.reconstruction.methods import IRI_LEVEL
from roadpipe import io
from roadpipe.physics.road import ISO_N0_CPM, displacement_psd


OUTPUT_FILES = ("profile.csv", "profile.nc", "summary.json", "profile.png", "psd.png")
#: Every file a run may write into OUTDIR (with ``--profile-format erd``): a rerun removes
#: those of an earlier run it does not write.
ALL_OUTPUT_FILES = (*OUTPUT_FILES, "profile.erd")
#: Resolution of profile.png and psd.png [dots per inch].
FIGURE_DPI = 120


def _figure(figsize_in):
    """A Figure of ``figsize_in`` [inch] at :data:`FIGURE_DPI` on its own Agg canvas.

    Decision: the Agg canvas from the start, not the base canvas ``savefig`` swaps for a new Agg
    canvas on every call: that swap also threw away the renderer and with it matplotlib's text
    and mathtext caches, so every log-axis label was parsed again (~10 ms each). Pixels are the
    same (tested byte-identical PNGs), and the renderer gets this process's shared mathtext
    parser (:data:`_MATHTEXT_PARSERS`).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize_in, layout="constrained", dpi=FIGURE_DPI)
    renderer = FigureCanvasAgg(fig).get_renderer()
    if hasattr(renderer, "mathtext_parser"):   # matplotlib's attribute; without it: no sharing
        renderer.mathtext_parser = _MATHTEXT_PARSERS.setdefault(type(renderer),
                                                                renderer.mathtext_parser)
    return fig


#: One matplotlib mathtext parser per renderer class for every figure of this process.
#: Decision: each Agg renderer makes its own parser, whose cache (the parsed ``$10^{-6}$``
#: tick labels, ``m$^3$``) is keyed on the parser, i.e. lived one figure: the PSD figure
#: parsed its ~10 labels again each time (pyparsing, ~10 ms each, a quarter of the figure's
#: time). Shared, a batch parses them once; a parse depends only on its key (text, dpi, font,
#: antialiasing, hinting), so the pixels are the same (tested byte-identical PNGs).
_MATHTEXT_PARSERS: dict = {}


def save_png(fig, path) -> None:
    """Write ``fig`` to ``path`` as PNG at :data:`FIGURE_DPI`, its layout engine run once.

    Decision: ``savefig`` with a layout engine draws the figure twice (a draw with rendering
    disabled to lay it out, then the real one); running the engine here and then saving without
    it draws once: the same positions, the same bytes (tested), ~1/4 less time per figure
    (bench/bench_batch_reconstruct.py). The figure keeps no layout engine afterwards.
    """
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
        fig.set_layout_engine(None)
    fig.savefig(path, format="png", dpi=FIGURE_DPI)


def profile_figure(x, z, result: dict, title: str, elevation_std=None, segment_interval=None):
    """The reconstructed profile with detected depressions marked, and IRI per segment.

    ``elevation_std`` [m] (the Kalman route): the +-2 sigma band around the profile.
    ``segment_interval`` (``[{"low", "high", ...}]`` per segment): the IRI interval of each
    segment as error bars on its bar.
    """
    fig = _figure((8.0, 4.6))
    ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
    if elevation_std is not None:
        sd = 1000 * np.asarray(elevation_std, dtype=float)
        ax.fill_between(x, 1000 * z - 2 * sd, 1000 * z + 2 * sd, color="tab:green", alpha=0.25,
                        linewidth=0, label="+-2 sigma (posterior)")
    ax.plot(x, 1000 * z, color="tab:green", linewidth=0.8, label="reconstructed profile")
    for i, d in enumerate(result["defects"]):
        zi = 1000 * float(np.interp(d["position_m"], x, z))
        ax.plot(d["position_m"], zi, "v", color="tab:red", markersize=7,
                label="detected depression" if i == 0 else None)
        ax.annotate(f"{d['position_m']:.1f} m", (d["position_m"], zi), textcoords="offset points",
                    xytext=(0, -14), ha="center", fontsize="x-small", color="tab:red")
    ax.set_ylabel("Elevation [mm]")
    ax.set_title(title, fontsize="small")
    ax.legend(fontsize="x-small", loc="upper right")
    ends = np.asarray(result["segment_end_m"])
    starts = np.concatenate([[x[0]], ends[:-1]])
    _segment_bars(ax2, starts, ends, result["segments_iri_m_per_km"])
    if segment_interval is not None:
        med = np.asarray(result["segments_iri_m_per_km"], dtype=float)
        lo = np.array([s["low"] for s in segment_interval], dtype=float)
        hi = np.array([s["high"] for s in segment_interval], dtype=float)
        ax2.errorbar(0.5 * (starts + ends), med, yerr=[med - lo, hi - med], fmt="none",
                     ecolor="tab:red", elinewidth=0.8, capsize=2,
                     label=f"{100 * segment_interval[0].get('level', IRI_LEVEL):.0f} % interval")
    ax2.axhline(result["iri_m_per_km"], color="tab:blue", linewidth=0.8,
                label=f"whole record {result['iri_m_per_km']:.2f} m/km")
    ax2.set_ylabel("IRI [m/km]")
    ax2.set_xlabel("Distance [m]")
    ax2.legend(fontsize="x-small", loc="upper right")
    return fig


def _segment_bars(ax, starts_m, ends_m, heights) -> None:
    """One bar per segment from ``starts_m`` to ``ends_m`` [m], ``heights`` tall (NaN: none),
    drawn as one PolyCollection with ``Axes.bar``'s look (grey face, dark edge, from 0).

    Decision: ``Axes.bar`` makes one Rectangle artist per segment (~50 on a 1 km record), each
    added, autoscaled and laid out on its own: ~1/4 of the profile figure's time. The
    collection draws the same rectangles in the same colours; only the antialiasing of a few
    edge pixels differs (92 of 530 000 pixels by at most 6/255 on a survey drive's figure).
    """
    from matplotlib.collections import PolyCollection

    h = np.asarray(heights, dtype=float)
    x0, x1 = np.asarray(starts_m, dtype=float), np.asarray(ends_m, dtype=float)
    ok = np.isfinite(h)
    verts = [[(a, 0.0), (a, b), (c, b), (c, 0.0)] for a, b, c in zip(x0[ok], h[ok], x1[ok])]
    bars = PolyCollection(verts, closed=True, facecolors="0.7", edgecolors="0.3", linewidths=0.5)
    bars.sticky_edges.y.append(0.0)   # as bar's: the axis starts at 0, no margin below
    ax.add_collection(bars, autolim=True)
    ax.autoscale_view()


def psd_figure(result: dict, title: str):
    """Welch PSD of the reconstruction on the ISO 8608 chart, with the fitted Gd(n0) line."""
    from roadpipe.applications.plots import iso_chart

    fig = _figure((6.0, 4.6))
    ax = fig.subplots()
    n, g = result["n_cpm"], result["psd_m3"]
    ok = g > 0
    ylim = (float(g[ok].min()) / 30, float(g[ok].max()) * 30) if ok.any() else None
    iso_chart(ax, n_range=(0.01, 10.0), ylim=ylim)
    ax.plot(n[ok], g[ok], color="tab:green", linewidth=1.0, label="reconstruction (Welch)")
    lo, hi = result["band_cpm"]
    nb = np.geomspace(lo, hi, 32)
    ax.plot(nb, displacement_psd(nb, result["gd_n0_m3"]), color="tab:red", linewidth=1.6,
            label=f"fit Gd(n0) = {result['gd_n0_m3']:.3g} m$^3$ (class {result['iso_class']})")
    ax.axvline(ISO_N0_CPM, color="0.5", linewidth=0.5, linestyle=":")
    ax.set_title(title, fontsize="small")
    ax.legend(fontsize="x-small", loc="lower left")
    return fig


def _profile_netcdf(x, z, columns: dict, summary: dict):
    """profile.nc's dataset: the profile.csv columns with units and the summary as provenance."""
    src = summary["source"]
    attrs = io.provenance_attrs(
        "reconstructed_profile",
        {"summary": {k: v for k, v in summary.items() if k not in ("segments_iri_m_per_km",
                                                                  "segment_end_m")}},
        input_file=src["input_file"], input_sha256=src["input_sha256"],
        model_set=summary["model"]["models_dir"], manifest_sha256=summary["model"]["manifest_sha256"],
        model_family=summary["model"]["family"], protocol=summary["protocol"],
        chosen_class=summary["model"]["class"], speed_kmh=summary["speed_kmh"],
        resampling=summary["resampling"] or "none", iso_class=summary["iso_class"],
        gd_n0_m3=summary["gd_n0_m3"], iri_m_per_km=summary["iri_m_per_km"],
    )
    ds = io.profile_dataset(x, z, attrs)
    ds["elevation_m"].attrs.update(long_name="reconstructed road profile elevation",
                                   protocol=summary["protocol"])
    if "elevation_std_m" in columns:
        ds["elevation_std_m"] = ("distance_m", columns["elevation_std_m"])
        ds["elevation_std_m"].attrs.update(units="m", long_name="posterior standard deviation "
                                           "of the elevation (Kalman/RTS smoother)")
    if "speed_kmh" in columns:
        ds["speed_kmh"] = ("distance_m", columns["speed_kmh"])
        ds["speed_kmh"].attrs.update(units="km/h", long_name="speed of the record at each "
                                     "station (resampled with the accelerations)")
    return ds


def write_outputs(out_dir, x, z, result: dict, summary: dict, speed_kmh=None,
                  profile_format: str = "csv", elevation_std=None, figures: bool = True,
                  netcdf: bool = True) -> list[Path]:
    """Write the five files of OUTDIR via :func:`roadpipe.io.atomic_outputs`: all or none
    (``figures=False``: the three data files without profile.png and psd.png — drawing them is
    ~3/4 of a survey drive's time, measured by bench/bench_survey.py; ``netcdf=False``: no
    profile.nc, the h5netcdf write being ~30 % of a survey drive's time without figures).

    ``profile.csv`` has ``distance_m`` (the true travelled distance, ``source["stationing"]``)
    and ``elevation_m``, ``elevation_std_m`` (the posterior standard deviation, Kalman route)
    when given, and ``speed_kmh`` (the record's speed at each station, before any clipping)
    when given; ``profile.nc`` the same as variables. The Kalman route's profile.png draws the
    +-2 sigma band and the per-segment IRI intervals (``summary["segments_iri_interval_m_per_km"]``).

    A rerun into the same OUTDIR replaces the files and removes those of
    :data:`ALL_OUTPUT_FILES` it does not write, and any temporaries a killed run left; a run
    that fails leaves an earlier run's files as they were.
    """
    out_dir = Path(out_dir)
    columns = {"distance_m": x, "elevation_m": z}
    if elevation_std is not None:
        columns["elevation_std_m"] = np.asarray(elevation_std, dtype=float)
    if speed_kmh is not None:
        columns["speed_kmh"] = np.asarray(speed_kmh, dtype=float)
    ds = _profile_netcdf(x, z, columns, summary) if netcdf else None
    if summary["model"]["family"] == "kalman":
        sp, iv = summary["speed"], summary["iri_interval_m_per_km"]
        which = (f"payload {summary['model']['payload_fraction']:.2f} GVW | "
                 f"{sp['min_kmh']:.3g}-{sp['max_kmh']:.3g} km/h")
    elif summary["selection"]["confidence"] is None:  # one model for every class
        sp = summary["speed"]
        which = f"one model for every class | {sp['min_kmh']:.3g}-{sp['max_kmh']:.3g} km/h"
    else:
        which = f"class {summary['model']['class']} network | {summary['speed_kmh']:.3g} km/h"
    title = (f"{summary['protocol']} | {which} | ISO {summary['iso_class']}, "
             f"IRI {summary['iri_m_per_km']:.2f} m/km")
    if summary["model"]["family"] == "kalman":
        title = (f"{summary['protocol']} | {which} | ISO {summary['iso_class']} "
                 f"(p {summary['class_probabilities'][summary['iso_class']]:.2f}), IRI "
                 f"{iv['median']:.2f} [{iv['low']:.2f}, {iv['high']:.2f}] m/km")
    if profile_format not in ("csv", "erd"):
        raise io.InputError(f"--profile-format must be csv or erd, got {profile_format!r}")
    figs = (profile_figure(x, z, result, title, elevation_std,
                           summary.get("segments_iri_interval_m_per_km")),
            psd_figure(result, title)) if figures else ()
    names = ["profile.csv", *(["profile.nc"] if netcdf else []), "summary.json",
             *(["profile.png", "psd.png"] if figures else []),
             *(["profile.erd"] if profile_format == "erd" else [])]
    with io.atomic_outputs([out_dir / name for name in names],
                           replaces=[out_dir / n for n in ALL_OUTPUT_FILES if n not in names]) as tmp:
        tmp = dict(zip(names, tmp))
        io.write_csv_columns(tmp["profile.csv"], columns)
        if netcdf:
            io.write_netcdf(ds, tmp["profile.nc"])
        io.write_json(tmp["summary.json"], summary)
        for fig, name in zip(figs, ("profile.png", "psd.png")):
            save_png(fig, tmp[name])
        if "profile.erd" in tmp:   # the reconstructed profile for ProVAL & co. (speed_kmh stays in the csv)
            from roadpipe.physics import formats

            formats.write_profile_erd(tmp["profile.erd"], x, z,
                                      title=f"roadpipe reconstructed profile | {title}")
    return [out_dir / name for name in names]
