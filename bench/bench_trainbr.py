"""Benchmark of roadpipe.trainbr (BR-LM) on the paper's 1-20-1 NARX, 15+15 delays (641 weights).

Plain script; prints medians and ratios, asserts nothing about time.

1. N = 2048 rows: median time per BR-LM iteration (epoch) and, in the same run, the
   irreducible work of one iteration (forming JᵀJ for that J plus one Cholesky
   factorisation and solve of size N_w); ratio, goal <= 1.3.
2. N = 16384 rows: the same, plus a full training run capped at ``FULL_EPOCHS`` epochs
   (or an earlier stop criterion).
3. BR-LM on the N = 2048 problem to a stop criterion or ``BR_CAP`` epochs, then Adam (full
   batch, lr 1e-2, same initial weights) until it reaches BR-LM's final training MSE (capped at ``ADAM_CAP`` steps); both times and the ratio.
4. closed_loop simulation of 2048 samples.

Data: a random input low-pass filtered (AR(1), pole 0.9) and a nonlinear "profile" target
z(t) = 0.8 z(t-1) - 0.2 z(t-2) + tanh(u(t)) + 0.2 u(t-1)**2 + small noise, records of 2048 + 15
samples so each gives 2048 complete rows.
"""

import statistics
import time

import numpy as np
import torch

from roadpipe.narx import delay_design, fit, narx_network
from roadpipe.trainbr import MLPProblem, mlp_forward, nguyen_widrow_init, trainbr

torch.set_num_threads(2)
FULL_EPOCHS = 60
ADAM_CAP = 5000
BR_CAP = 200
ITER_EPOCHS = 15


def make_records(n_records, rng, T=2048 + 15):
    us, zs = [], []
    for _ in range(n_records):
        w = rng.standard_normal(T)
        u = np.zeros(T)
        for t in range(1, T):
            u[t] = 0.9 * u[t - 1] + w[t]
        u /= u.std()
        z = np.zeros(T)
        for t in range(2, T):
            z[t] = 0.8 * z[t - 1] - 0.2 * z[t - 2] + np.tanh(u[t]) + 0.2 * u[t - 1] ** 2
        z += 0.01 * z.std() * rng.standard_normal(T)
        us.append(u[:, None])
        zs.append(z)
    return us, zs


def problem_for(n_records, seed=0):
    rng = np.random.default_rng(seed)
    us, zs = make_records(n_records, rng)
    m = narx_network(["u"], 15, n_hidden=20)
    # scale like fit() does (mapminmax on all samples)
    allu, allz = np.concatenate(us), np.concatenate(zs)
    umin, umax, zmin, zmax = allu.min(0), allu.max(0), allz.min(), allz.max()
    su = [2 * (u - umin) / (umax - umin) - 1 for u in us]
    sz = [2 * (z - zmin) / (zmax - zmin) - 1 for z in zs]
    X, t, _, _ = delay_design(su, sz, m.input_delays, m.feedback_delays)
    return MLPProblem(X, t, 20), m, us, zs


def median_ms(f, reps=10):
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(ts)


def iteration_bench(problem, epochs=ITER_EPOCHS, **kw):
    w0 = nguyen_widrow_init(problem.n_in, problem.n_hidden, 1)
    res = trainbr(problem, w0, epochs=epochs, stall_tol=0, **kw)
    ts = np.diff(res.record.time_s.values)[:-1]  # last row: final-gradient bookkeeping
    it = 1e3 * float(np.median(ts))
    n_trials = float(np.mean(res.record.n_trials.values[1:-1]))
    e, J = problem.residual_and_jacobian(res.weights)
    nw = J.shape[1]
    g = J.T @ e

    def irreducible():
        A = J.T @ J
        A.diagonal().add_(1e-3)
        L = torch.linalg.cholesky(A)
        torch.cholesky_solve(g.unsqueeze(1), L)

    irr = median_ms(irreducible)
    return it, irr, res, nw, n_trials


