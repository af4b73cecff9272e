"""Drives that break the reconstruction methods' assumptions: a second, independent truck
simulator, and models of the sensors and the GPS a logger carries.

Every reconstruction method assumes the linear point-contact 8-DOF truck of
:mod:`roadpipe.physics.vehicle`, a logged speed that is the true one, and white sensor noise
(DESIGN: "A simulator shares its assumptions with itself"). The functions here make drives
that differ from those assumptions one at a time:

* structure -- :func:`true_vehicle` (the drive's own truck: parameters off the data sheet,
  c.o.g., wheelbase, pitch inertia, driver and seat), :func:`envelope_road` (tyre enveloping
  over a footprint), :class:`DamperLaw` (asymmetric, digressive dampers), tyre lift-off;
* simulation -- :func:`simulate_logged_drive`: the truck driven in time by a speed profile
  given in time (stops and crawling allowed), its own exact discretisation and operator
  splitting for the nonlinear forces; it never calls :func:`roadpipe.physics.vehicle.simulate`
  or :func:`~roadpipe.physics.vehicle.simulate_drive` (only the model assembly, M, K, C);
* sensors -- :func:`sensor_errors` (white and coloured noise, bias, gain);
* position -- :func:`road_centreline`, :func:`gps_fixes` (correlated position errors, Doppler
  speed, dropouts, WGS84 latitude/longitude), :func:`odometer_speed` (tyre-radius error);
* roads -- :func:`concatenated_road` (roughness changing along the road); other road laws
  come from :func:`roadpipe.physics.road.synthesize_profile` (``waviness``, ``waviness_high``);
* the logger file -- :func:`logger_rows` and :func:`write_logger_csv`: rows at the IMU rate
  as :func:`roadpipe.reconstruction.logger.read_logger` and
  :func:`roadpipe.reconstruction.readers.read_record` read them.

Imports: numpy at import time; scipy (lazily) and :mod:`roadpipe.physics.vehicle`.
"""
from __future__ import annotations

import copy
import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
import scipy

from roadpipe.physics import geodesy
from roadpipe.physics import vehicle as V

__all__ = [
    "DEFAULT_ORIGIN_DEG",
    "WGS84_A_M",
    "WGS84_F",
    "DamperLaw",
    "concatenated_road",
    "damper_force",
    "envelope_road",
    "gps_fixes",
    "local_to_wgs84",
    "logger_rows",
    "odometer_speed",
    "road_centreline",
    "sensor_errors",
    "simulate_logged_drive",
    "true_vehicle",
    "wgs84_to_local",
    "write_logger_csv",
]

def _rng(rng):
    """A ``numpy.random.Generator`` from a Generator or a seed."""
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


# --------------------------------------------------------------------------------------
# the drive's own truck
# --------------------------------------------------------------------------------------

_AXLE = ("unsprung_mass_kg", "suspension_stiffness_npm", "suspension_damping_nspm",
         "tyre_stiffness_npm", "tyre_damping_nspm")
#: Parameters :func:`true_vehicle` multiplies by U(1 - spread, 1 + spread), in draw order.
SPREAD_PATHS = ([("body", "sprung_mass_kg"), ("body", "pitch_inertia_kgm2")]
                + [(blk, k) for blk in ("front_axle", "rear_axle") for k in _AXLE]
                + [("quarter_car", k) for k in ("sprung_mass_kg",) + _AXLE])


def true_vehicle(params, rng, *, spread=0.10, cog_shift_m=0.0, wheelbase_scale=1.0,
                 inertia_factor=1.0, driver_mass_kg=None, seat_scale=1.0):
    """The parameters of a drive's actual truck, which no data sheet describes exactly.

    Every mass, inertia, stiffness and damping of the body, the axles and the quarter car
    (:data:`SPREAD_PATHS`, the quantities :func:`roadpipe.physics.vehicle.nominal_parameters`
    perturbs) is multiplied by its own factor ``U(1 - spread, 1 + spread)`` drawn from `rng`
    in a fixed order (one draw per path, always, so the geometry options do not change the
    factors). Then the geometry the data sheet lacks:

    1. wheelbase: ``a_f`` and ``a_r`` (distances of the axles from the c.o.g.) times
       `wheelbase_scale`, the c.o.g. at the same fraction of the wheelbase;
    2. c.o.g. shift `cog_shift_m` [m], **positive forwards**: every distance measured from the
       c.o.g. ahead of it shrinks by the shift, ``a_f -= s``, ``d_r -= s`` (seat),
       ``d_ed -= s`` (engine), and the rear axle's distance behind it grows, ``a_r += s``;
       the body points stay where they are on the frame;
    3. pitch inertia times `inertia_factor` (on top of the spread: e.g. a load carried high
       or spread along the body);
    4. driver: `driver_mass_kg` [kg] replaces the standing mass; the ISO 5982 masses m0..m3
       scale with it (stiffness and damping of the body segments are kept), and the cushion
       stiffness and damping follow from the new pre-load through the Wei and Griffin table
       (the pre-load must stay inside it: about 41-109 kg with the packaged table);
    5. seat cushion stiffness column of the table times `seat_scale` (a harder or softer
       seat than the table's).

    Parameters
    ----------
    params : dict
        Vehicle parameters (:func:`roadpipe.physics.vehicle.load_parameters`).
    rng : numpy.random.Generator or int
        The generator, or a seed of one.
    spread : float
        Half-width of the relative spread, 0 <= spread < 0.5 [-] (default 0.10).
    cog_shift_m : float
        Forward shift of the c.o.g. [m]; the axles must stay on either side of it.
    wheelbase_scale, inertia_factor, seat_scale : float
        Factors > 0 [-].
    driver_mass_kg : float, optional
        Standing mass of the driver [kg] (default: the parameters' own, 70 kg).

    Returns
    -------
    dict
        New parameters (`params` unchanged) that pass
        :func:`roadpipe.physics.vehicle.validate_parameters`.

    Raises
    ------
    ValueError
        For a spread outside [0, 0.5), a factor <= 0, a shift that puts an axle on the other
        side of the c.o.g., or a driver whose pre-load is outside the seat table.
    """
    s = float(spread)
    if not (math.isfinite(s) and 0.0 <= s < 0.5):
        raise ValueError(f"spread must be in [0, 0.5), got {spread!r}")
    for name, f in (("wheelbase_scale", wheelbase_scale), ("inertia_factor", inertia_factor),
                    ("seat_scale", seat_scale)):
        if not (math.isfinite(float(f)) and float(f) > 0):
            raise ValueError(f"{name} must be finite and > 0, got {f!r}")
    V.validate_parameters(params)
    out = copy.deepcopy(params)
    rng = _rng(rng)
    factors = rng.uniform(1.0 - s, 1.0 + s, size=len(SPREAD_PATHS))
    for (blk, key), f in zip(SPREAD_PATHS, factors):
        if key in out.get(blk, {}):
            out[blk][key] = float(out[blk][key]) * float(f)
    geo = out["geometry"]
    a_f = float(geo["front_axle_m"]) * float(wheelbase_scale)
    a_r = float(geo["rear_axle_m"]) * float(wheelbase_scale)
    shift = float(cog_shift_m)
    if not (math.isfinite(shift) and -a_r < shift < a_f):
        raise ValueError(f"cog_shift_m must lie between -{a_r:g} and {a_f:g} m (axles on "
                         f"either side of the c.o.g.), got {cog_shift_m!r}")
    geo["front_axle_m"], geo["rear_axle_m"] = a_f - shift, a_r + shift
    geo["seat_m"] = float(geo["seat_m"]) - shift
    geo["engine_m"] = float(geo["engine_m"]) - shift
    out["body"]["pitch_inertia_kgm2"] = float(out["body"]["pitch_inertia_kgm2"]) * float(
        inertia_factor)
    drv = out["driver"]
    if driver_mass_kg is not None:
        mass = float(driver_mass_kg)
        if not (math.isfinite(mass) and mass > 0):
            raise ValueError(f"driver_mass_kg must be finite and > 0, got {driver_mass_kg!r}")
        ratio = mass / float(drv["standing_mass_kg"])
        drv["standing_mass_kg"] = mass
        drv["masses_kg"] = [float(m) * ratio for m in drv["masses_kg"]]
    tab = out["seat_cushion_table"]
    tab["stiffness_npm"] = [float(k) * float(seat_scale) for k in tab["stiffness_npm"]]
    V.validate_parameters(out)
    V.seat_cushion(out)                      # ValueError when the pre-load leaves the table
    return out


