"""results/REPORT.md: the paper's reported numbers beside ours, under each protocol.

Every number of ours is computed here from the assessment datasets; the paper's numbers are
the ones quoted in its text and tables (Ngwangwa et al. 2010; :data:`PAPER`) and are
marked as such. Each comparison ends with a sentence generated from the numbers, so the
sentence cannot drift from the table above it.
"""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from roadpipe.reconstruction import methods
from roadpipe.estimators.select import selection_for

#: The paper's headline numbers (Ngwangwa et al. 2010, Section 5), as quoted in its text.
PAPER = {
    "modes_hz": {"bounce": 0.95, "pitch": 1.4, "front axle hop": 4.1},
    "classes": {"r_pct": 98.1, "error_pct": 10.0, "error_max_pct": 11.0,
                "iri_m_per_km": {"A": 2.5, "C": 10.0, "D": 19.9, "F": 79.8}},
    "pothole": "located between 50 and 52 m at all speeds (0.2 m shift)",
    "damage": {"r_pct_min": 96.0, "error_pct_max": 20.0, "iri_dam3": 2.36, "iri_dam4": 2.41},
    "noise": "error grows with the noise-to-signal ratio 0-0.5; keep it below 0.2",
    "payload": {"error_pct": 20.0, "r_pct_min": 94.0, "iri_m_per_km": 22.66},
}

#: Each method's one-line description and the honest ones (what a user can run on measured
#: data with what roadpipe trains: no true profile, no knowledge beyond the nominal vehicle),
#: from the registry of methods.
PROTOCOL_NOTE = {m.name: m.label for m in methods.REGISTRY}
HONEST = methods.HONEST


def _fmt(v, digits=1):
    if isinstance(v, float) and np.isinf(v):
        return "inf"                       # a failure counted as the worst value
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f"{v:.{digits}f}"


def _md_table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _iri_true(sub) -> np.ndarray:
    """True IRI over the span the estimate covers (whole road for older assessments)."""
    if "iri_true_span_m_per_km" in sub:
        return sub["iri_true_span_m_per_km"].values
    return sub["iri_true_m_per_km"].values


def _failed_mean(values, failure: float) -> float:
    """Mean of ``values`` with a NaN (a refused drive, a metric that could not be made)
    counted as ``failure`` (0 for R, inf for an error), not dropped."""
    v = np.asarray(values, float)
    return float(np.mean(np.where(np.isnan(v), failure, v))) if v.size else float("nan")


def protocol_summary(ds: xr.Dataset, mask=None) -> dict:
    """Mean R [%], error [%] (raw and band), IRI error, class hit rate, per protocol.

    Uses :func:`selection_for` per protocol; ``mask`` selects records (boolean array). A
    drive without a metric counts as a failure (R 0, error inf; ``failed`` counts them).
    """
    out = {}
    mask = np.ones(ds.sizes["record"], bool) if mask is None else np.asarray(mask)
    for p in ds["protocol"].values.tolist():
        sub = ds.sel(protocol=p, selection=selection_for(p)).isel(record=np.flatnonzero(mask))
        iri_true = _iri_true(sub)
        iri_err = np.abs(sub["iri_est_m_per_km"].values - iri_true)
        hit = (sub["class_est"].values == sub["class_true"].values)
        out[p] = {
            "r_raw_pct": 100 * _failed_mean(sub["r_raw"].values, 0.0),
            "r_band_pct": 100 * _failed_mean(sub["r_band"].values, 0.0),
            "error_raw_pct": _failed_mean(sub["error_raw_pct"].values, np.inf),
            "error_band_pct": _failed_mean(sub["error_band_pct"].values, np.inf),
            "iri_true": float(np.nanmean(iri_true)),
            "iri_est": _failed_mean(sub["iri_est_m_per_km"].values, np.nan),
            "iri_abs_err": _failed_mean(iri_err, np.inf),
            "class_hit_pct": 100 * float(np.mean(hit)),
            "selection": selection_for(p),
            "n": int(mask.sum()),
            "failed": int(np.isnan(sub["r_band"].values).sum()),
        }
    return out


def _summary_table(summary: dict) -> str:
    rows = []
    for p, s in summary.items():
        rows.append([PROTOCOL_NOTE.get(p, p), _fmt(s["r_raw_pct"]), _fmt(s["r_band_pct"]),
                     _fmt(s["error_raw_pct"]), _fmt(s["error_band_pct"]), _fmt(s["iri_true"], 2),
                     _fmt(s["iri_est"], 2), _fmt(s["class_hit_pct"], 0), s["n"]])
    return _md_table(["protocol", "R raw %", "R band %", "error raw %", "error band %",
                      "IRI true", "IRI est", "class hit %", "drives"], rows)


def _sentence_r(summary, paper=None):
    """Our R and error per protocol, after the paper's result quoted as written.

    ``paper`` is the paper's wording (e.g. "R = 98.1 % and error ≈ 10 %"; "> 96 %" stays
    "> 96 %", never a made-up "= 96.0 %"), or None where the caller has quoted it already.
    """
    parts = []
    for p, s in summary.items():
        parts.append(f"`{p}` reaches R = {_fmt(s['r_raw_pct'])} % and error {_fmt(s['error_raw_pct'])} %")
    ol = summary.get("open_loop")
    honest = [dict(s, name=p) for p, s in summary.items() if p in HONEST]
    text = (f"The paper reports {paper}; here " if paper else "Here ") + "; ".join(parts) + "."
    if ol is not None and honest:
        best = max(honest, key=lambda s: s["r_raw_pct"])
        text += (f" Only `open_loop`, which is fed the true profile, comes near the paper; "
                 f"without it the best protocol (`{best['name']}`) reaches R = {_fmt(best['r_raw_pct'])} % "
                 f"({_fmt(best['r_band_pct'])} % in the observable band)."
                 if ol["r_raw_pct"] - best["r_raw_pct"] > 5 else
                 f" The best protocol without the true profile, `{best['name']}`, comes within 5 points "
                 f"of `open_loop` (R = {_fmt(best['r_raw_pct'])} %).")
    return text


