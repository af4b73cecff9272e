"""The fleet map's outputs for a road manager: per-segment GeoPackage/GeoJSON, a per-link CSV and
an interactive HTML map that draws without network access.

* :func:`segment_geometries` — each segment's piece of its link's line string, in WGS84.
* :func:`segments_frame` — one row per segment of every link: fused IRI [m/km] with its
  interval, ISO 8608 class, passes, last pass, trend; a GeoDataFrame in WGS84.
* :func:`write_segments` — that frame as ``.gpkg`` or ``.geojson``, atomically.
* :func:`link_table` / :func:`write_link_table` — per link: length, passes, length-weighted
  IRI, share of its length per class; the CSV, atomically.
* :func:`write_map` — a self-contained HTML map (folium/Leaflet) coloured by class, a popup
  per segment, a legend; tiles off by default.

The class
---------
A segment's class is the one the survey gives its segments (``segments.csv``'s ``iso_class``):
the ISO 8608 class of the segment's profile, a fixed-slope fit of Gd(n0) to its Welch PSD
(:func:`roadpipe.physics.assess.classify_profiles`, band 0.05-1 cycles/m, 256-point segments),
here of the link's *fused* profile over the segment. It is empty where the fused profile does
not cover the whole segment or the segment has no fused IRI. roadpipe has no classification of
IRI values by thresholds, and this module does not invent one. The fused profile's amplitude is
a few per cent low (fusion's docstring, "Shrinkage": -3 % in 100 m IRI at 20 passes), which
moves Gd(n0) by about -6 % against class bounds a factor 4 apart.

Offline map
-----------
folium loads Leaflet (and jQuery, Bootstrap, Font Awesome, awesome-markers) from a CDN. The map
written here loads nothing: its ``default_js``/``default_css`` are emptied and Leaflet 1.9.3
(the version folium 0.20 asks for) is inlined from the dependency XStatic-Leaflet, which ships
Leaflet's JS and CSS as Python package data (neither folium nor branca ships a copy, and a
system package would not come with ``pip install``). The segments are one GeoJSON layer drawn on
a canvas renderer (fast for thousands of lines); the popups and the legend are plain Leaflet and
HTML. Only a tile layer, if asked for (``tiles=``), needs the network.
"""

from __future__ import annotations

import datetime as _dt
import html
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import shapely
from shapely.ops import substring

from roadpipe.fleet.network import DRIVERS, Network
from roadpipe.io import TEMP_PREFIX, InputError, atomic_path
from roadpipe.physics import assess
from roadpipe.physics.road import ISO_CLASSES

#: Colour of each ISO 8608 class on the map (A smoothest, green, to H, black); "" is a segment
#: with no class (no fused IRI or profile over the whole segment).
CLASS_COLOURS = {"A": "#1a9641", "B": "#a6d96a", "C": "#ffd700", "D": "#fd8d3c",
                 "E": "#e31a1c", "F": "#99000d", "G": "#7a0177", "H": "#000000", "": "#9e9e9e"}

#: Columns of :func:`segments_frame` (besides ``geometry``).
SEGMENT_COLUMNS = ("link_id", "segment", "start_m", "end_m", "iri_m_per_km", "iri_low",
                   "iri_high", "iri_class", "passes", "last_pass", "trend_per_year")

#: Leaflet's version inlined into the map (the one folium 0.20 loads from its CDN).
LEAFLET_VERSION = "1.9.3"


def _links_fused(fused) -> dict:
    links = getattr(fused, "links", fused)
    if not isinstance(links, dict):
        raise InputError("outputs: fused must be a NetworkFusion or {link id: LinkFusion}")
    return links


def segment_geometries(network: Network, link_id: str, start_m, end_m) -> list:
    """The pieces ``[start_m[k], end_m[k]]`` [m] (stations from the link's first vertex,
    clipped to its length) of link ``link_id``'s line string, in WGS84 (lon, lat) [deg]."""
    if link_id not in network.links:
        raise InputError(f"outputs: link {link_id!r} is not in the network")
    geom = network.links[link_id].geometry
    L = geom.length
    local = [substring(geom, min(float(a), L), min(float(b), L)) for a, b in zip(start_m, end_m)]
    return _to_wgs84(network, local)