# --------------------------------------------------------------------------------------
# tyre enveloping
# --------------------------------------------------------------------------------------

#: Window shapes of :func:`envelope_road` (contact pressure along the footprint).
ENVELOPE_WINDOWS = ("cosine", "uniform")


def envelope_road(distance_m, elevation_m, footprint_m, *, window="cosine", max_step_m=None):
    """The road as the tyre feels it: the elevation averaged over the contact footprint.

    A tyre rolling over a wave shorter than its contact length does not follow it: it
    bridges it (enveloping). The simplest model that captures this is a footprint filter,
    the elevation convolved with the contact pressure distribution ``w(s)`` over the contact
    length L, ``z_e(x) = int w(s) z(x + s) ds / int w(s) ds`` for ``|s| <= L / 2``. The
    window is centred (zero phase: no shift of the road). ``"cosine"`` weights by
    ``cos(pi s / L)`` (a pressure that falls to zero at the footprint's edges; its gain
    is ``cos(pi n L) / (1 - (2 n L)^2)`` at n cycles/m: 1/15 at ``L / lambda = 2``, 0.6 at
    ``L / lambda = 0.5``, > 0.99 for ``lambda > 13 L``); ``"uniform"`` is a moving average
    (gain ``sinc(n L)``, zero at ``lambda = L``). Haul-truck tyres have contact lengths of
    about 0.4-0.8 m.

    The road is first refined (linear interpolation) to a step of at most `max_step_m`
    (default L / 16), so that a 0.25 m road grid and a 0.6 m footprint give a smooth window;
    beyond the ends the road holds its end values.

    Parameters
    ----------
    distance_m : array_like, shape (N,)
        Uniformly spaced, strictly increasing stations [m].
    elevation_m : array_like, shape (N,)
        Road elevation [m].
    footprint_m : float
        Contact length L [m], > 0.
    window : {"cosine", "uniform"}
    max_step_m : float, optional
        Largest step of the refined grid [m].

    Returns
    -------
    distance_m, elevation_m : ndarray
        The refined stations [m] (the input's plus ``k - 1`` points in each interval) and the
        enveloped elevation on them [m].
    """
    x = np.asarray(distance_m, float)
    z = np.asarray(elevation_m, float)
    if x.ndim != 1 or x.shape != z.shape or x.size < 2:
        raise ValueError("distance_m and elevation_m must be 1-D of equal length >= 2")
    dx = (x[-1] - x[0]) / (x.size - 1)
    if not np.all(np.isfinite(x)) or np.any(np.abs(np.diff(x) - dx) > 1e-6 * dx) or dx <= 0:
        raise ValueError("distance_m must be finite, increasing and uniformly spaced")
    L = float(footprint_m)
    if not (math.isfinite(L) and L > 0):
        raise ValueError(f"footprint_m must be finite and > 0, got {footprint_m!r}")
    if window not in ENVELOPE_WINDOWS:
        raise ValueError(f"window must be one of {ENVELOPE_WINDOWS}, got {window!r}")
    step = L / 16 if max_step_m is None else float(max_step_m)
    k = max(1, math.ceil(dx / step - 1e-9))
    xf = x[0] + (dx / k) * np.arange((x.size - 1) * k + 1)
    zf = np.interp(xf, x, z)
    h = dx / k
    half = math.floor(L / 2 / h)
    s = h * np.arange(-half, half + 1)
    w = np.cos(np.pi * s / L) if window == "cosine" else np.ones(s.size)
    if window == "uniform" and half > 0:
        w[0] = w[-1] = 0.5 + (L / 2 - half * h) / h   # trapezoid ends: exact length L
    w = w / w.sum()
    padded = np.concatenate([np.full(half, zf[0]), zf, np.full(half, zf[-1])])
    ze = np.convolve(padded, w, mode="valid")
    return xf, ze


