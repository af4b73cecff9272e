"""Tests of roadpipe.estimators.linear: the ridge FIR inverse equals a direct least-squares solution,
records are never mixed inside a window, files round-trip and detect tampering, and the
inverse reconstructs a simulated road in the observable band."""

import json

import numpy as np
import pytest
import xarray as xr

from roadpipe.physics import assess, road, vehicle
from roadpipe.applications import simulation, specs
from roadpipe.estimators import narx
from roadpipe.estimators import linear
from roadpipe.estimators.linear import LinearInverse, fit_linear, load_any, load_linear, save_linear

TAPS_M = [[-15.0, -2.0, 2.0], [-2.0, 10.0, 0.5], [10.0, 30.0, 2.0]]   # config lookahead taps


def _direct_ridge(inputs, targets, delays, rel):
    """Reference: np.linalg.lstsq on the stacked design, standardised per channel, with the
    ridge as sqrt(lambda) I rows under the tap columns (the intercept column unpenalised)."""
    rows, ys = [], []
    for u, z in zip(inputs, targets):
        T = u.shape[0]
        lo, hi = max(max(delays), 0), T - max(0, -min(delays))
        for t in range(lo, hi):
            rows.append([u[t - d, c] for c in range(u.shape[1]) for d in delays])
            ys.append(z[t])
    X, y = np.array(rows), np.array(ys)
    s = np.repeat(np.concatenate(inputs).std(axis=0), len(delays))
    Xs = X / s
    Xc = Xs - Xs.mean(axis=0)
    lam = rel * np.trace(Xc.T @ Xc) / X.shape[1]
    p = X.shape[1]
    A = np.vstack([np.column_stack([Xs, np.ones(len(y))]),
                   np.column_stack([np.sqrt(lam) * np.eye(p), np.zeros(p)])])
    b = np.concatenate([y, np.zeros(p)])
    sol = np.linalg.lstsq(A, b, rcond=None)[0]
    return np.concatenate([sol[:p] / s, sol[p:]])


@pytest.mark.parametrize("rel", [0.0, 1e-3, 0.3])
def test_fit_equals_direct_least_squares(rel):
    rng = np.random.default_rng(0)
    inputs = [rng.standard_normal((40, 2)) * [1.0, 30.0], rng.standard_normal((33, 2))]
    targets = [rng.standard_normal(40), rng.standard_normal(33)]
    offsets = [-2, 0, 1, 3]
    model, rec = fit_linear(["a", "b"], offsets, inputs, targets, 0.25, ridge=rel)
    ref = _direct_ridge(inputs, targets, [-k for k in offsets], rel)
    np.testing.assert_allclose(model.weights, ref, rtol=0, atol=1e-9)
    assert model.input_delays == (2, 0, -1, -3) and model.n_weights == 9
    assert rec.attrs["kind"] == "training_record" and rec.attrs["n_samples"] == (40 - 5) + (33 - 5)
    assert rec.attrs["ridge_rule"] == "relative" and rec.attrs["n_weights"] == 9


def test_incomplete_rows_are_left_out_and_r_train_is_the_fit_correlation():
    """The normal equations are built record by record: rows with a NaN input or target are
    left out (as if the records held only the complete rows' windows), and r_train (from the
    normal equations) is the Pearson R of the fitted values on the training rows."""
    rng = np.random.default_rng(3)
    inputs = [rng.standard_normal((60, 2)), rng.standard_normal((50, 2))]
    targets = [rng.standard_normal(60), rng.standard_normal(50)]
    inputs[0][10, 1] = np.nan            # spoils the rows whose window holds sample 10
    targets[1][20] = np.nan
    offsets = [-1, 0, 2]
    model, rec = fit_linear(["a", "b"], offsets, inputs, targets, 0.25, ridge=1e-2)
    X, y, _, _ = linear.linear_design(inputs, targets, [-k for k in offsets])
    ok = np.all(np.isfinite(X), axis=1) & np.isfinite(y)
    assert rec.attrs["n_samples"] == int(ok.sum()) == X.shape[0] - 3 - 1
    fit = X[ok] @ model.weights[:-1] + model.weights[-1]
    assert rec.attrs["r_train"] == pytest.approx(np.corrcoef(fit, y[ok])[0, 1], rel=1e-12)
    # the same rows by hand: the design's complete rows as a direct ridge problem
    s = np.repeat(np.nanstd(np.concatenate(inputs), axis=0), len(offsets))
    Xs = X[ok] / s
    Xc, yc = Xs - Xs.mean(axis=0), y[ok] - y[ok].mean()
    lam = 1e-2 * np.trace(Xc.T @ Xc) / X.shape[1]
    w = np.linalg.solve(Xc.T @ Xc + lam * np.eye(X.shape[1]), Xc.T @ yc) / s
    np.testing.assert_allclose(model.weights[:-1], w, rtol=1e-10, atol=1e-12)


