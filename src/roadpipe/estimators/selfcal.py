"""Self-calibration: payload, vehicle factors, road level and sensor noise from one record.

The vehicle a user believes in (a data sheet, a nominal load) is not the vehicle that drove.
Under broadband road excitation the record itself says how it differs: the bounce and hop
frequencies move with mass and stiffness, the resonance widths with damping. This module fits
them by the Whittle likelihood of the record's periodograms (Whittle 1953; the frequency-domain
form of the innovations likelihood of a Kalman filter, DESIGN "Self-calibration").

Model of one segment (distance domain, stations dx apart, segment mean speed v [m/s])
-----------------------------------------------------------------------------------
For wave number n [cycles/m] the road excites f = n v [Hz]; the front wheel meets the road
at x, the rear wheel one wheelbase L later, so the acceleration channels' transfer from the
road is ``G(n) = H_f(2 pi n v) + H_r(2 pi n v) exp(-i 2 pi n L)``, ``H`` the vehicle's
frequency response (``-w^2 (K - w^2 M + i w C)^-1 (K_road + i w C_road)``, rows of the
measured DOFs). The spectral matrix of the channels is

    S(n) = Gd(n) G(n) G(n)^H + v diag(N),   Gd(n) = Gd(n0) (n / n0)^-w,

with the road level Gd(n0) and waviness w free (a measured road need not be ISO's w = 2) and
white sensor noise of level N_c per channel in time (a flat PSD in time becomes v N_c per
cycle/m in distance). The negative log-likelihood is ``sum_seg sum_n log det S + tr(S^-1 I)``
over the periodogram matrices I(n) of Hann-tapered non-overlapping segments (segments whose
speeds fall in one 0.5 km/h bin share S, so their periodograms are summed), for n inside
``band_cpm`` (default 1/50 m .. 0.35/dx: the observable band, below the logger's anti-alias
cutoff 0.4/dx). Each segment has its own mean speed, so a drive at varying speed is handled
segment by segment (the speed must vary little within one segment: 128 m by default).

Debiased likelihood: the bounce resonance is sharp (damping ratio 0.03; at 80 km/h its
peak is 0.0013 cycles/m wide, a sixth of a 128 m segment's frequency step) and a tapered
periodogram smears it over the window's spectral width. Compared with the spectrum itself the
smeared peak pulls the payload low (measured, exact truck as nominal, noise-free 512 m class C:
0.048 / 0.222 / 0.414 for true 0.1 / 0.3 / 0.5 at 60 km/h). So each periodogram is compared
with its expectation, the model spectrum convolved with the taper's kernel
(:class:`TaperKernel`; Sykulski et al. 2019, "debiased Whittle"): 0.089 / 0.301 / 0.485 on the
same records (at 30 km/h 0.098 / 0.295 / 0.486, where the plain form was already close).

Parameters estimated (:data:`PARAMETERS`) and why these: ``payload_fraction`` (body mass and
pitch inertia; moves the bounce and pitch frequencies); ``front_`` and ``rear_suspension_
stiffness`` (the body modes; separable because the rear wheel's input is the front's delayed
by wheelbase / v, so the two axles' contributions interfere differently at every wave number,
and the pitch mode weighs them differently); ``suspension_damping`` (both axles: the body
modes' widths); ``front_`` and ``rear_tyre_stiffness`` (the two hop frequencies; the
front-axle channel sees its own directly); ``pitch_inertia`` (the pitch frequency). Scaling
every mass, stiffness and damping by one number leaves the response to the road unchanged, so
the axle (unsprung) masses stay nominal as the absolute anchor — an axle can be weighed — and
the payload is identified relative to them (a nominal axle mass off by x % biases the sprung
mass by about x %). Seat and driver stay nominal (negligible for an 83 t truck). Measured on
10 generalisation-like drives from the nominal truck (+-10 % on every parameter, seed 11):
median band R of the smoother with the calibrated truck 0.950 with the four factors
(payload, common suspension stiffness, damping, tyre stiffness), 0.991 with front/rear
stiffnesses, 0.997 with pitch inertia added (this set); freeing the unsprung masses too put
the payload on its bound (scale invariance). Bounds are wide (:data:`BOUNDS`); an estimate
on a bound, or with a relative standard error from the observed information above
:data:`FLAT_RELATIVE_SE`, comes with a warning.

Cost: the likelihood evaluates the vehicle in pole-residue form (:class:`ModalForm`, one
16 x 16 eigendecomposition per evaluation) with the parameters entering the matrices
linearly (:class:`VehicleFamily`): ~0.8 ms per spectrum evaluation for a 512 m record at
constant speed, ~5 ms at varying speed (4 segments x 4 speed nodes); Fisher scoring
(:func:`fisher_scoring`, analytic derivatives for the road and noise parameters) from one start
needs ~100-270 evaluations; ``bench/bench_selfcal.py`` prints the times.
"""

from __future__ import annotations

import copy
import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.fft
import scipy.optimize
import scipy.spatial

from roadpipe.physics import geodesy
from roadpipe.physics import vehicle as _vehicle
from roadpipe.physics import sampling
from roadpipe.physics.sampling import finite_vector

#: Vehicle parameters estimated, in the order of the optimiser's vector.
PARAMETERS = ("payload_fraction", "front_suspension_stiffness", "rear_suspension_stiffness",
              "suspension_damping", "front_tyre_stiffness", "rear_tyre_stiffness",
              "pitch_inertia")
#: Bounds of the vehicle parameters (payload: fraction of unladen GVW; the others: factors on
#: the nominal vehicle's values; a ``front_``/``rear_`` factor has its base name's bounds,
#: :func:`factor_bounds`).
BOUNDS = {"payload_fraction": (0.0, 1.0), "suspension_stiffness": (0.6, 1.6),
          "suspension_damping": (0.4, 2.5), "tyre_stiffness": (0.6, 1.6),
          "unsprung_mass": (0.5, 1.5), "pitch_inertia": (0.5, 1.5)}
#: Bounds of the road's waviness w.
WAVINESS_BOUNDS = (1.2, 3.5)
#: Relative standard error above which a parameter is reported as not identifiable.
FLAT_RELATIVE_SE = 0.5
#: Default segment length [m] and band [cycles/m] of the likelihood.
SEGMENT_M = 128.0
N0_CPM = 0.1


def _dof_rows(veh, channels) -> np.ndarray:
    """The channels as combinations of the DOFs, shape (channels, n_dof), with each sensor's
    position (:func:`roadpipe.physics.vehicle.channel_weights`)."""
    return _vehicle.channel_weights(veh, channels)


def transfer(veh, channels, n_cpm: np.ndarray, speed_mps: float) -> np.ndarray:
    """``G(n)`` [m/s^2 per m of road], shape (n_freq, n_channels): both wheels, rear one
    wheelbase later (module docstring)."""
    w = 2 * math.pi * np.asarray(n_cpm, float) * speed_mps
    Z = veh.K[None] - (w**2)[:, None, None] * veh.M[None] + 1j * w[:, None, None] * veh.C[None]
    R = veh.K_road[None] + 1j * w[:, None, None] * veh.C_road[None]
    X = np.linalg.solve(Z, R)                                # (f, dof, road)
    W = _dof_rows(veh, channels)
    H = -(w**2)[:, None, None] * np.einsum("cd,fdr->fcr", W, X)   # (f, chan, road)
    phase = np.exp(-2j * math.pi * np.outer(n_cpm, veh.road_offsets_m))   # (f, road)
    return np.einsum("fcr,fr->fc", H, phase)


