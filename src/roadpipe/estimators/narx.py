"""Tapped-delay networks for road-profile reconstruction (Ngwangwa et al. 2010, Sec. 3.3).

One hidden tanh ("tansig") layer, linear ("purelin") output, trained with
:func:`roadpipe.estimators.trainbr.trainbr` (MATLAB ``trainbr``).  Two kinds of network:

``kind="narx"`` — the paper's NARX (Eq. 9), ``z_r(t) = g(u(t - d_u) ..., z_r(t - d_z) ...)``.
    Input taps ``u_c(t - d)`` for every channel ``c`` and every ``d`` in
    ``input_delays``; feedback taps ``z(t - d)`` for ``d`` in ``feedback_delays``
    (always >= 1).  Tap count = ``n_channels * len(input_delays) + len(feedback_delays)``;
    with ``d`` delays each, ``(n_channels + 1) * d`` taps and
    ``N_w = taps * H + 2 H + 1`` weights — Table 4's 361, 641, 641, 941, 681, 1241 for
    H = 20.  **Input-delay convention (roadpipe's decision):** ``input_delays = 0..d-1``
    by default, i.e. the current acceleration ``u(t)`` IS used, as Eq. 9 writes it and as
    the physics asks (the tyre transmits the road to the axle without delay); MATLAB's
    ``narxnet(1:d, 1:d)`` (``u(t)`` not used) is ``input_delay_start=1``.  Both give the
    same tap count.  Feedback delays are ``1..d``.

    Protocols:

    - ``open_loop`` — series-parallel: the TRUE past profile fills the feedback taps.
      This is the paper's protocol; it needs the true profile, so it is one-step-ahead
      prediction of a known signal and is for reproducing the paper only.
    - ``closed_loop`` — parallel (MATLAB ``closeloop``): the same weights, the network's
      own past estimates fed back.  Started WITHOUT any true profile: the feedback taps
      before the first estimate hold ``initial_output_m`` (default 0 m, the datum of a
      zero-mean road profile), scaled like any output.

``kind="lookahead"`` — no output feedback; taps over past AND future inputs
    ``u_c(t + k)`` for offsets ``k`` in ``[-n_past, +n_future]`` taken every ``stride``
    samples and always including 0 (``k = 0, ±stride, ±2 stride, ...`` within the window),
    so a -15 m..+30 m window at 0.25 m/sample (-60..+120 samples) with ``stride=4`` has
    46 taps per channel.  Internally the offsets are stored as delays ``d = -k`` (negative
    delay = future sample).  Protocol ``lookahead``.

Scaling: MATLAB ``mapminmax`` to [-1, 1], per input channel and for the output, fitted
on all training samples of all records and stored with the model.

Records: training data are a LIST of records (``inputs[i]`` of shape (T_i, n_channels),
``targets[i]`` of shape (T_i,)).  Delay lines are built per record and the rows are
concatenated afterwards, so no tap ever spans two records; samples whose window is not
complete inside their record are dropped.  :meth:`TappedDelayNetwork.predict` returns an
array of the full record length with NaN where the window is incomplete (no edge
padding: a reconstruction never invents data).

Files: :func:`save_model` / :func:`load_model` use ``numpy.savez`` with only numeric and
string arrays (loaded with ``allow_pickle=False``, nothing is executed), a JSON header and a
SHA-256 of the weights.
"""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from roadpipe import __version__
from roadpipe.estimators.trainbr import MLPProblem, TrainBRResult, mlp_forward, mlp_n_weights, nguyen_widrow_init, trainbr

__all__ = [
    "PROTOCOLS",
    "TappedDelayNetwork",
    "narx_network",
    "delay_design",
    "fit",
    "save_model",
    "load_model",
    "FORMAT_VERSION",
]

PROTOCOLS = ("open_loop", "closed_loop", "lookahead")
FORMAT_VERSION = 1
DTYPE = torch.float64


