"""Tests of roadpipe.estimators.trainbr (Bayesian-regularised Levenberg–Marquardt, MATLAB trainbr)."""

import numpy as np
import pytest
import torch

from roadpipe.estimators.trainbr import (FunctionProblem, MLPProblem, mlp_forward, mlp_n_weights,
                              module_problem, nguyen_widrow_init, trainbr)


def _data(n, n_in=3, noise=0.1, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, size=(n, n_in))
    t = np.sin(2 * X[:, 0]) + 0.5 * X[:, 1] * X[:, 2] + noise * rng.standard_normal(n)
    return X, t



@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """Tiny problems: one torch thread (parked OpenMP threads cost ms per op under load)."""
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(prev)

# ---------------------------------------------------------------- Jacobians
def test_analytic_jacobian_equals_torch_func():
    X, t = _data(64, n_in=5)
    p = MLPProblem(X, t, n_hidden=7)
    w = nguyen_widrow_init(5, 7, 1) + 0.1
    e, J = p.residual_and_jacobian(w)
    for mode in ("fwd", "rev"):
        fp = FunctionProblem(lambda v: mlp_forward(v, p.X, 7) - p.t, mode=mode)
        e2, J2 = fp.residual_and_jacobian(w)
        torch.testing.assert_close(e, e2, rtol=0, atol=1e-14)
        torch.testing.assert_close(J, J2, rtol=1e-12, atol=1e-13)
    # nn.Module path: parameters() order equals the flat MLP layout
    net = torch.nn.Sequential(torch.nn.Linear(5, 7), torch.nn.Tanh(), torch.nn.Linear(7, 1)).double()
    mp, w0, unflatten = module_problem(net, p.X, p.t)
    assert w0.shape == (mlp_n_weights(5, 7),)
    e3, J3 = mp.residual_and_jacobian(w)
    torch.testing.assert_close(J, J3, rtol=1e-12, atol=1e-13)
    torch.testing.assert_close(e, e3, rtol=0, atol=1e-14)
    assert set(unflatten(w)) == {"0.weight", "0.bias", "2.weight", "2.bias"}


def test_generic_and_fast_path_train_identically():
    X, t = _data(200)
    p = MLPProblem(X, t, 4)
    w0 = nguyen_widrow_init(3, 4, 2)
    r1 = trainbr(p, w0, epochs=15)
    r2 = trainbr(FunctionProblem(lambda v: mlp_forward(v, p.X, 4) - p.t), w0, epochs=15)
    torch.testing.assert_close(r1.weights, r2.weights, rtol=1e-8, atol=1e-10)


def _reference_trainbr(X, t, n_hidden, w0, epochs, mu=0.005, mu_dec=0.1, mu_inc=10.0):
    """Plain numpy BR-LM (full Jacobian by torch.func, JᵀJ by GEMM, gamma by inv)."""
    Xt, tt = torch.from_numpy(X), torch.from_numpy(t)
    jac = torch.func.jacfwd(lambda v: mlp_forward(v, Xt, n_hidden) - tt)
    w = w0.numpy().copy()
    n, nw = X.shape[0], w.size
    res = lambda v: (mlp_forward(torch.from_numpy(v), Xt, n_hidden) - tt).numpy()
    alpha, beta = 0.0, 1.0
    e = res(w)
    ED, EW = e @ e, w @ w
    F = beta * ED + alpha * EW
    rows = []
    for _ in range(epochs):
        J = jac(torch.from_numpy(w)).numpy()
        H = J.T @ J
        g = beta * J.T @ e + alpha * w
        while True:
            dw = -np.linalg.solve(beta * H + (mu + alpha) * np.eye(nw), g)
            w2 = w + dw
            e2 = res(w2)
            F2 = beta * e2 @ e2 + alpha * w2 @ w2
            if F2 < F:
                w, e, mu = w2, e2, max(mu * mu_dec, 1e-20)
                break
            mu *= mu_inc
        ED, EW = e @ e, w @ w
        gamma = nw if alpha == 0 else nw - alpha * np.trace(np.linalg.inv(beta * H + alpha * np.eye(nw)))
        alpha, beta = gamma / (2 * EW), (n - gamma) / (2 * ED)
        F = beta * ED + alpha * EW
        rows.append((ED, EW, alpha, beta, gamma, mu))
    return w, np.array(rows)