# --------------------------------------------------------------------------------------
# dampers
# --------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class DamperLaw:
    """Force law of a suspension damper, relative to its data-sheet coefficient c [N s/m].

    With extension (rebound) velocity ``v > 0`` and compression ``v < 0`` [m/s]:

    * asymmetry: coefficients ``c_reb = 2 r c / (1 + r)`` and ``c_comp = 2 c / (1 + r)``,
      ``r = rebound_ratio``: their mean is the data sheet's c (real dampers are 1-3 times
      stiffer in rebound);
    * digressive: up to ``knee_mps`` the force is ``c_side v``; beyond, its slope is
      ``high_speed_slope x c_side`` (blow-off valves open).

    ``DamperLaw()`` is the linear damper. See :func:`damper_force`.
    """
    rebound_ratio: float = 1.0
    knee_mps: float = math.inf
    high_speed_slope: float = 1.0

    def __post_init__(self):
        r, k, q = float(self.rebound_ratio), float(self.knee_mps), float(self.high_speed_slope)
        if not (math.isfinite(r) and r > 0):
            raise ValueError(f"rebound_ratio must be finite and > 0, got {self.rebound_ratio!r}")
        if not k > 0 or math.isnan(k):
            raise ValueError(f"knee_mps must be > 0 (inf: no knee), got {self.knee_mps!r}")
        if not (math.isfinite(q) and q >= 0):
            raise ValueError(f"high_speed_slope must be finite and >= 0, "
                             f"got {self.high_speed_slope!r}")

    @property
    def is_linear(self):
        return self.rebound_ratio == 1.0 and (math.isinf(self.knee_mps)
                                              or self.high_speed_slope == 1.0)

    def coefficients(self, c):
        """``(c_reb, c_comp)`` [N s/m] for the data-sheet coefficient `c`."""
        r = float(self.rebound_ratio)
        return 2 * r * c / (1 + r), 2 * c / (1 + r)


def damper_force(law, c_nspm, velocity_mps):
    """Damper force [N] (positive resisting extension) at relative velocity `velocity_mps`
    [m/s] (extension positive) for `law` (:class:`DamperLaw`) and coefficient `c_nspm`."""
    v = np.asarray(velocity_mps, float)
    c_reb, c_comp = law.coefficients(float(c_nspm))
    c = np.where(v > 0, c_reb, c_comp)
    a = np.abs(v)
    knee = float(law.knee_mps)
    f = np.where(a <= knee, a, knee + float(law.high_speed_slope) * (a - knee))
    return c * np.sign(v) * f


# --------------------------------------------------------------------------------------
# the simulator
# --------------------------------------------------------------------------------------

_SUSPENSIONS = ("front_suspension", "rear_suspension")
_TYRES = ("front_tyre", "rear_tyre")


def _expm_hold(A, B_foh, B_zoh, h):
    """Exact step of ``x' = A x + B_foh u + B_zoh f`` over h: u linear on the step (first-
    order hold), f constant (zero-order hold). Returns ``Phi, B0, B1, Gam`` with
    ``x[k+1] = Phi x[k] + B0 u[k] + B1 u[k+1] + Gam f[k]``; one ``expm`` of the augmented
    matrix over ``[x, u, du/h, f]``."""
    ns, nu, nf = A.shape[0], B_foh.shape[1], B_zoh.shape[1]
    n = ns + 2 * nu + nf
    big = np.zeros((n, n))
    big[:ns, :ns] = A * h
    big[:ns, ns:ns + nu] = B_foh * h
    big[ns:ns + nu, ns + nu:ns + 2 * nu] = np.eye(nu)
    big[:ns, ns + 2 * nu:] = B_zoh * h
    E = scipy.linalg.expm(big)
    G1, G2 = E[:ns, ns:ns + nu], E[:ns, ns + nu:ns + 2 * nu]
    return E[:ns, :ns], G1 - G2, G2, E[:ns, ns + 2 * nu:]


def _modal_response(Phi, W, Cout):
    """Outputs ``Cout x[k]`` of ``x[k+1] = Phi x[k] + W[:, k]``, ``x[0] = 0``, for
    k = 0..W.shape[1] (W real): Phi diagonalised once, one first-order recursion per mode
    (``scipy.signal.lfilter``), one mode of each conjugate pair (weight 2)."""
    lam, Vm = np.linalg.eig(Phi)
    if np.linalg.cond(Vm) > 1e10:
        raise ValueError("transition matrix is (nearly) defective")
    Vinv = np.linalg.inv(Vm)
    tol = 1e-12 * np.abs(lam)
    keep = (lam.imag > tol) | (np.abs(lam.imag) <= tol)
    weight = np.where(lam.imag[keep] > tol[keep], 2.0, 1.0)
    Wm = Vinv[keep] @ W
    Y = np.zeros((int(keep.sum()), W.shape[1] + 1), dtype=complex)
    for i, li in enumerate(lam[keep]):
        Y[i, 1:] = scipy.signal.lfilter([1.0], [1.0, -li], Wm[i])
    Cy = (Cout @ Vm[:, keep]) * weight
    return (_matmul(np.ascontiguousarray(Cy.real), np.ascontiguousarray(Y.real))
            - _matmul(np.ascontiguousarray(Cy.imag), np.ascontiguousarray(Y.imag)))


def _matmul(a, b, chunk=8192):
    """``a @ b`` for a short ``a`` and a long ``b``, in column chunks: each product stays
    below the BLAS threading threshold (a multithreaded GEMM this small is several times
    slower on a busy machine)."""
    out = np.empty((a.shape[0], b.shape[1]))
    for c0 in range(0, b.shape[1], chunk):
        np.matmul(a, b[:, c0:c0 + chunk], out=out[:, c0:c0 + chunk])
    return out


def _check_time(time_s, speed_kmh):
    t = np.asarray(time_s, float)
    v = np.asarray(speed_kmh, float)
    if t.ndim != 1 or t.shape != v.shape or t.size < 2:
        raise ValueError("time_s and speed_kmh must be 1-D arrays of equal length >= 2")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
        raise ValueError("time_s and speed_kmh must be finite")
    if np.any(v < 0):
        raise ValueError(f"speed_kmh must be >= 0 (a stop is 0), first negative at index "
                         f"{int(np.argmax(v < 0))}")
    dt = (t[-1] - t[0]) / (t.size - 1)
    if dt <= 0 or np.any(np.abs(np.diff(t) - dt) > 1e-6 * dt):
        raise ValueError("time_s must be uniform and increasing")
    return t, v / 3.6, 1.0 / dt


