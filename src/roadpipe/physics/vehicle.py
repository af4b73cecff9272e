"""Vehicle models of Ngwangwa et al. (2010): the 2-DOF quarter car (QC) and the 8-DOF
linear pitch-plane (LPP) haul truck with seat and seated driver, and their simulation.

Conventions
-----------
* SI units. Vertical displacements are positive **upwards** and measured from static
  equilibrium, except in :func:`static_deflection`, which measures from the unloaded springs.
* Pitch ``theta`` [rad] follows the paper's kinematics (Eqs. 2-5): a point at distance ``d``
  ahead of the centre of gravity moves by ``zs - d * theta``, so positive pitch lowers the nose.
* DOF order (Eq. 1, A9): :data:`DOFS` ``= ("zs", "theta", "zuf", "zur", "z0", "z1", "z2", "z3")``.
* The matrices M, C, K (Eq. 1, A9-A10) are not typed in: they are assembled from a list of
  spring/damper :class:`Element` s, each joining two points whose displacements are linear
  combinations of the DOFs (and, for the tyres, of the road inputs),
  ``K = sum k (b_a - b_b)^T (b_a - b_b)``. ``tests/test_vehicle.py`` checks the result against
  the Appendix A10 expressions written out by hand.

Modes and the paper's reported frequencies
------------------------------------------
The paper (Section 4) reports bounce 0.95 Hz, axle hop 4.1 Hz and pitch 1.4 Hz from unit-step
responses (Fig. 5). From the paper's own parameters (Tables 1-3) this module finds:

* QC (Table 2, QC row): bounce 0.979 Hz, axle hop 4.09 Hz (damping ratios 2 % and 11 %,
  so damped and undamped frequencies differ by < 1 %). These are the paper's 0.95 and 4.1 Hz:
  the "0.95 Hz / 4.1 Hz" sentence describes the QC model of Fig. 5(a).
* LPP (8 DOF): bounce 1.07 Hz, pitch 1.44 Hz, front axle hop 4.25 Hz, rear axle hop 5.06 Hz,
  then the seat/driver modes. The pitch value matches the paper's 1.4 Hz; the LPP bounce is
  about 10 % above the QC's because the LPP body of 65 790 kg rides on stiffer rear springs
  and tyres (ksr = 3.0e6, ktr = 5.4e6 N/m) than the QC's two front-axle-like corners. No
  parameter has been tuned to reproduce the paper's numbers.
* Seat and driver (LPP, damped natural frequency / damping ratio): m3 3.70 Hz / 0.23,
  m1 5.51 Hz / 0.65, m2 24.0 Hz / 0.56; the light m0 (2 kg on k0 + k1 + k3) is overdamped
  (two real eigenvalues, 6.7 Hz and 161 Hz equivalent rates). Undamped eig(K, M): 3.45,
  5.43, 24.3, 35.4 Hz.
* Payload 0.5 x GVW (41 499 kg on the body): bounce 0.845 Hz, pitch 1.17 Hz.

Simulation in brief: exact discretisation ``expm`` of the augmented matrix (first-order
hold, exact for the piecewise-linear road), diagonalised once, evaluated in blocks of m
internal steps per output sample (one matrix product) plus an output-rate recursion per
mode (``scipy.signal.lfilter``); anti-alias Butterworth low-pass at the internal rate
(zero-phase by default: delay-free, as a fast logger resampled offline; ``"causal"`` for the
analogue filter's two-sample delay), then sampling. :func:`simulate` drives at constant
speed and samples in distance; :func:`simulate_drive` drives at varying speed and logs in
time. 512 m at 20 km/h, 2 kHz internal (184 320 steps of the 16-state system): about
11 ms warm, 20 ms cold on one core (``bench/bench_vehicle.py``).
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import importlib.resources
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
# scipy.linalg and scipy.signal load on first use (scipy's lazy submodules): the workflows'
# Snakefiles import this module for load_parameters at every Snakemake start (each Slurm job
# starts two), and importing scipy.signal there cost ~1.5 s of each start.
import scipy
import yaml

from roadpipe.io import InputError

__all__ = [
    "DOFS", "DOF_LONG_NAMES", "QC_DOFS", "CHANNEL_NAMES", "ROAD_CHANNEL_NAMES",
    "FORCE_CHANNEL_NAMES", "DEFAULT_FORCE_LEVELS", "extraneous_forces", "Element",
    "LinearVehicle", "StateSpace",
    "DEFAULT_VEHICLE", "packaged_vehicles", "load_parameters", "validate_parameters",
    "seat_cushion", "gross_vehicle_mass", "with_defaults", "plausibility", "PLAUSIBLE",
    "REQUIRED", "channel_weights", "BODY_CHANNELS", "seat_preload_note",
    "assemble_lpp", "assemble_quarter_car", "state_space", "discretise", "modes",
    "static_deflection",
    "simulate", "simulate_drive", "step_response", "accel_key",
    "disp_key", "ANTIALIAS_MODES",
]

#: DOF order of the 8-DOF LPP model (Eq. 1, A9).
DOFS = ("zs", "theta", "zuf", "zur", "z0", "z1", "z2", "z3")
#: DOF order of the quarter car.
QC_DOFS = ("zs", "zu")

DOF_LONG_NAMES = {
    "zs": "sprung mass bounce [m]",
    "theta": "sprung mass pitch [rad], positive nose down",
    "zuf": "front axle (unsprung mass) displacement [m]",
    "zur": "rear axle (unsprung mass) displacement [m]",
    "z0": "seat and driver's lower torso, mass m0 [m]",
    "z1": "seated driver, mass m1 (ISO 5982) [m]",
    "z2": "seated driver, mass m2 (ISO 5982) [m]",
    "z3": "seated driver, mass m3 (ISO 5982) [m]",
    "zu": "quarter-car unsprung mass (axle) displacement [m]",
}

#: DOF name -> channel stem used in simulation outputs, e.g. ``accel_sprung_mps2`` for zs.
#: The ISO 5982 driver masses have no direct anatomical meaning (paper, Section 3.1); the
#: labels torso/head/upper_body for m1/m2/m3 are nominal names only.
CHANNEL_NAMES = {
    "zs": "sprung",
    "theta": "pitch",
    "zuf": "front_axle",
    "zur": "rear_axle",
    "z0": "seat",
    "z1": "torso",
    "z2": "head",
    "z3": "upper_body",
    "zu": "unsprung",
}
#: road input name -> output key
ROAD_CHANNEL_NAMES = {"zrf": "road_front_m", "zrr": "road_rear_m", "zr": "road_m"}
#: force input name -> output key
FORCE_CHANNEL_NAMES = {"f_ed": "force_engine_n", "f_wf": "force_tyre_front_n",
                       "f_wr": "force_tyre_rear_n", "f_w": "force_tyre_n"}

_MODE_LABELS = {
    "zs": "bounce", "theta": "pitch", "zuf": "front axle hop", "zur": "rear axle hop",
    "z0": "seat", "z1": "driver m1", "z2": "driver m2", "z3": "driver m3", "zu": "axle hop",
}


def accel_key(dof):
    """Output key of the acceleration of `dof`, e.g. ``accel_sprung_mps2`` [m/s^2 or rad/s^2]."""
    unit = "radps2" if dof == "theta" else "mps2"
    return f"accel_{CHANNEL_NAMES[dof]}_{unit}"


#: Channels whose accelerometer sits on the body at a declared position (parameter file
#: ``sensors``): the body's vertical acceleration there is ``zs'' - x theta''``.
BODY_CHANNELS = ("accel_sprung_mps2",)


def channel_weights(vehicle, channels) -> np.ndarray:
    """Each acceleration channel as a combination of the DOF accelerations, shape
    ``(len(channels), n_dof)``: a DOF's own channel (:func:`accel_key`) is its row of the
    identity, and a body channel declared at ``x`` m ahead of the c.o.g. (``sensors``) is
    ``zs'' - x theta''`` (the paper's kinematics, Eqs. 2-5). Every output matrix, simulated
    log and likelihood of a channel uses these rows, so a sensor's position enters the
    simulation, the trained models' drives, the Kalman route and the calibration alike.

    Raises
    ------
    ValueError
        A channel that is no acceleration of the vehicle's DOFs.
    """
    keys = {accel_key(d): i for i, d in enumerate(vehicle.dofs)}
    missing = [c for c in channels if c not in keys]
    if missing:
        raise ValueError(f"channel(s) {', '.join(missing)} are not accelerations of the vehicle's "
                         f"DOFs (expected one of {', '.join(sorted(keys))})")
    W = np.zeros((len(channels), vehicle.n_dof))
    for j, c in enumerate(channels):
        W[j, keys[c]] = 1.0
        x = vehicle.sensors.get(c, 0.0)
        if x and "theta" in vehicle.dofs:
            W[j, vehicle.dofs.index("theta")] = -x
    return W


def disp_key(dof):
    """Output key of the displacement of `dof`, e.g. ``disp_sprung_m`` [m or rad]."""
    unit = "rad" if dof == "theta" else "m"
    return f"disp_{CHANNEL_NAMES[dof]}_{unit}"


# --------------------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------------------

_POSITIVE = [
    ("gravity_mps2",),
    ("body", "sprung_mass_kg"), ("body", "pitch_inertia_kgm2"),
    ("front_axle", "unsprung_mass_kg"), ("front_axle", "suspension_stiffness_npm"),
    ("front_axle", "tyre_stiffness_npm"),
    ("rear_axle", "unsprung_mass_kg"), ("rear_axle", "suspension_stiffness_npm"),
    ("rear_axle", "tyre_stiffness_npm"),
    ("geometry", "front_axle_m"), ("geometry", "rear_axle_m"),
    ("driver", "standing_mass_kg"), ("driver", "seated_fraction"),
    ("quarter_car", "sprung_mass_kg"), ("quarter_car", "unsprung_mass_kg"),
    ("quarter_car", "suspension_stiffness_npm"), ("quarter_car", "tyre_stiffness_npm"),
]
_NONNEGATIVE = [
    ("front_axle", "suspension_damping_nspm"), ("front_axle", "tyre_damping_nspm"),
    ("rear_axle", "suspension_damping_nspm"), ("rear_axle", "tyre_damping_nspm"),
    ("quarter_car", "suspension_damping_nspm"),
]
_FINITE = [("geometry", "seat_m"), ("geometry", "engine_m")]
_AXLE_KEYS = ("unsprung_mass_kg", "suspension_stiffness_npm", "suspension_damping_nspm",
              "tyre_stiffness_npm", "tyre_damping_nspm")
#: Every key a parameter file may have (layout of ``data/haul_truck.yaml``): top-level key ->
#: the keys of its block (None: a value, not a block). Required: what the pitch-plane model
#: needs (:data:`REQUIRED`); the rest is optional and :func:`with_defaults` states what is
#: assumed without it.
LAYOUT = {
    "name": None,
    "gravity_mps2": None,
    "body": ("sprung_mass_kg", "pitch_inertia_kgm2"),
    "front_axle": _AXLE_KEYS,
    "rear_axle": _AXLE_KEYS,
    "geometry": ("front_axle_m", "rear_axle_m", "seat_m", "engine_m"),
    "seat_cushion_table": ("preload_n", "damping_nspm", "stiffness_npm"),
    "driver": ("standing_mass_kg", "seated_fraction", "masses_kg", "damping_nspm",
               "stiffness_npm"),
    "quarter_car": ("sprung_mass_kg", "unsprung_mass_kg", "suspension_stiffness_npm",
                    "suspension_damping_nspm", "tyre_stiffness_npm", "tyre_damping_nspm"),
    "sensors": BODY_CHANNELS,
}
#: What a parameter file must give: the pitch-plane model's masses, inertia, axle positions,
#: springs, dampers and tyres. Tyre damping may be left out (0, the paper's "negligible").
REQUIRED = {
    "body": ("sprung_mass_kg", "pitch_inertia_kgm2"),
    "front_axle": ("unsprung_mass_kg", "suspension_stiffness_npm", "suspension_damping_nspm",
                   "tyre_stiffness_npm"),
    "rear_axle": ("unsprung_mass_kg", "suspension_stiffness_npm", "suspension_damping_nspm",
                  "tyre_stiffness_npm"),
    "geometry": ("front_axle_m", "rear_axle_m"),
}
#: The paper's seat cushion (Table 1, Wei and Griffin) and seated driver (Table 3, ISO 5982
#: via Stein and Mucka): what a parameter file without ``seat_cushion_table`` / ``driver``
#: gets. They matter for the driver's channels and, through the driver's 52.5 kg, a little for
#: the body; a road survey that logs body and axle accelerations hardly depends on them.
PAPER_SEAT_CUSHION_TABLE = {"preload_n": [300.0, 400.0, 500.0, 600.0, 700.0, 800.0],
                            "damping_nspm": [260.0, 270.0, 276.0, 280.0, 285.0, 293.0],
                            "stiffness_npm": [42300.0, 44121.0, 50210.0, 59300.0, 68000.0,
                                              73000.0]}
PAPER_DRIVER = {"standing_mass_kg": 70.0, "seated_fraction": 0.75,
                "masses_kg": [2.0, 6.0, 2.0, 42.5],
                "damping_nspm": [None, 387.0, 234.0, 1390.0],
                "stiffness_npm": [None, 9999.0, 34400.0, 36200.0]}


def _fail(message):
    return InputError(f"vehicle parameters: {message}")


def _unknown(path, key, known):
    near = difflib.get_close_matches(str(key), list(known), n=1, cutoff=0.6)
    hint = f"did you mean {near[0]}?" if near else f"known: {', '.join(known)}"
    return _fail(f"unknown key {'.'.join([*path, str(key)])} ({hint})")


def _check_layout(params):
    """Unknown keys (with the nearest known one), blocks that are not mappings, a ``name``
    that is not text: one line each."""
    for key, value in params.items():
        if key not in LAYOUT:
            raise _unknown((), key, LAYOUT)
        if LAYOUT[key] is None:
            continue
        if not isinstance(value, dict):
            raise _fail(f"{key!r} must be a mapping of {', '.join(LAYOUT[key])}, got {value!r:.80}")
        for sub in value:
            if key == "sensors" and sub not in LAYOUT[key] and \
                    sub in {accel_key(d) for d in DOFS}:
                raise _fail(f"'sensors.{sub}': that accelerometer is on its own DOF (an axle, the "
                            f"seat or the driver); only the body's ({', '.join(BODY_CHANNELS)}) "
                            "takes a position")
            if sub not in LAYOUT[key]:
                raise _unknown((key,), sub, LAYOUT[key])
    if "name" in params and not isinstance(params["name"], str):
        raise _fail(f"'name' must be text, got {params['name']!r}")


def _get(params, path):
    node = params
    for i, key in enumerate(path):
        if not isinstance(node, dict) or key not in node:
            raise _fail(f"missing key {'.'.join(path[:i + 1])!r}")
        node = node[key]
    return node


#: Largest magnitude of any vehicle parameter in SI units: a 300 t mining truck's tyre is
#: ~1e7 N/m, its pitch inertia ~1e7 kg m^2; beyond 1e9 is a unit mistake.
MAX_PARAMETER = 1e9


def _number(params, path):
    return _as_number(_get(params, path), ".".join(path))


def _element(seq, i, where):
    return _as_number(seq[i], f"{where}[{i}]")


def _as_number(value, where):
    """``value`` as a finite float, or one line naming ``where``: text (even "2.6e6"), a
    bool or null is not a number."""
    if isinstance(value, str):
        # PyYAML reads 2.6e6 (no sign in the exponent) as text; say so
        hint = ""
        try:
            float(value)
            hint = " (YAML reads a number like 2.6e6 as text: write 2.6e+6)"
        except ValueError:
            pass
        raise _fail(f"{where!r} is not a number: {value!r}{hint}")
    if isinstance(value, bool) or value is None:
        raise _fail(f"{where!r} is not a number: {value!r}")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise _fail(f"{where!r} is not a number: {value!r}") from None
    if not math.isfinite(value):
        raise _fail(f"{where!r} is not finite: {value!r}")
    if abs(value) > MAX_PARAMETER:
        raise _fail(f"{where!r} = {value:g} is beyond {MAX_PARAMETER:g} (no vehicle's mass [kg], "
                    "stiffness [N/m], damping [N s/m] or inertia [kg m^2] is): a unit mistake?")
    return value


def with_defaults(params) -> tuple[dict, list[str]]:
    """A parameter dict completed with what a file may leave out, and what was assumed.

    What the pitch-plane model needs (:data:`REQUIRED`) must be given. Otherwise, for a key
    left out:

    * ``name``: ``"vehicle"``; ``gravity_mps2``: 9.81 m/s^2;
    * tyre damping (either axle, the quarter car): 0 N s/m (the paper's "negligible");
    * ``geometry.seat_m``: 0 (the seat at the c.o.g.: the driver's mass acts with the body's);
      ``geometry.engine_m``: ``front_axle_m`` (the engine over the front axle; only the
      optional extraneous engine force acts there);
    * ``seat_cushion_table`` and ``driver``: the paper's (:data:`PAPER_SEAT_CUSHION_TABLE`,
      :data:`PAPER_DRIVER`: a 70 kg driver, 52.5 kg on the seat);
    * ``quarter_car``: one front corner of this vehicle: the body's static share on the front
      axle, ``Ms a_r / (a_f + a_r) / 2``, on half the front axle's mass, springs, dampers and
      tyre (the paper's QC row is the truck's front axle likewise);
    * ``sensors``: none declared, so the body accelerometer ``accel_sprung_mps2`` is at the
      c.o.g. (the axle channels are on their axles).

    A driver whose seated weight lies beyond the seat table's pre-loads gets the table's end
    values (stated in the list). The dict given is not changed; a complete dict comes back
    equal to it.

    Returns
    -------
    params : dict
    assumed : list of str
        One line per assumption, for ``roadpipe vehicle --check``.
    """
    import copy

    if not isinstance(params, dict):
        raise InputError(f"vehicle parameters must be a mapping of keys, got {params!r:.80}")
    out = copy.deepcopy(params)
    assumed = []

    def default(path, value, why):
        node = out
        for key in path[:-1]:
            node = node.setdefault(key, {})
            if not isinstance(node, dict):
                return
        if path[-1] not in node:
            node[path[-1]] = copy.deepcopy(value)
            assumed.append(f"{'.'.join(path)}: {why}")

    for block, keys in REQUIRED.items():
        for key in keys:
            _get(out, (block, key))
    default(("name",), "vehicle", '"vehicle"')
    default(("gravity_mps2",), 9.81, "9.81 m/s^2")
    for axle in ("front_axle", "rear_axle"):
        default((axle, "tyre_damping_nspm"), 0.0, "0 N s/m (negligible, as the paper)")
    geo = out["geometry"]
    default(("geometry", "seat_m"), 0.0, "0 m (the seat at the c.o.g.)")
    if isinstance(geo, dict):
        default(("geometry", "engine_m"), geo["front_axle_m"],
                f"{geo['front_axle_m']} m (the engine over the front axle)")
    default(("seat_cushion_table",), PAPER_SEAT_CUSHION_TABLE,
            "the paper's seat cushion (Table 1, Wei and Griffin)")
    default(("driver",), PAPER_DRIVER,
            "the paper's seated driver (Table 3, ISO 5982): 70 kg, 52.5 kg on the seat")
    if "quarter_car" not in out:
        fa = out["front_axle"]
        a_f, a_r = _number(out, ("geometry", "front_axle_m")), _number(out, ("geometry", "rear_axle_m"))
        share = _number(out, ("body", "sprung_mass_kg")) * a_r / (a_f + a_r) / 2
        default(("quarter_car",), {
            "sprung_mass_kg": share,
            "unsprung_mass_kg": _number(out, ("front_axle", "unsprung_mass_kg")) / 2,
            "suspension_stiffness_npm": _number(out, ("front_axle", "suspension_stiffness_npm")) / 2,
            "suspension_damping_nspm": _number(out, ("front_axle", "suspension_damping_nspm")) / 2,
            "tyre_stiffness_npm": _number(out, ("front_axle", "tyre_stiffness_npm")) / 2,
            "tyre_damping_nspm": float(fa.get("tyre_damping_nspm", 0.0)) / 2},
            f"one front corner: {share:.6g} kg of body on half the front axle")
    default(("quarter_car", "tyre_damping_nspm"), 0.0, "0 N s/m")
    try:
        note = seat_preload_note(out)
    except (KeyError, TypeError, ValueError, IndexError):
        note = None                                   # validate_parameters names the problem
    if note:
        assumed.append(note)
    return out, assumed


#: Plausible ranges of what a parameter set implies, for any road vehicle from a small car to
#: a 300 t mine truck: ``name -> (low, high, unit, what it is)``. Outside them a value is a
#: unit or typing mistake (a stiffness in kN/m, a mass in t) and the set is refused, naming the
#: derived quantity and the keys behind it. :func:`plausibility` reports them all.
PLAUSIBLE = {
    "body_bounce_hz": (0.3, 5.0, "Hz", "sqrt((k_sf + k_sr) k_t / (k_s + k_t) / M_s) / 2 pi: "
                       "body.sprung_mass_kg against both axles' suspension and tyre stiffness"),
    "front_axle_hop_hz": (1.0, 40.0, "Hz", "sqrt((k_sf + k_tf) / m_uf) / 2 pi: "
                          "front_axle.unsprung_mass_kg against its suspension and tyre"),
    "rear_axle_hop_hz": (1.0, 40.0, "Hz", "sqrt((k_sr + k_tr) / m_ur) / 2 pi: "
                         "rear_axle.unsprung_mass_kg against its suspension and tyre"),
    "dynamic_index": (0.2, 5.0, "-", "I / (M_s a_f a_r): body.pitch_inertia_kgm2 against the "
                      "mass and the axle positions (about 1 for most vehicles)"),
    "sprung_to_unsprung": (1.5, 60.0, "-", "M_s / (m_uf + m_ur): body against axle masses"),
    "front_static_deflection_m": (0.005, 0.6, "m", "the body's static share on the front "
                                  "axle, M_s g a_r / (a_f + a_r), over front_axle.suspension_stiffness_npm"),
    "rear_static_deflection_m": (0.005, 0.6, "m", "the body's static share on the rear axle, "
                                 "M_s g a_f / (a_f + a_r), over rear_axle.suspension_stiffness_npm"),
    "wheelbase_m": (1.0, 20.0, "m", "geometry.front_axle_m + geometry.rear_axle_m"),
}


def plausibility(params) -> dict:
    """The derived quantities of :data:`PLAUSIBLE` of a complete parameter set:
    ``{name: value}`` (undamped, payload 0)."""
    b, fa, ra, g = params["body"], params["front_axle"], params["rear_axle"], params["geometry"]
    Ms, I = float(b["sprung_mass_kg"]), float(b["pitch_inertia_kgm2"])
    a_f, a_r = float(g["front_axle_m"]), float(g["rear_axle_m"])
    grav = float(params.get("gravity_mps2", 9.81))

    def series(axle):
        ks, kt = float(axle["suspension_stiffness_npm"]), float(axle["tyre_stiffness_npm"])
        return ks * kt / (ks + kt)

    def hop(axle):
        return math.sqrt((float(axle["suspension_stiffness_npm"]) + float(axle["tyre_stiffness_npm"]))
                         / float(axle["unsprung_mass_kg"])) / (2 * math.pi)

    return {
        "body_bounce_hz": math.sqrt((series(fa) + series(ra)) / Ms) / (2 * math.pi),
        "front_axle_hop_hz": hop(fa), "rear_axle_hop_hz": hop(ra),
        "dynamic_index": I / (Ms * a_f * a_r),
        "sprung_to_unsprung": Ms / (float(fa["unsprung_mass_kg"]) + float(ra["unsprung_mass_kg"])),
        "front_static_deflection_m": Ms * grav * a_r / (a_f + a_r) / float(fa["suspension_stiffness_npm"]),
        "rear_static_deflection_m": Ms * grav * a_f / (a_f + a_r) / float(ra["suspension_stiffness_npm"]),
        "wheelbase_m": a_f + a_r,
    }


def _check_plausible(params):
    for name, value in plausibility(params).items():
        lo, hi, unit, what = PLAUSIBLE[name]
        if not lo <= value <= hi:
            raise _fail(f"{name} = {value:.4g} {unit} is outside the plausible {lo:g}-{hi:g} "
                        f"{unit} of road vehicles ({what}): a unit mistake?")


def _check_sensors(params):
    sensors = params.get("sensors")
    if sensors is None:
        return
    wheelbase = float(params["geometry"]["front_axle_m"]) + float(params["geometry"]["rear_axle_m"])
    for channel in sensors:
        x = _number(params, ("sensors", channel))
        if abs(x) > wheelbase:
            raise _fail(f"'sensors.{channel}' = {x:g} m lies beyond the body (the wheelbase is "
                        f"{wheelbase:g} m): metres from the c.o.g., positive forward")


def validate_parameters(params):
    """Check a vehicle parameter dict (layout of ``data/haul_truck.yaml``) and complete it
    with what it may leave out (:func:`with_defaults`).

    Raises
    ------
    roadpipe.io.InputError
        One line naming the offending key (dotted path) when a key is unknown (with the
        nearest known one, :data:`LAYOUT`) or missing, a value is not a number (a bool, text),
        a mass, inertia, stiffness or distance is not positive, a damping is negative, the
        tables are inconsistent, a derived quantity is implausible (:data:`PLAUSIBLE`: a
        unit mistake) or a sensor lies beyond the body.

    Returns
    -------
    dict
        The complete parameter set (equal to ``params`` when that is complete).
    """
    if not isinstance(params, dict):
        raise InputError(f"vehicle parameters must be a mapping of keys, got {params!r:.80}")
    _check_layout(params)
    params, _ = with_defaults(params)
    for path in _POSITIVE:
        if _number(params, path) <= 0:
            raise _fail(f"{'.'.join(path)!r} must be > 0")
    for path in _NONNEGATIVE:
        if _number(params, path) < 0:
            raise _fail(f"{'.'.join(path)!r} must be >= 0")
    for path in _FINITE:
        _number(params, path)
    if "tyre_damping_nspm" in params["quarter_car"] and \
            _number(params, ("quarter_car", "tyre_damping_nspm")) < 0:
        raise _fail("'quarter_car.tyre_damping_nspm' must be >= 0")
    if _number(params, ("driver", "seated_fraction")) > 1:
        raise _fail("'driver.seated_fraction' must be <= 1")
    table = _get(params, ("seat_cushion_table",))
    cols = {}
    for key in ("preload_n", "damping_nspm", "stiffness_npm"):
        raw = _get(table, (key,))
        if not isinstance(raw, (list, tuple)) or len(raw) < 2:
            raise _fail(f"'seat_cushion_table.{key}' must be a list "
                             "of >= 2 finite numbers")
        cols[key] = np.array([_element(raw, i, f"seat_cushion_table.{key}")
                              for i in range(len(raw))])
    if len({c.size for c in cols.values()}) != 1:
        raise _fail("'seat_cushion_table' columns differ in length")
    if np.any(np.diff(cols["preload_n"]) <= 0):
        raise _fail("'seat_cushion_table.preload_n' must increase")
    if np.any(cols["stiffness_npm"] <= 0):
        raise _fail("'seat_cushion_table.stiffness_npm' must be > 0")
    if np.any(cols["damping_nspm"] < 0):
        raise _fail("'seat_cushion_table.damping_nspm' must be >= 0")
    for key, check in (("masses_kg", "positive"), ("stiffness_npm", "positive"),
                       ("damping_nspm", "nonnegative")):
        col = _get(params, ("driver", key))
        if not isinstance(col, (list, tuple)) or len(col) != 4:
            raise _fail(f"'driver.{key}' must have 4 entries (m0..m3)")
        start = 0 if key == "masses_kg" else 1       # k0, c0 come from the seat table
        for i in range(start, 4):
            v = _element(col, i, f"driver.{key}")
            if not math.isfinite(v) or (v <= 0 if check == "positive" else v < 0):
                raise _fail(f"'driver.{key}[{i}]' must be "
                                 f"{'> 0' if check == 'positive' else '>= 0'}")
    _check_sensors(params)
    _check_plausible(params)
    return params


#: The packaged parameter file :func:`load_parameters` reads by default.
DEFAULT_VEHICLE = "haul_truck"


def packaged_vehicles():
    """Names of the packaged parameter files (``roadpipe/data/<name>.yaml``), sorted."""
    data = importlib.resources.files("roadpipe") / "data"
    return sorted(p.name[:-len(".yaml")] for p in data.iterdir() if p.name.endswith(".yaml"))


def load_parameters(source=None):
    """Load and validate vehicle parameters from YAML.

    Parameters
    ----------
    source : str or Path, optional
        The name of a packaged parameter file (:func:`packaged_vehicles`; default
        ``"haul_truck"``, the paper's truck, Tables 1-3), or the path of a YAML file of the same
        layout (a relative path is relative to the working directory). A plain name (no
        directory, no ``.yaml``/``.yml`` suffix) is a packaged name.

    Returns
    -------
    dict

    Raises
    ------
    roadpipe.io.InputError
        One line naming `source`, for an unknown packaged name, a missing or unreadable file,
        text that is not YAML (with its line), or parameters that are not valid
        (:func:`validate_parameters`: an unknown key with the nearest known one, a wrong type
        or value, naming the key).
    """
    source = DEFAULT_VEHICLE if source is None else source
    text_source = str(source)
    raw = read_parameter_file(source)
    try:
        return validate_parameters(raw)
    except ValueError as exc:
        raise InputError(f"vehicle {text_source!r}: {exc}") from None


def read_parameter_file(source=None) -> dict:
    """The mapping a parameter file (or packaged name) holds, as written: not validated nor
    completed (:func:`load_parameters` does both). InputError naming ``source`` when it cannot
    be read or is not YAML."""
    source = DEFAULT_VEHICLE if source is None else source
    text_source = str(source)
    packaged = (not isinstance(source, Path) and Path(text_source).name == text_source
                and Path(text_source).suffix not in (".yaml", ".yml"))
    if packaged:
        names = packaged_vehicles()
        if text_source not in names:
            raise InputError(f"vehicle {text_source!r}: no packaged parameter file of that name "
                             f"(packaged: {', '.join(names)}); give one of those or the path "
                             "of a YAML file")
        text = (importlib.resources.files("roadpipe") / "data" / f"{text_source}.yaml").read_text()
    else:
        try:
            text = Path(source).read_text()
        except FileNotFoundError:
            raise InputError(f"vehicle {text_source!r}: no such parameter file") from None
        except OSError as exc:
            raise InputError(f"vehicle {text_source!r}: cannot read it ({exc})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InputError(f"vehicle {text_source!r}: not valid YAML ({_yaml_problem(exc)})") from None


def _yaml_problem(exc) -> str:
    """A YAML error in one line: the problem and its line and column (PyYAML's own text
    spans several lines with a quote of the file)."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return " ".join(f"{problem}{where}".split())


def seat_cushion(params):
    """Seat cushion stiffness and damping at the driver's static pre-load (Table 1).

    The pre-load is the seated share of the driver's weight,
    ``seated_fraction * standing_mass * g`` (0.75 x 70 kg x 9.81 = 515 N by default, equal to
    the weight of m0..m3 = 52.5 kg, Table 3); k0 and c0 are linearly interpolated in the
    Wei and Griffin table (Table 1); beyond the table its end values are held
    (:func:`seat_preload_note` says so).

    Returns
    -------
    k0 : float
        Cushion stiffness [N/m] (51 574 N/m by default).
    c0 : float
        Cushion damping [N s/m] (276.6 N s/m by default).
    """
    g = float(params["gravity_mps2"])
    drv = params["driver"]
    preload = float(drv["seated_fraction"]) * float(drv["standing_mass_kg"]) * g
    tab = params["seat_cushion_table"]
    p = np.asarray(tab["preload_n"], float)
    k0 = float(np.interp(preload, p, np.asarray(tab["stiffness_npm"], float)))
    c0 = float(np.interp(preload, p, np.asarray(tab["damping_nspm"], float)))
    return k0, c0


def seat_preload_note(params) -> str | None:
    """A line when the driver's seated weight lies beyond the seat table (whose end values
    :func:`seat_cushion` then holds), else None."""
    drv, p = params["driver"], params["seat_cushion_table"]["preload_n"]
    preload = float(drv["seated_fraction"]) * float(drv["standing_mass_kg"]) * float(params["gravity_mps2"])
    if float(p[0]) <= preload <= float(p[-1]):
        return None
    return (f"seat pre-load {preload:.0f} N lies beyond seat_cushion_table's {float(p[0]):g}-"
            f"{float(p[-1]):g} N: the table's end values are used")


def parameters_sha256(params) -> str:
    """SHA-256 of a parameter set's canonical JSON (sorted keys): what an artefact fitted for
    one vehicle (the conformal IRI calibration) records, so it is applied to that vehicle only."""
    import hashlib
    import json

    return hashlib.sha256(json.dumps(params, sort_keys=True, default=float).encode()).hexdigest()


def gross_vehicle_mass(params):
    """Unladen gross mass of the LPP model [kg]: body + both axles + the driver's seated
    masses m0..m3 (65 790 + 2 x 8 578 + 52.5 = 82 998.5 kg by default).

    This is the reference for ``payload_fraction`` in :func:`assemble_lpp`.
    """
    return (float(params["body"]["sprung_mass_kg"])
            + float(params["front_axle"]["unsprung_mass_kg"])
            + float(params["rear_axle"]["unsprung_mass_kg"])
            + float(sum(float(m) for m in params["driver"]["masses_kg"])))


# --------------------------------------------------------------------------------------
# assembly
# --------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class Element:
    """A linear spring-damper between end ``a`` and end ``b``.

    Extension ``delta = b_dof @ z + b_road @ u_road`` with ``b_dof = b_a - b_b`` (rows over the
    DOFs) and ``b_road = e_a - e_b`` (over the road inputs). Force on end a: ``-k delta - c
    d(delta)/dt``.
    """
    name: str
    k: float          # [N/m]
    c: float          # [N s/m]
    b_dof: np.ndarray
    b_road: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class LinearVehicle:
    """Linear vehicle model ``M z'' + C z' + K z = K_road u + C_road u' + F_force f`` (Eq. 1).

    Attributes
    ----------
    name : str
    dofs : tuple of str
        DOF names in matrix order.
    M, C, K : ndarray, shape (n, n)
        Mass [kg, kg m^2], damping [N s/m ...] and stiffness [N/m ...] matrices (A9-A10).
    K_road, C_road : ndarray, shape (n, n_road)
        Generalised force per unit road displacement [N/m] and velocity [N s/m] (A11, F3-F4).
    F_force : ndarray, shape (n, n_force)
        Generalised force per unit extraneous force (A11: F1 = f_ed, F2 = -d_ed f_ed,
        F3 += f_wf, F4 += f_wr).
    road_inputs : tuple of str
        ``("zrf", "zrr")`` (LPP) or ``("zr",)`` (QC).
    road_offsets_m : tuple of float
        Distance of each wheel behind the front axle [m] (0 and the wheelbase).
    force_inputs : tuple of str
    elements : tuple of Element
    wheelbase_m : float
    geometry : dict
        a_f, a_r, d_r, d_ed [m].
    payload_kg : float
    gross_mass_kg : float
        Unladen total mass used for the payload fraction [kg].
    """
    name: str
    dofs: tuple
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    K_road: np.ndarray
    C_road: np.ndarray
    F_force: np.ndarray
    road_inputs: tuple
    road_offsets_m: tuple
    force_inputs: tuple
    elements: tuple
    wheelbase_m: float
    geometry: dict
    payload_kg: float = 0.0
    gross_mass_kg: float = float("nan")
    #: Body accelerometers' positions [m from the c.o.g., positive forward] by channel
    #: (parameter file ``sensors``); a channel not listed is at its DOF (the body's at the c.o.g.).
    sensors: dict = dataclasses.field(default_factory=dict)

    @property
    def n_dof(self):
        return len(self.dofs)


def _assemble(elements, n_dof, n_road):
    """Sum the element contributions: K = sum k d^T d, K_road = -sum k d^T e (same for C)."""
    K = np.zeros((n_dof, n_dof))
    C = np.zeros((n_dof, n_dof))
    K_road = np.zeros((n_dof, n_road))
    C_road = np.zeros((n_dof, n_road))
    for el in elements:
        d, e = el.b_dof, el.b_road
        K += el.k * np.outer(d, d)
        C += el.c * np.outer(d, d)
        K_road -= el.k * np.outer(d, e)
        C_road -= el.c * np.outer(d, e)
    return K, C, K_road, C_road


def assemble_lpp(params=None, payload_fraction=0.0):
    """Assemble the 8-DOF linear pitch-plane truck with seat and seated driver (Eq. 1-5, A1-A11).

    Parameters
    ----------
    params : dict, optional
        Vehicle parameters (default :func:`load_parameters`).
    payload_fraction : float
        Payload as a fraction of the unladen gross mass (:func:`gross_vehicle_mass`: body +
        axles + seated driver), added to the sprung mass at its centre of gravity (the paper's
        Section 5.6 range is 0-0.5). The pitch inertia is scaled at constant radius of gyration,
        ``Is (Ms + dM) / Ms``: a payload spread over the body like the body's own mass. Axle
        and driver masses and the seat cushion pre-load are unchanged.

    Returns
    -------
    LinearVehicle
    """
    if params is None:
        params = load_parameters()
    params = validate_parameters(params)
    payload_fraction = float(payload_fraction)
    if not math.isfinite(payload_fraction) or payload_fraction < 0:
        raise ValueError(f"payload_fraction must be finite and >= 0, got {payload_fraction}")
    body, fa, ra, geo, drv = (params[k] for k in
                              ("body", "front_axle", "rear_axle", "geometry", "driver"))
    a_f, a_r = float(geo["front_axle_m"]), float(geo["rear_axle_m"])
    d_r, d_ed = float(geo["seat_m"]), float(geo["engine_m"])
    gvm = gross_vehicle_mass(params)
    dM = payload_fraction * gvm
    Ms = float(body["sprung_mass_kg"])
    Is = float(body["pitch_inertia_kgm2"]) * (Ms + dM) / Ms
    Ms += dM
    m = [float(x) for x in drv["masses_kg"]]
    k0, c0 = seat_cushion(params)
    k = [k0] + [float(x) for x in drv["stiffness_npm"][1:]]
    c = [c0] + [float(x) for x in drv["damping_nspm"][1:]]

    n = len(DOFS)
    I = np.eye(n)
    zs, th, zuf, zur, z0, z1, z2, z3 = I               # unit rows: DOF selectors
    r_f, r_r = np.eye(2)                               # road inputs zrf, zrr
    nil_r = np.zeros(2)
    body_front = zs - a_f * th                         # Eq. 2
    body_rear = zs + a_r * th                          # Eq. 3
    engine = zs - d_ed * th                            # Eq. 4
    seat = zs - d_r * th                               # Eq. 5
    elements = (
        Element("front_suspension", float(fa["suspension_stiffness_npm"]),
                float(fa["suspension_damping_nspm"]), body_front - zuf, nil_r),
        Element("rear_suspension", float(ra["suspension_stiffness_npm"]),
                float(ra["suspension_damping_nspm"]), body_rear - zur, nil_r),
        Element("front_tyre", float(fa["tyre_stiffness_npm"]),
                float(fa["tyre_damping_nspm"]), zuf, -r_f),
        Element("rear_tyre", float(ra["tyre_stiffness_npm"]),
                float(ra["tyre_damping_nspm"]), zur, -r_r),
        Element("seat_cushion", k[0], c[0], z0 - seat, nil_r),       # A5: m0 on the cushion
        Element("driver_k1", k[1], c[1], z1 - z0, nil_r),            # A5-A6
        Element("driver_k2", k[2], c[2], z2 - z1, nil_r),            # A6-A7
        Element("driver_k3", k[3], c[3], z3 - z0, nil_r),            # A5, A8
    )
    K, C, K_road, C_road = _assemble(elements, n, 2)
    M = np.diag([Ms, Is, float(fa["unsprung_mass_kg"]), float(ra["unsprung_mass_kg"])] + m)
    F_force = np.column_stack([engine, zuf, zur])      # A11: f_ed at d_ed, f_wf, f_wr
    return LinearVehicle(
        name=str(params.get("name", "lpp_8dof")), dofs=DOFS, M=M, C=C, K=K,
        K_road=K_road, C_road=C_road, F_force=F_force,
        road_inputs=("zrf", "zrr"), road_offsets_m=(0.0, a_f + a_r),
        force_inputs=("f_ed", "f_wf", "f_wr"), elements=elements, wheelbase_m=a_f + a_r,
        geometry={"a_f": a_f, "a_r": a_r, "d_r": d_r, "d_ed": d_ed},
        payload_kg=dM, gross_mass_kg=gvm,
        sensors={c: float(x) for c, x in (params.get("sensors") or {}).items()})


def assemble_quarter_car(params=None):
    """Assemble the 2-DOF quarter car of Table 2 (QC row), DOFs ``("zs", "zu")``.

    Inputs: road ``zr`` under the tyre and a tyre force ``f_w`` on the axle.

    Returns
    -------
    LinearVehicle
    """
    if params is None:
        params = load_parameters()
    params = validate_parameters(params)
    qc = params["quarter_car"]
    zs, zu = np.eye(2)
    r = np.ones(1)
    elements = (
        Element("suspension", float(qc["suspension_stiffness_npm"]),
                float(qc["suspension_damping_nspm"]), zs - zu, np.zeros(1)),
        Element("tyre", float(qc["tyre_stiffness_npm"]),
                float(qc.get("tyre_damping_nspm", 0.0)), zu, -r),
    )
    K, C, K_road, C_road = _assemble(elements, 2, 1)
    ms, mu = float(qc["sprung_mass_kg"]), float(qc["unsprung_mass_kg"])
    return LinearVehicle(
        name="quarter_car_2dof", dofs=QC_DOFS, M=np.diag([ms, mu]), C=C, K=K,
        K_road=K_road, C_road=C_road, F_force=zu[:, None].copy(), road_inputs=("zr",),
        road_offsets_m=(0.0,), force_inputs=("f_w",), elements=elements, wheelbase_m=0.0,
        geometry={}, payload_kg=0.0, gross_mass_kg=ms + mu)


# --------------------------------------------------------------------------------------
# state space and modes
# --------------------------------------------------------------------------------------

class StateSpace(NamedTuple):
    """``x' = A x + B u``, ``y = C x + D u + Dv u_road'`` (Eq. 6).

    States ``x = [z, v]`` with ``v = z' - M^-1 C_road u_road``; with no tyre damping (the
    paper's case, ct = 0) ``v = z'`` and A, B are exactly Eq. 6. Inputs
    ``u = [road inputs..., forces...]`` [m, N]. Outputs ``y = [z, z'']`` [m or rad,
    m/s^2 or rad/s^2]; ``Dv`` [1/s] (zero when ct = 0) multiplies the road velocity.
    """
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Dv: np.ndarray
    states: tuple
    inputs: tuple
    outputs: tuple


def state_space(vehicle):
    """State-space form of Eq. 1 (Eq. 6); see :class:`StateSpace`."""
    n = vehicle.n_dof
    Minv = np.diag(1.0 / np.diag(vehicle.M)) if np.allclose(
        vehicle.M, np.diag(np.diag(vehicle.M))) else np.linalg.inv(vehicle.M)
    G = Minv @ vehicle.C_road                          # z' = v + G u_road
    Bv = np.hstack([Minv @ (vehicle.K_road - vehicle.C @ G), Minv @ vehicle.F_force])
    nr = vehicle.K_road.shape[1]
    Bz = np.hstack([G, np.zeros_like(vehicle.F_force)])
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-Minv @ vehicle.K, -Minv @ vehicle.C]])
    B = np.vstack([Bz, Bv])
    Cout = np.vstack([np.hstack([np.eye(n), np.zeros((n, n))]), A[n:]])
    Dout = np.vstack([np.zeros((n, B.shape[1])), Bv])
    Dv = np.vstack([np.zeros((n, nr)), G])
    states = tuple(vehicle.dofs) + tuple(f"v_{d}" for d in vehicle.dofs)
    inputs = tuple(vehicle.road_inputs) + tuple(vehicle.force_inputs)
    outputs = tuple(vehicle.dofs) + tuple(f"{d}_ddot" for d in vehicle.dofs)
    return StateSpace(A, B, Cout, Dout, Dv, states, inputs, outputs)


