"""Tests of roadpipe.estimators.narx: tap layout (paper Table 4), protocols, records, files."""

import time

import numpy as np
import pytest
import torch

from roadpipe.estimators import narx

from roadpipe.estimators.narx import (TappedDelayNetwork, delay_design, fit, load_model, narx_network,
                           save_model)


def _lookahead(channels, offsets, n_hidden=20):
    """An untrained look-ahead network on tap `offsets` [samples], positive = ahead (as
    roadpipe.applications.training.network_from_config builds them)."""
    return TappedDelayNetwork("lookahead", tuple(channels), tuple(-k for k in offsets), (),
                              n_hidden=n_hidden)



@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """Tiny problems: one torch thread (parked OpenMP threads cost ms per op under load)."""
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(prev)

# ---------------------------------------------------------------- Table 4 weight counts
@pytest.mark.parametrize(
    "channels, delays, n_weights",
    [
        (["accel_sprung_mps2"], 8, 361),
        (["accel_sprung_mps2"], 15, 641),
        (["accel_unsprung_front_mps2"], 15, 641),
        (["accel_sprung_mps2", "accel_unsprung_front_mps2"], 15, 941),
        (["accel_sprung_mps2", "accel_unsprung_front_mps2", "accel_driver_mps2"], 8, 681),
        (["accel_sprung_mps2", "accel_unsprung_front_mps2", "accel_driver_mps2"], 15, 1241),
    ],
)
@pytest.mark.parametrize("start", [0, 1])
def test_table4_weight_counts(channels, delays, n_weights, start):
    m = narx_network(channels, delays, n_hidden=20, input_delay_start=start)
    assert m.n_taps == (len(channels) + 1) * delays
    assert m.n_weights == n_weights


def test_delay_conventions():
    m0 = narx_network(["a"], 3)
    assert m0.input_delays == (0, 1, 2) and m0.feedback_delays == (1, 2, 3)
    m1 = narx_network(["a"], 3, input_delay_start=1)
    assert m1.input_delays == (1, 2, 3)
    with pytest.raises(ValueError):
        narx_network(["a"], [-1, 0])  # NARX may not look ahead


# ---------------------------------------------------------------- records / design
def test_delay_line_never_spans_records():
    # record 0 all 1.0, record 1 all 2.0 (inputs), targets 10 / 20
    u = [np.full((20, 1), 1.0), np.full((15, 1), 2.0)]
    z = [np.full(20, 10.0), np.full(15, 20.0)]
    X, t, rec, idx = delay_design(u, z, input_delays=(0, 1, 2, 3), feedback_delays=(1, 2, 3, 4))
    assert X.shape == ((20 - 4) + (15 - 4), 8)
    for r, uval, zval in [(0, 1.0, 10.0), (1, 2.0, 20.0)]:
        rows = X[rec == r]
        assert np.all(rows[:, :4] == uval), "an input tap reached into the other record"
        assert np.all(rows[:, 4:] == zval), "a feedback tap reached into the other record"
        assert np.all(t[rec == r] == zval)
    assert idx[rec == 1].min() == 4  # first complete window of record 1


def test_design_tap_order():
    u = np.arange(10.0)[:, None] * np.array([[1.0, 100.0]])
    z = np.arange(10.0) * 1000
    X, t, _, idx = delay_design([u], [z], input_delays=(0, 2), feedback_delays=(1, 3))
    # columns: ch0 d0, ch0 d2, ch1 d0, ch1 d2, z d1, z d3
    row = X[idx == 5][0]
    np.testing.assert_array_equal(row, [5, 3, 500, 300, 4000, 2000])


def test_lookahead_design_uses_future():
    u = np.arange(30.0)[:, None]
    la = _lookahead(["a"], [-2, 0, 2, 4])
    X, _, _, idx = delay_design([u], None, la.input_delays)
    assert idx[0] == 2 and idx[-1] == 25
    np.testing.assert_array_equal(X[0], [0, 2, 4, 6])


# ---------------------------------------------------------------- small trained model
def _arx_system(u, noise_std=0.0, rng=None):
    """y(t) = 0.6 y(t-1) - 0.1 y(t-2) + tanh(u(t-1)) + 0.3 u(t-2)^2 (+ output noise)."""
    y = np.zeros_like(u)
    for t in range(2, u.size):
        y[t] = 0.6 * y[t - 1] - 0.1 * y[t - 2] + np.tanh(u[t - 1]) + 0.3 * u[t - 2] ** 2
    if noise_std:
        y = y + noise_std * rng.standard_normal(u.size)
    return y


@pytest.fixture(scope="module")
def arx_fit():
    rng = np.random.default_rng(1)
    u_tr = [rng.standard_normal(1000), rng.standard_normal(1000)]
    y_tr = [_arx_system(u, 0.01, rng) for u in u_tr]
    m = narx_network(["u"], input_delays=(1, 2), feedback_delays=(1, 2), n_hidden=8, dx_m=1.0)
    model, res = fit(m, [u[:, None] for u in u_tr], y_tr, seed=3, epochs=150)
    return model, res