def simulate_logged_drive(distance_m, elevation_m, params, payload_fraction, time_s, speed_kmh,
                          *, log_rate_hz=None, internal_rate_hz=2000.0, footprint_m=None,
                          dampers=None, tyre_liftoff=False, extraneous_forces=False,
                          force_levels=None, seed=None, gravity_mps2=None):
    """Drive a truck over a road by a speed profile in time, and log it as a logger would.

    The model is the 8-DOF pitch-plane truck of :func:`roadpipe.physics.vehicle.assemble_lpp`
    built from `params` (typically :func:`true_vehicle`), with what that linear point-contact
    model leaves out added on request: tyre enveloping (`footprint_m`,
    :func:`envelope_road`), nonlinear suspension dampers (`dampers`, :class:`DamperLaw`),
    tyres that leave the road (`tyre_liftoff`), engine and tyre forces.

    Kinematics. ``time_s`` is uniform at the log rate and ``speed_kmh`` (>= 0) is linear in
    time between log samples; the front axle's position is its exact integral on the internal
    grid (trapezoidal rule, exact for a piecewise-linear speed whose knots lie on the grid),
    starting at ``distance_m[0]``. A stop (speed 0) holds the position; crawling is fine.
    The road under the front wheel is the (enveloped) road at that position, under the rear
    wheel one wheelbase behind; before the start the road is at its first value, and the
    truck starts at rest in static equilibrium there. Driving beyond the road's end is an
    error.

    Dynamics. ``M z'' + C z' + K z = K_road u + C_road u' + F f`` with M, K, C from
    :func:`~roadpipe.physics.vehicle.assemble_lpp` and the state space of
    :func:`~roadpipe.physics.vehicle.state_space`, discretised exactly at step
    ``h = 1 / internal rate`` (``scipy.linalg.expm`` of the augmented matrix; road and
    forces first-order hold). The linear response is computed for all steps at once (modal
    recursion). The nonlinear elements act as correction forces ``f_c = f_actual - f_linear``
    on their end points (generalised force ``b^T f_c``), computed from the state at the
    start of each step and held over it (explicit operator splitting, first order in h): a
    damper's ``c v - F(v)``; a tyre's ``-min(N, 0)`` with N the linear model's contact force
    (static load minus ``k_t`` times the compression change), so a tyre cannot pull. The
    step-size condition of the explicit correction is ``h |dc| mu <= 0.1`` for a damper
    (``dc`` the largest difference between the law's slope and c, ``mu = b M^-1 b^T`` the
    element's inverse effective mass, ~1.4e-4 1/kg for a haul-truck suspension: 0.002 at
    2 kHz and a rebound ratio of 3) and ``h sqrt(k_t / m_u) <= 0.1`` for lift-off (0.009 at
    2 kHz); a violation is a ValueError. The correction loop (one 16-state step per internal
    sample, in Python) runs only when a nonlinear element is present; its response is then
    added by the same modal recursion.

    Logging. Accelerations come from the equations of motion (no differencing), are low-
    passed by an 8th-order Butterworth at 0.4 x the log rate forwards and backwards (zero
    phase, ``scipy.signal.sosfiltfilt``) at the internal rate, and every m-th internal sample
    is kept.

    Speed (measured): a 1 km drive at 30-60 km/h (80 s) at 200 Hz logging and 2 kHz
    internally takes 0.3-0.5 s with linear dampers (with footprint and forces too), 2-3 s
    with nonlinear dampers, 3.5-4 s with dampers, lift-off, footprint and forces: the
    correction loop costs ~12 us per internal step (one core of a busy two-core machine;
    ``tests/test_realism_physics.py::test_one_km_drive_is_fast`` checks < 3 s and < 10 s).

    Parameters
    ----------
    distance_m : array_like, shape (N,)
        Strictly increasing road stations [m] (uniform if `footprint_m` is given).
    elevation_m : array_like, shape (N,)
        Road elevation [m]; linear between stations.
    params : dict
        Vehicle parameters of the drive's truck.
    payload_fraction : float
        Payload as a fraction of the unladen gross mass (as in ``assemble_lpp``).
    time_s : array_like, shape (T,)
        Uniform log times [s].
    speed_kmh : array_like, shape (T,)
        True speed at the log times [km/h], >= 0.
    log_rate_hz : float, optional
        Must equal ``1 / step of time_s`` when given (a check).
    internal_rate_hz : float
        Requested internal rate [Hz] (default 2000), rounded up to a multiple m of the log
        rate.
    footprint_m : float, optional
        Tyre contact length [m] for enveloping (None: point contact).
    dampers : DamperLaw or dict, optional
        One law for both suspensions, or ``{"front_suspension": law, "rear_suspension":
        law}`` (None: linear).
    tyre_liftoff : bool
        Tyres cannot pull the axle down (contact force >= 0).
    extraneous_forces : bool
        Engine and tyre non-uniformity forces
        (:func:`roadpipe.physics.vehicle.extraneous_forces`, the harmonics following the
        wheel angle).
    force_levels : dict, optional
        Overrides of :data:`roadpipe.physics.vehicle.DEFAULT_FORCE_LEVELS`.
    seed : int, optional
        Seed of the forces' generator.
    gravity_mps2 : float, optional
        Gravity for the static loads (default the parameters' ``gravity_mps2``).

    Returns
    -------
    dict
        At the log rate: ``time_s`` [s], ``distance_m`` (true front-axle position) [m],
        ``speed_kmh`` (true) [km/h], ``accel_<dof>_mps2`` for every DOF (names of
        :func:`roadpipe.physics.vehicle.accel_key`: ``accel_sprung_mps2`` at the c.o.g.,
        ``accel_front_axle_mps2``, ``accel_rear_axle_mps2``, ``accel_pitch_radps2``,
        ``accel_seat_mps2``...), ``road_front_m``, ``road_rear_m`` (the unenveloped road
        under each wheel) [m], and ``attrs`` (what was simulated: rates, decimation, filter,
        footprint, damper laws, lift-off, forces, wheelbase, payload, duration, the largest
        step-size figures, and ``liftoff_fraction``: share of internal steps with a tyre off
        the road).
    """
    x_road = np.asarray(distance_m, float)
    z_road = np.asarray(elevation_m, float)
    if x_road.ndim != 1 or x_road.shape != z_road.shape or x_road.size < 2:
        raise ValueError("distance_m and elevation_m must be 1-D of equal length >= 2")
    if np.any(np.diff(x_road) <= 0) or not np.all(np.isfinite(z_road)):
        raise ValueError("distance_m must increase strictly and elevation_m be finite")
    t_log, v_log, fs_log = _check_time(time_s, speed_kmh)
    if log_rate_hz is not None and abs(float(log_rate_hz) - fs_log) > 1e-6 * fs_log:
        raise ValueError(f"log_rate_hz {log_rate_hz} differs from the rate of time_s "
                         f"({fs_log:.6g} Hz)")
    m = max(1, math.ceil(float(internal_rate_hz) / fs_log - 1e-9))
    fs_int = m * fs_log
    h = 1.0 / fs_int
    g = float(params["gravity_mps2"]) if gravity_mps2 is None else float(gravity_mps2)

    veh = V.assemble_lpp(params, payload_fraction)
    ss = V.state_space(veh)
    n = veh.n_dof
    ns = 2 * n
    Minv = np.linalg.inv(veh.M)

    # kinematics on the internal grid
    n_int = (t_log.size - 1) * m + 1
    frac = np.arange(m) / m
    vel = np.empty(n_int)
    vel[:-1] = (v_log[:-1, None] + np.diff(v_log)[:, None] * frac).ravel()
    vel[-1] = v_log[-1]
    pos = x_road[0] + np.concatenate([[0.0], np.cumsum(0.5 * h * (vel[1:] + vel[:-1]))])
    if pos[-1] > x_road[-1] + 1e-9 * max(1.0, abs(x_road[-1])):
        raise ValueError(f"the drive reaches {pos[-1]:.6g} m, beyond the road's end "
                         f"{x_road[-1]:.6g} m")
    if footprint_m is not None:
        xe, ze = envelope_road(x_road, z_road, footprint_m)
    else:
        xe, ze = x_road, z_road
    u0 = ze[0]
    wb = veh.wheelbase_m
    u_road = np.vstack([np.interp(pos, xe, ze), np.interp(pos - wb, xe, ze)]) - u0
    if extraneous_forces:
        rng = np.random.default_rng(seed)
        forces, levels = V.extraneous_forces(veh, np.arange(n_int) * h, pos - x_road[0],
                                             fs_int, rng, levels=force_levels, g=g)
        u = np.vstack([u_road, forces])
        B = ss.B
    else:
        forces, levels = None, None
        u = u_road
        B = ss.B[:, :2]

    # nonlinear elements: (kind, element, law)
    laws = _damper_laws(dampers)
    els = {e.name: e for e in veh.elements}
    nonlin = [("damper", els[name], laws[name]) for name in _SUSPENSIONS
              if laws[name] is not None and not laws[name].is_linear]
    if tyre_liftoff:
        nonlin += [("tyre", els[name], None) for name in _TYRES]
    nf = len(nonlin)
    Bc = np.zeros((ns, max(nf, 1)))
    for j, (_, el, _) in enumerate(nonlin):
        Bc[n:, j] = Minv @ el.b_dof                     # correction force on end a
    Phi, B0, B1, Gam = _expm_hold(ss.A, B, Bc, h)

    # outputs: accelerations of every DOF, then each nonlinear element's deflection/rate
    G = Minv @ veh.C_road                               # z' = v + G u_road
    rows, Du, Dr = [ss.C[n:]], [ss.D[n:, :u.shape[0]]], [ss.Dv[n:]]
    for _, el, _ in nonlin:
        rows += [np.concatenate([el.b_dof, np.zeros(n)]), np.concatenate([np.zeros(n), el.b_dof])]
        du = np.zeros((2, u.shape[0]))
        du[0, :2] = el.b_road
        du[1, :2] = el.b_dof @ G
        Du.append(du)
        dr = np.zeros((2, 2))
        dr[1] = el.b_road
        Dr.append(dr)
    Cout = np.vstack([np.atleast_2d(r) for r in rows])
    Dout, Drate = np.vstack(Du), np.vstack(Dr)
    W = _matmul(B0, u[:, :-1]) + _matmul(B1, u[:, 1:])
    y = _modal_response(Phi, W, Cout) + Dout @ u
    if np.any(Drate):
        y += Drate @ np.gradient(u_road, h, axis=1)

    attrs_nl = {"liftoff_fraction": 0.0, "damper_step_figure": 0.0, "liftoff_step_figure": 0.0}
    if nf:
        fc, attrs_nl = _corrections(nonlin, y[n:], Phi, Gam, Cout[n:], h, veh, Minv, g)
        Wc = _matmul(Gam, fc[:, :-1])
        y += _modal_response(Phi, Wc, Cout)
        y[:n] += (Minv @ np.column_stack([el.b_dof for _, el, _ in nonlin])) @ fc

    sos = scipy.signal.butter(8, 0.4 * fs_log, fs=fs_int, output="sos")
    acc = scipy.signal.sosfiltfilt(sos, y[:n], axis=1)[:, ::m]

    x_true = pos[::m]
    out = {"time_s": t_log.copy(), "distance_m": x_true, "speed_kmh": v_log * 3.6}
    keys = [V.accel_key(d) for d in veh.dofs]
    acc = V.channel_weights(veh, keys) @ acc          # a body sensor at its declared position
    for i, key in enumerate(keys):
        out[key] = acc[i]
    out["road_front_m"] = np.interp(x_true, x_road, z_road)
    out["road_rear_m"] = np.interp(x_true - wb, x_road, z_road)
    out["attrs"] = {
        "simulator": "roadpipe.physics.realism.simulate_logged_drive",
        "vehicle": veh.name, "log_rate_hz": fs_log, "internal_rate_hz": fs_int,
        "decimation": m, "antialias": "zero_phase", "antialias_order": 8,
        "antialias_cutoff_hz": 0.4 * fs_log, "footprint_m": footprint_m,
        "dampers": {k: (dataclasses.asdict(v) if v is not None else None)
                    for k, v in laws.items()},
        "tyre_liftoff": bool(tyre_liftoff), "extraneous_forces": bool(extraneous_forces),
        "force_levels": levels, "seed": seed, "wheelbase_m": wb,
        "payload_kg": veh.payload_kg, "payload_fraction": float(payload_fraction),
        "duration_s": float(t_log[-1] - t_log[0]), "geometry": dict(veh.geometry),
        **attrs_nl,
    }
    return out


