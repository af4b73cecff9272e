"""Model-based road reconstruction: Kalman filter and Rauch-Tung-Striebel smoother on the
8-DOF pitch-plane truck (Eq. 1, 6) augmented with an ISO 8608 road model.

This baseline USES THE VEHICLE'S PARAMETERS (masses, stiffnesses, damping, geometry, the
logger's anti-alias filter): the characterisation of the vehicle that Ngwangwa et al. (2010)
set out to avoid by learning the inverse from data. Run it with the parameters off (e.g. the
payload case: the smoother assumes the nominal truck while the truck carries +0.1..0.5 GVW)
to see what that dependence costs.

Road model (ISO 8608, Gd(n) = Gd(n0) (n / n0)^-2, n in cycles/m, one-sided)
---------------------------------------------------------------------------
A random walk in distance, ``dz/dx = xi(x)`` with white slope ``xi`` of two-sided density
``q_x`` [m^2/m] (``E[xi(x) xi(x')] = q_x delta(x - x')``), has the one-sided elevation PSD
``2 q_x / (2 pi n)^2 = q_x / (2 pi^2 n^2)`` [m^3]. Equating to ``Gd(n0) n0^2 / n^2`` gives

    ``q_x = 2 pi^2 n0^2 Gd(n0)``  [m^2/m]   (5.05e-5 m^2/m for class C, Gd = 256e-6 m^3).

In time at speed v the same road is ``dz/dt = w(t)``, white ``w`` of density ``v q_x``
[m^2/s]. The pure random walk has no stationary level (its mean is unobservable from
accelerations), so the model is the stationary integrated-OU variant
``dz/dx = -a z + xi``, ``a = 2 pi n_c`` with a corner ``n_c`` (``corner_cpm``): PSD
``q_x / (2 pi^2 (n^2 + n_c^2))``, equal to ISO 8608 for ``n >> n_c``, stationary variance
``q_x / (2 a)``.

What the prior assumes: the ISO 8608 slope ``n^-2`` (w = 2) at every wave number above a
long-wavelength corner, flat below it, no upper band edge, Gaussian and stationary, its level
moment-matched from the record (below). It is NOT the synthesis band of the simulated roads
(config ``road.psd.band_cpm``): a prior whose corner sits on the synthesis band's edge would
be tuned to the simulator (DESIGN: no inverse crime). The corner is chosen from what the
vehicle observes: accelerations carry almost nothing of waves longer than ~50 m (the long
edge of the reported 1-50 m band), so the corner must lie well below 1/50 m for the prior to
be ISO across the observable band, and no lower than the longest waves a few hundred metres
of record can pin down. Default ``n_c = 0.005`` cycles/m (1/(200 m)): the prior PSD is then
within 6 % of ``n^-2`` at 50 m (20 % low with 1/(100 m)).

Measured (noise-free and 5 % white-noise sprung-mass accelerations, zero-phase logger,
exact unladen truck, 20 and 50 km/h, four 1024 m class C roads, seeds 90000-90003): the
corner barely matters inside the observable band. Mean band-passed (1-50 m) R for
``n_c`` = 0.002 / 0.005 / 0.01 / 0.02 cycles/m differs by at most 0.0015 on roads synthesised
with the default band (0.01-2 cycles/m), with a different band (0.002-5 cycles/m, clipped
at Nyquist) and with w = 2.5, e.g. 20 km/h, 5 % noise, 0.002-5 band: 0.9120 / 0.9121 /
0.9126 / 0.9135. With the nominal (+-10 %) truck and the 5 % noise told, band R at 20 km/h
is 0.8954 / 0.8951 / 0.8937 / 0.8875 (either band) and 0.9353 / 0.9346 / 0.9317 / 0.9204
(w = 2.5): 1/(50 m) starts to cost; 1/(200 m) is within 0.001 of the best everywhere.
Raw (unfiltered) R does depend on the corner, and its best corner follows the synthesis
band (50 km/h: best 0.02 on the 0.01-2 band, 0.941; best 0.002-0.005 on the 0.002-5 band,
0.83): raw R rewards tuning to the simulator, which is why the choice is not made on it. Sampled every ``dx`` it is exactly the AR(1) sequence
``r[k+1] = phi r[k] + e[k]``, ``phi = exp(-a dx)``, ``var e = q_x (1 - phi^2) / (2 a)``;
between samples the road is linear (first-order hold), as :func:`roadpipe.physics.vehicle.simulate`
assumes.

Augmented discrete state (sampling interval ``T = dx / v``)
----------------------------------------------------------
``s[k] = [x_v (16: z, v of Eq. 6), x_f (8 per channel: anti-alias filter), r[k], r[k-1], ...,
r[k-D]]``. The rear wheel meets the front wheel's road one wheelbase later: with
``wheelbase / dx = D0 + alpha``, the rear input is ``(1 - alpha) r[k - D0] + alpha r[k - D0 - 1]``
(22 samples for 5.5 m at 0.25 m; linear interpolation between two taps otherwise). The
vehicle and filter (continuous ``A, B`` of :func:`roadpipe.physics.vehicle.state_space` plus the
filter) are discretised exactly with a first-order hold on both road inputs
(:func:`roadpipe.physics.vehicle.discretise`, as the simulator is); when dx does not divide the
wheelbase the rear road's knot inside the interval (at ``alpha T``) is honoured by two exact
sub-steps, so the model stays exact for the piecewise-linear road. The only process noise is
``e[k]``, which enters ``r[k+1]`` and, through the hold, ``x[k+1]``.

Anti-alias filter (``antialias``, mirroring :func:`roadpipe.physics.vehicle.simulate`):
:func:`roadpipe.physics.vehicle.simulate` low-passes the inputs at the internal rate with a digital
8th-order Butterworth at 0.4 x the output rate, either causally (``"causal"``, a logger's
analogue filter: it delays the band by about two samples) or forwards and backwards
(``"zero_phase"``, offline resampling: no delay).

* ``"zero_phase"`` (default; ``True``): no filter states. The zero-phase filter has unit
  gain and zero phase in the passband, so the sampled accelerations are the model's
  outputs there; above ~0.3 x the output rate it attenuates what the model predicts, which
  the smoother absorbs as measurement noise (measured relative rms difference to simulate:
  1.5e-3 - 1.8e-2 for the sprung mass, 0.08-0.19 for the front axle, whose spectrum rises
  to Nyquist, ``tests/test_kalman.py``). Without the filter's memory a missing sample
  costs more: a 4-sample gap drops band R 0.998 -> 0.970 (causal model: no loss).
* ``"causal"``: an analogue 8th-order Butterworth at the same cutoff on each acceleration
  channel, 8 states each (for a linear time-invariant system filtering the inputs equals
  filtering each measured channel). The digital filter is the bilinear transform of that
  analogue one, prewarped at the cutoff: at 2 kHz internal rate and cutoffs of 9-36 Hz
  their responses differ by < 1e-4 below the cutoff.
* ``"none"`` (``False``): plain sampling.

The smoother must be told the filter the data went through: a causal filter modelled as
absent (or the reverse) shifts the estimate by ~0.5 m at 4 samples/m.

Tyre damping: a damped tyre feeds the road velocity straight into the axle acceleration
(``c_t u' / m_u``). With filter states (``"causal"``) the filter integrates it exactly;
without them (``"zero_phase"``, ``"none"``) the measurement holds the road, not its
velocity, so the term is left out of the measurement and absorbed by the measurement noise.
It is small against the tyre spring (``c_t w / k_t``: 0.005 at 10 Hz for the packaged
passenger car, 29.2 N s/m on 351 kN/m; the haul truck's tyres are undamped, so nothing is
left out there). Measured on that car, 512 m class C, exact model, both channels: band R
0.99957 / 0.99979 at 40 / 80 km/h, against 0.99958 / 0.99977 when the simulated car's tyres
are undamped too (``tests/test_kalman.py::test_tyre_damping_left_to_the_noise``).
Extraneous forces (engine, tyre non-uniformity) are not modelled: they appear as model error.

Measurements: the chosen acceleration channels, white noise of variance
``R_c = noise_to_signal^2 var_c / (1 + noise_to_signal^2)``, ``var_c`` the record's channel
variance (``noise_to_signal`` = noise rms / clean-signal rms, as in
:func:`roadpipe.applications.simulation.drive`), or ``measurement_var_m2ps4`` given. Samples with NaN are
missing data (no update).

Road level: ``gd_n0_m3=None`` (default) sets Gd(n0) per record by moment matching: the
stationary variance of the model's first channel scales with Gd(n0), so
``Gd = Gd_ref * var_c / var_model(Gd_ref)``. A float fixes it (e.g. ``road.gd_n0("C")``).
Only the ratio of road level to noise matters to the estimate, so moment matching makes the
smoother scale-free.

Varying speed (``speed_kmh`` one value per sample): the road stays a state in DISTANCE, so
front and rear wheel see the same road and the delay register advances one station per
step whatever the speed; only the vehicle's sampling interval changes. Step k (station k to
k + 1) uses the model discretised over ``T_k = dx / v_k``, ``v_k`` the mean of the speeds at
stations k and k + 1, rounded to a bin (:data:`SPEED_BIN_KMH` = 0.1 km/h, so
``|v_k - bin| <= 0.05 km/h``, a relative step error <= 0.17 % at 30 km/h) with one model
per bin, cached; the bins' models come from ONE eigendecomposition of the continuous
vehicle (``_ModalFOH``; 1e-15 - 4e-13 relative to the matrix exponential, measured)
instead of one matrix exponential per bin. Measured cost of the rounding (three 520 m
drives at 30-70 km/h, ``tests/test_kalman.py``): band-passed (1-50 m) estimates differ
from the unrounded ones by 0.14-0.24 % rms, band R identical to 4 decimals. The filter is
the exact time-varying one, covariance in Joseph form, with the same Bryson-Frazier backward
pass; the prior is stationary at the first step's speed, and moment matching uses the
model's prior variance of the first channel propagated along the record's own speed history
and averaged over its stations. With the causal filter the cutoff follows the speed (as a
distance-domain filter's does in time): one eigendecomposition per bin.

Posterior draws (:meth:`KalmanSmoother.posterior_samples`): the simulation smoother of
Durbin & Koopman (2002). Under the model the posterior is Gaussian with the smoothed mean and
a covariance that does not depend on the data, so ``x_hat + (x_sim - x_hat_sim)`` (a
simulated road ``x_sim`` and its smoothed estimate from simulated measurements, the same
gains) is an exact joint draw; the gains are computed once per record and each draw costs
matrix-vector products. The draws carry the full amplitude of the road where the data say
little (the mean shrinks there; DESIGN, "Shrinkage"), so IRI and ISO class are computed on
each draw (:func:`iri_interval`, :func:`class_probabilities`) rather than on the mean.
Measured calibration: with the exact model (road drawn from this prior, plain sampling, 5 %
noise told, level told) the 90 % interval from 150 draws covered the true IRI on 37 of 40
100 m drives (70 of 80 50 m segments), the mean's IRI 5 % low (``tests/test_kalman.py``).
NOT calibrated off the model: on ISO-synthesised class C roads (synthesis band 0.01-2
cycles/m), simulate_drive at 30-70 km/h, zero-phase logger, default noise_to_signal 0.01
and moment matching, the 90 % interval covered 8 of 20 200 m drives (draws' median IRI
0.989 of the truth, the mean's 0.974, class C in every draw): the assumed 1 % noise and the
prior beyond the data's band make the interval too narrow.

Filter and smoother: the Kalman filter runs forward from the stationary prior (discrete
Lyapunov solution); once its gain has converged (relative change < 1e-12) it is frozen (the
steady-state filter, exact to that tolerance). The backward pass is the modified
Bryson-Frazier form of the RTS smoother (Bierman 1977), which needs no inverse of the
predicted covariance; it gives the same smoothed mean as RTS. The estimated profile is the
smoothed front road state ``r[k]``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.linalg
import scipy.signal

from roadpipe.physics import vehicle as _vehicle
from roadpipe.physics import assess
from roadpipe.physics.road import ISO_CLASSES


__all__ = ["KalmanSmoother", "DiscreteRoadModel", "road_process", "antialias_state_space",
           "discrete_model", "kalman_smooth", "tv_gains", "tv_smooth", "tv_smoothed_var",
           "TimeVaryingGains", "iri_interval", "class_probabilities", "GD_REF_M3",
           "SPEED_BIN_KMH", "conformal_iri_calibration", "calibrated_iri_interval"]

#: Reference road level for the unit model and moment matching: ISO 8608 class C mean [m^3].
GD_REF_M3 = 256e-6

#: Default speed bin of the varying-speed smoother [km/h] (module docstring, "Varying speed").
SPEED_BIN_KMH = 0.1


def road_process(gd_n0_m3: float, dx_m: float, n0_cpm: float = 0.1, corner_cpm: float = 0.005):
    """Discrete road model ``r[k+1] = phi r[k] + e[k]`` (module docstring).

    Returns
    -------
    phi : float
        AR(1) coefficient ``exp(-2 pi corner_cpm dx)`` [-] (1 for ``corner_cpm = 0``).
    var_e : float
        Variance of ``e`` [m^2]; ``q_x dx`` for the pure random walk.
    q_x : float
        Slope white-noise density ``2 pi^2 n0^2 Gd(n0)`` [m^2/m].
    """
    q_x = 2.0 * math.pi**2 * n0_cpm**2 * float(gd_n0_m3)
    a = 2.0 * math.pi * float(corner_cpm)
    if a == 0:
        return 1.0, q_x * dx_m, q_x
    phi = math.exp(-a * dx_m)
    return phi, q_x * (1.0 - phi**2) / (2.0 * a), q_x


def antialias_state_space(cutoff_hz: float, order: int = _vehicle.ANTIALIAS_ORDER):
    """Analogue Butterworth low-pass ``x' = A x + B u, y = C x`` (unit DC gain), the
    continuous counterpart of the logger filter of :func:`roadpipe.physics.vehicle.simulate`.

    Built from the normalised prototype (``scipy.signal.buttap``) and scaled in time by
    ``wc = 2 pi cutoff_hz``, which keeps the matrices well conditioned.
    """
    z, p, k = scipy.signal.buttap(order)
    A, B, C, D = scipy.signal.zpk2ss(z, p, k)
    wc = 2.0 * math.pi * cutoff_hz
    A, B = np.real(A) * wc, np.real(B) * wc
    C = np.real(C)
    # balance B and C (DC gain unchanged): similar scale for every state
    g = math.sqrt(np.linalg.norm(B) / max(np.linalg.norm(C), 1e-300))
    return A, B / g, C * g


class DiscreteRoadModel(NamedTuple):
    """Augmented discrete model at unit road level (``Gd(n0) = GD_REF_M3``).

    ``s[k+1] = F s[k] + G e[k]``, ``var e = q``; ``y[k] = H s[k] + noise``.
    """
    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    q: float
    P0: np.ndarray          # stationary covariance of s at Gd = GD_REF_M3
    road_index: int         # index of r[k] (the front road) in s
    delay_samples: float    # wheelbase / dx
    n_vehicle: int
    n_filter: int


def _channel_rows(veh, channels):
    """The channels' rows of the state space's acceleration outputs (``ss.C[n:2n]``), with each
    sensor's position (:func:`roadpipe.physics.vehicle.channel_weights`)."""
    return _vehicle.channel_weights(veh, channels)


