"""Scoring what ``roadpipe reconstruct`` made of the realism drives against their truth.

The command's own output files are scored (``profile.csv``, ``summary.json`` of each drive), so
the numbers are what a user gets. The truth (:func:`roadpipe.applications.realism.truth_dataset`)
is read here only.

Two registrations of the same profile:

- **at the reported positions** — the profile where the command says it is: the true road at
  the reported distance. A stationing error shows here (a distance scale off by 1 % costs
  band R ~0.6 over 1 km).
- **re-registered** — the profile moved and stretched onto the truth by the best distance scale
  and offset (:func:`register`): what the reconstruction is worth once stationed right.

A drive the command refused, or a metric that cannot be computed, is a failure: it is counted
in every share and percentile as the worst value (``inf`` error, R = 0), never dropped.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import scipy.signal

from roadpipe.physics import assess

#: Distance scales searched by :func:`register` (coarse grid, then a fine one around the best).
SCALE_RANGE = (0.96, 1.04)
#: Largest offset searched [m].
MAX_OFFSET_M = 30.0
#: Shortest finite run of a profile that is scored [m].
MIN_RUN_M = 64.0
#: IRI segment of the per-segment errors [m] (the command is run with ``--segment-m`` this).
SEGMENT_M = 100.0


def finite_runs(z, min_samples: int) -> list[slice]:
    """Slices of the runs of finite values of ``z`` at least ``min_samples`` long."""
    ok = np.isfinite(np.asarray(z, dtype=float))
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
    return [slice(a, b) for a, b in zip(edges[::2], edges[1::2]) if b - a >= min_samples]


def _band(z, dx_m: float, band_m, runs) -> np.ndarray:
    """``z`` band-passed run by run (NaN outside the runs)."""
    out = np.full(np.size(z), np.nan)
    for s in runs:
        out[s] = assess.bandpass(np.asarray(z)[s], dx_m, band_m)
    return out


def _r(a, b) -> float:
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 16 or np.std(a[ok]) == 0 or np.std(b[ok]) == 0:
        return float("nan")
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


def register(x_rep, z_est, road_x, road_z, dx_m: float, band_m=(1.0, 50.0)) -> dict:
    """The distance scale ``k`` and offset ``b`` [m] that put the reported stations on the true
    road best (``x_true = k x_rep + b``), by the band-passed correlation.

    For each ``k`` of a grid over :data:`SCALE_RANGE` (step 0.001, then 0.0001 around the best)
    the band-passed true road is sampled at ``k x_rep`` shifted by every offset within
    :data:`MAX_OFFSET_M` (steps of ``k dx``), cross-correlated with the band-passed estimate
    (FFT), and the best normalised correlation kept.

    Returns
    -------
    dict
        ``scale``, ``offset_m``, ``r_band`` (band R once re-registered).
    """
    x_rep = np.asarray(x_rep, dtype=float)
    runs = finite_runs(z_est, int(MIN_RUN_M / dx_m))
    if not runs:
        return {"scale": float("nan"), "offset_m": float("nan"), "r_band": float("nan")}
    e = np.nan_to_num(_band(z_est, dx_m, band_m, runs))
    valid = np.zeros(e.size, bool)
    for s in runs:
        valid[s] = True
    rx, rz = np.asarray(road_x, float), np.asarray(road_z, float)
    grid = np.arange(rx[0], rx[-1], dx_m)
    zb = assess.bandpass(np.interp(grid, rx, rz), dx_m, band_m)
    lags = int(round(MAX_OFFSET_M / dx_m))

    def best(k):
        xs = k * (x_rep[0] + dx_m * np.arange(-lags, e.size + lags))
        y = np.interp(xs, grid, zb, left=0.0, right=0.0)
        num = scipy.signal.correlate(y, e, mode="valid", method="fft")
        energy = np.convolve(y * y, valid.astype(float)[::-1], mode="valid")
        score = num / np.sqrt(np.maximum(energy, 1e-30) * float(np.sum(e * e)))
        j = int(np.argmax(score))
        return float(score[j]), (j - lags) * k * dx_m

    coarse = np.arange(SCALE_RANGE[0], SCALE_RANGE[1] + 1e-9, 0.001)
    scores = [best(k) for k in coarse]
    k0 = float(coarse[int(np.argmax([s for s, _ in scores]))])
    fine = np.arange(k0 - 0.001, k0 + 0.001 + 1e-9, 0.0001)
    scores = [best(k) for k in fine]
    j = int(np.argmax([s for s, _ in scores]))
    k, b = float(fine[j]), float(scores[j][1])
    truth = np.interp(k * x_rep + b, grid, zb, left=np.nan, right=np.nan)
    est = _band(z_est, dx_m, band_m, runs)
    return {"scale": k, "offset_m": b, "r_band": _r(est, truth)}


def read_output(folder) -> tuple[dict, np.ndarray, np.ndarray] | None:
    """``(summary, distance_m, elevation_m)`` of one drive's command output; None if absent."""
    folder = Path(folder)
    if not (folder / "summary.json").is_file():
        return None
    import pandas as pd

    summary = json.loads((folder / "summary.json").read_text())
    prof = pd.read_csv(folder / "profile.csv", comment="#")
    return summary, prof["distance_m"].to_numpy(float), prof["elevation_m"].to_numpy(float)


