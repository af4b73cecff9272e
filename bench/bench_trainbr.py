"""Benchmark of roadpipe.estimators.trainbr (BR-LM) on the paper's 1-20-1 NARX, 15+15 delays (641 weights).

Plain script; prints medians and ratios, asserts nothing about time.

1. N = 2048 and N = 16384 rows (2 torch threads, then 1 thread): median time per BR-LM
   iteration (epoch) and, in the same run, the floor of one iteration: one JᵀJ of a
   Jacobian of the same size plus one Cholesky factorisation and solve of size N_w
   (project issue 11, goal ratio <= 1.3).  The JᵀJ of the floor is the fastest of
   torch's blocked SYRK (``roadpipe.estimators.trainbr.gram_lower``, what trainbr uses),
   ``scipy.linalg.blas.dsyrk`` on the Fortran-ordered J, and a torch GEMM ``J.T @ J``,
   all timed first and all printed.  The machine is shared, so the floor is measured
   *interleaved* with the training: once after every epoch, from trainbr's callback (the
   callback's own time is taken out of the epoch times).
2. N = 16384: a full training run capped at ``FULL_EPOCHS`` epochs (or an earlier stop).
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

from roadpipe.estimators.narx import delay_design, fit, narx_network
from roadpipe.estimators.trainbr import (MLPProblem, _chol_solve, gram_lower, mlp_forward,
                              nguyen_widrow_init, trainbr)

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


def _openblas_threads(n):
    """Give scipy's OpenBLAS ``n`` threads, as torch has (its default is one per core)."""
    import ctypes
    import glob
    import os

    import scipy
    libs = glob.glob(os.path.join(os.path.dirname(scipy.__file__), os.pardir, "scipy.libs",
                                  "libscipy_openblas*.so*"))
    for lib in libs:
        f = getattr(ctypes.CDLL(lib), "scipy_openblas_set_num_threads", None)
        if f is not None:
            f(int(n))
            return True
    return False


def syrk_candidates(J):
    """JᵀJ (lower triangle) implementations for the floor, on the same Fortran J."""
    from scipy.linalg.blas import dsyrk
    _openblas_threads(torch.get_num_threads())
    Jn = J.numpy()  # Fortran-ordered (N, N_w) view, no copy
    assert Jn.flags.f_contiguous
    return {
        "torch blocked SYRK (trainbr)": lambda: gram_lower(J.T),
        "scipy dsyrk": lambda: torch.from_numpy(dsyrk(1.0, Jn, trans=1, lower=1)),
        "torch GEMM J.T@J": lambda: J.T @ J,
    }


def iteration_bench(problem, epochs=ITER_EPOCHS):
    """Median epoch time and median floor (JᵀJ + Cholesky + solve), interleaved."""
    w0 = nguyen_widrow_init(problem.n_in, problem.n_hidden, 1)
    e, J = problem.residual_and_jacobian(w0)  # the floor's Jacobian: same N x N_w
    g = J.T @ e
    cands = syrk_candidates(J)
    syrk_ms = {k: [] for k in cands}
    for _ in range(5):  # interleaved, so the load hits all candidates alike
        for k, f in cands.items():
            syrk_ms[k].append(median_ms(f, reps=1))
    syrk_ms = {k: statistics.median(v) for k, v in syrk_ms.items()}
    best = min(syrk_ms, key=syrk_ms.get)
    syrk = cands[best]
    if "scipy" not in best:
        _openblas_threads(1)  # no idle OpenBLAS workers spinning beside torch's threads

    def floor():
        A = syrk()
        A.diagonal().add_(1e-3)
        L, _ = torch.linalg.cholesky_ex(A)
        _chol_solve(L, g)

    floor()
    floor_ms, cb_s = [], []

    def callback(epoch, row):
        t0 = time.perf_counter()
        floor_ms.append(median_ms(floor, reps=1))
        cb_s.append(time.perf_counter() - t0)

    res = trainbr(problem, w0, epochs=epochs, stall_tol=0, callback=callback)
    # row k is stamped at the end of epoch k; the callback for row k runs inside epoch k+1
    ts = np.diff(res.record.time_s.values)[:-1] - np.asarray(cb_s[:-2])
    it = 1e3 * float(np.median(ts[1:]))  # epoch 1 (alpha = 0: no gamma) left out
    fl = float(np.median(floor_ms))
    n_trials = float(np.median(res.record.n_trials.values[2:-1]))
    return it, fl, syrk_ms, best, n_trials, len(ts) - 1


def report(problem, epochs, label):
    it, fl, syrk_ms, best, nt, ne = iteration_bench(problem, epochs)
    cands = ", ".join(f"{k} {v:.1f} ms" for k, v in syrk_ms.items())
    print(f"N={problem.n_samples} ({label}): BR-LM iteration median {it:.1f} ms; floor (JᵀJ + "
          f"Cholesky solve) median {fl:.1f} ms; ratio {it / fl:.2f} (goal <= 1.3)  "
          f"[N_w={problem.n_weights}, {ne} epochs, median {nt:.0f} mu trials/epoch; "
          f"JᵀJ candidates: {cands}; floor uses {best}]")
    return it, fl


def main():
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, float64")
    p2, m, us, zs = problem_for(1)
    assert p2.n_weights == 641 and p2.n_samples == 2048
    p16, *_ = problem_for(8, seed=1)
    assert p16.n_samples == 16384
    for threads in (2, 1):
        torch.set_num_threads(threads)
        report(p2, ITER_EPOCHS, f"{threads} thread{'s' * (threads > 1)}")
        report(p16, 12, f"{threads} thread{'s' * (threads > 1)}")
    torch.set_num_threads(2)
    nw = p16.n_weights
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
