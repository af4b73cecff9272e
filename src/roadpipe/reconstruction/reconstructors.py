"""One reconstruction layer: reconstructors that cover the whole operating range.

A :class:`Reconstructor` turns a :class:`DriveRecord` — accelerations on a uniform distance grid
with the speed at EVERY sample — into the road profile under the front wheel. It is fitted from
training records, saved and loaded without pickle (``.npz`` of plain arrays + a JSON header with
the SHA-256 of the weights), and says what it was trained for (:meth:`Reconstructor.info`). The
workflow (``rule train_range``, ``experiment``) and ``roadpipe reconstruct`` use the same objects
through :data:`REGISTRY` and :func:`load`.

How speed enters (measurements in config/README.md, "range_models"). In time the truck
is time-invariant; speed enters through the map distance -> time (wavenumber n excites
f = n v) and the axle delay wheelbase / v. A distance-domain FIR inverse is therefore a
different operator at every speed. :class:`RangeLinear` makes its taps' weights polynomials in
speed, evaluated at the local speed of each sample:

    z_hat(x) = b + sum_c sum_k sum_{j=0..J} w_{c,k,j} s(x+k)^j u_c(x+k),
    s = (v - centre_kmh) / scale_kmh                                 (variable "speed"),
    s = ln(v / centre_kmh) / ln((centre_kmh + scale_kmh) / centre_kmh)  (variable "log_speed"),

(s = 0 at ``centre_kmh``, 1 at ``centre_kmh + scale_kmh`` in both). Why ``log_speed``: the
operator at speed v is the time-domain one read at wavenumber n = f / v, so it is a function
of n v: a change of speed is a shift along log-wavenumber, and a polynomial in ln v spends its
flexibility evenly over a wide range where one in v crowds the fast change at low speed into
its low end. Measured (config/README.md, "The city bus": 8-60 km/h, held-out training drives,
100 m IRI error p90): degree 3 in v 13.1 %, in ln v 8.4 %; degree 5 in v 8.5 %.

which is linear in the weights (ridge regression on the channels u_c s^j, one fit over drives
at every speed, payload, noise and roughness). The axle delay needs no special handling in
distance: the rear axle always meets a road point one wheelbase later. Varying speed is handled
sample by sample, because s(x) is the speed when the front axle was at x.
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, Mapping, Sequence

import numpy as np

from roadpipe.physics.filters import butter_sos, sosfiltfilt
from roadpipe.reconstruction.readers import DriveRecord
from roadpipe.physics import assess

__all__ = ["Reconstructor", "RangeLinear", "KINDS", "load", "fit",
           "records_from_responses"]


#: What :class:`RangeLinear`'s speed polynomial may be in.
BASIS_VARIABLES = ("speed", "log_speed")


def _basis_variable(value) -> str:
    """``speed_basis.variable`` (None: ``"speed"``, what models saved before it had)."""
    value = "speed" if value is None else str(value)
    if value not in BASIS_VARIABLES:
        raise ValueError(f"speed_basis.variable {value!r}: expected one of {BASIS_VARIABLES}")
    return value


class Reconstructor(ABC):
    """Accelerations (and speed) in, road profile out. Subclasses register in :data:`REGISTRY`."""

    kind: ClassVar[str]
    #: The protocol name results carry (never ``open_loop``: no true profile is used).
    protocol: ClassVar[str]
    channels: tuple

    @abstractmethod
    def reconstruct(self, record: DriveRecord) -> np.ndarray:
        """Profile under the front wheel at ``record.distance_m`` [m]; NaN where undefined."""

    @abstractmethod
    def save(self, path) -> Path:
        """Write the model (no pickle)."""

    @classmethod
    @abstractmethod
    def load(cls, path) -> "Reconstructor":
        """Read a model written by :meth:`save` (checks kind, version and SHA-256)."""

    # attributes the models manifest reads (``roadpipe.reconstruction.store.write_manifest``); the
    # training range of each channel is kept in ``metadata``
    @property
    def input_min(self):
        return np.asarray(self.metadata.get("input_min", [np.nan] * len(self.channels)), float)

    @property
    def input_max(self):
        return np.asarray(self.metadata.get("input_max", [np.nan] * len(self.channels)), float)

    @property
    def protocols(self) -> tuple:
        return (self.protocol,)

    @abstractmethod
    def info(self) -> dict:
        """What it was trained for: ``channels``, ``dx_m``, ``speed_range_kmh``,
        ``window_samples`` (back, ahead), ``input_min``/``input_max``."""


# ----------------------------------------------------------------------------- payload
#: Body-to-axle band of the payload proxy [Hz] (between the body modes and above the hops).
PROXY_BAND_HZ = (2.0, 8.0)


def payload_proxy_features(record: DriveRecord) -> np.ndarray:
    """``[1, q, v, v^2, q v]`` of a drive: q = log(rms body / rms front axle) band-passed to
    :data:`PROXY_BAND_HZ` at the drive's mean speed v [m/s]. A heavier body moves less for the
    same axle motion; the road's roughness cancels in the ratio."""
    a = record.inputs(["accel_sprung_mps2", "accel_front_axle_mps2"])
    v = float(np.mean(record.speed_kmh)) / 3.6
    fs = v / record.dx_m
    lo, hi = PROXY_BAND_HZ[0] / (fs / 2), min(PROXY_BAND_HZ[1] / (fs / 2), 0.95)
    sos = butter_sos(4, (lo, hi), "bandpass")
    f = sosfiltfilt(sos, a - a.mean(axis=0), axis=0)
    q = math.log(float(np.std(f[:, 0])) / max(float(np.std(f[:, 1])), 1e-300))
    return np.array([1.0, q, v, v * v, q * v])