def _damper_laws(dampers):
    if dampers is None:
        return {k: None for k in _SUSPENSIONS}
    if isinstance(dampers, DamperLaw):
        return {k: dampers for k in _SUSPENSIONS}
    if isinstance(dampers, dict):
        unknown = set(dampers) - set(_SUSPENSIONS)
        if unknown:
            raise ValueError(f"dampers: unknown keys {sorted(unknown)} (known: {_SUSPENSIONS})")
        for v in dampers.values():
            if v is not None and not isinstance(v, DamperLaw):
                raise ValueError(f"dampers: values must be DamperLaw, got {v!r}")
        return {k: dampers.get(k) for k in _SUSPENSIONS}
    raise ValueError(f"dampers must be a DamperLaw or a dict of them, got {dampers!r}")


def _corrections(nonlin, y_lin, Phi, Gam, P, h, veh, Minv, g):
    """The explicit correction loop: forces f_c[k] [N] (one row per nonlinear element) from
    the state at step k; ``y_lin`` holds each element's linear deflection and rate (2 rows
    per element), ``P`` maps the correction response's state to them."""
    nf = len(nonlin)
    z_static = V.static_deflection(veh, g)
    specs, dmp_fig, tyre_fig = [], 0.0, 0.0
    for kind, el, law in nonlin:
        mu = float(el.b_dof @ Minv @ el.b_dof)
        if kind == "damper":
            c = el.c
            c_reb, c_comp = law.coefficients(c)
            q = float(law.high_speed_slope) if math.isfinite(law.knee_mps) else 1.0
            dc = max(abs(c_reb - c), abs(c_comp - c), abs(c_reb * q - c), abs(c_comp * q - c))
            dmp_fig = max(dmp_fig, h * dc * mu)
            specs.append((0, c, c_reb, c_comp, float(law.knee_mps), q))
        else:
            load = -el.k * float(el.b_dof @ z_static)   # static contact force [N]
            tyre_fig = max(tyre_fig, h * math.sqrt(el.k * mu))
            specs.append((1, el.k, el.c, load, 0.0, 0.0))
    if dmp_fig > 0.1 or tyre_fig > 0.1:
        raise ValueError(f"internal step too long for the explicit correction (damper "
                         f"h|dc|mu = {dmp_fig:.3g}, lift-off h sqrt(k/m) = {tyre_fig:.3g}, "
                         "both must be <= 0.1): raise internal_rate_hz")
    n_int = y_lin.shape[1]
    ns = Phi.shape[0]
    # one product per step: [xs, f] -> [xs', P xs'] (xs: state of the correction response)
    T = np.block([[Phi, Gam], [P @ Phi, P @ Gam]])
    q = np.zeros(ns + nf)
    r = np.zeros(ns + 2 * nf)
    q_f = q[ns:]
    yl = y_lin.T.tolist()                               # plain floats: the loop is scalar
    s = [0.0] * (2 * nf)
    fc = []
    lifted = 0
    dot = np.dot
    for k in range(n_int):
        yk = yl[k]
        f = [0.0] * nf
        for j, (kind, a, b, cc, knee, q_hi) in enumerate(specs):
            d, rate = yk[2 * j] + s[2 * j], yk[2 * j + 1] + s[2 * j + 1]
            if kind == 0:                               # damper: c v - F(v)
                cs = b if rate > 0 else cc
                ar = abs(rate)
                F = cs * (ar if ar <= knee else knee + q_hi * (ar - knee))
                f[j] = a * rate - (F if rate > 0 else -F)
            else:                                       # tyre: contact force >= 0
                N = cc - a * d - b * rate
                if N < 0:
                    f[j] = -N
                    lifted += 1
        fc.append(f)
        q_f[:] = f
        dot(T, q, out=r)
        q[:ns] = r[:ns]
        s = r[ns:].tolist()
    fc = np.array(fc).T
    n_tyres = sum(1 for kind, _, _ in nonlin if kind == "tyre")
    return fc, {"liftoff_fraction": lifted / (n_int * n_tyres) if n_tyres else 0.0,
                "damper_step_figure": dmp_fig, "liftoff_step_figure": tyre_fig}