ANTIALIAS_MODES = _vehicle.ANTIALIAS_MODES


_antialias_mode = _vehicle.antialias_mode


def _check_speed_dx(speed_kmh, dx_m):
    speed_kmh, dx_m = float(speed_kmh), float(dx_m)
    if not math.isfinite(speed_kmh) or speed_kmh <= 0:
        raise ValueError(f"speed_kmh must be finite and > 0, got {speed_kmh}")
    if not math.isfinite(dx_m) or dx_m <= 0:
        raise ValueError(f"dx_m must be finite and > 0, got {dx_m}")
    return speed_kmh, dx_m


class _Continuous(NamedTuple):
    """Continuous vehicle (+ causal filter) ``x' = Ac x + Bc u + Bd u'`` and its outputs."""
    Ac: np.ndarray
    Bc: np.ndarray
    Bd: np.ndarray
    Cacc: np.ndarray
    Dacc: np.ndarray
    Cf: np.ndarray | None
    nv: int
    nfo: int
    nch: int
    nr: int


def _continuous(veh, channels, speed_kmh, dx_m, causal):
    """Continuous augmented vehicle; speed enters only through the causal filter's cutoff
    (0.4 x the output rate v / dx)."""
    ss = _vehicle.state_space(veh)
    nr = len(veh.road_inputs)
    nv = ss.A.shape[0]
    W = _channel_rows(veh, channels)
    nch = W.shape[0]
    n = veh.n_dof
    Cacc, Dacc = W @ ss.C[n:2 * n], (W @ ss.D[n:2 * n])[:, :nr]
    Dv = W @ ss.Dv[n:2 * n]
    Bv = ss.B[:, :nr]
    Cf = None
    if causal:
        fs_out = speed_kmh / 3.6 / dx_m
        Af, Bf, Cf = antialias_state_space(_vehicle.ANTIALIAS_CUTOFF_FRACTION * fs_out)
        nfo = Af.shape[0]
    else:
        # a damped tyre feeds the road VELOCITY straight into the axle's acceleration
        # (Dv u'); without filter states the measurement can only hold the road itself, so
        # that term is left to the measurement noise (module docstring, "Tyre damping")
        nfo = 0
    nx = nv + nfo * nch
    Ac = np.zeros((nx, nx))
    Bc = np.zeros((nx, nr))
    Bd = np.zeros((nx, nr))
    Ac[:nv, :nv] = ss.A
    Bc[:nv] = Bv
    for j in range(nch if causal else 0):             # filter states, one block per channel
        sl = slice(nv + j * nfo, nv + (j + 1) * nfo)
        Ac[sl, sl] = Af
        Ac[sl, :nv] = Bf @ Cacc[j:j + 1]
        Bc[sl] = Bf @ Dacc[j:j + 1]
        Bd[sl] = Bf @ Dv[j:j + 1]
    return _Continuous(Ac, Bc, Bd, Cacc, Dacc, Cf, nv, nfo, nch, nr)