def true_iri(road_x, road_z, a_m: float, b_m: float, dx_m: float) -> float:
    """IRI [m/km] of the true road between stations ``a_m`` and ``b_m`` (NaN if too short)."""
    x = np.arange(a_m, b_m + 1e-9, dx_m)
    if x.size * dx_m < 20.0:
        return float("nan")
    return float(assess.iri(np.interp(x, road_x, road_z), dx_m))


def stationing_error(record_distance_m, true_distance_m) -> float:
    """Largest |reported - true| position of the logged rows over the distance travelled [%]."""
    e = np.asarray(record_distance_m, float) - np.asarray(true_distance_m, float)
    travelled = float(true_distance_m[-1] - true_distance_m[0])
    return float(100.0 * np.nanmax(np.abs(e)) / travelled)


def score_drive(output, road_x, road_z, dx_m: float, band_m=(1.0, 50.0),
                assessment: dict | None = None) -> dict:
    """The metrics of one drive's command output (``read_output``; None: refused).

    Keys: ``r_band_reported``, ``r_band_registered``, ``scale``, ``offset_m``, ``iri_est``,
    ``iri_true``, ``iri_error_pct`` (signed), ``class_est``, ``class_true``, ``class_ok``,
    ``iri_low``/``iri_high`` and ``iri_covered`` (NaN without an interval),
    ``segment_errors_pct`` (|error| of every 100 m segment, the true IRI at the reported
    positions; a segment the command left out counts as inf), ``masked_share``,
    ``channels``, ``stationing`` (the method).
    """
    assessment = dict(assessment or {"classify_band_cpm": [0.05, 1.0], "welch_nperseg": 256})
    nan = float("nan")
    if output is None:
        return {"status": "refused", "r_band_reported": 0.0, "r_band_registered": 0.0,
                "scale": nan, "offset_m": nan, "iri_est": nan, "iri_true": nan,
                "iri_error_pct": math.inf, "class_est": "", "class_true": "", "class_ok": False,
                "iri_low": nan, "iri_high": nan, "iri_covered": False,
                "segment_errors_pct": [math.inf], "masked_share": 1.0, "channels": "", "stationing": ""}
    summary, x, z = output
    runs = finite_runs(z, int(MIN_RUN_M / dx_m))
    truth = np.interp(x, road_x, road_z)
    r_rep = _r(_band(z, dx_m, band_m, runs), _band(truth, dx_m, band_m, runs)) if runs else nan
    reg = register(x, z, road_x, road_z, dx_m, band_m)
    finite = np.isfinite(z)
    i_true = true_iri(road_x, road_z, float(x[finite][0]), float(x[finite][-1]), dx_m) if finite.any() else nan
    i_est = float(summary.get("iri_m_per_km") if summary.get("iri_m_per_km") is not None else nan)
    cls_true = assess.classify_profile(truth[finite], dx_m, band_cpm=tuple(assessment["classify_band_cpm"]),
                                       nperseg=int(assessment["welch_nperseg"]))["iso_class"] if finite.sum() > 512 else ""
    interval = summary.get("iri_interval_m_per_km") or {}
    lo, hi = float(interval.get("low", nan) or nan), float(interval.get("high", nan) or nan)
    seg_err = []
    ends = summary.get("segment_end_m") or []
    vals = summary.get("segments_iri_m_per_km") or []
    seg = float(summary.get("segment_m", SEGMENT_M))
    for end, v in zip(ends, vals):
        if end - seg < float(x[0]) - 1e-6:
            continue
        t = true_iri(road_x, road_z, end - seg, end, dx_m)
        seg_err.append(abs(float(v) / t - 1.0) * 100.0 if v is not None and np.isfinite(v) and t > 0 else math.inf)
    err = (i_est / i_true - 1.0) * 100.0 if np.isfinite(i_est) and i_true > 0 else math.inf
    return {"status": "ok", "r_band_reported": r_rep if np.isfinite(r_rep) else 0.0,
            "r_band_registered": reg["r_band"] if np.isfinite(reg["r_band"]) else 0.0,
            "scale": reg["scale"], "offset_m": reg["offset_m"], "iri_est": i_est, "iri_true": i_true,
            "iri_error_pct": err, "class_est": str(summary.get("iso_class", "")), "class_true": cls_true,
            "class_ok": bool(cls_true) and summary.get("iso_class") == cls_true,
            "iri_low": lo, "iri_high": hi,
            "iri_covered": bool(np.isfinite(lo) and lo <= i_true <= hi),
            "segment_errors_pct": seg_err or [math.inf],
            "masked_share": float(1.0 - finite.mean()),
            "channels": " ".join(summary.get("channels") or []),
            "stationing": str((summary.get("source") or {}).get("stationing_info", {}).get("method", "")
                              if isinstance((summary.get("source") or {}).get("stationing_info"), dict) else "")}