# --------------------------------------------------------------------------- scaling
def _mapminmax_fit(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.nanmin(x, axis=0), np.nanmax(x, axis=0)


def _gain(xmin, xmax):
    rng = np.asarray(xmax, float) - np.asarray(xmin, float)
    # constant signal: MATLAB mapminmax passes it through with unit gain
    return np.where(rng > 0, 2.0 / np.where(rng > 0, rng, 1.0), 1.0)


def _scale(x, xmin, xmax):
    return (np.asarray(x, float) - xmin) * _gain(xmin, xmax) - 1.0


def _unscale(y, xmin, xmax):
    return (np.asarray(y, float) + 1.0) / _gain(xmin, xmax) + xmin


# --------------------------------------------------------------------------- model
@dataclass
class TappedDelayNetwork:
    """A tapped-delay MLP (NARX or look-ahead) with its scaling and flat weights.

    Attributes
    ----------
    kind : {"narx", "lookahead"}
    channels : tuple of str
        Names of the input channels, in column order (e.g. ``("accel_sprung_mps2",)``).
    input_delays : tuple of int
        Tap ``u_c(t - d)`` for each ``d`` [samples]; negative = future (look-ahead).
    feedback_delays : tuple of int
        Tap ``z(t - d)`` for each ``d >= 1`` [samples]; empty for look-ahead.
    n_hidden : int
        Number of tanh neurons (paper: 20).
    dx_m : float
        Spacing of the samples along the road [m] (paper: 0.25 m).
    weights : numpy.ndarray or None
        Flat weight vector, layout of :func:`roadpipe.estimators.trainbr.mlp_unpack`; None if untrained.
    input_min, input_max : numpy.ndarray, shape (n_channels,)
        mapminmax ranges of the inputs [channel units].
    output_min, output_max : float
        mapminmax range of the output [m].
    output_name : str
    metadata : dict
        JSON-serialisable (vehicle and training config, training summary...).
    """

    kind: str
    channels: tuple[str, ...]
    input_delays: tuple[int, ...]
    feedback_delays: tuple[int, ...]
    n_hidden: int = 20
    dx_m: float = 0.25
    weights: np.ndarray | None = None
    input_min: np.ndarray | None = None
    input_max: np.ndarray | None = None
    output_min: float = math.nan
    output_max: float = math.nan
    output_name: str = "zr_m"
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        self.channels = tuple(str(c) for c in self.channels)
        self.input_delays = tuple(int(d) for d in self.input_delays)
        self.feedback_delays = tuple(int(d) for d in self.feedback_delays)
        if self.kind not in ("narx", "lookahead"):
            raise ValueError(f"kind must be 'narx' or 'lookahead', got {self.kind!r}")
        if not self.channels or not self.input_delays:
            raise ValueError("need at least one channel and one input tap")
        if len(set(self.input_delays)) != len(self.input_delays):
            raise ValueError("input_delays must be distinct")
        if self.kind == "narx":
            if min(self.input_delays) < 0:
                raise ValueError("a NARX network cannot use future inputs (negative delay)")
            if not self.feedback_delays or min(self.feedback_delays) < 1:
                raise ValueError("NARX feedback delays must be >= 1")
        elif self.feedback_delays:
            raise ValueError("a look-ahead network has no output feedback")
        if self.weights is not None:
            self.weights = np.asarray(self.weights, dtype=np.float64).reshape(-1)
            if self.weights.shape != (self.n_weights,):
                raise ValueError(
                    f"weight count mismatch: {self.weights.size} given, {self.n_weights} expected")

    # -- sizes
    @property
    def n_channels(self) -> int:
        return len(self.channels)

    @property
    def n_taps(self) -> int:
        return self.n_channels * len(self.input_delays) + len(self.feedback_delays)

    @property
    def n_weights(self) -> int:
        return mlp_n_weights(self.n_taps, self.n_hidden)

    @property
    def protocols(self) -> tuple[str, ...]:
        return ("open_loop", "closed_loop") if self.kind == "narx" else ("lookahead",)

    @property
    def is_scaled(self) -> bool:
        return self.input_min is not None

    # -- scaling helpers
    def scale_inputs(self, u):
        return _scale(u, self.input_min, self.input_max)

    def scale_output(self, z):
        return _scale(z, self.output_min, self.output_max)

    def unscale_output(self, y):
        return _unscale(y, self.output_min, self.output_max)

    def _check_ready(self):
        if self.weights is None or not self.is_scaled:
            raise ValueError("model is not trained (no weights/scaling); call roadpipe.estimators.narx.fit")

    def _inputs_2d(self, u) -> np.ndarray:
        u = np.asarray(u, dtype=np.float64)
        if u.ndim == 1 and self.n_channels == 1:
            u = u[:, None]
        if u.ndim != 2 or u.shape[1] != self.n_channels:
            raise ValueError(f"inputs must have shape (T, {self.n_channels}), got {u.shape}")
        return u

    # -- prediction
    def predict(self, inputs, protocol: str, true_output=None, *, initial_output_m: float = 0.0):
        """Reconstruct the output (road profile) for one record or a list of records.

        Parameters
        ----------
        inputs : array_like, shape (T, n_channels), or list of such
            Input channels in :attr:`channels` order [channel units].
        protocol : {"open_loop", "closed_loop", "lookahead"}
            ``open_loop`` puts the TRUE past profile ``true_output`` in the feedback taps
            (the paper's protocol, for reproducing the paper only); ``closed_loop`` feeds
            back the network's own estimates and starts from ``initial_output_m``;
            ``lookahead`` is for look-ahead networks.
        true_output : array_like, shape (T,), optional
            True profile [m]; required by ``open_loop``, refused by the others (leak guard).
        initial_output_m : float
            ``closed_loop`` only: value of the feedback taps before the first estimate [m].

        Returns
        -------
        numpy.ndarray, shape (T,) (or list of them)
            Estimated profile [m], NaN where the tap window is incomplete.
        """
        if protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {PROTOCOLS}, got {protocol!r}")
        if protocol not in self.protocols:
            raise ValueError(f"a {self.kind} network supports {self.protocols}, not {protocol!r}")
        if protocol == "open_loop" and true_output is None:
            raise ValueError("open_loop needs the true profile (true_output) in the feedback taps")
        if protocol != "open_loop" and true_output is not None:
            raise ValueError(f"{protocol} must not be given the true profile (true_output)")
        if isinstance(inputs, (list, tuple)):
            outs = true_output if true_output is not None else [None] * len(inputs)
            return [self.predict(u, protocol, z, initial_output_m=initial_output_m)
                    for u, z in zip(inputs, outs, strict=True)]
        self._check_ready()
        u = self._inputs_2d(inputs)
        T = u.shape[0]
        us = self.scale_inputs(u)
        if protocol == "closed_loop":
            y0 = float(self.scale_output(initial_output_m))
            ys = _closed_loop_scaled(self, us, y0)
            return self.unscale_output(ys)
        zs = None
        if protocol == "open_loop":
            z = np.asarray(true_output, dtype=np.float64).reshape(-1)
            if z.shape[0] != T:
                raise ValueError("true_output must have the same length as inputs")
            zs = self.scale_output(z)
        X, idx = _design_one(us, zs, self.input_delays, self.feedback_delays)
        out = np.full(T, np.nan)
        if X.shape[0]:
            y = mlp_forward(torch.from_numpy(self.weights), torch.from_numpy(X), self.n_hidden)
            out[idx] = self.unscale_output(y.numpy())
        return out

def _closed_loop_scaled(model: TappedDelayNetwork, us: np.ndarray, y0: float,
                        feedback: np.ndarray | None = None) -> np.ndarray:
    """Closed-loop recursion in scaled units; returns scaled outputs, NaN before start.

    The input part of the hidden pre-activation is one matmul for all t; the Python loop
    only does the feedback matvec (numpy, ~µs per sample).
    """
    T = us.shape[0]
    P_in = model.n_channels * len(model.input_delays)
    H = model.n_hidden
    w = model.weights
    W1 = w[: H * model.n_taps].reshape(H, model.n_taps)
    b1 = w[H * model.n_taps : H * model.n_taps + H]
    W2 = w[H * model.n_taps + H : H * model.n_taps + 2 * H]
    b2 = float(w[-1])
    Xin, idx = _design_one(us, None, model.input_delays, ())
    out = np.full(T, np.nan)
    if Xin.shape[0] == 0:
        return out
    A = Xin @ W1[:, :P_in].T + b1  # (n_valid, H)
    Wfb = np.ascontiguousarray(W1[:, P_in:])
    fbd = np.asarray(model.feedback_delays)
    dmax = int(fbd.max())
    # ring of past outputs: hist[dmax + t] = y(t); positions < dmax are the initial state
    hist = np.full(T + dmax, y0)
    if feedback is not None:
        hist[dmax:] = feedback
    pos = dmax - fbd  # hist index offset of y(t - d) for t = 0
    tanh = np.tanh
    dot = np.dot
    for k, t in enumerate(idx):
        h = tanh(A[k] + dot(Wfb, hist[pos + t]))
        y = dot(W2, h) + b2
        out[t] = y
        if feedback is None:
            hist[dmax + t] = y
    return out


# --------------------------------------------------------------------------- constructors
def _delays(spec, start: int) -> tuple[int, ...]:
    if isinstance(spec, (int, np.integer)):
        return tuple(range(start, start + int(spec)))
    return tuple(int(d) for d in spec)


def narx_network(channels: Sequence[str], input_delays=15, feedback_delays=None, *,
                 n_hidden: int = 20, input_delay_start: int = 0, dx_m: float = 0.25,
                 metadata: dict | None = None) -> TappedDelayNetwork:
    """An untrained NARX network (paper Eq. 9, Fig. 4).

    Parameters
    ----------
    channels : sequence of str
        Input channel names (e.g. ``["accel_sprung_mps2"]``).
    input_delays : int or sequence of int
        An int ``d`` means ``input_delay_start .. input_delay_start + d - 1`` [samples].
    feedback_delays : int or sequence of int, optional
        An int ``d`` means ``1..d``; default: as many as input delays.
    input_delay_start : int
        0 (default: ``u(t)`` used) or 1 (MATLAB ``narxnet(1:d, 1:d)``).
    dx_m : float
        Sample spacing [m].
    """
    ind = _delays(input_delays, input_delay_start)
    fbd = _delays(len(ind) if feedback_delays is None else feedback_delays, 1)
    return TappedDelayNetwork("narx", tuple(channels), ind, fbd, n_hidden=n_hidden,
                              dx_m=dx_m, metadata=dict(metadata or {}))


# --------------------------------------------------------------------------- design
def _design_one(u: np.ndarray, z: np.ndarray | None, input_delays, feedback_delays):
    """Tap matrix of one record: rows for t with a complete window, and those t.

    Columns: ``u_c(t - d)`` for c in channels (outer) and d in input_delays (inner), then
    ``z(t - d)`` for d in feedback_delays.
    """
    T, C = u.shape
    ind = np.asarray(input_delays, dtype=int)
    fbd = np.asarray(feedback_delays, dtype=int)
    lo = max(int(ind.max()), int(fbd.max()) if fbd.size else 0, 0)
    hi = T - max(0, -int(ind.min()))  # exclusive
    if hi <= lo:
        return np.empty((0, C * ind.size + fbd.size)), np.empty(0, dtype=int)
    t = np.arange(lo, hi)
    cols = [u[t[:, None] - ind[None, :], c] for c in range(C)]
    if fbd.size:
        cols.append(z[t[:, None] - fbd[None, :]])
    return np.concatenate(cols, axis=1), t


def delay_design(inputs: Sequence, targets: Sequence | None, input_delays, feedback_delays=()):
    """Tapped-delay design matrix over a list of records (no window spans two records).

    Parameters
    ----------
    inputs : list of array_like, each (T_i, n_channels)
    targets : list of array_like, each (T_i,), or None (then no feedback taps allowed)
    input_delays, feedback_delays : sequence of int

    Returns
    -------
    X : numpy.ndarray, shape (N, n_taps)
    t : numpy.ndarray, shape (N,)
        Target at each row (NaN-free only if targets were given; NaN otherwise).
    record : numpy.ndarray of int, shape (N,)
        Record index of each row.
    index : numpy.ndarray of int, shape (N,)
        Sample index within the record.
    """
    Xs, ts, recs, idxs = [], [], [], []
    for i, u in enumerate(inputs):
        u = np.asarray(u, dtype=np.float64)
        if u.ndim == 1:
            u = u[:, None]
        z = None if targets is None else np.asarray(targets[i], dtype=np.float64).reshape(-1)
        if z is not None and z.shape[0] != u.shape[0]:
            raise ValueError(f"record {i}: inputs and targets differ in length")
        if z is None and len(feedback_delays):
            raise ValueError("feedback taps need targets")
        X, idx = _design_one(u, z, input_delays, feedback_delays)
        Xs.append(X)
        ts.append(z[idx] if z is not None else np.full(idx.size, np.nan))
        recs.append(np.full(idx.size, i))
        idxs.append(idx)
    return np.concatenate(Xs), np.concatenate(ts), np.concatenate(recs), np.concatenate(idxs)


# --------------------------------------------------------------------------- training
def fit(model: TappedDelayNetwork, inputs: Sequence, targets: Sequence, *,
        seed: int | np.random.Generator = 0, **trainbr_options) -> tuple[TappedDelayNetwork, TrainBRResult]:
    """Fit scaling and weights by BR-LM (:func:`roadpipe.estimators.trainbr.trainbr`).

    NARX networks are trained series-parallel (true past profile in the feedback taps,
    as in the paper and MATLAB's ``narxnet``); that is legitimate for training — only
    *testing* with ``open_loop`` is the trap.

    Parameters
    ----------
    model : TappedDelayNetwork
        Untrained (or trained: it is re-initialised) network.
    inputs : list of array_like, each (T_i, n_channels)
        Input records [channel units]; a single 2-D array is taken as one record.
    targets : list of array_like, each (T_i,)
        Profile records [m].  Rows whose taps or target contain NaN are dropped.
    seed : int or numpy.random.Generator
        Nguyen–Widrow initialisation seed.
    **trainbr_options
        Passed to :func:`roadpipe.estimators.trainbr.trainbr` (epochs, mu, stall_tol, ...).

    Returns
    -------
    model : TappedDelayNetwork
        A new trained model (scaling, weights, and the training record's attrs under
        ``metadata["trainbr_summary"]``; other metadata keys are kept as given).
    result : TrainBRResult
        Weights, training record (xarray), stop reason.  ``record.attrs`` also hold
        ``pearson_r_train`` (open-loop fit on the training rows) and
        ``training_protocol = "open_loop"`` for NARX.
    """
    if not isinstance(inputs, (list, tuple)):
        inputs, targets = [inputs], [targets]
    ins = [model._inputs_2d(u) for u in inputs]
    tgs = [np.asarray(z, dtype=np.float64).reshape(-1) for z in targets]
    if len(ins) != len(tgs):
        raise ValueError("inputs and targets must be lists of the same number of records")
    allu = np.concatenate(ins)
    allz = np.concatenate(tgs)
    umin, umax = _mapminmax_fit(allu)
    zmin, zmax = float(np.nanmin(allz)), float(np.nanmax(allz))
    m = replace(model, input_min=umin, input_max=umax, output_min=zmin, output_max=zmax,
                weights=None, metadata=dict(model.metadata))
    us = [m.scale_inputs(u) for u in ins]
    zs = [m.scale_output(z) for z in tgs]
    X, t, _, _ = delay_design(us, zs, m.input_delays, m.feedback_delays)
    keep = np.isfinite(t) & np.isfinite(X).all(axis=1)  # NaN samples: rows dropped (as MATLAB)
    X, t = X[keep], t[keep]
    if X.shape[0] == 0:
        raise ValueError("no record is long enough for the tap window")
    problem = MLPProblem(X, t, m.n_hidden)
    w0 = nguyen_widrow_init(m.n_taps, m.n_hidden, seed)
    res = trainbr(problem, w0, **trainbr_options)
    m.weights = res.weights.numpy().copy()
    y = mlp_forward(res.weights, problem.X, m.n_hidden).numpy()
    r = float(np.corrcoef(y, t)[0, 1]) if t.size > 1 else math.nan
    rec = res.record
    rec.attrs["pearson_r_train"] = r
    rec.attrs["training_protocol"] = "open_loop" if m.kind == "narx" else "lookahead"
    rec.attrs["n_records"] = len(ins)
    summary = {k: (v.item() if hasattr(v, "item") else v) for k, v in rec.attrs.items()}
    summary.update(trainbr_options={k: v for k, v in trainbr_options.items() if not callable(v)},
                   seed=seed if isinstance(seed, int) else None)
    m.metadata["trainbr_summary"] = summary  # leaves a caller's metadata["training"] alone
    return m, res


# --------------------------------------------------------------------------- files
_REQUIRED = ("header", "weights", "input_min", "input_max", "input_delays",
             "feedback_delays", "channels")


def _sha256(w: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(w, dtype="<f8").tobytes()).hexdigest()


def save_model(model: TappedDelayNetwork, path) -> Path:
    """Write a trained model to a ``.npz`` file that loads without executing code.

    Stored: ``weights`` (float64), ``input_min``/``input_max`` (float64),
    ``input_delays``/``feedback_delays`` (int64), ``channels`` (unicode), and ``header``, a
    JSON string with format_version, roadpipe_version, kind, n_hidden, n_weights, dx_m,
    output_min/max, output_name, weights_sha256 and the user ``metadata`` dict.
    """
    model._check_ready()
    header = {
        "format_version": FORMAT_VERSION,
        "roadpipe_version": __version__,
        "kind": model.kind,
        "n_hidden": model.n_hidden,
        "n_weights": model.n_weights,
        "dx_m": model.dx_m,
        "output_min": model.output_min,
        "output_max": model.output_max,
        "output_name": model.output_name,
        "weights_sha256": _sha256(model.weights),
        "metadata": model.metadata,
    }
    path = Path(path)
    with open(path, "wb") as f:
        np.savez(
            f,
            header=np.array(json.dumps(header, sort_keys=True, default=_json_default)),
            weights=np.asarray(model.weights, dtype=np.float64),
            input_min=np.asarray(model.input_min, dtype=np.float64),
            input_max=np.asarray(model.input_max, dtype=np.float64),
            input_delays=np.asarray(model.input_delays, dtype=np.int64),
            feedback_delays=np.asarray(model.feedback_delays, dtype=np.int64).reshape(-1),
            channels=np.asarray(model.channels, dtype=str),
        )
    return path


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"metadata value of type {type(o).__name__} is not JSON-serialisable")