class _ModalFOH:
    """Exact first-order-hold discretisation of ``x' = A x + B u + B_rate u'`` at any step
    from ONE eigendecomposition of ``A`` (what :func:`roadpipe.physics.vehicle.discretise` gives
    with one matrix exponential per step): ``Phi = V e^(Lambda h) V^-1``,
    ``int_0^h e^(A(h-s)) ds = V h phi1(Lambda h) V^-1`` and
    ``int_0^h e^(A(h-s)) s/h ds = V h phi2(Lambda h) V^-1``, ``phi1(z) = (e^z - 1) / z``,
    ``phi2(z) = (e^z - 1 - z) / z^2`` (series near 0). Used for the speed bins of the
    varying-speed smoother, where a matrix exponential per bin would dominate the cost;
    checked against the matrix exponential at construction (``max_rel_error``)."""

    def __init__(self, A, B, B_rate):
        lam, V = np.linalg.eig(A)
        self.lam, self.V = lam, V
        Vi = np.linalg.inv(V)
        self.Vi, self.Bm, self.Bdm = Vi, Vi @ B, Vi @ B_rate

    def __call__(self, h):
        z = self.lam * h
        e = np.exp(z)
        small = np.abs(z) < 1e-3
        zs = np.where(small, 1.0, z)
        phi1 = np.where(small, 1.0 + z / 2 + z * z / 6 + z**3 / 24, np.expm1(z) / zs)
        phi2 = np.where(small, 0.5 + z / 6 + z * z / 24 + z**3 / 120,
                        (np.expm1(z) - z) / (zs * zs))
        V = self.V
        Phi = np.real((V * e) @ self.Vi)
        rate = (V * phi1) @ self.Bdm                    # phi1(A h) B_rate (u1 - u0)
        G1 = (V * (h * phi2)) @ self.Bm + rate
        G0 = (V * (h * (phi1 - phi2))) @ self.Bm - rate
        return Phi, np.real(G0), np.real(G1)


def _discrete_parts(veh, channels, speed_kmh, dx_m, antialias, n0_cpm, corner_cpm, foh=None):
    """F, G, H, var_e, road index, delay, n_vehicle, n_filter of :func:`discrete_model`
    (no stationary covariance, no stability check). ``foh(h) -> Phi, Gam0, Gam1``: the
    vehicle's first-order-hold discretisation over h (default one matrix exponential)."""
    speed_kmh, dx_m = _check_speed_dx(speed_kmh, dx_m)
    causal = _antialias_mode(antialias) == "causal"
    v = speed_kmh / 3.6
    T = dx_m / v
    cont = _continuous(veh, channels, speed_kmh, dx_m, causal)
    Ac, Bc, Bd, Cacc, Dacc = cont.Ac, cont.Bc, cont.Bd, cont.Cacc, cont.Dacc
    nv, nfo, nch, nr = cont.nv, cont.nfo, cont.nch, cont.nr
    nf = nfo * nch
    nx = nv + nf
    if foh is None:
        def foh(h):
            """Exact discretisation over h with u linear on it: xi+ = Phi xi + G0 u0 + G1 u1."""
            return _vehicle.discretise(Ac, Bc, h, "foh", B_rate=Bd)

    # delay register of the front road
    D = veh.wheelbase_m / dx_m if nr > 1 else 0.0
    D0 = int(math.floor(D + 1e-9))
    alpha = D - D0 if abs(D - round(D)) > 1e-9 else 0.0
    if nr > 1 and D0 < 1:
        raise ValueError(f"wheelbase {veh.wheelbase_m} m is shorter than the spacing {dx_m} m")
    nreg = (D0 + (1 if alpha > 0 else 0)) + 1 if nr > 1 else 1
    ns = nx + nreg
    i0 = nx
    phi, var_e, _ = road_process(GD_REF_M3, dx_m, n0_cpm, corner_cpm)
    L0 = np.zeros((nr, ns))     # u_k from s[k]
    L1 = np.zeros((nr, ns))     # u_k+1 from s[k] (without the new noise)
    L0[0, i0] = 1.0
    L1[0, i0] = phi
    if nr > 1:
        L0[1, i0 + D0] += 1.0 - alpha
        L1[1, i0 + D0 - 1] += 1.0 - alpha
        if alpha > 0:
            L0[1, i0 + D0 + 1] += alpha
            L1[1, i0 + D0] += alpha
    # u_k+1 = L1 s[k] + e1 e[k] (the new front sample carries the noise)
    e1 = np.zeros(nr)
    e1[0] = 1.0
    F = np.zeros((ns, ns))
    G = np.zeros(ns)
    if alpha == 0:
        Phi, Gam0, Gam1 = foh(T)
        F[:nx, :nx] = Phi
        F[:nx] += Gam0 @ L0 + Gam1 @ L1
        G[:nx] = Gam1 @ e1
    else:
        # the rear road is linear between ITS knots, which it passes at t_k + alpha T
        # (rear position (k - D0 - alpha) dx + v t): two exact sub-steps, alpha T and
        # (1 - alpha) T, with the mid-interval inputs u_m = Lm s[k] + em e[k]
        Lm = np.zeros((nr, ns))
        Lm[0, i0] = 1.0 - alpha + alpha * phi
        Lm[1, i0 + D0] = 1.0
        em = np.zeros(nr)
        em[0] = alpha
        Pa, Ga0, Ga1 = foh(alpha * T)
        Pb, Gb0, Gb1 = foh((1.0 - alpha) * T)
        F[:nx, :nx] = Pb @ Pa
        F[:nx] += Pb @ Ga0 @ L0 + (Pb @ Ga1 + Gb0) @ Lm + Gb1 @ L1
        G[:nx] = (Pb @ Ga1 + Gb0) @ em + Gb1 @ e1
    F[i0, i0] = phi
    for i in range(1, nreg):
        F[i0 + i, i0 + i - 1] = 1.0
    G[i0] = 1.0
    H = np.zeros((nch, ns))
    if causal:
        for j in range(nch):
            H[j, nv + j * nfo: nv + (j + 1) * nfo] = cont.Cf
    else:
        H[:, :nv] = Cacc
        H += Dacc @ L0
    return F, G, H, var_e, i0, D, nv, nf


def discrete_model(veh, channels, speed_kmh: float, dx_m: float, *, antialias="zero_phase",
                   n0_cpm: float = 0.1, corner_cpm: float = 0.005) -> DiscreteRoadModel:
    """Augmented discrete state space of `veh` with road model and wheelbase delay register.

    Parameters
    ----------
    veh : roadpipe.physics.vehicle.LinearVehicle
    channels : sequence of str
        Measured accelerations (``accel_sprung_mps2``...).
    speed_kmh, dx_m : float
        Speed [km/h] and sample spacing [m]: sampling interval ``T = dx / v`` [s].
    antialias : {"zero_phase", "causal", "none"} or bool
        Anti-alias filter the data went through (module docstring): ``"zero_phase"``
        (default, ``True``) and ``"none"`` (``False``) add no states, ``"causal"`` adds the
        logger's Butterworth on each channel.
    n0_cpm, corner_cpm : float
        ISO datum and road-model corner [cycles/m].
    """
    F, G, H, var_e, i0, D, nv, nf = _discrete_parts(veh, channels, speed_kmh, dx_m, antialias,
                                                    n0_cpm, corner_cpm)
    rho = np.max(np.abs(np.linalg.eigvals(F)))
    if not rho < 1:
        raise ValueError(f"augmented model is not stable (spectral radius {rho:.6f}); "
                         "corner_cpm must be > 0")
    P0 = _stationary_cov(F, var_e * np.outer(G, G))
    return DiscreteRoadModel(F, G, H, var_e, P0, i0, D, nv, nf)


def _stationary_cov(F, Qs):
    P0 = scipy.linalg.solve_discrete_lyapunov(F, Qs, method="bilinear")
    return 0.5 * (P0 + P0.T)


def _is_stabilising(F, H, Q, R, P, rtol: float = 1e-8) -> bool:
    """``P`` solves the filter DARE to ``rtol`` (relative to P's largest entry) and gives a
    stable filter: spectral radius of ``F - K H`` below 1, K the steady-state gain."""
    S = H @ P @ H.T + R
    K = F @ P @ H.T @ np.linalg.inv(S)
    resid = F @ P @ F.T - K @ H @ P @ F.T + Q - P
    scale = max(float(np.abs(P).max()), float(np.abs(Q).max()), 1e-300)
    return (bool(np.all(np.isfinite(resid))) and float(np.abs(resid).max()) <= rtol * scale
            and float(np.abs(np.linalg.eigvals(F - K @ H)).max()) < 1.0)