def test_gcv_picks_a_grid_value_and_matches_its_direct_solution():
    rng = np.random.default_rng(1)
    u = rng.standard_normal((300, 1))
    z = np.convolve(u[:, 0], [0.5, -0.2, 0.1], mode="same") + 0.3 * rng.standard_normal(300)
    model, rec = fit_linear(["a"], [-1, 0, 1, 2], [u], [z], 0.25)
    assert rec.attrs["ridge_rule"] == "gcv" and rec.attrs["ridge_rel"] in linear.GCV_GRID_REL
    np.testing.assert_allclose(model.weights,
                               _direct_ridge([u], [z], [1, 0, -1, -2], rec.attrs["ridge_rel"]),
                               atol=1e-9)
    # the GCV curve is stored with units; its minimum is the chosen value
    assert int(np.argmin(rec["gcv_score"].values)) == int(
        np.flatnonzero(linear.GCV_GRID_REL == rec.attrs["ridge_rel"])[0])
    for name in rec.variables:
        assert {"units", "long_name"} <= set(rec[name].attrs)


def test_records_are_not_concatenated_inside_a_window():
    # record 0: inputs 1, targets 10; record 1: inputs 2, targets 20. With an exact model
    # z = 10 u a window straddling the records would see mixed inputs and mixed targets.
    inputs = [np.full((20, 1), 1.0), np.full((15, 1), 2.0)]
    targets = [np.full(20, 10.0), np.full(15, 20.0)]
    X, y, rec, idx = linear.linear_design(inputs, targets, (2, 0, -3))
    assert X.shape == ((20 - 5) + (15 - 5), 3)
    for r, val in ((0, 1.0), (1, 2.0)):
        assert np.all(X[rec == r] == val) and np.all(y[rec == r] == 10 * val)
    assert idx[rec == 0].min() == 2 and idx[rec == 0].max() == 16
    model, _ = fit_linear(["u"], [-2, 0, 3], inputs, targets, 0.25, ridge=0.0)
    out = model.predict(np.full((15, 1), 2.0))
    assert np.all(np.isnan(out[:2])) and np.all(np.isnan(out[-3:]))
    np.testing.assert_allclose(out[2:-3], 20.0, atol=1e-9)


def test_predict_refuses_true_profile_and_bad_shapes():
    model, _ = fit_linear(["a"], [0, 1], [np.arange(10.0)[:, None]], [np.arange(10.0)], 0.25,
                          ridge=1e-6)
    with pytest.raises(ValueError, match="true profile"):
        model.predict(np.zeros((10, 1)), "linear", np.zeros(10))
    with pytest.raises(ValueError):
        model.predict(np.zeros((10, 1)), "open_loop")
    with pytest.raises(ValueError):
        model.predict(np.zeros((10, 2)))
    assert model.protocols == ("linear",) and model.kind == "linear"
    assert len(model.predict([np.zeros((10, 1)), np.zeros((7, 1))])) == 2
    with pytest.raises(ValueError):
        LinearInverse(("a",), (0, 0))