def load_model(path) -> TappedDelayNetwork:
    """Read and validate a model written by :func:`save_model`.

    Raises
    ------
    ValueError
        Missing fields, wrong shapes, format-version mismatch, weight-count mismatch, or
        weights whose SHA-256 differs from the stored one (file altered).
    """
    try:
        with np.load(path, allow_pickle=False) as f:
            missing = [k for k in _REQUIRED if k not in f.files]
            if missing:
                raise ValueError(f"{path}: not a roadpipe model file, missing {missing}")
            arr = {k: f[k] for k in _REQUIRED}
    except (OSError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: cannot read model file: {exc}") from exc
    try:
        header = json.loads(str(arr["header"][()]))
    except (json.JSONDecodeError, TypeError) as exc:
        raise ValueError(f"{path}: header is not valid JSON") from exc
    for k in ("format_version", "kind", "n_hidden", "n_weights", "dx_m", "output_min",
              "output_max", "weights_sha256", "metadata", "roadpipe_version"):
        if k not in header:
            raise ValueError(f"{path}: header lacks {k!r}")
    if header["format_version"] != FORMAT_VERSION:
        raise ValueError(f"{path}: model format version {header['format_version']} "
                         f"is not the supported version {FORMAT_VERSION}")
    w = arr["weights"]
    if w.ndim != 1 or w.dtype != np.float64:
        raise ValueError(f"{path}: weights must be a 1-D float64 array")
    if _sha256(w) != header["weights_sha256"]:
        raise ValueError(f"{path}: weights do not match their stored SHA-256 (file altered)")
    channels = tuple(str(c) for c in np.atleast_1d(arr["channels"]))
    for k in ("input_min", "input_max"):
        if arr[k].shape != (len(channels),):
            raise ValueError(f"{path}: {k} has shape {arr[k].shape}, expected ({len(channels)},)")
    try:
        model = TappedDelayNetwork(
            kind=header["kind"], channels=channels,
            input_delays=tuple(arr["input_delays"].tolist()),
            feedback_delays=tuple(arr["feedback_delays"].tolist()),
            n_hidden=int(header["n_hidden"]), dx_m=float(header["dx_m"]),
            weights=None, input_min=arr["input_min"], input_max=arr["input_max"],
            output_min=float(header["output_min"]), output_max=float(header["output_max"]),
            output_name=str(header.get("output_name", "zr_m")), metadata=header["metadata"],
        )
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: invalid model configuration: {exc}") from exc
    if model.n_weights != int(header["n_weights"]) or w.shape != (model.n_weights,):
        raise ValueError(f"{path}: weight count mismatch: file has {w.size}, header says "
                         f"{header['n_weights']}, configuration needs {model.n_weights}")
    model.weights = w.copy()
    return model


def lookahead_offsets(taps_m, dx_m: float) -> list[int]:
    """Tap offsets [samples] of a look-ahead network from ``[[from_m, to_m, step_m], ...]``.

    Positive offsets are ahead of the reconstructed point (future samples). Each block
    contributes ``from_m, from_m + step_m, ...`` up to ``to_m`` inclusive; duplicates merge
    and 0 is always included.
    """
    offs = {0}
    for start, stop, step in taps_m:
        if step <= 0 or stop < start:
            raise ValueError(f"taps_m block {[start, stop, step]}: need step > 0 and to >= from")
        k = np.arange(round(start / dx_m), round(stop / dx_m) + 1, max(1, round(step / dx_m)))
        offs.update(int(v) for v in k)
    return sorted(offs)