def steady_state_covariance(F, H, Q, R, *, tol: float = 1e-13, max_doublings: int = 60):
    """Steady-state predicted covariance P of ``s[k+1] = F s[k] + w`` (cov Q),
    ``y[k] = H s[k] + v`` (cov R): the filter's discrete algebraic Riccati equation

        P = F P F^T - F P H^T (H P H^T + R)^-1 H P F^T + Q,

    by the structure-preserving doubling algorithm (Chu, Fan, Lin & Wang 2004, *Linear
    Algebra Appl.* 396:55-80), which needs neither F's inverse nor an eigen-decomposition and
    converges quadratically where the stabilising solution exists (a detectable, stabilisable
    model; F itself need not be stable):

        A <- A (I + G X)^-1 A,  G <- G + A (I + G X)^-1 G A^T,  X <- X + A^T X (I + G X)^-1 A

    from A = F^T, G = H^T R^-1 H, X = Q, until X (-> P) changes by less than ``tol``
    relative to its largest entry (about 15 doublings for the road models here, ~2 ms for 39
    states); the result is accepted only if it solves the equation (relative residual 1e-8)
    and gives a stable filter (spectral radius of F - K H < 1).

    Why not ``scipy.linalg.solve_discrete_are`` first: its ordered QZ of the symplectic pencil
    meets infinite eigenvalues here (the road model's delay line gives F eigenvalues 0), and
    on an AMD EPYC machine's OpenBLAS the balanced reordering was refused as too
    ill-conditioned for a model whose call passed on another machine (the CI workflow's
    kalman_iri_calibration failed on it). On that model the doubling's Riccati residual was
    5e-13 relative, the unbalanced QZ's 4e-10. scipy (balanced, then not) remains the fallback
    when the doubling fails or its result is not accepted (e.g. an unstable mode the
    measurements cannot see: then no stabilising solution exists and scipy refuses too).

    Parameters
    ----------
    F : ndarray (n, n)
    H : ndarray (m, n)
    Q : ndarray (n, n)
        Symmetric positive semi-definite.
    R : ndarray (m, m)
        Symmetric positive definite.

    Returns
    -------
    ndarray (n, n), symmetric.
    """
    F, H, Q, R = (np.asarray(m, dtype=float) for m in (F, H, Q, R))
    A, X = F.T.copy(), 0.5 * (Q + Q.T)
    G = H.T @ np.linalg.solve(R, H)
    eye = np.eye(F.shape[0])
    with np.errstate(all="ignore"):
        for _ in range(max_doublings):
            try:
                W = np.linalg.solve(eye + G @ X, np.column_stack([A, G]))  # (I + G X)^-1 [A, G]
            except np.linalg.LinAlgError:
                break
            WA, WG = W[:, :A.shape[1]], W[:, A.shape[1]:]
            X_new = X + A.T @ X @ WA
            G = G + A @ WG @ A.T
            A = A @ WA
            X_new = 0.5 * (X_new + X_new.T)
            if not np.all(np.isfinite(X_new)):
                break
            scale = float(np.abs(X_new).max())
            if float(np.abs(X_new - X).max()) <= tol * max(scale, 1e-300):
                if _is_stabilising(F, H, Q, R, X_new):
                    return X_new
                break
            X = X_new
    for balanced in (True, False):
        try:
            P = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R, balanced=balanced)
        except (ValueError, np.linalg.LinAlgError):
            continue
        if np.all(np.isfinite(P)):
            return 0.5 * (P + P.T)
    raise np.linalg.LinAlgError("no steady-state covariance: the Riccati equation's doubling "
                                "did not converge and scipy's solver refused it (an unstable, "
                                "undetectable model?)")


def kalman_smooth(F, Q, H, R, x0, P0, y, rows=None, return_var=False, freeze_tol=1e-12,
                  P_steady=None):
    """Kalman filter forward and modified Bryson-Frazier (RTS) smoother backward.

    One function because the forward filter and the backward pass share every intermediate
    covariance; split, they would be stored twice.

    ``s[k+1] = F s[k] + w[k]`` (cov Q), ``y[k] = H s[k] + v[k]`` (cov R diagonal or full),
    prior ``s[0] ~ N(x0, P0)``. NaN entries of ``y`` are missing (no update from them).

    Parameters
    ----------
    y : ndarray (N, m)
    rows : sequence of int, optional
        State components to return (default all).
    return_var : bool
        Also return the smoothed variances of those components (costs a backward
        covariance recursion).
    freeze_tol : float
        Relative change of the gain below which it is frozen (steady state); 0 disables.
    P_steady : ndarray, optional
        Steady-state predicted covariance (:func:`steady_state_covariance`): the
        steady-state filter is used from the first sample (``P0`` then only matters through
        it being replaced), every step a matrix-vector product. Ignored when ``y`` has
        missing samples or ``return_var`` is set.

    Returns
    -------
    mean : ndarray (N, len(rows))
    var : ndarray (N, len(rows)), only with ``return_var``
    """
    F, Q, H = np.asarray(F, float), np.asarray(Q, float), np.asarray(H, float)
    R = np.atleast_2d(np.asarray(R, float))
    y = np.asarray(y, float)
    if y.ndim == 1:
        y = y[:, None]
    N, m = y.shape
    ns = F.shape[0]
    rows = np.arange(ns) if rows is None else np.asarray(rows, int)
    nrow = rows.size
    miss = ~np.isfinite(y)
    any_missing = bool(miss.any())
    xp = np.asarray(x0, float).copy()
    P = np.asarray(P0, float).copy()
    XP = np.empty((N, ns))                 # predicted states
    PR = np.empty((N, nrow, ns))           # rows of the predicted covariances
    NU = np.zeros((N, m))                  # innovations (0 where missing)
    SI = np.empty((N, m, m))               # inverse innovation covariances (0 where missing)
    KK = np.empty((N, ns, m))              # gains (0 columns where missing)
    Ps = [] if return_var else None
    frozen, Kprev = False, None
    FT = F.T
    if P_steady is not None and not any_missing and not return_var:
        P = np.asarray(P_steady, float)
        PHt = P @ H.T
        Si = np.linalg.inv(H @ PHt + R)
        K = PHt @ Si
        KK[:], SI[:], PR[:] = K, Si, P[rows]
        A = F - F @ K @ H                  # x_p[k+1] = A x_p[k] + F K y[k]
        FKy = y @ (F @ K).T
        for k in range(N):
            XP[k] = xp
            xp = A @ xp + FKy[k]
        NU[:] = y - XP @ H.T
        N0 = N                            # nothing left to filter
    else:
        N0 = 0
    for k in range(N0, N):
        XP[k] = xp
        PR[k] = P[rows]
        if return_var:
            Ps.append(P.copy())
        ok = ~miss[k]
        if frozen:
            K, Si = KK[k - 1], SI[k - 1]
            nu = y[k] - H @ xp
        elif ok.all():
            PHt = P @ H.T
            S = H @ PHt + R
            Si = np.linalg.inv(S) if m > 1 else 1.0 / S
            K = PHt @ Si
            nu = y[k] - H @ xp
        else:
            K = np.zeros((ns, m))
            Si = np.zeros((m, m))
            nu = np.zeros(m)
            if ok.any():
                Hk = H[ok]
                PHt = P @ Hk.T
                S = Hk @ PHt + R[np.ix_(ok, ok)]
                Sik = np.linalg.inv(S)
                K[:, ok] = PHt @ Sik
                Si[np.ix_(ok, ok)] = Sik
                nu[ok] = y[k, ok] - Hk @ xp
        NU[k], SI[k], KK[k] = nu, Si, K
        xf = xp + K @ nu
        xp = F @ xf
        if not frozen:
            Pf = P - K @ (H @ P)
            P = F @ Pf @ FT + Q
            P = 0.5 * (P + P.T)
            if (freeze_tol > 0 and not any_missing and Kprev is not None
                    and np.max(np.abs(K - Kprev)) <= freeze_tol * np.max(np.abs(K))):
                frozen = True
            Kprev = K
    # backward: lam_tilde_k = -H^T S^-1 nu_k + (I - K H)^T lam_hat_k, lam_hat_{k-1} = F^T lam~
    LT = np.empty((N, ns))
    var = np.empty((N, nrow)) if return_var else None
    lam_hat = np.zeros(ns)
    Lam_hat = np.zeros((ns, ns)) if return_var else None
    I = np.eye(ns)
    if N0 == N:                                        # steady state: constant matrices
        HtSi = H.T @ SI[0]
        C = -NU @ HtSi.T                               # (N, ns)
        LtT = (I - KK[0] @ H).T
        B = FT                                         # lam_hat = F^T lt
        M = LtT @ B
        lt = C[N - 1].copy()
        LT[N - 1] = lt
        for k in range(N - 2, -1, -1):
            lt = C[k] + M @ lt
            LT[k] = lt
        mean = XP[:, rows] - LT @ PR[0].T
        return mean
    for k in range(N - 1, -1, -1):
        HtSi = H.T @ SI[k]
        lt = -HtSi @ NU[k] + lam_hat - H.T @ (KK[k].T @ lam_hat)
        LT[k] = lt
        lam_hat = FT @ lt
        if return_var:
            L = I - KK[k] @ H
            Lt = HtSi @ H + L.T @ Lam_hat @ L
            var[k] = np.diag(Ps[k])[rows] - np.einsum("ij,jk,ik->i", PR[k], Lt, PR[k])
            Lam_hat = FT @ Lt @ F
    mean = XP[:, rows] - np.einsum("kij,kj->ki", PR, LT)
    return (mean, var) if return_var else mean