# --------------------------------------------------------------------------------------
# sensors
# --------------------------------------------------------------------------------------

COLOURED_KINDS = ("pink", "ar1")


def sensor_errors(a, fs_hz, rng, *, white_rms=0.0, coloured_rms=0.0, coloured_kind="pink",
                  band_hz=(0.05, None), corner_hz=0.5, bias=0.0, gain=1.0):
    """An accelerometer's reading of the true acceleration `a`.

    ``gain a + bias + white + coloured``: a gain (scale-factor) error, a constant bias
    [m/s^2], white Gaussian noise of rms `white_rms`, and coloured noise of rms
    `coloured_rms` [m/s^2] (exact sample rms): ``"pink"`` has a 1/f power spectrum in
    `band_hz` (default 0.05 Hz to Nyquist; random-phase, Gaussian spectral lines, by inverse
    FFT), ``"ar1"`` is a first-order Gauss-Markov process ``e[k+1] = phi e[k] + w``,
    ``phi = exp(-2 pi corner_hz / fs)`` (a Lorentzian spectrum with its corner at
    `corner_hz`), started in its stationary distribution.

    Parameters
    ----------
    a : array_like
        True acceleration [m/s^2], 1-D.
    fs_hz : float
        Sampling rate [Hz].
    rng : numpy.random.Generator or int
        The generator, or a seed of one.
    white_rms, coloured_rms, bias : float
        [m/s^2].
    coloured_kind : {"pink", "ar1"}
    band_hz : (float, float or None)
        Band of the pink noise [Hz] (None: Nyquist).
    corner_hz : float
        Corner of the AR(1) noise [Hz].
    gain : float
        Scale factor [-] (1: exact).

    Returns
    -------
    ndarray
        The reading [m/s^2].
    """
    rng = _rng(rng)
    a = np.asarray(a, float)
    n = a.size
    fs = float(fs_hz)
    out = float(gain) * a + float(bias)
    if white_rms:
        out = out + float(white_rms) * rng.standard_normal(n)
    if coloured_rms:
        if coloured_kind == "pink":
            lo, hi = band_hz
            hi = fs / 2 if hi is None else float(hi)
            f = np.fft.rfftfreq(n, 1.0 / fs)
            keep = (f >= float(lo)) & (f <= hi) & (f > 0)
            if not keep.any():
                raise ValueError(f"no frequency line of the record in band_hz {band_hz}")
            spec = np.zeros(f.size, complex)
            spec[keep] = (rng.standard_normal(keep.sum()) + 1j * rng.standard_normal(
                keep.sum())) / np.sqrt(f[keep])
            e = np.fft.irfft(spec, n)
        elif coloured_kind == "ar1":
            phi = math.exp(-2 * math.pi * float(corner_hz) / fs)
            w = rng.standard_normal(n) * math.sqrt(1 - phi * phi)
            w[0] = rng.standard_normal()
            e = scipy.signal.lfilter([1.0], [1.0, -phi], w)
        else:
            raise ValueError(f"coloured_kind must be one of {COLOURED_KINDS}, "
                             f"got {coloured_kind!r}")
        e = e - e.mean()
        out = out + float(coloured_rms) * e / np.sqrt(np.mean(e * e))
    return out


# --------------------------------------------------------------------------------------
# the road's plan, GPS and the odometer
# --------------------------------------------------------------------------------------

#: WGS84 semi-major axis [m] and flattening.
WGS84_A_M = geodesy.WGS84_A
WGS84_F = geodesy.WGS84_F
#: Default origin of the local east/north frame (lat, lon) [deg]: a mine near Pretoria.
DEFAULT_ORIGIN_DEG = (-25.75, 28.23)