def _q(values, q) -> float:
    v = np.asarray(values, dtype=float)
    v = np.where(np.isnan(v), np.inf, v)          # a metric that could not be made is a failure
    if not v.size:
        return float("nan")
    # no interpolation towards a failure (inf): the percentile is a drive's value or inf
    return float(np.quantile(v, q, method="inverted_cdf" if np.isinf(v).any() else "linear"))


def summary_rows(df) -> list[dict]:
    """One row per method over every drive (failures counted as the worst value).

    Columns: drives, refused, band R at the reported positions (median, 10th percentile),
    re-registered (median), IRI |error| (median, 90th percentile), 100 m IRI |error| (median,
    90th percentile, over every segment of every drive), class share, 90 % interval coverage
    (methods with an interval), masked share.
    """
    rows = []
    for route, g in df.groupby("route", sort=False):
        segs = [e for s in g["segment_errors_pct"] for e in json.loads(s)]
        iv = g[np.isfinite(g["iri_low"])]
        rows.append({
            "method": route, "drives": int(len(g)), "refused": int((g["status"] != "ok").sum()),
            "r_band_reported_median": float(np.median(g["r_band_reported"])),
            "r_band_reported_p10": float(np.quantile(g["r_band_reported"], 0.1)),
            "r_band_registered_median": float(np.median(g["r_band_registered"])),
            "iri_abs_error_median_pct": _q(np.abs(g["iri_error_pct"]), 0.5),
            "iri_abs_error_p90_pct": _q(np.abs(g["iri_error_pct"]), 0.9),
            "iri100_abs_error_median_pct": _q(segs, 0.5),
            "iri100_abs_error_p90_pct": _q(segs, 0.9),
            "class_pct": float(100 * g["class_ok"].mean()),
            "interval_coverage_pct": float(100 * iv["iri_covered"].mean()) if len(iv) else float("nan"),
            "masked_pct": float(100 * g["masked_share"].mean()),
        })
    return rows


def kind_rows(df) -> list[dict]:
    """Per method and kind of drive: median band R (reported, re-registered), median and
    worst IRI |error|, refusals."""
    rows = []
    for (route, kind), g in df.groupby(["route", "kind"], sort=False):
        rows.append({"method": route, "kind": kind, "drives": int(len(g)),
                     "refused": int((g["status"] != "ok").sum()),
                     "r_band_reported_median": float(np.median(g["r_band_reported"])),
                     "r_band_registered_median": float(np.median(g["r_band_registered"])),
                     "iri_abs_error_median_pct": _q(np.abs(g["iri_error_pct"]), 0.5),
                     "iri_abs_error_max_pct": _q(np.abs(g["iri_error_pct"]), 1.0)})
    return rows