def comparison_rows(ds: xr.Dataset) -> list[dict]:
    """One row per protocol: the method-comparison metrics (R, error, IRI, class, pothole, time)
    for one scenario."""
    summary = protocol_summary(ds)
    rows = []
    for p, sm in summary.items():
        sub = ds.sel(protocol=p, selection=selection_for(p))
        pothole = np.abs(sub["pothole_error_m"].values)
        seconds = float(ds["seconds_per_record"].sel(protocol=p)) if "seconds_per_record" in ds else np.nan
        rows.append({
            "protocol": p,
            "selection": sm["selection"],
            "r_raw_pct": sm["r_raw_pct"], "r_band_pct": sm["r_band_pct"],
            "error_raw_pct": sm["error_raw_pct"], "error_band_pct": sm["error_band_pct"],
            "iri_abs_error_m_per_km": sm["iri_abs_err"], "class_hit_pct": sm["class_hit_pct"],
            "pothole_abs_error_m": float(np.nanmean(pothole)) if np.isfinite(pothole).any() else np.nan,
            "seconds_per_512m": seconds,
            "drives": sm["n"],
        })
    return rows


def comparison_markdown(rows: list[dict]) -> str:
    header = ["protocol", "R raw %", "R band %", "error band %", "IRI abs err m/km", "class hit %",
              "pothole abs err m", "s per drive"]
    body = [[PROTOCOL_NOTE.get(r["protocol"], r["protocol"]), _fmt(r["r_raw_pct"]), _fmt(r["r_band_pct"]),
             _fmt(r["error_band_pct"]), _fmt(r["iri_abs_error_m_per_km"], 2), _fmt(r["class_hit_pct"], 0),
             _fmt(r["pothole_abs_error_m"], 2), _fmt(r["seconds_per_512m"], 3)] for r in rows]
    return _md_table(header, body)


def recommendation(all_rows: dict) -> str:
    """Which honest method to pick, from the comparison rows of every scenario."""
    def best(rows, key, honest=HONEST, reverse=True):
        cand = [r for r in rows if r["protocol"] in honest and np.isfinite(r[key])]
        if not cand:
            return None
        return sorted(cand, key=lambda r: r[key], reverse=reverse)[0]

    parts = []
    for scenario, rows in all_rows.items():
        b = best(rows, "r_band_pct")
        i = best(rows, "iri_abs_error_m_per_km", reverse=False)
        if b is None:
            continue
        text = f"{scenario}: best band R `{b['protocol']}` ({_fmt(b['r_band_pct'])} %)"
        if i is not None:
            text += f", smallest IRI error `{i['protocol']}` ({_fmt(i['iri_abs_error_m_per_km'], 2)} m/km)"
        parts.append(text)
    return "; ".join(parts) + "."


def selection_accuracy(ds: xr.Dataset) -> dict:
    """Share of drives [%] where each selection picked the network of the road's true class."""
    out = {}
    for p in ds["protocol"].values.tolist():
        if not set(ds["network"].sel(protocol=p).values.ravel()) <= set("ABCDEFGH"):
            continue  # one model for all roads (kalman): nothing was chosen
        for s in ds["selection"].values.tolist():
            chosen = ds["network"].sel(protocol=p, selection=s).values
            out[(p, s)] = 100 * float(np.mean(chosen == ds["iso_class"].values))
    return out


