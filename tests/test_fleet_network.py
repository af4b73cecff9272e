"""The fleet's road network: read from GeoJSON/GeoPackage (lengths in metres checked against
pyproj's geodesic), bad files refused in one line, the simulated network's size, and links
built from the drives' own tracks."""
import json

import numpy as np
import pyogrio
import geopandas as gpd
import pytest
from pyproj import Geod
from shapely.geometry import LineString, Point

from roadpipe.fleet import network as fnet
from roadpipe.fleet import simulate
from roadpipe.io import InputError

GEOD = Geod(ellps="WGS84")
# a T junction near Pretoria: a main road west-east in two links, a side road north from the
# middle node, and a two-part multi-line string (a road with a gap) to the south
LON0, LAT0 = 28.20, -25.75
FEATURES = [
    ("west", [(LON0 - 0.010, LAT0), (LON0 - 0.005, LAT0 + 0.0005), (LON0, LAT0)]),
    ("east", [(LON0, LAT0), (LON0 + 0.012, LAT0)]),
    ("north", [(LON0, LAT0), (LON0 + 0.001, LAT0 + 0.008)]),
]
MULTI = ("south", [[(LON0 + 0.012, LAT0), (LON0 + 0.012, LAT0 - 0.004)],
                   [(LON0 + 0.012, LAT0 - 0.005), (LON0 + 0.012, LAT0 - 0.009)]])


def _geojson(path, features, multi=None):
    feats = [{"type": "Feature", "properties": {"id": i, "name": f"road {i}"},
              "geometry": {"type": "LineString", "coordinates": c}} for i, c in features]
    if multi:
        feats.append({"type": "Feature", "properties": {"id": multi[0], "name": "gap"},
                      "geometry": {"type": "MultiLineString", "coordinates": multi[1]}})
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return path


def _geodesic_length(coords):
    lon, lat = zip(*coords)
    return GEOD.line_length(lon, lat)


def test_geojson_network_read_in_metres_with_its_junction(tmp_path):
    net = fnet.read_network(_geojson(tmp_path / "roads.geojson", FEATURES, MULTI))
    assert list(net.links) == ["west", "east", "north", "south.0", "south.1"]
    for i, coords in FEATURES + [("south.0", MULTI[1][0]), ("south.1", MULTI[1][1])]:
        # the local projection keeps lengths: within 1e-5 of the ellipsoid's geodesic
        assert net.links[i].length_m == pytest.approx(_geodesic_length(coords), rel=1e-5)
    mid = net.links["west"].to_node
    assert net.links["east"].from_node == mid and net.links["north"].from_node == mid
    assert net.junctions == [mid]
    assert net.links["south.0"].from_node == net.links["east"].to_node   # shared end point
    assert net.links["south.0"].to_node != net.links["south.1"].from_node   # the gap stays
    # WGS84 in and out agree
    lat, lon = net.to_wgs84(*net.to_local([LAT0], [LON0]))
    assert lat[0] == pytest.approx(LAT0, abs=1e-9) and lon[0] == pytest.approx(LON0, abs=1e-9)


def test_network_written_and_read_back_as_geopackage_and_geojson(tmp_path):
    net = simulate.simulate_network(rows=3, cols=3, spacing_m=400.0, seed=3)
    for name in ("net.gpkg", "net.geojson"):
        back = fnet.read_network(fnet.write_network(net, tmp_path / name))
        assert list(back.links) == list(net.links)
        got = np.array([l.length_m for l in back.links.values()])
        want = np.array([l.length_m for l in net.links.values()])
        np.testing.assert_allclose(got, want, atol=0.01)   # metres, other origin
        assert len(back.junctions) == len(net.junctions)


def _one_line(path, match, **kw):
    with pytest.raises(InputError, match=match) as info:
        fnet.read_network(path, **kw)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg
    return msg


def test_bad_network_files_refused_in_one_line(tmp_path):
    _one_line(tmp_path / "missing.geojson", "no such file")
    junk = tmp_path / "junk.geojson"
    junk.write_text("this is not GeoJSON {")
    _one_line(junk, "not a readable vector file")
    table = tmp_path / "table.csv"
    table.write_text("id,length\na,100\n")
    _one_line(table, "no line strings")
    pts = tmp_path / "points.geojson"
    point = {"type": "Point", "coordinates": [28, -25]}
    pts.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": point}]}))
    _one_line(pts, "no line strings")
    mixed = _geojson(tmp_path / "mixed.geojson", FEATURES)
    doc = json.loads(mixed.read_text())
    doc["features"].append({"type": "Feature", "properties": {"id": "p"},
                            "geometry": {"type": "Point", "coordinates": [28, -25]}})
    mixed.write_text(json.dumps(doc))
    _one_line(mixed, "feature 3 is a Point")
    no_crs = tmp_path / "no_crs.gpkg"
    with pytest.warns(UserWarning, match="crs"):
        frame = gpd.GeoDataFrame({"id": ["a"]}, geometry=[LineString([(0, 0), (100, 0)])])
        pyogrio.write_dataframe(frame, no_crs, driver="GPKG")
    _one_line(no_crs, "no coordinate reference system")
    dup = _geojson(tmp_path / "dup.geojson", [("a", FEATURES[0][1]), ("a", FEATURES[1][1])])
    _one_line(dup, "duplicate link ids")
    _one_line(_geojson(tmp_path / "ok.geojson", FEATURES), "no attribute 'road'", id_field="road")