def main():
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, float64")
    p2, m, us, zs = problem_for(1)
    assert p2.n_weights == 641 and p2.n_samples == 2048
    it, irr, _, nw, nt = iteration_bench(p2)
    print(f"N={p2.n_samples}: BR-LM iteration median {it:.1f} ms; JᵀJ+chol {irr:.1f} ms; "
          f"ratio {it / irr:.2f} (goal <= 1.3)  [N_w={nw}, median over {ITER_EPOCHS - 1} epochs, "
          f"{nt:.1f} mu trials/epoch]")
    torch.set_num_threads(1)
    it1, irr1, *_ = iteration_bench(p2)
    torch.set_num_threads(2)
    print(f"N={p2.n_samples} (1 thread): BR-LM iteration median {it1:.1f} ms; JᵀJ+chol "
          f"{irr1:.1f} ms; ratio {it1 / irr1:.2f}")

    p16, *_ = problem_for(8, seed=1)
    it, irr, _, nw, nt = iteration_bench(p16, epochs=12)
    print(f"N={p16.n_samples}: BR-LM iteration median {it:.1f} ms; JᵀJ+chol {irr:.1f} ms; "
          f"ratio {it / irr:.2f} (goal <= 1.3)  [{nt:.1f} mu trials/epoch]")
    w0 = nguyen_widrow_init(30, 20, 1)
    t0 = time.perf_counter()
    res16 = trainbr(p16, w0, epochs=FULL_EPOCHS)
    dt = time.perf_counter() - t0
    rec = res16.record
    print(f"N={p16.n_samples}: full BR-LM run {dt:.1f} s, {rec.sizes['epoch'] - 1} epochs "
          f"(cap {FULL_EPOCHS}), stop '{res16.stop_reason}', gamma {rec.attrs['gamma_final']:.1f}"
          f"/{nw}, SSE {rec.attrs['sse']:.4g}, SSW {rec.attrs['ssw']:.4g}, "
          f"sse_percent {rec.attrs['sse_percent']:.4f} %")

    # BR-LM vs Adam on N = 2048
    w0 = nguyen_widrow_init(30, 20, 1)
    t0 = time.perf_counter()
    res = trainbr(p2, w0, epochs=BR_CAP)
    t_br = time.perf_counter() - t0
    mse_br = res.record.attrs["sse"] / p2.n_samples
    print(f"N=2048: BR-LM to stop '{res.stop_reason}' after {res.record.sizes['epoch'] - 1} "
          f"epochs: {t_br:.2f} s, training MSE (scaled) {mse_br:.3e}, "
          f"gamma {res.gamma:.1f}/641")
    w = w0.clone().requires_grad_(True)
    opt = torch.optim.Adam([w], lr=1e-2)
    t0 = time.perf_counter()
    reached = None
    best = np.inf
    for k in range(1, ADAM_CAP + 1):
        opt.zero_grad()
        r = mlp_forward(w, p2.X, 20) - p2.t
        loss = (r * r).mean()
        loss.backward()
        opt.step()
        lv = float(loss.detach())
        best = min(best, lv)
        if lv <= mse_br:
            reached = k
            break
    t_adam = time.perf_counter() - t0
    if reached:
        print(f"N=2048: Adam (lr 1e-2, full batch) reached BR-LM's MSE after {reached} steps: "
              f"{t_adam:.2f} s; Adam/BR-LM time ratio {t_adam / t_br:.2f}")
    else:
        print(f"N=2048: Adam (lr 1e-2, full batch) did NOT reach BR-LM's MSE {mse_br:.3e} in "
              f"{ADAM_CAP} steps ({t_adam:.2f} s; best MSE {best:.3e}, "
              f"{best / mse_br:.1f}x BR-LM's); time ratio >= {t_adam / t_br:.2f}")

    # closed-loop simulation speed
    model, _ = fit(m, us, zs, seed=0, epochs=5)
    u = us[0]
    cl = median_ms(lambda: model.predict(u, "closed_loop"), reps=7)
    ol = median_ms(lambda: model.predict(u, "open_loop", true_output=zs[0]), reps=7)
    print(f"closed_loop simulation of {u.shape[0]} samples: median {cl:.1f} ms "
          f"(open_loop batch {ol:.1f} ms)")


if __name__ == "__main__":
    main()
