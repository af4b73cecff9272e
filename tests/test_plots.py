"""Figure and table functions on synthetic data: labelled axes, log-log PSDs, the open_loop
note, atomic saving, and the tables' rows, columns and values."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest
import xarray as xr
import yaml
from matplotlib.figure import Figure

from roadpipe.applications import plots, tables

from roadpipe.estimators import narx
from roadpipe.physics import vehicle
from roadpipe.physics.assess import welch_psd
from roadpipe.physics.road import ISO_CLASSES, gd_n0, synthesize_profile

ROOT = Path(__file__).resolve().parents[1]
PROTOCOLS = ["open_loop", "closed_loop", "lookahead"]
SELECTIONS = ["psd_consistency", "oracle"]
DX = 0.25
N_DIST = 2048


def _records(scenario):
    """(case, speed_kmh, payload_fraction, noise_to_signal, iso_class, repetition, defect)."""
    rows = []
    if scenario == "classes":
        for c in "ACDF":
            for rep in range(10):
                rows.append((50.0, 0.0, 0.0, c, rep, "none"))
    elif scenario == "pothole":
        rows = [(v, 0.0, 0.0, "A", 0, "pothole") for v in (20.0, 30.0, 50.0, 80.0)]
    elif scenario == "damage":
        rows = [(v, 0.0, 0.0, "A", 0, d) for d in ("dam1", "dam2", "dam3", "dam4")
                for v in (20.0, 30.0, 50.0, 80.0)]
    elif scenario == "noise":
        rows = [(v, 0.0, nsr, "A", rep, "pothole") for rep in range(10)
                for v in (20.0, 30.0, 50.0, 80.0) for nsr in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)]
    elif scenario == "payload":
        rows = [(20.0, w, 0.0, "E", 0, "none") for w in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)]
    else:
        raise ValueError(scenario)
    return rows


def make_fake_assessment(scenario: str, protocols=PROTOCOLS, seed: int = 0) -> xr.Dataset:
    """A synthetic assessment dataset with the structure roadpipe.applications.experiment will write."""
    rng = np.random.default_rng(seed)
    rows = _records(scenario)
    nrec, npro, nsel = len(rows), len(protocols), len(SELECTIONS)
    x = np.arange(N_DIST) * DX
    base = {c: synthesize_profile(N_DIST * DX, DX, gd_n0(c), rng)[1][:N_DIST]
            for c in {r[3] for r in rows}}
    true = np.stack([base[r[3]] for r in rows])
    for i, r in enumerate(rows):
        if r[5] == "pothole":
            true[i, (x >= 50) & (x < 52)] -= 0.012 * np.sin(np.pi * (x[(x >= 50) & (x < 52)] - 50) / 2)
        elif r[5].startswith("dam"):
            k = int(r[5][3:])
            m = (x >= 80) & (x < 80 + 15 * k)
            true[i, m] += 0.001 * k * np.sin(2 * np.pi * x[m] / 2.0)
    est = true[None, None] + 0.1 * true.std() * rng.standard_normal((npro, nsel, nrec, N_DIST))
    n, _ = welch_psd(true[0], DX)
    psd_true = np.stack([welch_psd(t, DX)[1] for t in true])
    psd_est = psd_true[None, None] * np.exp(0.1 * rng.standard_normal((npro, nsel, nrec, n.size)))
    pes = (npro, nsel, nrec)
    pothole_err = np.where(np.array([r[5] == "pothole" for r in rows])[None, None],
                           rng.normal(0, 0.2, pes), np.nan)
    classes = np.array([r[3] for r in rows])
    n_seg = int(N_DIST * DX // 20) + 1
    ds = xr.Dataset(
        {
            "elevation_true_m": (("record", "distance_m"), true),
            "elevation_est_m": (("protocol", "selection", "record", "distance_m"), est),
            "network": (("protocol", "selection", "record"), np.broadcast_to(classes, pes).copy()),
            "confidence": (("protocol", "record"), rng.uniform(0, 1, (npro, nrec))),
            "r_raw": (("protocol", "selection", "record"), rng.uniform(0.9, 1.0, pes)),
            "r_band": (("protocol", "selection", "record"), rng.uniform(0.8, 1.0, pes)),
            "error_raw_pct": (("protocol", "selection", "record"), rng.uniform(5, 20, pes)),
            "error_band_pct": (("protocol", "selection", "record"), rng.uniform(5, 30, pes)),
            "iri_true_m_per_km": (("record",), rng.uniform(1, 80, nrec)),
            "iri_est_m_per_km": (("protocol", "selection", "record"), rng.uniform(1, 80, pes)),
            "iri_segments_true_m_per_km": (("record", "segment"), rng.uniform(1, 80, (nrec, n_seg))),
            "gd_n0_true_m3": (("record",), np.array([gd_n0(c) for c in classes])),
            "gd_n0_est_m3": (("protocol", "selection", "record"), np.full(pes, 64e-6)),
            "class_true": (("record",), classes),
            "class_est": (("protocol", "selection", "record"),
                          np.broadcast_to(classes, pes).copy()),
            "psd_true_m3": (("record", "n_cpm"), psd_true),
            "psd_est_m3": (("protocol", "selection", "record", "n_cpm"), psd_est),
            "pothole_error_m": (("protocol", "selection", "record"), pothole_err),
        },
        coords={
            "protocol": list(protocols),
            "selection": SELECTIONS,
            "distance_m": x,
            "n_cpm": n,
            "segment": np.arange(n_seg),
            "case": ("record", np.arange(nrec)),
            "speed_kmh": ("record", np.array([r[0] for r in rows])),
            "payload_fraction": ("record", np.array([r[1] for r in rows])),
            "noise_to_signal": ("record", np.array([r[2] for r in rows])),
            "iso_class": ("record", classes),
            "repetition": ("record", np.array([r[4] for r in rows])),
            "defect": ("record", np.array([r[5] for r in rows])),
        },
        attrs={"scenario": scenario, "observable_band_m": json.dumps([1.0, 50.0]),
               "defects_json": json.dumps([[{"kind": "pothole", "centre_m": 51.0, "width_m": 2.0}]
                                           if r[5] == "pothole" else [] for r in rows])},
    )
    return ds


def test_fig08_takes_the_pothole_from_the_assessment(fakes):
    from roadpipe.applications import plots

    ds = fakes["pothole"].copy()
    ds.attrs["defects_json"] = json.dumps([[{"kind": "pothole", "centre_m": 121.0, "width_m": 2.0}]] * ds.sizes["record"])
    ax = plots.fig08_pothole(ds).axes[0]
    assert ax.get_xlim() == pytest.approx((110.0, 132.0))
    ds.attrs["defects_json"] = "[]"
    with pytest.raises(ValueError, match="no pothole"):
        plots.fig08_pothole(ds)


@pytest.fixture(scope="module")
def fakes():
    return {s: make_fake_assessment(s) for s in ("classes", "pothole", "damage", "noise", "payload")}


@pytest.fixture(scope="module")
def step_ds():
    t = np.arange(0, 10, 0.002)
    def resp(f, z):
        w = 2 * np.pi * f
        return 0.1 * (1 - np.exp(-z * w * t) * np.cos(w * t))
    return xr.Dataset(
        {
            "qc_disp_sprung_m": ("time_s", resp(1.0, 0.2)),
            "qc_disp_unsprung_m": ("time_s", resp(4.0, 0.3)),
            "lpp_disp_sprung_m": ("time_s", resp(0.95, 0.2)),
            "lpp_deflection_front_suspension_m": ("time_s", resp(4.1, 0.3) - 0.1),
            "lpp_deflection_rear_suspension_m": ("time_s", resp(4.3, 0.3) - 0.1),
            "mode_natural_hz": ("mode", np.array([0.95, 1.4, 4.1, 24.0])),
        },
        coords={"time_s": t, "mode": ["bounce", "pitch", "front axle hop", "driver m1"]},
        attrs={"step_m": 0.1, "speed_kmh": 20.0},
    )


def _notes(ax):
    return [" ".join(t.get_text().split()) for t in ax.texts]


def _texts(ax):
    out = [t.get_text() for t in ax.texts] + [ax.get_title(), ax.get_title("left")]
    leg = ax.get_legend()
    if leg is not None:
        out += [t.get_text() for t in leg.get_texts()]
    return out


def _shows_open_loop(ax):
    return any("open_loop" in t for t in _texts(ax) if t != plots.OPEN_LOOP_NOTE)


def _check_figure(fig, n_psd_min=0):
    assert isinstance(fig, Figure)
    axes = [ax for ax in fig.axes if ax.axison and ax.get_label() != "<colorbar>"
            and not hasattr(ax, "_functions")]  # secondary axes carry a `_functions` attribute
    assert axes
    n_psd = 0
    for ax in axes:
        assert ax.get_xlabel().strip(), f"axes {ax.get_title()!r} without xlabel"
        assert ax.get_ylabel().strip(), f"axes {ax.get_title()!r} without ylabel"
        if "Gd(n)" in ax.get_ylabel():
            n_psd += 1
            assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
            assert "[m$^3$]" in ax.get_ylabel() and "[cycles/m]" in ax.get_xlabel()
            letters = {t.get_text() for t in ax.texts} & set(ISO_CLASSES)
            assert len(letters) >= 2, "ISO class bands not labelled"
            dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
            assert len(dashed) >= len(ISO_CLASSES) + 1, "ISO class limits not drawn"
        if _shows_open_loop(ax):
            assert plots.OPEN_LOOP_NOTE in _notes(ax)
    assert n_psd >= n_psd_min
    return axes


ASSESSMENT_FIGS = {
    "fig06": ("classes", 0), "fig07": ("classes", 3), "fig08": ("pothole", 0),
    "fig09": ("damage", 0), "fig10": ("damage", 12), "fig11": ("damage", 0),
    "fig12": ("damage", 0), "fig13": ("damage", 1), "fig14": ("noise", 0),
    "fig15": ("noise", 4), "fig16": ("payload", 0), "fig17": ("payload", 3),
}


@pytest.mark.parametrize("name", sorted(ASSESSMENT_FIGS))
def test_assessment_figures(name, fakes):
    scenario, n_psd = ASSESSMENT_FIGS[name]
    with plots.apply_style({"font_size": 8, "line_width": 0.8}):
        fig = plots.FIGURES[name](fakes[scenario], width_in=7.0)
    axes = _check_figure(fig, n_psd)
    # every protocol is shown, and each with its selection
    text = " ".join(t for ax in axes for t in _texts(ax))
    if name != "fig13":
        for p in PROTOCOLS:
            assert f"{p} ({plots.selection_for(p)})" in text
        assert plots.OPEN_LOOP_NOTE in " ".join(n for ax in axes for n in _notes(ax))


def test_extra_protocol_is_plotted():
    ds = make_fake_assessment("payload", protocols=["open_loop", "closed_loop", "lookahead", "linear"])
    fig = plots.fig17_payload_psds(ds)
    titles = [ax.get_title() for ax in fig.axes]
    assert "linear (psd_consistency)" in titles


def test_fig03_iso_chart():
    fig = plots.fig03_iso_chart({"n0_cpm": 0.1, "waviness": 2.0, "waviness_high": None,
                                 "band_cpm": [0.01, 2.0]})
    (ax,) = _check_figure(fig, 1)
    assert set(ISO_CLASSES) <= {t.get_text() for t in ax.texts}
    assert ax.get_xlim()[0] <= 0.001 and ax.get_xlim()[1] >= 2.0
    tops = [a for a in fig.axes if hasattr(a, "_functions")] + [
        c for a in fig.axes for c in a.child_axes]
    assert any("n/n0" in a.get_xlabel() for a in tops)
    # the two-slope (paper's Eq. 7) form draws too
    _check_figure(plots.fig03_iso_chart({"n0_cpm": 1 / (2 * np.pi), "waviness": 2.0,
                                         "waviness_high": 1.5}), 1)


def _fig04_ruler(fig):
    rulers = [c for ax in fig.axes for c in ax.child_axes if c.get_label() == "lookahead taps"]
    assert len(rulers) == 1
    return rulers[0]


def test_fig04_protocols():
    cfg = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    net = cfg["networks"]
    fig = plots.fig04_protocols(net["narx"], net["lookahead"], dx_m=cfg["road"]["dx_m"])
    texts = " ".join(t.get_text() for ax in fig.axes for t in ax.texts)
    titles = " ".join(ax.get_title(loc="left") for ax in fig.axes)
    for p in PROTOCOLS:
        assert p in titles
    assert "true profile (paper's protocol; not available on measured data)" in texts
    assert plots.OPEN_LOOP_NOTE in texts
    # the configured taps, as the network builds them
    offsets = narx.lookahead_offsets(net["lookahead"]["taps_m"], cfg["road"]["dx_m"])
    ruler = _fig04_ruler(fig)
    x = np.array([seg[0, 0] for seg in ruler.collections[0].get_segments()])
    np.testing.assert_allclose(np.sort(x), np.asarray(offsets) * cfg["road"]["dx_m"])
    lo, hi = ruler.get_xlim()
    assert lo < offsets[0] * cfg["road"]["dx_m"] and hi > offsets[-1] * cfg["road"]["dx_m"]
    assert f"{len(offsets)} taps" in texts
    assert "u(t..t-14)" in texts and "(t-1..t-15)" in texts  # narx_network: 0..d-1, 1..d


def test_fig04_draws_the_configured_taps_not_a_default():
    narx = {"input_delays": 8, "feedback_delays": 4}
    wide = plots.fig04_protocols(narx, {"taps_m": [[-15.0, 30.0, 1.0]]}, dx_m=0.25)
    narrow = plots.fig04_protocols(narx, {"taps_m": [[-4.0, 0.0, 0.5], [0.0, 10.0, 0.25]]},
                                   dx_m=0.25)
    lw, hw = _fig04_ruler(wide).get_xlim()
    ln, hn = _fig04_ruler(narrow).get_xlim()
    assert lw < -15.0 and hw > 30.0  # the configured extent, a small margin either side
    assert -5.0 < ln < -4.0 and 10.0 < hn < 11.0
    assert len(_fig04_ruler(wide).collections[0].get_segments()) == 46
    assert len(_fig04_ruler(narrow).collections[0].get_segments()) == 9 + 40
    texts = {id(f): " ".join(t.get_text() for ax in f.axes for t in ax.texts) for f in (wide, narrow)}
    assert "-15 m .. +30 m" in texts[id(wide)] and "-4 m .. +10 m" in texts[id(narrow)]
    assert "-15 m .. +30 m" not in texts[id(narrow)]
    assert "u(t..t-7)" in texts[id(wide)] and "(t-1..t-4)" in texts[id(wide)]
    with pytest.raises(ValueError, match="taps_m"):
        plots.fig04_protocols(narx, {"window_m": [-15.0, 30.0], "tap_stride": 6})


def test_fig05_step_responses(step_ds):
    fig = plots.fig05_step_responses(step_ds)
    axes = _check_figure(fig)
    assert len(axes) == 4
    psd_axes = [ax for ax in axes if "PSD" in ax.get_ylabel()]
    assert len(psd_axes) == 2
    assert all(ax.get_xscale() == "log" and ax.get_yscale() == "log" for ax in psd_axes)
    assert all(ax.get_legend() is not None for ax in axes)


def test_selection_for():
    assert plots.selection_for("open_loop") == "oracle"
    for p in ("closed_loop", "lookahead", "linear", "kalman"):
        assert plots.selection_for(p) == "psd_consistency"


def test_save_writes_both_and_nothing_on_error(tmp_path):
    fig = plots.fig03_iso_chart()
    png, pdf = tmp_path / "f.png", tmp_path / "sub" / "f.pdf"
    plots.save(fig, png, pdf, dpi=50)
    assert png.read_bytes()[:4] == b"\x89PNG" and pdf.read_bytes()[:4] == b"%PDF"

    class Broken(Figure):
        def savefig(self, fname, **kw):
            if kw.get("format") == "pdf":
                raise RuntimeError("boom")
            super().savefig(fname, **kw)

    bad = Broken()
    bad.subplots().plot([1, 2])
    d = tmp_path / "bad"
    with pytest.raises(RuntimeError):
        plots.save(bad, d / "g.png", d / "g.pdf", dpi=50)
    assert sorted(p.name for p in d.iterdir()) == []


# --------------------------------------------------------------------------- tables
@pytest.fixture(scope="module")
def params():
    return vehicle.load_parameters()


def test_table1(params):
    df = tables.table1(params)
    assert list(df.columns[:3]) == ["pre-load [N]", "c0 [N s/m]", "k0 [N/m]"]
    assert len(df) == 7
    used = df.iloc[-1]
    assert used["pre-load [N]"] == pytest.approx(52.5 * 9.81)
    assert 50210 < used["k0 [N/m]"] < 59300
    assert 276 < used["c0 [N s/m]"] < 280
    assert df.iloc[:6]["k0 [N/m]"].tolist() == [42300, 44121, 50210, 59300, 68000, 73000]


def test_table2_and_table3(params):
    t2 = tables.table2(params)
    assert list(t2["model"]) == ["QC", "LPP"]
    lpp = t2.set_index("model").loc["LPP"]
    assert lpp["Ms [kg]"] == 65790 and lpp["Is [kg m^2]"] == 263160
    assert lpp["ks_r [N/m]"] == 3.0e6 and lpp["kt_r [N/m]"] == 5.4e6
    qc = t2.set_index("model").loc["QC"]
    assert qc["Ms [kg]"] == 32895 and np.isnan(qc["Is [kg m^2]"])
    t3 = tables.table3(params)
    assert list(t3["i"]) == [0, 1, 2, 3]
    assert t3["m_i [kg]"].sum() == pytest.approx(52.5)
    k0, c0 = vehicle.seat_cushion(params)
    assert t3.iloc[0]["k_i [N/m]"] == pytest.approx(k0)
    assert t3.iloc[0]["c_i [N s/m]"] == pytest.approx(c0)
    assert t3.iloc[3]["k_i [N/m]"] == 36200


COMBOS = {
    "zs_d8": {"channels": ["accel_sprung_mps2"], "delays": 8},
    "zs_d15": {"channels": ["accel_sprung_mps2"], "delays": 15},
    "zuf_d15": {"channels": ["accel_front_axle_mps2"], "delays": 15},
    "zs_zuf_d15": {"channels": ["accel_sprung_mps2", "accel_front_axle_mps2"], "delays": 15},
    "zs_zuf_z1_d8": {"channels": ["accel_sprung_mps2", "accel_front_axle_mps2",
                                  "accel_torso_mps2"], "delays": 8},
    "zs_zuf_z1_d15": {"channels": ["accel_sprung_mps2", "accel_front_axle_mps2",
                                   "accel_torso_mps2"], "delays": 15},
}


def _fake_record(combo, spec, i):
    n_in = len(spec["channels"])
    n_weights = ((n_in + 1) * spec["delays"]) * 20 + 20 + 20 + 1
    return xr.Dataset(
        {"mse": ("epoch", np.linspace(1, 0.1, 5))},
        attrs={"combo": combo, "channels": json.dumps(spec["channels"]),
               "delays": spec["delays"], "n_weights": n_weights, "gamma": 50.4 + i,
               "sse_percent": 11.0 + i / 10, "sse": 40.0 + i, "ssw": 9.0, "r_train": 0.97,
               "duration_s": 12.5, "epochs": 100, "stop_reason": "max epochs"},
    )


def test_table4(tmp_path):
    # records given in reverse order: rows must follow the config order
    records = [_fake_record(c, s, i) for i, (c, s) in enumerate(COMBOS.items())][::-1]
    df = tables.table4(records, COMBOS)
    assert list(df["combo"]) == list(COMBOS)
    assert list(df["ENOP γ/N"]) == ["50/361", "51/641", "52/641", "53/941", "54/681", "55/1241"]
    assert list(df["ENOP γ/N (paper)"]) == ["60/361", "116/641", "121/641", "151/941",
                                             "95/681", "163/1241"]
    assert df["correlation [%]"].tolist() == pytest.approx([97.0] * 6)
    assert df.iloc[0]["SSE [%] (paper)"] == 11.68 and df.iloc[5]["duration [s] (paper)"] == 4655
    assert df.iloc[0]["inputs"] == "z̈s" and df.iloc[5]["inputs"] == "z̈s, z̈uf, z̈1"
    for col in ("delays", "SSE", "SSE / Σt² [%]", "SSW", "duration [s]", "epochs", "stop reason"):
        assert col in df.columns
    with pytest.raises(ValueError, match="zs_d8"):
        tables.table4(records[:-1], COMBOS)

    csv, md = tmp_path / "t4.csv", tmp_path / "t4.md"
    tables.write_table(df, csv, md, "Table 4", ["N counts weights and biases."])
    back = pd.read_csv(csv)
    assert list(back["combo"]) == list(COMBOS)
    text = md.read_text()
    assert text.startswith("# Table 4") and "60/361" in text and "N counts" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t4.csv", "t4.md"]