def road_centreline(length_m, rng, *, spacing_m=1.0, curvature_rms_1pm=1 / 400,
                    correlation_m=150.0, heading_deg=None, start_m=0.0):
    """A road's plan: gentle random curves, local east/north [m] along the arc length.

    The curvature is Gaussian, low-passed along the road (a Gauss-Markov process in arc
    length with correlation length `correlation_m`, scaled to rms `curvature_rms_1pm`; the
    default 1/400 1/m is a typical radius of a few hundred metres); the heading is its
    integral (smooth: continuous with continuous slope) and the position the integral of the
    heading's unit vector, by the midpoint rule at `spacing_m` (chord error ``ds^2 k^2 / 24``,
    1e-11 relative at the defaults).

    Parameters
    ----------
    length_m : float
        Length of the road [m].
    rng : numpy.random.Generator or int
        The generator, or a seed of one.
    spacing_m : float
        Step along the road [m] (default 1).
    curvature_rms_1pm : float
        Rms curvature [1/m] (0: a straight road).
    correlation_m : float
        Correlation length of the curvature [m].
    heading_deg : float, optional
        Initial heading, clockwise from north [deg] (default random).
    start_m : float
        Stationing of the start [m]: ``s_m`` runs from it, as the drive's ``distance_m``.

    Returns
    -------
    dict
        ``s_m`` (arc length from `start_m`, the road's stationing) [m], ``east_m``,
        ``north_m`` [m] (0 at the start), ``heading_rad`` (clockwise from north),
        ``curvature_1pm`` [1/m].
    """
    rng = _rng(rng)
    L = float(length_m)
    ds = float(spacing_m)
    n = math.ceil(L / ds) + 1
    s = float(start_m) + ds * np.arange(n)
    phi = math.exp(-ds / float(correlation_m))
    w = rng.standard_normal(n) * math.sqrt(1 - phi * phi)
    w[0] = rng.standard_normal()
    kappa = scipy.signal.lfilter([1.0], [1.0, -phi], w) * float(curvature_rms_1pm)
    h0 = rng.uniform(0, 2 * np.pi) if heading_deg is None else math.radians(float(heading_deg))
    heading = h0 + np.concatenate([[0.0], np.cumsum(0.5 * ds * (kappa[1:] + kappa[:-1]))])
    mid = 0.5 * (heading[1:] + heading[:-1])
    east = np.concatenate([[0.0], np.cumsum(ds * np.sin(mid))])
    north = np.concatenate([[0.0], np.cumsum(ds * np.cos(mid))])
    return {"s_m": s, "east_m": east, "north_m": north, "heading_rad": heading,
            "curvature_1pm": kappa}


def local_to_wgs84(east_m, north_m, origin_deg=DEFAULT_ORIGIN_DEG):
    """Latitude and longitude [deg] (WGS84) of local east/north offsets [m] from an origin:
    :func:`roadpipe.physics.geodesy.geodetic_from_local`, the inverse of the map the readers
    station a GPS track by (so a simulated track has its true length there)."""
    return geodesy.geodetic_from_local(east_m, north_m, tuple(float(v) for v in origin_deg))


def wgs84_to_local(lat_deg, lon_deg, origin_deg=DEFAULT_ORIGIN_DEG):
    """The inverse of :func:`local_to_wgs84`: east/north [m] of WGS84 positions [deg]
    (:func:`roadpipe.physics.geodesy.local_metres`)."""
    east, north, _ = geodesy.local_metres(lat_deg, lon_deg, tuple(float(v) for v in origin_deg))
    return east.reshape(np.shape(lat_deg)), north.reshape(np.shape(lat_deg))


def _gauss_markov(rng, n, dt, tau, sigma):
    phi = math.exp(-dt / tau) if tau > 0 else 0.0
    w = rng.standard_normal(n) * math.sqrt(1 - phi * phi)
    w[0] = rng.standard_normal()
    return sigma * scipy.signal.lfilter([1.0], [1.0, -phi], w)


def gps_fixes(time_s, distance_m, speed_kmh, centreline, rng, *, rate_hz=1.0, sigma_m=2.5,
              tau_s=30.0, dropouts=(), speed_noise_mps=0.1, speed_bias=0.0,
              origin_deg=DEFAULT_ORIGIN_DEG):
    """GPS fixes of a drive: positions with slowly wandering errors, Doppler speed, dropouts.

    The antenna is over the front axle. Fixes at ``time_s[0] + k / rate_hz``; the true
    position is the centreline (:func:`road_centreline`) at the front axle's distance,
    interpolated in time. Position errors are a first-order Gauss-Markov process per axis
    (east, north), stationary rms `sigma_m`, correlation time `tau_s` (receiver errors are
    correlated over tens of seconds: they do not drift away, neither are they white). The
    Doppler speed is the norm of the true horizontal velocity plus white noise of rms
    `speed_noise_mps` per axis, times ``1 + speed_bias``: at a stop it is small and positive,
    as receivers report. During each dropout ``(t_start, duration_s)`` [s] every output but
    the time is NaN. Positions become WGS84 latitude/longitude by :func:`local_to_wgs84`.

    Parameters
    ----------
    time_s, distance_m, speed_kmh : array_like, shape (T,)
        The drive's true log (:func:`simulate_logged_drive`).
    centreline : dict
        :func:`road_centreline` (its ``s_m`` must cover `distance_m`).
    rng : numpy.random.Generator or int
        The generator, or a seed of one.
    rate_hz : float
        Fix rate [Hz], typically 1-10.
    sigma_m, tau_s : float
        Position error rms [m] per axis and correlation time [s].
    dropouts : sequence of (float, float)
        ``(t_start_s, duration_s)`` of each outage.
    speed_noise_mps : float
        Doppler speed noise per axis [m/s].
    speed_bias : float
        Relative speed error [-].
    origin_deg : (float, float)
        Latitude and longitude of the local frame's origin [deg].

    Returns
    -------
    dict
        ``time_s`` [s], ``lat``, ``lon`` [deg], ``speed_kmh`` [km/h], ``east_m``,
        ``north_m`` [m] (the fix, local), ``true_east_m``, ``true_north_m`` [m], ``valid``
        (bool), ``attrs``.
    """
    rng = _rng(rng)
    t = np.asarray(time_s, float)
    x = np.asarray(distance_m, float)
    v = np.asarray(speed_kmh, float) / 3.6
    s = np.asarray(centreline["s_m"], float)
    if x.min() < s[0] - 1e-9 or x.max() > s[-1] + 1e-9:
        raise ValueError(f"the centreline covers {s[0]:g}-{s[-1]:g} m, the drive "
                         f"{x.min():g}-{x.max():g} m")
    rate = float(rate_hz)
    nfix = math.floor((t[-1] - t[0]) * rate + 1e-9) + 1
    tf = t[0] + np.arange(nfix) / rate
    xf = np.interp(tf, t, x)
    vf = np.interp(tf, t, v)
    e_true = np.interp(xf, s, centreline["east_m"])
    n_true = np.interp(xf, s, centreline["north_m"])
    hd = np.interp(xf, s, centreline["heading_rad"])
    dt = 1.0 / rate
    e = e_true + _gauss_markov(rng, nfix, dt, float(tau_s), float(sigma_m))
    nn = n_true + _gauss_markov(rng, nfix, dt, float(tau_s), float(sigma_m))
    ve = vf * np.sin(hd) + float(speed_noise_mps) * rng.standard_normal(nfix)
    vn = vf * np.cos(hd) + float(speed_noise_mps) * rng.standard_normal(nfix)
    speed = np.hypot(ve, vn) * (1 + float(speed_bias)) * 3.6
    valid = np.ones(nfix, bool)
    for start, duration in dropouts:
        valid &= ~((tf >= float(start)) & (tf < float(start) + float(duration)))
    lat, lon = local_to_wgs84(e, nn, origin_deg)
    nan = np.where(valid, 1.0, np.nan)
    return {"time_s": tf, "lat": lat * nan, "lon": lon * nan, "speed_kmh": speed * nan,
            "east_m": e * nan, "north_m": nn * nan, "true_east_m": e_true,
            "true_north_m": n_true, "valid": valid,
            "attrs": {"rate_hz": rate, "sigma_m": float(sigma_m), "tau_s": float(tau_s),
                      "dropouts": [tuple(map(float, d)) for d in dropouts],
                      "speed_noise_mps": float(speed_noise_mps),
                      "speed_bias": float(speed_bias), "origin_deg": tuple(origin_deg),
                      "antenna": "over the front axle", "datum": "WGS84"}}