class TimeVaryingGains(NamedTuple):
    """Data-independent part of the time-varying filter and smoother (:func:`tv_gains`):
    everything the mean of any data vector with this missing pattern needs, so that a new
    data vector (a record, or a simulated one of the simulation smoother) costs
    matrix-vector products only.

    Step ``k`` (station k -> k+1) uses ``F[step_index[k]]``."""
    F: np.ndarray            # (n_models, ns, ns)
    step_index: np.ndarray   # (N - 1,) int
    H: np.ndarray            # (m, ns)
    K: np.ndarray            # (N, ns, m) gains (0 columns where missing)
    HtSi: np.ndarray         # (N, ns, m) H^T S^-1 (0 where missing)
    PR: np.ndarray           # (N, nrow, ns) rows of the predicted covariances
    Pdiag: np.ndarray        # (N, nrow) their diagonal entries
    rows: np.ndarray
    missing: np.ndarray      # (N, m) bool


def tv_gains(F, Q, H, R, P0, missing, step_index=None, rows=None) -> TimeVaryingGains:
    """Covariance recursion of the time-varying Kalman filter in Joseph form.

    ``s[k+1] = F_k s[k] + w[k]`` (cov ``Q_k``), ``y[k] = H s[k] + v[k]`` (cov R),
    ``s[0] ~ N(., P0)``. ``F, Q``: one matrix each ``(ns, ns)`` or stacks
    ``(n_models, ns, ns)`` picked per step by ``step_index`` (length N - 1). The Joseph
    update ``P_f = (I - K H) P (I - K H)^T + K R K^T`` keeps P symmetric positive
    semi-definite whatever the rounding of K.
    """
    F = np.asarray(F, float)
    Q = np.asarray(Q, float)
    if F.ndim == 2:
        F, Q = F[None], Q[None]
    H = np.atleast_2d(np.asarray(H, float))
    R = np.atleast_2d(np.asarray(R, float))
    missing = np.asarray(missing, bool)
    N, m = missing.shape
    ns = F.shape[1]
    idx = (np.zeros(N - 1, int) if step_index is None
           else np.asarray(step_index, int).reshape(-1))
    if idx.size != N - 1:
        raise ValueError(f"step_index needs N - 1 = {N - 1} entries, got {idx.size}")
    rows = np.arange(ns) if rows is None else np.asarray(rows, int)
    K_all = np.zeros((N, ns, m))
    HtSi_all = np.zeros((N, ns, m))
    PR = np.empty((N, rows.size, ns))
    P = 0.5 * (np.asarray(P0, float) + np.asarray(P0, float).T)
    I = np.eye(ns)
    for k in range(N):
        PR[k] = P[rows]
        ok = ~missing[k]
        if ok.all():
            PHt = P @ H.T
            Si = np.linalg.inv(H @ PHt + R)
            K = PHt @ Si
            K_all[k], HtSi_all[k] = K, H.T @ Si
            L = I - K @ H
            Pf = L @ P @ L.T + K @ R @ K.T
        elif ok.any():
            Hk = H[ok]
            Rk = R[np.ix_(ok, ok)]
            PHt = P @ Hk.T
            Si = np.linalg.inv(Hk @ PHt + Rk)
            K = PHt @ Si
            K_all[k][:, ok], HtSi_all[k][:, ok] = K, Hk.T @ Si
            L = I - K @ Hk
            Pf = L @ P @ L.T + K @ Rk @ K.T
        else:
            Pf = P
        if k + 1 < N:
            Fk = F[idx[k]]
            P = Fk @ Pf @ Fk.T + Q[idx[k]]
            P = 0.5 * (P + P.T)
    Pdiag = PR[np.arange(N)[:, None], np.arange(rows.size)[None, :], rows[None, :]]
    return TimeVaryingGains(F, idx, H, K_all, HtSi_all, PR, Pdiag, rows, missing)


def tv_smooth(g: TimeVaryingGains, y, x0=None):
    """Smoothed mean of the ``g.rows`` states for data ``y`` ``(N, m)`` or a batch
    ``(N, m, n)`` (columns smoothed independently), prior mean ``x0`` (default 0):
    forward state recursion with the stored gains, modified Bryson-Frazier backward pass
    (``lam~_k = -H^T S^-1 nu_k + (I - K_k H)^T lam^_k``, ``lam^_{k-1} = F_{k-1}^T lam~_k``,
    mean ``x_k|k-1 - P_k|k-1 lam~_k``). Missing entries of y (NaN or ``g.missing``) are
    ignored.

    Returns ndarray (N, nrow) or (N, nrow, n).
    """
    y = np.asarray(y, float)
    single = y.ndim == 2
    if single:
        y = y[:, :, None]
    N, m, n = y.shape
    ns = g.F.shape[1]
    y = np.where(g.missing[:, :, None], 0.0, y)
    xp = np.zeros((ns, n)) if x0 is None else np.broadcast_to(
        np.asarray(x0, float).reshape(ns, -1), (ns, n)).copy()
    H, F, idx, rows = g.H, g.F, g.step_index, g.rows
    NU = np.empty((N, m, n))
    XPr = np.empty((N, rows.size, n))
    for k in range(N):
        XPr[k] = xp[rows]
        nu = y[k] - H @ xp
        nu[g.missing[k]] = 0.0
        NU[k] = nu
        if k + 1 < N:
            xp = F[idx[k]] @ (xp + g.K[k] @ nu)
    mean = np.empty((N, rows.size, n))
    lam = np.zeros((ns, n))
    Ht = H.T
    for k in range(N - 1, -1, -1):
        lt = lam - g.HtSi[k] @ NU[k] - Ht @ (g.K[k].T @ lam)
        mean[k] = XPr[k] - g.PR[k] @ lt
        if k > 0:
            lam = F[idx[k - 1]].T @ lt
    return mean[:, :, 0] if single else mean


def tv_smoothed_var(g: TimeVaryingGains):
    """Smoothed (marginal) variances of the ``g.rows`` states, (N, nrow): backward
    ``Lam~_k = H^T S^-1 H + L_k^T Lam^_k L_k``, ``Lam^_{k-1} = F_{k-1}^T Lam~_k F_{k-1}``,
    ``var_k = diag(P_k|k-1) - diag(P_k|k-1 Lam~_k P_k|k-1)`` on the rows."""
    N = g.K.shape[0]
    ns = g.F.shape[1]
    I = np.eye(ns)
    Lam = np.zeros((ns, ns))
    var = np.empty((N, g.rows.size))
    for k in range(N - 1, -1, -1):
        L = I - g.K[k] @ g.H
        Lt = g.HtSi[k] @ g.H + L.T @ Lam @ L
        var[k] = g.Pdiag[k] - np.einsum("ij,jk,ik->i", g.PR[k], Lt, g.PR[k])
        if k > 0:
            Fk = g.F[g.step_index[k - 1]]
            Lam = Fk.T @ Lt @ Fk
    return var