def _to_wgs84(network: Network, geoms) -> list:
    def fwd(xy):
        lat, lon = network.to_wgs84(xy[:, 0], xy[:, 1])
        return np.column_stack([lon, lat])
    return list(shapely.transform(np.asarray(geoms, dtype=object), fwd))


def _classes(grid_m, elevation_m, starts, ends, ok, band_cpm, nperseg) -> list[str]:
    """ISO 8608 class of the fused profile over each segment with ``ok`` (survey's way: one
    Welch call per group of equal-length segments); "" where not wholly covered."""
    grid, z = np.asarray(grid_m, float), np.asarray(elevation_m, float)
    out, segs = [""] * len(starts), {}
    for k, (a, b) in enumerate(zip(starts, ends)):
        if not ok[k]:
            continue
        seg = z[(grid >= a - 1e-9) & (grid < b - 1e-9)]
        if seg.size >= 8 and np.isfinite(seg).all():
            segs.setdefault(seg.size, []).append((k, seg))
    dx = float(np.median(np.diff(grid))) if grid.size > 1 else 1.0
    for m, items in segs.items():
        try:
            got = assess.classify_profiles(np.stack([s for _, s in items]), dx,
                                           band_cpm=band_cpm, nperseg=min(nperseg, m))
        except ValueError:     # no PSD line in the band at this length: left unclassified
            continue
        for (k, _), cls in zip(items, got):
            out[k] = cls["iso_class"]
    return out


def _per_segment(value, link_id, n, default):
    if value is not None and not isinstance(value, dict):
        raise InputError(f"outputs: last_pass / trend_per_year must be {{link id: value}}, "
                         f"got {type(value).__name__}")
    v = (value or {}).get(link_id, default)
    if isinstance(v, (list, tuple, np.ndarray, pd.Series)):
        if len(v) != n:
            raise InputError(f"outputs: link {link_id!r} has {n} segments but {len(v)} values")
        return list(v)
    return [v] * n


def _date_text(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)) or v is pd.NaT:
        return ""
    if isinstance(v, (_dt.datetime, pd.Timestamp)):
        return pd.Timestamp(v).date().isoformat()
    if isinstance(v, _dt.date):
        return v.isoformat()
    return str(v)