def odometer_speed(speed_kmh, scale):
    """Speed from wheel rotation with a rolling-radius error: ``speed (1 + scale)`` [km/h]
    (a tyre 1 % larger than assumed reads 1 % slow: ``scale = -0.01``)."""
    return np.asarray(speed_kmh, float) * (1.0 + float(scale))


# --------------------------------------------------------------------------------------
# the logger file
# --------------------------------------------------------------------------------------

#: Channels a logger file carries by default.
LOGGER_CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")


def logger_rows(drive, fixes=None, *, accel=None, channels=LOGGER_CHANNELS, speed_kmh=None,
                gravity_mps2=0.0):
    """What a logger writes: one row per IMU sample, the GPS on the rows of a fix.

    Parameters
    ----------
    drive : dict
        :func:`simulate_logged_drive` output (``time_s`` and the channels).
    fixes : dict, optional
        :func:`gps_fixes`; each fix is written on the log row nearest its time (``speed_kmh``,
        ``lat``, ``lon``; NaN on the other rows and during dropouts).
    accel : dict, optional
        Channel -> measured acceleration (e.g. :func:`sensor_errors` of the drive's); the
        drive's own by default.
    channels : sequence of str
        Acceleration columns written.
    speed_kmh : array_like, optional
        A speed on every row (e.g. :func:`odometer_speed`) instead of the GPS speed.
    gravity_mps2 : float
        Added to every acceleration channel (a vertical sensor that reads gravity);
        ``read_logger`` removes the record's mean at that level.

    Returns
    -------
    dict
        Columns ``time_s``, ``speed_kmh``, ``lat``, ``lon`` (when there are fixes), then
        `channels`. Without fixes and `speed_kmh`, the true speed on every row.

    Notes
    -----
    :func:`roadpipe.reconstruction.readers.read_record` and ``read_logger`` interpolate the
    speed across gaps of at most ``MAX_SPEED_GAP_S`` (2 s) and refuse longer ones: a GPS
    dropout longer than that makes a record they refuse.
    """
    t = np.asarray(drive["time_s"], float)
    rows = {"time_s": t}
    if speed_kmh is not None:
        rows["speed_kmh"] = np.asarray(speed_kmh, float)
    elif fixes is None:
        rows["speed_kmh"] = np.asarray(drive["speed_kmh"], float)
    if fixes is not None:
        dt = (t[-1] - t[0]) / (t.size - 1)
        idx = np.clip(np.rint((np.asarray(fixes["time_s"]) - t[0]) / dt).astype(int), 0,
                      t.size - 1)
        for key in (("speed_kmh",) if speed_kmh is None else ()) + ("lat", "lon"):
            col = np.full(t.size, np.nan)
            col[idx] = fixes[key]
            rows[key] = col
    src = drive if accel is None else accel
    for ch in channels:
        rows[ch] = np.asarray(src[ch], float) + float(gravity_mps2)
    return rows


def write_logger_csv(path, rows):
    """Write :func:`logger_rows` as CSV: header row, empty cells for NaN (no fix), 9
    significant digits (lat/lon 10 decimals: 0.01 mm). Returns the path."""
    path = Path(path)
    keys = list(rows)
    cols = [np.asarray(rows[k], float) for k in keys]

    def fmt(key, value):
        if not math.isfinite(value):
            return ""
        return f"{value:.10f}" if key in ("lat", "lon") else f"{value:.9g}"

    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for i in range(cols[0].size):
            w.writerow([fmt(k, float(c[i])) for k, c in zip(keys, cols)])
    return path


# --------------------------------------------------------------------------------------
# roads
# --------------------------------------------------------------------------------------

def concatenated_road(distance_m, elevation_a_m, elevation_b_m, at_m, fade_m=20.0):
    """One road whose roughness changes along it: road a, then road b, cross-faded.

    ``z = cos(pi w / 2) z_a + sin(pi w / 2) z_b`` with w rising linearly from 0 to 1 over
    `fade_m` centred on `at_m`: for independent zero-mean roads the variance passes smoothly
    from a's to b's (``cos^2 + sin^2 = 1``: no dip in roughness in the fade).

    Parameters
    ----------
    distance_m, elevation_a_m, elevation_b_m : array_like, shape (N,)
        The stations [m] and the two roads on them [m] (e.g. two
        :func:`roadpipe.physics.road.synthesize_profile` of different classes or waviness).
    at_m : float
        Centre of the change [m].
    fade_m : float
        Length of the fade [m], >= 0 (0: a step).

    Returns
    -------
    ndarray
        Elevation [m].
    """
    x = np.asarray(distance_m, float)
    za, zb = np.asarray(elevation_a_m, float), np.asarray(elevation_b_m, float)
    if not x.shape == za.shape == zb.shape:
        raise ValueError("distance_m and both elevations must have the same shape")
    f = float(fade_m)
    if f > 0:
        w = np.clip((x - float(at_m)) / f + 0.5, 0.0, 1.0)
    else:
        w = (x >= float(at_m)).astype(float)
    wa, wb = np.cos(0.5 * np.pi * w), np.sin(0.5 * np.pi * w)
    wa[w >= 1.0] = 0.0                                  # exactly road b beyond the fade
    return wa * za + wb * zb