def test_narx_learns_nonlinear_arx_and_free_runs(arx_fit):
    model, res = arx_fit
    rng = np.random.default_rng(99)
    u = rng.standard_normal(2000)
    y = _arx_system(u)
    y_cl = model.predict(u[:, None], "closed_loop")
    ok = ~np.isnan(y_cl)
    assert ok.sum() == u.size - 2
    nrmse = np.sqrt(np.mean((y_cl[ok] - y[ok]) ** 2)) / np.std(y[ok])
    # Output noise is ~2 % of std(y); a correct fit free-runs with a few % error; 10 %
    # leaves room for generalisation error, while the best LINEAR ARX (which cannot
    # represent tanh(u) and u^2) free-runs at ~40 % — checked below so the threshold bites.
    assert nrmse < 0.10, nrmse
    Xl = np.column_stack([y[1:-1], y[:-2], u[1:-1], u[:-2], np.ones(u.size - 2)])
    theta = np.linalg.lstsq(Xl, y[2:], rcond=None)[0]
    yl = np.zeros_like(y)
    for t in range(2, u.size):
        yl[t] = theta @ [yl[t - 1], yl[t - 2], u[t - 1], u[t - 2], 1.0]
    nrmse_lin = np.sqrt(np.mean((yl[2:] - y[2:]) ** 2)) / np.std(y[2:])
    assert nrmse_lin > 0.2, nrmse_lin
    y_ol = model.predict(u[:, None], "open_loop", true_output=y)
    assert np.sqrt(np.nanmean((y_ol - y) ** 2)) / np.std(y[2:]) < nrmse + 1e-12
    assert res.record.attrs["training_protocol"] == "open_loop"


def test_closed_loop_teacher_forced_equals_open_loop(arx_fit):
    model, _ = arx_fit
    rng = np.random.default_rng(5)
    u = rng.standard_normal(500)
    y = _arx_system(u) + 0.05 * rng.standard_normal(500)  # not the model's own output
    ol = model.predict(u[:, None], "open_loop", true_output=y)
    forced = model.unscale_output(narx._closed_loop_scaled(
        model, model.scale_inputs(u[:, None]), 0.0, model.scale_output(y)))
    np.testing.assert_allclose(forced, ol, rtol=0, atol=1e-12, equal_nan=True)
    # and free-running differs from teacher forcing (so the comparison is not vacuous)
    cl = model.predict(u[:, None], "closed_loop")
    assert np.nanmax(np.abs(cl - ol)) > 1e-3


def test_open_loop_on_own_closed_loop_output_equals_closed_loop():
    # data generated by the network's own closed loop: open_loop on those outputs must
    # reproduce them (only the first max(delay) samples differ: they are the start state)
    rng = np.random.default_rng(2)
    m = narx_network(["a", "b"], 4, feedback_delays=(1, 3, 5), n_hidden=6)
    m.weights = 0.4 * rng.standard_normal(m.n_weights)
    m.input_min, m.input_max = np.array([-2.0, -1.0]), np.array([2.0, 3.0])
    m.output_min, m.output_max = -0.5, 0.7
    u = rng.uniform(-2, 2, size=(300, 2))
    y_cl = m.predict(u, "closed_loop", initial_output_m=0.1)
    y_full = np.where(np.isnan(y_cl), 0.1, y_cl)
    y_ol = m.predict(u, "open_loop", true_output=y_full)
    start = max(max(m.input_delays), max(m.feedback_delays))
    np.testing.assert_allclose(y_ol[start:], y_cl[start:], rtol=0, atol=1e-12)
    assert np.all(np.isnan(y_ol[:start]))


def test_closed_loop_speed_is_reasonable():
    rng = np.random.default_rng(0)
    m = narx_network(["a"], 15, n_hidden=20)
    m.weights = 0.1 * rng.standard_normal(m.n_weights)
    m.input_min, m.input_max = np.array([-1.0]), np.array([1.0])
    m.output_min, m.output_max = -1.0, 1.0
    u = rng.standard_normal((2048, 1))
    m.predict(u, "closed_loop")
    t0 = time.perf_counter()
    m.predict(u, "closed_loop")
    dt = time.perf_counter() - t0
    print(f"closed_loop 2048 samples: {dt * 1e3:.1f} ms")  # informative, not asserted