def segments_frame(network: Network, fused, segment_m: float = 100.0, last_pass=None,
                   trend_per_year=None, band_cpm=assess.DEFAULT_FIT_BAND_CPM,
                   nperseg: int = 256):
    """One row per ``segment_m`` [m] segment of every link of ``network``, in WGS84.

    Parameters
    ----------
    network : Network
        The links (their order is the rows').
    fused : NetworkFusion or dict
        :func:`roadpipe.fleet.fusion.fuse_network`'s result, or {link id:
        :class:`~roadpipe.fleet.fusion.LinkFusion`}. A link without one has rows with no IRI
        (NaN), no class, 0 passes: the map shows the road nobody drove.
    segment_m : float
        One of the segment lengths the fusion reported on [m].
    last_pass : dict, optional
        {link id: date (or ISO text), or a sequence of one per segment}: the date of the last
        pass; the column is the ISO date text, empty where not given.
    trend_per_year : dict, optional
        {link id: trend, or a sequence of one per segment} [m/km per year]; NaN where not given.
    band_cpm, nperseg
        The class's Gd(n0) fit band [cycles/m] and Welch segment [samples], as the survey's.

    Returns
    -------
    geopandas.GeoDataFrame
        Columns :data:`SEGMENT_COLUMNS`: ``start_m``/``end_m`` [m] along the link (the last
        segment ends at the link's end), ``iri_m_per_km`` and its interval ``iri_low``/
        ``iri_high`` [m/km] (the fusion's level, 90 % by default; NaN on the link's last,
        shorter segment, which the fusion does not report), ``iri_class`` (ISO 8608 letter or
        ""; module docstring), ``passes`` covering the segment wholly, ``last_pass``,
        ``trend_per_year`` [m/km/yr]; geometry the segment's piece of the link (EPSG:4326).
    """
    import geopandas as gpd   # noqa: PLC0415 -- heavy; only the writers need it

    if not segment_m > 0:
        raise InputError(f"outputs: segment_m must be > 0, got {segment_m!r}")
    links = _links_fused(fused)
    unknown = sorted(set(links) - set(network.links))
    if unknown:
        raise InputError(f"outputs: fused links not in the network: {', '.join(unknown[:5])}")
    cols = {c: [] for c in SEGMENT_COLUMNS}
    geoms = []
    for link_id, link in network.links.items():
        L = link.length_m
        lf = links.get(link_id)
        if lf is not None:
            if float(segment_m) not in lf.segments:
                raise InputError(f"outputs: link {link_id!r} has no {segment_m:g} m segments "
                                 f"(it has {sorted(lf.segments)})")
            s = lf.segments[float(segment_m)]
            keep = np.asarray(s.start_m) < L - 1e-6
            starts = np.asarray(s.start_m, float)[keep]
            ends = np.minimum(np.asarray(s.end_m, float)[keep], L)
            iri = np.asarray(s.iri_m_per_km, float)[keep]
            low, high = np.asarray(s.lower, float)[keep], np.asarray(s.upper, float)[keep]
            passes = np.asarray(s.passes, int)[keep]
            classes = _classes(lf.grid_m, lf.elevation_m, starts, ends, np.isfinite(iri),
                               band_cpm, nperseg)
        else:
            starts = ends = iri = low = high = np.zeros(0)
            passes, classes = np.zeros(0, int), []
        # the rest of the link (all of it without a fusion; the fusion reports whole segments
        # only, so its last, shorter one): no IRI, no class, no pass over it wholly
        n_all = max(1, int(math.ceil(L / segment_m - 1e-9)))
        if starts.size < n_all:
            extra = np.arange(starts.size, n_all) * float(segment_m)
            nan = np.full(extra.size, np.nan)
            starts = np.concatenate([starts, extra])
            ends = np.concatenate([ends, np.minimum(extra + segment_m, L)])
            iri, low, high = (np.concatenate([a, nan]) for a in (iri, low, high))
            passes = np.concatenate([passes, np.zeros(extra.size, int)])
            classes = list(classes) + [""] * extra.size
        n = starts.size
        cols["link_id"] += [link_id] * n
        cols["segment"] += list(range(n))
        cols["start_m"] += list(starts)
        cols["end_m"] += list(ends)
        cols["iri_m_per_km"] += list(iri)
        cols["iri_low"] += list(low)
        cols["iri_high"] += list(high)
        cols["iri_class"] += classes
        cols["passes"] += [int(p) for p in passes]
        cols["last_pass"] += [_date_text(v) for v in _per_segment(last_pass, link_id, n, None)]
        cols["trend_per_year"] += [float(v) for v in
                                   _per_segment(trend_per_year, link_id, n, np.nan)]
        geoms += segment_geometries(network, link_id, starts, ends)
    frame = pd.DataFrame(cols)
    frame["segment"] = frame["segment"].astype(int)
    frame["passes"] = frame["passes"].astype(int)
    return gpd.GeoDataFrame(frame, geometry=geoms, crs="EPSG:4326")