def _labels(vehicle, shapes):
    """Label mode shapes (columns, displacement part) by the DOF with most kinetic energy."""
    mdiag = np.diag(vehicle.M)
    energy = mdiag[:, None] * np.abs(shapes) ** 2
    energy = energy / energy.sum(axis=0)
    dom = [vehicle.dofs[i] for i in np.argmax(energy, axis=0)]
    labels, seen = [], {}
    for d in dom:
        seen[d] = seen.get(d, 0) + 1
        lab = _MODE_LABELS.get(d, d)
        labels.append(lab if seen[d] == 1 else f"{lab} ({seen[d]})")
    return labels, dom, energy.T


def modes(vehicle):
    """Natural frequencies, damping ratios and labels of the vehicle's modes.

    Damped modes come from the eigenvalues ``lambda`` of A (Eq. 6): natural frequency
    ``|lambda| / 2 pi`` and damping ratio ``-Re(lambda) / |lambda|`` (one per complex pair;
    an overdamped real pair would appear as two entries with ratio 1). Undamped modes come
    from ``eig(K, M)``. Each mode is labelled by the DOF holding most of its kinetic energy
    ``m_i |phi_i|^2`` (bounce, pitch, front/rear axle hop, seat, driver m1..m3).

    Returns
    -------
    dict
        ``label``, ``dominant_dof``, ``natural_hz`` [Hz], ``damped_hz`` [Hz],
        ``damping_ratio`` [-], ``energy_fraction`` (mode, dof), all sorted by natural
        frequency; and ``undamped`` = dict with ``label``, ``dominant_dof``,
        ``frequency_hz``, ``energy_fraction`` from ``eig(K, M)``.
    """
    n = vehicle.n_dof
    ss = state_space(vehicle)
    lam, vec = np.linalg.eig(ss.A)
    keep = lam.imag >= -1e-9 * np.abs(lam)
    lam, vec = lam[keep], vec[:, keep]
    order = np.argsort(np.abs(lam))
    lam, vec = lam[order], vec[:, order]
    labels, dom, energy = _labels(vehicle, vec[:n])
    overdamped = np.abs(lam.imag) <= 1e-9 * np.abs(lam)
    labels = [f"overdamped {lab}" if od else lab for lab, od in zip(labels, overdamped)]
    w2, phi = scipy.linalg.eigh(vehicle.K, vehicle.M)
    ulabels, udom, uenergy = _labels(vehicle, phi)
    return {
        "label": labels,
        "dominant_dof": dom,
        "natural_hz": np.abs(lam) / (2 * np.pi),
        "damped_hz": np.abs(lam.imag) / (2 * np.pi),
        "damping_ratio": -lam.real / np.abs(lam),
        "energy_fraction": energy,
        "undamped": {"label": ulabels, "dominant_dof": udom,
                     "frequency_hz": np.sqrt(w2) / (2 * np.pi), "energy_fraction": uenergy},
    }


