"""The paper's Tables 1-4 as :class:`pandas.DataFrame` objects, and a CSV + Markdown writer.

Ngwangwa et al. (2010): Table 1 (seat cushion, Wei and Griffin), Table 2 (QC and LPP truck,
Hugo), Table 3 (seated driver, ISO 5982), Table 4 (NARX efficiency by inputs and delays).
Tables 1-3 are built from the vehicle parameter dictionary (same structure as
``roadpipe/data/haul_truck.yaml``), so they show the values roadpipe actually simulates with;
Table 4 sets our training records beside the paper's published numbers
(:data:`PAPER_TABLE4`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from roadpipe.physics import vehicle
from roadpipe.io import atomic_path

__all__ = ["PAPER_TABLE4", "CHANNEL_SYMBOLS", "table1", "table2", "table3", "table4",
           "enop", "to_markdown", "write_table"]

#: Acceleration channel -> the paper's symbol.
CHANNEL_SYMBOLS = {
    "accel_sprung_mps2": "z̈s",
    "accel_pitch_radps2": "θ̈",
    "accel_front_axle_mps2": "z̈uf",
    "accel_rear_axle_mps2": "z̈ur",
    "accel_seat_mps2": "z̈0",
    "accel_torso_mps2": "z̈1",
    "accel_head_mps2": "z̈2",
    "accel_upper_body_mps2": "z̈3",
}

#: The paper's Table 4 as published (Ngwangwa et al. 2010, Table 4, transcribed in
#: ../shared/paper/TABLES.md): keyed by (input channels, delays); ENOP "gamma/N", SSE and SSW
#: [%], overall correlation [%], training duration [s]. These are the paper's numbers, not ours.
PAPER_TABLE4: dict[tuple[tuple[str, ...], int], dict] = {
    (("accel_sprung_mps2",), 8):
        {"enop": "60/361", "sse": 11.68, "ssw": 8.37, "corr": 97.76, "duration": 713},
    (("accel_sprung_mps2",), 15):
        {"enop": "116/641", "sse": 11.04, "ssw": 9.52, "corr": 97.52, "duration": 1418},
    (("accel_front_axle_mps2",), 15):
        {"enop": "121/641", "sse": 10.97, "ssw": 11.39, "corr": 97.89, "duration": 1410},
    (("accel_sprung_mps2", "accel_front_axle_mps2"), 15):
        {"enop": "151/941", "sse": 10.50, "ssw": 10.93, "corr": 96.96, "duration": 2735},
    (("accel_sprung_mps2", "accel_front_axle_mps2", "accel_torso_mps2"), 8):
        {"enop": "95/681", "sse": 11.20, "ssw": 10.76, "corr": 97.23, "duration": 1569},
    (("accel_sprung_mps2", "accel_front_axle_mps2", "accel_torso_mps2"), 15):
        {"enop": "163/1241", "sse": 10.37, "ssw": 11.16, "corr": 96.73, "duration": 4655},
}

_MISSING = "–"


# --------------------------------------------------------------------------- Tables 1-3
def _preload_n(params: Mapping) -> float:
    drv = params["driver"]
    return float(drv["seated_fraction"]) * float(drv["standing_mass_kg"]) * float(params["gravity_mps2"])


def table1(params: Mapping) -> pd.DataFrame:
    """Table 1: seat cushion c0, k0 by static pre-load, plus the row used.

    The last row is the driver's pre-load (seated_fraction x standing mass x g =
    0.75 x 70 kg x 9.81 = 52.5 kg x 9.81 = 515 N by default) with k0 and c0 linearly
    interpolated by :func:`roadpipe.physics.vehicle.seat_cushion`.

    Columns: ``pre-load [N]``, ``c0 [N s/m]``, ``k0 [N/m]``, ``source``.
    """
    tab = params["seat_cushion_table"]
    df = pd.DataFrame({
        "pre-load [N]": [float(p) for p in tab["preload_n"]],
        "c0 [N s/m]": [float(c) for c in tab["damping_nspm"]],
        "k0 [N/m]": [float(k) for k in tab["stiffness_npm"]],
        "source": "Wei and Griffin (paper Table 1)",
    })
    k0, c0 = vehicle.seat_cushion(params)
    drv = params["driver"]
    used = {
        "pre-load [N]": _preload_n(params), "c0 [N s/m]": c0, "k0 [N/m]": k0,
        "source": (f"used: {float(drv['seated_fraction']):g} x {float(drv['standing_mass_kg']):g} kg"
                   f" x {float(params['gravity_mps2']):g} m/s^2, linear interpolation"),
    }
    return pd.concat([df, pd.DataFrame([used])], ignore_index=True)


def table2(params: Mapping) -> pd.DataFrame:
    """Table 2: quarter-car (QC) and pitch-plane (LPP) truck parameters (Hugo).

    One row per model; front/rear columns ``_f``/``_r`` (the QC has one axle: its values are in
    the ``_f`` columns, ``_r`` NaN). Masses [kg], inertia [kg m^2], damping [N s/m],
    stiffness [N/m]; tyre damping as configured (the paper: negligible).
    """
    qc, body = params["quarter_car"], params["body"]
    fa, ra = params["front_axle"], params["rear_axle"]
    nan = math.nan
    rows = [
        {"model": "QC", "Ms [kg]": qc["sprung_mass_kg"], "Is [kg m^2]": nan,
         "mu_f [kg]": qc["unsprung_mass_kg"], "mu_r [kg]": nan,
         "cs_f [N s/m]": qc["suspension_damping_nspm"], "cs_r [N s/m]": nan,
         "ks_f [N/m]": qc["suspension_stiffness_npm"], "ks_r [N/m]": nan,
         "kt_f [N/m]": qc["tyre_stiffness_npm"], "kt_r [N/m]": nan,
         "ct_f [N s/m]": qc.get("tyre_damping_nspm", 0.0), "ct_r [N s/m]": nan},
        {"model": "LPP", "Ms [kg]": body["sprung_mass_kg"], "Is [kg m^2]": body["pitch_inertia_kgm2"],
         "mu_f [kg]": fa["unsprung_mass_kg"], "mu_r [kg]": ra["unsprung_mass_kg"],
         "cs_f [N s/m]": fa["suspension_damping_nspm"], "cs_r [N s/m]": ra["suspension_damping_nspm"],
         "ks_f [N/m]": fa["suspension_stiffness_npm"], "ks_r [N/m]": ra["suspension_stiffness_npm"],
         "kt_f [N/m]": fa["tyre_stiffness_npm"], "kt_r [N/m]": ra["tyre_stiffness_npm"],
         "ct_f [N s/m]": fa.get("tyre_damping_nspm", 0.0), "ct_r [N s/m]": ra.get("tyre_damping_nspm", 0.0)},
    ]
    df = pd.DataFrame(rows)
    num = [c for c in df.columns if c != "model"]
    df[num] = df[num].astype(float)
    return df


def table3(params: Mapping) -> pd.DataFrame:
    """Table 3: seated driver masses m_i [kg], damping c_i [N s/m], stiffness k_i [N/m]
    (ISO 5982 via Stein and Múčka); row 0's c0, k0 are the seat cushion's from
    :func:`table1` (interpolated at the driver's pre-load)."""
    drv = params["driver"]
    k0, c0 = vehicle.seat_cushion(params)
    rows = []
    for i, (m, c, k) in enumerate(zip(drv["masses_kg"], drv["damping_nspm"], drv["stiffness_npm"])):
        note = ""
        if i == 0:
            c, k = c0, k0
            note = f"seat cushion (Table 1) at {_preload_n(params):.1f} N pre-load"
        rows.append({"i": i, "m_i [kg]": float(m), "c_i [N s/m]": float(c), "k_i [N/m]": float(k),
                     "note": note})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- Table 4
def enop(gamma: float, n_weights: int) -> str:
    """Effective number of parameters as the paper writes it, ``"gamma/N"`` (gamma rounded)."""
    if gamma is None or not np.isfinite(float(gamma)):
        return f"{_MISSING}/{int(n_weights)}"
    return f"{int(round(float(gamma)))}/{int(n_weights)}"


def _attrs(record) -> dict:
    return dict(record.attrs) if hasattr(record, "attrs") else dict(record)


def _channels(value) -> list[str]:
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except json.JSONDecodeError:
            value = [value]
    if isinstance(value, str):
        return [value]
    return [str(v) for v in np.atleast_1d(value)]


def table4(records: Iterable, combos: Mapping[str, Mapping]) -> pd.DataFrame:
    """Table 4: network efficiency for input channels and delays, ours beside the paper's.

    Parameters
    ----------
    records : iterable of xarray.Dataset (or mappings of attributes)
        One training record per combo, with attributes ``combo``, ``channels`` (JSON list),
        ``delays``, ``n_weights``, ``gamma`` (effective number of parameters), ``sse_percent``,
        ``ssw_percent``, ``r_train`` (0..1), ``duration_s``, ``epochs``, ``stop_reason``.
    combos : mapping
        The config's ``table4.combos`` (name -> {channels, delays}); fixes the row order.

    Returns
    -------
    pandas.DataFrame
        One row per combo in config order: ``combo``, ``inputs``, ``delays``, then
        ``ENOP γ/N``, ``SSE [%]``, ``SSW [%]``, ``correlation [%]``, ``duration [s]``, each
        followed by its ``... (paper)`` column (NaN/"–" where the paper has no such
        combination), and ``epochs``, ``stop reason``.

    Raises
    ------
    ValueError
        A combo has no record, or a record's channels/delays differ from its combo's.
    """
    by_combo = {}
    for rec in records:
        a = _attrs(rec)
        by_combo[str(a["combo"])] = a
    missing = [c for c in combos if c not in by_combo]
    if missing:
        raise ValueError(f"table4: no training record for combo(s) {', '.join(missing)}")
    rows = []
    for name, spec in combos.items():
        a = by_combo[name]
        chans = _channels(a.get("channels", spec["channels"]))
        delays = int(a.get("delays", spec["delays"]))
        if chans != list(spec["channels"]) or delays != int(spec["delays"]):
            raise ValueError(f"table4: record for {name} has channels {chans}, delays {delays}; "
                             f"config says {list(spec['channels'])}, {spec['delays']}")
        paper = PAPER_TABLE4.get((tuple(chans), delays), {})
        rows.append({
            "combo": name,
            "inputs": ", ".join(CHANNEL_SYMBOLS.get(c, c) for c in chans),
            "delays": delays,
            "ENOP γ/N": enop(a.get("gamma"), a["n_weights"]),
            "ENOP γ/N (paper)": paper.get("enop", _MISSING),
            "SSE": float(a["sse"]),
            "SSE [%] (paper)": paper.get("sse", math.nan),
            "SSE / Σt² [%]": float(a["sse_percent"]),
            "SSW": float(a["ssw"]),
            "SSW [%] (paper)": paper.get("ssw", math.nan),
            "correlation [%]": 100.0 * float(a["r_train"]),
            "correlation [%] (paper)": paper.get("corr", math.nan),
            "duration [s]": float(a["duration_s"]),
            "duration [s] (paper)": paper.get("duration", math.nan),
            "epochs": int(a["epochs"]),
            "stop reason": str(a.get("stop_reason", "")),
        })
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- output
def _cell(value) -> str:
    if value is None:
        return _MISSING
    if isinstance(value, (float, np.floating)):
        if not np.isfinite(value):
            return _MISSING
        if float(value).is_integer() and abs(value) < 1e15:
            return f"{int(value):d}"
        return f"{float(value):.4g}"
    return str(value).replace("|", "\\|")


def to_markdown(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table of ``df`` (NaN shown as "–"), no index."""
    header = "| " + " | ".join(_cell(c) for c in df.columns) + " |"
    sep = "|" + "|".join("---" for _ in df.columns) + "|"
    body = ["| " + " | ".join(_cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([header, sep, *body])


def write_table(df: pd.DataFrame, csv_path, md_path, title: str,
                notes: Sequence[str] | str = ()) -> None:
    """Write ``df`` as CSV and as Markdown (``# title``, the table, then ``notes`` as bullets).

    Both files are written atomically, the targets replaced only when both are complete.
    """
    if isinstance(notes, str):
        notes = [notes]
    md = [f"# {title}", "", to_markdown(df), ""]
    if notes:
        md += [f"- {n}" for n in notes] + [""]
    with atomic_path(csv_path) as csv_tmp, atomic_path(md_path) as md_tmp:
        df.to_csv(csv_tmp, index=False)
        Path(md_tmp).write_text("\n".join(md), encoding="utf-8")
