"""roadpipe.applications.report's kalman_selfcal sentences and target table (issue 12) on a small
hand-made assessment-like dataset: every number is chosen, so each target's ``met`` flag
can be flipped by changing one array."""
import numpy as np
import pytest
import xarray as xr

from roadpipe.applications import report

N = 20
PROTOCOLS = ["kalman", "kalman_selfcal", "range_linear"]
SELECTIONS = ["psd_consistency", "oracle"]
TRUE_IRI = np.linspace(2.0, 12.0, N)


def assessment(r_band=0.98, learned_r=0.975, iri_error=0.05, class_hits=N, payload_err=None,
               cal_inside=18, post_inside=2, with_cal=True) -> xr.Dataset:
    """Every drive's band R = ``r_band`` (``learned_r`` for range_linear), IRI error
    ``iri_error`` (relative), the first ``class_hits`` classes right, payload error
    ``payload_err`` (per drive, default 0.01), the first ``cal_inside`` / ``post_inside``
    true IRIs inside the calibrated / posterior interval."""
    P, S = len(PROTOCOLS), len(SELECTIONS)
    ip = PROTOCOLS.index("kalman_selfcal")
    r = np.full((P, S, N), 0.9)
    r[ip] = r_band
    r[PROTOCOLS.index("range_linear")] = learned_r
    iri_est = np.broadcast_to(TRUE_IRI * (1 + iri_error), (P, S, N)).copy()
    class_true = np.array(["C"] * N)
    class_est = np.full((P, S, N), "C", dtype="<U1")
    class_est[ip, :, class_hits:] = "D"
    payload = np.linspace(0.0, 0.5, N)
    err = np.full(N, 0.01) if payload_err is None else np.asarray(payload_err, float)
    payload_est = np.full((P, N), np.nan)
    payload_est[ip] = payload + err

    def interval(inside, half):
        lo, hi = np.full((P, N), np.nan), np.full((P, N), np.nan)
        centre = TRUE_IRI.copy()
        centre[inside:] *= 1.5                   # the interval misses the true IRI
        lo[ip], hi[ip] = centre * (1 - half), centre * (1 + half)
        return lo, hi

    post_lo, post_hi = interval(post_inside, 0.005)
    cal_lo, cal_hi = interval(cal_inside, 0.1)
    dims3 = ("protocol", "selection", "record")
    data = {"r_band": (dims3, r), "r_raw": (dims3, r - 0.01), "iri_est_m_per_km": (dims3, iri_est),
            "iri_true_span_m_per_km": (dims3, np.broadcast_to(TRUE_IRI, (P, S, N)).copy()),
            "class_est": (dims3, class_est), "pothole_error_m": (dims3, np.full((P, S, N), np.nan)),
            "class_true": ("record", class_true), "iri_true_m_per_km": ("record", TRUE_IRI),
            "payload_est": (("protocol", "record"), payload_est),
            "iri_low_m_per_km": (("protocol", "record"), post_lo),
            "iri_high_m_per_km": (("protocol", "record"), post_hi)}
    if with_cal:
        data.update(iri_cal_low_m_per_km=(("protocol", "record"), cal_lo),
                    iri_cal_high_m_per_km=(("protocol", "record"), cal_hi))
    return xr.Dataset(data, coords={"protocol": PROTOCOLS, "selection": SELECTIONS,
                                    "record": np.arange(N),
                                    "payload_fraction": ("record", payload)})


TARGETS = ["median band R", "IRI error", "ISO class hit", "payload within", "interval coverage",
           "`range_linear` within"]


def met(ds) -> dict:
    rows = report.selfcal_target_rows(ds)
    assert len(rows) == len(TARGETS)
    for row, name in zip(rows, TARGETS):
        assert name in row["target"], (row, name)
        assert set(row) == {"target", "wanted", "measured", "met"} and isinstance(row["met"], bool)
    return {name: row["met"] for row, name in zip(rows, TARGETS)}


def test_selfcal_targets_all_met():
    rows = report.selfcal_target_rows(assessment())
    assert all(r["met"] for r in rows), rows
    by = {name: r for r, name in zip(rows, TARGETS)}
    assert by["median band R"]["measured"] == "0.980"
    assert by["IRI error"]["measured"] == "5.0 %"
    assert by["interval coverage"]["measured"] == "90 %"
    assert by["payload within"]["measured"] == "100 %"
    md = report.selfcal_targets_markdown(rows)
    assert md.count("| yes |") == len(TARGETS) and "| no |" not in md