def test_save_load_round_trip_and_tamper_detection(tmp_path):
    rng = np.random.default_rng(2)
    u = rng.standard_normal((50, 2))
    model, _ = fit_linear(["a", "b"], [-1, 0, 2], [u], [rng.standard_normal(50)], 0.25,
                          metadata={"iso_class": "C", "speed_kmh": 20.0})
    path = save_linear(model, tmp_path / "C_20kmh.npz")
    back = load_linear(path)
    assert back.channels == model.channels and back.input_delays == model.input_delays
    assert back.dx_m == model.dx_m and back.metadata["iso_class"] == "C"
    np.testing.assert_array_equal(back.weights, model.weights)
    np.testing.assert_array_equal(back.predict(u), model.predict(u))
    assert isinstance(load_any(path), LinearInverse)
    # tampered weights
    with np.load(path, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    arrays["weights"] = arrays["weights"] + 1e-12
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    with pytest.raises(ValueError, match="SHA-256"):
        load_linear(bad)
    # a header claiming another kind
    header = json.loads(str(arrays["header"][()]))
    header["kind"] = "kalman"
    arrays["header"] = np.array(json.dumps(header))
    np.savez(tmp_path / "other.npz", **arrays)
    with pytest.raises(ValueError, match="kind"):
        load_any(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError):
        load_any(tmp_path / "junk.npz")


def test_load_any_dispatches_narx_files(tmp_path):
    narx = pytest.importorskip("roadpipe.estimators.narx")
    net = narx.TappedDelayNetwork("lookahead", ("a",), (2, 1, 0, -1, -2), (), n_hidden=2)
    net.weights = np.linspace(-1.0, 1.0, net.n_weights)
    net.input_min, net.input_max = np.array([-1.0]), np.array([1.0])
    net.output_min, net.output_max = -0.1, 0.1
    path = narx.save_model(net, tmp_path / "net.npz")
    back = load_any(path)
    assert isinstance(back, narx.TappedDelayNetwork) and back.kind == "lookahead"
    with pytest.raises(ValueError, match="not 'linear'"):
        load_linear(path)


# ---------------------------------------------------------------- simulated roads
def _roads(seeds, length_m=512.0):
    prof = []
    for s in seeds:
        x, z = road.synthesize_profile(length_m, 0.25, road.gd_n0("C"), s)
        prof.append(z)
    return xr.Dataset({"elevation_m": (("bound", "distance_m"), np.array(prof))},
                      coords={"distance_m": x})


def test_reconstructs_a_fresh_simulated_road_in_the_observable_band():
    """Trained on two class C roads at 50 km/h, tested on a third (fresh seed).

    Measured band-passed (1-50 m) R: 0.907 (sprung mass alone, seeds 1, 2 -> 3), raw 0.88.
    The threshold 0.85 leaves room for the seed-to-seed spread (0.88-0.92 over a few seeds)
    while still failing for a kernel that is misaligned by a few samples or fitted across
    records (R then falls below 0.6).
    """
    params = vehicle.load_parameters()
    sim = specs.SimulationSpec(internal_rate_hz=2000.0, antialias=True, extraneous_forces=False,
                               force_seed=0)
    train = simulation.drive(_roads([1, 2]), "bound", [50.0], params, sim)
    test = simulation.drive(_roads([3]), "bound", [50.0], params, sim)
    ch = ["accel_sprung_mps2"]
    offs = narx.lookahead_offsets(TAPS_M, 0.25)
    inputs = [train[ch[0]].isel(record=r).values[:, None] for r in range(2)]
    targets = [train["road_front_m"].isel(record=r).values for r in range(2)]
    model, rec = fit_linear(ch, offs, inputs, targets, 0.25)
    est = model.predict(test[ch[0]].isel(record=0).values)
    true = test["road_front_m"].isel(record=0).values
    ok = np.isfinite(est)
    assert ok.sum() == true.size - 60 - 120            # -15 m .. +30 m window
    r_band = assess.pearson_r(assess.bandpass(est[ok], 0.25, (1.0, 50.0)),
                              assess.bandpass(true[ok], 0.25, (1.0, 50.0)))
    assert r_band > 0.85, r_band
    assert rec.attrs["r_train"] > 0.8