def static_deflection(vehicle, g=9.81):
    """Static displacement under gravity, ``K z = -g m`` [m, rad].

    Every mass carries its own weight on its own DOF (the pitch DOF carries none: the body's
    weight acts at its centre of gravity). Measured from the unloaded springs, upwards
    positive, so the values are negative (sinking).

    Returns
    -------
    ndarray, shape (n_dof,)
    """
    load = -g * np.diag(vehicle.M).copy()
    for i, d in enumerate(vehicle.dofs):
        if d == "theta":
            load[i] = 0.0
    return np.linalg.solve(vehicle.K, load)


# --------------------------------------------------------------------------------------
# discretisation and the modal recursion
# --------------------------------------------------------------------------------------

class _Discrete(NamedTuple):
    lam: np.ndarray       # kept discrete eigenvalues (one per conjugate pair), shape (p,)
    H0: np.ndarray        # modal input matrices, shape (p, nu): y[k+1] = lam y + H0 u[k] + H1 u[k+1]
    H1: np.ndarray
    Cy: np.ndarray        # outputs from modal coordinates (weights 2 for pairs), shape (ny, p)
    D: np.ndarray
    Dv: np.ndarray


def discretise(A, B, h, hold="foh", B_rate=None):
    """Exact discretisation of ``x' = A x + B u (+ B_rate u')`` over a step `h` [s] with the
    input held between samples.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    h : float
        Step [s].
    hold : {"foh", "zoh"}
        First-order hold (``u`` linear on ``[t_k, t_k+1]``) or zero-order hold (``u = u[k]``).
    B_rate : ndarray, shape (n, m), optional
        Input-rate matrix (``u'`` drives the states, e.g. through damped tyres or a filter
        on a feedthrough); with a first-order hold ``u' = (u[k+1] - u[k]) / h`` on the step.
        Not defined for a zero-order hold.

    Returns
    -------
    Phi, B0, B1 : ndarray
        ``x[k+1] = Phi x[k] + B0 u[k] + B1 u[k+1]`` (``B1 = 0`` for "zoh").

    Notes
    -----
    One matrix exponential of the augmented matrix ``[[A h, B h, B_rate], [0, 0, I],
    [0, 0, 0]]`` over states ``[x, u, du]`` (e.g. Franklin, Powell & Workman, Digital
    Control, 6.3).
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    ns, nu = B.shape
    if hold not in ("foh", "zoh"):
        raise ValueError(f"hold must be 'foh' or 'zoh', got {hold!r}")
    big = np.zeros((ns + 2 * nu, ns + 2 * nu))
    big[:ns, :ns] = A * h
    big[:ns, ns:ns + nu] = B * h
    if B_rate is not None:
        if hold == "zoh":
            raise ValueError("B_rate needs a first-order hold (u' is not defined under 'zoh')")
        big[:ns, ns + nu:] = B_rate                       # u' = du / h, times h
    big[ns:ns + nu, ns + nu:] = np.eye(nu)
    E = scipy.linalg.expm(big)
    Phi, G1, G2 = E[:ns, :ns], E[:ns, ns:ns + nu], E[:ns, ns + nu:]
    if hold == "foh":
        return Phi, G1 - G2, G2
    return Phi, G1, np.zeros_like(G1)


@functools.lru_cache(maxsize=32)
def _discretise(vehicle, h, hold):
    """Exact discretisation (:func:`discretise`) at step `h` [s] with first- ('foh') or
    zero-order ('zoh') hold, diagonalised: ``x = Re(V_keep w y)``. Cached per (vehicle
    object, h, hold)."""
    ss = state_space(vehicle)
    A, B = ss.A, ss.B
    Phi, B0, B1 = discretise(A, B, h, hold)
    lam_c, V = np.linalg.eig(A)
    if np.linalg.cond(V) > 1e10:
        raise ValueError("state matrix is (nearly) defective; modal simulation not possible")
    Vinv = np.linalg.inv(V)
    lam = np.exp(lam_c * h)
    # sanity: V diag(lam) V^-1 reproduces expm(A h)
    if not np.allclose((V * lam) @ Vinv, Phi, atol=1e-9, rtol=1e-7):
        raise RuntimeError("modal decomposition does not reproduce expm(A h)")
    tol = 1e-9 * np.abs(lam_c)
    pos = lam_c.imag > tol                        # one of each conjugate pair
    real = np.abs(lam_c.imag) <= tol              # real eigenvalues
    keep = pos | real
    weight = np.where(pos, 2.0, 1.0)[keep]
    Vk = V[:, keep] * weight
    Cy = ss.C @ Vk
    return _Discrete(lam[keep], Vinv[keep] @ B0, Vinv[keep] @ B1, Cy, ss.D, ss.Dv)


def _run_modal(disc, u, m, cols=None):
    """Outputs at every m-th sample of the exact recursion driven by `u` (nu, nblk*m + 1),
    zero initial state; `cols` selects the input columns of `u` (default all).

    Block form: ``y[(n+1)m] = lam^m y[nm] + sum_j lam^(m-1-j) w[nm+j]`` with
    ``w[k] = H0 u[k] + H1 u[k+1]``. The block sums for all modes are one real matrix product
    over windows of m + 1 input samples; the output-rate recursion is one lfilter per mode.
    """
    cols = slice(None) if cols is None else list(cols)
    H0, H1, D = disc.H0[:, cols], disc.H1[:, cols], disc.D[:, cols]
    nu, n_int = u.shape
    nblk = (n_int - 1) // m
    lam = disc.lam
    p = lam.size
    powers = lam[:, None] ** np.arange(m - 1, -1, -1)[None, :]          # (p, m)
    Q = np.zeros((m + 1, 4 * p))                                         # window kernels
    Q[:m, 0 * p:1 * p] = powers.real.T                                   # u[k] terms
    Q[:m, 1 * p:2 * p] = powers.imag.T
    Q[1:, 2 * p:3 * p] = powers.real.T                                   # u[k+1] terms
    Q[1:, 3 * p:4 * p] = powers.imag.T
    win = np.lib.stride_tricks.sliding_window_view(u, m + 1, axis=1)[:, ::m][:, :nblk]
    W = win.reshape(nu * nblk, m + 1)                                    # copies the windows
    T = np.empty((W.shape[0], 4 * p))
    # row chunks keep each product below the BLAS threading threshold: a multithreaded
    # GEMM of this small size is several times slower on a busy machine
    for r0 in range(0, W.shape[0], 1024):
        np.matmul(W[r0:r0 + 1024], Q, out=T[r0:r0 + 1024])
    T = T.reshape(nu, nblk, 4 * p)
    T0 = T[..., :p] + 1j * T[..., p:2 * p]                               # (nu, nblk, p)
    T1 = T[..., 2 * p:3 * p] + 1j * T[..., 3 * p:]
    s = (H0.T[:, None, :] * T0).sum(axis=0).T + (H1.T[:, None, :] * T1).sum(axis=0).T
    lam_m = lam ** m
    Y = np.zeros((p, nblk + 1), dtype=complex)
    for i in range(p):
        Y[i, 1:] = scipy.signal.lfilter([1.0], [1.0, -lam_m[i]], s[i])
    # Re(Cy Y) with real products (a complex GEMM of this size is slow when multithreaded)
    Cy = disc.Cy
    return (np.ascontiguousarray(Cy.real) @ np.ascontiguousarray(Y.real)
            - np.ascontiguousarray(Cy.imag) @ np.ascontiguousarray(Y.imag)
            + D @ u[:, : nblk * m + 1 : m])


# --------------------------------------------------------------------------------------
# extraneous forces
# --------------------------------------------------------------------------------------

#: Default extraneous force levels (``force_levels`` of :func:`simulate`). Assumptions:
#:
#: * ``engine_rms_fraction``: rms of f_ed as a fraction of the sprung weight Ms g
#:   (0.005 -> about 3.2 kN for the unladen truck), band-limited Gaussian noise in
#:   ``engine_band_hz`` = 12-35 Hz, the first engine orders of a large diesel between idle
#:   (~700 rpm) and rated speed (~2000 rpm). 4th-order Butterworth band-pass, scaled to the
#:   exact rms.
#: * tyre non-uniformity (radial force variation): harmonics 1, 2, 3 of the wheel rotation
#:   frequency ``v / (2 pi R)`` with amplitudes ``tyre_harmonic_fractions`` of the static
#:   wheel (tyre) load and uniformly random phases, plus band-limited noise (rms
#:   ``tyre_noise_fraction`` of the load, low-passed at ``tyre_noise_cutoff_hz``).
#:   ``tyre_rolling_radius_m`` = 1.0 m: haul-truck tyres of the 24.00R35 - 27.00R49 sizes
#:   are 2.2-2.7 m in diameter (a radius of 0.8 m would be a 21.00R25-class loader tyre);
#:   at 20 km/h the first order is then 0.88 Hz, close to the bounce mode.
DEFAULT_FORCE_LEVELS = {
    "engine_rms_fraction": 0.005,
    "engine_band_hz": (12.0, 35.0),
    "tyre_rolling_radius_m": 1.0,
    "tyre_harmonic_fractions": (0.01, 0.005, 0.0025),
    "tyre_noise_fraction": 0.002,
    "tyre_noise_cutoff_hz": 50.0,
}


def _band_noise(rng, n, fs, band, rms):
    x = rng.standard_normal(n)
    lo, hi = band
    hi = min(hi, 0.45 * fs)
    if lo is None or lo <= 0:
        sos = scipy.signal.butter(4, hi, btype="lowpass", fs=fs, output="sos")
    else:
        sos = scipy.signal.butter(4, [lo, hi], btype="bandpass", fs=fs, output="sos")
    x = scipy.signal.sosfilt(sos, x)
    std = x.std()
    return x * (rms / std) if std > 0 else x


def _extraneous_forces(vehicle, t, speed_mps, fs, levels, rng, g, travel_m=None):
    """Forces (n_force, N) [N] at times `t` [s]; see :data:`DEFAULT_FORCE_LEVELS`.

    The tyre harmonics turn at ``speed_mps / (2 pi R)`` (constant speed) or, when
    `travel_m` (distance rolled at `t` [m]) is given, follow the wheel angle ``travel_m / R``.
    """
    lev = dict(DEFAULT_FORCE_LEVELS)
    if levels:
        unknown = set(levels) - set(lev)
        if unknown:
            raise ValueError(f"unknown force_levels keys: {sorted(unknown)}")
        lev.update(levels)
    z_static = static_deflection(vehicle, g)
    out = np.zeros((len(vehicle.force_inputs), t.size))
    radius = float(lev["tyre_rolling_radius_m"])
    f_rot = speed_mps / (2 * np.pi * radius) if travel_m is None else None
    for j, name in enumerate(vehicle.force_inputs):
        if name == "f_ed":
            weight = vehicle.M[0, 0] * g
            out[j] = _band_noise(rng, t.size, fs, tuple(lev["engine_band_hz"]),
                                 float(lev["engine_rms_fraction"]) * weight)
        else:
            tyre = "front_tyre" if name == "f_wf" else ("rear_tyre" if name == "f_wr"
                                                        else "tyre")
            el = {e.name: e for e in vehicle.elements}[tyre]
            load = -el.k * float(el.b_dof @ z_static)       # compression force [N]
            f = np.zeros(t.size)
            for order, frac in enumerate(lev["tyre_harmonic_fractions"], start=1):
                phase = rng.uniform(0, 2 * np.pi)
                arg = (2 * np.pi * order * f_rot * t if travel_m is None
                       else order * travel_m / radius)
                f += float(frac) * load * np.sin(arg + phase)
            f += _band_noise(rng, t.size, fs, (None, float(lev["tyre_noise_cutoff_hz"])),
                             float(lev["tyre_noise_fraction"]) * load)
            out[j] = f
    return out, lev


def extraneous_forces(vehicle, time_s, travel_m, rate_hz, rng, *, levels=None, g=9.81):
    """Engine and tyre non-uniformity forces of `vehicle` (A11) on a uniform time grid.

    Parameters
    ----------
    vehicle : LinearVehicle
    time_s : ndarray, shape (N,)
        Uniform times [s] at `rate_hz`.
    travel_m : ndarray, shape (N,)
        Distance the wheels have rolled at each time [m]: the tyre harmonics follow the wheel
        angle ``travel_m / R`` (a stop stops them).
    rate_hz : float
        Sampling rate of `time_s` [Hz] (band limits of the noise).
    rng : numpy.random.Generator
    levels : dict, optional
        Overrides of :data:`DEFAULT_FORCE_LEVELS`.
    g : float
        Gravity [m/s^2] for the static loads.

    Returns
    -------
    forces : ndarray, shape (n_force, N)
        [N], rows in ``vehicle.force_inputs`` order.
    levels : dict
        The levels used.
    """
    return _extraneous_forces(vehicle, np.asarray(time_s, float), None, float(rate_hz), levels,
                              rng, g, travel_m=np.asarray(travel_m, float))


# --------------------------------------------------------------------------------------
# simulation
# --------------------------------------------------------------------------------------

ANTIALIAS_ORDER = 8
ANTIALIAS_CUTOFF_FRACTION = 0.4     # of the output sampling rate (0.8 of Nyquist)
#: ``antialias`` modes of :func:`simulate` and :func:`simulate_drive`, default first
ANTIALIAS_MODES = ("zero_phase", "causal", "none")


def _check_stations(distance_m, elevation_m):
    """1-D, equal length, >= 2 samples, finite, strictly increasing distances."""
    x = np.asarray(distance_m, dtype=float)
    zr = np.asarray(elevation_m, dtype=float)
    if x.ndim != 1 or zr.ndim != 1 or x.size != zr.size:
        raise ValueError("distance_m and elevation_m must be 1-D arrays of equal length")
    if x.size < 2:
        raise ValueError("the road profile needs at least 2 samples")
    if not np.all(np.isfinite(x)):
        raise ValueError("distance_m contains NaN or inf")
    if not np.all(np.isfinite(zr)):
        raise ValueError("elevation_m contains NaN or inf")
    if np.any(np.diff(x) <= 0):
        raise ValueError("distance_m must be strictly increasing (monotonic)")
    return x, zr


def _check_profile(distance_m, elevation_m):
    """:func:`_check_stations` plus uniform spacing; returns x, zr, dx [m]."""
    x, zr = _check_stations(distance_m, elevation_m)
    dx = (x[-1] - x[0]) / (x.size - 1)
    if np.max(np.abs(np.diff(x) - dx)) > 1e-6 * dx:
        raise ValueError("distance_m must be uniformly spaced (output rate = speed / spacing)")
    return x, zr, dx


def antialias_mode(antialias) -> str:
    """``True`` -> ``"zero_phase"``, ``False``/``None`` -> ``"none"``, else one of
    :data:`ANTIALIAS_MODES` (``ValueError`` otherwise)."""
    if antialias is True:
        return "zero_phase"
    if antialias is False or antialias is None:
        return "none"
    if isinstance(antialias, str) and antialias in ANTIALIAS_MODES:
        return antialias
    raise ValueError(f"antialias must be True, False or one of {ANTIALIAS_MODES}, "
                     f"got {antialias!r}")


def _decimation(internal_rate_hz, fs_out):
    """Internal steps per output sample m and the internal rate m fs_out [Hz] (>= request)."""
    req = 2000.0 if internal_rate_hz is None else float(internal_rate_hz)
    if not math.isfinite(req) or req < 1000.0:
        raise ValueError(f"internal_rate_hz must be >= 1000 Hz, got {internal_rate_hz}")
    m = max(1, int(math.ceil(req / fs_out - 1e-9)))
    return m, m * fs_out


def _upsample_linear(y, m):
    """Linear interpolation of `y` at m points per interval (m (len(y) - 1) + 1 points)."""
    frac = np.arange(m) / m
    out = np.empty((y.size - 1) * m + 1)
    out[:-1] = (y[:-1, None] + np.diff(y)[:, None] * frac[None, :]).ravel()
    out[-1] = y[-1]
    return out


@functools.lru_cache(maxsize=64)
def _antialias_sos(fs_int, fs_out):
    fc = ANTIALIAS_CUTOFF_FRACTION * fs_out
    return scipy.signal.butter(ANTIALIAS_ORDER, fc, fs=fs_int, output="sos"), fc


def _respond(vehicle, u, m, fs_out, antialias, hold, cols, u0):
    """Logged response to the inputs `u` at the internal rate ``m fs_out``.

    Anti-alias filter on the inputs (identical to filtering every output of the LTI
    system), exact recursion, every m-th sample, then absolute displacements.

    Parameters
    ----------
    u : ndarray, shape (nu, nblk m + 1)
        Road inputs as deviations from `u0` [m], then (if present) forces [N].
    cols : range or None
        Input columns of the model that `u` holds (None: all).
    u0 : float
        Road elevation of the starting static equilibrium [m].

    Returns
    -------
    y : ndarray, shape (2 n_dof, nblk + 1)
        Displacements [m, rad] and accelerations [m/s^2, rad/s^2].
    fc, gd : float or None
        Filter cutoff [Hz] and low-frequency group delay of the causal filter [s]
        (``1 / sin(pi / 2N) / (2 pi fc)`` = 5.13 / (2 pi fc) for N = 8).
    """
    nr = len(vehicle.road_inputs)
    fs_int = m * fs_out
    h = 1.0 / fs_int
    fc, gd = None, None
    if antialias != "none":
        sos, fc = _antialias_sos(fs_int, fs_out)
        if antialias == "causal":
            u_f = scipy.signal.sosfilt(sos, u, axis=1)
        else:
            u_f = scipy.signal.sosfiltfilt(sos, u, axis=1)
        gd = 1.0 / math.sin(math.pi / (2 * ANTIALIAS_ORDER)) / (2 * math.pi * fc)
    else:
        u_f = u
    disc = _discretise(vehicle, h, hold)
    y = _run_modal(disc, u_f, m, cols)
    nd = vehicle.n_dof
    if np.any(disc.Dv):
        # road velocity feedthrough (tyre damping only): slope of the filtered input
        du = np.gradient(u_f[:nr], h, axis=1)[:, ::m]
        y = y + disc.Dv @ du
    # back to absolute displacements: static equilibrium on the road at u0 is z = K^-1 K_road u0
    z_eq = np.linalg.solve(vehicle.K, vehicle.K_road @ np.full(nr, u0))
    y[:nd] += z_eq[:, None]
    return y, fc, gd


def _log_channels(vehicle, out, units, long_names, road, y, forces):
    """Add the road (`road`, absolute [m]), DOF (`y`) and force (`forces` [N] or None)
    channels, all at the log samples, to `out`, `units`, `long_names` (in place)."""
    n_out = y.shape[1]
    nd = vehicle.n_dof
    for j, name in enumerate(vehicle.road_inputs):
        key = ROAD_CHANNEL_NAMES[name]
        out[key] = road[j]
        units[key], long_names[key] = "m", f"road elevation under wheel {name}"
    W = channel_weights(vehicle, [accel_key(d) for d in vehicle.dofs])
    acc = W @ y[nd:2 * nd]
    for i, d in enumerate(vehicle.dofs):
        kd, ka = disp_key(d), accel_key(d)
        out[kd], out[ka] = y[i], acc[i]
        units[kd] = "rad" if d == "theta" else "m"
        units[ka] = "rad/s^2" if d == "theta" else "m/s^2"
        long_names[kd] = "displacement: " + DOF_LONG_NAMES[d]
        long_names[ka] = "acceleration: " + DOF_LONG_NAMES[d]
        if vehicle.sensors.get(ka):
            long_names[ka] += f", at the accelerometer {vehicle.sensors[ka]:g} m ahead of the c.o.g."

    for j, name in enumerate(vehicle.force_inputs):
        key = FORCE_CHANNEL_NAMES[name]
        out[key] = forces[j] if forces is not None else np.zeros(n_out)
        units[key], long_names[key] = "N", f"extraneous force {name}"


def _antialias_attrs(antialias, fc, gd):
    """Filter attrs; the group delay is the delay the logged channels carry [s]."""
    return {"antialias": antialias, "antialias_order": ANTIALIAS_ORDER if fc else 0,
            "antialias_cutoff_hz": fc,
            "antialias_group_delay_s": gd if antialias == "causal" else 0.0}


def simulate(distance_m, elevation_m, speed_kmh, vehicle, *, internal_rate_hz=None,
             antialias="zero_phase", extraneous_forces=False, force_levels=None, seed=None,
             hold="foh"):
    """Drive `vehicle` over a road profile at constant speed and log its response like a
    data logger: exact fine-step simulation, anti-alias low-pass, sampling at the road spacing.

    One function because the exact discretisation, the internal-rate integration, the anti-
    alias filter and the outputs share the state-space matrices.

    Parameters
    ----------
    distance_m : array_like, shape (N,)
        Uniformly spaced, strictly increasing distances of the profile [m]; the outputs are
        sampled when the front axle is at these distances, rate ``speed / dx`` [Hz]
        (22.2 Hz at 20 km/h and dx = 0.25 m).
    elevation_m : array_like, shape (N,)
        Road elevation [m]. Between samples the road is linear (first-order hold). The rear
        wheel meets the profile one wheelbase later (input at ``x - wheelbase``); before the
        start the road is at its first value: the vehicle starts at rest, in static
        equilibrium, on a flat lead-in at ``elevation_m[0]``.
    speed_kmh : float
        Constant speed [km/h], > 0. For a varying speed see :func:`simulate_drive`.
    vehicle : LinearVehicle
    internal_rate_hz : float, optional
        Requested internal integration rate [Hz], >= 1000 (default 2000). Rounded up to an
        integer multiple ``m`` of the output rate; the rate used is in ``attrs``.
    antialias : {"zero_phase", "causal", "none"} or bool
        8th-order Butterworth low-pass at 0.4 x the output rate, applied at the internal rate
        before sampling. ``"zero_phase"`` (default; also ``True``): the filter forwards and
        backwards, i.e. ideal, delay-free sampling as by a fast logger resampled offline
        (squared magnitude, small end effects). ``"causal"``: the filter once, like a
        logger's analogue filter; it delays the band by about ``5.13 / (2 pi fc)`` at low
        frequency (0.092 s, two output samples, at 20 km/h / 0.25 m). ``"none"`` (also
        ``False``): plain sampling (aliased). Filtering the inputs is, for a linear
        time-invariant system, identical to filtering every output.
    extraneous_forces : bool
        Add engine/driveline force f_ed and tyre non-uniformity forces f_wf, f_wr (A11); see
        :data:`DEFAULT_FORCE_LEVELS`. Default off (deterministic, zero forcing).
    force_levels : dict, optional
        Overrides of :data:`DEFAULT_FORCE_LEVELS`.
    seed : int, optional
        Seed of the ``numpy.random.Generator`` for the forces.
    hold : {"foh", "zoh"}
        Input hold of the exact discretisation ``expm`` of the augmented matrix: ``"foh"``
        (default) is exact for the piecewise-linear road when its knots fall on the internal
        grid (always for the front wheel; for the rear wheel when the wheelbase is a multiple
        of dx/m, e.g. 5.5 m at dx = 0.25 m); ``"zoh"`` is first-order accurate.

    Returns
    -------
    dict
        ``time_s`` [s], ``distance_m`` [m] (front axle position), ``road_front_m``,
        ``road_rear_m`` [m] (true, unfiltered road under each wheel; QC: ``road_m``), for each
        DOF ``disp_<name>_m`` and ``accel_<name>_mps2`` (pitch: ``_rad`` / ``_radps2``; names
        from :data:`CHANNEL_NAMES`, e.g. ``accel_sprung_mps2``, ``accel_front_axle_mps2``,
        ``accel_torso_mps2``), the forces ``force_engine_n``, ``force_tyre_front_n``,
        ``force_tyre_rear_n`` [N] (zeros when off), and ``attrs`` (dict: rates [Hz], filter,
        hold, ``units``, ``long_names``...). ``attrs["antialias_group_delay_s"]`` is the
        delay the logged channels carry against the road [s]: ``5.13 / (2 pi fc)`` for
        ``"causal"``, 0 for ``"zero_phase"`` and ``"none"``. Displacements are absolute
        (static equilibrium on the road at zero elevation is 0); accelerations come from the
        output equation ``y = C x + D u``, not from differencing. Channels go through the
        anti-alias filter; the road and force channels do not.
    """
    if not isinstance(vehicle, LinearVehicle):
        raise ValueError("vehicle must be a LinearVehicle (assemble_lpp / assemble_quarter_car)")
    try:
        speed_kmh = float(speed_kmh)
    except (TypeError, ValueError):
        raise ValueError(f"speed_kmh must be a number, got {speed_kmh!r}")
    if not math.isfinite(speed_kmh) or speed_kmh <= 0:
        raise ValueError(f"speed_kmh must be finite and > 0, got {speed_kmh}")
    x, zr, dx = _check_profile(distance_m, elevation_m)
    antialias = antialias_mode(antialias)
    v = speed_kmh / 3.6
    fs_out = v / dx
    m, fs_int = _decimation(internal_rate_hz, fs_out)
    h = 1.0 / fs_int
    g = 9.81
    n_out = x.size
    n_int = (n_out - 1) * m + 1
    u0 = zr[0]
    nr = len(vehicle.road_inputs)
    # road under each wheel on the internal grid, as deviation from zr[0] (start equilibrium)
    u_road = np.empty((nr, n_int))
    u_road[0] = _upsample_linear(zr - u0, m)           # front: knots on the grid
    for j in range(1, nr):
        shift = vehicle.road_offsets_m[j] * m / dx     # wheel offset in internal steps
        if abs(shift - round(shift)) < 1e-9:           # on the grid: a plain delay
            q = int(round(shift))
            u_road[j, :q] = 0.0
            u_road[j, q:] = u_road[0, :n_int - q]
        else:
            pos = x[0] + (dx / m) * np.arange(n_int) - vehicle.road_offsets_m[j]
            u_road[j] = np.interp(pos, x, zr) - u0     # left of the start: zr[0]
    if extraneous_forces:
        t = np.arange(n_int) * h
        rng = np.random.default_rng(seed)
        forces, lev = _extraneous_forces(vehicle, t, v, fs_int, force_levels, rng, g)
        u = np.vstack([u_road, forces])
        cols = None
    else:                                              # zero forces: skip their columns
        forces, lev = None, None
        u = u_road
        cols = range(nr)
    y, fc, gd = _respond(vehicle, u, m, fs_out, antialias, hold, cols, u0)

    out = {"time_s": (x - x[0]) / v, "distance_m": x.copy()}
    units, long_names = {"time_s": "s", "distance_m": "m"}, {
        "time_s": "time since start", "distance_m": "front axle position along the road"}
    _log_channels(vehicle, out, units, long_names, u_road[:, ::m] + u0, y,
                  forces[:, ::m] if forces is not None else None)
    out["attrs"] = {
        "vehicle": vehicle.name, "dofs": tuple(vehicle.dofs), "speed_kmh": speed_kmh,
        "speed_mps": v, "road_spacing_m": dx, "output_rate_hz": fs_out,
        "internal_rate_hz": fs_int, "decimation": m, "hold": hold,
        **_antialias_attrs(antialias, fc, gd),
        "wheelbase_m": vehicle.wheelbase_m, "payload_kg": vehicle.payload_kg,
        "extraneous_forces": bool(extraneous_forces), "force_levels": lev, "seed": seed,
        "units": units, "long_names": long_names,
    }
    return out


def _check_speed_profile(speed_kmh, n):
    """Speeds [km/h] at the n stations: a scalar is repeated; all finite and > 0."""
    try:
        s = np.asarray(speed_kmh, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"speed_kmh must be a number or an array of numbers, got {speed_kmh!r}")
    if s.ndim == 0:
        s = np.full(n, float(s))
    elif s.shape != (n,):
        raise ValueError(f"speed_kmh must be a scalar or have one value per station of "
                         f"distance_m ({n}), got shape {s.shape}")
    bad = ~(np.isfinite(s) & (s > 0))                  # NaN is bad too
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"speed_kmh must be finite and > 0 at every station: first bad "
                         f"value {float(s[i])!r} at index {i}")
    return s


def _station_times(x, v):
    """Time at which the front axle reaches each station [s], v [m/s] linear in distance
    between stations: exactly ``int dx / v = dx ln(v1 / v0) / (v1 - v0)`` per interval."""
    q = np.diff(v) / v[:-1]
    small = np.abs(q) < 1e-6
    # ln(1 + q) / q, by its series near q = 0 (error < q^3 / 4)
    f = np.where(small, 1.0 - q / 2 + q * q / 3, np.log1p(q) / np.where(small, 1.0, q))
    return np.concatenate([[0.0], np.cumsum(np.diff(x) * f / v[:-1])])


def _position_at(t, x, v, t_st):
    """Front-axle position [m] and speed [m/s] at times `t` [s], inverting
    :func:`_station_times`: with ``dv/dx = a`` in an interval, ``dx/dt = v0 + a s`` gives
    ``s = v0 (e^(a tau) - 1) / a`` and ``v = v0 e^(a tau)``, tau the time since the station."""
    i = np.clip(np.searchsorted(t_st, t, side="right") - 1, 0, x.size - 2)
    tau = t - t_st[i]
    at = (v[i + 1] - v[i]) / (x[i + 1] - x[i]) * tau
    small = np.abs(at) < 1e-8
    # expm1(a tau) / (a tau), by its series near 0 (error < (a tau)^2 / 6)
    g = np.where(small, 1.0 + at / 2, np.expm1(at) / np.where(small, 1.0, at))
    pos = np.minimum(x[i] + v[i] * tau * g, x[i + 1])   # clip rounding past the station
    return pos, v[i] * np.exp(at)


def simulate_drive(distance_m, elevation_m, vehicle, speed_kmh, *, log_rate_hz=200.0,
                   internal_rate_hz=2000.0, antialias="zero_phase", extraneous_forces=False,
                   force_levels=None, seed=None):
    """Drive `vehicle` over a road at varying speed and log its response in time, as a
    GPS + IMU logger records it.

    One function because as simulate, in time at varying speed: the same matrices, one pass.

    In time the truck is time-invariant; speed enters only through the front axle's position
    x(t). The time to reach a station is ``t(x) = int dx / v(x)`` with v linear in distance
    between stations (exact, closed form per interval, no quadrature). On the internal grid
    ``t_i = i h`` (``h = 1 / (m log_rate_hz)``, m = ceil(internal_rate_hz / log_rate_hz))
    up to the last log instant at or before the front axle reaches the last station, x(t_i)
    is the exact inverse of t(x); the road under wheel j is ``z(x(t_i) - offset_j)``, linear
    between stations (left of the start: ``elevation_m[0]``, on which the vehicle starts at
    rest in static equilibrium, as in :func:`simulate`). The exact modal discretisation of
    :func:`simulate` (first-order hold at step h; x(t) is not linear in t between grid
    points at varying speed, so the hold is then second-order accurate in h rather than
    exact), the anti-alias filter at the internal rate, and sampling every m-th step.

    Parameters
    ----------
    distance_m : array_like, shape (N,)
        Strictly increasing road stations [m] (need not be uniform).
    elevation_m : array_like, shape (N,)
        Road elevation at the stations [m].
    vehicle : LinearVehicle
    speed_kmh : float or array_like, shape (N,)
        Speed at each station [km/h], all finite and > 0 (a stop cannot be represented:
        ``ValueError`` naming the first bad index); linear in distance between stations.
    log_rate_hz : float
        Logging rate [Hz], > 0 (default 200).
    internal_rate_hz : float
        Requested internal rate [Hz], >= 1000 (default 2000), rounded up to a multiple of
        `log_rate_hz`; the rate used is in ``attrs``.
    antialias : {"zero_phase", "causal", "none"} or bool
        As in :func:`simulate`, with the cutoff at 0.4 x `log_rate_hz`: ``"zero_phase"``
        (default, ``True``) no delay; ``"causal"`` delays the band by ``5.13 / (2 pi fc)``
        (0.0102 s at 200 Hz: two log samples at any rate, as fc scales with it); ``"none"``
        (``False``) plain sampling.
    extraneous_forces : bool
        Engine and tyre forces as in :func:`simulate`; the tyre harmonics follow the wheel's
        rotation angle ``x(t) / R`` (order k at ``k v(t) / (2 pi R)`` Hz).
    force_levels : dict, optional
        Overrides of :data:`DEFAULT_FORCE_LEVELS`.
    seed : int, optional
        Seed of the forces' ``numpy.random.Generator``.

    Returns
    -------
    dict
        ``time_s`` [s] (uniform at `log_rate_hz`), ``distance_m`` [m] (front-axle position at
        each log sample), ``speed_kmh`` [km/h] (at each log sample), ``road_front_m``,
        ``road_rear_m`` [m] (true road under each wheel; QC: ``road_m``), every ``disp_*`` /
        ``accel_*`` channel and the force channels as in :func:`simulate`, and ``attrs``
        (``log_rate_hz``, ``internal_rate_hz``, ``decimation``, ``antialias`` and its cutoff
        and group delay, ``wheelbase_m``, ``payload_kg``, ``duration_s``, ``units``,
        ``long_names``...).
    """
    if not isinstance(vehicle, LinearVehicle):
        raise ValueError("vehicle must be a LinearVehicle (assemble_lpp / assemble_quarter_car)")
    x, zr = _check_stations(distance_m, elevation_m)
    v = _check_speed_profile(speed_kmh, x.size) / 3.6          # [m/s] at the stations
    antialias = antialias_mode(antialias)
    try:
        fs_log = float(log_rate_hz)
    except (TypeError, ValueError):
        raise ValueError(f"log_rate_hz must be a number, got {log_rate_hz!r}")
    if not math.isfinite(fs_log) or fs_log <= 0:
        raise ValueError(f"log_rate_hz must be finite and > 0, got {log_rate_hz!r}")
    m, fs_int = _decimation(internal_rate_hz, fs_log)
    h = 1.0 / fs_int
    t_st = _station_times(x, v)
    n_log = int(math.floor(t_st[-1] * fs_log + 1e-9)) + 1
    if n_log < 2:
        raise ValueError(f"the drive lasts {t_st[-1]:.3g} s, less than one log interval")
    t = np.arange((n_log - 1) * m + 1) * h
    pos, vel = _position_at(t, x, v, t_st)
    u0 = zr[0]
    nr = len(vehicle.road_inputs)
    u_road = np.empty((nr, t.size))
    for j, off in enumerate(vehicle.road_offsets_m):
        u_road[j] = np.interp(pos - off, x, zr) - u0           # left of the start: zr[0]
    if extraneous_forces:
        rng = np.random.default_rng(seed)
        forces, lev = _extraneous_forces(vehicle, t, None, fs_int, force_levels, rng, 9.81,
                                         travel_m=pos - x[0])
        u, cols = np.vstack([u_road, forces]), None
    else:                                                      # zero forces: skip them
        forces, lev = None, None
        u, cols = u_road, range(nr)
    y, fc, gd = _respond(vehicle, u, m, fs_log, antialias, "foh", cols, u0)

    out = {"time_s": t[::m], "distance_m": pos[::m], "speed_kmh": vel[::m] * 3.6}
    units = {"time_s": "s", "distance_m": "m", "speed_kmh": "km/h"}
    long_names = {"time_s": "time since start", "distance_m": "front axle position along "
                  "the road", "speed_kmh": "vehicle speed"}
    _log_channels(vehicle, out, units, long_names, u_road[:, ::m] + u0, y,
                  forces[:, ::m] if forces is not None else None)
    out["attrs"] = {
        "vehicle": vehicle.name, "dofs": tuple(vehicle.dofs), "log_rate_hz": fs_log,
        "output_rate_hz": fs_log, "internal_rate_hz": fs_int, "decimation": m, "hold": "foh",
        "speed_profile": "linear in distance between stations, t(x) exact",
        "duration_s": float(t[-1]), **_antialias_attrs(antialias, fc, gd),
        "wheelbase_m": vehicle.wheelbase_m, "payload_kg": vehicle.payload_kg,
        "extraneous_forces": bool(extraneous_forces), "force_levels": lev, "seed": seed,
        "units": units, "long_names": long_names,
    }
    return out


def step_response(vehicle, step_m=0.1, speed_kmh=20.0, duration_s=10.0, rate_hz=1000.0):
    """Response to a road step met by the front wheel at t = 0 and by the rear wheel one
    wheelbase later (Fig. 5). Vehicle at rest in equilibrium before the step.

    Zero-order hold at `rate_hz` is exact for the step; the rear step time
    ``wheelbase / speed`` is rounded up to the grid (``attrs["rear_delay_s"]``).

    Returns
    -------
    dict
        ``time_s`` [s]; ``disp_<name>_m`` (pitch ``_rad``) for every DOF; road inputs
        ``road_front_m``, ``road_rear_m`` (QC: ``road_m``) [m]; suspension deflections
        (extension positive, body point minus axle) ``deflection_front_suspension_m``,
        ``deflection_rear_suspension_m`` (QC: ``deflection_suspension_m``) [m]; ``attrs``.
    """
    speed = float(speed_kmh) / 3.6
    if not math.isfinite(speed) or speed <= 0:
        raise ValueError(f"speed_kmh must be finite and > 0, got {speed_kmh}")
    h = 1.0 / float(rate_hz)
    n = int(round(duration_s / h)) + 1
    t = np.arange(n) * h
    delays = [int(math.ceil(off / speed / h - 1e-9)) for off in vehicle.road_offsets_m]
    u_road = np.zeros((len(delays), n))
    for j, d in enumerate(delays):
        u_road[j, d:] = step_m
    u = np.vstack([u_road, np.zeros((len(vehicle.force_inputs), n))])
    disc = _discretise(vehicle, h, "zoh")
    y = _run_modal(disc, u, 1)
    nd = vehicle.n_dof
    out = {"time_s": t}
    for i, d in enumerate(vehicle.dofs):
        out[disp_key(d)] = y[i]
    for j, name in enumerate(vehicle.road_inputs):
        out[ROAD_CHANNEL_NAMES[name]] = u_road[j]
    for el in vehicle.elements:
        if el.name.endswith("suspension"):
            out[f"deflection_{el.name}_m"] = el.b_dof @ y[:nd]
    out["attrs"] = {"step_m": step_m, "speed_kmh": float(speed_kmh), "rate_hz": float(rate_hz),
                    "rear_delay_s": delays[-1] * h, "hold": "zoh"}
    return out


def nominal_parameters(params: dict, uncertainty: float = 0.10, seed: int = 0) -> dict:
    """The vehicle a user believes in: the parameters off by a data-sheet tolerance.

    A deep copy of `params` in which every mass, inertia, stiffness and damping of the body,
    the axles, their suspensions and tyres (LPP blocks ``body``, ``front_axle``,
    ``rear_axle``, and the same quantities of the ``quarter_car`` block) is multiplied by its
    own factor ``f ~ U[1 - u, 1 + u]``. Used by model-based reconstructions so that data
    simulated with the exact truck are not inverted with the same truck (DESIGN: "no
    inverse crime"); one draw per vehicle instance.

    Not perturbed, on purpose:

    * geometry (axle, seat and engine positions [m]): lengths are measured accurately;
    * gravity [m/s^2]: a physical constant;
    * the seat cushion table and the driver (ISO 5982 masses, stiffnesses, damping): they
      are population-average biodynamic data, not the truck's data sheet, and 52.5 kg on
      an 83 t truck leaves the body and axle channels unchanged; a user of the seat or torso
      channels should perturb them separately.

    Zeros (e.g. the negligible tyre damping) stay zero, so the result passes
    :func:`validate_parameters` and the same model structure (e.g. no road-velocity
    feedthrough) holds.

    Parameters
    ----------
    params : dict
        Vehicle parameters (as :func:`load_parameters` returns them).
    uncertainty : float
        Half-width ``u`` of the relative tolerance, 0 <= u < 0.5 [-] (default 0.10: +-10 %).
    seed : int
        Seed of ``numpy.random.default_rng(numpy.random.SeedSequence(seed))``; the factors
        are drawn in the fixed order listed in the code, so a given seed always gives the
        same vehicle.

    Returns
    -------
    dict
        The perturbed parameters; `params` is not modified. The factor of a key is
        ``nominal[block][key] / params[block][key]`` (1 where the value is 0).

    Raises
    ------
    ValueError
        If `uncertainty` is outside [0, 0.5) or `params` fail :func:`validate_parameters`.
    """
    import copy

    u = float(uncertainty)
    if not (math.isfinite(u) and 0.0 <= u < 0.5):
        raise ValueError(f"uncertainty must be in [0, 0.5), got {uncertainty!r}")
    validate_parameters(params)
    out = copy.deepcopy(params)
    axle = ("unsprung_mass_kg", "suspension_stiffness_npm", "suspension_damping_nspm",
            "tyre_stiffness_npm", "tyre_damping_nspm")
    paths = ([("body", "sprung_mass_kg"), ("body", "pitch_inertia_kgm2")]
             + [(blk, k) for blk in ("front_axle", "rear_axle") for k in axle]
             + [("quarter_car", k) for k in ("sprung_mass_kg",) + axle])
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    factors = rng.uniform(1.0 - u, 1.0 + u, size=len(paths))   # one draw per path, fixed order
    for (blk, key), f in zip(paths, factors):
        if key in out.get(blk, {}):                            # QC damping keys are optional
            out[blk][key] = float(out[blk][key]) * float(f)
    return validate_parameters(out)