@dataclass
class PayloadProxy:
    """Payload estimated from a drive's own accelerations (no vehicle model): least squares of
    the training drives' payloads on :func:`payload_proxy_features`. Measured on the 100 range
    training drives: rms error 0.048 GVW in-sample (payload spread 0.15)."""

    coef: tuple

    @classmethod
    def fit(cls, records: Sequence[DriveRecord]) -> "PayloadProxy":
        if any(r.payload_fraction is None for r in records):
            raise ValueError("the payload proxy needs the payload of every training drive")
        A = np.array([payload_proxy_features(r) for r in records])
        p = np.array([float(r.payload_fraction) for r in records])
        return cls(tuple(float(c) for c in np.linalg.lstsq(A, p, rcond=None)[0]))

    def estimate(self, record: DriveRecord) -> float:
        """Estimated payload fraction [-], clipped to [0, 1]."""
        return float(np.clip(payload_proxy_features(record) @ np.asarray(self.coef), 0.0, 1.0))


# ----------------------------------------------------------------------------- linear
@dataclass
class RangeLinear(Reconstructor):
    """Speed-varying non-causal FIR inverse fitted by ridge regression (module docstring).

    Attributes
    ----------
    channels : tuple of str
        Acceleration channels [m/s^2].
    offsets : tuple of int
        Tap offsets [samples], positive = ahead (``narx.lookahead_offsets``).
    dx_m : float
        Station spacing [m].
    centre_kmh, scale_kmh : float
        Speed normalisation: s = 0 at ``centre_kmh``, 1 at ``centre_kmh + scale_kmh``.
    variable : {"speed", "log_speed"}
        What the polynomial is in: s = (v - centre) / scale, or s = ln(v / centre) /
        ln((centre + scale) / centre).
    degree : int
        Highest power J of s in the weights (J = 0: one FIR for every speed).
    inner : roadpipe.estimators.linear.LinearInverse or None
        The fitted ridge model on the channels u_c s^j (its channel names ``"<c>*s^<j>"``).
    speed_range_kmh : (float, float)
        Range of the training speeds [km/h].
    """

    kind: ClassVar[str] = "range_linear"
    protocol: ClassVar[str] = "range_linear"
    channels: tuple = ("accel_sprung_mps2",)
    offsets: tuple = (0,)
    dx_m: float = 0.25
    centre_kmh: float = 50.0
    scale_kmh: float = 30.0
    degree: int = 3
    variable: str = "speed"
    inner: object = None
    speed_range_kmh: tuple = (math.nan, math.nan)
    metadata: dict = field(default_factory=dict)
    #: Per-band amplitude gains (:func:`amplitude_gains`, fitted on the training drives) or None.
    gains: tuple | None = None
    #: Payload estimated from the record (:class:`PayloadProxy`) whose normalised value
    #: pi = (p_hat - 0.25) / 0.25 multiplies a second copy of the features, or None.
    payload: PayloadProxy | None = None

    # attributes the models manifest reads (``roadpipe.reconstruction.store.write_manifest``)
    @property
    def input_delays(self) -> tuple:
        return tuple(-int(k) for k in self.offsets)

    def speed_variable(self, speed_kmh) -> np.ndarray:
        """The basis variable s of each speed [km/h] (see :attr:`variable`)."""
        v = np.asarray(speed_kmh, dtype=float)
        if self.variable == "log_speed":
            return np.log(v / self.centre_kmh) / math.log(1.0 + self.scale_kmh / self.centre_kmh)
        return (v - self.centre_kmh) / self.scale_kmh

    def _features(self, record: DriveRecord) -> np.ndarray:
        u = record.inputs(self.channels)
        s = self.speed_variable(record.speed_kmh)
        cols = [u[:, c] * s**j for c in range(u.shape[1]) for j in range(self.degree + 1)]
        if self.payload is not None:
            pi = (self.payload.estimate(record) - 0.25) / 0.25
            cols += [col * pi for col in cols]
        return np.column_stack(cols)

    def _feature_names(self) -> list[str]:
        names = [f"{c}*s^{j}" for c in self.channels for j in range(self.degree + 1)]
        return names + [f"{n}*pi" for n in names] if self.payload is not None else names

    @classmethod
    def fit(cls, records: Sequence[DriveRecord], targets: Sequence[np.ndarray], *, channels, taps_m,
            speed_basis: Mapping, ridge="gcv", amplitude_correction: bool = False,
            payload_basis: bool = False, metadata: Mapping | None = None):
        """Fit on training drives; returns ``(model, training record dataset)``.

        ``payload_basis``: weights that also vary linearly with the payload estimated from
        each record (:class:`PayloadProxy`, fitted on the training drives' true payloads;
        needs the sprung-mass and front-axle channels).

        ``speed_basis``: ``{"centre_kmh", "scale_kmh", "degree"}`` and optionally
        ``"variable"`` (``"speed"``, the default, or ``"log_speed"``); ``taps_m`` as the
        look-ahead network's config (``[[from_m, to_m, step_m], ...]``);
        ``amplitude_correction``: fit per-band gains on the training drives
        (:func:`amplitude_gains`) and apply them to every reconstruction.
        """
        from roadpipe.estimators import linear, narx

        if not records:
            raise ValueError("no training records")
        dx = records[0].dx_m
        offsets = narx.lookahead_offsets(taps_m, dx)
        model = cls(channels=tuple(channels), offsets=tuple(offsets), dx_m=dx,
                    centre_kmh=float(speed_basis["centre_kmh"]), scale_kmh=float(speed_basis["scale_kmh"]),
                    degree=int(speed_basis["degree"]),
                    variable=_basis_variable(speed_basis.get("variable")),
                    metadata=dict(metadata or {}))
        if payload_basis:
            model.payload = PayloadProxy.fit(records)
        feats = [model._features(r) for r in records]
        inner, rec = linear.fit_linear(model._feature_names(), offsets, feats, list(targets), dx,
                                       ridge=ridge, metadata={})
        v = np.concatenate([r.speed_kmh for r in records])
        model.inner = inner
        model.speed_range_kmh = (float(v.min()), float(v.max()))
        raw = np.concatenate([r.inputs(model.channels) for r in records])
        half = np.array([(np.nanmax(u, axis=0) - np.nanmin(u, axis=0)) / 2
                         for u in (r.inputs(model.channels) for r in records)])
        model.metadata.update(input_min=np.nanmin(raw, axis=0).tolist(), input_max=np.nanmax(raw, axis=0).tolist(),
                              input_half_range_min=half.min(axis=0).tolist(),
                              taps_m=[list(map(float, b)) for b in taps_m],
                              speeds_kmh=list(model.speed_range_kmh), iso_class="ALL")
        if amplitude_correction:
            raw_est = [model.reconstruct(r) for r in records]
            model.gains = tuple(float(g) for g in amplitude_gains(raw_est, targets, dx))
        rec.attrs.update(family=cls.kind, speed_min_kmh=model.speed_range_kmh[0],
                         speed_max_kmh=model.speed_range_kmh[1], speed_degree=model.degree,
                         amplitude_gains=str(list(model.gains or [])))
        return model, rec

    def reconstruct(self, record: DriveRecord) -> np.ndarray:
        if self.inner is None:
            raise ValueError("model is not fitted")
        if abs(record.dx_m - self.dx_m) > 1e-6 * self.dx_m:
            raise ValueError(f"record spacing {record.dx_m:g} m differs from the model's {self.dx_m:g} m")
        z = _fir_apply(self._features(record), self.offsets, self.inner.weights)
        return apply_gains(z, self.dx_m, self.gains) if self.gains else z

    def info(self) -> dict:
        off = np.asarray(self.offsets)
        return {"kind": self.kind, "channels": list(self.channels), "dx_m": self.dx_m,
                "speed_range_kmh": list(self.speed_range_kmh),
                "window_samples": [int(max(0, -off.min())), int(max(0, off.max()))],
                "input_min": self.metadata.get("input_min"), "input_max": self.metadata.get("input_max"),
                "speed_basis": {"centre_kmh": self.centre_kmh, "scale_kmh": self.scale_kmh,
                                "degree": self.degree, "variable": self.variable},
                "payload_proxy": list(self.payload.coef) if self.payload else None}

    def save(self, path) -> Path:
        from roadpipe.estimators import linear

        self.inner.metadata = dict(self.inner.metadata, reconstructor=self._header())
        return linear.save_linear(self.inner, path)

    def _header(self) -> dict:
        return {"kind": self.kind, "channels": list(self.channels), "offsets": list(map(int, self.offsets)),
                "centre_kmh": self.centre_kmh, "scale_kmh": self.scale_kmh, "degree": self.degree,
                "variable": self.variable,
                "speed_range_kmh": list(self.speed_range_kmh), "metadata": self.metadata,
                "gains": list(self.gains) if self.gains else None,
                "payload_proxy": list(self.payload.coef) if self.payload else None}

    @classmethod
    def load(cls, path) -> "RangeLinear":
        from roadpipe.estimators import linear

        inner = linear.load_linear(path)
        h = inner.metadata.get("reconstructor")
        if not isinstance(h, dict) or h.get("kind") != cls.kind:
            raise ValueError(f"{path}: not a {cls.kind} model")
        model = cls(channels=tuple(h["channels"]), offsets=tuple(h["offsets"]), dx_m=inner.dx_m,
                    centre_kmh=float(h["centre_kmh"]), scale_kmh=float(h["scale_kmh"]),
                    degree=int(h["degree"]), variable=_basis_variable(h.get("variable")),
                    inner=inner, speed_range_kmh=tuple(h["speed_range_kmh"]),
                    metadata=dict(h.get("metadata", {})),
                    gains=tuple(h["gains"]) if h.get("gains") else None,
                    payload=PayloadProxy(tuple(h["payload_proxy"])) if h.get("payload_proxy") else None)
        if list(inner.channels) != model._feature_names():
            raise ValueError(f"{path}: feature channels {list(inner.channels)} do not match the header")
        return model