@dataclass
class ModalForm:
    """Pole-residue form of a vehicle's acceleration response to the road (channels' rows).

    With ``A = [[0, I], [-M^-1 K, -M^-1 C]] = V diag(lambda) V^-1``, the receptance is
    ``(K - w^2 M + i w C)^-1 = P diag(1 / (i w - lambda)) Q`` with ``P = V[:n]`` and
    ``Q = V^-1[:, n:] M^-1``; the road enters through ``K_road + i w C_road``. Evaluating
    :func:`transfer` this way costs one 2n x 2n eigendecomposition per vehicle and O(2n) per
    frequency instead of an n x n solve per frequency.
    """
    poles: np.ndarray          # (2n,)
    P: np.ndarray              # (C, 2n) displacement rows of the measured DOFs
    a: np.ndarray              # (2n, road) Q K_road
    b: np.ndarray              # (2n, road) Q C_road
    offsets_m: np.ndarray      # (road,)

    @classmethod
    def of(cls, veh, channels) -> "ModalForm":
        return cls.from_matrices(veh.M, veh.K, veh.C, veh.K_road, veh.C_road,
                                 _dof_rows(veh, channels), veh.road_offsets_m)

    @classmethod
    def from_matrices(cls, M, K, C, K_road, C_road, rows, offsets_m) -> "ModalForm":
        n = M.shape[0]
        Minv = np.linalg.inv(M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
        lam, V = np.linalg.eig(A)
        Q = np.linalg.solve(V, np.vstack([np.zeros((n, n)), Minv]))
        return cls(lam, np.asarray(rows, float) @ V[:n], Q @ K_road, Q @ C_road,
                   np.asarray(offsets_m, float))

    def transfer(self, n_cpm: np.ndarray, speed_mps: float) -> np.ndarray:
        """``G(n)`` as :func:`transfer` (shape (n_freq, n_channels))."""
        n_cpm = np.asarray(n_cpm, float)
        return self.transfer_at(2j * math.pi * n_cpm * speed_mps,
                                np.exp(-2j * math.pi * np.outer(n_cpm, self.offsets_m)))

    def transfer_at(self, iw: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """:meth:`transfer` from ``i w`` (f,) and the wheels' road phase ``exp(-i 2 pi n L)``
        (f, road), which a likelihood computes once per segment."""
        num = phase @ self.a.T + iw[:, None] * (phase @ self.b.T)         # (f, 2n)
        return (iw**2)[:, None] * ((num / (iw[:, None] - self.poles[None])) @ self.P.T)


@dataclass
class Segment:
    """Periodogram matrices summed over ``count`` segments at one (binned) speed.

    ``kernel`` (shared by every segment of a record) turns the model spectrum on a finer
    wave-number grid into the expected periodogram (:class:`TaperKernel`)."""
    speed_mps: float
    n_cpm: np.ndarray
    periodogram: np.ndarray      # (f, c, c) complex, summed over the segments
    count: int = 1
    kernel: "TaperKernel | None" = None
    #: speeds [m/s] and weights of the local-stationarity mixture (:func:`segments`);
    #: None: the one speed ``speed_mps``
    speeds_mps: "np.ndarray | None" = None
    speed_weights: "np.ndarray | None" = None

    def speed_nodes(self):
        """``(speeds [m/s], weights)`` the model spectrum is averaged over."""
        if self.speeds_mps is None:
            return np.array([self.speed_mps]), np.ones(1)
        return self.speeds_mps, self.speed_weights


#: Oversampling of the expected periodogram's wave-number grid and the kernel's half-width
#: [periodogram bins] (:class:`TaperKernel`).
KERNEL_OVERSAMPLING = 6
KERNEL_HALF_WIDTH_BINS = 6


@dataclass
class TaperKernel:
    """Expected periodogram of a tapered segment: ``E I(n_k) = sum_j w_j S(n_k - j delta)``.

    For a stationary series with one-sided spectrum S, the Hann-tapered periodogram of
    ``m`` samples ``dx`` apart has the expectation ``int S(|nu|) K(n - nu) dnu`` with
    ``K(nu) = dx |H(nu)|^2 / sum h^2`` and ``H`` the taper's transform (cross-spectra at
    negative ``nu`` are conjugated). The integral is a sum over a grid ``q`` times finer
    than the periodogram's (``delta = 1 / (q m dx)``; the trapezoid rule converges
    geometrically for the Lorentzian-like resonance peaks once ``delta`` is below their
    half-width: at 80 km/h the truck's bounce peak is 0.0013 cycles/m wide, ``delta`` of a
    128 m segment at q = 6 is 0.0013), over ``+-J`` bins (the Hann kernel's side lobes
    beyond 6 bins hold 2e-6 of its weight, computed for m = 512, q = 6); weights renormalised to sum to 1. Fitting the
    expected periodogram rather than S itself is the debiased Whittle likelihood (Sykulski
    et al. 2019, Biometrika 106, 251-266): without it the smeared bounce peak pulls the
    payload estimate low (module docstring).
    """
    n_fine: np.ndarray         # (F_fine,) |nu| [cycles/m], 0 where nu = 0
    negative: np.ndarray       # (F_fine,) bool: nu < 0 (cross-spectra conjugated)
    index: np.ndarray          # (F, 2J + 1) rows of n_fine entering bin k
    weights: np.ndarray        # (2J + 1,)

    @classmethod
    def hann(cls, m: int, dx_m: float, bins: np.ndarray, q: int | None = None,
             half_width_bins: int | None = None) -> "TaperKernel":
        """Kernel of ``np.hanning(m)`` for periodogram bins ``bins`` (integers k, n = k/(m dx));
        ``q`` and ``half_width_bins`` default to :data:`KERNEL_OVERSAMPLING` and
        :data:`KERNEL_HALF_WIDTH_BINS`."""
        q = KERNEL_OVERSAMPLING if q is None else int(q)
        half_width_bins = KERNEL_HALF_WIDTH_BINS if half_width_bins is None else int(half_width_bins)
        bins = np.asarray(bins, int)
        J = int(q * half_width_bins)
        H = np.fft.fft(np.hanning(m), n=q * m)
        j = np.arange(-J, J + 1)
        w = np.abs(H[j % (q * m)]) ** 2
        w = w / w.sum()
        fine = np.arange(bins[0] * q - J, bins[-1] * q + J + 1)      # fine-grid index
        nu = fine / (q * m * dx_m)
        index = (bins[:, None] - bins[0]) * q + J - j[None, :]
        return cls(np.abs(nu), nu < 0, index, w)

    def expect(self, S_fine: np.ndarray) -> np.ndarray:
        """``S_fine`` (F_fine, c, c) on :attr:`n_fine` -> expected periodogram (F, c, c)."""
        S = S_fine.copy()
        S[self.negative] = np.conj(S[self.negative])        # S(-nu) = conj S(nu), entrywise
        return np.einsum("j,kj...->k...", self.weights, S[self.index])


#: Segments whose (node) speeds round to the same bins [km/h] share one spectral model.
SPEED_BIN_KMH = 0.5
#: Speeds a segment's spectrum is averaged over when its speed varies by more than one bin.
SPEED_NODES = 4


def _speed_nodes(v_mps: np.ndarray, weights: np.ndarray, k: int | None = None):
    """``k`` equal-weight quantile bins of the taper-weighted speeds of one segment: each
    bin's weighted mean speed, weight 1/k (one node when the speed varies less than
    :data:`SPEED_BIN_KMH`)."""
    k = SPEED_NODES if k is None else int(k)
    if k == 1 or 3.6 * (v_mps.max() - v_mps.min()) < SPEED_BIN_KMH:
        return np.array([float(np.average(v_mps, weights=weights))]), np.ones(1)
    order = np.argsort(v_mps)
    vs, ws = v_mps[order], weights[order] / weights.sum()
    edges = np.concatenate([[0.0], np.cumsum(ws)])
    nodes = []
    for b in range(k):
        lo, hi = b / k, (b + 1) / k
        part = np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None)
        nodes.append(float(np.sum(part * vs) / np.sum(part)))
    return np.array(nodes), np.full(k, 1.0 / k)


def segments(inputs: np.ndarray, speed_kmh, dx_m: float, segment_m: float = SEGMENT_M,
             band_cpm=None, debias: bool = True) -> list[Segment]:
    """Hann-tapered periodogram matrices of non-overlapping segments (one-sided, [unit^2 m]).

    ``inputs`` (T, C) on a uniform distance grid; ``speed_kmh`` scalar or per sample.
    ``debias``: attach the :class:`TaperKernel` so the likelihood compares each periodogram
    with its expectation (debiased Whittle); False compares it with the spectrum itself.

    Varying speed: a segment whose speed varies is modelled as locally stationary — its
    expected periodogram is the average of the model spectrum over the segment's speeds,
    weighted by the taper squared (``E I = sum_k S(n; v_k) / K`` over :data:`SPEED_NODES`
    equal-weight quantile speeds ``v_k``). Measured on 8 varying-speed drives of the
    generalisation set's kind (6 sinusoid 30-70 km/h with 300-600 m period, 2 ramps), band R
    of the calibrated smoother: 0.951-0.998 with each segment's mean speed alone, 0.989-0.998
    with 2 nodes, 0.995-0.998 with 4.
    """
    u = np.asarray(inputs, float)
    if u.ndim == 1:
        u = u[:, None]
    T, C = u.shape
    v = np.broadcast_to(np.asarray(speed_kmh, float), (T,)) / 3.6
    m = int(round(segment_m / dx_m))
    if T < m:
        raise ValueError(f"record of {T * dx_m:g} m is shorter than one {segment_m:g} m segment")
    lo, hi = band_cpm if band_cpm is not None else (1.0 / 50.0, 0.35 / dx_m)
    n = np.fft.rfftfreq(m, dx_m)
    keep = (n >= lo) & (n <= hi)
    win = np.hanning(m)
    scale = 2.0 * dx_m / np.sum(win**2)
    kernel = TaperKernel.hann(m, dx_m, np.flatnonzero(keep)) if debias else None
    groups: dict = {}
    for s in range(T // m):
        block = u[s * m:(s + 1) * m]
        block = block - block.mean(axis=0)
        X = np.fft.rfft(block * win[:, None], axis=0)[keep]          # (f, c)
        I = scale * X[:, :, None] * np.conj(X[:, None, :])
        nodes, weights = _speed_nodes(v[s * m:(s + 1) * m], win**2)
        key = tuple(int(round(3.6 * x / SPEED_BIN_KMH)) for x in nodes)
        if key in groups:
            groups[key].periodogram = groups[key].periodogram + I
            groups[key].count += 1
        else:
            speeds = np.array(key, float) * SPEED_BIN_KMH / 3.6
            groups[key] = Segment(float(np.dot(weights, speeds)), n[keep], I, kernel=kernel,
                                  speeds_mps=speeds if len(key) > 1 else None,
                                  speed_weights=weights if len(key) > 1 else None)
    return [groups[k] for k in sorted(groups)]


@dataclass
class Calibration:
    """Result of :func:`self_calibrate`.

    ``factors`` maps every name of :data:`PARAMETERS` to its estimate; ``gd_n0_m3`` and
    ``waviness`` the road's; ``noise_psd`` the sensor noise level per channel [unit^2/Hz];
    ``std_error`` the standard errors from the observed information (NaN where it failed);
    ``warnings`` what sits on a bound or is not identifiable.
    """

    factors: dict
    gd_n0_m3: float
    waviness: float
    noise_psd: dict
    std_error: dict
    nll: float
    evaluations: int
    seconds: float
    seconds_per_evaluation: float
    warnings: list = field(default_factory=list)

    @property
    def payload_fraction(self) -> float:
        return float(self.factors.get("payload_fraction", 0.0))

    def vehicle_parameters(self, nominal: dict) -> dict:
        return axle_scaled_parameters(nominal, self.factors)

    def as_dict(self) -> dict:
        return {"factors": self.factors, "gd_n0_m3": self.gd_n0_m3, "waviness": self.waviness,
                "noise_psd": self.noise_psd, "std_error": self.std_error, "nll": self.nll,
                "evaluations": self.evaluations, "seconds": self.seconds,
                "seconds_per_evaluation": self.seconds_per_evaluation,
                "warnings": self.warnings}


def _unpack(theta, n_channels, parameters=PARAMETERS):
    k = len(parameters)
    vals = dict(zip(parameters, theta[:k]))
    log_gd, w = theta[k], theta[k + 1]
    log_noise = theta[k + 2:k + 2 + n_channels]
    return vals, math.exp(log_gd), w, np.exp(log_noise)


def model_spectrum(veh, channels, n_cpm, speed_mps, gd0, w, noise, modal=None) -> np.ndarray:
    """``S(n) = Gd(n) G G^H + v diag(N)`` (module docstring), shape (f, c, c); no road where
    ``n = 0``. The reference form of what :class:`WhittleLikelihood` evaluates."""
    n_cpm = np.asarray(n_cpm, float)
    G = (modal or ModalForm.of(veh, channels)).transfer(n_cpm, speed_mps)
    S = _road_psd(n_cpm, gd0, w)[:, None, None] * G[:, :, None] * np.conj(G[:, None, :])
    return S + np.eye(len(channels))[None] * (speed_mps * np.asarray(noise, float))[None, :, None]


def _road_psd(n_cpm, gd0, w):
    n = np.asarray(n_cpm, float)
    pos = n > 0
    out = np.zeros_like(n)
    out[pos] = gd0 * (n[pos] / N0_CPM) ** (-w)
    return out


class VehicleFamily:
    """The nominal vehicle's matrices as functions of the calibrated parameters.

    Every entry of M, K, C, K_road and C_road is multi-affine in the parameters — affine in
    each one with the others fixed: a factor multiplies its elements' stiffness, damping or
    mass, and a payload adds ``p GVW`` to the sprung mass (GVW includes the axle masses) and
    scales the pitch inertia by ``(Ms + p GVW) / Ms`` — so it is exactly

        X(theta) = sum_A c_A prod_{i in A} (theta_i - base_i)

    over subsets A of the parameters, with ``c_A`` from the vehicle assembled at the corners
    ``base + 1_B`` (Moebius inversion, ``c_A = sum_{B in A} (-1)^(|A|-|B|) X(base + 1_B)``).
    Products of more than :data:`MAX_INTERACTION` parameters are not expanded: the expansion
    is checked at construction at an off-grid point, and a vehicle (or parameter set) where
    it does not hold falls back to :func:`roadpipe.physics.vehicle.assemble_lpp` every evaluation
    (``linear`` False).
    """

    MAX_INTERACTION = 3

    def __init__(self, nominal: dict, channels, parameters=PARAMETERS):
        self.nominal = nominal
        self.channels = list(channels)
        self.parameters = tuple(parameters)
        for p in self.parameters:
            factor_bounds(p)                      # an unknown name fails here
        self._BASE = {p: 0.0 if p == "payload_fraction" else 1.0 for p in self.parameters}
        base = self._assemble(self._BASE)
        self.rows = _dof_rows(base, self.channels)
        self.offsets_m = np.asarray(base.road_offsets_m, float)
        corner: dict = {(): self._matrices(base)}

        def at(subset):
            if subset not in corner:
                vals = dict(self._BASE)
                for i in subset:
                    vals[self.parameters[i]] += 1.0
                corner[subset] = self._matrices(self._assemble(vals))
            return corner[subset]

        # c_A by Moebius inversion; subsets grow only from subsets whose coefficient is nonzero
        self.terms = [((), corner[()])]
        nonzero = {()}
        k = len(self.parameters)
        for size in range(1, min(k, self.MAX_INTERACTION) + 1):
            for A in itertools.combinations(range(k), size):
                if any(tuple(x for x in A if x != i) not in nonzero for i in A):
                    continue
                coef = [np.zeros_like(x) for x in corner[()]]
                for r in range(size + 1):
                    for B in itertools.combinations(A, r):
                        sign = (-1.0) ** (size - r)
                        for c, x in zip(coef, at(B)):
                            c += sign * x
                scale = max(np.abs(x).max() for x in corner[()])
                if max(np.abs(c).max() for c in coef) > 1e-12 * scale:
                    self.terms.append((A, coef))
                    nonzero.add(A)
        probe = {p: b + 0.37 - 0.11 * i for i, (p, b) in enumerate(self._BASE.items())}
        self.linear = True
        self.linear = all(np.allclose(x, y, rtol=1e-9, atol=1e-12 * np.abs(y).max()) for x, y in
                          zip(self.matrices(probe), self._matrices(self._assemble(probe))))

    def _assemble(self, vals):
        return _vehicle.assemble_lpp(axle_scaled_parameters(self.nominal, vals),
                                     payload_fraction=vals.get("payload_fraction", 0.0))

    @staticmethod
    def _matrices(veh):
        return (veh.M, veh.K, veh.C, veh.K_road, veh.C_road)

    def matrices(self, vals: dict):
        """``(M, K, C, K_road, C_road)`` at parameter values ``vals``."""
        if not self.linear:
            return self._matrices(self._assemble(vals))
        t = [float(vals[p]) - self._BASE[p] for p in self.parameters]
        out = [x.copy() for x in self.terms[0][1]]
        for A, coef in self.terms[1:]:
            w = math.prod(t[i] for i in A)
            if w:
                for o, c in zip(out, coef):
                    o += w * c
        return out

    def modal(self, vals: dict) -> ModalForm:
        M, K, C, K_road, C_road = self.matrices(vals)
        return ModalForm.from_matrices(M, K, C, K_road, C_road, self.rows, self.offsets_m)


class WhittleLikelihood:
    """The negative log-likelihood of :func:`negative_log_likelihood`, with everything that
    does not depend on the parameters computed once: the wave numbers the segments are
    evaluated at (the :class:`TaperKernel`'s fine grid when they have one), the road phase
    between the wheels, the speed nodes, the periodogram entries; the vehicle through
    :class:`VehicleFamily`. Every segment and speed node is evaluated in one array operation;
    one or two channels use the closed-form 2 x 2 determinant and inverse.

    Call with ``theta`` (:func:`negative_log_likelihood`); ``evaluations`` counts the calls,
    ``seconds`` their total time.
    """

    def __init__(self, segs, nominal: dict, channels, parameters=PARAMETERS):
        self.segs = list(segs)
        if not self.segs:
            raise ValueError("no segment to evaluate the likelihood on")
        kernels = {id(sg.kernel) for sg in self.segs}
        grids = {sg.n_cpm.tobytes() for sg in self.segs}
        if len(kernels) > 1 or len(grids) > 1:
            raise ValueError("segments of one likelihood must share their wave numbers and kernel "
                             "(build them with one call of segments())")
        self.channels = list(channels)
        self.parameters = tuple(parameters)
        self.family = VehicleFamily(nominal, self.channels, self.parameters)
        C = len(self.channels)
        self.pairs = [(i, j) for i in range(C) for j in range(i, C)]
        self.kernel = self.segs[0].kernel
        self.n = self.segs[0].n_cpm if self.kernel is None else self.kernel.n_fine
        nodes = [sg.speed_nodes() for sg in self.segs]
        K = max(len(v) for v, _ in nodes)
        self.speeds = np.array([np.pad(v, (0, K - len(v)), constant_values=v[0]) for v, _ in nodes])
        self.weights = np.array([np.pad(w, (0, K - len(w))) for _, w in nodes])     # (S, K)
        self.iw = 2j * math.pi * self.speeds[:, :, None] * self.n[None, None, :]    # (S, K, F')
        self.phase = np.exp(-2j * math.pi * np.outer(self.n, self.family.offsets_m))
        self.counts = np.array([sg.count for sg in self.segs], float)[:, None]      # (S, 1)
        self.I = np.array([[sg.periodogram[:, i, j] for sg in self.segs]
                           for i, j in self.pairs])                                 # (P, S, F)
        self.off_diagonal = [q for q, (i, j) in enumerate(self.pairs) if i != j]
        self.mean_speed = np.sum(self.weights * self.speeds, axis=1)                  # (S,)
        with np.errstate(divide="ignore"):
            self.log_n = np.where(self.n > 0, np.log(np.where(self.n > 0, self.n, 1.0) / N0_CPM), 0.0)
        self.evaluations = 0
        self.seconds = 0.0

    def __call__(self, theta) -> float:
        t0 = time.perf_counter()
        try:
            return self._nll(theta)
        finally:
            self.evaluations += 1
            self.seconds += time.perf_counter() - t0

    def _road_terms(self, theta, waviness: bool = False):
        """Expected periodogram of the road part ``E[Gd G G^H]`` (pairs, (P, S, F)), the same
        weighted by ``log(n / n0)`` when ``waviness`` (for its derivative), and the noise part
        ``v_bar N_c`` per channel and segment (C, S)."""
        C = len(self.channels)
        vals, gd0, w, noise = _unpack(np.asarray(theta, float), C, self.parameters)
        m = self.family.modal(vals)
        pa, pb = self.phase @ m.a.T, self.phase @ m.b.T                            # (F', 2n)
        iw = self.iw[..., None]
        G = (self.iw**2)[..., None] * ((pa + iw * pb) / (iw - m.poles)) @ m.P.T   # (S, K, F', C)
        gd = _road_psd(self.n, gd0, w)
        road, road_w = [], []
        for i, j in self.pairs:
            A = G[..., i] * np.conj(G[..., j])
            A = np.einsum("sk,skf->sf", self.weights, A.real if i == j else A) * gd
            road.append(A)
            if waviness:
                road_w.append(A * self.log_n)
        road, road_w = self._expect(road), (self._expect(road_w) if waviness else None)
        return road, road_w, noise[:, None] * self.mean_speed[None, :]

    def _expect(self, S):
        if self.kernel is None:
            return np.array(S)
        k = self.kernel
        for q in self.off_diagonal:
            S[q] = np.where(k.negative, np.conj(S[q]), S[q])
        return np.array([Sq[:, k.index] @ k.weights for Sq in S])

    def _with_noise(self, road, noise):
        S = road.astype(complex) if not np.iscomplexobj(road) else road.copy()
        for q, (i, j) in enumerate(self.pairs):
            if i == j:
                S[q] = S[q] + noise[i][:, None]
        return S

    def expected_periodogram(self, theta) -> np.ndarray:
        """The model's expected periodogram entries (pairs of :attr:`pairs`), (P, S, F)."""
        road, _, noise = self._road_terms(theta)
        return self._with_noise(road, noise)

    def _matrices(self, pairs_array):
        C = len(self.channels)
        M = np.empty(pairs_array.shape[1:] + (C, C), complex)
        for q, (i, j) in enumerate(self.pairs):
            M[..., i, j], M[..., j, i] = pairs_array[q], np.conj(pairs_array[q])
        return M

    def score_and_information(self, theta, rel_step: float = 1e-5, bounds=None):
        """``(nll, gradient, Fisher information)`` of the Whittle likelihood at ``theta``.

        ``dS/d theta_i``: analytic for the road level, waviness and noise levels; a forward
        difference of the expected periodogram for each vehicle parameter (backward where
        the step would cross its upper bound). Gradient
        ``sum count tr(S^-1 dS_i) - tr(S^-1 dS_i S^-1 I)``, information
        ``sum count tr(S^-1 dS_i S^-1 dS_j)`` (the Whittle form of the expected information).
        Counts ``1 + len(parameters)`` evaluations.
        """
        t0 = time.perf_counter()
        theta = np.asarray(theta, float)
        k, C = len(self.parameters), len(self.channels)
        road, road_w, noise = self._road_terms(theta, waviness=True)
        S = self._with_noise(road, noise)
        dS = []
        for i in range(k):
            h = rel_step * max(abs(theta[i]), 1.0)
            if bounds is not None and theta[i] + h > bounds[i][1]:
                h = -h
            t = theta.copy()
            t[i] += h
            dS.append((self.expected_periodogram(t) - S) / h)
        dS.append(road)                                           # d / d log Gd(n0)
        dS.append(-road_w)                                        # d / d w
        for c in range(C):                                        # d / d log N_c
            d = np.zeros_like(S)
            d[self.pairs.index((c, c))] = noise[c][:, None]
            dS.append(d)
        Sm = self._matrices(S)
        Sinv = np.linalg.inv(Sm)
        Im = self._matrices(self.I)
        cnt = self.counts[:, :, None, None] if Sm.ndim == 4 else self.counts
        sign, logdet = np.linalg.slogdet(Sm)
        SinvI = Sinv @ Im
        nll = float(np.sum(self.counts * logdet.real + np.trace(SinvI, axis1=-2, axis2=-1).real))
        B = [Sinv @ self._matrices(d) for d in dS]
        g = np.array([float(np.sum(np.trace(cnt * Bi - Bi @ SinvI, axis1=-2, axis2=-1).real)) for Bi in B])
        n = len(B)
        F = np.zeros((n, n))
        for i in range(n):
            for j in range(i, n):
                F[i, j] = F[j, i] = float(np.sum(self.counts * np.einsum("...ab,...ba->...", B[i], B[j]).real))
        self.evaluations += 1 + k
        self.seconds += time.perf_counter() - t0
        return nll, g, F

    def _nll(self, theta) -> float:
        C = len(self.channels)
        S, I, c = self.expected_periodogram(theta), self.I, self.counts
        if C == 1:
            sv = S[0].real
            return float(np.sum(c * np.log(sv) + I[0].real / sv))
        if C == 2:
            s11, s12, s22 = S[0].real, S[1], S[2].real
            det = s11 * s22 - np.abs(s12) ** 2
            tr = (s22 * I[0].real + s11 * I[2].real - 2.0 * np.real(s12 * np.conj(I[1]))) / det
            return float(np.sum(c * np.log(det) + tr))
        Sm, Im = self._matrices(S), self._matrices(I)
        sign, logdet = np.linalg.slogdet(Sm)
        tr = np.einsum("sfij,sfji->sf", np.linalg.inv(Sm), Im).real
        return float(np.sum(c * logdet.real + tr))


def negative_log_likelihood(theta, segs, nominal: dict, channels, parameters=PARAMETERS) -> float:
    """Whittle negative log-likelihood of the segments (module docstring); ``theta`` =
    PARAMETERS values, log Gd(n0), w, log noise level per channel. Segments with a
    :class:`TaperKernel` are compared with their expected periodogram (debiased). For many
    evaluations build one :class:`WhittleLikelihood` and call it."""
    return WhittleLikelihood(segs, nominal, channels, parameters)(theta)


def self_calibrate(inputs, speed_kmh, dx_m: float, nominal: dict, channels, *,
                   segment_m: float = SEGMENT_M, band_cpm=None, starts=(0.3,),
                   debias: bool = True, parameters=PARAMETERS) -> Calibration:
    """Estimate payload, vehicle factors, road level/waviness and sensor noise of one record.

    Parameters
    ----------
    inputs : array_like (T, C)
        Acceleration channels [m/s^2] on a uniform distance grid.
    speed_kmh : float or array (T,)
        Speed [km/h] (per sample for a varying-speed drive).
    dx_m : float
        Station spacing [m].
    nominal : dict
        The nominal vehicle's parameters (the one the user believes in).
    channels : sequence of str
        Names of the columns of ``inputs`` (``accel_<dof>_mps2``).
    starts : sequence of float
        Payload fractions the optimiser starts from (the best optimum is kept; one start
        suffices: measured on 6 generalisation-like drives, starts 0.05, 0.3 and 0.6 reached
        the same optimum to 0.1 in the log-likelihood on every drive).
    parameters : sequence of str
        The vehicle parameters estimated (default :data:`PARAMETERS`); any name
        :func:`axle_scaled_parameters` knows (``front_tyre_stiffness``, ``pitch_inertia``,
        ``unsprung_mass`` ...) and ``payload_fraction``; the others stay nominal.

    Returns
    -------
    Calibration
    """
    t0 = time.perf_counter()
    channels = list(channels)
    u = np.asarray(inputs, float)
    if u.ndim == 1:
        u = u[:, None]
    segs = segments(u, speed_kmh, dx_m, segment_m, band_cpm, debias)
    if not segs or not np.all([np.isfinite(s.periodogram).all() for s in segs]):
        raise ValueError("no usable segment (NaN in the record?)")
    # start: road level by moment matching at the nominal vehicle, noise 1 % of the signal
    veh0 = _vehicle.assemble_lpp(nominal, payload_fraction=starts[0])
    s0 = segs[len(segs) // 2]
    G0 = transfer(veh0, channels, s0.n_cpm, s0.speed_mps)
    shape = (s0.n_cpm / N0_CPM) ** -2.0
    mean_I = np.array([np.mean([s.periodogram[:, c, c].real.mean() / s.count for s in segs])
                       for c in range(len(channels))])
    model = np.array([np.mean(shape * np.abs(G0[:, c]) ** 2) for c in range(len(channels))])
    gd_start = float(mean_I[0] / max(model[0], 1e-300))
    noise_start = 1e-4 * mean_I / max(s0.speed_mps, 1e-6)
    parameters = tuple(parameters)
    bounds = [factor_bounds(p) for p in parameters] + [(math.log(gd_start) - 6, math.log(gd_start) + 6),
                                                 WAVINESS_BOUNDS]
    bounds += [(math.log(x) - 12, math.log(x) + 12) for x in noise_start]
    f = WhittleLikelihood(segs, nominal, channels, parameters)
    best = None
    for p0 in starts:
        theta0 = np.array([p0 if p == "payload_fraction" else 1.0 for p in parameters]
                          + [math.log(gd_start), 2.0, *np.log(noise_start)])
        res = fisher_scoring(f, theta0, bounds)
        if best is None or res["nll"] < best["nll"]:
            best = res
    theta = best["theta"]
    vals, gd0, w, noise = _unpack(theta, len(channels), parameters)
    se = _standard_errors(best["information"], theta, bounds, len(parameters))
    warnings = []
    for i, p in enumerate(parameters):
        lo, hi = bounds[i]
        if min(theta[i] - lo, hi - theta[i]) < 1e-3 * (hi - lo):
            warnings.append(f"{p} = {theta[i]:.3g} sits on its bound [{lo:g}, {hi:g}]")
        ref = max(abs(theta[i]), 0.1)
        if np.isfinite(se[i]) and se[i] / ref > FLAT_RELATIVE_SE:
            warnings.append(f"{p} is not identifiable from this record (standard error {se[i]:.2g}, "
                            f"flat likelihood)")
    elapsed = time.perf_counter() - t0
    return Calibration(
        factors={p: float(vals[p]) for p in parameters}, gd_n0_m3=gd0, waviness=float(w),
        noise_psd={c: float(x) for c, x in zip(channels, noise)},
        std_error={p: float(se[i]) for i, p in enumerate(parameters)}, nll=float(best["nll"]),
        evaluations=f.evaluations, seconds=elapsed,
        seconds_per_evaluation=f.seconds / max(f.evaluations, 1),
        warnings=warnings)


#: Stopping rule of the optimiser: an accepted step that lowers the negative log-likelihood by
#: less than this [nats] (a likelihood-ratio change far below any test's resolution).
NLL_TOLERANCE = 1e-3
#: Largest number of scoring iterations.
MAX_ITERATIONS = 60


def fisher_scoring(lik: "WhittleLikelihood", theta0, bounds, *, tol: float = NLL_TOLERANCE,
                   max_iter: int = MAX_ITERATIONS) -> dict:
    """Minimise ``lik`` by Fisher scoring with Levenberg-Marquardt damping inside ``bounds``.

    Each iteration takes the likelihood's gradient ``g`` and Fisher information ``F``
    (:meth:`WhittleLikelihood.score_and_information`), solves ``(F + mu diag F) d = -g`` over
    the parameters not held at a bound by their gradient, clips the step to the bounds and
    accepts it if the likelihood falls (``mu`` / 3), else retries with ``mu`` x 4. It stops
    when the Newton decrement ``g' F^-1 g / 2`` (the gain a full step predicts) is below
    ``tol`` nats, or no damped step lowers the likelihood. Whittle's information is the Hessian's
    expectation, so near the optimum the steps are Newton's. Measured on 10 generalisation-like
    512 m drives (6 constant, 4 varying speed): 84-267 spectrum evaluations (L-BFGS-B with
    finite-difference gradients took 650-1850 to the same stopping change); an L-BFGS-B polish
    started from the result gained <= 0.003 nats and moved the payload by <= 5e-4.

    Returns ``{"theta", "nll", "information", "iterations"}`` (information at the optimum).
    """
    lo = np.array([b[0] for b in bounds], float)
    hi = np.array([b[1] for b in bounds], float)
    theta = np.clip(np.asarray(theta0, float), lo, hi)
    mu = 1e-3
    nll, g, F = lik.score_and_information(theta, bounds=bounds)
    it = 0
    for it in range(1, max_iter + 1):
        at_lo, at_hi = theta <= lo + 1e-12, theta >= hi - 1e-12
        free = ~((at_lo & (g > 0)) | (at_hi & (g < 0)))
        if _newton_decrement(F, g, free) < tol:
            break
        gain = None
        while mu < 1e8:
            A = F[np.ix_(free, free)]
            A = A + mu * np.diag(np.maximum(np.diag(A), 1e-12))
            step = np.zeros_like(theta)
            try:
                step[free] = np.linalg.solve(A, -g[free])
            except np.linalg.LinAlgError:
                mu *= 4.0
                continue
            trial = np.clip(theta + step, lo, hi)
            f_trial = lik(trial)
            if np.isfinite(f_trial) and f_trial < nll:
                gain = nll - f_trial
                theta = trial
                mu = max(mu / 3.0, 1e-9)
                break
            mu *= 4.0
        if gain is None:
            break
        nll, g, F = lik.score_and_information(theta, bounds=bounds)
    return {"theta": theta, "nll": nll, "information": F, "iterations": it}


def _newton_decrement(F, g, free) -> float:
    """``g' F^-1 g / 2`` over the free parameters: the likelihood gain a full scoring step
    predicts [nats] (infinite when F is singular there)."""
    try:
        return 0.5 * float(g[free] @ np.linalg.solve(F[np.ix_(free, free)], g[free]))
    except np.linalg.LinAlgError:
        return math.inf


def _standard_errors(information, theta, bounds, k) -> np.ndarray:
    """Standard errors of the first ``k`` (vehicle) parameters: square roots of the diagonal
    of the inverse Fisher information over every parameter not on a bound (the road level,
    waviness and noise levels are estimated too, so their uncertainty enters through the
    inverse of the whole matrix); NaN where it is not positive definite or on a bound."""
    nt = len(theta)
    free = [i for i in range(nt) if bounds[i][0] + 1e-9 < theta[i] < bounds[i][1] - 1e-9]
    out = np.full(k, np.nan)
    if not any(i < k for i in free):
        return out
    try:
        cov = np.linalg.inv(np.asarray(information)[np.ix_(free, free)])
    except np.linalg.LinAlgError:
        return out
    d = np.diag(cov)
    for pos, i in enumerate(free):
        if i < k:
            out[i] = math.sqrt(d[pos]) if d[pos] > 0 else np.nan
    return out


# ======================================================================================
# Calibration from a known road
# ======================================================================================
#
# A calibration run over a stretch whose profile a profilometer measured: the vehicle is
# simulated over the measured profile at the record's speed (vehicle.simulate at constant
# speed, vehicle.simulate_drive at varying speed; zero-phase sampling) and the factors are
# fitted by least squares (scipy.optimize.least_squares, trust-region reflective, bounded) to
# the measured accelerations on the common stretch. Details in calibrate_on_known_road.

#: Factors on a nominal value of one axle's element (``front_`` / ``rear_`` prefix) or of both
#: axles alike (no prefix); ``pitch_inertia`` scales the body's.
AXLE_FACTOR_KEYS = {"suspension_stiffness": "suspension_stiffness_npm",
                    "suspension_damping": "suspension_damping_nspm",
                    "tyre_stiffness": "tyre_stiffness_npm",
                    "unsprung_mass": "unsprung_mass_kg"}
#: Factors :func:`calibrate_on_known_road` fits by default (payload fraction first).
#: Scaling every mass, stiffness and damping by one number leaves the response to the road
#: unchanged (``(lambda M, lambda C, lambda K)`` is the same system for a displacement input),
#: so one absolute value must be held: the front unsprung mass stays nominal (the anchor; an
#: axle can be weighed) and every other factor is relative to it. Measured on 1.2 km of class C
#: at 40 km/h, 2 % white noise, nominal = ``vehicle.nominal_parameters(exact, 0.10, 7)``
#: (front unsprung mass 5 % low), payload 0.3: with the sprung and front-axle channels the
#: fit reaches the noise (relative rms residual 0.0198 / 0.0199), condition number of the
#: column-normalised Jacobian 42, largest |correlation| of two estimates 0.88, relative
#: standard errors <= 0.15 %; every factor is the true one times the anchor's error lambda
#: (sprung mass / (lambda x true) = 1.0003, axle factors within 0.3 %); 171 simulations, 4.4 s. The sprung channel alone: condition number 118, largest
#: |correlation| 0.93, the same estimates within 0.2 %. Holding the rear unsprung mass too
#: also reaches the noise here (condition number 35) but forces the front/rear mass ratio.
KNOWN_ROAD_FACTORS = ("payload_fraction", "pitch_inertia",
                      "front_suspension_stiffness", "rear_suspension_stiffness",
                      "front_suspension_damping", "rear_suspension_damping",
                      "front_tyre_stiffness", "rear_tyre_stiffness", "rear_unsprung_mass")
#: Shortest overlap of profile and record [m] :func:`calibrate_on_known_road` accepts.
MIN_OVERLAP_M = 100.0
#: Samples left out of the comparison at each end of the stretch (zero-phase filter ends).
EDGE_SAMPLES = 20
#: Largest |correlation| of two estimates above which the pair is reported as not separable.
MAX_CORRELATION = 0.98
#: Relative standard error above which a known-road factor is reported as not identifiable.
KNOWN_ROAD_FLAT_RELATIVE_SE = 0.10
#: Internal rate of the calibration's simulations [Hz]: the first-order-hold discretisation
#: is exact for the piecewise-linear road, so 1 kHz gives the 2 kHz default's response
#: (measured: identical to rounding) at half the cost.
CALIBRATION_INTERNAL_RATE_HZ = 1000.0


def factor_bounds(name: str) -> tuple:
    """Bounds of a parameter of :func:`self_calibrate` or :func:`calibrate_on_known_road`
    (:data:`BOUNDS`; ``front_``/``rear_`` names take their base name's)."""
    if name in BOUNDS:
        return BOUNDS[name]
    base = name.split("_", 1)[1] if name.startswith(("front_", "rear_")) else name
    if base in BOUNDS and base in AXLE_FACTOR_KEYS:
        return BOUNDS[base]
    raise ValueError(f"unknown factor {name!r}: payload_fraction, pitch_inertia, or "
                     f"[front_|rear_]{{{', '.join(AXLE_FACTOR_KEYS)}}}")


#: Suffix of a fitted body accelerometer's position [m ahead of the c.o.g.]: the parameter
#: ``accel_sprung_mps2_position_m`` is ``sensors.accel_sprung_mps2`` of the vehicle file.
SENSOR_POSITION_SUFFIX = "_position_m"
#: Overhang [m] beyond each axle that a fitted body accelerometer may lie: its bounds are
#: ``[-(a_r + this), a_f + this]`` about the c.o.g. (and within the wheelbase, which
#: :func:`roadpipe.physics.vehicle.validate_parameters` requires).
SENSOR_OVERHANG_M = 1.0
#: Largest shift of the c.o.g. from the data sheet's [fraction of the wheelbase] the fit of
#: ``cog_shift_m`` searches.
COG_SHIFT_BOUND = 0.2
#: Standard error [m] of a fitted position (sensor, c.o.g.) above which it is reported as not
#: identifiable (a relative error means nothing for a position near 0).
POSITION_FLAT_SE_M = 0.10


def sensor_parameter(channel: str) -> str:
    """Name of the fitted position of body channel ``channel``, e.g.
    ``accel_sprung_mps2_position_m``."""
    return f"{channel}{SENSOR_POSITION_SUFFIX}"


def sensor_channel(name: str) -> str | None:
    """The body channel whose position the parameter ``name`` is, or None."""
    if name.endswith(SENSOR_POSITION_SUFFIX):
        channel = name[:-len(SENSOR_POSITION_SUFFIX)]
        if channel in _vehicle.BODY_CHANNELS:
            return channel
    return None


def position_bounds(params: dict, name: str) -> tuple:
    """Bounds [m] of a fitted position of :func:`calibrate_on_known_road`: a body sensor
    between ``SENSOR_OVERHANG_M`` behind the rear axle and as far ahead of the front axle
    (within +- the wheelbase); ``cog_shift_m`` within +- :data:`COG_SHIFT_BOUND` wheelbases."""
    geo = params["geometry"]
    a_f, a_r = float(geo["front_axle_m"]), float(geo["rear_axle_m"])
    L = a_f + a_r
    if name == "cog_shift_m":
        return (-COG_SHIFT_BOUND * L, COG_SHIFT_BOUND * L)
    if sensor_channel(name) is None:
        raise ValueError(f"{name!r} is no fitted position (cog_shift_m or "
                         f"<body channel>{SENSOR_POSITION_SUFFIX})")
    return (max(-(a_r + SENSOR_OVERHANG_M), -L), min(a_f + SENSOR_OVERHANG_M, L))


def shifted_cog_parameters(params: dict, shift_m: float) -> dict:
    """A copy of a vehicle parameter dict with the body's c.o.g. ``shift_m`` [m] further
    forward than stated, the body itself where it is: every distance from the c.o.g. (axles,
    seat, engine, sensors; positive forward) less ``shift_m`` -- ``front_axle_m - d``,
    ``rear_axle_m + d`` (the wheelbase fixed). The pitch inertia stays the stated one (now
    about the shifted c.o.g.)."""
    out = copy.deepcopy(params)
    d = float(shift_m)
    if d == 0.0:
        return out
    geo = out["geometry"]
    geo["front_axle_m"] = float(geo["front_axle_m"]) - d
    geo["rear_axle_m"] = float(geo["rear_axle_m"]) + d
    for key in ("seat_m", "engine_m"):
        if key in geo:
            geo[key] = float(geo[key]) - d
    if out.get("sensors"):
        out["sensors"] = {c: float(x) - d for c, x in out["sensors"].items()}
    return out


def axle_scaled_parameters(params: dict, factors: dict) -> dict:
    """A copy of a vehicle parameter dict with per-axle and common factors applied.

    ``factors`` may hold ``suspension_stiffness``, ``suspension_damping``, ``tyre_stiffness``,
    ``unsprung_mass`` (both axles alike), the same names with a
    ``front_`` or ``rear_`` prefix (that axle only; multiplied with a common factor when both
    are given) and ``pitch_inertia`` (the body's). Two are positions [m], not factors:
    ``cog_shift_m`` moves the c.o.g. forward along the body (:func:`shifted_cog_parameters`,
    applied first) and ``<channel>_position_m`` (:func:`sensor_parameter`) puts that body
    accelerometer at the value [m ahead of the (shifted) c.o.g.] in ``sensors``.
    ``payload_fraction`` and other keys (e.g. ``offset_m``) are ignored: the payload is an
    argument of :func:`roadpipe.physics.vehicle.assemble_lpp` (see :func:`calibrated_parameters`).
    """
    out = copy.deepcopy(params)
    if "cog_shift_m" in factors:
        out = shifted_cog_parameters(out, float(factors["cog_shift_m"]))
    for name, f in factors.items():
        channel = sensor_channel(name)
        if channel is not None:
            out["sensors"] = {**(out.get("sensors") or {}), channel: float(f)}
            continue
        if name == "pitch_inertia":
            out["body"]["pitch_inertia_kgm2"] = float(out["body"]["pitch_inertia_kgm2"]) * float(f)
            continue
        axles, base = ("front_axle", "rear_axle"), name
        if name.startswith("front_"):
            axles, base = ("front_axle",), name[len("front_"):]
        elif name.startswith("rear_"):
            axles, base = ("rear_axle",), name[len("rear_"):]
        if base not in AXLE_FACTOR_KEYS:
            continue
        for axle in axles:
            key = AXLE_FACTOR_KEYS[base]
            out[axle][key] = float(out[axle][key]) * float(f)
    return out


def calibrated_parameters(nominal: dict, factors: dict) -> dict:
    """The calibrated vehicle as a parameter dict (layout of ``data/haul_truck.yaml``).

    :func:`axle_scaled_parameters`, then the payload ``factors["payload_fraction"]`` folded into
    the body exactly as :func:`roadpipe.physics.vehicle.assemble_lpp` adds it: sprung mass
    ``Ms + p GVW`` (GVW of the scaled vehicle, :func:`roadpipe.physics.vehicle.gross_vehicle_mass`),
    pitch inertia ``Is (Ms + dM) / Ms``. So ``assemble_lpp(calibrated_parameters(nom, f))``
    (payload 0) is ``assemble_lpp(axle_scaled_parameters(nom, f), f["payload_fraction"])``.
    """
    out = axle_scaled_parameters(nominal, factors)
    p = float(factors.get("payload_fraction", 0.0))
    if p:
        dM = p * _vehicle.gross_vehicle_mass(out)
        Ms = float(out["body"]["sprung_mass_kg"])
        out["body"]["pitch_inertia_kgm2"] = float(out["body"]["pitch_inertia_kgm2"]) * (Ms + dM) / Ms
        out["body"]["sprung_mass_kg"] = Ms + dM
    return _vehicle.validate_parameters(out)


@dataclass
class KnownRoadCalibration:
    """Result of :func:`calibrate_on_known_road`.

    ``factors``: every fitted factor (``payload_fraction`` [GVW fraction], the others
    relative to the nominal vehicle); ``std_error``: their standard errors (NaN where the
    information matrix is singular or the factor sits on its bound); ``offset_m`` and
    ``offset_std_m``: the fitted along-road shift of the record (the record's sample at
    ``x`` is the vehicle at ``x + offset_m`` of the profile's stationing; 0 and NaN when not
    fitted); ``rms_residual`` [m/s^2] and ``relative_rms_residual`` (over the rms of the
    measured channel) per channel after the fit, ``nominal_rms_residual`` the same before it
    (nominal vehicle, payload 0, at the fine fit's start offset); ``weights_rms`` the noise-free (simulated, start
    vehicle) rms of each channel that weights its residuals; ``correlation`` of the estimates
    (names in ``parameters``) and ``condition_number`` of the column-normalised Jacobian;
    ``stretch_m`` the compared stretch, ``samples`` per channel, ``dx_m`` its spacing;
    ``warnings`` (a poor fit and a weak alignment first, then a bound, not identifiable, not
    separable); ``notes`` what was done to the inputs. ``alignment``: how the offset was found
    (``start``: from the coarse alignment or the given ``offset_m``; ``coarse``: the
    :class:`ProfileAlignment` as a dict, its peak and quality; ``start_offset_m`` where the
    fine fit started, ``offset_m`` the refined value); ``distance_scale`` the scale applied to
    the record's positions about ``scale_origin_m`` (its first position; the sample at ``x``
    is the vehicle at ``x + offset_m + (distance_scale - 1) (x - scale_origin_m)``);
    ``poor_fit``: a relative rms residual above :data:`POOR_FIT_RELATIVE_RMS`.
    """

    factors: dict
    std_error: dict
    offset_m: float
    offset_std_m: float
    rms_residual: dict
    relative_rms_residual: dict
    nominal_rms_residual: dict
    weights_rms: dict
    parameters: list
    correlation: list
    condition_number: float
    se_inflation: float
    stretch_m: tuple
    samples: int
    dx_m: float
    speed_kmh: float
    channels: list
    evaluations: int
    seconds: float
    cost: float
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    alignment: dict | None = None
    distance_scale: float = 1.0
    scale_origin_m: float = 0.0
    poor_fit: bool = False
    sensor_position_m: dict = field(default_factory=dict)
    sensor_position_std_m: dict = field(default_factory=dict)
    cog_shift_m: float | None = None
    cog_shift_std_m: float | None = None

    @property
    def payload_fraction(self) -> float:
        return float(self.factors.get("payload_fraction", 0.0))

    def vehicle_parameters(self, nominal: dict) -> dict:
        """The calibrated vehicle (payload folded into the body, :func:`calibrated_parameters`;
        a fitted c.o.g. shift moves its geometry, a fitted sensor position is its
        ``sensors``)."""
        return calibrated_parameters(nominal, self.factors)

    def position(self, record_distance_m) -> np.ndarray:
        """Profile position [m] of the record's positions ``record_distance_m`` [m]."""
        x = np.asarray(record_distance_m, float)
        return x + self.offset_m + (self.distance_scale - 1.0) * (x - self.scale_origin_m)

    def alignment_summary(self) -> dict:
        """``alignment`` with the coarse search's peak and quality only (no search range,
        timing or per-piece counts): for a provenance header."""
        a = dict(self.alignment or {})
        c = a.get("coarse")
        if c:
            a["coarse"] = {k: c[k] for k in ("offset_m", "distance_scale", "peak", "peak_ratio",
                                             "support", "wander_m", "weak", "ambiguous")}
        return a

    def alignment_line(self) -> str:
        """How the offset was found, one line: the refined value and where the fit started,
        the coarse peak and its quality, the distance scale applied."""
        a = self.alignment or {}
        c = a.get("coarse")
        line = (f"{self.offset_m:+.3f} m, refined within +-{a.get('refinement_window_m', 0):g} m "
                f"from {a.get('start_offset_m', 0.0):+.3f} m ({a.get('start', 'given')})")
        if c:
            line += (f"; coarse peak {c['offset_m']:+.3f} m, scale {c['distance_scale']:.6f}, "
                     f"{100 * c['support']:.0f} % of {c['pieces']} pieces agree, "
                     f"{c['peak_ratio']:.3g}x the votes of the next")
        if self.distance_scale != 1.0:
            line += f"; distance scale {self.distance_scale:.6f} applied"
        return line

    def refusal(self) -> str | None:
        """Why the calibration should not be written, one line, or None: a factor on its
        bound, preceded by the poor-fit and weak-alignment warnings when there are any (a
        misaligned record or the wrong profile pushes factors onto their bounds: the bound is
        then the symptom, not the finding)."""
        on_bound = [w for w in self.warnings if "sits on its bound" in w]
        if not on_bound:
            return None
        causes = [w for w in self.warnings
                  if w.startswith(("poor fit", "the record's alignment"))]
        bound = f"{on_bound[0]} (outside the physical range the calibration accepts)"
        return "; ".join(causes + [f"so {bound}" if causes else bound])

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in (
            "factors", "std_error", "offset_m", "offset_std_m", "distance_scale",
            "scale_origin_m", "alignment", "poor_fit", "rms_residual",
            "relative_rms_residual", "nominal_rms_residual", "weights_rms", "parameters",
            "correlation", "condition_number", "se_inflation", "stretch_m", "samples", "dx_m",
            "speed_kmh", "channels", "evaluations", "seconds", "cost", "warnings", "notes",
            "sensor_position_m", "sensor_position_std_m", "cog_shift_m", "cog_shift_std_m")}


def _finite_vector(name, values) -> np.ndarray:
    return finite_vector(name, values)


def _shift(y: np.ndarray, shift_samples: float) -> np.ndarray:
    """``y`` (T, C) evaluated ``shift_samples`` later (``y(k + s)``), band-limited (FFT phase
    shift after removing the line through the end values, so the periodic extension has no
    jump; the ends over |s| samples wrap and are left out of the comparison)."""
    if shift_samples == 0.0:
        return y
    T = y.shape[0]
    k = np.arange(T)[:, None]
    ramp = y[:1] + (y[-1:] - y[:1]) * k / max(T - 1, 1)
    n = scipy.fft.next_fast_len(T)
    Y = scipy.fft.rfft(y - ramp, n=n, axis=0)
    f = np.fft.rfftfreq(n)[:, None]
    out = scipy.fft.irfft(Y * np.exp(2j * math.pi * f * shift_samples), n=n, axis=0)[:T]
    return out + y[:1] + (y[-1:] - y[:1]) * (k + shift_samples) / max(T - 1, 1)


def _free_response_basis(veh, rows, t: np.ndarray) -> np.ndarray:
    """Accelerations of the channels' DOF ``rows`` from every initial state: the real and
    imaginary parts of ``C_acc v_k exp(lambda_k t)`` per mode (shape (T, C, 2 n_dof))."""
    ss = _vehicle.state_space(veh)
    n = veh.n_dof
    lam, V = np.linalg.eig(ss.A)
    Cacc = np.asarray(rows, float) @ ss.C[n:2 * n]
    cols = []
    for k in range(lam.size):
        if lam[k].imag < -1e-9 * abs(lam[k]):
            continue                                      # the conjugate of a kept pair
        e = (Cacc @ V[:, k])[None, :] * np.exp(lam[k] * t)[:, None]   # (T, C)
        cols.append(e.real)
        if abs(lam[k].imag) > 1e-9 * abs(lam[k]):
            cols.append(e.imag)
    return np.stack(cols, axis=-1)


def _se_inflation(residuals: np.ndarray, max_lag: int = 200) -> float:
    """Variance inflation of least-squares standard errors for correlated residuals:
    ``1 + 2 sum rho_k`` over the initial positive sequence of the residuals' mean
    autocorrelation (channels averaged), at least 1."""
    r = residuals - residuals.mean(axis=0)
    T = r.shape[0]
    L = min(max_lag, T // 4)
    n = scipy.fft.next_fast_len(2 * T)
    R = scipy.fft.irfft(np.abs(scipy.fft.rfft(r, n=n, axis=0)) ** 2, n=n, axis=0)[:L + 1]
    rho = (R / np.maximum(R[:1], 1e-300)).mean(axis=1)
    total = 0.0
    for k in range(1, L + 1):
        if rho[k] <= 0:
            break
        total += rho[k]
    return max(1.0, 1.0 + 2.0 * total)


# ------------------------------------------------------------------ coarse alignment
#: Wavelength band [m] of the coarse alignment's correlation: the observable waveband (the
#: shortest wavelength is at least 2 dx / 0.35, below the logger's anti-alias cut-off).
ALIGN_BAND_M = (1.0, 50.0)
#: Length [m] of the pieces of the record the coarse alignment correlates one by one: short
#: enough that a distance scale off by 1 % moves a piece's end by 0.5 m against its start.
ALIGN_CHUNK_M = 50.0
#: Width [cycles/m] over which a channel's amplitude spectrum is smoothed to whiten it.
ALIGN_WHITEN_CPM = 0.02
#: Candidate offsets (local correlation maxima) each piece votes for.
ALIGN_CANDIDATES = 8
#: Largest |distance scale - 1| the coarse alignment searches: odometers (tyre radius) and
#: GPS speed are off by 0.1-1 % (DESIGN "Registration").
MAX_SCALE_ERROR = 0.03
#: Pieces whose own best offset must agree with the alignment (within
#: :data:`ALIGN_AGREE_M`) for it to count as found; fewer is a weak peak.
ALIGN_MIN_SUPPORT = 0.3
ALIGN_AGREE_M = 1.0
#: Votes of the best alignment over those of the best one farther than the wheelbase + 2 m,
#: below which the alignment is ambiguous.
ALIGN_MIN_PEAK_RATIO = 2.0
#: A found distance scale is applied when it moves the record's end by more than this
#: against its start [m] (a quarter of the usual 0.25 m spacing: below it the fine fit's
#: offset absorbs it).
ALIGN_MIN_DRIFT_M = 0.05


@dataclass
class ProfileAlignment:
    """Result of :func:`align_record_to_profile`: where the record lies on the profile.

    The record's sample at ``x`` is the vehicle at ``x + offset_m + (distance_scale - 1)
    (x - origin_m)`` of the profile's stationing (``origin_m``: the record's first position).
    ``offset_m``, ``distance_scale`` and ``scale_std``: the line through the pieces' offsets
    (``pieces`` of :data:`ALIGN_CHUNK_M`; ``used`` of them on the line, ``support`` the
    fraction of the pieces inside the profile whose own best offset agrees);
    ``wander_m`` the rms of the used pieces' offsets about the line (a wandering stationing:
    noisy speed); ``peak`` the mean whitened correlation of the used pieces at the line,
    ``peak_ratio`` the votes of the line over those of the best alignment farther than the
    wheelbase + 2 m; ``searched_m`` the offsets searched; ``weak``/``ambiguous`` and
    ``warnings`` say when it is not to be trusted; ``passes`` 2 when the speed varies (the
    second simulates the vehicle at the record's speed where the first pass put it).
    """

    offset_m: float
    distance_scale: float
    scale_std: float
    origin_m: float
    peak: float
    peak_ratio: float
    support: float
    pieces: int
    used: int
    wander_m: float
    searched_m: tuple
    weak: bool
    ambiguous: bool
    seconds: float
    warnings: list = field(default_factory=list)
    passes: int = 1

    @property
    def found(self) -> bool:
        return not (self.weak or self.ambiguous)

    def position(self, record_distance_m) -> np.ndarray:
        """Profile position [m] of record positions ``record_distance_m`` [m]."""
        x = np.asarray(record_distance_m, float)
        return x + self.offset_m + (self.distance_scale - 1.0) * (x - self.origin_m)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in (
            "offset_m", "distance_scale", "scale_std", "origin_m", "peak", "peak_ratio",
            "support", "pieces", "used", "wander_m", "searched_m", "weak", "ambiguous",
            "passes", "seconds", "warnings")}


def _whitened(y: np.ndarray, dx: float, band_cpm: tuple) -> np.ndarray:
    """Channels ``y`` (T, C) whitened in ``band_cpm`` [cycles/m]: the spectrum divided by its
    amplitude smoothed over :data:`ALIGN_WHITEN_CPM`, times the squared magnitude of an
    order-4 Butterworth band-pass (smooth band edges, zero phase); unit rms per channel.
    A correlation of whitened signals (the phase transform) depends on the phases alone,
    so a nominal vehicle off by 10 % or a payload unknown moves its peak little."""
    import scipy.ndimage
    import scipy.signal

    T = y.shape[0]
    n = scipy.fft.next_fast_len(2 * T)
    Y = scipy.fft.rfft(y - y.mean(axis=0), n=n, axis=0)
    width = max(3, int(round(ALIGN_WHITEN_CPM * n * dx)) | 1)
    smooth = scipy.ndimage.uniform_filter1d(np.abs(Y), width, axis=0)
    f = np.fft.rfftfreq(n, dx)
    sos = scipy.signal.butter(4, band_cpm, btype="bandpass", fs=1.0 / dx, output="sos")
    _, h = scipy.signal.sosfreqz(sos, worN=f, fs=1.0 / dx)
    Y = Y / np.maximum(smooth, 1e-12 * max(float(smooth.max()), 1e-300)) * (np.abs(h) ** 2)[:, None]
    out = scipy.fft.irfft(Y, n=n, axis=0)[:T]
    sd = out.std(axis=0)
    return out / np.where(sd > 0, sd, 1.0)


def _piece_correlation(A: np.ndarray, n_fft: int, a_energy: np.ndarray, b: np.ndarray):
    """Normalised correlation of a piece ``b`` (P, C) against the whole signal whose FFT is
    ``A`` (``a_energy``: cumulative sum of its squared channels, length Na + 1), at every lag
    with the piece wholly inside: ``rho[L] = sum a[L + k] b[k] / sqrt(E_a(L) E_b)``."""
    P = b.shape[0]
    B = scipy.fft.rfft(b, n=n_fft, axis=0)
    num = scipy.fft.irfft(np.sum(A * np.conj(B), axis=1), n=n_fft)
    nv = a_energy.size - 1 - P + 1
    if nv <= 0:
        return np.zeros(0)
    Ea = a_energy[P:P + nv] - a_energy[:nv]
    return num[:nv] / np.sqrt(np.maximum(Ea * float(np.sum(b * b)), 1e-300))


def _top_peaks(rho: np.ndarray, k: int, min_distance: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` highest local maxima of ``rho`` at least ``min_distance`` samples apart:
    their sub-sample positions (parabola through the three samples) and heights."""
    import scipy.signal

    idx, _ = scipy.signal.find_peaks(rho, distance=max(1, min_distance))
    if idx.size == 0:
        return np.zeros(0), np.zeros(0)
    idx = idx[np.argsort(rho[idx])[::-1][:k]]
    frac = np.zeros(idx.size)
    inner = (idx > 0) & (idx < rho.size - 1)
    i = idx[inner]
    den = rho[i - 1] - 2 * rho[i] + rho[i + 1]
    frac[inner] = np.where(den < 0, 0.5 * (rho[i - 1] - rho[i + 1]) / np.where(den < 0, den, -1.0), 0.0)
    return idx + frac, rho[idx]


def _align_pieces(a, sx, b, gx, origin, dx, P, o_lo, o_hi, eps, excl, band) -> dict:
    """Steps 2 and 3 of :func:`align_record_to_profile` on whitened simulation ``a`` (at the
    profile's stations ``sx``) and record ``b`` (at its own ``gx``): the pieces' votes, the
    Hough peak over offsets ``o_lo..o_hi`` and scales ``1 + eps``, the refined line."""
    # pieces: their correlations, candidates (offset of the piece's first sample) and weights
    n_pieces = max(1, b.shape[0] // P)
    n_fft = scipy.fft.next_fast_len(a.shape[0] + P)
    A = scipy.fft.rfft(a, n=n_fft, axis=0)
    a_energy = np.concatenate([[0.0], np.cumsum(np.sum(a * a, axis=1))])
    starts = np.arange(n_pieces) * P
    # a piece's correlation peak is its offset at its centre (a scale stretches the piece)
    d_k = gx[starts] + 0.5 * (P - 1) * dx - origin
    cand_o, cand_w, cand_k, best_o, inside = [], [], [], np.full(n_pieces, np.nan), np.zeros(n_pieces, bool)
    min_dist = max(2, int(round(1.0 / (band[1] * dx))))
    e_max = float(np.max(np.abs(eps)))
    for k, s in enumerate(starts):
        rho = _piece_correlation(A, n_fft, a_energy, b[s:s + P])
        # the lags the search allows this piece (its offset is the line's at its centre)
        spread = e_max * abs(d_k[k]) + dx
        l_lo = max(int(math.floor((o_lo - spread + gx[s] - sx[0]) / dx)), 0)
        l_hi = min(int(math.ceil((o_hi + spread + gx[s] - sx[0]) / dx)), rho.size - 1)
        if l_hi < l_lo:
            continue
        pos, h = _top_peaks(rho[l_lo:l_hi + 1], ALIGN_CANDIDATES, min_dist)
        if pos.size == 0:
            continue
        o = sx[0] + (l_lo + pos) * dx - gx[s]      # the piece's offset
        inside[k] = True
        best_o[k] = o[0]
        keep = h > 0
        cand_o.append(o[keep])
        cand_w.append(h[keep])
        cand_k.append(np.full(int(keep.sum()), k))
    if not cand_o:
        raise ValueError("record shorter than one alignment piece on the profile")
    cand_o, cand_w, cand_k = map(np.concatenate, (cand_o, cand_w, cand_k))

    # Hough transform over (offset at the origin, scale - 1)
    n_o = int(math.floor((o_hi - o_lo) / dx)) + 1
    n_excl = int(math.ceil(excl / dx))
    best = (-1.0, 0.0, 0.0)
    tops = []                      # per scale: (offset of its best, its best, best beyond excl)
    for e in eps:
        u = (cand_o - e * d_k[cand_k] - o_lo) / dx
        i = np.floor(u).astype(int)
        f = u - i
        ok = (i >= 0) & (i < n_o)
        hist = (np.bincount(i[ok], cand_w[ok] * (1 - f[ok]), minlength=n_o + 1)
                + np.bincount(i[ok] + 1, cand_w[ok] * f[ok], minlength=n_o + 1))[:n_o]
        j = int(np.argmax(hist))
        far = np.concatenate([hist[:max(j - n_excl, 0)], hist[j + n_excl + 1:]])
        tops.append((o_lo + j * dx, float(hist[j]), float(far.max()) if far.size else 0.0))
        if hist[j] > best[0]:
            best = (float(hist[j]), float(e), o_lo + j * dx)
    votes, e_best, o_best = best
    # the best alignment farther than excl from the best, over every scale
    second = max((v if abs(o - o_best) > excl else v_far) for o, v, v_far in tops)
    peak_ratio = votes / second if second > 0 else math.inf

    # refine: each piece's maximum near the line, robust weighted line
    centre = o_best + e_best * d_k
    near = int(math.ceil(2.0 / dx))
    obs_o, obs_w, obs_d = [], [], []
    for k, s in enumerate(starts):
        if not inside[k]:
            continue
        L0 = (gx[s] + centre[k] - sx[0]) / dx
        lo_i = int(math.floor(L0)) - near
        hi_i = int(math.ceil(L0)) + near
        if lo_i < 0 or hi_i + P > a.shape[0]:
            continue
        seg = a[lo_i:hi_i + P]
        bb = b[s:s + P]
        num = np.array([np.sum(seg[l:l + P] * bb) for l in range(hi_i - lo_i + 1)])
        Ea = np.array([np.sum(seg[l:l + P] ** 2) for l in range(hi_i - lo_i + 1)])
        rho = num / np.sqrt(np.maximum(Ea * np.sum(bb * bb), 1e-300))
        j = int(np.argmax(rho))
        frac = 0.0
        if 0 < j < rho.size - 1:
            den = rho[j - 1] - 2 * rho[j] + rho[j + 1]
            frac = 0.5 * (rho[j - 1] - rho[j + 1]) / den if den < 0 else 0.0
        if rho[j] <= 0 or j in (0, rho.size - 1):
            continue
        obs_o.append(sx[0] + (lo_i + j + frac) * dx - gx[s])
        obs_w.append(rho[j])
        obs_d.append(d_k[k])
    obs_o, obs_w, obs_d = map(np.asarray, (obs_o, obs_w, obs_d))
    use = np.ones(obs_o.size, bool)
    scaled = eps.size > 1
    off, slope, slope_se, wander = o_best, e_best, math.nan, math.nan
    for _ in range(3):
        if use.sum() < (3 if scaled else 1):
            break
        w = obs_w[use] ** 2
        X = np.column_stack([np.ones(use.sum()), obs_d[use]]) if scaled else np.ones((use.sum(), 1))
        Wx = X * w[:, None]
        beta = np.linalg.solve(X.T @ Wx, Wx.T @ obs_o[use])
        off = float(beta[0])
        slope = float(beta[1]) if scaled else 0.0
        r_all = obs_o - off - slope * obs_d
        r = r_all[use]
        wander = float(np.sqrt(np.sum(w * r ** 2) / np.sum(w)))
        if scaled and use.sum() > 2:
            s2 = float(np.sum(w * r ** 2) / (use.sum() - 2))
            cov = np.linalg.inv(X.T @ Wx) * s2
            slope_se = float(math.sqrt(max(cov[1, 1], 0.0)))
        mad = 1.4826 * float(np.median(np.abs(r))) if r.size else 0.0
        new = np.abs(r_all) <= max(3.0 * mad, 0.25 * dx)
        if np.array_equal(new, use):
            break
        use = new
    line = off + slope * d_k
    agree = inside & (np.abs(best_o - line) <= ALIGN_AGREE_M)
    return {"offset": float(off), "slope": float(slope), "slope_se": float(slope_se),
            "wander": float(wander), "peak": float(np.mean(obs_w[use])) if use.sum() else 0.0,
            "peak_ratio": float(peak_ratio), "support": float(agree.sum() / max(int(inside.sum()), 1)),
            "pieces": int(inside.sum()), "used": int(use.sum()), "agree": int(agree.sum())}


def align_record_to_profile(profile_x_m, profile_z_m, record_channels: dict, record_distance_m,
                            speed_kmh, nominal_params: dict, *, offset_m: float = 0.0,
                            search_m: float | None = None, fit_scale: bool = True,
                            max_scale_error: float = MAX_SCALE_ERROR,
                            min_overlap_m: float = MIN_OVERLAP_M,
                            dx_m: float | None = None) -> ProfileAlignment:
    """Where a record lies on a measured profile: its offset (and distance scale) found by
    cross-correlation over the whole profile, before any vehicle factor is fitted.

    Method
    ------
    1. The nominal vehicle (payload 0) is simulated over the whole profile at the record's
       harmonic-mean speed (:func:`roadpipe.physics.vehicle.simulate`, zero-phase logger; a
       speed varying by more than 0.5 %: steps 2-3 once more with the vehicle simulated by
       :func:`roadpipe.physics.vehicle.simulate_drive` at the record's speed at each station
       where the first pass put the record, since the response's phase moves with the speed:
       measured on the survey example's 2 km run from 40 to 80 km/h, 0.14 m and a scale off
       by 1.8e-4 from one pass);
       simulation and record go onto grids of spacing ``dx`` (the coarser of the two
       spacings; :func:`roadpipe.physics.sampling.to_distance_grid`) and are whitened in
       :data:`ALIGN_BAND_M` (:func:`_whitened`: the phase transform; the vehicle's factors and
       payload change amplitudes more than phases, so the peak stays put).
    2. The record is cut into pieces of :data:`ALIGN_CHUNK_M`; each piece is correlated
       (normalised, all channels together, FFT) with the simulation at every lag that keeps it
       on the profile, and its :data:`ALIGN_CANDIDATES` highest local maxima vote, with their
       correlation as weight, for the straight line ``offset + (scale - 1) (x - x0)`` through
       them: a Hough transform over offsets (bins of dx, ``offset_m +- search_m``) and scales
       (``1 +- max_scale_error``, steps that move the record's end by one dx; only 1 when
       ``fit_scale`` is false). A whole-record correlation would lose its peak to a scale off
       by 0.1 % (0.6 m of drift over 600 m, more than the band's shortest wave); the pieces
       keep it.
    3. The best line is refined: each piece's correlation maximum within 2 m of it (parabola),
       a weighted least-squares line through them (weights: correlation squared), pieces
       farther than 3 robust standard deviations dropped, twice. The fraction of pieces whose
       own best candidate agrees with the line within :data:`ALIGN_AGREE_M` is the
       ``support``; below :data:`ALIGN_MIN_SUPPORT` the peak is weak. Votes of the best line
       over the best line whose offset is farther than the wheelbase + 2 m (the rear axle
       meets the road one wheelbase after the front) below :data:`ALIGN_MIN_PEAK_RATIO`:
       ambiguous.

    Measured (1.2 km class C profile, 40 km/h, nominal truck +-10 %, true payload 0.3, 2 %
    noise; tests/test_calibration_alignment.py): see that file's docstrings.

    Parameters
    ----------
    profile_x_m, profile_z_m : array_like (N,)
        The measured profile: stations [m] (strictly increasing; irregular ones are
        interpolated linearly to their mean spacing) and elevation [m].
    record_channels : dict of str to array_like (T,)
        Accelerations ``accel_<dof>_<unit>`` at ``record_distance_m``.
    record_distance_m : array_like (T,)
        The record's own stationing [m] (non-decreasing).
    speed_kmh : float or array_like
        Speed [km/h] (a constant or per sample; its harmonic mean is used).
    nominal_params : dict
        The nominal vehicle.
    offset_m : float
        Centre of the search [m]: a known start of the record on the profile (0: the two
        stationings agree roughly).
    search_m : float, optional
        Half-width of the search about ``offset_m`` [m]; default the longer of the profile and
        the record (every offset at which they overlap when the two stationings start within
        that of each other).
    fit_scale : bool
        Search the distance scale as well (else 1).
    max_scale_error : float
        Largest |scale - 1| searched.
    min_overlap_m : float
        Offsets leaving less overlap of record and profile are not searched.
    dx_m : float, optional
        Grid spacing [m] (default: the coarser of the profile's and the record's).

    Raises
    ------
    ValueError
        No offset within the search leaves ``min_overlap_m`` of overlap (message: "do not
        overlap ..."), or inputs :func:`calibrate_on_known_road` would refuse.
    """
    t0 = time.perf_counter()
    px = _finite_vector("profile distance_m", profile_x_m)
    pz = _finite_vector("profile elevation_m", profile_z_m)
    if px.size != pz.size or px.size < 2 or (np.diff(px) <= 0).any():
        raise ValueError("profile: distance_m must increase strictly, one elevation_m each")
    dx_p = float((px[-1] - px[0]) / (px.size - 1))
    if np.max(np.abs(np.diff(px) - dx_p)) > 1e-6 * dx_p:
        grid = px[0] + dx_p * np.arange(px.size)
        pz = np.interp(grid, px, pz)
        px = grid
    rx = _finite_vector("record distance_m", record_distance_m)
    channels = list(record_channels)
    rch = {c: _finite_vector(f"record {c}", record_channels[c]) for c in channels}
    steps = np.diff(rx)
    dx_r = float(np.median(steps[steps > 0])) if (steps > 0).any() else dx_p
    dx = float(dx_m) if dx_m is not None else (dx_p if dx_r <= dx_p * (1 + 1e-3) else dx_r)
    sp = np.atleast_1d(np.asarray(speed_kmh, float))
    v = float(1.0 / np.mean(1.0 / sp))
    offset_m = float(offset_m)
    L_p, L_r = float(px[-1] - px[0]), float(rx[-1] - rx[0])
    half = max(L_p, L_r) if search_m is None else float(search_m)
    # offsets at which the record overlaps the profile by >= min_overlap_m
    o_lo = max(offset_m - half, float(px[0] - rx[-1] + min_overlap_m))
    o_hi = min(offset_m + half, float(px[-1] - rx[0] - min_overlap_m))
    if o_hi < o_lo:
        raise ValueError(f"profile ({px[0]:.6g}-{px[-1]:.6g} m) and record ({rx[0]:.6g}-"
                         f"{rx[-1]:.6g} m) do not overlap by {min_overlap_m:g} m at any offset "
                         f"within {offset_m:+.4g} +- {half:.4g} m; give the record's start "
                         "on the profile (offset_m) or a wider search")

    veh = _vehicle.assemble_lpp(nominal_params)
    excl = float(veh.wheelbase_m) + 2.0
    band = (1.0 / ALIGN_BAND_M[1], min(1.0 / ALIGN_BAND_M[0], 0.35 / dx))
    gx, rg, _ = sampling.to_distance_grid(rx, rch, dx, start_m=float(rx[0]))
    b = _whitened(np.column_stack([rg[c] for c in channels]), dx, band)
    origin = float(rx[0])
    P = max(int(round(ALIGN_CHUNK_M / dx)), 8)
    n_pieces = max(1, b.shape[0] // P)
    if fit_scale and n_pieces >= 4 and max_scale_error > 0:
        de = dx / max(L_r, dx)                     # moves the record's end by one dx
        n_e = int(math.ceil(max_scale_error / de))
        eps = np.arange(-n_e, n_e + 1) * de
    else:
        eps = np.zeros(1)

    def simulated(v_st):
        """The nominal vehicle over the profile at a constant speed [km/h] or one per station,
        whitened on the profile's grid at dx: ``(a, sx)``."""
        if np.ndim(v_st) == 0:
            sim = _vehicle.simulate(px, pz, float(v_st), veh, antialias="zero_phase",
                                    internal_rate_hz=CALIBRATION_INTERNAL_RATE_HZ)
        else:
            rate = max(100.0, 2.0 * float(np.max(v_st)) / 3.6 / dx)
            sim = _vehicle.simulate_drive(px, pz, veh, v_st, log_rate_hz=rate,
                                          internal_rate_hz=max(CALIBRATION_INTERNAL_RATE_HZ, 2 * rate))
        sx, sch = sim["distance_m"], {c: sim[c] for c in channels}
        if np.ndim(v_st) or abs(dx - (sx[1] - sx[0])) > 1e-9 * dx:
            sx, sch, _ = sampling.to_distance_grid(sx, sch, dx, start_m=float(px[0]))
        return _whitened(np.column_stack([sch[c] for c in channels]), dx, band), sx

    # the speed: constant (within 0.5 %), else at each profile station once the first pass
    # (at the harmonic-mean speed) says where the record's samples lie on the profile
    varying = sp.size > 1 and float(np.max(np.abs(sp - v)) / v) >= 0.005
    a, sx = simulated(v)
    found = _align_pieces(a, sx, b, gx, origin, dx, P, o_lo, o_hi, eps, excl, band)
    passes = 1
    if varying and found["support"] >= ALIGN_MIN_SUPPORT:
        if sp.size == rx.size:
            pos = rx + found["offset"] + found["slope"] * (rx - origin)
            upos, iu = np.unique(pos, return_index=True)
            v_st = np.interp(px, upos, sp[iu] * (1.0 + found["slope"]))
        elif sp.size == px.size:
            v_st = sp
        else:
            v_st = None
        if v_st is not None:
            a, sx = simulated(v_st)
            found = _align_pieces(a, sx, b, gx, origin, dx, P, o_lo, o_hi, eps, excl, band)
            passes = 2
    off, slope, slope_se, wander = found["offset"], found["slope"], found["slope_se"], found["wander"]
    peak, peak_ratio, support = found["peak"], found["peak_ratio"], found["support"]
    n_in, used, n_agree = found["pieces"], found["used"], found["agree"]
    weak = support < ALIGN_MIN_SUPPORT or used < min(2, n_in)
    ambiguous = peak_ratio < ALIGN_MIN_PEAK_RATIO
    warnings = []
    if weak:
        warnings.append(
            f"the record's alignment with the profile is weak: {n_agree} of {n_in} "
            f"{ALIGN_CHUNK_M:g} m pieces agree on an offset (support {support:.2f}, below "
            f"{ALIGN_MIN_SUPPORT:g}); wrong profile, a record from another road, or a "
            "stationing that wanders")
    elif ambiguous:
        warnings.append(
            f"the record's alignment with the profile is ambiguous: the best offset "
            f"{off:+.2f} m has {peak_ratio:.2f}x the votes of another farther than {excl:.3g} m "
            f"(below {ALIGN_MIN_PEAK_RATIO:g}); give the record's start on the profile "
            "(offset_m) and a narrower search")
    return ProfileAlignment(
        offset_m=float(off), distance_scale=1.0 + float(slope), scale_std=float(slope_se),
        origin_m=origin, peak=peak, peak_ratio=float(peak_ratio), support=support,
        pieces=n_in, used=used, wander_m=float(wander), searched_m=(float(o_lo), float(o_hi)),
        weak=bool(weak), ambiguous=bool(ambiguous), seconds=time.perf_counter() - t0,
        warnings=warnings, passes=passes)


# ------------------------------------------------------------------ start from lat/lon
#: Fixes farther than this [m] from the profile's polyline are not on the profiled stretch
#: (the log's run-in or run-out on another road, a fix off by a multipath jump) and not used.
GPS_MAX_DISTANCE_M = 20.0
#: Fewest fixes on the profile for a start from lat/lon.
GPS_MIN_FIXES = 5
#: Half-width [m] of the cross-correlation search about a start from lat/lon: the mean of many
#: fixes is within a metre, but a GPS (or the profile's positions) may carry a bias of a few
#: metres; 15 m is 3x a consumer GPS's, and a fortieth of a 600 m profile, so the search cannot
#: lock onto a look-alike stretch elsewhere.
GPS_SEARCH_M = 15.0


@dataclass
class GpsStart:
    """Result of :func:`gps_start_on_profile`: where the record's fixes lie on the profile.

    The record's sample at ``x`` is at ``x + offset_m + (distance_scale - 1) (x - origin_m)``
    of the profile's stationing (``origin_m`` the record's first position); ``offset_std_m``
    and ``scale_std`` from the line's least squares (white-error form: GPS errors are
    correlated over seconds, so take them as a lower bound); ``fixes`` used of ``fixes_total``
    finite ones (off the polyline by more than :data:`GPS_MAX_DISTANCE_M`, beyond its ends, or
    3 robust standard deviations off the line: dropped); ``rms_along_m`` the rms of the used
    fixes' along-road residuals about the line, ``rms_across_m`` their rms distance from the
    polyline; ``found`` false (and ``warnings``) when fewer than :data:`GPS_MIN_FIXES` are
    left."""

    offset_m: float
    offset_std_m: float
    distance_scale: float
    scale_std: float
    origin_m: float
    fixes: int
    fixes_total: int
    rms_along_m: float
    rms_across_m: float
    found: bool
    warnings: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in (
            "offset_m", "offset_std_m", "distance_scale", "scale_std", "origin_m", "fixes",
            "fixes_total", "rms_along_m", "rms_across_m", "found", "warnings")}


def project_onto_polyline(east_m, north_m, vertex_east_m, vertex_north_m, vertex_station_m):
    """Stations [m] and distances [m] of points on a polyline: each point ``(east, north)``
    [m, tangent plane] projected onto the nearer of the two segments beside its nearest
    vertex, the station interpolated linearly along that segment. Also returns whether the
    projection fell on an end of the polyline (the point lies before or after it).

    Returns
    -------
    station_m, distance_m : ndarray
    at_end : ndarray of bool
    """
    P = np.column_stack([np.asarray(vertex_east_m, float), np.asarray(vertex_north_m, float)])
    st = np.asarray(vertex_station_m, float)
    Q = np.column_stack([np.asarray(east_m, float), np.asarray(north_m, float)])
    _, k = scipy.spatial.cKDTree(P).query(Q)
    best_s = np.full(Q.shape[0], np.nan)
    best_d = np.full(Q.shape[0], np.inf)
    best_end = np.zeros(Q.shape[0], bool)
    for j0 in (k - 1, k):                         # the segments before and after the vertex
        ok = (j0 >= 0) & (j0 < P.shape[0] - 1)
        j = np.clip(j0, 0, P.shape[0] - 2)
        a, b = P[j], P[j + 1]
        ab = b - a
        L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
        t = np.sum((Q - a) * ab, axis=1) / L2
        end = ((t < 0) & (j == 0)) | ((t > 1) & (j == P.shape[0] - 2))
        t = np.clip(t, 0.0, 1.0)
        d = np.hypot(*(Q - a - t[:, None] * ab).T)
        better = ok & (d < best_d)
        best_d = np.where(better, d, best_d)
        best_s = np.where(better, st[j] + t * (st[j + 1] - st[j]), best_s)
        best_end = np.where(better, end, best_end)
    return best_s, best_d, best_end


def gps_start_on_profile(profile_x_m, profile_lat_deg, profile_lon_deg, record_x_m,
                         record_lat_deg, record_lon_deg, *,
                         max_distance_m: float = GPS_MAX_DISTANCE_M) -> GpsStart:
    """Where a record lies on a measured profile from positions: the record's GPS fixes
    projected onto the profile's polyline.

    Both position sets go onto one plane tangent to the WGS84 ellipsoid at the profile's mean
    position (:func:`roadpipe.physics.geodesy.local_metres`); each fix is projected onto the
    polyline through the profile's stations (:func:`project_onto_polyline`), which gives its
    station ``s_i``; fixes off the polyline by more than ``max_distance_m`` or beyond its ends
    are not on the profiled stretch. The line ``s_i - x_i = offset + (k - 1) (x_i - x_0)``
    is fitted by least squares, fixes farther than 3 robust standard deviations dropped
    (twice): ``offset`` at the record's first position ``x_0`` and the distance scale ``k``.

    Parameters
    ----------
    profile_x_m, profile_lat_deg, profile_lon_deg : array_like (N,)
        The profile's stations [m] and their positions [deg] (NaN: none at that station).
    record_x_m, record_lat_deg, record_lon_deg : array_like (T,)
        The record's own stationing [m] and its fixes [deg] (NaN where there is no fix).
    max_distance_m : float
        Fixes farther than this from the polyline are not used [m].

    Raises
    ------
    ValueError
        Arrays of unequal lengths, or fewer than 2 profile stations with a position.
    """
    px, plat, plon = (np.asarray(a, float) for a in (profile_x_m, profile_lat_deg, profile_lon_deg))
    rx, rlat, rlon = (np.asarray(a, float) for a in (record_x_m, record_lat_deg, record_lon_deg))
    if not (px.shape == plat.shape == plon.shape) or not (rx.shape == rlat.shape == rlon.shape):
        raise ValueError(f"positions: the profile's stations ({px.size}), lat ({plat.size}) and "
                         f"lon ({plon.size}), and the record's ({rx.size}, {rlat.size}, "
                         f"{rlon.size}) must have one value each")
    pok = np.isfinite(px) & np.isfinite(plat) & np.isfinite(plon)
    if pok.sum() < 2:
        raise ValueError(f"positions: {int(pok.sum())} profile stations have a lat/lon; a "
                         "polyline needs >= 2")
    e, n, origin = geodesy.local_metres(plat[pok], plon[pok])
    rok = np.isfinite(rx) & np.isfinite(rlat) & np.isfinite(rlon)
    x0 = float(rx[np.isfinite(rx)][0]) if np.isfinite(rx).any() else 0.0
    total = int(rok.sum())
    warnings = []
    if total:
        qe, qn, _ = geodesy.local_metres(rlat[rok], rlon[rok], origin=origin)
        s, d, end = project_onto_polyline(qe, qn, e, n, px[pok])
        keep = (d <= float(max_distance_m)) & ~end
    else:
        s = d = np.zeros(0)
        keep = np.zeros(0, bool)
    xs, ds, dd = rx[rok][keep], (s - rx[rok])[keep], d[keep]
    use = np.ones(xs.size, bool)
    off, slope, off_se, slope_se, rms = math.nan, 0.0, math.nan, math.nan, math.nan
    for _ in range(3):
        if use.sum() < GPS_MIN_FIXES:
            break
        u = xs[use] - x0
        A = np.column_stack([np.ones(u.size), u]) if np.ptp(u) > 0 else np.ones((u.size, 1))
        coef, *_ = np.linalg.lstsq(A, ds[use], rcond=None)
        off, slope = float(coef[0]), float(coef[1]) if coef.size > 1 else 0.0
        res = ds - off - slope * (xs - x0)
        r_u = res[use]
        rms = float(np.sqrt(np.mean(r_u ** 2)))
        dof = max(u.size - A.shape[1], 1)
        cov = np.linalg.pinv(A.T @ A) * float(np.sum(r_u ** 2)) / dof
        off_se = float(math.sqrt(max(cov[0, 0], 0.0)))
        slope_se = float(math.sqrt(max(cov[1, 1], 0.0))) if coef.size > 1 else math.nan
        mad = 1.4826 * float(np.median(np.abs(r_u - np.median(r_u))))
        new = np.abs(res) <= max(3.0 * mad, 1e-9)
        if new.sum() < GPS_MIN_FIXES or np.array_equal(new, use):
            break
        use = new
    found = bool(use.sum() >= GPS_MIN_FIXES and math.isfinite(off))
    if not found:
        warnings.append(f"lat/lon: {int(keep.sum())} of the record's {total} fixes lie on the "
                        f"profile's polyline (within {max_distance_m:g} m, not beyond its ends); "
                        f"a start needs >= {GPS_MIN_FIXES}: another road, or the profile's "
                        "positions in another datum?")
    return GpsStart(offset_m=float(off), offset_std_m=float(off_se),
                    distance_scale=1.0 + float(slope), scale_std=float(slope_se),
                    origin_m=x0, fixes=int(use.sum()) if found else int(keep.sum()),
                    fixes_total=total, rms_along_m=float(rms),
                    rms_across_m=float(np.sqrt(np.mean(dd[use] ** 2))) if found else math.nan,
                    found=found, warnings=warnings)


#: How :func:`calibrate_on_known_road` finds the offset, in words (its result's ``alignment``).
ALIGNMENT_METHOD = ("coarse: whitened cross-correlation of the record's 50 m pieces with the "
                    "nominal vehicle simulated over the whole profile, a line through the "
                    "pieces' offsets (offset and distance scale); refined by the least-squares "
                    "fit with the vehicle factors")
#: The same when the start came from positions (:func:`gps_start_on_profile`).
GPS_ALIGNMENT_METHOD = ("lat/lon: the record's GPS fixes projected onto the profile's polyline "
                        "(WGS84 tangent plane) for the start; then " + ALIGNMENT_METHOD
                        + f" (searched within +-{GPS_SEARCH_M:g} m of that start)")
#: Relative rms residual (of any channel, over the rms of the measured channel) above which
#: a known-road fit is warned as poor. A fit that reaches the sensor noise leaves the noise:
#: measured 0.019-0.020 for 2 % white noise (tests/test_calibrate.py); the survey example's
#: car on its 2 km stretch (2 % noise) 0.013 / 0.016 (body / front axle). A noisy GPS speed
#: integrated into the stationing
#: (0.05 m/s white at 5 / 2 / 1 Hz, 800 m at 40 km/h) gave 0.046 / 0.079 / 0.106 (body) and
#: 0.100 / 0.171 / 0.244 (front axle), the axle factors then 0.6 / 2.7 / 3.6 % off against
#: 0.4 % without it; a record 30 m off and not searched, or the wrong profile, 1.2
#: (tests/test_calibration_alignment.py).
POOR_FIT_RELATIVE_RMS = 0.10


def poor_fit_warning(relative_rms: float, channel: str, coarse: "ProfileAlignment | None",
                     dx_m: float) -> str:
    """The warning of a known-road fit whose relative rms residual ``relative_rms`` (of
    ``channel``) is above :data:`POOR_FIT_RELATIVE_RMS`: the likely causes, the one the
    coarse alignment points to first (a weak peak: the wrong profile or misalignment; a
    stationing that wanders by more than a quarter of ``dx_m``: a noisy speed)."""
    causes = ["the record misaligned with the profile (offset or distance scale)",
              "a noisy or wrong speed (a noisy GPS speed integrated into distance makes the "
              "stationing wander)", "the wrong profile (another stretch, lane or direction)",
              "an accelerometer not where the vehicle file says (its sensors block: a body "
              "sensor ahead of or behind the c.o.g. sees the pitch too; or estimate its "
              "position with the factors: estimate_sensor_position)"]
    seen = ""
    if coarse is not None:
        if not coarse.found:
            seen = "; the coarse alignment found no clear peak"
        elif math.isfinite(coarse.wander_m) and coarse.wander_m > 0.25 * dx_m:
            causes.insert(0, causes.pop(1))
            seen = (f"; the record's 50 m pieces wander by {coarse.wander_m:.3g} m rms about "
                    "their line on the profile")
    return (f"poor fit: the relative rms residual of {channel} is {relative_rms:.3f} (above "
            f"{POOR_FIT_RELATIVE_RMS:g}; a fit that reaches the sensor noise leaves about its "
            f"level){seen}; likely causes: {'; '.join(causes)}; the factors may be biased")


def _is_position(name: str) -> bool:
    """A fitted position [m] (``cog_shift_m``, a body sensor's), not a factor."""
    return name == "cog_shift_m" or sensor_channel(name) is not None


def sensor_position_declared(nominal_params: dict, channels) -> bool:
    """Whether the vehicle file states where every body accelerometer among ``channels`` is
    (its ``sensors`` block): the default of ``roadpipe calibrate --estimate-sensor-position
    auto`` and of the survey's ``calibration.estimate_sensor_position: auto`` is to estimate
    the position when it is not (the c.o.g. is then only an assumption,
    :func:`roadpipe.physics.vehicle.with_defaults`), and to keep a declared one."""
    declared = (nominal_params.get("sensors") or {})
    return all(c in declared for c in channels if c in _vehicle.BODY_CHANNELS)


def _fitted_positions(nominal_params: dict, channels, fit_sensor_position: bool,
                      fit_cog: bool) -> list:
    """Names of the positions :func:`calibrate_on_known_road` adds to its factors."""
    out = ["cog_shift_m"] if fit_cog else []
    if fit_sensor_position:
        body = [c for c in channels if c in _vehicle.BODY_CHANNELS]
        if not body:
            raise ValueError(f"fit_sensor_position: none of the channels ({', '.join(channels)}) "
                             f"is a body accelerometer ({', '.join(_vehicle.BODY_CHANNELS)}); "
                             "an axle's accelerometer is on its axle")
        out += [sensor_parameter(c) for c in body]
    return out


def calibrate_on_known_road(profile_x_m, profile_z_m, record_channels: dict, record_distance_m,
                            speed_kmh, nominal_params: dict, *, factors=KNOWN_ROAD_FACTORS,
                            bounds: dict | None = None, fit_offset: bool = True,
                            max_offset_m: float = 5.0, offset_m: float | None = None,
                            align: bool = True, search_m: float | None = None,
                            fit_scale: bool = True, payload_starts=None,
                            min_overlap_m: float = MIN_OVERLAP_M,
                            max_nfev: int = 60, fit_sensor_position: bool = False,
                            fit_cog: bool = False, profile_positions=None,
                            record_positions=None) -> KnownRoadCalibration:
    """Fit payload and vehicle factors to a calibration record over a measured road profile.

    One function because the checks, the record's grid, the alignment, the Gauss-Newton fit and
    the diagnostics all use the same aligned arrays; its helpers hold the separable parts.

    Method
    ------
    1. The record's channels go onto the uniform comparison grid ``x_r0 + k dx`` (``x_r0`` the
       record's first position, ``dx`` the coarser of the profile's and the record's spacing)
       by :func:`roadpipe.physics.sampling.to_distance_grid` (zero phase: the logger model of the
       training data; a record already uniform at ``dx`` is used as it is, even off the
       profile's stations); a non-uniform profile is interpolated linearly to its mean spacing.
    2. For trial factors the vehicle (:func:`axle_scaled_parameters`, payload by
       :func:`roadpipe.physics.vehicle.assemble_lpp`) is simulated over the profile: at constant speed
       (the speed varies by < 0.5 % about its mean) by :func:`roadpipe.physics.vehicle.simulate` at
       the mean speed, else by :func:`roadpipe.physics.vehicle.simulate_drive` with the speed at
       each profile station (interpolated from the record's samples); zero-phase sampling,
       then onto the profile's grid at ``dx`` and moved onto the record's by a band-limited
       (FFT) fractional shift.
    0. Where the record lies on the profile (``fit_offset`` and ``align``): found over the
       whole profile first by :func:`align_record_to_profile` (whitened cross-correlation of
       the record's 50 m pieces with the nominal vehicle simulated over the profile; a straight
       line through the pieces' offsets gives the offset and the distance scale), searched
       within ``offset_m +- search_m`` (``offset_m``: a known start, default 0; ``search_m``
       default the longer of profile and record). When its peak is weak or ambiguous the fit
       starts at ``offset_m`` instead and says so in ``warnings``. A found scale is applied
       (``fit_scale``) when it moves the record's end by more than :data:`ALIGN_MIN_DRIFT_M`:
       the record's positions become ``x0 + s (x - x0)`` and its speeds ``s v`` (both come
       from one speed sensor or odometer). Without ``fit_offset`` the record is placed at
       ``offset_m`` (default 0) as it is.
    3. Sensor offset (``fit_offset``): the record's sample at ``x`` is the vehicle at
       ``x + offset_m`` (stationing misregistration, or a logger delay times the speed), refined
       within ``+-max_offset_m`` of the start of step 0 (the refinement window); started from
       the cross-correlation of the nominal simulation with the record and fitted with the
       factors (band-limited FFT shift of the simulation).
    4. Compared stretch: where both wheels are on the measured road (from profile start +
       wheelbase) and the record has data, less :data:`EDGE_SAMPLES` samples plus
       ``max_offset_m`` at each end. The vehicle's state where the stretch starts is not
       known (the simulation starts at rest on a flat lead-in; the body mode's damping ratio
       is ~0.03, so a start transient would need ~300 m to die away): its free response,
       ``C_acc exp(A t) x0`` for the trial vehicle, is projected out of the residual by linear
       least squares (variable projection, 2 n_dof coefficients shared by the channels).
    5. Residual: simulated minus measured, channel c divided by its noise-free rms (the
       simulation of the start vehicle on the stretch), channels stacked;
       ``scipy.optimize.least_squares`` (trf, bounded, 2-point Jacobian, x_scale 1). Start:
       the best of ``payload_starts`` (default 0 to 1 by 0.1) at nominal factors.
    6. Positions (``fit_sensor_position``, ``fit_cog``): the body accelerometer's position
       and the c.o.g.'s shift [m] are parameters of the same fit (absolute, not factors; in
       ``factors`` with the others, so several runs combine them and the calibrated vehicle
       carries them). A sensor's start is the least-squares value of its linear effect after
       step 5's start. The c.o.g. is identified only where the body couples the axles (the
       dynamic index ``I / (M a_f a_r)`` away from 1): measured within 3 mm on the truck
       (0.60), not identifiable on the city bus (~1.1, standard error 0.2-0.3 m, where a c.o.g.
       off the data sheet is absorbed by the other factors); config/README.md has the tables.
       Start from lat/lon (``profile_positions`` and ``record_positions``): before step 0's
       search, :func:`gps_start_on_profile`.

    Fit check: a relative rms residual above :data:`POOR_FIT_RELATIVE_RMS` on any channel is
    warned first (``poor_fit``), naming the likely causes (misalignment, a noisy speed, the
    wrong profile): a fit that reaches the sensor noise leaves about the noise's level (0.02
    for 2 % noise), and a factor pushed onto its bound by a misaligned record is a symptom,
    not a finding.

    Standard errors: ``s^2 (J^T J)^-1`` with ``s^2`` the residual variance (dof: samples less
    parameters less free-response coefficients), inflated by :func:`_se_inflation` for
    correlated residuals (model error is coloured; white sensor noise gives ~1).

    Identifiability (measured, :data:`KNOWN_ROAD_FACTORS`): the response to a road
    displacement does not change when all masses, stiffnesses and dampings are scaled by one
    number, so one absolute value is held (the front unsprung mass, nominal) and the payload
    is as right as that anchor: ``payload_fraction`` absorbs the anchor's error times the
    sprung mass (measured: 0.330 for a true 0.3 with the anchor 5 % low), while the calibrated
    vehicle's accelerations, and so a road reconstructed with it, do not depend on it. Beside
    the anchor, payload, pitch inertia, suspension stiffness and damping and tyre stiffness of
    each axle and the rear unsprung mass are identified from the sprung and front-axle
    channels (condition number 42, largest |correlation| 0.88) or from the sprung channel
    alone (118, 0.93). Fitting the front unsprung mass as well makes every pair correlated at
    > 0.998 (condition number 4300): not identifiable. Warnings: a factor on (within 0.1 % of
    the range of) its bound, a relative standard error above
    :data:`KNOWN_ROAD_FLAT_RELATIVE_SE`, a pair of estimates correlated above
    :data:`MAX_CORRELATION`.

    Parameters
    ----------
    profile_x_m, profile_z_m : array_like (N,)
        The measured profile: stations [m] (strictly increasing) and elevation [m].
    record_channels : dict of str to array_like (T,)
        Accelerations ``accel_<dof>_<unit>`` [m/s^2, pitch rad/s^2] at ``record_distance_m``.
    record_distance_m : array_like (T,)
        Front-axle position of each sample [m] on the profile's stationing (non-decreasing;
        repeated positions of a stop are averaged).
    speed_kmh : float or array_like (T,) or (N,)
        Speed [km/h], > 0: a constant, or one per record sample (or per profile station).
    nominal_params : dict
        The nominal vehicle (layout of ``data/haul_truck.yaml``).
    factors : sequence of str
        Factors to fit (:data:`KNOWN_ROAD_FACTORS` by default; names as
        :func:`axle_scaled_parameters` and ``payload_fraction``).
    bounds : dict, optional
        Overrides of the bounds ``name -> (lo, hi)`` (defaults: :data:`BOUNDS`, the same for the
        per-axle factors, (0.5, 1.5) for masses/inertia, ``+-max_offset_m`` for ``offset_m``,
        relative to the start of the fine fit).
    fit_offset : bool
        Find and fit the record's offset (else it is ``offset_m`` as given).
    max_offset_m : float
        Refinement window [m]: the fine fit's offset stays within this of its start.
    offset_m : float, optional
        The record's start on the profile [m] (its sample at ``x`` is the vehicle at
        ``x + offset_m``) as known: the centre of the coarse search, the fine fit's start when
        the search finds no clear peak, the offset itself without ``fit_offset``. Default 0.
    align : bool
        Search the offset over the whole profile first (step 0); false: the fine fit alone
        within ``offset_m +- max_offset_m`` (the calibration before the coarse search).
    search_m : float, optional
        Half-width [m] of the coarse search about ``offset_m`` (:func:`align_record_to_profile`);
        0: no coarse search (as ``align=False``).
    fit_scale : bool
        Apply the distance scale the coarse search finds.
    fit_sensor_position : bool
        Fit each body channel's accelerometer position [m ahead of the c.o.g.] as parameter
        ``<channel>_position_m`` (:func:`sensor_parameter`), started from the vehicle's
        ``sensors`` (0 when not declared) moved to the least-squares value of its linear
        effect (``zs'' - x theta''``), bounded by :func:`position_bounds`; reported in
        ``factors`` (absolute [m]) and ``sensor_position_m``, applied by
        :meth:`KnownRoadCalibration.vehicle_parameters`. Measured
        (``bench/bench_sensor_position.py``; true sensor 0-2 m ahead, declared at 0, 600 m,
        2 % noise): the bus's estimate within 0.3 mm (SE 1.8 mm), the truck's within 1.5 mm
        (SE 1.2 mm), residual 0.019, as when declared right (a declared 0 left 0.11-0.27 for
        0.5-1 m off).
    fit_cog : bool
        Fit ``cog_shift_m``, the c.o.g. that far [m] ahead of the vehicle file's with the body
        where it is (:func:`shifted_cog_parameters`; bounds +- :data:`COG_SHIFT_BOUND`
        wheelbases): see config/README.md for its identifiability.
    profile_positions : tuple of array_like, optional
        ``(lat, lon)`` [deg] at ``profile_x_m``, or ``(stations_m, lat, lon)`` at stations of
        their own (an irregular profile's): with ``record_positions`` and ``offset_m`` None,
        the search starts where the record's fixes lie on the profile
        (:func:`gps_start_on_profile`), within +- :data:`GPS_SEARCH_M` unless ``search_m``
        is given, and ``alignment["method"]`` starts with ``lat/lon``; too few fixes on the
        profile: a note, and the search as without positions.
    record_positions : tuple of array_like, optional
        ``(lat, lon)`` [deg] per record sample, NaN where there is no fix.

    Raises
    ------
    ValueError
        NaN/inf values, channels of another length, a speed <= 0, profile and record that do
        not overlap or overlap by less than ``min_overlap_m``, an unknown channel or factor,
        ``fit_sensor_position`` without a body channel.
    """
    t_start = time.perf_counter()
    factors = list(factors)
    if not factors:
        raise ValueError("no factor to fit")
    if len(set(factors)) != len(factors):
        raise ValueError(f"factors repeated: {factors}")
    positions = _fitted_positions(nominal_params, record_channels, fit_sensor_position, fit_cog)
    factors = factors + [n for n in positions if n not in factors]
    bnds = {}
    for name in factors:
        default = (position_bounds(_vehicle.validate_parameters(nominal_params), name)
                   if _is_position(name) else None)
        bnds[name] = tuple(float(b) for b in (bounds or {}).get(
            name, default if default is not None else factor_bounds(name)))
        if not bnds[name][0] < bnds[name][1]:
            raise ValueError(f"bounds of {name} must be (lo, hi) with lo < hi, got {bnds[name]}")
    max_offset_m = float(max_offset_m)
    if fit_offset:
        bnds["offset_m"] = tuple(float(b) for b in (bounds or {}).get(
            "offset_m", (-max_offset_m, max_offset_m)))
        max_offset_m = max(abs(b) for b in bnds["offset_m"])
    else:
        max_offset_m = 0.0
    notes = []

    # ------------------------------------------------------------------ inputs
    px = _finite_vector("profile distance_m", profile_x_m)
    pz = _finite_vector("profile elevation_m", profile_z_m)
    if px.size != pz.size or px.size < 2:
        raise ValueError(f"profile: distance_m ({px.size}) and elevation_m ({pz.size}) need "
                         "the same length >= 2")
    if (np.diff(px) <= 0).any():
        raise ValueError(f"profile distance_m must increase strictly (index "
                         f"{int(np.argmax(np.diff(px) <= 0)) + 1})")
    dx_p = float((px[-1] - px[0]) / (px.size - 1))
    if np.max(np.abs(np.diff(px) - dx_p)) > 1e-6 * dx_p:
        grid = px[0] + dx_p * np.arange(px.size)
        pz = np.interp(grid, px, pz)
        px = grid
        notes.append(f"profile: irregular stations interpolated linearly to {dx_p:.4g} m")
    rx = _finite_vector("record distance_m", record_distance_m)
    if not record_channels:
        raise ValueError("record: no acceleration channel")
    channels = list(record_channels)
    rch = {c: _finite_vector(f"record {c}", record_channels[c]) for c in channels}
    for c, a in rch.items():
        if a.size != rx.size:
            raise ValueError(f"record: channel {c} has {a.size} samples, distance_m {rx.size}")
    if rx.size < 2 or (np.diff(rx) < 0).any():
        raise ValueError("record distance_m must be non-decreasing with >= 2 samples")
    sp = np.asarray(speed_kmh, dtype=float)
    if sp.ndim > 1 or (sp.ndim == 1 and sp.size not in (rx.size, px.size)):
        raise ValueError(f"speed_kmh must be a scalar or one value per record sample "
                         f"({rx.size}) or profile station ({px.size}), got shape {sp.shape}")
    bad = ~(np.isfinite(sp) & (sp > 0))
    if np.any(bad):
        i = int(np.argmax(np.atleast_1d(bad)))
        raise ValueError(f"speed_kmh must be finite and > 0 (first bad value "
                         f"{float(np.atleast_1d(sp)[i])!r} at index {i}); a calibration run "
                         "must not stop")
    rows = _dof_rows(_vehicle.assemble_lpp(nominal_params), channels)

    # ------------------------------------------------------------------ alignment (step 0)
    given = 0.0 if offset_m is None else float(offset_m)
    if not math.isfinite(given):
        raise ValueError(f"offset_m must be finite, got {offset_m!r}")
    if search_m is not None and not float(search_m) >= 0:
        raise ValueError(f"search_m must be >= 0 (0: no search), got {search_m!r}")
    start, scale, coarse, how = given, 1.0, None, "given offset_m, not searched"
    pre_warnings = []
    gps = None
    if (profile_positions is None) != (record_positions is None):
        notes.append("lat/lon: only the " + ("profile" if record_positions is None else "record")
                     + " has positions; the start is found without them")
    elif profile_positions is not None and offset_m is None and fit_offset:
        pos = tuple(profile_positions)
        if len(pos) == 2:
            pos = (np.asarray(profile_x_m, float), *pos)
        gps = gps_start_on_profile(*pos, np.asarray(record_distance_m, float), *record_positions)
        if gps.found:
            given, how = gps.offset_m, "lat/lon projection"
            if search_m is None:
                search_m = GPS_SEARCH_M
            notes.append(f"lat/lon: {gps.fixes} of {gps.fixes_total} fixes on the profile put the "
                         f"record's start at {gps.offset_m:+.3f} m (rms {gps.rms_along_m:.3g} m "
                         f"along, {gps.rms_across_m:.3g} m across the road); searched within "
                         f"+-{float(search_m):g} m of it")
        else:
            notes += gps.warnings
    if fit_offset and align and (search_m is None or float(search_m) > 0):
        coarse = align_record_to_profile(px, pz, rch, rx, sp, nominal_params, offset_m=given,
                                         search_m=search_m, fit_scale=fit_scale,
                                         min_overlap_m=min_overlap_m)
        if coarse.found:
            start, how = coarse.offset_m, ("coarse alignment" if gps is None or not gps.found
                                           else "coarse alignment from the lat/lon start")
            drift = abs(coarse.distance_scale - 1.0) * float(rx[-1] - rx[0])
            if fit_scale and drift > ALIGN_MIN_DRIFT_M:
                scale = coarse.distance_scale
                notes.append(f"record: distance scale {scale:.6f} (+- {coarse.scale_std:.1e}) "
                             f"found against the profile applied to its positions and speeds "
                             f"({drift:.3g} m over the record)")
        else:
            start = given
            how = ("given offset_m" if gps is None or not gps.found else "lat/lon projection") \
                + " (the coarse alignment found no clear peak)"
            pre_warnings += [f"{w}; the fit started at offset_m {given:+.4g} m (refined within "
                             f"+-{max_offset_m:g} m)" for w in coarse.warnings]
    elif gps is not None and gps.found:
        start = given
    origin = float(rx[0])
    rx = origin + start + scale * (rx - origin)
    if scale != 1.0:
        sp = sp * scale

    lo = max(px[0], rx[0])
    hi = min(px[-1], rx[-1])
    overlap = hi - lo
    if overlap < min_overlap_m:
        what = ("do not overlap" if overlap <= 0 else f"overlap by only {overlap:.4g} m")
        where = "" if start == 0.0 else f" at offset {start:+.6g} m"
        raise ValueError(f"profile ({px[0]:.6g}-{px[-1]:.6g} m) and record ({rx[0]:.6g}-"
                         f"{rx[-1]:.6g} m{where}) {what}; a calibration needs >= "
                         f"{min_overlap_m:g} m of the record on the measured profile"
                         + "".join(f" ({w})" for w in pre_warnings))
    # speed: constant or per profile station
    if sp.ndim == 0:
        v_st = np.full(px.size, float(sp))
        v_rec = np.full(rx.size, float(sp))
    elif sp.size == rx.size:
        v_rec = sp
        ux, iu = np.unique(rx, return_index=True)
        v_st = np.interp(px, ux, sp[iu])
    else:
        v_st = sp
        v_rec = np.interp(rx, px, sp)
    in_overlap = (px >= lo) & (px <= hi)
    v_mean = float(1.0 / np.mean(1.0 / v_st[in_overlap]))   # harmonic: distance over time
    constant = float(np.max(np.abs(v_st[in_overlap] - v_mean)) / v_mean) < 0.005

    steps = np.diff(rx)
    dx_r = float(np.median(steps[steps > 0])) if (steps > 0).any() else dx_p
    # a record at the profile's spacing but for jitter (a time-logged record's integrated,
    # noisy speed) is compared on the profile's grid, not linearly interpolated to its own
    dx = dx_p if dx_r <= dx_p * (1 + 1e-3) else dx_r
    if dx > dx_p * (1 + 1e-6):
        notes.append(f"compared on the record's spacing {dx:.4g} m (the profile's is {dx_p:.4g} m)")
    # the record's own grid (from its first sample): a record at dx is then used as it is,
    # the simulation is moved onto it by the band-limited shift (no interpolation of the data)
    gx, meas, note = sampling.to_distance_grid(rx, rch, dx, start_m=float(rx[0]),
                                              antialias="zero_phase")
    if note:
        notes.append(f"record: {note}")
    meas = np.column_stack([meas[c] for c in channels])

    veh0 = _vehicle.assemble_lpp(nominal_params)
    L = float(veh0.wheelbase_m)
    margin = EDGE_SAMPLES * dx + max_offset_m
    x_s = max(px[0] + L, gx[0]) + margin
    x_e = min(px[-1], gx[-1]) - margin
    if x_e - x_s < 0.5 * min_overlap_m:
        raise ValueError(f"profile and record overlap by {overlap:.4g} m, but only "
                         f"{max(x_e - x_s, 0):.4g} m remain with both wheels on the profile "
                         f"(wheelbase {L:g} m) and {margin:.3g} m edges; need >= "
                         f"{0.5 * min_overlap_m:g} m")
    # simulate only the profile that matters (both wheels' road, filter edges, shift)
    keep = (px >= x_s - L - 2 * margin) & (px <= x_e + 2 * margin)
    sx, sz = px[keep], pz[keep]
    sv = v_st[keep]
    win_m = (gx >= x_s - 1e-9) & (gx <= x_e + 1e-9)
    meas_w = meas[win_m]
    xw = gx[win_m]

    def simulate(vals):
        veh = _vehicle.assemble_lpp(axle_scaled_parameters(nominal_params, vals),
                                    payload_fraction=vals.get("payload_fraction", 0.0))
        if constant:
            out = _vehicle.simulate(sx, sz, v_mean, veh, antialias="zero_phase",
                                    internal_rate_hz=CALIBRATION_INTERNAL_RATE_HZ)
            ox, ot = out["distance_m"], out["time_s"]
            och = {c: out[c] for c in channels}
        else:
            rate = max(100.0, 2.0 * float(np.max(sv)) / 3.6 / dx)
            out = _vehicle.simulate_drive(sx, sz, veh, sv, log_rate_hz=rate,
                                          internal_rate_hz=max(CALIBRATION_INTERNAL_RATE_HZ, 2 * rate))
            ox, ot = out["distance_m"], out["time_s"]
            och = {c: out[c] for c in channels}
        if abs(dx - (ox[1] - ox[0])) > 1e-9 * dx or not constant:
            gsx, och, _ = sampling.to_distance_grid(ox, och, dx, start_m=float(px[0]),
                                                   antialias="zero_phase")
            ot = np.interp(gsx, ox, ot)
            ox = gsx
        return veh, ox, ot, np.column_stack([och[c] for c in channels])

    names = factors + (["offset_m"] if fit_offset else [])
    count = [0]
    cache = {}

    def model(theta, with_basis=True):
        """Simulated channels on the window (shifted) and the free-response basis."""
        count[0] += 1
        vals = dict(zip(names, theta))
        veh, ox, ot, y = simulate(vals)
        off = float(vals.get("offset_m", 0.0))
        pos = (xw[0] + off - ox[0]) / dx          # where the window starts, in samples of ox
        i0 = int(math.floor(pos + 1e-9))
        y = _shift(y, pos - i0)[i0:i0 + xw.size]
        tw = np.interp(xw + off, ox, ot)
        B = (_free_response_basis(veh, _dof_rows(veh, channels), tw - tw[0]) if with_basis
             else None)
        return y, B

    declared = (_vehicle.validate_parameters(nominal_params).get("sensors") or {})
    theta_nominal = np.array([0.0 if n in ("payload_fraction", "offset_m", "cog_shift_m")
                              else declared.get(sensor_channel(n), 0.0) if sensor_channel(n)
                              else 1.0 for n in names])
    theta_nominal = np.clip(theta_nominal, [bnds[n][0] for n in names], [bnds[n][1] for n in names])
    y0, _ = model(theta_nominal, with_basis=False)
    w_rms = np.sqrt(np.mean((y0 - y0.mean(axis=0)) ** 2, axis=0))
    if not np.all(w_rms > 0):
        raise ValueError("the simulated accelerations are zero on the stretch (flat profile?)")
    weights = 1.0 / w_rms

    def residual(theta):
        y, B = model(theta)
        e = ((y - meas_w) * weights).ravel()
        Bw = (B * weights[None, :, None]).reshape(e.size, -1)
        norm = np.linalg.norm(Bw, axis=0)
        Bw = Bw[:, norm > 1e-12 * max(norm.max(), 1e-300)]
        Bn = Bw / np.linalg.norm(Bw, axis=0)
        # projection on span(Bn) through the small Gram matrix (an SVD of the tall Bn costs
        # ~100x more); directions with eigenvalue < 1e-10 of the largest are dropped
        lam, V = np.linalg.eigh(Bn.T @ Bn)
        ok = lam > 1e-10 * lam[-1]
        U = Bn @ (V[:, ok] / np.sqrt(lam[ok]))
        r = e - U @ (U.T @ e)
        cache["n_basis"] = int(ok.sum())
        return r

    # start: payload scan at nominal factors, then the offset by cross-correlation
    lo_b = np.array([bnds[n][0] for n in names])
    hi_b = np.array([bnds[n][1] for n in names])
    theta0 = theta_nominal.copy()
    if "payload_fraction" in names:
        ip = names.index("payload_fraction")
        grid_p = (np.arange(0.0, 1.0001, 0.1) if payload_starts is None
                  else np.asarray(payload_starts, float))
        grid_p = np.clip(grid_p, lo_b[ip], hi_b[ip])
        costs = []
        for p in grid_p:
            th = theta0.copy()
            th[ip] = p
            costs.append(float(np.sum(residual(th) ** 2)))
        theta0[ip] = grid_p[int(np.argmin(costs))]
    if fit_offset:
        io_ = names.index("offset_m")
        th = theta0.copy()
        th[io_] = 0.0
        y, _ = model(th, with_basis=False)
        lag_max = int(math.floor(max_offset_m / dx))
        lags = np.arange(-lag_max, lag_max + 1)
        a = (y - y.mean(axis=0)) * weights
        b = (meas_w - meas_w.mean(axis=0)) * weights
        T = a.shape[0]      # sum_i a[i + l] b[i]: the simulation at x + l dx against the record at x
        xc = np.array([np.sum(a[max(0, l):T + min(0, l)] * b[max(0, -l):T - max(0, l)])
                       for l in lags])
        j = int(np.argmax(xc))
        frac = 0.0
        if 0 < j < lags.size - 1:
            den = xc[j - 1] - 2 * xc[j] + xc[j + 1]
            frac = 0.5 * (xc[j - 1] - xc[j + 1]) / den if den < 0 else 0.0
        theta0[io_] = float(np.clip((lags[j] + frac) * dx, lo_b[io_], hi_b[io_]))
    # a body sensor's position enters its channel linearly (zs'' - x theta''): its start is
    # the least-squares x from the residuals at x and x + 1 m (two simulations)
    for n in names:
        if sensor_channel(n) is not None:
            i = names.index(n)
            th1 = theta0.copy()
            th1[i] = theta0[i] + 1.0
            r0, r1 = residual(theta0), residual(th1)
            d = r1 - r0
            if float(d @ d) > 0:
                theta0[i] = float(np.clip(theta0[i] - float(r0 @ d) / float(d @ d),
                                          lo_b[i], hi_b[i]))
    theta0 = np.clip(theta0, lo_b + 1e-6 * (hi_b - lo_b), hi_b - 1e-6 * (hi_b - lo_b))
    r_nom = residual(theta_nominal)

    res = scipy.optimize.least_squares(residual, theta0, bounds=(lo_b, hi_b), method="trf",
                                       x_scale=1.0, diff_step=1e-4, max_nfev=max_nfev,
                                       xtol=1e-8, ftol=1e-10)
    theta = res.x
    r = residual(theta)
    n_samples, n_ch = meas_w.shape
    R = r.reshape(n_samples, n_ch)
    J = res.jac
    dof = max(r.size - len(names) - cache.get("n_basis", 0), 1)
    s2 = float(np.sum(r ** 2) / dof)
    inflation = _se_inflation(R)
    # parameters on a bound: no standard error (they get the bound warning)
    on_bound = np.array([min(theta[i] - lo_b[i], hi_b[i] - theta[i]) < 1e-3 * (hi_b[i] - lo_b[i])
                         for i in range(len(names))])
    free = np.flatnonzero(~on_bound)
    se = np.full(len(names), np.nan)
    corr = np.full((len(names), len(names)), np.nan)
    cond = math.nan
    if free.size:
        Jf = J[:, free]
        cn = np.linalg.norm(Jf, axis=0)
        if np.all(cn > 0):
            sv_ = np.linalg.svd(Jf / cn, compute_uv=False)
            cond = float(sv_[0] / sv_[-1]) if sv_[-1] > 0 else math.inf
        try:
            cov = np.linalg.inv(Jf.T @ Jf) * s2 * inflation
            d = np.sqrt(np.clip(np.diag(cov), 0, None))
            se[free] = d
            corr[np.ix_(free, free)] = cov / np.outer(d, d)
        except np.linalg.LinAlgError:
            pass
    warnings = []
    for i, n in enumerate(names):
        if on_bound[i]:
            warnings.append(f"{n} = {theta[i]:.4g} sits on its bound [{lo_b[i]:g}, {hi_b[i]:g}]")
        elif _is_position(n):
            if not np.isfinite(se[i]) or se[i] > POSITION_FLAT_SE_M:
                warnings.append(f"{n} is not identifiable from this record (standard error "
                                f"{se[i]:.2g} m, above {POSITION_FLAT_SE_M:g} m)")
        elif n != "offset_m":
            ref = max(abs(theta[i]), 0.1)
            if not np.isfinite(se[i]) or se[i] / ref > KNOWN_ROAD_FLAT_RELATIVE_SE:
                warnings.append(f"{n} is not identifiable from this record (standard error "
                                f"{se[i]:.2g})")
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if np.isfinite(corr[i, j]) and abs(corr[i, j]) > MAX_CORRELATION:
                warnings.append(f"{names[i]} and {names[j]} are not separable from this record "
                                f"(correlation {corr[i, j]:+.3f}); fit their common factor")
    if not res.success:
        warnings.append(f"least squares did not converge ({res.message})")

    y_fit, B = model(theta)
    meas_rms = np.sqrt(np.mean((meas_w - meas_w.mean(axis=0)) ** 2, axis=0))
    rms = np.sqrt(np.mean(R ** 2, axis=0)) / weights
    R_nom = r_nom.reshape(n_samples, n_ch)
    rms_nom = np.sqrt(np.mean(R_nom ** 2, axis=0)) / weights
    vals = dict(zip(names, (float(t) for t in theta)))
    off = start + vals.pop("offset_m", 0.0)
    io_ = names.index("offset_m") if fit_offset else None
    rel = {c: float(x / m) for c, x, m in zip(channels, rms, meas_rms)}
    worst = max(rel, key=rel.get)
    poor = rel[worst] > POOR_FIT_RELATIVE_RMS
    if poor:
        pre_warnings.insert(0, poor_fit_warning(rel[worst], worst, coarse, dx))
    alignment = {
        "start": how, "given_offset_m": None if offset_m is None else given,
        "coarse": None if coarse is None else coarse.as_dict(),
        "start_offset_m": float(start), "refinement_window_m": float(max_offset_m),
        "offset_m": float(off), "distance_scale": float(scale),
        "method": ((GPS_ALIGNMENT_METHOD if gps is not None and gps.found else ALIGNMENT_METHOD)
                   if coarse is not None else
                   "lat/lon: the record's GPS fixes projected onto the profile's polyline; "
                   "refined by the least-squares fit" if gps is not None and gps.found else "none"),
        "gps": None if gps is None else gps.as_dict()}
    return KnownRoadCalibration(
        factors=vals,
        std_error={n: float(se[i]) for i, n in enumerate(names) if n != "offset_m"},
        offset_m=float(off), offset_std_m=float(se[io_]) if fit_offset else math.nan,
        rms_residual={c: float(x) for c, x in zip(channels, rms)},
        relative_rms_residual=rel,
        nominal_rms_residual={c: float(x) for c, x in zip(channels, rms_nom)},
        weights_rms={c: float(x) for c, x in zip(channels, w_rms)},
        parameters=list(names), correlation=corr.tolist(), condition_number=cond,
        se_inflation=float(inflation), stretch_m=(float(xw[0]), float(xw[-1])),
        samples=int(n_samples), dx_m=float(dx), speed_kmh=v_mean, channels=channels,
        evaluations=count[0], seconds=time.perf_counter() - t_start, cost=float(res.cost),
        warnings=pre_warnings + warnings, notes=notes, alignment=alignment,
        distance_scale=float(scale), scale_origin_m=origin, poor_fit=bool(poor),
        sensor_position_m={sensor_channel(n): vals[n] for n in names if sensor_channel(n)},
        sensor_position_std_m={sensor_channel(n): float(se[i]) for i, n in enumerate(names)
                               if sensor_channel(n)},
        cog_shift_m=vals.get("cog_shift_m"),
        cog_shift_std_m=(float(se[names.index("cog_shift_m")]) if "cog_shift_m" in names
                         else None))


# ----------------------------------------------------------------------------- saving
#: Runs whose factor disagrees beyond this chi-square tail probability (given their standard
#: errors) are warned: at 1e-3 the three 2 km runs of the example's car at 40, 60 and 80 km/h
#: (largest chi2 7.4 on 2 dof, p 0.025, pitch inertia) pass.
RUNS_DISAGREE_P = 1e-3


def combine_known_road_calibrations(cals) -> dict:
    """One vehicle from several :func:`calibrate_on_known_road` runs of it (same vehicle, same
    load; other speeds, other days): per factor the inverse-variance weighted mean.

    For factor f with run estimates f_i and standard errors s_i (weights w_i = 1/s_i^2; the
    runs whose s_i is finite, all of them equally weighted when none is):

        f = sum w_i f_i / sum w_i,   s = sqrt(1 / sum w_i) * max(1, sqrt(chi2 / (n - 1))),
        chi2 = sum w_i (f_i - f)^2,

    the standard error inflated by the Birge ratio when the runs scatter more than their own
    errors say (model error; measured on three runs of the example's car: the runs agree within
    0.5 % on every factor, about 1 % on the pitch inertia, chi2 up to 7.4 on 2 dof). A factor
    whose chi2 tail probability is below :data:`RUNS_DISAGREE_P` is warned: the runs do not
    describe one vehicle (a different load? a tyre pressure changed?).

    Parameters
    ----------
    cals : sequence of KnownRoadCalibration
        At least one, all with the same fitted factors.

    Returns
    -------
    dict
        ``factors``, ``std_error`` (combined), ``chi2`` and ``dof`` per factor (the runs with
        a finite standard error, less one), ``runs`` (count), ``warnings``.
    """
    cals = list(cals)
    if not cals:
        raise ValueError("no calibration run to combine")
    names = list(cals[0].factors)
    for k, c in enumerate(cals[1:], 1):
        if list(c.factors) != names:
            raise ValueError(f"calibration run {k} fitted {sorted(c.factors)}, run 0 {sorted(names)}: "
                             "runs to combine must fit the same factors")
    factors, std_error, chi2, dofs, warnings = {}, {}, {}, {}, []
    n = len(cals)
    for name in names:
        f = np.array([float(c.factors[name]) for c in cals])
        se = np.array([float(c.std_error.get(name, math.nan)) for c in cals])
        ok = np.isfinite(se) & (se > 0)
        dof = int(ok.sum()) - 1
        if ok.any():
            w = np.where(ok, 1.0 / np.where(ok, se, 1.0) ** 2, 0.0)
            mean = float(np.sum(w * f) / np.sum(w))
            c2 = float(np.sum(w * (f - mean) ** 2))
            birge = math.sqrt(c2 / dof) if dof >= 1 else 1.0
            std_error[name] = float(math.sqrt(1.0 / np.sum(w)) * max(1.0, birge))
        else:
            mean, c2, dof = float(np.mean(f)), math.nan, n - 1
            std_error[name] = (float(np.std(f, ddof=1) / math.sqrt(n)) if n > 1 else math.nan)
        factors[name], chi2[name], dofs[name] = mean, c2, dof
        if dof >= 1 and np.isfinite(c2):
            import scipy.stats

            p = float(scipy.stats.chi2.sf(c2, dof))
            if p < RUNS_DISAGREE_P:
                warnings.append(
                    f"{name}: the {dof + 1} runs with a standard error disagree beyond it "
                    f"(chi2 {c2:.3g} on {dof} dof, p {p:.2g}; estimates "
                    + ", ".join(f"{v:.4g}" for v in f[ok])
                    + "): not one vehicle at one load?")
    return {"factors": factors, "std_error": std_error, "chi2": chi2, "dof": dofs,
            "runs": n, "warnings": warnings}


# ----------------------------------------------------------------------------- command




# ======================================================================================
# Distance scale from the wheelbase delay
# ======================================================================================

#: Distance scales k (record distance / true distance) the likelihood is profiled over by
#: :func:`estimate_distance_scale`: 0.965-1.035 in steps of 0.5 % (odometer and GPS-speed
#: errors are within +-2 %; an optimum on the grid's edge is reported with a warning).
DISTANCE_SCALES = tuple(float(k) for k in np.round(np.arange(0.965, 1.03501, 0.005), 4))
#: Standard-error factor of the Whittle likelihood of Hann-tapered periodograms: neighbouring
#: bins' ordinates are correlated (|rho|^2 = 4/9 at one bin, 1/36 at two), which inflates the
#: variance of a sum over bins by 1 + 2 (4/9 + 1/36) = 35/18 over the independent-bin form.
WHITTLE_HANN_SE_FACTOR = math.sqrt(35.0 / 18.0)
#: Grid points either side of the best one the parabola of :func:`estimate_distance_scale`
#: is fitted to.
DISTANCE_SCALE_FIT_HALF_WIDTH = 2


@dataclass
class DistanceScale:
    """Result of :func:`estimate_distance_scale`.

    ``scale`` is k, the record's distance over the true one (a logged speed 1 % high gives
    k = 1.01; the true distances are the record's divided by k); ``std_error`` its standard
    error from the profile likelihood's curvature (NaN when the optimum is on the grid's
    edge); ``scales`` and ``nll`` the profile (negative log-likelihood minimised over every
    other parameter at each k); ``calibration`` the self-calibration at k = 1 it started from.
    """

    scale: float
    std_error: float
    scales: np.ndarray
    nll: np.ndarray
    calibration: "Calibration"
    seconds: float
    warnings: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"scale": self.scale, "std_error": self.std_error,
                "scales": [float(k) for k in self.scales], "nll": [float(x) for x in self.nll],
                "seconds": self.seconds, "warnings": list(self.warnings)}


def _theta_of(cal: "Calibration", channels, parameters) -> np.ndarray:
    """The optimiser's vector of a :class:`Calibration` (vehicle values, log Gd(n0), w, log noise)."""
    return np.array([cal.factors[p] for p in parameters] + [math.log(cal.gd_n0_m3), cal.waviness]
                    + [math.log(max(cal.noise_psd[c], 1e-300)) for c in channels], float)


def estimate_distance_scale(inputs, speed_kmh, dx_m: float, nominal: dict, channels, *,
                            calibration: "Calibration | None" = None,
                            segment_m: float = SEGMENT_M, band_cpm=None, scales=None,
                            parameters=PARAMETERS) -> DistanceScale:
    """Estimate the record's distance scale k from the wheelbase delay in its accelerations.

    If the logged speed is k times the true one (odometer tyre radius, GPS-speed bias), every
    record distance is k times the true one, and so is the record's speed. In the record's
    coordinates (its spacing ``dx_m``, its speed v) a wave of true wave number n_t appears at
    n = n_t / k and excites f = n_t v_t = n v — the frequency map is unchanged — while the rear
    wheel meets it one wheelbase L later in *true* distance, a phase ``2 pi n_t L = 2 pi n (k L)``:
    the record is exactly that of a vehicle whose road-input offsets (the wheelbase, every
    axle's offset) are k times its own, the vehicle's geometry (pitch lever arms) unchanged.
    The road's spectrum in the record's coordinates is ``k Gd(k n)``, for a power law a change
    of level only (absorbed by the free Gd(n0)), and the sensor noise, white in time, is
    ``N v`` per cycle/m in the record's coordinates as in the true ones. (Equivalently: the true
    spacing dx / k and speed v / k with the vehicle's own wheelbase; scaling the offsets is
    the cheaper form of the same likelihood.) So the profile likelihood over k is the
    Whittle likelihood of :func:`self_calibrate` with the offsets scaled, minimised over every
    other parameter (vehicle factors, road level and waviness, noise) at each k.

    The profile is evaluated on ``scales`` (default :data:`DISTANCE_SCALES`), each fit
    started from its neighbour's optimum (the first from ``calibration``, the self-calibration
    at k = 1, computed when not given); k̂ is the vertex of a parabola fitted to the best
    grid point and :data:`DISTANCE_SCALE_FIT_HALF_WIDTH` points either side, its standard
    error ``1 / sqrt(2 a)`` from the parabola's curvature a [nats], times
    :data:`WHITTLE_HANN_SE_FACTOR` (the Hann-tapered periodogram's neighbouring bins are
    correlated, which the Whittle likelihood ignores). The nominal vehicle's own errors are
    not in it, so it is still optimistic (``bench/bench_distance_scale.py`` measures its
    coverage: 48 % of +-1.96 SE intervals held the truth before the taper factor).

    Parameters
    ----------
    inputs : array_like (T, C)
        Acceleration channels [m/s^2] on the record's uniform distance grid.
    speed_kmh : float or array (T,)
        The record's speed [km/h] (as logged: the same scale as the distances).
    dx_m : float
        The record's station spacing [m].
    nominal, channels, segment_m, band_cpm, parameters
        As :func:`self_calibrate`.
    calibration : Calibration, optional
        The self-calibration of this record at k = 1 (the profile's start).
    scales : sequence of float, optional
        Increasing scales k to profile over (at least 3).

    Returns
    -------
    DistanceScale
    """
    t0 = time.perf_counter()
    channels = list(channels)
    parameters = tuple(parameters)
    u = np.asarray(inputs, float)
    if u.ndim == 1:
        u = u[:, None]
    ks = np.asarray(DISTANCE_SCALES if scales is None else scales, float)
    if ks.ndim != 1 or ks.size < 3 or not np.all(np.diff(ks) > 0) or not np.all(ks > 0):
        raise ValueError("scales must be at least 3 increasing positive values")
    if calibration is None:
        calibration = self_calibrate(u, speed_kmh, dx_m, nominal, channels, segment_m=segment_m,
                                     band_cpm=band_cpm, parameters=parameters)
    segs = segments(u, speed_kmh, dx_m, segment_m, band_cpm)
    lik = WhittleLikelihood(segs, nominal, channels, parameters)
    theta_c = _theta_of(calibration, channels, parameters)
    C = len(channels)
    bounds = [factor_bounds(p) for p in parameters]
    bounds += [(theta_c[len(parameters)] - 6, theta_c[len(parameters)] + 6), WAVINESS_BOUNDS]
    bounds += [(x - 12, x + 12) for x in theta_c[len(parameters) + 2:len(parameters) + 2 + C]]
    offsets = lik.family.offsets_m

    def profile(k, theta0):
        lik.phase = np.exp(-2j * math.pi * np.outer(lik.n, k * offsets))
        res = fisher_scoring(lik, theta0, bounds)
        return res["nll"], res["theta"]

    nll = np.full(ks.size, np.nan)
    start = int(np.argmin(np.abs(ks - 1.0)))
    nll[start], theta_start = profile(ks[start], theta_c)
    for direction in (1, -1):
        theta = theta_start
        i = start + direction
        while 0 <= i < ks.size:
            nll[i], theta = profile(ks[i], theta)
            i += direction
    best = int(np.argmin(nll))
    warnings = []
    h = DISTANCE_SCALE_FIT_HALF_WIDTH
    lo, hi = max(0, best - h), min(ks.size, best + h + 1)
    a = b = math.nan
    if best in (0, ks.size - 1):
        warnings.append(f"the distance scale's likelihood is best at the edge of the scales "
                        f"profiled ({ks[best]:.4g}); the scale is outside "
                        f"{ks[0]:.4g}-{ks[-1]:.4g} or not identifiable from this record")
    elif hi - lo >= 3:
        a, b, _ = np.polyfit(ks[lo:hi] - ks[best], nll[lo:hi], 2)
    if math.isfinite(a) and a > 0:
        k_hat = float(ks[best] - b / (2 * a))
        se = float(WHITTLE_HANN_SE_FACTOR / math.sqrt(2 * a))
        if not ks[lo] <= k_hat <= ks[hi - 1]:
            k_hat = float(np.clip(k_hat, ks[lo], ks[hi - 1]))
    else:
        k_hat, se = float(ks[best]), math.nan
        if not warnings:
            warnings.append("the distance scale's profile likelihood is not convex around its "
                            "best point: the scale is not identifiable from this record")
    lik.phase = np.exp(-2j * math.pi * np.outer(lik.n, offsets))
    return DistanceScale(k_hat, se, ks, nll, calibration, time.perf_counter() - t0, warnings)