@pytest.mark.parametrize("change, target", [
    (dict(r_band=0.96, learned_r=0.95), "median band R"),          # below 0.97
    (dict(iri_error=0.08), "IRI error"),                             # 90th percentile 8 % > 7
    (dict(class_hits=18), "ISO class hit"),                          # 90 % < 95
    (dict(payload_err=[0.01] * 17 + [0.06] * 3), "payload within"),  # 85 % < 90
    (dict(payload_err=[0.01] * 17 + [-0.06] * 3), "payload within"), # |error|: low counts too
    (dict(cal_inside=20), "interval coverage"),                      # 100 % > 95: too wide
    (dict(cal_inside=16), "interval coverage"),                      # 80 % < 85: too narrow
    (dict(learned_r=0.955), "`range_linear` within"),               # 0.955 < 0.98 - 0.02
])
def test_selfcal_target_flips(change, target):
    flags = met(assessment(**change))
    assert flags[target] is False, flags
    assert all(v for k, v in flags.items() if k != target), flags


@pytest.mark.parametrize("change", [dict(cal_inside=17), dict(cal_inside=19),     # 85 %, 95 %: inside
                                    dict(class_hits=19), dict(learned_r=0.961),  # 95 %; 0.961 >= 0.96
                                    dict(payload_err=[0.01] * 18 + [0.07] * 2)])  # 90 %
def test_selfcal_targets_at_their_limits_are_met(change):
    flags = met(assessment(**change))
    assert all(flags.values()), flags


def test_selfcal_rows_need_the_protocol_and_the_variables():
    ds = assessment()
    assert report.selfcal_target_rows(ds.sel(protocol=["kalman", "range_linear"])) == []
    rows = report.selfcal_target_rows(assessment(with_cal=False))
    assert not any("coverage" in r["target"] for r in rows)
    rows = report.selfcal_target_rows(ds.drop_vars("payload_est").sel(protocol=["kalman", "kalman_selfcal"]))
    assert [r["target"] for r in rows][:3] == [r["target"] for r in report.selfcal_target_rows(ds)][:3]
    assert not any("payload" in r["target"] or "range_linear" in r["target"] for r in rows)


def test_interval_coverage_and_sentences():
    ds = assessment(cal_inside=18, post_inside=2)
    cal = report.interval_coverage(ds, "kalman_selfcal", "cal")
    post = report.interval_coverage(ds, "kalman_selfcal", "post")
    assert cal["drives"] == post["drives"] == N
    assert cal["coverage_pct"] == pytest.approx(90.0) and post["coverage_pct"] == pytest.approx(10.0)
    assert post["width_pct_median"] < cal["width_pct_median"]
    assert report.interval_coverage(ds, "kalman", "cal") == {}              # NaN: states none
    assert report.interval_coverage(ds, "no_such_protocol") == {}
    assert report.interval_coverage(assessment(with_cal=False), "kalman_selfcal", "cal") == {}
    # drives without an interval are left out, not counted as misses
    lo = ds["iri_cal_low_m_per_km"].values.copy()
    lo[PROTOCOLS.index("kalman_selfcal"), 18:] = np.nan                    # the two misses
    part = report.interval_coverage(ds.assign(iri_cal_low_m_per_km=(("protocol", "record"), lo)),
                                    "kalman_selfcal")
    assert part["drives"] == 18 and part["coverage_pct"] == pytest.approx(100.0)

    lines = report.interval_lines(ds)
    text = " ".join(lines)
    assert len([ln for ln in lines if ln]) == 1 and text.count("`kalman_selfcal`") == 1
    assert "10 % of 20 drives" in text and "on 90 %" in text and "conformal" in text
    only_post = " ".join(report.interval_lines(assessment(with_cal=False)))
    assert "10 % of 20 drives" in only_post and "conformal" not in only_post

    lines = report.payload_lines(assessment(payload_err=[0.01] * 17 + [0.06] * 3))
    text = " ".join(lines)
    assert text.count("`kalman_selfcal`") == 1 and "Whittle" in text
    assert "on 85 % of the 20 drives with an estimate" in text and "median 0.010 GVW" in text
    assert report.payload_lines(ds.drop_vars("payload_est")) == []


def test_report_source_compiles_without_warnings():
    """No invalid escape sequence (a DeprecationWarning in 3.11, SyntaxWarning in 3.12, an
    error later): the markdown pipe escape in a target name needs a raw string or "\\\\|"."""
    import warnings
    from pathlib import Path

    source = Path(report.__file__).read_text(encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        compile(source, report.__file__, "exec")