#: Band edges [cycles/m] of the amplitude correction (1/3-octave from 1/64 to 2 cycles/m).
AMPLITUDE_BANDS_CPM = np.geomspace(1.0 / 64.0, 2.0, 22)


def amplitude_gains(estimates, truths, dx_m: float, edges=AMPLITUDE_BANDS_CPM) -> np.ndarray:
    """Per-band gains that make the estimates' average PSD equal the truths' (training data).

    A least-squares inverse shrinks where the signal-to-noise ratio is low and, trained over a
    range of payloads and speeds, over-reads where one payload's response is another's noise
    (DESIGN "Shrinkage"); IRI and the ISO class depend on amplitude, not on correlation. The
    gain of band b is ``sqrt(sum PSD_true / sum PSD_est)`` over the training drives (Welch,
    each drive weighted alike), 1 outside ``edges``.
    """
    num = np.zeros(len(edges) - 1)
    den = np.zeros(len(edges) - 1)
    for e, t in zip(estimates, truths):
        ok = np.isfinite(e)
        n, pe = assess.welch_psd(e[ok], dx_m)
        _, pt = assess.welch_psd(np.asarray(t)[ok], dx_m)
        scale = max(float(np.mean(pt)), 1e-300)
        for b in range(len(edges) - 1):
            sel = (n >= edges[b]) & (n < edges[b + 1])
            if sel.any():
                num[b] += pt[sel].sum() / scale
                den[b] += pe[sel].sum() / scale
    return np.where(den > 0, np.sqrt(num / np.maximum(den, 1e-300)), 1.0)