@pytest.mark.parametrize("backend", ["torch", "openblas"])
@pytest.mark.parametrize("chunk_rows", [37, 1024])
def test_fast_path_equals_reference(backend, chunk_rows):
    """Chunked blocked-SYRK / dsyrk normal equations, cached forward, triangular solves
    and potri trace give the plain reference algorithm's path to rounding."""
    X, t = _data(150, n_in=4, noise=0.05, seed=5)
    w0 = nguyen_widrow_init(4, 6, 3)
    w_ref, rows = _reference_trainbr(X, t, 6, w0, epochs=12)
    p = MLPProblem(X, t, 6, chunk_rows=chunk_rows)
    r = trainbr(p, w0, epochs=12, stall_tol=0, gram_backend=backend)
    rec = r.record
    got = np.stack([rec[k].values[1:] for k in ("E_D", "E_W", "alpha", "beta", "gamma", "mu")], 1)
    np.testing.assert_allclose(got, rows, rtol=1e-8)
    np.testing.assert_allclose(r.weights.numpy(), w_ref, rtol=1e-8, atol=1e-10)
    assert 0 < rows[-1, 4] < mlp_n_weights(4, 6)  # gamma from the trace formula exercised
    e, G, Jte = p.normal_equations(r.weights, backend=backend)
    e2, J = p.residual_and_jacobian(r.weights)
    torch.testing.assert_close(torch.tril(G), torch.tril(J.T @ J), rtol=1e-13, atol=1e-12)
    torch.testing.assert_close(Jte, J.T @ e2, rtol=1e-12, atol=1e-12)
    assert float(torch.triu(G, 1).abs().max()) == 0.0 or backend == "torch"


# ---------------------------------------------------------------- hand computation
def _hand_brlm(A, b, w, alpha, beta, mu, mu_dec=0.1, mu_inc=10.0):
    """One BR-LM epoch in plain numpy for the linear residual e = A w - b."""
    n, nw = A.shape
    e = A @ w - b
    F = beta * e @ e + alpha * w @ w
    J = A
    H = J.T @ J
    while True:
        dw = -np.linalg.solve(beta * H + (mu + alpha) * np.eye(nw), beta * J.T @ e + alpha * w)
        w2 = w + dw
        e2 = A @ w2 - b
        F2 = beta * e2 @ e2 + alpha * w2 @ w2
        if F2 < F:
            w, mu = w2, mu * mu_dec
            break
        mu *= mu_inc
    gamma = nw - alpha * np.trace(np.linalg.inv(beta * H + alpha * np.eye(nw)))
    ED, EW = e2 @ e2, w @ w
    return w, gamma / (2 * EW), (n - gamma) / (2 * ED), gamma, mu


def test_one_and_two_epochs_match_hand_computation():
    rng = np.random.default_rng(7)
    A = rng.standard_normal((5, 3))
    b = rng.standard_normal(5)
    w0 = rng.standard_normal(3)
    At, bt = torch.from_numpy(A), torch.from_numpy(b)
    prob = FunctionProblem(lambda w: At @ w - bt)
    # epoch 1: alpha = 0, beta = 1 -> gamma = N_w
    w1, a1, b1, g1, mu1 = _hand_brlm(A, b, w0, 0.0, 1.0, 0.005)
    assert g1 == 3
    r = trainbr(prob, torch.from_numpy(w0), epochs=1, stall_tol=0)
    rec = r.record
    np.testing.assert_allclose(r.weights.numpy(), w1, rtol=1e-12)
    np.testing.assert_allclose([rec.alpha[-1], rec.beta[-1], rec.gamma[-1], rec.mu[-1]],
                               [a1, b1, g1, mu1], rtol=1e-12)
    # epoch 2: alpha > 0, gamma from the trace formula
    w2, a2, b2, g2, mu2 = _hand_brlm(A, b, w1, a1, b1, mu1)
    assert 0 < g2 < 3
    r = trainbr(prob, torch.from_numpy(w0), epochs=2, stall_tol=0)
    rec = r.record
    np.testing.assert_allclose(r.weights.numpy(), w2, rtol=1e-10)
    np.testing.assert_allclose([rec.alpha[-1], rec.beta[-1], rec.gamma[-1], rec.mu[-1]],
                               [a2, b2, g2, mu2], rtol=1e-10)
    assert r.stop_reason == "epochs" and rec.sizes["epoch"] == 3


