"""The look-ahead network over the whole operating range (``range_lookahead``): a design study
of bench/design_range_network.py, not a method of the project (the range method is the linear
one, :class:`roadpipe.reconstruction.reconstructors.RangeLinear`; config/README.md,
"range_models", has the comparison)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, Mapping, Sequence

import numpy as np

from roadpipe.reconstruction.readers import DriveRecord
from roadpipe.reconstruction.reconstructors import (KINDS, Reconstructor)


#: Keys of a ``training`` mapping that :meth:`RangeNetwork.fit` passes to ``roadpipe.estimators.trainbr``.
_TRAINBR_KEYS = ("mu", "mu_dec", "mu_inc", "mu_max", "min_grad", "stall_window", "stall_tol",
                 "max_time_s", "callback")


@dataclass
class RangeNetwork(Reconstructor):
    """Look-ahead network (``roadpipe.estimators.narx.TappedDelayNetwork``, BR-LM) over the whole range.

    The speed enters in one of two ways (``speed_input``):

    - ``"channel"`` — s(x) = (v - centre) / scale is one more input channel, tapped like the
      accelerations (the network must build the speed x acceleration interaction itself);
    - ``"basis"`` — the channels are u_c s^j, j = 0..degree, the features of
      :class:`RangeLinear` (a network on them contains the speed-varying FIR in its near-linear
      regime).

    Attributes
    ----------
    channels : tuple of str
        Acceleration channels [m/s^2] the record must carry (the speed is not one of them).
    speed_input : {"channel", "basis"}
    dx_m : float
        Station spacing [m].
    centre_kmh, scale_kmh : float
        Speed normalisation s = (v - centre) / scale.
    degree : int
        ``basis`` only: highest power J of s (ignored by ``channel``).
    net : roadpipe.estimators.narx.TappedDelayNetwork or None
        The trained look-ahead network on the features (channel names of :meth:`_feature_names`).
    speed_range_kmh : (float, float)
        Range of the training speeds [km/h].
    """

    kind: ClassVar[str] = "range_lookahead"
    protocol: ClassVar[str] = "range_lookahead"
    channels: tuple = ("accel_sprung_mps2",)
    speed_input: str = "channel"
    dx_m: float = 0.25
    centre_kmh: float = 50.0
    scale_kmh: float = 30.0
    degree: int = 1
    net: object = None
    speed_range_kmh: tuple = (math.nan, math.nan)
    metadata: dict = field(default_factory=dict)

    SPEED_INPUTS: ClassVar[tuple] = ("channel", "basis")

    def __post_init__(self):
        self.channels = tuple(str(c) for c in self.channels)
        if self.speed_input not in self.SPEED_INPUTS:
            raise ValueError(f"speed_input must be one of {self.SPEED_INPUTS}, got {self.speed_input!r}")
        if int(self.degree) < 0:
            raise ValueError("degree must be >= 0")
        self.degree = int(self.degree)

    # attributes the models manifest reads (``roadpipe.reconstruction.store.write_manifest``)
    @property
    def offsets(self) -> tuple:
        return tuple(-int(d) for d in self.net.input_delays) if self.net is not None else ()

    @property
    def input_delays(self) -> tuple:
        return tuple(int(d) for d in self.net.input_delays) if self.net is not None else (0,)

    def _speed(self, record: DriveRecord) -> np.ndarray:
        return (record.speed_kmh - self.centre_kmh) / self.scale_kmh

    def _features(self, record: DriveRecord) -> np.ndarray:
        u = record.inputs(self.channels)
        s = self._speed(record)
        if self.speed_input == "channel":
            return np.column_stack([u, s])
        return np.column_stack([u[:, c] * s**j for c in range(u.shape[1]) for j in range(self.degree + 1)])

    def _feature_names(self) -> list[str]:
        if self.speed_input == "channel":
            return [*self.channels, "speed_s"]
        return [f"{c}*s^{j}" for c in self.channels for j in range(self.degree + 1)]

    @classmethod
    def fit(cls, records: Sequence[DriveRecord], targets: Sequence[np.ndarray], *, channels, taps_m,
            speed_input: str = "channel", hidden: int = 4, epochs: int = 100, seed: int = 0,
            speed_basis: Mapping | None = None, training: Mapping | None = None,
            metadata: Mapping | None = None):
        """Fit by BR-LM on training drives; returns ``(model, trainbr training record)``.

        ``taps_m`` as the look-ahead network's config (``[[from_m, to_m, step_m], ...]``),
        the same taps for every feature channel; ``speed_basis``: ``{"centre_kmh",
        "scale_kmh"}`` and, for ``speed_input="basis"``, ``"degree"`` (default 50, 30, 3);
        ``hidden`` tanh neurons; ``epochs`` BR-LM epochs; ``seed`` the Nguyen-Widrow
        initialisation; ``training``: trainbr options (``mu``, ``mu_dec``, ``mu_inc``,
        ``mu_max``, ``min_grad``, ..., ``callback``, and ``threads`` = torch threads; other keys of the
        workflow's ``training`` block such as ``epochs``/``seed`` are ignored: this block's
        own ``epochs``/``seed`` rule).
        """
        from roadpipe.estimators import narx

        if not records:
            raise ValueError("no training records")
        basis = {"centre_kmh": 50.0, "scale_kmh": 30.0, "degree": 3, **dict(speed_basis or {})}
        dx = records[0].dx_m
        offsets = narx.lookahead_offsets(taps_m, dx)
        model = cls(channels=tuple(channels), speed_input=str(speed_input), dx_m=dx,
                    centre_kmh=float(basis["centre_kmh"]), scale_kmh=float(basis["scale_kmh"]),
                    degree=int(basis["degree"]) if speed_input == "basis" else 1,
                    metadata=dict(metadata or {}))
        net = narx.TappedDelayNetwork("lookahead", tuple(model._feature_names()),
                                      tuple(-k for k in offsets), (), n_hidden=int(hidden), dx_m=dx)
        opts = {k: training[k] for k in _TRAINBR_KEYS if training and k in training}
        if training and training.get("threads") is not None:
            opts["num_threads"] = int(training["threads"])
        net, res = narx.fit(net, [model._features(r) for r in records],
                            [np.asarray(t, float) for t in targets], seed=int(seed),
                            epochs=int(epochs), **opts)
        v = np.concatenate([r.speed_kmh for r in records])
        model.net = net
        model.speed_range_kmh = (float(v.min()), float(v.max()))
        raw = np.concatenate([r.inputs(model.channels) for r in records])
        model.metadata.update(input_min=np.nanmin(raw, axis=0).tolist(), input_max=np.nanmax(raw, axis=0).tolist(),
                              taps_m=[list(map(float, b)) for b in taps_m],
                              speeds_kmh=list(model.speed_range_kmh), iso_class="ALL",
                              hidden=int(hidden), epochs=int(epochs), seed=int(seed))
        rec = res.record
        rec.attrs.update(family=cls.kind, speed_min_kmh=model.speed_range_kmh[0],
                         speed_max_kmh=model.speed_range_kmh[1], speed_input=model.speed_input,
                         speed_degree=model.degree, n_hidden=int(hidden), seed=int(seed))
        return model, rec

    def reconstruct(self, record: DriveRecord) -> np.ndarray:
        if self.net is None:
            raise ValueError("model is not fitted")
        if abs(record.dx_m - self.dx_m) > 1e-6 * self.dx_m:
            raise ValueError(f"record spacing {record.dx_m:g} m differs from the model's {self.dx_m:g} m")
        return self.net.predict(self._features(record), "lookahead")

    def info(self) -> dict:
        off = np.asarray(self.offsets)
        return {"kind": self.kind, "channels": list(self.channels), "dx_m": self.dx_m,
                "speed_range_kmh": list(self.speed_range_kmh),
                "window_samples": [int(max(0, -off.min())), int(max(0, off.max()))],
                "input_min": self.metadata.get("input_min"), "input_max": self.metadata.get("input_max"),
                "speed_input": self.speed_input, "n_hidden": int(self.net.n_hidden),
                "speed_basis": {"centre_kmh": self.centre_kmh, "scale_kmh": self.scale_kmh,
                                "degree": self.degree}}

    def _header(self) -> dict:
        return {"kind": self.kind, "channels": list(self.channels), "speed_input": self.speed_input,
                "centre_kmh": self.centre_kmh, "scale_kmh": self.scale_kmh, "degree": self.degree,
                "speed_range_kmh": list(self.speed_range_kmh), "metadata": self.metadata}

    def save(self, path) -> Path:
        from roadpipe.estimators import narx

        if self.net is None:
            raise ValueError("model is not fitted")
        self.net.metadata = dict(self.net.metadata, reconstructor=self._header())
        return narx.save_model(self.net, path)

    @classmethod
    def load(cls, path) -> "RangeNetwork":
        from roadpipe.estimators import narx

        net = narx.load_model(path)  # checks format version, shapes and the weights' SHA-256
        h = net.metadata.get("reconstructor")
        if not isinstance(h, dict) or h.get("kind") != cls.kind:
            raise ValueError(f"{path}: not a {cls.kind} model")
        if net.kind != "lookahead":
            raise ValueError(f"{path}: a {cls.kind} model holds a lookahead network, not {net.kind!r}")
        model = cls(channels=tuple(h["channels"]), speed_input=str(h["speed_input"]), dx_m=net.dx_m,
                    centre_kmh=float(h["centre_kmh"]), scale_kmh=float(h["scale_kmh"]),
                    degree=int(h["degree"]), net=net, speed_range_kmh=tuple(h["speed_range_kmh"]),
                    metadata=dict(h.get("metadata", {})))
        if list(net.channels) != model._feature_names():
            raise ValueError(f"{path}: feature channels {list(net.channels)} do not match the header")
        return model




KINDS.setdefault(RangeNetwork.kind, RangeNetwork)
