"""fleet.outputs: the segments' table and files, the per-link table, and the HTML map, which a
headless Chromium with the network blocked must draw in the classes' colours (and, as the
negative control, the same page loading Leaflet from folium's CDN must not)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

from roadpipe.fleet import fusion, outputs
from roadpipe.fleet.passes import PassPiece, link_profiles
from roadpipe.fleet.simulate import simulate_network
from roadpipe.io import InputError
from roadpipe.physics import assess

MIX = {"A": 0.25, "B": 0.25, "C": 0.25, "D": 0.25}


def synthetic_fusion(network, seed=1, drop=("L0",)):
    """{link id: LinkFusion} whose fused profile is the link's true profile (its 100 m IRI
    exact, interval +-10 %, 3 passes), every link but ``drop``."""
    links = {}
    for lid, p in link_profiles(network, seed=seed, class_mix=MIX).items():
        if lid in drop:
            continue
        iri = fusion.segment_iri(p.elevation_m, p.dx_m, 100.0)
        k = np.arange(iri.size)
        seg = fusion.SegmentIRI(100.0, k * 100.0, (k + 1) * 100.0, iri, iri / 1.1, iri * 1.1,
                                np.full(iri.size, 3), 0.9)
        links[lid] = fusion.LinkFusion(lid, p.station_m, p.elevation_m, {100.0: seg}, {}, [], 0.03)
    return links


@pytest.fixture(scope="module")
def small():
    net = simulate_network(rows=3, cols=3, spacing_m=400, seed=1)
    fused = synthetic_fusion(net)
    gdf = outputs.segments_frame(net, fused, last_pass={"L1": "2026-12-01"},
                                 trend_per_year={"L2": 0.05})
    return net, fused, gdf


def test_segments_frame_rows_geometry_and_columns(small):
    net, fused, gdf = small
    assert list(gdf.columns) == [*outputs.SEGMENT_COLUMNS, "geometry"]
    assert gdf.crs.to_epsg() == 4326
    for lid, link in net.links.items():
        g = gdf[gdf.link_id == lid]
        # the segments tile the link: 0 .. its length, 100 m each but the last
        assert g.start_m.iloc[0] == 0 and g.end_m.iloc[-1] == pytest.approx(link.length_m)
        assert np.allclose(g.start_m.iloc[1:].to_numpy(), g.end_m.iloc[:-1].to_numpy())
        assert len(g) == int(np.ceil(link.length_m / 100 - 1e-9))
    # each geometry is its piece of the link: its length in local metres is end - start
    local = gdf.to_crs(net.crs)
    assert np.allclose(local.length, gdf.end_m - gdf.start_m, atol=0.05)
    # the first segment starts at the link's first vertex
    x, y = net.links["L3"].geometry.coords[0]
    lat, lon = net.to_wgs84(x, y)
    first = gdf[gdf.link_id == "L3"].geometry.iloc[0].coords[0]
    assert first == pytest.approx((float(lon), float(lat)), abs=1e-9)
    # a link without a fusion: no IRI, no class, no passes
    l0 = gdf[gdf.link_id == "L0"]
    assert l0.iri_m_per_km.isna().all() and (l0.iri_class == "").all() and (l0.passes == 0).all()
    assert (gdf[gdf.link_id == "L1"].last_pass == "2026-12-01").all()
    assert (gdf[gdf.link_id != "L1"].last_pass == "").all()
    assert (gdf[gdf.link_id == "L2"].trend_per_year == 0.05).all()
    assert gdf[gdf.link_id != "L2"].trend_per_year.isna().all()
    fin = gdf.iri_m_per_km.notna()
    assert fin.sum() > 20 and (gdf.iri_low[fin] < gdf.iri_m_per_km[fin]).all()
    assert (gdf.iri_class[~fin] == "").all() and (gdf.passes[~fin] == 0).all()


def test_class_is_the_surveys_iso_class_of_the_fused_profile(small):
    net, fused, gdf = small
    lf = fused["L4"]
    g = gdf[gdf.link_id == "L4"]
    for _, r in g.iterrows():
        sel = (lf.grid_m >= r.start_m - 1e-9) & (lf.grid_m < r.end_m - 1e-9)
        if np.isfinite(r.iri_m_per_km) and sel.sum() >= 256:
            want = assess.classify_profiles(lf.elevation_m[sel][None, :], 0.25)[0]["iso_class"]
            assert r.iri_class == want
    assert set(gdf.iri_class) - {""} <= set("ABCDEFGH")
    # the classes are the drawn ones where the road is of one class: most segments of each link
    # fall in its drawn class or a neighbour
    drawn = {lid: p.iso_class for lid, p in link_profiles(net, seed=1, class_mix=MIX).items()}
    cls = gdf[gdf.iri_class != ""]
    near = [abs(ord(c) - ord(drawn[lid])) <= 1 for lid, c in zip(cls.link_id, cls.iri_class)]
    assert np.mean(near) >= 0.9


def test_segments_frame_of_a_real_fusion():
    net = simulate_network(rows=2, cols=3, spacing_m=400, seed=2)
    prof = link_profiles(net, seed=2, class_mix=MIX)
    rng = np.random.default_rng(0)
    pieces = {}
    for lid, p in prof.items():
        pieces[lid] = []
        for q in range(3):
            s = np.arange(0, p.length_m, 0.25) + rng.uniform(0, 0.25)
            z = p.at(s) * (1 + 0.03 * rng.standard_normal()) + 2e-4 * rng.standard_normal(s.size)
            pieces[lid].append(PassPiece(lid, 1, s, z, f"{lid}-{q}", f"v{q}"))
    nf = fusion.fuse_network(pieces, {lid: net.links[lid].length_m for lid in pieces})
    gdf = outputs.segments_frame(net, nf)
    ok = gdf.iri_m_per_km.notna()
    assert ok.sum() >= 0.5 * len(gdf)
    assert (gdf.passes[ok] == 3).all() and (gdf.iri_class[ok] != "").all()
    low, iri, high = (gdf[c][ok] for c in ("iri_low", "iri_m_per_km", "iri_high"))
    assert ((low < iri) & (iri < high)).all()


def test_segments_frame_refusals(small):
    net, fused, _ = small
    with pytest.raises(InputError, match="no 10 m segments"):
        outputs.segments_frame(net, fused, segment_m=10.0)
    with pytest.raises(InputError, match="not in the network"):
        outputs.segments_frame(net, {"X9": fused["L1"]})
    with pytest.raises(InputError, match="5 segments but 2 values"):
        outputs.segments_frame(net, fused, trend_per_year={"L1": [0.1, 0.2]})
    with pytest.raises(InputError, match="must be"):
        outputs.segments_frame(net, fused, last_pass="2026-12-01")
    with pytest.raises(InputError, match="not in the network"):
        outputs.segment_geometries(net, "X9", [0.0], [100.0])


@pytest.mark.parametrize("suffix", [".gpkg", ".geojson"])
def test_write_segments_round_trip_atomic(small, tmp_path, suffix):
    import geopandas as gpd

    _, _, gdf = small
    path = tmp_path / f"segments{suffix}"
    path.write_text("old")                   # replaced whole, not appended to
    assert outputs.write_segments(gdf, path) == path
    back = gpd.read_file(path)
    assert len(back) == len(gdf) and set(outputs.SEGMENT_COLUMNS) <= set(back.columns)
    assert np.allclose(back.iri_m_per_km, gdf.iri_m_per_km, equal_nan=True)
    assert list(back.iri_class.fillna("")) == list(gdf.iri_class)
    assert list(back.last_pass.fillna("")) == list(gdf.last_pass)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]     # no temporary left
    with pytest.raises(InputError, match="unknown segments format"):
        outputs.write_segments(gdf, tmp_path / "segments.shp")


def test_link_table(small, tmp_path):
    net, _, gdf = small
    t = outputs.link_table(gdf)
    assert list(t.link_id) == list(net.links)
    assert np.allclose(t.length_m, [l.length_m for l in net.links.values()])
    shares = t[[f"share_{c}" for c in "ABCDEFGH"] + ["share_none"]].sum(axis=1)
    assert np.allclose(shares, 1.0)
    g = gdf[(gdf.link_id == "L1") & gdf.iri_m_per_km.notna()]
    w = g.end_m - g.start_m
    assert t.set_index("link_id").loc["L1", "iri_m_per_km"] == pytest.approx(
        float((g.iri_m_per_km * w).sum() / w.sum()))
    assert t.set_index("link_id").loc["L0"].pipe(lambda r: np.isnan(r.iri_m_per_km)
                                                  and r.share_none == 1 and r.passes == 0)
    path = outputs.write_link_table(t, tmp_path / "links.csv")
    back = pd.read_csv(path)
    assert list(back.columns) == list(t.columns) and len(back) == len(t)


def test_map_is_self_contained(small, tmp_path):
    _, _, gdf = small
    path = outputs.write_map(gdf, tmp_path / "map.html")
    text = path.read_text()
    # nothing fetched: no script or stylesheet from anywhere
    assert not re.search(r"<script[^>]+src=", text)
    assert not re.search(r"<link[^>]+stylesheet", text)
    assert "L.version" in text or 'version="1.9.3"' in text         # Leaflet itself, inline
    assert text.count('"type": "Feature"') + text.count('"type":"Feature"') >= len(gdf)
    assert "roadpipe-legend" in text and "IRI [m/km]" in text
    with pytest.raises(InputError, match="no segments"):
        outputs.write_map(gdf.iloc[:0], tmp_path / "empty.html")
    tiled = outputs.write_map(gdf, tmp_path / "tiled.html", tiles="OpenStreetMap").read_text()
    assert "tile.openstreetmap.org" in tiled


# ------------------------------------------------------------------ the map in a browser
def _chromium():
    for name in ("chromium", "chromium-browser"):
        if shutil.which(name):
            return shutil.which(name)
    return None


def screenshot(html_path, png_path, profile_dir, timeout_s=120):
    """Headless Chromium's screenshot of ``html_path`` at 1000 x 800 with the network blocked
    (every request goes to a proxy at 127.0.0.1:9, where nothing listens)."""
    cmd = [_chromium(), "--headless", "--disable-gpu", "--no-sandbox", "--no-first-run",
           "--disable-extensions", "--disable-background-networking", "--disable-component-update",
           "--proxy-server=127.0.0.1:9", "--proxy-bypass-list=<-loopback>",
           f"--user-data-dir={profile_dir}", "--hide-scrollbars", "--window-size=1000,800",
           f"--screenshot={png_path}", html_path.resolve().as_uri()]
    env = dict(os.environ, DBUS_SESSION_BUS_ADDRESS="disabled:")
    subprocess.run(cmd, check=True, capture_output=True, timeout=timeout_s, env=env)
    from PIL import Image
    return np.asarray(Image.open(png_path).convert("RGB")).astype(int)


def colour_pixels(img, hex_colour, tol=12) -> int:
    """Pixels within ``tol`` per channel of ``hex_colour``."""
    rgb = np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(img - rgb).max(axis=2) <= tol).sum())


@pytest.mark.skipif(_chromium() is None, reason="no chromium on PATH (tests/setup_chromium.sh "
                    "installs it as root with apt-get; `make test` runs it)")
def test_map_draws_offline_in_headless_chromium(small, tmp_path):
    _, _, gdf = small
    path = outputs.write_map(gdf, tmp_path / "map.html")
    img = screenshot(path, tmp_path / "map.png", tmp_path / "profile")
    assert img.shape == (800, 1000, 3)
    counts = gdf.iri_class.value_counts()
    assert len(counts) >= 4                            # A..D and unclassified at least
    got = {c: colour_pixels(img, outputs.CLASS_COLOURS[c]) for c in counts.index}
    for c, n in counts.items():
        # a 100 m segment is ~20 px long at this zoom and 4 px wide; the legend's swatch 72 px
        assert got[c] >= max(300, 30 * n), (c, n, got)
    unused = [c for c in "EFG" if c not in counts.index]    # H is black, as the text is
    assert all(colour_pixels(img, outputs.CLASS_COLOURS[c]) < 50 for c in unused), got

    # negative control: the same page loading Leaflet from folium's CDN, as folium writes it by
    # default, draws no line with the network blocked (the legend is plain HTML: its swatches)
    text = path.read_text()
    js = text.index("<script>", text.index("<head>"))
    end = text.index("</script>", js) + len("</script>")
    assert "L.version" in text[js:end] or "1.9.3" in text[js:end]
    cdn = text[:js] + ('<script src="https://cdn.jsdelivr.net/npm/leaflet@1.9.3/dist/leaflet.js">'
                       '</script>') + text[end:]
    (tmp_path / "cdn.html").write_text(cdn)
    ctl = screenshot(tmp_path / "cdn.html", tmp_path / "cdn.png", tmp_path / "profile2")
    for c in counts.index:
        if c:
            assert colour_pixels(ctl, outputs.CLASS_COLOURS[c]) < 150, c


@pytest.mark.skipif(_chromium() is None, reason="no chromium on PATH (tests/setup_chromium.sh "
                    "installs it as root with apt-get; `make test` runs it)")
def test_map_popup_shows_the_segment(small, tmp_path):
    _, _, gdf = small
    text = outputs.write_map(gdf, tmp_path / "map.html").read_text()
    layer = re.search(r"(geo_json_[0-9a-f]+)\.addTo", text).group(1)
    k = int(np.flatnonzero(gdf.iri_m_per_km.notna().to_numpy())[3])
    # a click on the segment (the popup is bound on the layer, opened by its child's click)
    opener = (f"<script>var s = {layer}.getLayers()[{k}];"
              f"s.fire('click', {{latlng: s.getCenter()}}, true);</script>")
    at = text.rindex("</html>")
    (tmp_path / "popup.html").write_text(text[:at] + opener + text[at:])
    cmd = [_chromium(), "--headless", "--disable-gpu", "--no-sandbox", "--no-first-run",
           "--proxy-server=127.0.0.1:9", f"--user-data-dir={tmp_path / 'profile'}",
           "--window-size=1000,800", "--dump-dom", (tmp_path / "popup.html").as_uri()]
    dom = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, DBUS_SESSION_BUS_ADDRESS="disabled:")).stdout
    assert 'class="leaflet-popup-content"' in dom, "no popup opened"
    popup = dom[dom.index('class="leaflet-popup-content"'):]
    popup = popup[:popup.index('class="leaflet-popup-tip')]
    r = gdf.iloc[k]
    for want in (r.link_id, f"{r.iri_m_per_km:.2f}", f"{r.iri_low:.2f}-{r.iri_high:.2f}",
                 r.iri_class, "IRI [m/km]", "passes"):
        assert want in popup, (want, popup[:500])