def test_mu_increases_on_rejected_step():
    # e(w) = atan(w) at w = 3: the Gauss-Newton step (mu = 0.005) overshoots to w ~ -9 and
    # raises F, so mu goes to 0.05 (one mu_inc), that step is accepted, then mu_dec
    w0 = 3.0
    prob = FunctionProblem(lambda w: torch.atan(w))
    r = trainbr(prob, torch.tensor([w0], dtype=torch.float64), epochs=1)
    J, e = 1 / (1 + w0**2), np.arctan(w0)
    for mu in (0.005, 0.05):
        w1 = w0 - J * e / (J * J + mu)
        if abs(np.arctan(w1)) < abs(e):
            break
    assert mu == 0.05
    np.testing.assert_allclose(r.weights.numpy(), [w1], rtol=1e-12)
    np.testing.assert_allclose(r.record.mu.values[-1], 0.005, rtol=1e-12)
    # at an exact zero of the residual no step can lower F: mu climbs past mu_max
    A = torch.from_numpy(np.random.default_rng(0).standard_normal((6, 2)))
    r = trainbr(FunctionProblem(lambda w: A @ w), torch.zeros(2, dtype=torch.float64),
                epochs=5, mu_max=1e3, min_grad=-1.0)
    assert r.stop_reason == "mu_max"
    np.testing.assert_array_equal(r.weights.numpy(), [0.0, 0.0])


# ---------------------------------------------------------------- effective parameters
def test_gamma_below_n_weights_and_grows_with_data():
    gam = {}
    for n in (60, 1500):
        X, t = _data(n, noise=0.2, seed=n)
        p = MLPProblem(X, t, 15)
        r = trainbr(p, nguyen_widrow_init(3, 15, 0), epochs=300)
        gam[n] = r.gamma
        assert r.record.attrs["n_weights"] == 76
    assert gam[60] < 0.5 * 76, gam  # noisy, small data: most weights switched off
    assert gam[1500] > gam[60] + 3, gam


def test_gamma_small_for_noisy_linear_target():
    rng = np.random.default_rng(3)
    X = rng.uniform(-1, 1, (400, 4))
    t = X @ np.array([0.5, -0.3, 0.2, 0.1]) + 0.3 * rng.standard_normal(400)
    r = trainbr(MLPProblem(X, t, 20), nguyen_widrow_init(4, 20, 0), epochs=300)
    assert r.gamma < 0.25 * r.record.attrs["n_weights"], r.gamma  # 141 weights


# ---------------------------------------------------------------- determinism & record
def test_same_seed_bitwise_same_weights():
    X, t = _data(300)
    runs = []
    for _ in range(2):
        w0 = nguyen_widrow_init(3, 6, np.random.default_rng(42))
        runs.append(trainbr(MLPProblem(X, t, 6), w0, epochs=20).weights.numpy())
    assert runs[0].tobytes() == runs[1].tobytes()
    other = nguyen_widrow_init(3, 6, 43).numpy()
    assert not np.array_equal(other, nguyen_widrow_init(3, 6, 42).numpy())


def test_record_contents_and_stop_reasons():
    X, t = _data(200)
    p = MLPProblem(X, t, 5)
    r = trainbr(p, nguyen_widrow_init(3, 5, 0), epochs=7, stall_tol=0)
    rec = r.record
    assert r.stop_reason == rec.attrs["stop_reason"] == "epochs"
    assert rec.sizes["epoch"] == 8
    for v in ("F", "E_D", "E_W", "alpha", "beta", "gamma", "mu", "time_s", "grad_norm"):
        assert "units" in rec[v].attrs and "long_name" in rec[v].attrs
        assert np.isfinite(rec[v].values[1:]).all()
    assert np.all(np.diff(rec.time_s.values) >= 0)
    for k in ("n_weights", "n_samples", "gamma_final", "sse", "ssw", "sse_percent"):
        assert k in rec.attrs
    np.testing.assert_allclose(rec.attrs["sse_percent"],
                               100 * rec.E_D.values[-1] / float(p.t @ p.t))
    # after every Bayesian update F = n/2 (the identity that makes F useless for "stall")
    np.testing.assert_allclose(rec.F.values[1:], 100.0, rtol=1e-12)
    r = trainbr(p, nguyen_widrow_init(3, 5, 0), epochs=1000, min_grad=1e30)
    assert r.stop_reason == "min_grad"
    r = trainbr(p, nguyen_widrow_init(3, 5, 0), epochs=2000, stall_tol=1e-3, stall_window=5)
    assert r.stop_reason == "stall" and r.record.sizes["epoch"] < 2001