class KalmanSmoother:
    """Road profile from accelerations by a Kalman filter and RTS smoother on the truck model.

    Model-based: it needs the vehicle's parameters (the characterisation the paper avoids;
    see the module docstring for the road model, the delay register, the anti-alias filter
    and the choice of noise levels).

    Parameters
    ----------
    vehicle_params : dict, optional
        Vehicle parameters (:func:`roadpipe.physics.vehicle.load_parameters` layout; default the
        packaged truck). The smoother's ASSUMED vehicle.
    payload_fraction : float
        Payload the smoother assumes, fraction of unladen GVW (:func:`assemble_lpp`).
    channels : sequence of str
        Measured accelerations, in the column order of the inputs.
    gd_n0_m3 : float or None
        Road level Gd(n0) of the prior [m^3]; None: moment-matched per record.
    noise_to_signal : float
        Sensor noise rms / clean signal rms (> 0), sets R (default 0.01).
    measurement_var_m2ps4 : sequence of float, optional
        Noise variance per channel [(m/s^2)^2], overrides ``noise_to_signal``.
    corner_cpm, n0_cpm : float
        Road-model corner (default 0.005 = 1/(200 m), chosen from the observable band, not
        the synthesis band: module docstring) and ISO datum [cycles/m].
    antialias : {"zero_phase", "causal", "none"} or bool
        The anti-alias filter the data went through, as :func:`roadpipe.physics.vehicle.simulate`'s
        argument: ``"zero_phase"`` (default; ``True``) offline zero-phase resampling, no
        filter states; ``"causal"`` the logger's causal Butterworth, 8 states per channel;
        ``"none"`` (``False``) plain sampling.
    steady_state : bool
        Use the steady-state gain (:func:`steady_state_covariance`, cached per speed,
        spacing and noise ratio) from the first sample: matrix-vector products only. The
        exact time-varying filter (``False``; also used with missing samples or
        ``return_std``) differs only near the start, where the stationary prior is
        replaced by the steady-state covariance, and there mostly in the unobservable
        long waves (measured: 1.6 mm at 150 m, 3e-5 m at 250 m raw, < 1e-6 m band-passed
        after 150 m; band-passed R changes by < 1e-3, ``tests/test_kalman.py``).

    Attributes
    ----------
    kind : "kalman"
    channels : tuple of str
    metadata : dict
    """

    kind = "kalman"
    protocols = ("kalman",)

    def __init__(self, vehicle_params: dict | None = None, payload_fraction: float = 0.0,
                 channels=("accel_sprung_mps2",), gd_n0_m3: float | None = None,
                 noise_to_signal: float = 0.01, measurement_var_m2ps4=None,
                 corner_cpm: float = 0.005, n0_cpm: float = 0.1, antialias="zero_phase",
                 steady_state: bool = True):
        params = vehicle_params if vehicle_params is not None else _vehicle.load_parameters()
        self.vehicle = _vehicle.assemble_lpp(params, payload_fraction=payload_fraction)
        self.channels = tuple(str(c) for c in channels)
        if not self.channels:
            raise ValueError("need at least one channel")
        _channel_rows(self.vehicle, self.channels)
        nsr = float(noise_to_signal)
        if not math.isfinite(nsr) or nsr <= 0:
            raise ValueError(f"noise_to_signal must be finite and > 0, got {noise_to_signal}")
        if gd_n0_m3 is not None and not (math.isfinite(float(gd_n0_m3)) and gd_n0_m3 > 0):
            raise ValueError(f"gd_n0_m3 must be None or > 0, got {gd_n0_m3}")
        if not (math.isfinite(float(corner_cpm)) and corner_cpm > 0):
            raise ValueError(f"corner_cpm must be > 0, got {corner_cpm}")
        if measurement_var_m2ps4 is not None:
            mv = np.asarray(measurement_var_m2ps4, float).reshape(-1)
            if mv.size != len(self.channels) or not np.all(np.isfinite(mv) & (mv > 0)):
                raise ValueError("measurement_var_m2ps4 needs one positive value per channel")
            measurement_var_m2ps4 = mv
        self.payload_fraction = float(payload_fraction)
        self.gd_n0_m3 = None if gd_n0_m3 is None else float(gd_n0_m3)
        self.noise_to_signal = nsr
        self.measurement_var_m2ps4 = measurement_var_m2ps4
        self.corner_cpm, self.n0_cpm = float(corner_cpm), float(n0_cpm)
        self.antialias = _antialias_mode(antialias)
        self.steady_state = bool(steady_state)
        self._models: dict = {}
        self._dare: dict = {}
        self._bin_models: dict = {}
        self._foh = None
        self._tv_cache: dict = {}
        self.metadata = {
            "kind": "kalman", "channels": list(self.channels),
            "vehicle": self.vehicle.name, "assumed_payload_fraction": self.payload_fraction,
            "gd_n0_m3": self.gd_n0_m3 if self.gd_n0_m3 is not None else "moment_matched",
            "noise_to_signal": nsr, "corner_cpm": self.corner_cpm, "n0_cpm": self.n0_cpm,
            "antialias": self.antialias, "steady_state": self.steady_state,
            "note": "model-based: uses the vehicle's parameters (the paper avoids them)",
        }
        self.last_info: dict = {}

    def model(self, speed_kmh: float, dx_m: float) -> DiscreteRoadModel:
        """The discrete model at this speed and spacing (cached)."""
        key = (round(float(speed_kmh), 9), round(float(dx_m), 12))
        if key not in self._models:
            self._models[key] = discrete_model(
                self.vehicle, self.channels, speed_kmh, dx_m, antialias=self.antialias,
                n0_cpm=self.n0_cpm, corner_cpm=self.corner_cpm)
        return self._models[key]

    # ------------------------------------------------------------ shared input handling
    def _check_call(self, inputs, speed_kmh, dx_m):
        """Validated inputs (T, n_channels), speed (float, or (T,) array) and dx."""
        try:
            dx_m = float(dx_m)
            sp = np.asarray(speed_kmh, dtype=float)
        except (TypeError, ValueError):
            raise ValueError("speed_kmh and dx_m must be numbers (speed_kmh: or one per sample)")
        if not math.isfinite(dx_m) or dx_m <= 0:
            raise ValueError(f"dx_m must be finite and > 0, got {dx_m}")
        u = np.asarray(inputs, dtype=float)
        if u.ndim == 1 and len(self.channels) == 1:
            u = u[:, None]
        if u.ndim != 2 or u.shape[1] != len(self.channels):
            raise ValueError(f"inputs must have shape (T, {len(self.channels)}), got {u.shape}")
        if u.shape[0] < 2:
            raise ValueError("need at least 2 samples")
        if np.any(np.isinf(u)):
            raise ValueError("inputs contain inf")
        if not np.any(np.isfinite(u)):
            raise ValueError("inputs are all NaN")
        if sp.ndim == 0:
            sp = float(sp)
            if not math.isfinite(sp) or sp <= 0:
                raise ValueError(f"speed_kmh must be finite and > 0, got {sp}")
        else:
            if sp.shape != (u.shape[0],):
                raise ValueError(f"speed_kmh must be a scalar or have one value per sample "
                                 f"({u.shape[0]}), got shape {sp.shape}")
            bad = ~(np.isfinite(sp) & (sp > 0))
            if bad.any():
                j = int(np.argmax(bad))
                raise ValueError(f"speed_kmh must be finite and > 0 at every sample: first "
                                 f"bad value {float(sp[j])!r} at index {j}")
        return u, sp, dx_m

    def _noise(self, u):
        """Measurement noise variances Rd and the clean-signal variances of the record."""
        nsr2 = self.noise_to_signal**2
        var_meas = np.nanvar(u, axis=0)
        if np.any(~np.isfinite(var_meas)) or np.any(var_meas <= 0):
            raise ValueError("every channel needs finite, non-constant samples")
        var_sig = var_meas / (1.0 + nsr2)
        if self.measurement_var_m2ps4 is not None:
            Rd = self.measurement_var_m2ps4
            var_sig = np.maximum(var_meas - Rd, 1e-12 * var_meas)
        else:
            Rd = nsr2 * var_sig
        return Rd, var_sig

    # ------------------------------------------------------------ varying speed
    def _bin_model(self, speed_kmh: float, dx_m: float):
        """(F, G, H, var_e, road_index, delay, n_vehicle, n_filter) at this speed, cached;
        discretised from one eigendecomposition (:class:`_ModalFOH`) instead of a matrix
        exponential per speed."""
        key = (round(float(speed_kmh), 9), round(float(dx_m), 12))
        if key not in self._bin_models:
            causal = self.antialias == "causal"
            if causal:        # the filter's cutoff follows the speed: one eig per speed
                c = _continuous(self.vehicle, self.channels, speed_kmh, dx_m, True)
                foh = _ModalFOH(c.Ac, c.Bc, c.Bd)
            else:
                if self._foh is None:
                    c = _continuous(self.vehicle, self.channels, 1.0, 1.0, False)
                    self._foh = _ModalFOH(c.Ac, c.Bc, c.Bd)
                foh = self._foh
            self._bin_models[key] = _discrete_parts(
                self.vehicle, self.channels, speed_kmh, dx_m, self.antialias, self.n0_cpm,
                self.corner_cpm, foh=foh)
        return self._bin_models[key]

    def speed_models(self, speed_kmh, dx_m: float, speed_bin_kmh: float | None = None):
        """Step models of a varying-speed record.

        Step k (station k -> k+1) is driven at ``v_k = (speed[k] + speed[k+1]) / 2``,
        sampling interval ``T_k = dx / v_k``; v_k is rounded to the nearest multiple of
        ``speed_bin_kmh`` (None / 0: no rounding; a constant speed is never rounded) and the
        model is cached per bin.

        Returns
        -------
        speeds : ndarray (n_models,)
            Speed of each distinct model [km/h].
        step_index : ndarray (N - 1,) int
            Model of each step.
        max_error_kmh : float
            Largest |v_k - bin speed| [km/h].
        """
        sp = np.asarray(speed_kmh, float)
        v = 0.5 * (sp[1:] + sp[:-1])
        if np.ptp(v) == 0:
            return np.array([v[0]]), np.zeros(v.size, int), 0.0
        if speed_bin_kmh:
            w = float(speed_bin_kmh)
            b = np.rint(v / w).astype(np.int64)
            ub, idx = np.unique(b, return_inverse=True)
            speeds = ub * w
            if speeds.min() <= 0:
                raise ValueError(f"speed_bin_kmh {w} rounds a speed to 0")
        else:
            speeds, idx = np.unique(np.round(v, 9), return_inverse=True)
        return speeds, idx.reshape(-1), float(np.max(np.abs(v - speeds[idx])))

    def _varying(self, u, sp, dx_m, speed_bin_kmh):
        """Everything the time-varying filter needs: gains (cached for one record's speed,
        noise, level and missing pattern), noise and state matrices, scale, y."""
        if np.ndim(sp) == 0:
            sp = np.full(u.shape[0], float(sp))
        speeds, idx, qerr = self.speed_models(sp, dx_m, speed_bin_kmh)
        parts = [self._bin_model(v, dx_m) for v in speeds]
        F = np.stack([p[0] for p in parts])
        Gs = np.stack([p[1] for p in parts])
        H = parts[0][2]
        var_e, road_index, delay = parts[0][3], parts[0][4], parts[0][5]
        ns = F.shape[1]
        Qu = var_e * np.einsum("bi,bj->bij", Gs, Gs)             # unit road level
        m0 = idx[0]
        key0 = ("P0", round(float(speeds[m0]), 9), round(dx_m, 12))
        if key0 not in self._bin_models:
            rho = np.max(np.abs(np.linalg.eigvals(F[m0])))
            if not rho < 1:
                raise ValueError(f"augmented model is not stable (spectral radius {rho:.6f})")
            self._bin_models[key0] = _stationary_cov(F[m0], Qu[m0])
        P0u = self._bin_models[key0]
        Rd, var_sig = self._noise(u)
        if self.gd_n0_m3 is None:
            # moment matching on the record's own speed history: the model's prior
            # variance of the first channel averaged over the stations
            Hc = H[0]
            P = P0u
            acc = Hc @ P @ Hc
            for k in range(u.shape[0] - 1):
                Fk = F[idx[k]]
                P = Fk @ P @ Fk.T + Qu[idx[k]]
                acc += Hc @ P @ Hc
            scale = float(var_sig[0] / (acc / u.shape[0]))
        else:
            scale = self.gd_n0_m3 / GD_REF_M3
        miss = ~np.isfinite(u)
        gkey = (round(dx_m, 12), speed_bin_kmh, sp.tobytes(), miss.tobytes(),
                tuple(np.asarray(Rd, float).tolist()), scale)
        if self._tv_cache.get("key") != gkey:
            g = tv_gains(F, scale * Qu, H, np.diag(Rd), scale * P0u, miss, idx,
                         rows=[road_index])
            self._tv_cache = {"key": gkey, "gains": g}
        g = self._tv_cache["gains"]
        self.last_info = {"gd_n0_m3": scale * GD_REF_M3, "measurement_var_m2ps4": list(
            np.asarray(Rd, float)), "n_states": int(ns), "delay_samples": delay,
            "speed_models": int(speeds.size), "speed_bin_kmh": speed_bin_kmh,
            "max_speed_quantisation_kmh": qerr}
        return {"gains": g, "G": Gs, "scale": scale, "var_e": var_e, "Rd": np.asarray(Rd, float),
                "P0": scale * P0u, "y": u - np.nanmean(u, axis=0), "road_index": road_index}

    def predict(self, inputs, speed_kmh, dx_m: float = 0.25, *, protocol: str = "kalman",
                true_output=None, return_std: bool = False,
                speed_bin_kmh: float | None = None):
        """Smoothed road profile of one record.

        Parameters
        ----------
        inputs : array_like, shape (T, n_channels) (or (T,) for one channel)
            Accelerations in :attr:`channels` order [m/s^2]; NaN = missing sample.
        speed_kmh : float or array_like, shape (T,)
            Constant speed [km/h], > 0; or the speed at every sample (station) [km/h], all
            finite and > 0 (``ValueError`` naming the first bad index): the varying-speed
            smoother (module docstring, "Varying speed").
        dx_m : float
            Sample spacing along the road [m], > 0 (sampling interval dx / v).
        protocol : {"kalman"}
        true_output : None
            Refused (``ValueError``): the smoother never sees the true profile.
        return_std : bool
            Also return the smoothed standard deviation of the profile [m].
        speed_bin_kmh : float, optional
            Varying speed only: step speeds rounded to this bin [km/h] (default
            :data:`SPEED_BIN_KMH`; 0 disables the rounding).

        Returns
        -------
        numpy.ndarray, shape (T,)
            Estimated front-wheel road profile [m], finite at every sample (the smoother
            estimates the road everywhere, the ends with larger uncertainty).
        """
        if protocol != "kalman":
            raise ValueError(f"the Kalman smoother supports ('kalman',), not {protocol!r}")
        if true_output is not None:
            raise ValueError("the Kalman smoother must not be given the true profile (true_output)")
        u, sp, dx_m = self._check_call(inputs, speed_kmh, dx_m)
        if np.ndim(sp) == 1:
            vb = SPEED_BIN_KMH if speed_bin_kmh is None else float(speed_bin_kmh)
            ctx = self._varying(u, sp, dx_m, vb)
            g = ctx["gains"]
            mean = tv_smooth(g, ctx["y"])[:, 0]
            if return_std:
                return mean, np.sqrt(np.maximum(tv_smoothed_var(g)[:, 0], 0.0))
            return mean
        speed_kmh = sp
        mdl = self.model(speed_kmh, dx_m)
        Rd, var_sig = self._noise(u)
        var_model = np.einsum("ij,jk,ik->i", mdl.H, mdl.P0, mdl.H)
        if self.gd_n0_m3 is None:
            scale = float(var_sig[0] / var_model[0])
        else:
            scale = self.gd_n0_m3 / GD_REF_M3
        Q = scale * mdl.q * np.outer(mdl.G, mdl.G)
        P0 = scale * mdl.P0
        y = u - np.nanmean(u, axis=0)
        P_ss = None
        if self.steady_state and not return_std and np.all(np.isfinite(u)):
            r_unit = Rd / scale
            key = (round(speed_kmh, 9), round(dx_m, 12), tuple(np.round(np.log(r_unit), 9)))
            if key not in self._dare:
                self._dare[key] = steady_state_covariance(
                    mdl.F, mdl.H, mdl.q * np.outer(mdl.G, mdl.G), np.diag(r_unit))
            P_ss = scale * self._dare[key]
        res = kalman_smooth(mdl.F, Q, mdl.H, np.diag(Rd), np.zeros(mdl.F.shape[0]), P0, y,
                            rows=[mdl.road_index], return_var=return_std, P_steady=P_ss)
        self.last_info = {"gd_n0_m3": scale * GD_REF_M3, "measurement_var_m2ps4": Rd.tolist(),
                          "n_states": int(mdl.F.shape[0]), "delay_samples": mdl.delay_samples}
        if return_std:
            mean, var = res
            return mean[:, 0], np.sqrt(np.maximum(var[:, 0], 0.0))
        return res[:, 0]

    def posterior_samples(self, inputs, speed_kmh, dx_m: float = 0.25, n_samples: int = 100,
                          seed=None, *, speed_bin_kmh: float | None = None,
                          chunk: int = 64) -> np.ndarray:
        """Profiles drawn from the smoother's joint posterior (simulation smoother, Durbin &
        Koopman 2002).

        Each draw simulates road, vehicle states and measurements from the model
        (stationary start, the record's noise variances, road level and missing pattern),
        smooths the simulated measurements with the SAME gains as the record and returns
        ``x_hat + (x_sim - x_hat_sim)``: an exact draw of the road given the data under the
        model. The gains and covariances do not depend on the data: they are computed once
        (the time-varying filter, also for a scalar speed, so that the smoother is the exact
        posterior mean of the simulated prior) and each draw is matrix-vector work.

        Parameters
        ----------
        inputs, speed_kmh, dx_m, speed_bin_kmh
            As :meth:`predict` (a scalar speed uses the time-varying filter at that speed).
        n_samples : int
            Number of draws, >= 1.
        seed : int or numpy.random.Generator, optional
        chunk : int
            Draws simulated and smoothed together (memory ~ chunk x T x n_states).

        Returns
        -------
        numpy.ndarray, shape (n_samples, T)
            Front-wheel road profiles [m]; their mean -> :meth:`predict`'s mean, their
            standard deviation -> its ``return_std``.
        """
        n_samples = int(n_samples)
        if n_samples < 1:
            raise ValueError(f"n_samples must be >= 1, got {n_samples}")
        u, sp, dx_m = self._check_call(inputs, speed_kmh, dx_m)
        vb = SPEED_BIN_KMH if speed_bin_kmh is None else float(speed_bin_kmh)
        ctx = self._varying(u, sp, dx_m, vb)
        g = ctx["gains"]
        rng = np.random.default_rng(seed)
        xhat = tv_smooth(g, ctx["y"])[:, 0]
        N, m = u.shape
        ri = ctx["road_index"]
        Gq = ctx["G"] * math.sqrt(ctx["scale"] * ctx["var_e"])   # (n_models, ns)
        w, V = np.linalg.eigh(ctx["P0"])
        S0 = V * np.sqrt(np.clip(w, 0.0, None))                    # S0 S0^T = P0
        rsd = np.sqrt(ctx["Rd"])
        F, idx, H = g.F, g.step_index, g.H
        out = np.empty((n_samples, N))
        for c0 in range(0, n_samples, max(1, int(chunk))):
            nb = min(int(chunk), n_samples - c0)
            s = S0 @ rng.standard_normal((S0.shape[1], nb))
            e = rng.standard_normal((N - 1, nb))
            ysim = np.empty((N, m, nb))
            rsim = np.empty((N, nb))
            for k in range(N):
                ysim[k] = H @ s
                rsim[k] = s[ri]
                if k + 1 < N:
                    s = F[idx[k]] @ s + Gq[idx[k]][:, None] * e[k]
            ysim += rsd[None, :, None] * rng.standard_normal((N, m, nb))
            xs = tv_smooth(g, ysim)[:, 0, :]                      # (N, nb)
            out[c0:c0 + nb] = (xhat[:, None] + rsim - xs).T
        return out