def worst_rows(df, n: int = 5) -> list[dict]:
    """The ``n`` worst drives of every method, by band R at the reported positions then
    IRI error (a refusal first), with why."""
    rows = []
    for route, g in df.groupby("route", sort=False):
        g = g.assign(_abs=np.abs(g["iri_error_pct"].astype(float)).fillna(np.inf))
        g = g.sort_values(["r_band_reported", "_abs"], ascending=[True, False]).head(n)
        for _, r in g.iterrows():
            rows.append({"method": route, "drive": r["drive"], "kind": r["kind"],
                         "iso_class": r["iso_class"], "r_band_reported": r["r_band_reported"],
                         "r_band_registered": r["r_band_registered"],
                         "iri_error_pct": r["iri_error_pct"], "note": r["error"] or ""})
    return rows


def stationing_rows(df) -> list[dict]:
    """Stationing error (largest |reported - true| over the distance travelled) by how the
    record was stationed: drives, median, 90th percentile, share within 0.2 %."""
    rows = []
    d = df.drop_duplicates("drive")
    for how, g in d.groupby("has_gps"):
        e = g["stationing_error_pct"].to_numpy(float)
        rows.append({"records": "with lat/lon fixes" if how else "speed only", "drives": int(len(g)),
                     "error_median_pct": _q(e, 0.5), "error_p90_pct": _q(e, 0.9),
                     "within_0.2pct_share": float(np.mean(np.nan_to_num(e, nan=np.inf) <= 0.2))})
    return rows


def _cell(v) -> str:
    if isinstance(v, float):
        if math.isinf(v):
            return "inf"
        if math.isnan(v):
            return "-"
        return f"{v:.3g}"
    return str(v)


def markdown(rows: list[dict]) -> str:
    """A list of rows as a Markdown table."""
    if not rows:
        return "(none)\n"
    keys = list(rows[0])
    out = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    out += ["| " + " | ".join(_cell(r[k]) for k in keys) + " |" for r in rows]
    return "\n".join(out) + "\n"


def figures(df, width_in: float = 7.0) -> dict:
    """``{"r": Figure, "iri": Figure}``: band R at the reported positions and re-registered per
    method (every drive a dot), and the IRI |error| per kind of drive for each method."""
    from matplotlib.figure import Figure

    routes = list(dict.fromkeys(df["route"]))
    fig_r = Figure(figsize=(width_in, 3.2), layout="constrained")
    ax = fig_r.subplots()
    for i, route in enumerate(routes):
        g = df[df["route"] == route]
        jitter = np.linspace(-0.12, 0.12, len(g)) if len(g) > 1 else np.zeros(1)
        ax.plot(i - 0.18 + jitter, g["r_band_reported"], "o", ms=3, color="tab:red",
                label="at the reported positions" if i == 0 else None)
        ax.plot(i + 0.18 + jitter, g["r_band_registered"], "o", ms=3, color="tab:blue",
                label="re-registered" if i == 0 else None)
    ax.set_xticks(range(len(routes)), routes, fontsize="small")
    ax.set_ylabel("band R (1-50 m)")
    ax.set_ylim(-0.1, 1.02)
    ax.axhline(0.95, color="0.5", lw=0.6, ls="--")
    ax.legend(fontsize="x-small", loc="lower left")
    ax.set_title("Realism drives: band R per drive (refused = 0)", fontsize="small")
    kinds = list(dict.fromkeys(df["kind"]))
    fig_i = Figure(figsize=(width_in, 3.4), layout="constrained")
    ax = fig_i.subplots()
    w = 0.8 / max(len(routes), 1)
    for i, route in enumerate(routes):
        med = []
        for k in kinds:
            g = df[(df["route"] == route) & (df["kind"] == k)]
            med.append(_q(np.abs(g["iri_error_pct"]), 0.5))
        med = np.minimum(np.asarray(med, float), 100.0)
        ax.bar(np.arange(len(kinds)) + (i - (len(routes) - 1) / 2) * w, med, width=w, label=route)
    ax.set_xticks(range(len(kinds)), kinds, rotation=30, ha="right", fontsize="small")
    ax.set_ylabel("median |IRI error| [%] (capped at 100)")
    ax.legend(fontsize="x-small", ncol=3)
    ax.set_title("Realism drives: IRI error by the assumption broken", fontsize="small")
    return {"r": fig_r, "iri": fig_i}
