"""Bayesian-regularised Levenberg–Marquardt training (MATLAB ``trainbr``).

The objective is (paper Eq. 11; MacKay 1992; Foresee and Hagan 1997)

    F(w) = beta * E_D + alpha * E_W,   E_D = sum(e**2),   E_W = sum(w**2)

with residual vector ``e(w)`` (network output minus target, in the scaled units the
network is trained in) and flat parameter vector ``w``.  One epoch:

1. Jacobian ``J = de/dw`` (N x N_w) at the current weights, then ``JᵀJ`` and ``Jᵀe``
   once per epoch (reused for every mu retry and for gamma).  Only the lower triangle of
   ``JᵀJ`` is formed (a SYRK: :func:`gram_lower`, scipy's OpenBLAS ``dsyrk`` on one
   thread, a blocked torch SYRK otherwise); :class:`MLPProblem` builds J in cache-sized
   row blocks that go straight into the SYRK (never storing the whole J), gets ``Jᵀe`` in
   closed form and reuses the forward pass of the accepted trial.
2. Levenberg–Marquardt step (paper Eq. 10, regularised form)
   ``dw = -(beta JᵀJ + (mu + alpha) I)^-1 (beta Jᵀe + alpha w)`` by a Cholesky solve
   (one factorisation per mu tried: the shifts differ, and one eigendecomposition that
   would serve all of them costs over ten Choleskys at N_w = 641 — measured).  If F falls the step is accepted and ``mu <- mu * mu_dec`` (floored at 1e-20 as
   MATLAB); otherwise ``mu <- mu * mu_inc`` and only the solve is repeated, until
   ``mu > mu_max``.
3. After an accepted step the effective number of parameters
   ``gamma = N_w - alpha * tr[(beta JᵀJ + alpha I)^-1]`` is computed with the ``JᵀJ``
   of this epoch (i.e. at the pre-step weights, as MATLAB's trainbr of the NN toolbox's
   older releases does; newer releases recompute ``jj`` at the accepted weights first;
   one Cholesky factor plus LAPACK potri, or dtrtri with one thread, for the trace of
   the inverse), then
   ``alpha = gamma / (2 E_W)``, ``beta = (n - gamma) / (2 E_D)`` at the new weights
   and F is re-evaluated with the new hyper-parameters.

Initialisation (roadpipe's decision): ``alpha = 0, beta = 1`` as in Foresee and Hagan
(1997, "we choose alpha = 0, beta = 1"), the Bayesian update happening after the first
accepted step.  With ``alpha = 0`` the trace term vanishes, so the first update gives
``gamma = N_w``, ``alpha = N_w / (2 E_W)``, ``beta = (n - N_w) / (2 E_D)`` — the same
values older MATLAB trainbr used for its initialisation, only one step later.  If
``n - gamma <= 0`` (fewer samples than weights) beta is left unchanged.

Stop reasons (``TrainBRResult.stop_reason`` and ``record.attrs["stop_reason"]``):

- ``"epochs"``   — the epoch cap was reached;
- ``"mu_max"``   — no step lowered F before mu exceeded ``mu_max`` (MATLAB's usual end);
- ``"min_grad"`` — ``||grad F|| = ||2 (beta Jᵀe + alpha w)|| < min_grad``;
- ``"stall"``    — roadpipe's addition, not in MATLAB: over the last ``stall_window``
  epochs the relative changes of E_D and of E_W are both ``<= stall_tol`` and
  ``|gamma_k - gamma_{k-w}| <= stall_tol * N_w`` (``stall_tol=0`` disables it, which
  reproduces MATLAB's behaviour).  F itself is no stall signal: after every Bayesian
  update ``F = beta E_D + alpha E_W = (n - gamma)/2 + gamma/2 = n/2`` exactly;
- ``"time"``     — ``max_time_s`` exceeded (MATLAB ``trainParam.time``).

Two ways to supply the model:

- :class:`MLPProblem` — the fast path for the single-hidden-layer tanh network used by
  :mod:`roadpipe.estimators.narx`, with the closed-form Jacobian
  ``d out/d W2 = h``, ``d out/d b2 = 1``, ``d out/d b1 = W2 (1 - h²)``,
  ``d out/d W1 = (W2 (1 - h²)) ⊗ x``;
- :class:`FunctionProblem` — any ``residual(w) -> e`` written in torch, Jacobian by
  ``torch.func.jacfwd`` (or ``jacrev``); :func:`module_problem` wraps any
  ``torch.nn.Module`` through ``torch.func.functional_call``.

Flat MLP weight layout (also the order of ``nn.Sequential(Linear, Tanh, Linear)``'s
``parameters()``): ``[W1 (n_hidden x n_in, row-major), b1 (n_hidden), W2 (n_hidden),
b2 (1)]``, so ``N_w = n_hidden * n_in + 2 n_hidden + 1``.

Training record (``xarray.Dataset``, dim ``epoch``; row ``k`` is the state after ``k``
epochs, row 0 the initial state): F, E_D, E_W, alpha, beta, gamma, mu, time_s,
grad_norm, n_trials (Cholesky solves tried in the epoch), with attrs stop_reason, n_weights, n_samples, gamma_final, sse, ssw,
sse_percent, duration_s.

Table 4 of the paper: its "SSE" and "SSW" columns read like MATLAB trainbr's printed
``SSE`` (E_D on the mapminmax-scaled targets) and ``SSW`` (E_W); roadpipe stores them as
``attrs["sse"]`` and ``attrs["ssw"]`` and in addition ``sse_percent = 100 * E_D /
sum(t**2)`` on the scaled targets (roadpipe's normalised definition).  ENOP is
``gamma_final / n_weights``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np
import torch
import xarray as xr

__all__ = [
    "MLPProblem",
    "FunctionProblem",
    "module_problem",
    "TrainBRResult",
    "trainbr",
    "mlp_n_weights",
    "mlp_unpack",
    "mlp_forward",
    "nguyen_widrow_init",
    "gram_lower",
]

DTYPE = torch.float64


# --------------------------------------------------------------------------- MLP helpers
def mlp_n_weights(n_in: int, n_hidden: int) -> int:
    """Number of weights and biases of an ``n_in``-``n_hidden``-1 tanh/linear MLP."""
    return n_hidden * n_in + 2 * n_hidden + 1


def mlp_unpack(w: torch.Tensor, n_in: int, n_hidden: int):
    """Split a flat weight vector into ``(W1 [H, P], b1 [H], W2 [H], b2 [1])`` views."""
    if w.shape != (mlp_n_weights(n_in, n_hidden),):
        raise ValueError(
            f"weight vector has shape {tuple(w.shape)}, expected ({mlp_n_weights(n_in, n_hidden)},)"
        )
    i = n_hidden * n_in
    W1 = w[:i].reshape(n_hidden, n_in)
    b1 = w[i : i + n_hidden]
    W2 = w[i + n_hidden : i + 2 * n_hidden]
    b2 = w[i + 2 * n_hidden :]
    return W1, b1, W2, b2


def mlp_forward(w: torch.Tensor, X: torch.Tensor, n_hidden: int) -> torch.Tensor:
    """Output ``tanh(X W1ᵀ + b1) W2 + b2`` of the MLP for design matrix ``X`` [N, P]."""
    W1, b1, W2, b2 = mlp_unpack(w, X.shape[1], n_hidden)
    h = torch.tanh(torch.addmm(b1, X, W1.T))
    return h @ W2 + b2


def nguyen_widrow_init(
    n_in: int, n_hidden: int, rng: np.random.Generator | int | None = 0
) -> torch.Tensor:
    """Nguyen–Widrow initial weights for inputs scaled to [-1, 1] (as MATLAB ``initnw``).

    Hidden layer: random unit-norm weight rows scaled by ``0.7 * n_hidden**(1/n_in)``,
    biases spread evenly over ``[-magw, magw]`` with the sign of the first weight; the
    linear output layer gets uniform ``[-1, 1]`` values (MATLAB ``rands``).  Randomness
    only from a ``numpy.random.Generator`` (an int is used as its seed), so the same seed
    gives bitwise the same weights.
    """
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    magw = 0.7 * n_hidden ** (1.0 / n_in)
    W1 = rng.uniform(-1.0, 1.0, size=(n_hidden, n_in))
    W1 = magw * W1 / np.linalg.norm(W1, axis=1, keepdims=True)
    if n_hidden > 1:
        b1 = magw * np.linspace(-1.0, 1.0, n_hidden) * np.sign(W1[:, 0])
    else:
        b1 = np.zeros(1)
    W2 = rng.uniform(-1.0, 1.0, size=n_hidden)
    b2 = rng.uniform(-1.0, 1.0, size=1)
    return torch.from_numpy(np.concatenate([W1.ravel(), b1, W2, b2]).astype(np.float64))


# --------------------------------------------------------------------------- problems
class Problem(Protocol):
    """What :func:`trainbr` needs: the residual and its Jacobian ``de/dw``."""

    n_samples: int

    def residual(self, w: torch.Tensor) -> torch.Tensor: ...

    def residual_and_jacobian(self, w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]: ...


class MLPProblem:
    """Residual ``e = mlp(w, X) - t`` of a 1-hidden-layer tanh MLP, analytic Jacobian.

    Parameters
    ----------
    X : array_like, shape (N, P)
        Design matrix (tapped-delay inputs, already scaled) [-].
    t : array_like, shape (N,)
        Targets (scaled) [-].
    n_hidden : int
        Number of tanh neurons.
    chunk_rows : int
        Rows of the Jacobian built at a time by :meth:`normal_equations` with one torch
        thread (the block stays in cache while it is multiplied into ``JᵀJ``; the full
        ``N x N_w`` Jacobian is never stored).  With more threads J is built whole into
        a buffer kept for the next epoch.
    """

    def __init__(self, X, t, n_hidden: int, chunk_rows: int = 1024):
        self.X = torch.as_tensor(X, dtype=DTYPE).contiguous()
        self.t = torch.as_tensor(t, dtype=DTYPE).reshape(-1).contiguous()
        if self.X.ndim != 2 or self.X.shape[0] != self.t.shape[0]:
            raise ValueError("X must be (N, P) and t (N,)")
        self.n_hidden = int(n_hidden)
        self.n_samples = int(self.t.shape[0])
        self.n_in = int(self.X.shape[1])
        self.n_weights = mlp_n_weights(self.n_in, self.n_hidden)
        self.chunk_rows = max(1, int(chunk_rows))
        self._XT = None  # Xᵀ (P, N), made on first use
        self._buf = None  # reused Jacobian block (row-major Jᵀ rows of one chunk)
        self._last = None  # (w, h, e) of the last forward pass

    def _forward(self, w: torch.Tensor):
        last = self._last
        if last is not None and last[0].shape == w.shape and torch.equal(last[0], w):
            return last[1], last[2]
        W1, b1, W2, b2 = mlp_unpack(w, self.n_in, self.n_hidden)
        h = torch.tanh(torch.addmm(b1, self.X, W1.T))  # (N, H)
        e = h @ W2 + b2 - self.t
        self._last = (w.detach().clone(), h, e)
        return h, e

    def residual(self, w: torch.Tensor) -> torch.Tensor:
        return self._forward(w)[1].clone()

    def _fill_jt(self, Jt, h, d, r0, r1):
        """Rows ``r0:r1`` of the Jacobian, transposed, into ``Jt`` (N_w, r1 - r0)."""
        H, P, m = self.n_hidden, self.n_in, r1 - r0
        if self._XT is None:
            self._XT = self.X.T.contiguous()
        dT = d[r0:r1].T.contiguous()  # (H, m): contiguous inputs for the broadcast product
        torch.mul(dT.unsqueeze(1), self._XT[:, r0:r1].unsqueeze(0),
                  out=Jt[: H * P].view(H, P, m))
        Jt[H * P : H * P + H] = dT
        Jt[H * P + H : H * P + 2 * H] = h[r0:r1].T
        Jt[-1] = 1.0

    def residual_and_jacobian(self, w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Residual (N,) and Jacobian (N, N_w); the Jacobian is Fortran-ordered (a view
        of a row-major ``Jᵀ``), so ``J.T @ J`` and ``J.T @ e`` need no copy."""
        h, e = self._forward(w)
        W2 = w[self.n_hidden * self.n_in + self.n_hidden : self.n_hidden * (self.n_in + 2)]
        d = (1.0 - h * h) * W2  # d out / d b1, (N, H)
        Jt = torch.empty(self.n_weights, self.n_samples, dtype=DTYPE)
        self._fill_jt(Jt, h, d, 0, self.n_samples)
        return e.clone(), Jt.T

    def _residual_d_jte(self, w: torch.Tensor):
        h, e = self._forward(w)
        H, P = self.n_hidden, self.n_in
        d = (1.0 - h * h) * w[H * P + H : H * P + 2 * H]  # d out / d b1, (N, H)
        de = d * e.unsqueeze(1)
        Jte = torch.cat([(de.T @ self.X).reshape(-1), de.sum(0), h.T @ e, e.sum().reshape(1)])
        return h, e, d, Jte

    def residual_and_jte(self, w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Residual and ``Jᵀe`` in closed form (no Jacobian is built)."""
        _, e, _, Jte = self._residual_d_jte(w)
        return e.clone(), Jte

    def normal_equations(self, w: torch.Tensor, backend: str = "torch"):
        """``(e, G, Jᵀe)`` with ``G`` the lower triangle of ``JᵀJ`` (upper part zero).

        The Jacobian is built ``chunk_rows`` rows at a time into a reused buffer and each
        block is multiplied into ``G`` at once (blocked SYRK, :func:`gram_lower`), so the
        N x N_w Jacobian never goes through main memory; ``Jᵀe`` comes in closed form.
        The forward pass of the last :meth:`residual` call is reused when ``w`` is the
        same (the accepted LM trial).
        """
        h, e, d, Jte = self._residual_d_jte(w)
        N, nw = self.n_samples, self.n_weights
        # With several torch threads every op is an OpenMP region, and on a shared machine
        # each region can wait a scheduler slice for a descheduled worker: chunks of 1024
        # rows made the 2-thread normal equations 2-3x slower (measured), so one block.
        B = min(self.chunk_rows if torch.get_num_threads() == 1 else N, N)
        if self._buf is None or self._buf.numel() < nw * B:
            self._buf = torch.empty(nw * B, dtype=DTYPE)
        G = _new_gram(nw, backend)
        for r0 in range(0, N, B):
            r1 = min(r0 + B, N)
            Jt = self._buf[: nw * (r1 - r0)].view(nw, r1 - r0)
            self._fill_jt(Jt, h, d, r0, r1)
            gram_lower(Jt, out=G, accumulate=r0 > 0, backend=backend)
        return e.clone(), G, Jte


class FunctionProblem:
    """Generic residual ``residual(w) -> e`` (torch), Jacobian by ``torch.func``.

    Parameters
    ----------
    residual_fn : callable
        Maps a flat float64 weight vector (N_w,) to the residual vector (N,).
    mode : {"fwd", "rev", "auto"}
        ``torch.func.jacfwd`` or ``jacrev``; ``"auto"`` picks forward mode when the
        residual is longer than the weight vector (the usual case).
    """

    def __init__(self, residual_fn: Callable[[torch.Tensor], torch.Tensor], mode: str = "auto"):
        self.residual_fn = residual_fn
        self.mode = mode
        self.n_samples = -1

    def residual(self, w: torch.Tensor) -> torch.Tensor:
        e = self.residual_fn(w).reshape(-1)
        self.n_samples = int(e.shape[0])
        return e

    def residual_and_jacobian(self, w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        e = self.residual(w)
        mode = self.mode
        if mode == "auto":
            mode = "fwd" if e.shape[0] >= w.shape[0] else "rev"
        jac = torch.func.jacfwd if mode == "fwd" else torch.func.jacrev
        J = jac(lambda v: self.residual_fn(v).reshape(-1))(w)
        return e, J


def module_problem(module: torch.nn.Module, inputs: torch.Tensor, targets: torch.Tensor):
    """Wrap a ``torch.nn.Module`` as a :class:`FunctionProblem` via ``functional_call``.

    Returns
    -------
    problem : FunctionProblem
        Residual ``module(inputs).reshape(-1) - targets.reshape(-1)``.
    w0 : torch.Tensor
        The module's current parameters, flattened in ``named_parameters()`` order.
    unflatten : callable
        Flat vector -> ``{name: tensor}`` dict (e.g. for ``load_state_dict``).
    """
    names, shapes, sizes = [], [], []
    for name, p in module.named_parameters():
        names.append(name)
        shapes.append(p.shape)
        sizes.append(p.numel())
    w0 = torch.cat([p.detach().reshape(-1).to(DTYPE) for p in module.parameters()])
    tgt = torch.as_tensor(targets, dtype=DTYPE).reshape(-1)

    def unflatten(w):
        return {n: c.reshape(s) for n, c, s in zip(names, torch.split(w, sizes), shapes)}

    def residual(w):
        out = torch.func.functional_call(module, unflatten(w), (inputs,))
        return out.reshape(-1) - tgt

    return FunctionProblem(residual), w0, unflatten


# --------------------------------------------------------------------------- trainer
@dataclass
class TrainBRResult:
    """Outcome of :func:`trainbr`.

    Attributes
    ----------
    weights : torch.Tensor
        Trained flat weight vector (N_w,).
    record : xarray.Dataset
        Per-epoch training record (see module docstring).
    stop_reason : str
        One of ``"epochs"``, ``"mu_max"``, ``"min_grad"``, ``"stall"``, ``"time"``.
    """

    weights: torch.Tensor
    record: xr.Dataset
    stop_reason: str

    @property
    def gamma(self) -> float:
        return float(self.record.attrs["gamma_final"])


_GRAM_BLOCKS = 4  # column blocks of the torch blocked SYRK (4-8 measured best at N_w = 641)


def _block_edges(n: int, nb: int = _GRAM_BLOCKS) -> list[int]:
    return sorted(set(np.linspace(0, n, min(nb, n) + 1).round().astype(int).tolist()))


def _openblas_set_threads_local():
    """scipy's OpenBLAS ``openblas_set_num_threads_local`` (ctypes), or None."""
    global _OB_SET
    if _OB_SET is False:
        try:
            import ctypes
            import glob
            import os

            import scipy
            import scipy.linalg.blas  # noqa: F401  (loads the library)
            f = None
            for lib in sorted(glob.glob(os.path.join(os.path.dirname(scipy.__file__), os.pardir,
                                                     "scipy.libs", "libscipy_openblas*.so*"))):
                f = getattr(ctypes.CDLL(lib), "openblas_set_num_threads_local", None)
                if f is not None:
                    f.restype = ctypes.c_int
                    f.argtypes = [ctypes.c_int]
                    break
            _OB_SET = f
        except Exception:  # noqa: BLE001 - no usable scipy OpenBLAS: torch backend
            _OB_SET = None
    return _OB_SET


_OB_SET = False  # not looked up yet


def _gram_backend(requested: str) -> str:
    """``"openblas"`` (scipy ``dsyrk``) or ``"torch"`` (blocked SYRK, MKL GEMMs).

    ``"auto"``: OpenBLAS's SYRK when torch runs one thread (measured 10-25 % faster
    than the torch blocked SYRK on one core) and scipy's OpenBLAS can be held to one
    thread for the call; the torch backend otherwise — with two or more threads, torch's
    OpenMP and OpenBLAS's own pool spin-wait against each other (an epoch 2-3x slower).
    """
    if requested == "auto":
        ok = torch.get_num_threads() == 1 and _openblas_set_threads_local() is not None
        return "openblas" if ok else "torch"
    if requested not in ("torch", "openblas"):
        raise ValueError(f"gram_backend must be 'auto', 'torch' or 'openblas', not {requested!r}")
    return requested


def _new_gram(n: int, backend: str) -> torch.Tensor:
    # Fortran order for dsyrk (updated in place); torch.linalg.cholesky takes either
    return torch.zeros(n, n, dtype=DTYPE).T if backend == "openblas" else torch.zeros(n, n, dtype=DTYPE)


def gram_lower(Jt: torch.Tensor, out: torch.Tensor | None = None,
               accumulate: bool = False, backend: str = "torch") -> torch.Tensor:
    """Lower triangle of ``Jt @ Jt.T`` (= ``JᵀJ`` for ``Jt = J.T``), a SYRK.

    ``Jt`` is (N_w, N) in either memory order (``J.T`` of a Fortran-ordered J is
    row-major, of a C-ordered J column-major; neither is copied by the torch backend).
    ``accumulate`` adds to ``out`` instead of overwriting it.  Entries above the diagonal
    are not touched (zero for a fresh result) except inside the torch backend's diagonal
    blocks.

    ``backend="torch"``: blocked SYRK — row block ``[a, b)`` gets ``Jt[a:b] @ Jt[:b].T``
    (one MKL GEMM each), 5/8 of a full GEMM's work with 4 blocks.
    ``backend="openblas"``: ``scipy.linalg.blas.dsyrk`` in place on a Fortran-ordered
    ``out`` (as made for this backend when ``out`` is None).
    """
    n = Jt.shape[0]
    if out is None:
        out = _new_gram(n, backend)
        accumulate = False
    if backend == "openblas":
        from scipy.linalg.blas import dsyrk
        a = Jt.detach().numpy()
        c = out.numpy()
        if not c.flags.f_contiguous:
            raise ValueError("the openblas backend needs a Fortran-ordered out")
        if a.T.flags.f_contiguous:
            r = dsyrk(1.0, a.T, beta=1.0 if accumulate else 0.0, c=c, trans=1, lower=1,
                      overwrite_c=1)
        else:
            r = dsyrk(1.0, a, beta=1.0 if accumulate else 0.0, c=c, trans=0, lower=1,
                      overwrite_c=1)
        if not np.shares_memory(r, c):
            c[...] = r
        return out
    e = _block_edges(n)
    for a, b in zip(e[:-1], e[1:]):
        out[a:b, :b].addmm_(Jt[a:b], Jt[:b].T, beta=1.0 if accumulate else 0.0)
    return out


def _normal_equations(problem, w, backend="torch"):
    """``(e, G, Jᵀe)``, G the lower triangle of JᵀJ, from any :class:`Problem`."""
    ne = getattr(problem, "normal_equations", None)
    if ne is not None:
        return ne(w, backend=backend)
    e, J = problem.residual_and_jacobian(w)
    return e, gram_lower(J.T, backend=backend), J.T @ e


def _trace_inv_chol(L: torch.Tensor, backend: str = "torch") -> float:
    """``tr(A^-1)`` from the Cholesky factor L of A (upper triangle of L zero).

    torch: LAPACK potri (``L^-1`` and ``L^-T L^-1``, diagonal summed; measured faster
    than ``||L^-1||_F^2`` by a triangular solve with the identity).  openblas: dtrtri,
    then ``||L^-1||_F^2`` (measured ~30 % faster than potri on one thread).
    """
    if backend == "openblas":
        from scipy.linalg.lapack import dtrtri
        X, info = dtrtri(L.numpy(), lower=1)
        if info != 0:
            return math.nan
        return float(np.einsum("ij,ij->", X, X))
    return float(torch.cholesky_inverse(L).diagonal().sum())


def _trace_inv_spd(A: torch.Tensor, backend: str = "torch") -> float:
    """``tr(A^-1)`` of an SPD matrix (lower triangle read): one Cholesky, then
    :func:`_trace_inv_chol`."""
    L, info = torch.linalg.cholesky_ex(A)
    if int(info) != 0:
        return math.nan
    return _trace_inv_chol(L, backend)


def _chol_solve(L: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``A^-1 b`` for ``A = L Lᵀ`` by two triangular solves (faster than cholesky_solve
    for one right-hand side: no copy of L)."""
    y = torch.linalg.solve_triangular(L, b.unsqueeze(1), upper=False)
    return torch.linalg.solve_triangular(L.T, y, upper=True).squeeze(1)


_VAR_ATTRS = {
    "F": ("1", "regularised objective beta*E_D + alpha*E_W"),
    "E_D": ("1", "sum of squared errors on scaled targets (SSE)"),
    "E_W": ("1", "sum of squared weights (SSW)"),
    "alpha": ("1", "weight-decay hyper-parameter alpha"),
    "beta": ("1", "data-misfit hyper-parameter beta"),
    "gamma": ("1", "effective number of parameters gamma"),
    "mu": ("1", "Levenberg-Marquardt damping mu"),
    "time_s": ("s", "cumulative wall-clock training time"),
    "grad_norm": ("1", "Euclidean norm of the gradient of F"),
    "n_trials": ("1", "number of mu values (Cholesky solves) tried in the epoch"),
}


def trainbr(
    problem: Problem,
    w0: torch.Tensor,
    *,
    epochs: int = 1000,
    mu: float = 0.005,
    mu_dec: float = 0.1,
    mu_inc: float = 10.0,
    mu_max: float = 1e10,
    min_grad: float = 1e-7,
    stall_window: int = 10,
    stall_tol: float = 1e-9,
    max_time_s: float = math.inf,
    alpha0: float = 0.0,
    beta0: float = 1.0,
    callback: Callable[[int, dict], None] | None = None,
    num_threads: int | None = None,
    gram_backend: str = "auto",
) -> TrainBRResult:
    """Train by Bayesian-regularised Levenberg–Marquardt (MATLAB ``trainbr`` defaults).

    Parameters
    ----------
    problem : MLPProblem or FunctionProblem
        Supplies ``residual(w)`` and ``residual_and_jacobian(w)``.
    w0 : torch.Tensor
        Initial flat weights (N_w,), float64; not modified.
    epochs, mu, mu_dec, mu_inc, mu_max, min_grad
        As MATLAB ``trainbr`` (defaults 1000, 0.005, 0.1, 10, 1e10, 1e-7).
    stall_window, stall_tol
        roadpipe's stall criterion (module docstring); ``stall_tol=0`` disables it.
    max_time_s : float
        Wall-clock cap [s].
    alpha0, beta0 : float
        Initial hyper-parameters (Foresee and Hagan 1997: 0 and 1).
    callback : callable, optional
        Called as ``callback(epoch, row_dict)`` after every epoch.
    num_threads : int, optional
        torch intra-op threads for this call (restored afterwards).  Small problems
        (N * N_w below ~1e6) run much faster with 1 thread, and 1 is right whenever other
        jobs share the cores (e.g. ``snakemake -j2``): parked OpenMP threads then cost
        milliseconds per operation.  Default: leave torch's setting alone.
    gram_backend : {"auto", "torch", "openblas"}
        How ``JᵀJ`` is formed (see :func:`gram_lower`); ``"auto"`` takes scipy's
        OpenBLAS ``dsyrk`` (held to one thread for the call) when torch runs one thread,
        the torch blocked SYRK otherwise.  Results agree to rounding.

    Returns
    -------
    TrainBRResult
    """
    prev = torch.get_num_threads()
    if num_threads is not None:
        torch.set_num_threads(int(num_threads))
    ob_prev = None
    try:
        backend = _gram_backend(gram_backend)
        if backend == "openblas" and _openblas_set_threads_local() is not None:
            ob_prev = _openblas_set_threads_local()(torch.get_num_threads())
        return _trainbr(problem, w0, epochs, mu, mu_dec, mu_inc, mu_max, min_grad,
                        stall_window, stall_tol, max_time_s, alpha0, beta0, callback, backend)
    finally:
        if ob_prev is not None:
            _openblas_set_threads_local()(ob_prev)
        if num_threads is not None:
            torch.set_num_threads(prev)


def _trainbr(problem, w0, epochs, mu, mu_dec, mu_inc, mu_max, min_grad, stall_window,
             stall_tol, max_time_s, alpha0, beta0, callback, backend="torch") -> TrainBRResult:
    """The body of :func:`trainbr` (arguments as there).

    One function because it is the Levenberg-Marquardt iteration with its Bayesian
    regularisation update: one loop whose state is the algorithm's.
    """
    t_start = time.perf_counter()
    w = torch.as_tensor(w0, dtype=DTYPE).clone().reshape(-1)
    n_w = int(w.shape[0])
    alpha, beta = float(alpha0), float(beta0)
    e = problem.residual(w)
    n = int(e.shape[0])
    E_D = float(e @ e)
    E_W = float(w @ w)
    F = beta * E_D + alpha * E_W
    gamma = math.nan
    rows: list[dict] = []
    stop = "epochs"

    def row(grad):
        return dict(F=F, E_D=E_D, E_W=E_W, alpha=alpha, beta=beta, gamma=gamma, mu=mu,
                    time_s=time.perf_counter() - t_start, grad_norm=grad, n_trials=trials)

    trials = 0

    pending = row(math.nan)  # grad_norm filled at the start of the next epoch
    for epoch in range(1, epochs + 1):
        e, JtJ, Jte = _normal_equations(problem, w, backend)  # JtJ: lower triangle only
        g = beta * Jte + alpha * w
        grad_norm = 2.0 * float(torch.linalg.vector_norm(g))
        pending["grad_norm"] = grad_norm
        rows.append(pending)
        if callback is not None:
            callback(epoch - 1, pending)
        if grad_norm < min_grad:
            stop = "min_grad"
            break
        if mu > mu_max:
            stop = "mu_max"
            break
        if time.perf_counter() - t_start > max_time_s:
            stop = "time"
            break
        A = JtJ.mul_(beta)  # only the lower triangle is read by cholesky_ex
        diag = A.diagonal()
        diag0 = diag.clone()
        accepted = False
        trials = 0
        while mu <= mu_max:
            trials += 1
            diag.copy_(diag0 + (mu + alpha))
            L, info = torch.linalg.cholesky_ex(A)
            if int(info) == 0:
                dw = -_chol_solve(L, g)
                w2 = w + dw
                e2 = problem.residual(w2)
                E_D2 = float(e2 @ e2)
                E_W2 = float(w2 @ w2)
                F2 = beta * E_D2 + alpha * E_W2
                if F2 < F and math.isfinite(F2) and bool(torch.isfinite(dw).all()):
                    w, E_D, E_W, F = w2, E_D2, E_W2, F2
                    mu = max(mu * mu_dec, 1e-20)
                    accepted = True
                    break
            mu = mu * mu_inc
        if not accepted:
            stop = "mu_max"
            pending = row(math.nan)
            break
        # Bayesian update of alpha, beta with this epoch's JᵀJ (MATLAB order)
        if alpha == 0.0:
            gamma = float(n_w)
        else:
            diag.copy_(diag0 + alpha)
            gamma = n_w - alpha * _trace_inv_spd(A, backend)
        gamma = min(max(gamma, 0.0), float(n_w))
        if E_W > 0:
            alpha = gamma / (2.0 * E_W)
        if E_D > 0 and n - gamma > 0:
            beta = (n - gamma) / (2.0 * E_D)
        F = beta * E_D + alpha * E_W
        pending = row(math.nan)
        if stall_tol > 0 and len(rows) >= stall_window:
            old = rows[-stall_window]
            if (abs(E_D - old["E_D"]) <= stall_tol * abs(E_D)
                    and abs(E_W - old["E_W"]) <= stall_tol * abs(E_W)
                    and abs(gamma - old["gamma"]) <= stall_tol * n_w):
                stop = "stall"
                break
    else:
        stop = "epochs"
    # gradient at the final weights (cheap: no JᵀJ)
    if math.isnan(pending["grad_norm"]):
        rj = getattr(problem, "residual_and_jte", None)
        if rj is not None:
            e, Jte = rj(w)
        else:
            e, J = problem.residual_and_jacobian(w)
            Jte = J.T @ e
        pending["grad_norm"] = 2.0 * float(torch.linalg.vector_norm(beta * Jte + alpha * w))
    pending["time_s"] = time.perf_counter() - t_start
    rows.append(pending)
    if callback is not None:
        callback(len(rows) - 1, pending)

    record = _make_record(rows, stop, n_w, n)
    t_sq = getattr(problem, "t", None)
    if t_sq is not None:
        ss_t = float(t_sq @ t_sq)
        record.attrs["sse_percent"] = 100.0 * E_D / ss_t if ss_t > 0 else math.nan
    return TrainBRResult(weights=w, record=record, stop_reason=stop)


def _make_record(rows, stop, n_w, n) -> xr.Dataset:
    epoch = np.arange(len(rows))
    data = {}
    for k, (units, long_name) in _VAR_ATTRS.items():
        data[k] = xr.Variable(("epoch",), np.array([r[k] for r in rows], dtype=np.float64),
                              attrs={"units": units, "long_name": long_name})
    ds = xr.Dataset(data, coords={"epoch": xr.Variable(("epoch",), epoch, attrs={
        "units": "1", "long_name": "training epoch (0 = initial weights)"})})
    last = rows[-1]
    ds.attrs.update(
        stop_reason=stop,
        n_weights=int(n_w),
        n_samples=int(n),
        gamma_final=float(last["gamma"]),
        sse=float(last["E_D"]),
        ssw=float(last["E_W"]),
        duration_s=float(last["time_s"]),
        algorithm="trainbr: Bayesian-regularised Levenberg-Marquardt (Foresee & Hagan 1997)",
    )
    return ds