def _check_samples(samples, dx_m):
    z = np.asarray(samples, dtype=float)
    if z.ndim == 1:
        z = z[None]
    if z.ndim != 2 or z.shape[0] < 1:
        raise ValueError(f"samples must have shape (n_samples, T), got {np.shape(samples)}")
    if not np.all(np.isfinite(z)):
        raise ValueError("samples must be finite")
    if not (math.isfinite(float(dx_m)) and dx_m > 0):
        raise ValueError(f"dx_m must be finite and > 0, got {dx_m!r}")
    return z


def _iri_batch(z, dx_m, segment_m=None, speed_kmh=80.0):
    """:func:`roadpipe.physics.assess.iri` of every row of ``z`` at once: assess's own Golden Car run
    on all rows together (one matrix exponential for the batch instead of one per profile).
    Returns (whole (n,), segments (n, n_seg) or None, ends)."""
    rs = assess._rectified_slope(np.atleast_2d(np.asarray(z, float)), dx_m, speed_kmh)
    whole = 1000.0 * rs.mean(axis=1)
    if segment_m is None:
        return whole, None, None
    seg, ends = assess._segment_means(rs, dx_m, segment_m, np.shape(z)[-1])
    return whole, seg, ends


def iri_interval(samples, dx_m: float, segment_m: float | None = None, level: float = 0.9):
    """IRI (ASTM E1926, :func:`roadpipe.physics.assess.iri`) of every posterior draw and its
    median and central ``level`` interval, overall and per segment.

    Parameters
    ----------
    samples : array_like, shape (n_samples, T)
        Profiles [m] (:meth:`KalmanSmoother.posterior_samples`).
    dx_m : float
        Sample spacing [m].
    segment_m : float, optional
        Also per consecutive segment of this length [m] (as :func:`roadpipe.physics.assess.iri`).
    level : float
        Central probability of the interval, in (0, 1): quantiles ``(1 - level) / 2`` and
        ``(1 + level) / 2`` of the draws.

    Returns
    -------
    dict
        ``iri_m_per_km`` (median), ``iri_low_m_per_km``, ``iri_high_m_per_km``,
        ``draws_iri_m_per_km`` (n_samples,), ``level``, ``n_samples``; with ``segment_m``
        also ``segments_iri_m_per_km`` (median), ``segments_low_m_per_km``,
        ``segments_high_m_per_km``, ``draws_segments_iri_m_per_km`` (n_samples, n_seg),
        ``segment_end_m``.
    """
    z = _check_samples(samples, dx_m)
    level = float(level)
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    q = [(1 - level) / 2, 0.5, (1 + level) / 2]
    draws, seg, ends = _iri_batch(z, float(dx_m), segment_m)
    lo, med, hi = np.quantile(draws, q)
    out = {"iri_m_per_km": float(med), "iri_low_m_per_km": float(lo),
           "iri_high_m_per_km": float(hi), "draws_iri_m_per_km": draws, "level": level,
           "n_samples": int(z.shape[0])}
    if seg is not None:
        slo, smed, shi = np.quantile(seg, q, axis=0)
        out.update(segments_iri_m_per_km=smed, segments_low_m_per_km=slo,
                   segments_high_m_per_km=shi, draws_segments_iri_m_per_km=seg,
                   segment_end_m=ends)
    return out


