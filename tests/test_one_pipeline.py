"""The report measures what users run: drives of the CI workflow run, exported as the CSV a
user would give, through ``roadpipe reconstruct`` with every honest method, against what the
workflow's rule ``reconstruct`` and its assessment recorded for the same drives.

Both call :func:`roadpipe.reconstruction.pipeline.reconstruct_record` on a
:class:`~roadpipe.reconstruction.methods.Reconstructor` built by
:func:`~roadpipe.reconstruction.methods.build`; this test holds them equal (profile to 1e-9
relative, IRI, ISO class and the IRI interval), so a setting or a step that one of them changes
alone fails here.
"""
import json

import numpy as np
import pytest
import yaml

from roadpipe import io
from roadpipe.applications import reconstruct
from roadpipe.reconstruction import methods

pytestmark = pytest.mark.workflow

SCENARIO = "generalisation"
#: Drives of the scenario exported (a handful: the Kalman route costs ~1 s a drive).
DRIVES = 3
RTOL = 1e-9


@pytest.fixture(scope="module")
def run(ci_local_run):
    results = ci_local_run["results"]
    cfg = {}
    for path in ci_local_run["configs"]:
        _merge(cfg, yaml.safe_load(open(path)) if "ci.yaml" in str(path) else {})
    base = yaml.safe_load(open(ci_local_run["configs"][0].parent / "config.yaml"))
    _merge(base, cfg)
    responses = io.read_netcdf(results / "responses" / "test" / f"{SCENARIO}.nc")
    assessment = io.read_netcdf(results / "assessments" / f"{SCENARIO}.nc")
    return results, base, responses, assessment


def _merge(into: dict, other: dict) -> None:
    for k, v in other.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = v


def _export(responses, r: int, path) -> None:
    """Drive ``r`` as a user's CSV: stations, every acceleration, the speed at each station,
    all at full precision."""
    x = responses["distance_m"].values
    cols = {"distance_m": x}
    cols.update({k: responses[k].values[r] for k in responses.data_vars if str(k).startswith("accel_")})
    varying = "varying_speed" in responses.coords and bool(responses["varying_speed"].values[r])
    cols["speed_kmh"] = (responses["speed_at_distance_kmh"].values[r] if varying
                         else np.full(x.size, float(responses["speed_kmh"].values[r])))
    io.write_csv_columns(path, cols, fmt="%.17g")


def _drives(responses) -> list[int]:
    """The first drives, and a drive at varying speed if the set has one."""
    picks = list(range(min(DRIVES, responses.sizes["record"])))
    if "varying_speed" in responses.coords:
        varying = np.flatnonzero(responses["varying_speed"].values)
        if varying.size and not set(varying) & set(picks):
            picks[-1] = int(varying[0])
    return picks


HONEST = [m for m in methods.REGISTRY if m.honest]


def test_every_honest_method_is_offered_by_the_command():
    assert {m.name for m in HONEST} == {p for (_, p) in methods.ROUTES}


@pytest.mark.parametrize("method", HONEST, ids=lambda m: m.name)
def test_command_equals_workflow(run, method, tmp_path):
    results, cfg, responses, assessment = run
    rc_path = results / "reconstructions" / SCENARIO / f"{method.family}.nc"
    ds = io.read_netcdf(rc_path)
    if method.name not in ds["protocol"].values.tolist():
        pytest.skip(f"{method.name} is not run on {SCENARIO} by this config")
    kwargs = dict(models_dir=results / "models", method=method.command, protocol=method.name,
                  allow_extrapolation=True, figures=False, netcdf=False)
    if method.family == "kalman":
        from roadpipe.physics import vehicle

        kcfg = cfg["baselines"]["kalman"]
        nominal = vehicle.nominal_parameters(vehicle.load_parameters(cfg["vehicle"]),
                                             **kcfg["nominal"])
        vfile = tmp_path / "nominal.yaml"
        vfile.write_text(yaml.safe_dump(nominal))
        kwargs.update(vehicle=str(vfile), noise_to_signal=kcfg["noise_to_signal"],
                      selfcal_segment_m=kcfg["selfcal_segment_m"])
    sub = ds.sel(protocol=method.name)
    a = assessment.sel(protocol=method.name, selection="psd_consistency")
    checked = 0
    for r in _drives(responses):
        if sub["refusal"].values[r]:
            continue
        csv = tmp_path / f"drive{r}.csv"
        _export(responses, r, csv)
        got = {}
        summary = reconstruct.run(csv, tmp_path / f"out{r}", seed=r, profile_out=got, **kwargs)
        net = str(sub["chosen_network"].values[r])
        want = sub["elevation_est_m"].sel(network=net).values[r]
        ok = np.isfinite(want)
        x = responses["distance_m"].values[ok]
        np.testing.assert_array_equal(got["distance_m"], x)
        scale = float(np.max(np.abs(want[ok])))
        np.testing.assert_allclose(got["elevation_m"], want[ok], rtol=0, atol=RTOL * scale,
                                   err_msg=f"{method.name} drive {r}")
        assert summary["model"]["class"] in (net, None) or net == "ALL"
        assert summary["iri_m_per_km"] == pytest.approx(float(a["iri_est_m_per_km"].values[r]),
                                                        rel=RTOL)
        assert summary["iso_class"] == str(a["class_est"].values[r])
        if method.family == "kalman":
            iv = summary["iri_interval_m_per_km"]
            low = "iri_cal_low_m_per_km" if "calibration" in iv else "iri_low_m_per_km"
            high = low.replace("low", "high")
            assert iv["low"] == pytest.approx(float(sub[low].values[r]), rel=RTOL)
            assert iv["high"] == pytest.approx(float(sub[high].values[r]), rel=RTOL)
        checked += 1
    assert checked >= 2, f"{method.name}: fewer than 2 drives compared"


def test_negative_control_a_changed_setting_is_seen(run, tmp_path):
    """The comparison can fail: the same drive with another seed of the posterior draws moves
    the Kalman route's IRI interval away from the workflow's."""
    results, cfg, responses, _ = run
    ds = io.read_netcdf(results / "reconstructions" / SCENARIO / "kalman.nc")
    from roadpipe.physics import vehicle

    kcfg = cfg["baselines"]["kalman"]
    nominal = vehicle.nominal_parameters(vehicle.load_parameters(cfg["vehicle"]), **kcfg["nominal"])
    vfile = tmp_path / "nominal.yaml"
    vfile.write_text(yaml.safe_dump(nominal))
    csv = tmp_path / "drive0.csv"
    _export(responses, 0, csv)
    summary = reconstruct.run(csv, tmp_path / "out", models_dir=results / "models",
                              method="kalman", protocol="kalman", seed=12345, vehicle=str(vfile),
                              noise_to_signal=kcfg["noise_to_signal"],
                              selfcal_segment_m=kcfg["selfcal_segment_m"], figures=False,
                              netcdf=False)
    want = float(ds["iri_low_m_per_km"].sel(protocol="kalman").values[0])
    assert summary["iri_interval_m_per_km"]["low"] != pytest.approx(want, rel=RTOL)
    assert json.dumps(summary)          # the summary stays JSON