def build_report(assessments: dict, table4_md: str, modes: xr.Dataset) -> str:
    """The Markdown text of REPORT.md.

    One function because REPORT.md's sections in their order; each section's numbers come from
    a function of its own.
    """
    lines = [
        "# roadpipe — the paper's numbers beside ours",
        "",
        "Generated by the workflow (`rule report_md`) from `results/assessments/*.nc`; every number",
        "of ours below was computed by that run. The paper's numbers are those quoted in its text.",
        "",
        "Protocols: **`open_loop`** is the paper's: the TRUE road profile is fed into the network's",
        "feedback taps, so it is one-step-ahead prediction of a known signal and is not available",
        "on measured data; it is reported with the paper's *oracle* class selection (network with",
        "the least error against the true profile). **`closed_loop`** and **`lookahead`** use the",
        "accelerations only, with the class network chosen by `psd_consistency` (roadpipe.estimators.select).",
        "**`persistence`** is the true profile one sample late: the paper's protocol scores like it.",
        "`kalman` believes in a nominal truck (±10 %, payload unknown); `kalman_selfcal` starts",
        "from the same nominal truck and estimates payload and vehicle factors from each record",
        "(where `baselines.kalman.selfcal_scenarios` runs it); `kalman_true_vehicle` is",
        "given the exact one (a bound). `range_linear` is one model for every speed, payload and",
        "class (`roadpipe reconstruct --method range`, the survey's), trained on drives of the nominal truck;",
        "`range_linear_true_vehicle` is the same model trained on the simulator's exact truck (a",
        "bound). Every method is also judged on drives unlike",
        "the training grid: section \"Beyond the training grid\".",
        "Error % = 100·mean((ẑ − z)²)/mean(z²); R is Pearson's. *Band* = both profiles band-passed",
        "to the observable waveband.",
        "",
        "## Vehicle modes (Fig. 5)",
        "",
    ]
    nat = dict(zip(modes["mode"].values.tolist(), modes["mode_natural_hz"].values.tolist()))
    qc = dict(zip(modes["qc_mode"].values.tolist(), modes["qc_mode_natural_hz"].values.tolist())) \
        if "qc_mode" in modes else {}
    qc_of = {"bounce": qc.get("bounce"), "front axle hop": qc.get("axle hop")}
    rows = [[name, f"{paper:.2f}", _fmt(nat.get(name), 2), _fmt(qc_of.get(name), 2)]
            for name, paper in PAPER["modes_hz"].items()]
    lines += [_md_table(["mode", "paper [Hz]", "ours, 8-DOF [Hz]", "ours, quarter car [Hz]"], rows), ""]
    closest, nearest_model = [], {}
    for name, paper in PAPER["modes_hz"].items():
        cands = {"8-DOF": nat.get(name), "quarter car": qc_of.get(name)}
        cands = {k: v for k, v in cands.items() if v is not None}
        if cands:
            model = min(cands, key=lambda k: abs(cands[k] - paper))
            nearest_model[name] = model
            closest.append(f"{name} {paper:g} Hz is closest to our {model} ({cands[model]:.2f} Hz, "
                           f"{100 * (cands[model] - paper) / paper:+.0f} %)")
    verdict = ""
    if nearest_model.get("bounce") == nearest_model.get("front axle hop") == "quarter car":
        verdict = (" The paper's bounce and hop figures match its quarter-car model (Fig. 5a) better "
                   "than the 8-DOF truck.")
    lines += ["Ours are eigenvalues of the models built from Tables 1–3 (no tuning). " +
              "; ".join(closest) + "." + verdict, ""]

    table4_body = "\n".join(ln for ln in table4_md.strip().splitlines() if not ln.startswith("# "))
    lines += ["## Table 4 — NARX efficiency for inputs and delays", "", table4_body.strip(), ""]

    if "classes" in assessments:
        ds = assessments["classes"]
        lines += ["## Section 5.1, Figs 6–7 — roads of different classes", ""]
        summary = protocol_summary(ds)
        lines += [_summary_table(summary), ""]
        rows = []
        for cls in sorted(set(ds["iso_class"].values.tolist())):
            m = ds["iso_class"].values == cls
            s = protocol_summary(ds, m)
            row = [cls, _fmt(PAPER["classes"]["iri_m_per_km"].get(cls), 1),
                   _fmt(float(np.mean(ds["iri_true_m_per_km"].values[m])), 2)]
            row += [_fmt(s[p]["iri_est"], 2) for p in s]
            rows.append(row)
        lines += [_md_table(["class", "paper IRI", "true IRI"] + [f"IRI {p}" for p in summary], rows), ""]
        acc = selection_accuracy(ds)
        lines += ["Class-network selection accuracy (chosen network's class = road's class; the "
                  "oracle picks the least error against the true profile, which need not be the "
                  "road's own class network): " +
                  ", ".join(f"`{p}`/{s} {v:.0f} %" for (p, s), v in acc.items()) + ".", ""]
        lines += [_sentence_r(summary, f"R = {PAPER['classes']['r_pct']} % and error ≈ "
                                         f"{PAPER['classes']['error_pct']:.0f} %"), ""]

    if "pothole" in assessments:
        ds = assessments["pothole"]
        first = next((d for case in json.loads(ds.attrs.get("defects_json", "[]")) for d in case
                      if d["kind"] == "pothole"), None)
        where = (f"{first['centre_m'] - first['width_m'] / 2:g}–{first['centre_m'] + first['width_m'] / 2:g} m"
                 if first else "(position not recorded)")
        lines += [f"## Section 5.2, Fig 8 — the pothole at {where}", "",
                  f"Paper: {PAPER['pothole']}.", ""]
        rows = []
        for r in range(ds.sizes["record"]):
            row = [_fmt(float(ds["speed_kmh"].values[r]), 0)]
            for p in ds["protocol"].values.tolist():
                v = float(ds["pothole_error_m"].sel(protocol=p, selection=selection_for(p)).values[r])
                row.append(_fmt(v, 2))
            rows.append(row)
        lines += [_md_table(["speed km/h"] + [f"{p} location error [m]" for p in ds["protocol"].values.tolist()], rows), ""]
        errs = {p: np.nanmax(np.abs(ds["pothole_error_m"].sel(protocol=p, selection=selection_for(p)).values))
                for p in ds["protocol"].values.tolist()}
        lines += ["Largest location error per protocol: " +
                  ", ".join(f"`{p}` {_fmt(v, 2)} m" for p, v in errs.items()) +
                  "; the paper's 0.2 m shift is met where the error is ≤ 1 m (the pothole is 2 m wide).", ""]

    if "damage" in assessments:
        ds = assessments["damage"]
        lines += ["## Section 5.3, Figs 9–13 — growing damage on a class A road", ""]
        summary = protocol_summary(ds)
        lines += [_summary_table(summary), ""]
        rows = []
        for dam in sorted(set(ds["defect"].values.tolist())):
            m = ds["defect"].values == dam
            s = protocol_summary(ds, m)
            rows.append([dam, _fmt(float(np.mean(ds["iri_true_m_per_km"].values[m])), 2)] +
                        [_fmt(s[p]["iri_est"], 2) for p in s])
        lines += [_md_table(["scenario", "true IRI"] + [f"IRI {p}" for p in summary], rows), ""]
        lines += [f"The paper reports R > {PAPER['damage']['r_pct_min']:.0f} %, error < "
                  f"{PAPER['damage']['error_pct_max']:.0f} % and IRI {PAPER['damage']['iri_dam3']} / "
                  f"{PAPER['damage']['iri_dam4']} m/km for Dam #3/#4; our damage scenarios are our own "
                  f"definition (config `damage_scenarios`), so only their trend is comparable. " +
                  _sentence_r(summary), ""]

    if "noise" in assessments:
        ds = assessments["noise"]
        lines += ["## Section 5.5, Figs 14–15 — sensor noise (networks trained without noise)", "",
                  f"Paper: {PAPER['noise']}.", ""]
        rows = []
        for nsr in sorted(set(ds["noise_to_signal"].values.tolist())):
            m = ds["noise_to_signal"].values == nsr
            s = protocol_summary(ds, m)
            rows.append([_fmt(nsr, 1)] + [_fmt(s[p]["error_raw_pct"]) for p in s] + [_fmt(s[p]["r_band_pct"]) for p in s])
        protos = ds["protocol"].values.tolist()
        lines += [_md_table(["noise/signal"] + [f"error % {p}" for p in protos] + [f"R band % {p}" for p in protos], rows), ""]
        first, last = rows[0], rows[-1]
        trend = ", ".join(f"`{p}` {first[1 + i]} → {last[1 + i]} %" for i, p in enumerate(protos))
        lines += [f"Error from the lowest to the highest noise level: {trend}.", ""]

    if "payload" in assessments:
        ds = assessments["payload"]
        lines += ["## Section 5.6, Figs 16–17 — payload on a lower-bound class E road at 20 km/h", ""]
        rows = []
        for pay in sorted(set(ds["payload_fraction"].values.tolist())):
            m = ds["payload_fraction"].values == pay
            s = protocol_summary(ds, m)
            rows.append([_fmt(pay, 1), _fmt(float(np.mean(ds["iri_true_m_per_km"].values[m])), 2)] +
                        [f"{_fmt(s[p]['r_raw_pct'])} / {_fmt(s[p]['error_raw_pct'])} / {_fmt(s[p]['iri_est'], 2)}" for p in s])
        protos = ds["protocol"].values.tolist()
        lines += [_md_table(["payload / GVW", "true IRI"] + [f"{p}: R % / error % / IRI" for p in protos], rows), ""]
        summary = protocol_summary(ds)
        lines += [f"The paper reports error ≈ {PAPER['payload']['error_pct']:.0f} % at R > "
                  f"{PAPER['payload']['r_pct_min']:.0f} % and IRI {PAPER['payload']['iri_m_per_km']} m/km. " +
                  _sentence_r(summary), ""]
    if "generalisation" in assessments:
        lines += generalisation_section(assessments["generalisation"])
    lines += ["## Which method to use — all methods on the same held-out roads", "",
              "Each scenario's drives reconstructed by every method (`results/tables/compare_*.md`,",
              "`results/figures/compare_*.png`). Honest methods use only the accelerations",
              "(and, for `kalman`, the nominal vehicle parameters).", ""]
    all_rows = {}
    for scenario, ds in assessments.items():
        rows = comparison_rows(ds)
        all_rows[scenario] = rows
        lines += [f"### {scenario}", "", comparison_markdown(rows), ""]
    lines += ["Best honest method per scenario (from the tables above): " + recommendation(all_rows), ""]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- beyond the grid
