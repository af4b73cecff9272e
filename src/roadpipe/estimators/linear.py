"""Learned linear inverse: a non-causal FIR filter from accelerations to the road profile,
fitted by ridge regression (a baseline beside the networks of :mod:`roadpipe.estimators.narx`).

Model
-----
``z_r(t) = b + sum_c sum_d w_{c,d} u_c(t - d)`` for every channel ``c`` of :attr:`channels`
and every delay ``d`` of :attr:`input_delays` [samples]. The delay convention is that of
:class:`roadpipe.estimators.narx.TappedDelayNetwork`: tap ``u(t - d)``, negative ``d`` = future sample.
:func:`fit_linear` takes *offsets* ``k`` as :func:`roadpipe.applications.narx.lookahead_offsets`
returns them (positive = ahead) and stores ``d = -k``, so the same ``taps_m`` config gives
the same window as the ``lookahead`` network. It is data-driven like the networks: no
vehicle model is used.

Fitting
-------
Training data are LISTS of records; the tap matrix is built per record and the rows are
stacked afterwards, so no window spans two records, and rows with an incomplete window are
dropped (the same rule as :func:`roadpipe.estimators.narx.delay_design`).

Ridge regression on standardised taps: every tap column of channel ``c`` is divided by that
channel's standard deviation ``s_c`` over the training samples (so channels of different
units are penalised alike), columns and target are centred (the intercept is not
penalised), and ``w_std = argmin |y - X w|^2 + lambda |w|^2`` is solved by a Cholesky
factorisation of ``X^T X + lambda I`` (:func:`scipy.linalg.cho_factor`; no explicit inverse).
The stored :attr:`LinearInverse.weights` are in physical units, ``w = w_std / s_c`` [m per
channel unit], with the intercept ``b = mean(y) - mean(X_raw) . w`` last.

Choice of ``lambda`` (``ridge="gcv"``, the default): generalised cross-validation (Golub,
Heath and Wahba 1979) over the grid ``lambda = rel * trace(X^T X) / p`` with ``rel`` in
``10^-10 .. 10^1`` (45 log-spaced values, ``p`` = number of taps), minimising
``GCV(lambda) = N RSS(lambda) / (N - df(lambda))^2``, ``df = sum s_i^2 / (s_i^2 + lambda)``,
both from one eigendecomposition of ``X^T X`` (``RSS`` from the eigen-coordinates of
``X^T y``). A float ``ridge`` is ``rel`` itself: ``lambda = ridge * trace(X^T X) / p``.

Files
-----
:func:`save_linear` / :func:`load_linear`: ``numpy.savez`` of numeric and string arrays only
(loaded with ``allow_pickle=False``) plus a JSON ``header`` with ``kind="linear"``, the
format version, the roadpipe version and the SHA-256 of the weights, checked on load.
:func:`load_any` opens either a linear model or a :mod:`roadpipe.estimators.narx` network file.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import scipy.linalg
import xarray as xr

from roadpipe import __version__

__all__ = ["LinearInverse", "fit_linear", "linear_design", "save_linear", "load_linear",
           "load_any", "FORMAT_VERSION", "GCV_GRID_REL"]

FORMAT_VERSION = 1
#: Relative ridge grid searched by GCV: lambda = rel * trace(X^T X) / p.
GCV_GRID_REL = np.logspace(-10.0, 1.0, 45)


@dataclass
class LinearInverse:
    """A non-causal FIR inverse ``z_r(t) = b + sum_{c,d} w_{c,d} u_c(t - d)``.

    Attributes
    ----------
    channels : tuple of str
        Input channel names, in column order (e.g. ``("accel_sprung_mps2",)``).
    input_delays : tuple of int
        Tap ``u_c(t - d)`` for each ``d`` [samples]; negative = future (look-ahead).
    dx_m : float
        Sample spacing along the road [m].
    weights : numpy.ndarray, shape (n_channels * n_taps + 1,)
        Coefficients, channel-major (channel outer, delay inner, as
        :func:`roadpipe.estimators.narx.delay_design`) [m per channel unit], then the intercept [m].
    metadata : dict
        JSON-serialisable (training summary, config...).
    input_min, input_max : numpy.ndarray or None, shape (n_channels,)
        Range of each input channel in the training data [channel units] (used by
        ``roadpipe reconstruct`` to check a record's scale).
    kind : str
        Always ``"linear"``.
    """

    channels: tuple
    input_delays: tuple
    dx_m: float = 0.25
    weights: np.ndarray | None = None
    metadata: dict = field(default_factory=dict)
    input_min: np.ndarray | None = None
    input_max: np.ndarray | None = None
    output_name: str = "zr_m"
    kind: str = "linear"

    def __post_init__(self):
        self.channels = tuple(str(c) for c in self.channels)
        self.input_delays = tuple(int(d) for d in self.input_delays)
        if self.kind != "linear":
            raise ValueError(f"a LinearInverse has kind 'linear', got {self.kind!r}")
        if not self.channels or not self.input_delays:
            raise ValueError("need at least one channel and one tap")
        if len(set(self.input_delays)) != len(self.input_delays):
            raise ValueError("input_delays must be distinct")
        if not (math.isfinite(float(self.dx_m)) and float(self.dx_m) > 0):
            raise ValueError(f"dx_m must be finite and > 0, got {self.dx_m!r}")
        self.dx_m = float(self.dx_m)
        if self.weights is not None:
            self.weights = np.asarray(self.weights, dtype=np.float64).reshape(-1)
            if self.weights.shape != (self.n_weights,):
                raise ValueError(f"weight count mismatch: {self.weights.size} given, "
                                 f"{self.n_weights} expected")

    @property
    def n_channels(self) -> int:
        return len(self.channels)

    @property
    def n_taps(self) -> int:
        return self.n_channels * len(self.input_delays)

    @property
    def n_weights(self) -> int:
        return self.n_taps + 1

    @property
    def protocols(self) -> tuple:
        return ("linear",)

    @property
    def offsets(self) -> tuple:
        """Tap offsets ``k = -d`` [samples], positive = ahead of the reconstructed point."""
        return tuple(-d for d in self.input_delays)

    def kernel(self) -> np.ndarray:
        """Coefficients as an array (n_channels, n_taps) [m per channel unit]."""
        self._check_ready()
        return self.weights[:-1].reshape(self.n_channels, len(self.input_delays))

    def _check_ready(self):
        if self.weights is None:
            raise ValueError("model is not trained (no weights); call roadpipe.estimators.linear.fit_linear")

    def _inputs_2d(self, u) -> np.ndarray:
        u = np.asarray(u, dtype=np.float64)
        if u.ndim == 1 and self.n_channels == 1:
            u = u[:, None]
        if u.ndim != 2 or u.shape[1] != self.n_channels:
            raise ValueError(f"inputs must have shape (T, {self.n_channels}), got {u.shape}")
        return u

    def predict(self, inputs, protocol: str = "linear", true_output=None):
        """Reconstruct the road profile of one record (or a list of records).

        Parameters
        ----------
        inputs : array_like, shape (T, n_channels), or list of such
            Channels in :attr:`channels` order [channel units].
        protocol : {"linear"}
            The only protocol: accelerations in, profile out.
        true_output : None
            Refused: the linear inverse never sees the true profile (``ValueError``).

        Returns
        -------
        numpy.ndarray, shape (T,) (or list of them)
            Estimated profile [m]; NaN where the tap window is incomplete (the first
            ``max(d)`` and last ``max(-d)`` samples) or touches a non-finite input.
        """
        if protocol != "linear":
            raise ValueError(f"a linear inverse supports ('linear',), not {protocol!r}")
        if true_output is not None:
            raise ValueError("the linear inverse must not be given the true profile (true_output)")
        if isinstance(inputs, (list, tuple)):
            return [self.predict(u, protocol) for u in inputs]
        self._check_ready()
        u = self._inputs_2d(inputs)
        X, idx = _design_one(u, self.input_delays)
        out = np.full(u.shape[0], np.nan)
        if X.shape[0]:
            out[idx] = X @ self.weights[:-1] + self.weights[-1]
        return out


# --------------------------------------------------------------------------- design
def _design_one(u: np.ndarray, input_delays) -> tuple[np.ndarray, np.ndarray]:
    """Tap matrix of one record (rows with a complete window) and their sample indices.

    Columns ``u_c(t - d)``, channel outer, delay inner (as :mod:`roadpipe.estimators.narx`)."""
    T, C = u.shape
    ind = np.asarray(input_delays, dtype=int)
    lo = max(int(ind.max()), 0)
    hi = T - max(0, -int(ind.min()))
    if hi <= lo:
        return np.empty((0, C * ind.size)), np.empty(0, dtype=int)
    t = np.arange(lo, hi)
    X = np.concatenate([u[t[:, None] - ind[None, :], c] for c in range(C)], axis=1)
    return X, t


def linear_design(inputs: Sequence, targets: Sequence | None, input_delays):
    """Tap matrix over a LIST of records; no window spans two records.

    Returns
    -------
    X : ndarray (N, n_channels * n_taps)
    y : ndarray (N,)
        Targets of the rows (NaN if ``targets`` is None).
    record, index : ndarray of int (N,)
        Record and sample index of each row.
    """
    Xs, ys, recs, idxs = [], [], [], []
    for i, u in enumerate(inputs):
        u = np.asarray(u, dtype=np.float64)
        if u.ndim == 1:
            u = u[:, None]
        X, idx = _design_one(u, input_delays)
        if targets is not None:
            z = np.asarray(targets[i], dtype=np.float64).reshape(-1)
            if z.shape[0] != u.shape[0]:
                raise ValueError(f"record {i}: inputs and targets differ in length")
            ys.append(z[idx])
        else:
            ys.append(np.full(idx.size, np.nan))
        Xs.append(X)
        recs.append(np.full(idx.size, i))
        idxs.append(idx)
    return np.concatenate(Xs), np.concatenate(ys), np.concatenate(recs), np.concatenate(idxs)


# --------------------------------------------------------------------------- fitting
def _gcv_scores(evals, Vty, yty_perp, n, lambdas):
    """GCV(lambda) = n RSS / (n - df)^2 from the eigen-decomposition X^T X = V diag(e) V^T.

    With the thin SVD X = U S V^T (e = s^2), U^T y = V^T X^T y / s, and
    RSS = |y_perp|^2 + sum_i (lambda / (e_i + lambda))^2 (U^T y)_i^2.
    """
    e = np.maximum(evals, 0.0)
    pos = e > e.max() * 1e-14
    uty2 = np.zeros_like(e)
    uty2[pos] = Vty[pos] ** 2 / e[pos]
    # part of y outside the column space of X
    y_perp = max(yty_perp - uty2.sum(), 0.0)
    scores, dfs = [], []
    for lam in lambdas:
        shrink = lam / (e + lam)
        rss = y_perp + float(np.sum(shrink[pos] ** 2 * uty2[pos]))
        df = float(np.sum(e / (e + lam)))
        dfs.append(df)
        scores.append(n * rss / max(n - df, 1e-12) ** 2)
    return np.array(scores), np.array(dfs)


def fit_linear(channels, offsets, inputs, targets, dx_m: float, ridge="gcv",
               metadata: dict | None = None):
    """Fit a :class:`LinearInverse` by ridge regression on a list of training records.

    One function because the two passes over the records build one set of normal equations and
    the GCV curve from it.

    Parameters
    ----------
    channels : sequence of str
        Channel names, in the column order of every ``inputs[i]``.
    offsets : sequence of int
        Tap offsets [samples], positive = ahead (:func:`roadpipe.applications.narx.lookahead_offsets`);
        stored as ``input_delays = -offsets``.
    inputs : list of array_like, each (T_i, n_channels)
        Training records [channel units]; a single 2-D array is taken as one record.
    targets : list of array_like, each (T_i,)
        Road under the front wheel at the logged samples [m].
    dx_m : float
        Sample spacing [m].
    ridge : "gcv" or float
        ``"gcv"`` (default): lambda chosen by generalised cross-validation over
        :data:`GCV_GRID_REL`; a float ``rel >= 0``: ``lambda = rel * trace(X^T X) / p``
        (standardised taps; see the module docstring).
    metadata : dict, optional
        Stored in the model (JSON-serialisable).

    Returns
    -------
    model : LinearInverse
    record : xarray.Dataset
        Training record: ``gcv_score(ridge_rel)`` when GCV was used; attributes
        ``kind="training_record"``, ``family="linear"``, ``ridge_rule``, ``ridge_lambda``,
        ``ridge_rel``, ``n_samples``, ``n_weights``, ``n_records``, ``r_train`` (Pearson R
        of the fit on the training rows), ``effective_dof``, ``duration_s``.
    """
    t0 = time.perf_counter()
    channels = tuple(str(c) for c in channels)
    delays = tuple(-int(k) for k in offsets)
    model = LinearInverse(channels, delays, dx_m=dx_m, metadata=dict(metadata or {}))
    if not isinstance(inputs, (list, tuple)):
        inputs, targets = [inputs], [targets]
    if len(inputs) != len(targets):
        raise ValueError("inputs and targets must be lists of the same number of records")
    ins = [model._inputs_2d(u) for u in inputs]
    zs = []
    for i, (u, z) in enumerate(zip(ins, targets)):
        z = np.asarray(z, dtype=np.float64).reshape(-1)
        if z.shape[0] != u.shape[0]:
            raise ValueError(f"record {i}: inputs and targets differ in length")
        zs.append(z)
    # per-channel standardisation (same scale for every tap of a channel)
    allu = np.concatenate(ins)
    model.input_min, model.input_max = np.nanmin(allu, axis=0), np.nanmax(allu, axis=0)
    s_c = np.nanstd(allu, axis=0)
    s_c = np.where(s_c > 0, s_c, 1.0)
    col_scale = np.repeat(s_c, len(delays))
    p = col_scale.size

    def rows(i):
        """Standardised tap matrix and targets of record i, complete rows only."""
        X, idx = _design_one(ins[i], delays)
        y = zs[i][idx]
        ok = np.all(np.isfinite(X), axis=1) & np.isfinite(y)
        return X[ok] / col_scale, y[ok]

    # The normal equations record by record (two passes: the means, then the centred
    # products), never the whole tap matrix: for the survey's range model (100 drives of 500 m,
    # 1696-2400 columns) that matrix and its copies were 3-7 GB.
    n, sx, sy = 0, np.zeros(p), 0.0
    for i in range(len(ins)):
        Xs, y = rows(i)
        n += y.size
        sx += Xs.sum(axis=0)
        sy += float(y.sum())
    if n <= p:
        raise ValueError(f"too few complete training rows ({n}) for {p} taps")
    xm, ym = sx / n, sy / n
    XtX, Xty, yty = np.zeros((p, p)), np.zeros(p), 0.0
    for i in range(len(ins)):
        Xs, y = rows(i)
        Xc, yc = Xs - xm, y - ym
        XtX += Xc.T @ Xc
        Xty += Xc.T @ yc
        yty += float(yc @ yc)
    base = float(np.trace(XtX)) / p
    scores = None
    evals, V = scipy.linalg.eigh(XtX)
    if isinstance(ridge, str):
        if ridge != "gcv":
            raise ValueError(f"ridge must be 'gcv' or a float >= 0, got {ridge!r}")
        scores, dfs = _gcv_scores(evals, V.T @ Xty, yty, n, GCV_GRID_REL * base)
        best = int(np.argmin(scores))
        rel = float(GCV_GRID_REL[best])
        rule = "gcv"
    else:
        rel = float(ridge)
        if not math.isfinite(rel) or rel < 0:
            raise ValueError(f"ridge must be 'gcv' or a float >= 0, got {ridge!r}")
        rule = "relative"
    lam = rel * base
    A = XtX + lam * np.eye(p)
    try:
        w_std = scipy.linalg.cho_solve(scipy.linalg.cho_factor(A, lower=True), Xty)
    except np.linalg.LinAlgError:   # rank-deficient without ridge: minimum-norm solution
        e = np.maximum(evals, 0.0)
        inv = np.where(e > e.max() * 1e-12, 1.0 / np.where(e > 0, e, 1.0), 0.0)
        w_std = V @ (inv * (V.T @ Xty))          # pinv(X^T X) X^T y = pinv(X) y
    w = w_std / col_scale
    b = ym - (xm * col_scale) @ w
    model.weights = np.concatenate([w, [b]])
    # fit - mean(y) = Xc w_std on the training rows, so R from the normal equations
    fit_ss = float(w_std @ XtX @ w_std)
    r_train = (float(np.clip(float(w_std @ Xty) / math.sqrt(fit_ss * yty), -1.0, 1.0))
               if n > 1 and fit_ss > 0 and yty > 0 else math.nan)
    e = np.maximum(evals, 0.0)
    df = float(np.sum(e / (e + lam))) if lam > 0 else float(np.sum(e > e.max() * 1e-12))
    duration = time.perf_counter() - t0
    summary = {"ridge_rule": rule, "ridge_rel": rel, "ridge_lambda": lam, "n_samples": int(n),
               "n_records": len(ins), "r_train": r_train, "effective_dof": df,
               "channel_std": s_c.tolist()}
    model.metadata["training"] = summary
    data, coords = {}, {}
    if scores is not None:
        coords["ridge_rel"] = ("ridge_rel", GCV_GRID_REL,
                               {"units": "1", "long_name": "ridge lambda / (trace(X^T X) / p)"})
        data["gcv_score"] = ("ridge_rel", scores,
                             {"units": "m^2", "long_name": "generalised cross-validation score"})
        data["effective_dof_grid"] = ("ridge_rel", dfs,
                                      {"units": "1", "long_name": "effective degrees of freedom"})
    coords["tap_offset"] = ("tap_offset", np.asarray(model.offsets, dtype=np.int64),
                            {"units": "1", "long_name": "tap offset [samples], positive = ahead"})
    coords["channel"] = ("channel", list(channels), {"units": "1", "long_name": "input channel"})
    data["kernel"] = (("channel", "tap_offset"), model.kernel(),
                      {"units": "m per channel unit", "long_name": "FIR coefficient"})
    rec = xr.Dataset(data, coords=coords, attrs={
        "kind": "training_record", "family": "linear", "ridge_rule": rule,
        "ridge_lambda": lam, "ridge_rel": rel, "n_samples": int(n),
        "n_weights": int(model.n_weights), "n_records": len(ins), "r_train": r_train,
        "effective_dof": df, "duration_s": duration, "channels": json.dumps(list(channels)),
        "dx_m": float(dx_m), "roadpipe_version": __version__,
    })
    return model, rec


# --------------------------------------------------------------------------- files
_REQUIRED = ("header", "weights", "input_delays", "channels")


def _sha256(w: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(w, dtype="<f8").tobytes()).hexdigest()


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"metadata value of type {type(o).__name__} is not JSON-serialisable")


def save_linear(model: LinearInverse, path) -> Path:
    """Write a trained :class:`LinearInverse` to ``.npz`` (no pickles).

    Stored: ``weights`` (float64), ``input_delays`` (int64), ``channels`` (unicode) and
    ``header``, a JSON string with ``format_version``, ``roadpipe_version``,
    ``kind="linear"``, ``n_weights``, ``dx_m``, ``output_name``, ``weights_sha256``,
    ``metadata``.
    """
    model._check_ready()
    header = {
        "format_version": FORMAT_VERSION, "roadpipe_version": __version__, "kind": "linear",
        "n_weights": model.n_weights, "dx_m": model.dx_m, "output_name": model.output_name,
        "weights_sha256": _sha256(model.weights), "metadata": model.metadata,
        "input_min": None if model.input_min is None else np.asarray(model.input_min, float).tolist(),
        "input_max": None if model.input_max is None else np.asarray(model.input_max, float).tolist(),
    }
    path = Path(path)
    with open(path, "wb") as f:
        np.savez(f, header=np.array(json.dumps(header, sort_keys=True, default=_json_default)),
                 weights=np.asarray(model.weights, dtype=np.float64),
                 input_delays=np.asarray(model.input_delays, dtype=np.int64),
                 channels=np.asarray(model.channels, dtype=str))
    return path


def _read_header(path) -> tuple[dict, list]:
    try:
        with np.load(path, allow_pickle=False) as f:
            files = list(f.files)
            if "header" not in files:
                raise ValueError(f"{path}: not a roadpipe model file (no header)")
            raw = f["header"]
    except (OSError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: cannot read model file: {exc}") from exc
    try:
        header = json.loads(str(raw[()]))
    except (json.JSONDecodeError, TypeError) as exc:
        raise ValueError(f"{path}: header is not valid JSON") from exc
    if not isinstance(header, dict):
        raise ValueError(f"{path}: header is not a JSON object")
    return header, files


def load_linear(path) -> LinearInverse:
    """Read and validate a model written by :func:`save_linear`.

    Raises
    ------
    ValueError
        Unreadable file, missing fields, wrong kind or format version, weight-count
        mismatch, or weights whose SHA-256 differs from the stored one (file altered).
    """
    header, files = _read_header(path)
    missing = [k for k in _REQUIRED if k not in files]
    if missing:
        raise ValueError(f"{path}: not a linear model file, missing {missing}")
    for k in ("format_version", "kind", "n_weights", "dx_m", "weights_sha256", "metadata",
              "roadpipe_version"):
        if k not in header:
            raise ValueError(f"{path}: header lacks {k!r}")
    if header["kind"] != "linear":
        raise ValueError(f"{path}: model kind {header['kind']!r} is not 'linear'")
    if header["format_version"] != FORMAT_VERSION:
        raise ValueError(f"{path}: linear model format version {header['format_version']} "
                         f"is not the supported version {FORMAT_VERSION}")
    with np.load(path, allow_pickle=False) as f:
        w, delays, channels = f["weights"], f["input_delays"], f["channels"]
    if w.ndim != 1 or w.dtype != np.float64:
        raise ValueError(f"{path}: weights must be a 1-D float64 array")
    if _sha256(w) != header["weights_sha256"]:
        raise ValueError(f"{path}: weights do not match their stored SHA-256 (file altered)")
    try:
        model = LinearInverse(tuple(str(c) for c in np.atleast_1d(channels)),
                              tuple(delays.tolist()), dx_m=float(header["dx_m"]),
                              metadata=header["metadata"],
                              output_name=str(header.get("output_name", "zr_m")))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: invalid model configuration: {exc}") from exc
    if model.n_weights != int(header["n_weights"]) or w.shape != (model.n_weights,):
        raise ValueError(f"{path}: weight count mismatch: file has {w.size}, header says "
                         f"{header['n_weights']}, configuration needs {model.n_weights}")
    model.weights = w.copy()
    for key in ("input_min", "input_max"):
        if header.get(key) is not None:
            value = np.asarray(header[key], dtype=float)
            if value.shape != (len(model.channels),):
                raise ValueError(f"{path}: {key} must have one value per channel")
            setattr(model, key, value)
    return model


def load_any(path):
    """Load any roadpipe model file, dispatching on the ``kind`` in its JSON header.

    Both :func:`save_linear` and :func:`roadpipe.estimators.narx.save_model` store a 0-d unicode array
    ``header`` holding a JSON object with ``kind``: ``"linear"`` goes to
    :func:`load_linear`, ``"narx"`` and ``"lookahead"`` to :func:`roadpipe.estimators.narx.load_model`
    (imported only then: it needs torch). Anything else raises ``ValueError``.
    """
    header, _ = _read_header(path)
    kind = header.get("kind")
    if kind == "linear":
        return load_linear(path)
    if kind in ("narx", "lookahead"):
        from roadpipe.estimators import narx
        return narx.load_model(path)
    raise ValueError(f"{path}: unknown model kind {kind!r} "
                     "(expected 'linear', 'narx' or 'lookahead')")