def apply_gains(z: np.ndarray, dx_m: float, gains, edges=AMPLITUDE_BANDS_CPM) -> np.ndarray:
    """Multiply a profile's spectrum by ``gains`` (piecewise-constant in log n between band
    centres, interpolated; 1 below and above the bands), zero phase, on its finite span."""
    out = np.array(z, dtype=float)
    ok = np.flatnonzero(np.isfinite(out))
    if ok.size < 4:
        return out
    seg = out[ok[0]:ok[-1] + 1]
    m = seg.size
    pad = int(2 ** np.ceil(np.log2(2 * m)))
    mean = seg.mean()
    spec = np.fft.rfft(seg - mean, pad)
    n = np.fft.rfftfreq(pad, dx_m)
    centres = np.sqrt(edges[:-1] * edges[1:])
    g = np.interp(np.log(np.maximum(n, 1e-12)), np.log(centres), np.asarray(gains, float), left=1.0, right=1.0)
    g[(n < edges[0]) | (n > edges[-1])] = 1.0
    out[ok[0]:ok[-1] + 1] = np.fft.irfft(spec * g, pad)[:m] + mean
    return out


@functools.lru_cache(maxsize=8)   # 8 x (nfft/2 + 1) x features complex: ~5 MB at 1 km
def _kernel_spectrum(weights: bytes, offsets: tuple, n_features: int, nfft: int) -> np.ndarray:
    """rfft (length ``nfft``) of each feature's taps reversed on the dense span, shape
    (nfft // 2 + 1, n_features): one model's, at one record length, computed once."""
    import scipy.fft

    off = np.asarray(offsets, dtype=int)
    lo, hi = int(off.min()), int(off.max())
    kernel = np.zeros((hi - lo + 1, n_features))
    kernel[off - lo] = np.frombuffer(weights).reshape(n_features, off.size).T   # [j, f]
    return scipy.fft.rfft(kernel[::-1], nfft, axis=0)