#: Groups of the generalisation splits: (split, label, record mask function).
SPEED_BANDS_KMH = ((20.0, 40.0), (40.0, 60.0), (60.0, 80.0))
PAYLOAD_BANDS = ((0.0, 0.25), (0.25, 0.5))


def drive_metrics(ds: xr.Dataset, protocol: str) -> dict:
    """Per-drive metrics of one protocol (its reported selection): arrays over ``record``.

    ``iri_error_pct`` = 100 |IRI_est - IRI_true| / IRI_true over the same span;
    ``class_hit`` compares the reconstruction's fitted class with the true profile's.
    """
    sub = ds.sel(protocol=protocol, selection=selection_for(protocol))
    iri_true = _iri_true(sub)
    out = {
        "r_raw": sub["r_raw"].values, "r_band": sub["r_band"].values,
        "iri_error_pct": 100 * np.abs(sub["iri_est_m_per_km"].values - iri_true) / iri_true,
        "class_hit": (sub["class_est"].values == sub["class_true"].values).astype(float),
        "pothole_error_m": sub["pothole_error_m"].values,
        "potholes_missed": sub["potholes_missed"].values if "potholes_missed" in sub else np.full(ds.sizes["record"], np.nan),
        "false_detections": sub["false_detections"].values if "false_detections" in sub else np.full(ds.sizes["record"], np.nan),
    }
    return out


def _pct(values, q, failure=None):
    """The ``q``-th percentile of ``values``; with ``failure`` a NaN (a refused drive, a metric
    that could not be made) counts as that value (0 for R, inf for an error) instead of
    being dropped."""
    v = np.asarray(values, float)
    if failure is not None:
        v = np.where(np.isnan(v), failure, v)
    v = v[~np.isnan(v)]
    if not v.size:
        return np.nan
    # no interpolation towards a failure (inf): the percentile is then a drive's value or inf
    return float(np.percentile(v, q, method="inverted_cdf" if np.isinf(v).any() else "linear"))