# ---------------------------------------------------------------- protocol guards
def test_protocol_guards(arx_fit):
    model, _ = arx_fit
    u = np.zeros((50, 1))
    with pytest.raises(ValueError, match="true profile"):
        model.predict(u, "open_loop")
    with pytest.raises(ValueError, match="must not"):
        model.predict(u, "closed_loop", true_output=np.zeros(50))
    with pytest.raises(ValueError):
        model.predict(u, "lookahead")  # NARX has no lookahead protocol
    with pytest.raises(ValueError):
        model.predict(u, "one_step")
    la = _lookahead(["u"], range(-3, 4))
    la.weights = np.zeros(la.n_weights)
    la.input_min, la.input_max, la.output_min, la.output_max = np.array([-1.0]), np.array([1.0]), -1.0, 1.0
    with pytest.raises(ValueError, match="must not"):
        la.predict(u, "lookahead", true_output=np.zeros(50))
    with pytest.raises(ValueError):
        la.predict(u, "closed_loop")
    assert la.predict(u, "lookahead").shape == (50,)


# ---------------------------------------------------------------- lookahead training
def test_lookahead_recovers_noncausal_filter():
    # target depends on the FUTURE input: z(t) = u(t+2) - 0.5 u(t-1) + 0.2 tanh(u(t+1))
    rng = np.random.default_rng(4)
    recs_u, recs_z = [], []
    for _ in range(2):
        u = rng.standard_normal(600)
        z = np.full(600, np.nan)
        z[1:-2] = u[3:] - 0.5 * u[:-3] + 0.2 * np.tanh(u[2:-1])
        z[0], z[-2:] = 0.0, 0.0
        recs_u.append(u[:, None])
        recs_z.append(z)
    la = _lookahead(["u"], range(-2, 4), n_hidden=5)
    model, res = fit(la, recs_u, recs_z, seed=0, epochs=200)
    u = rng.standard_normal(400)
    z = np.full(400, np.nan)
    z[1:-2] = u[3:] - 0.5 * u[:-3] + 0.2 * np.tanh(u[2:-1])
    est = model.predict(u[:, None], "lookahead")
    assert np.all(np.isnan(est[:2])) and np.all(np.isnan(est[-3:]))
    ok = ~np.isnan(est) & ~np.isnan(z)
    err = 100 * np.mean((est[ok] - z[ok]) ** 2) / np.mean(z[ok] ** 2)
    assert err < 1.0, err


# ---------------------------------------------------------------- files
def test_save_load_round_trip(arx_fit, tmp_path):
    model, _ = arx_fit
    model.metadata["vehicle"] = {"name": "haul_truck", "speed_kmh": 20}
    p = save_model(model, tmp_path / "m.npz")
    m2 = load_model(p)
    assert m2.channels == model.channels and m2.input_delays == model.input_delays
    assert m2.feedback_delays == model.feedback_delays and m2.dx_m == model.dx_m
    assert m2.metadata["vehicle"] == {"name": "haul_truck", "speed_kmh": 20}
    assert (m2.metadata["trainbr_summary"]["stop_reason"]
            == model.metadata["trainbr_summary"]["stop_reason"])
    u = np.random.default_rng(0).standard_normal((300, 1))
    np.testing.assert_array_equal(m2.predict(u, "closed_loop"), model.predict(u, "closed_loop"))
    with np.load(p, allow_pickle=False) as f:  # loadable without pickle
        assert set(f.files) >= {"header", "weights", "channels"}


def _rewrite(src, dst, **changes):
    with np.load(src, allow_pickle=False) as f:
        d = {k: f[k] for k in f.files}
    d.update(changes)
    for k in [k for k, v in changes.items() if v is None]:
        del d[k]
    np.savez(dst, **d)
    return dst


def test_tampered_or_invalid_file_rejected(arx_fit, tmp_path):
    import json

    model, _ = arx_fit
    p = save_model(model, tmp_path / "m.npz")
    with np.load(p, allow_pickle=False) as f:
        w = f["weights"].copy()
        header = json.loads(str(f["header"][()]))
    w[3] += 1e-9
    with pytest.raises(ValueError, match="SHA-256"):
        load_model(_rewrite(p, tmp_path / "t1.npz", weights=w))
    with pytest.raises(ValueError, match="missing"):
        load_model(_rewrite(p, tmp_path / "t2.npz", input_min=None))
    h = dict(header, format_version=99)
    with pytest.raises(ValueError, match="format version"):
        load_model(_rewrite(p, tmp_path / "t3.npz", header=np.array(json.dumps(h))))
    w2 = np.append(f_w := model.weights.copy(), 0.0)
    h = dict(header, weights_sha256=narx._sha256(w2))
    with pytest.raises(ValueError, match="weight count"):
        load_model(_rewrite(p, tmp_path / "t4.npz", weights=w2, header=np.array(json.dumps(h))))
    with pytest.raises(ValueError, match="shape"):
        load_model(_rewrite(p, tmp_path / "t5.npz", input_min=np.zeros(3)))
    assert f_w.size == model.n_weights


def test_predict_needs_training():
    m = narx_network(["a"], 2)
    with pytest.raises(ValueError, match="not trained"):
        m.predict(np.zeros((10, 1)), "closed_loop")
    assert isinstance(torch.get_default_dtype(), torch.dtype)