def _fir_apply(features: np.ndarray, offsets, weights: np.ndarray) -> np.ndarray:
    """``b + sum_f sum_k w[f, k] u_f(t + offsets[k])``, NaN where the window leaves the record
    or touches a non-finite sample. Equal to :meth:`roadpipe.estimators.linear.LinearInverse.predict` on
    finite inputs (to rounding), without building the (T x taps) design matrix (10 km x 848
    taps would be 270 MB).

    The F feature columns are correlated with their taps (spread on a dense kernel of
    ``max - min + 1`` samples) in the frequency domain, summed there and inverted once
    (``scipy.fft``): one real FFT per column instead of one direct correlation per column,
    about 5x fewer operations for the survey model's 16 columns and 181-sample span.
    """
    import scipy.fft

    T, F = features.shape
    off = np.asarray(offsets, dtype=int)
    lo, hi = int(off.min()), int(off.max())
    out = np.full(T, np.nan)
    span = hi - lo + 1
    n_valid = T - (hi - lo)
    if n_valid <= 0:
        return out
    u = np.asarray(features, dtype=float)
    bad = ~np.isfinite(u).all(axis=1)
    if bad.any():
        u = np.where(bad[:, None], 0.0, u)
    # FFT length: a multiple of 1024 (then 5-smooth), so records of similar length share the
    # cached kernel spectrum (a survey's drives all differ in length by a few samples)
    nfft = scipy.fft.next_fast_len(-(-(T + span - 1) // 1024) * 1024, real=True)
    w = np.ascontiguousarray(weights[:-1], dtype=float)
    spec = scipy.fft.rfft(u, nfft, axis=0) * _kernel_spectrum(w.tobytes(), tuple(off.tolist()),
                                                               F, nfft)
    full = scipy.fft.irfft(spec.sum(axis=1), nfft)   # convolution with the reversed kernel
    acc = full[span - 1:T] + float(weights[-1])       # = correlation, "valid" part
    if bad.any():   # a window [t + lo, t + hi] holding a non-finite sample is NaN
        c = np.concatenate([[0], np.cumsum(bad)])
        acc[(c[span:] - c[:n_valid]) > 0] = np.nan
    out[-lo:T - hi] = acc
    return out


#: File kind -> class of the range models (what :func:`load` dispatches on). The methods
#: that use them are listed in :data:`roadpipe.reconstruction.methods.REGISTRY`.
KINDS: dict[str, type[Reconstructor]] = {RangeLinear.kind: RangeLinear}


def load(path) -> Reconstructor:
    """Load any registered reconstructor, dispatching on the kind stored in its file."""
    from roadpipe.estimators import linear

    header, _ = linear._read_header(path)
    kind = (header.get("metadata") or {}).get("reconstructor", {}).get("kind", header.get("kind"))
    if kind not in KINDS:
        raise ValueError(f"{path}: unknown reconstructor kind {kind!r} (known: {', '.join(KINDS)})")
    return KINDS[kind].load(path)


def fit(kind: str, records, targets, spec: Mapping):
    """Fit a registered reconstructor from its config block ``spec``; ``(model, record)``."""
    if kind not in KINDS:
        raise ValueError(f"unknown reconstructor kind {kind!r} (known: {', '.join(KINDS)})")
    options = {k: v for k, v in spec.items() if k not in ("enabled",)}
    return KINDS[kind].fit(records, targets, **options)


def records_from_responses(responses, with_payload: bool = False) -> list[DriveRecord]:
    """Every drive of a workflow responses dataset as a :class:`DriveRecord` (speed per
    sample from ``speed_at_distance_kmh`` where the drive varies its speed, else the
    record's constant ``speed_kmh``). ``with_payload`` attaches each drive's TRUE payload, for
    training only; reconstructions are made from records without it."""
    x = responses["distance_m"].values
    names = [k for k in responses.data_vars if str(k).startswith("accel_")]
    out = []
    for r in range(responses.sizes["record"]):
        if "speed_at_distance_kmh" in responses:
            v = responses["speed_at_distance_kmh"].values[r]
        else:
            v = np.full(x.size, float(responses["speed_kmh"].values[r]))
        pay = (float(responses["payload_fraction"].values[r])
               if with_payload and "payload_fraction" in responses.coords else None)
        out.append(DriveRecord(x, {k: responses[k].values[r] for k in names}, v, payload_fraction=pay))
    return out