def generalisation_rows(ds: xr.Dataset, mask=None) -> list[dict]:
    """One row per protocol: medians and tails over the drives selected by ``mask``.

    For R (higher is better) the tail is the 10th percentile — the value 90 % of drives reach;
    for the errors it is the 90th percentile. Defects: median |location error| of the detected
    potholes, missed over true potholes, false detections per drive.
    """
    mask = np.ones(ds.sizes["record"], bool) if mask is None else np.asarray(mask, bool)
    n_pot = ds["n_potholes"].values[mask] if "n_potholes" in ds else np.zeros(mask.sum())
    rows = []
    for p in ds["protocol"].values.tolist():
        m = {k: v[mask] for k, v in drive_metrics(ds, p).items()}
        rows.append({
            "protocol": p, "drives": int(mask.sum()),
            "failed": int(np.isnan(m["r_band"]).sum()),
            "r_raw_median": _pct(m["r_raw"], 50, 0.0), "r_raw_p10": _pct(m["r_raw"], 10, 0.0),
            "r_band_median": _pct(m["r_band"], 50, 0.0), "r_band_p10": _pct(m["r_band"], 10, 0.0),
            "iri_error_pct_median": _pct(m["iri_error_pct"], 50, np.inf),
            "iri_error_pct_p90": _pct(m["iri_error_pct"], 90, np.inf),
            "class_hit_pct": 100 * float(np.mean(np.nan_to_num(m["class_hit"]))) if mask.any() else np.nan,
            "pothole_abs_error_m_median": _pct(np.abs(m["pothole_error_m"]), 50),
            "potholes": int(np.nansum(n_pot)),
            "potholes_missed": int(np.nansum(m["potholes_missed"])),
            "false_detections_per_drive": float(np.nanmean(m["false_detections"])) if mask.any() else np.nan,
        })
    return rows


def worst_drives(ds: xr.Dataset, n: int = 5) -> list[dict]:
    """The ``n`` worst drives of every protocol by band R (a failed drive, NaN, first), with
    what the drive was: the record, its speed profile and class, band R and |IRI error|."""
    rows = []
    kinds = ds["speed_profile"].values if "speed_profile" in ds.coords else np.full(ds.sizes["record"], "")
    classes = ds["iso_class"].values if "iso_class" in ds.coords else np.full(ds.sizes["record"], "")
    for p in ds["protocol"].values.tolist():
        m = drive_metrics(ds, p)
        r = np.where(np.isnan(m["r_band"]), -np.inf, m["r_band"])
        for i in np.argsort(r, kind="stable")[:n]:
            rows.append({"protocol": p, "record": int(ds["record"].values[i]), "speed_profile": str(kinds[i]),
                         "iso_class": str(classes[i]), "r_band": float(m["r_band"][i]),
                         "iri_error_pct": float(m["iri_error_pct"][i])})
    return rows


def worst_markdown(rows: list[dict]) -> str:
    header = ["protocol", "drive", "speed profile", "class", "R band", "|IRI err| %"]
    body = [[r["protocol"], r["record"], r["speed_profile"], r["iso_class"],
             _fmt(r["r_band"], 3) if np.isfinite(r["r_band"]) else "failed",
             _fmt(r["iri_error_pct"])] for r in rows]
    return _md_table(header, body)


def generalisation_groups(ds: xr.Dataset) -> list[tuple[str, str, np.ndarray]]:
    """``(split, group, mask)`` for the splits by speed band, constant/varying speed, payload."""
    v = ds["speed_kmh"].values
    groups = []
    for lo, hi in SPEED_BANDS_KMH:
        last = hi == SPEED_BANDS_KMH[-1][1]
        groups.append(("mean speed", f"{lo:g}-{hi:g} km/h", (v >= lo) & ((v <= hi) if last else (v < hi))))
    if "varying_speed" in ds:
        vs = ds["varying_speed"].values.astype(bool)
        groups += [("speed profile", "constant", ~vs), ("speed profile", "varying", vs)]
    pay = ds["payload_fraction"].values
    for lo, hi in PAYLOAD_BANDS:
        last = hi == PAYLOAD_BANDS[-1][1]
        groups.append(("payload", f"{lo:g}-{hi:g} GVW", (pay >= lo) & ((pay <= hi) if last else (pay < hi))))
    return groups


def generalisation_split_rows(ds: xr.Dataset) -> list[dict]:
    """Median band R, median |IRI error| % and class hit rate per protocol in every group."""
    out = []
    for split, group, mask in generalisation_groups(ds):
        if not mask.any():
            continue
        for r in generalisation_rows(ds, mask):
            out.append({"split": split, "group": group, "protocol": r["protocol"], "drives": r["drives"],
                        "r_band_median": r["r_band_median"], "iri_error_pct_median": r["iri_error_pct_median"],
                        "class_hit_pct": r["class_hit_pct"]})
    return out


def generalisation_markdown(rows: list[dict]) -> str:
    header = ["protocol", "R raw median", "R raw p10", "R band median", "R band p10",
              "|IRI err| % median", "|IRI err| % p90", "class hit %", "pothole |err| m median",
              "potholes missed", "false detections / drive", "drives"]
    body = [[PROTOCOL_NOTE.get(r["protocol"], r["protocol"]), _fmt(r["r_raw_median"], 3), _fmt(r["r_raw_p10"], 3),
             _fmt(r["r_band_median"], 3), _fmt(r["r_band_p10"], 3), _fmt(r["iri_error_pct_median"]),
             _fmt(r["iri_error_pct_p90"]), _fmt(r["class_hit_pct"], 0), _fmt(r["pothole_abs_error_m_median"], 2),
             f"{r['potholes_missed']} of {r['potholes']}", _fmt(r["false_detections_per_drive"], 2),
             f"{r['drives']}" + (f" ({r['failed']} failed)" if r.get("failed") else "")]
            for r in rows]
    return _md_table(header, body)