def class_probabilities(samples, dx_m: float, band_cpm=None, nperseg: int = 256) -> dict:
    """Share of posterior draws in each ISO 8608 class (:func:`roadpipe.physics.assess.classify_profile`
    on every draw: Welch PSD, fixed-slope fit of Gd(n0) in ``band_cpm``, class lookup).

    Returns
    -------
    dict
        ``{class letter: share}`` for every class A..H (shares sum to 1).
    """
    z = _check_samples(samples, dx_m)
    band = assess.DEFAULT_FIT_BAND_CPM if band_cpm is None else band_cpm
    classes = [assess.classify_profile(zi, dx_m, band_cpm=band, nperseg=nperseg)["iso_class"]
               for zi in z]
    return {c: classes.count(c) / len(classes) for c in ISO_CLASSES}


def conformal_iri_calibration(true_iri, median, low, high, level: float = 0.9) -> dict:
    """Calibrate posterior IRI intervals on validation drives (conformalized quantile
    regression, Romano, Patterson & Candes 2019, in log IRI).

    The posterior interval of :func:`iri_interval` covers only what the model says it does
    not know; a self-calibrated vehicle still differs from the true one (the axle masses
    that anchor it are nominal, the road is not ISO's w = 2 everywhere), and measured on
    drives like the generalisation set's the posterior 90 % interval (0.8 % wide, median)
    covered the true IRI on 12 % of the 120 generalisation drives and 13 % of the 30
    validation drives (full config). The conformal step widens it by the amount validation
    drives need: with the score ``E_i = max(log low_i - log y_i, log y_i - log high_i)``
    (positive when the true IRI ``y_i`` is outside) and ``Q`` the ``ceil((n + 1) level)``-th
    smallest of the ``n`` scores, ``[low e^-Q, high e^Q]`` contains the true IRI of a new
    drive exchangeable with the validation drives with probability >= ``level``.

    Parameters
    ----------
    true_iri, median, low, high : array_like (n,)
        True IRI and the posterior median and interval of each validation drive [m/km].
    level : float
        The interval's probability, in (0, 1).

    Returns
    -------
    dict
        ``widening_log`` (Q), ``widening_factor`` (e^Q), ``level``, ``n_drives``,
        ``guaranteed`` (False when n < 1 / (1 - level) - 1: then Q is the largest score and
        the finite-sample guarantee does not hold), ``posterior_coverage`` (share of the
        validation drives inside the posterior interval), ``method``.
    """
    y, m, lo, hi = (np.asarray(a, dtype=float) for a in (true_iri, median, low, high))
    if not (y.shape == m.shape == lo.shape == hi.shape and y.ndim == 1 and y.size):
        raise ValueError("true_iri, median, low and high must be 1-D arrays of one length >= 1")
    finite = all(np.all(np.isfinite(a)) for a in (y, m, lo, hi))
    if not (finite and np.all(y > 0) and np.all(m > 0) and np.all(lo > 0) and np.all(hi >= lo)):
        raise ValueError("IRI values (true, median, low, high) must be finite and > 0, with low <= high")
    level = float(level)
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    scores = np.maximum(np.log(lo) - np.log(y), np.log(y) - np.log(hi))
    n = y.size
    k = math.ceil((n + 1) * level)
    guaranteed = k <= n
    q = float(np.sort(scores)[min(k, n) - 1])
    return {"method": "conformalized quantile regression in log IRI (Romano et al. 2019)",
            "level": level, "n_drives": int(n), "widening_log": q, "widening_factor": math.exp(q),
            "guaranteed": bool(guaranteed),
            "posterior_coverage": float(np.mean((lo <= y) & (y <= hi)))}


def calibrated_iri_interval(median, low, high, calibration: dict) -> tuple[float, float]:
    """The posterior interval ``[low, high]`` widened by :func:`conformal_iri_calibration`'s
    factor: ``(low / f, high * f)`` (``median`` is unchanged and lies inside)."""
    f = float(calibration["widening_factor"])
    return min(float(low) / f, float(median)), max(float(high) * f, float(median))
