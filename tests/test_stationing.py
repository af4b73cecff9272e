"""Stationing by the GPS track, speed gaps bridged or masked, and the distance scale
(roadpipe.reconstruction.stationing, readers.read_record): known-truth simulations."""
import math

import numpy as np
import pytest

from roadpipe.io import InputError
from roadpipe.physics import sampling
from roadpipe.reconstruction import readers, stationing

FS = 50.0
ORIGIN = (47.3, 8.5)


def _drive(seed=3, length=1500.0, bias=0.015, gps_hz=5.0, sigma=2.0, tau=30.0):
    """A gently curved road, a slowly varying speed, the logged speed (1 + bias) x true, GPS
    fixes with Gauss-Markov errors (sigma [m], tau [s]); columns and the true distance."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, length / 12.0 + 30, 1 / FS)
    v = 14.0 * (1 + 0.1 * np.sin(2 * np.pi * t / 90.0))
    x = sampling.distance_from_speed(t, 3.6 * v)
    keep = x <= length
    t, v, x = t[keep], v[keep], x[keep]
    grid = np.arange(0, length + 2, 1.0)
    h = 0.7 + np.radians(12) * np.sin(2 * np.pi * grid / 800.0)
    east = np.concatenate([[0], np.cumsum(np.sin(h[:-1]))])
    north = np.concatenate([[0], np.cumsum(np.cos(h[:-1]))])
    fix = np.zeros(t.size, bool)
    fix[::int(FS / gps_hz)] = True
    n = int(fix.sum())
    phi = math.exp(-1 / gps_hz / tau)
    err = np.zeros((2, n))
    err[:, 0] = sigma * rng.standard_normal(2)
    for i in range(1, n):
        err[:, i] = phi * err[:, i - 1] + sigma * math.sqrt(1 - phi**2) * rng.standard_normal(2)
    la, lo = stationing.geodetic_from_local(np.interp(x[fix], grid, east) + err[0],
                                            np.interp(x[fix], grid, north) + err[1], ORIGIN)
    lat, lon = np.full(t.size, np.nan), np.full(t.size, np.nan)
    lat[fix], lon[fix] = la, lo
    acc = 0.3 * rng.standard_normal(t.size)
    cols = {"time_s": t, "speed_kmh": 3.6 * v * (1 + bias), "accel_sprung_mps2": acc,
            "lat": lat, "lon": lon}
    return cols, x


def _csv(path, cols):
    names = list(cols)
    with open(path, "w") as fh:
        fh.write(",".join(names) + "\n")
        for row in zip(*cols.values()):
            fh.write(",".join("" if not np.isfinite(v) else f"{v:.12g}" for v in row) + "\n")
    return path


def test_geodesy_round_trip():
    e = np.array([0.0, 1000.0, -500.0])
    n = np.array([0.0, 200.0, 1500.0])
    lat, lon = stationing.geodetic_from_local(e, n, ORIGIN)
    e2, n2, _ = stationing.local_metres(lat, lon, ORIGIN)
    np.testing.assert_allclose(e2, e, atol=0.01)
    np.testing.assert_allclose(n2, n, atol=0.01)


def test_speed_bias_is_corrected_by_the_track(tmp_path):
    """A logged speed 1.5 % high with 5 Hz fixes (2 m errors correlated over 30 s): the
    stations are within 0.2 % of the distance travelled (uncorrected: 1.5 %)."""
    cols, x = _drive()
    rec = readers.read_record(_csv(tmp_path / "d.csv", cols), ["accel_sprung_mps2"],
                              per_sample_speed=True)
    info = rec.source["stationing_info"]
    assert info["method"] == "gps_track" and info["n_fixes"] == int(np.isfinite(cols["lat"]).sum())
    assert info["scale"] == pytest.approx(1.015, abs=0.002)
    assert 0.5 < info["rms_residual_m"] < 5
    assert np.max(np.abs(rec.distance_m - x)) <= 0.002 * x[-1]
    assert "GPS track" in rec.source["stationing"]
    # the speed is corrected with the distances
    assert rec.speed_kmh == pytest.approx(3.6 * x[-1] / (cols["time_s"][-1] - cols["time_s"][0]),
                                          rel=0.002)


def test_without_fixes_the_speed_stations_and_a_factor_scales(tmp_path):
    cols, x = _drive()
    cols = {k: v for k, v in cols.items() if k not in ("lat", "lon")}
    path = _csv(tmp_path / "d.csv", cols)
    rec = readers.read_record(path, ["accel_sprung_mps2"], per_sample_speed=True)
    assert rec.source["stationing_info"]["method"] == "speed"
    assert rec.distance_m[-1] == pytest.approx(1.015 * x[-1], rel=1e-4)
    rec = readers.read_record(path, ["accel_sprung_mps2"], per_sample_speed=True,
                              distance_scale=1 / 1.015)
    assert rec.source["stationing_info"]["method"] == "speed_scaled"
    assert rec.distance_m[-1] == pytest.approx(x[-1], rel=1e-4)
    with pytest.raises(InputError, match="--distance-scale"):
        readers.read_record(path, ["accel_sprung_mps2"], distance_scale="fast")


def test_a_gap_of_8_s_is_bridged_by_the_track_with_its_uncertainty(tmp_path):
    cols, x = _drive(bias=0.0)
    t = cols["time_s"]
    out = (t > 40.0) & (t < 48.0)
    for k in ("speed_kmh", "lat", "lon"):
        cols[k] = np.where(out, np.nan, cols[k])
    rec = readers.read_record(_csv(tmp_path / "g.csv", cols), ["accel_sprung_mps2"],
                              per_sample_speed=True)
    text = " | ".join(rec.warnings)
    assert "gap of 8 s from t = 40 s to 48 s" in text and "by the GPS track" in text
    assert "uncertain by up to +-" in text
    assert not rec.masked
    assert np.max(np.abs(rec.distance_m - x)) <= 0.003 * x[-1]


def test_a_gap_of_8_s_without_fixes_is_bridged_in_time():
    t = np.arange(0, 20, 0.1)
    v = np.full(t.size, 50.0)
    v[(t > 5) & (t < 13)] = np.nan
    gaps = stationing.speed_gaps(t, v)
    assert len(gaps) == 1 and gaps[0].length_s == pytest.approx(8.0)
    stationing.bridge_gaps(t, np.nan_to_num(v, nan=50.0), gaps, [], [], [], math.nan, math.nan)
    # (A^2 T^2 - dv^2) / (4 A) with A = 1.5 m/s^2, T = 8 s, dv = 0: 24 m
    assert gaps[0].method == "time" and gaps[0].uncertainty_m == pytest.approx(24.0)


def test_a_gap_of_30_s_is_masked_not_refused(tmp_path):
    cols, x = _drive(bias=0.0)
    t = cols["time_s"]
    out = (t > 40.0) & (t < 70.0)
    cols = {k: v for k, v in cols.items() if k not in ("lat", "lon")}
    cols["speed_kmh"] = np.where(out, np.nan, cols["speed_kmh"])
    rec = readers.read_record(_csv(tmp_path / "g.csv", cols), ["accel_sprung_mps2"],
                              per_sample_speed=True)
    assert len(rec.masked) == 1
    m = rec.masked[0]
    assert "speed gap of 30 s" in m["reason"]
    assert m["start_m"] == pytest.approx(np.interp(40.0, t, x), abs=2.0)
    assert m["end_m"] - m["start_m"] == pytest.approx(np.interp(70.0, t, x) - np.interp(40.0, t, x),
                                                      rel=0.1)
    assert any("masked" in w for w in rec.warnings)


@pytest.mark.parametrize("change, message", [
    (lambda c: c.pop("lon"), "lat column without lon"),
    (lambda c: c.__setitem__("lat", np.where(np.isfinite(c["lat"]), 95.0, np.nan)), "outside"),
    (lambda c: (c.__setitem__("lat", np.where(np.isfinite(c["lat"]), 47.3, np.nan)),
                c.__setitem__("lon", np.where(np.isfinite(c["lon"]), 8.5, np.nan))),
     "do not move"),
])
def test_bad_fixes_are_one_line_errors(tmp_path, change, message):
    cols, _ = _drive()
    change(cols)
    with pytest.raises(InputError, match=message) as exc:
        readers.read_record(_csv(tmp_path / "b.csv", cols), ["accel_sprung_mps2"])
    assert "\n" not in str(exc.value)


def test_interpolation_bound():
    assert stationing.interpolation_bound_m(8.0, 10.0, 10.0, 1.5) == pytest.approx(24.0)
    # the speed change uses part of the acceleration budget
    assert stationing.interpolation_bound_m(8.0, 10.0, 16.0, 1.5) == pytest.approx(
        (1.5**2 * 64 - 36) / 6.0)
    assert stationing.interpolation_bound_m(4.0, 10.0, 16.0, 1.5) == pytest.approx(0.0)


def test_logged_distance_inverts_the_stationing():
    s = np.array([10.0, 110.0, 510.0])
    track = {"method": "gps_track", "scale": 1.015}
    x = stationing.logged_distance(s, track, start_m=10.0)
    assert np.allclose(10.0 + (x - 10.0) / 1.015, s)
    scaled = {"method": "speed_scaled", "distance_factor": 0.99}
    assert np.allclose(10.0 + 0.99 * (stationing.logged_distance(s, scaled, 10.0) - 10.0), s)
    assert np.array_equal(stationing.logged_distance(s, {"method": "speed"}), s)


def _curved_drive(seed=11, length=2000.0, bias=0.012, gps_hz=5.0, sigma=1.0, tau=30.0,
                  speed_on="every row"):
    """A winding road — bends of radius 150-400 m alternating left and right every 400 m,
    chord / length ~0.8 — the logged speed (1 + bias) x true on every row, or the GPS Doppler
    speed on the fix rows only (empty elsewhere, as a logger writes it); columns, true distance."""
    from roadpipe.physics import realism

    rng = np.random.default_rng(seed)
    t = np.arange(0, length / 13.0 + 30, 1 / FS)
    v = 14.0 * (1 + 0.1 * np.sin(2 * np.pi * t / 90.0))
    x = sampling.distance_from_speed(t, 3.6 * v)
    keep = x <= length
    t, v, x = t[keep], v[keep], x[keep]
    s = np.arange(0, length + 2, 1.0)
    radius = 275.0 + 125.0 * np.cos(2 * np.pi * s / 700.0)
    kappa = np.sign(np.sin(2 * np.pi * s / 800.0)) / radius
    kappa = np.convolve(kappa, np.ones(21) / 21, "same")           # 20 m transitions
    h = 0.4 + np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]))])
    mid = 0.5 * (h[1:] + h[:-1])
    line = {"s_m": s, "east_m": np.concatenate([[0.0], np.cumsum(np.sin(mid))]),
            "north_m": np.concatenate([[0.0], np.cumsum(np.cos(mid))]), "heading_rad": h}
    g = realism.gps_fixes(t, x, 3.6 * v, line, rng, rate_hz=gps_hz, sigma_m=sigma, tau_s=tau,
                          speed_bias=bias, origin_deg=ORIGIN)
    rows = np.round((g["time_s"] - t[0]) * FS).astype(int)
    lat, lon = np.full(t.size, np.nan), np.full(t.size, np.nan)
    lat[rows], lon[rows] = g["lat"], g["lon"]
    if speed_on == "every row":
        speed = 3.6 * v * (1 + bias)
    else:
        speed = np.full(t.size, np.nan)
        speed[rows] = g["speed_kmh"]
    cols = {"time_s": t, "speed_kmh": speed, "accel_sprung_mps2": 0.3 * rng.standard_normal(t.size),
            "lat": lat, "lon": lon}
    chord = math.hypot(line["east_m"][-1], line["north_m"][-1]) / length
    return cols, x, chord, 1.0 / np.max(np.abs(kappa)), 1.0 / np.min(np.abs(kappa[s < length]))


@pytest.mark.parametrize("speed_on, gps_hz, sigma, tau", [("every row", 5.0, 1.0, 30.0),
                                                           ("fix rows", 10.0, 1.5, 10.0)])
def test_the_scale_is_recovered_on_a_winding_road(tmp_path, speed_on, gps_hz, sigma, tau):
    """Bends of radius 150-400 m: the track spline (knots ~100 m) neither cuts them nor is the
    along-track projection biased — the scale is the speed's within 0.2 %. With the GPS speed
    logged on the fix rows only, each 0.2 s between fixes is a speed gap: it is interpolated in
    time, not stretched to the chord between two noisy fixes (which made the distance the
    noisy polyline's, and the scale 1 % off here)."""
    cols, x, chord, r_min, r_max = _curved_drive(speed_on=speed_on, gps_hz=gps_hz, sigma=sigma,
                                                 tau=tau)
    assert chord < 0.9 and 140 < r_min < 160 and r_max > 300
    rec = readers.read_record(_csv(tmp_path / "c.csv", cols), ["accel_sprung_mps2"],
                              per_sample_speed=True)
    info = rec.source["stationing_info"]
    assert info["method"] == "gps_track"
    fix = np.flatnonzero(np.isfinite(cols["lat"]))
    logged = sampling.distance_from_speed(cols["time_s"], readers.fill_speed_gaps(
        "c", cols["time_s"], cols["speed_kmh"])[0])
    k_true = (logged[fix[-1]] - logged[fix[0]]) / (x[fix[-1]] - x[fix[0]])
    assert info["scale"] == pytest.approx(k_true, rel=0.002)
    assert np.max(np.abs(rec.distance_m - x)) <= 0.002 * x[-1]


def test_a_track_spline_follows_a_bend_of_radius_100_m():
    """Noise-free fixes on a circle: the fitted length is the arc's within 1e-4 (no corner
    cutting at the default knot spacing), the scale exact."""
    for radius in (100.0, 150.0, 400.0):
        s = np.arange(0.0, 1500.0, 1.0)
        fit = stationing.fit_track(1.01 * s, radius * np.sin(s / radius),
                                   radius * (1 - np.cos(s / radius)))
        assert fit.track_m == pytest.approx(s[-1], rel=1e-4)
        assert fit.scale == pytest.approx(1.01, rel=1e-4)