def generalisation_split_markdown(rows: list[dict]) -> str:
    protos = list(dict.fromkeys(r["protocol"] for r in rows))
    keys = list(dict.fromkeys((r["split"], r["group"]) for r in rows))
    by = {(r["split"], r["group"], r["protocol"]): r for r in rows}
    header = ["split", "group", "drives"] + [f"{p}: R band / IRI err % / class %" for p in protos]
    body = []
    for split, group in keys:
        first = by[(split, group, protos[0])]
        body.append([split, group, first["drives"]] + [
            f"{_fmt(by[(split, group, p)]['r_band_median'], 2)} / {_fmt(by[(split, group, p)]['iri_error_pct_median'], 0)}"
            f" / {_fmt(by[(split, group, p)]['class_hit_pct'], 0)}" for p in protos])
    return _md_table(header, body)


#: The default reconstructor and the operating-range targets it is held to on the generalisation set.
DEFAULT_PROTOCOL = "range_linear"
TARGETS = {"r_band_median": 0.95, "iri_error_pct_p90": 10.0, "class_hit_pct": 95.0, "pothole_within_m": 0.5}


def target_rows(ds: xr.Dataset, protocol: str = DEFAULT_PROTOCOL) -> list[dict]:
    """The default reconstructor against :data:`TARGETS`, on all drives and at constant and at
    varying speed: median band R, 90th-percentile |IRI error|, class hit rate, the share of the
    DETECTED potholes located within ±0.5 m (target 95 %), and the potholes detected out of
    those the same detector finds on the TRUE profile (``persistence`` row, when present: a
    pothole the detector cannot see in the truth is a limit of the detector, not of the
    reconstruction)."""
    if protocol not in ds["protocol"].values.tolist():
        return []
    m = drive_metrics(ds, protocol)
    groups = [("all drives", np.ones(ds.sizes["record"], bool))]
    if "varying_speed" in ds:
        vs = ds["varying_speed"].values.astype(bool)
        groups += [("constant speed", ~vs), ("varying speed", vs)]
    out = []
    n_pot = ds["n_potholes"].values if "n_potholes" in ds else np.zeros(ds.sizes["record"])
    truth = drive_metrics(ds, "persistence") if "persistence" in ds["protocol"].values.tolist() else None
    for name, mask in groups:
        pe = np.abs(m["pothole_error_m"][mask])
        found = (n_pot[mask] > 0) & np.isfinite(pe)
        located = float(np.mean(pe[found] <= TARGETS["pothole_within_m"])) * 100 if found.any() else np.nan
        seen = "–"
        if truth is not None:
            in_truth = (n_pot[mask] > 0) & np.isfinite(truth["pothole_error_m"][mask])
            seen = f"{int(np.sum(found & in_truth))} of {int(in_truth.sum())}"
        row = {"group": name, "drives": int(mask.sum()),
               "r_band_median": _pct(m["r_band"][mask], 50),
               "iri_error_pct_p90": _pct(m["iri_error_pct"][mask], 90),
               "class_hit_pct": 100 * float(np.nanmean(m["class_hit"][mask])),
               "potholes_located_pct": located, "potholes_found_of_truth": seen}
        row["met"] = (row["r_band_median"] >= TARGETS["r_band_median"]
                      and row["iri_error_pct_p90"] <= TARGETS["iri_error_pct_p90"]
                      and row["class_hit_pct"] >= TARGETS["class_hit_pct"]
                      and (not np.isfinite(located) or located >= 95.0))
        out.append(row)
    return out


def targets_markdown(rows: list[dict]) -> str:
    body = [[r["group"], r["drives"], _fmt(r["r_band_median"], 3), _fmt(r["iri_error_pct_p90"]),
             _fmt(r["class_hit_pct"], 0), _fmt(r["potholes_located_pct"], 0), r["potholes_found_of_truth"],
             "yes" if r["met"] else "no"]
            for r in rows]
    return _md_table(["drives", "n", "band R median (≥ 0.95)", "|IRI err| % p90 (≤ 10)",
                      "class hit % (≥ 95)", "detected potholes within ±0.5 m % (≥ 95)",
                      "potholes found / found in the true profile", "all met"], body)