def write_segments(gdf, path) -> Path:
    """Write :func:`segments_frame`'s frame to ``path`` (``.gpkg``, ``.geojson`` or ``.json``)
    atomically (a temporary file beside it, renamed over it); returns the path. Dates are ISO
    text, NaN an empty (null) field."""
    import pyogrio   # noqa: PLC0415 -- see segments_frame

    path = Path(path)
    driver = DRIVERS.get(path.suffix.lower())
    if driver is None:
        raise InputError(f"{path}: unknown segments format (use one of {sorted(DRIVERS)})")
    path.parent.mkdir(parents=True, exist_ok=True)
    # GDAL wants the format's own suffix and no file there yet: a fresh name in a private dir
    tmpdir = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{path.name}.", dir=path.parent))
    try:
        tmp = tmpdir / path.name
        pyogrio.write_dataframe(gdf, tmp, driver=driver, layer="segments")
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    finally:
        for p in tmpdir.iterdir():
            p.unlink()
        tmpdir.rmdir()
    return path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def link_table(gdf) -> pd.DataFrame:
    """Per link of :func:`segments_frame`'s frame (in its order): ``length_m`` [m],
    ``segments``, ``surveyed_m`` [m] (length with a fused IRI), ``passes`` (the most passes
    over any of its segments), ``iri_m_per_km`` (length-weighted mean of its segments' IRI
    [m/km], NaN if none), ``last_pass`` (the latest), and ``share_A`` .. ``share_H``,
    ``share_none``: fraction of its length in each class (none: unclassified)."""
    rows = []
    for link_id, g in gdf.groupby("link_id", sort=False):
        length = (g["end_m"] - g["start_m"]).to_numpy(float)
        iri = g["iri_m_per_km"].to_numpy(float)
        ok = np.isfinite(iri)
        total = float(length.sum())
        row = {"link_id": link_id, "length_m": total, "segments": len(g),
               "surveyed_m": float(length[ok].sum()), "passes": int(g["passes"].max()),
               "iri_m_per_km": (float(np.sum(iri[ok] * length[ok]) / length[ok].sum())
                                if ok.any() and length[ok].sum() > 0 else float("nan")),
               "last_pass": max((v for v in g["last_pass"] if v), default="")}
        cls = g["iri_class"].to_numpy(object)
        for c in ISO_CLASSES:
            row[f"share_{c}"] = float(length[cls == c].sum() / total) if total > 0 else 0.0
        row["share_none"] = float(length[cls == ""].sum() / total) if total > 0 else 0.0
        rows.append(row)
    return pd.DataFrame(rows)