def test_projected_crs_file_read_in_metres(tmp_path):
    # a GeoPackage in UTM 35S with a 1000 m line: read as 1000 m (to the projection's scale)
    path = tmp_path / "utm.gpkg"
    frame = gpd.GeoDataFrame({"id": ["a", "b"]}, geometry=[
        LineString([(600000, 7150000), (601000, 7150000)]),
        LineString([(601000, 7150000), (601000, 7150500), (601200, 7150700)])], crs="EPSG:32735")
    pyogrio.write_dataframe(frame, path, driver="GPKG")
    net = fnet.read_network(path)
    wgs = frame.to_crs("EPSG:4326").geometry
    for i, g in zip(["a", "b"], wgs):
        assert net.links[i].length_m == pytest.approx(_geodesic_length(g.coords), rel=1e-5)
    assert net.links["a"].to_node == net.links["b"].from_node


def test_simulated_network_full_size_has_100_km_and_junctions():
    net = simulate.simulate_network(seed=7)
    assert net.length_m > 100_000
    assert len(net.junctions) >= 30
    again = simulate.simulate_network(seed=7)
    assert [l.length_m for l in again.links.values()] == [l.length_m for l in net.links.values()]
    other = simulate.simulate_network(seed=8)
    assert other.length_m != pytest.approx(net.length_m, rel=1e-6)


def test_network_from_tracks_covers_the_roads_driven():
    truth = simulate.simulate_network(rows=3, cols=3, spacing_m=500.0, seed=2)
    passes = [simulate.simulate_pass(truth, seed=s, length_m=2500.0, noise_m=5.0, rate_hz=1.0)
              for s in range(4)]
    built = fnet.network_from_tracks([(p.lat_deg, p.lon_deg) for p in passes])
    driven = {i for p in passes for i, _ in p.route}
    driven_m = sum(truth.links[i].length_m for i in driven)
    # every true position lies near a built link, and the built network is not much longer
    # than the roads driven (each driven once, not once per pass)
    geoms = [l.geometry for l in built.links.values()]
    lat, lon = truth.to_wgs84(np.concatenate([p.x_true_m for p in passes]),
                              np.concatenate([p.y_true_m for p in passes]))
    x, y = built.to_local(lat, lon)
    d = np.array([min(g.distance(Point(a, b)) for g in geoms) for a, b in zip(x, y)])
    assert np.percentile(d, 95) < 8.0
    assert 0.85 * driven_m < built.length_m < 1.25 * driven_m
    assert len(built.junctions) >= 1


def test_network_from_tracks_refuses_empty_tracks():
    with pytest.raises(InputError, match="no track"):
        fnet.network_from_tracks([([np.nan, 1.0], [np.nan, 2.0])])


def test_simulated_pass_truth_is_self_consistent():
    net = simulate.simulate_network(rows=3, cols=3, spacing_m=400.0, seed=1)
    p = simulate.simulate_pass(net, seed=9, length_m=3000.0, noise_m=5.0, rate_hz=2.0)
    # the true position is the true link's point at the true station
    for i in range(0, len(p.time_s), 7):
        q = net.links[p.link_id[i]].geometry.interpolate(p.station_m[i])
        assert np.hypot(q.x - p.x_true_m[i], q.y - p.y_true_m[i]) < 1e-6
    # stations move at the speed, with the sign of the direction, within a link
    same = p.link_id[1:] == p.link_id[:-1]
    step = np.diff(p.station_m)[same] * p.direction[1:][same]
    np.testing.assert_allclose(step, 50 / 3.6 / 2.0, rtol=1e-9)
    # the fixes' errors have the stated sigma per axis
    x, y = net.to_local(p.lat_deg, p.lon_deg)
    err = np.concatenate([x - p.x_true_m, y - p.y_true_m])
    assert 4.3 < err.std() < 5.7 and abs(err.mean()) < 0.6
    # consecutive route links share a node
    for (a, da), (b, db) in zip(p.route, p.route[1:]):
        la, lb = net.links[a], net.links[b]
        assert (la.to_node if da > 0 else la.from_node) == (lb.from_node if db > 0 else lb.to_node)