def generalisation_section(ds: xr.Dataset) -> list[str]:
    """REPORT.md's "Beyond the training grid" section, every number from ``ds``."""
    rows = generalisation_rows(ds)
    n = ds.sizes["record"]
    varying = int(ds["varying_speed"].values.sum()) if "varying_speed" in ds else 0
    lines = ["## Beyond the training grid — the generalisation set", "",
             f"{n} drives unlike the training grid (config `scenarios.generalisation`; seeds disjoint "
             f"from training): constant speeds drawn over {ds['speed_kmh'].values.min():.0f}–"
             f"{ds['speed_kmh'].values.max():.0f} km/h (mean speed), {varying} drives at varying speed "
             "(sinusoid, ramps, stop-and-go) logged in time and resampled as `roadpipe reconstruct` does, "
             "Gd(n0) drawn inside each class with random spectral amplitudes, payload 0–0.5 GVW, sensor "
             "noise 0–5 %, potholes and damaged patches at random positions. Medians over drives; R's "
             "tail is the 10th percentile (reached by 90 % of drives), the IRI error's the 90th. "
             "Defects are found by the command's detector over the whole record. Per-drive values: "
             "`results/assessments/generalisation.nc`; tables `results/tables/generalisation*.md`.", "",
             generalisation_markdown(rows), "",
             "Split by mean speed, constant/varying speed and payload (median band R / median "
             "|IRI error| % / class hit %):", "",
             generalisation_split_markdown(generalisation_split_rows(ds)), ""]
    honest = [r for r in rows if r["protocol"] in HONEST and np.isfinite(r["r_band_median"])]
    if honest:
        best = max(honest, key=lambda r: r["r_band_median"])
        best_iri = min(honest, key=lambda r: r["iri_error_pct_median"] if np.isfinite(r["iri_error_pct_median"]) else np.inf)
        text = (f"Best honest method here: `{best['protocol']}` by band R (median {_fmt(best['r_band_median'], 3)}, "
                f"10th percentile {_fmt(best['r_band_p10'], 3)}), `{best_iri['protocol']}` by IRI "
                f"(median |error| {_fmt(best_iri['iri_error_pct_median'])} %, 90th percentile "
                f"{_fmt(best_iri['iri_error_pct_p90'])} %).")
        by = {r["protocol"]: r for r in rows}
        if "open_loop" in by and "persistence" in by:
            text += (f" `open_loop` (true profile fed back) scores band R {_fmt(by['open_loop']['r_band_median'], 3)}, "
                     f"persistence {_fmt(by['persistence']['r_band_median'], 3)}: the paper's protocol "
                     "measures how well the past true profile predicts the next sample.")
        lines += [text, ""]
    lines += payload_lines(ds) + interval_lines(ds)
    targets = target_rows(ds)
    if targets:
        lines += [f"The range reconstructor (`{DEFAULT_PROTOCOL}`, `roadpipe reconstruct --method range`: one "
                  "model for every speed, payload and class, the speed known at every sample) against "
                  "the operating-range targets, measured here:", "",
                  targets_markdown(targets), ""]
    sc = selfcal_target_rows(ds)
    if sc:
        lines += ["`kalman_selfcal` against the self-calibration targets, measured here "
                  "(payload error: estimated minus true payload, in unladen-GVW fractions; the nominal "
                  "truck's own errors, ±10 % on every mass, are part of it):", "",
                  selfcal_targets_markdown(sc), ""]
    return lines


#: How each method reads the payload (REPORT wording).
PAYLOAD_HOW = {
    "range_linear": "reads the payload from each record itself (no vehicle model, "
                    "`reconstructors.PayloadProxy`)",
    "kalman_selfcal": "estimates it with the vehicle factors by the record's Whittle likelihood "
                      "(`roadpipe.estimators.selfcal`), from the nominal truck",
}


def payload_lines(ds: xr.Dataset) -> list[str]:
    """One sentence per method that estimates the payload: |error| median, 90th percentile and
    the share within ±0.05 GVW."""
    lines = []
    if "payload_est" not in ds:
        return lines
    for p in ds["protocol"].values.tolist():
        est = ds["payload_est"].sel(protocol=p).values
        if np.isfinite(est).any():
            err = np.abs(est - ds["payload_fraction"].values)
            ok = np.isfinite(err)
            lines += [f"`{p}` {PAYLOAD_HOW.get(p, 'estimates the payload')}: |error| median "
                      f"{_fmt(_pct(err, 50), 3)} GVW, 90th percentile {_fmt(_pct(err, 90), 3)}, within "
                      f"±0.05 GVW on {_fmt(100 * float(np.mean(err[ok] <= 0.05)), 0)} % of the "
                      f"{int(ok.sum())} drives with an estimate" + _sprung_mass_clause(ds, p) + ".", ""]
    return lines


def _sprung_mass_clause(ds: xr.Dataset, protocol: str) -> str:
    """The sprung-mass error (body + payload, what the accelerations determine: a nominal
    body-mass error and a payload are the same thing to them), where the method states it."""
    if "sprung_mass_error" not in ds:
        return ""
    e = np.abs(ds["sprung_mass_error"].sel(protocol=protocol).values)
    ok = np.isfinite(e)
    if not ok.any():
        return ""
    return (f"; the sprung mass (nominal body + estimated payload against the true body + payload: "
            f"what the accelerations determine, since the nominal body-mass error and a payload are "
            f"the same thing to them) |error| median {_fmt(_pct(e, 50), 3)} GVW, within ±0.05 GVW on "
            f"{_fmt(100 * float(np.mean(e[ok] <= 0.05)), 0)} %")


def interval_coverage(ds: xr.Dataset, protocol: str, kind: str = "cal") -> dict:
    """Share of the drives whose true IRI lies in the method's 90 % interval (``kind`` "post":
    the posterior's, "cal": the conformally calibrated one) and the interval's median relative
    width; empty when the method states none."""
    lo_k, hi_k = (("iri_low_m_per_km", "iri_high_m_per_km") if kind == "post"
                  else ("iri_cal_low_m_per_km", "iri_cal_high_m_per_km"))
    if lo_k not in ds or protocol not in ds["protocol"].values.tolist():
        return {}
    lo, hi = ds[lo_k].sel(protocol=protocol).values, ds[hi_k].sel(protocol=protocol).values
    ok = np.isfinite(lo) & np.isfinite(hi)
    if not ok.any():
        return {}
    y = ds["iri_true_m_per_km"].values[ok]
    return {"drives": int(ok.sum()),
            "coverage_pct": 100 * float(np.mean((lo[ok] <= y) & (y <= hi[ok]))),
            "width_pct_median": 100 * float(np.median((hi[ok] - lo[ok]) / y))}