def write_link_table(table: pd.DataFrame, path) -> Path:
    """:func:`link_table`'s table as a CSV at ``path``, atomically; returns the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        table.to_csv(tmp, index=False, float_format="%.6g")
    return path


def _leaflet_assets() -> tuple[str, str]:
    """Leaflet's minified JS and its CSS from XStatic-Leaflet (the JS without its source-map
    comment: the map file is not inlined, and a page opened offline would ask for it)."""
    import xstatic.pkg.leaflet as xleaflet

    if xleaflet.VERSION != LEAFLET_VERSION:
        raise ImportError(f"XStatic-Leaflet {xleaflet.VERSION} installed; the map needs "
                          f"Leaflet {LEAFLET_VERSION} (pyproject.toml pins it)")
    data = Path(xleaflet.BASE_DIR)
    js = (data / "leaflet.js").read_text(encoding="utf-8")
    js = "\n".join(line for line in js.splitlines() if not line.startswith("//# sourceMappingURL"))
    return js, (data / "leaflet.css").read_text(encoding="utf-8")


def _fmt(v, digits=2) -> str:
    return "" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def _legend_html(counts: dict) -> str:
    items = "".join(
        f'<div><span style="display:inline-block;width:18px;height:4px;vertical-align:middle;'
        f'margin-right:6px;background:{CLASS_COLOURS[c]}"></span>'
        f'{"class " + c if c else "no class / no data"} ({n})</div>'
        for c, n in counts.items())
    return ('<div id="roadpipe-legend" style="position:fixed;top:10px;right:10px;z-index:1000;'
            'background:rgba(255,255,255,0.9);padding:6px 10px;border:1px solid #999;'
            'font:12px sans-serif"><b>ISO 8608 class (segments)</b>' + items + '</div>')


def _FitBounds(bounds):
    """The map fitted to ``bounds`` [[lat, lon] south-west, north-east] at once: folium's
    fit_bounds animates the zoom from its start zoom, and a page looked at (or screenshot)
    during the animation shows the canvas scaled and blurred."""
    from branca.element import MacroElement   # noqa: PLC0415 -- see write_map
    from jinja2 import Template   # noqa: PLC0415

    el = MacroElement()
    el._name = "FitBoundsNow"
    el._template = Template(
        "{% macro script(this, kwargs) %}"
        "{{ this._parent.get_name() }}.fitBounds(" + json.dumps(bounds) +
        ", {animate: false, padding: [10, 10]});"
        "{% endmacro %}")
    return el


def write_map(gdf, path, tiles=None, title: str = "Road condition", weight: float = 4.0,
              digits: int = 6) -> Path:
    """Write :func:`segments_frame`'s frame as a self-contained interactive HTML map, atomically.

    Parameters
    ----------
    gdf : geopandas.GeoDataFrame
        The segments (EPSG:4326, or any CRS: reprojected).
    path : path
        The ``.html`` file.
    tiles : str, optional
        A folium tile layer (e.g. ``"OpenStreetMap"``); default none: the lines on a blank
        background, which draw with no network at all (module docstring, "Offline map").
    title : str
        The page's title.
    weight : float
        Line width [px].
    digits : int
        Decimals of the coordinates in the page [deg] (6: 0.1 m).

    Each segment is a line coloured by its class (:data:`CLASS_COLOURS`), with a popup: link,
    segment and its stations [m], IRI [m/km] and its interval, class, passes, last pass, trend;
    a legend lists the classes present and their segment counts. Returns the path.
    """
    import folium   # noqa: PLC0415 -- only the map needs it
    from branca.element import Element   # noqa: PLC0415

    path = Path(path)
    if gdf is None or len(gdf) == 0:
        raise InputError(f"{path}: no segments to map")
    if gdf.crs is not None and gdf.crs.to_epsg() != 4326:
        gdf = gdf.to_crs("EPSG:4326")
    geoms = shapely.set_precision(np.asarray(gdf.geometry.values, dtype=object), 10.0 ** -digits)
    features = []
    for k, (g, r) in enumerate(zip(geoms, gdf.itertuples(index=False))):
        cls = r.iri_class or ""
        iv = (f"{_fmt(r.iri_low)}-{_fmt(r.iri_high)}" if np.isfinite(r.iri_low) else "")
        features.append({"type": "Feature", "id": k, "geometry": shapely.geometry.mapping(g),
                         "properties": {
                             "link": str(r.link_id),
                             "segment": f"{r.segment} ({r.start_m:.0f}-{r.end_m:.0f} m)",
                             "iri": _fmt(r.iri_m_per_km), "interval": iv,
                             "iri_class": cls, "passes": int(r.passes),
                             "last_pass": r.last_pass or "",
                             "trend": _fmt(r.trend_per_year, 3), "colour": CLASS_COLOURS.get(
                                 cls, CLASS_COLOURS[""])}})
    b = gdf.total_bounds     # minx, miny, maxx, maxy
    m = folium.Map(location=[(b[1] + b[3]) / 2, (b[0] + b[2]) / 2], tiles=tiles,
                   prefer_canvas=True, control_scale=True, zoom_snap=0.1)
    m.default_js, m.default_css = [], []     # nothing from a CDN: Leaflet is inlined below
    js, css = _leaflet_assets()
    root = m.get_root()
    root.header.add_child(Element(f"<style>{css}</style>"), name="leaflet_css", index=0)
    root.header.add_child(Element(f"<script>{js}</script>"), name="leaflet_js", index=0)
    root.header.add_child(Element(f"<title>{html.escape(title)}</title>"), name="title")
    layer = folium.GeoJson(
        {"type": "FeatureCollection", "features": features}, name="segments",
        style_function=lambda f: {"color": f["properties"]["colour"], "weight": weight,
                                  "opacity": 1.0},
        highlight_function=None, embed=True, zoom_on_click=False,
        popup=folium.GeoJsonPopup(
            fields=["link", "segment", "iri", "interval", "iri_class", "passes", "last_pass",
                    "trend"],
            aliases=["link", "segment", "IRI [m/km]", "90 % interval [m/km]", "ISO class",
                     "passes", "last pass", "trend [m/km/yr]"], localize=False, labels=True))
    layer.add_to(m)
    _FitBounds([[b[1], b[0]], [b[3], b[2]]]).add_to(m)
    counts = {c: int((gdf["iri_class"].fillna("") == c).sum()) for c in [*ISO_CLASSES, ""]}
    root.html.add_child(Element(_legend_html({c: n for c, n in counts.items() if n})))
    text = root.render()
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path