def interval_lines(ds: xr.Dataset) -> list[str]:
    lines = []
    for p in ds["protocol"].values.tolist():
        post, cal = interval_coverage(ds, p, "post"), interval_coverage(ds, p, "cal")
        if not post:
            continue
        text = (f"`{p}`'s IRI 90 % interval: the posterior's (draws of the smoother) contains the "
                f"true IRI on {_fmt(post['coverage_pct'], 0)} % of {post['drives']} drives (median width "
                f"{_fmt(post['width_pct_median'])} % of the IRI)")
        if cal:
            text += (f"; widened by the conformal factor from the validation drives "
                     f"(`roadpipe.estimators.kalman.conformal_iri_calibration`) on "
                     f"{_fmt(cal['coverage_pct'], 0)} % (median width {_fmt(cal['width_pct_median'])} %)")
        lines += [text + ".", ""]
    return lines


#: The self-calibration targets ``kalman_selfcal`` is held to on the generalisation set.
SELFCAL_TARGETS = {"r_band_median": 0.97, "iri_error_pct_p90": 7.0, "class_hit_pct": 95.0,
                   "payload_within_pct": 90.0, "coverage_pct": (85.0, 95.0), "learned_within_r": 0.02}


def selfcal_target_rows(ds: xr.Dataset, protocol: str = "kalman_selfcal",
                        learned: str = DEFAULT_PROTOCOL) -> list[dict]:
    """``kalman_selfcal`` against :data:`SELFCAL_TARGETS` (one row per target)."""
    if protocol not in ds["protocol"].values.tolist():
        return []
    m = drive_metrics(ds, protocol)
    t = SELFCAL_TARGETS
    r_med = _pct(m["r_band"], 50)
    rows = [("median band R", f"≥ {t['r_band_median']}", _fmt(r_med, 3), r_med >= t["r_band_median"]),
            (r"\|IRI error\| 90th percentile", f"≤ {t['iri_error_pct_p90']:g} %",
             f"{_fmt(_pct(m['iri_error_pct'], 90))} %", _pct(m["iri_error_pct"], 90) <= t["iri_error_pct_p90"]),
            ("ISO class hit", f"≥ {t['class_hit_pct']:g} %", f"{_fmt(100 * float(np.nanmean(m['class_hit'])), 0)} %",
             100 * float(np.nanmean(m["class_hit"])) >= t["class_hit_pct"])]
    if "payload_est" in ds:
        err = np.abs(ds["payload_est"].sel(protocol=protocol).values - ds["payload_fraction"].values)
        share = 100 * float(np.mean(err[np.isfinite(err)] <= 0.05)) if np.isfinite(err).any() else np.nan
        rows.append(("payload within ±0.05 GVW", f"≥ {t['payload_within_pct']:g} % of drives",
                     f"{_fmt(share, 0)} %", share >= t["payload_within_pct"]))
    if "sprung_mass_error" in ds:
        e = np.abs(ds["sprung_mass_error"].sel(protocol=protocol).values)
        if np.isfinite(e).any():
            share = 100 * float(np.mean(e[np.isfinite(e)] <= 0.05))
            rows.append(("(not a target) sprung mass within ±0.05 GVW", "–", f"{_fmt(share, 0)} %", None))
    cal = interval_coverage(ds, protocol, "cal")
    if cal:
        lo, hi = t["coverage_pct"]
        rows.append(("IRI 90 % interval coverage", f"{lo:g}–{hi:g} %", f"{_fmt(cal['coverage_pct'], 0)} %",
                     lo <= cal["coverage_pct"] <= hi))
    if learned in ds["protocol"].values.tolist():
        r_l = _pct(drive_metrics(ds, learned)["r_band"], 50)
        rows.append((f"`{learned}` within {t['learned_within_r']} band R", f"≥ {_fmt(r_med - t['learned_within_r'], 3)}",
                     _fmt(r_l, 3), r_l >= r_med - t["learned_within_r"]))
    return [{"target": a, "wanted": b, "measured": c, "met": None if d is None else bool(d)}
            for a, b, c, d in rows]


def selfcal_targets_markdown(rows: list[dict]) -> str:
    return _md_table(["target", "wanted", "measured", "met"],
                     [[r["target"], r["wanted"], r["measured"],
                       "–" if r["met"] is None else ("yes" if r["met"] else "no")] for r in rows])


def realism_section(tables_md: str) -> str:
    """REPORT.md's section on the realism drives: what they break, then their tables
    (``tables/realism.md``, rule realism_summary)."""
    lines = [
        "## Beyond the simulator: the realism drives",
        "",
        "Every drive above comes from the model the methods assume. The realism drives do not",
        "(`roadpipe.applications.realism`, config `realism`, a seed never tuned on): each is",
        "simulated by an independent time-domain simulator (`roadpipe.physics.realism`) on its own",
        "truck (the data sheet x U(0.9, 1.1) per parameter), logged at 200 Hz as a logger's CSV,",
        "and breaks one assumption (its kind): tyre enveloping, asymmetric dampers and geometry",
        "errors (`truck`), engine and tyre forces (`forces`), a logged speed off by up to 2 %",
        "(`odometer`), GPS speed and lat/lon fixes with dropouts (`gps`), roads outside the",
        "training law (`road_law`, `changing`, `very_rough`, `measured`), coloured noise, bias",
        "and gain (`sensor`), slow-downs and stops (`slow`), one accelerometer (`one_channel`),",
        "or all at once (`everything`). Each drive goes through `roadpipe reconstruct` with its",
        "defaults (one route per method, `--segment-m 100`), and the command's own output files",
        "are scored against a truth file that only the assessment reads. Band R is given at the",
        "positions the command reports and once re-registered (best distance scale and offset).",
        "A refused drive counts as a failure (R 0, error inf).",
        "",
    ]
    body = tables_md.replace("\n## ", "\n### ")
    body = ("#" + body) if body.startswith("## ") else body
    return "\n".join(lines) + body + "\n"
