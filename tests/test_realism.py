"""The realism scenario: drawn drives, what a logger writes, and the scoring."""
import numpy as np
import pytest

from roadpipe.applications import realism
from roadpipe.applications import realism_assessment as ra
from roadpipe.physics import road, vehicle
from roadpipe.reconstruction import readers

SPEC = {"drives": 12, "length_m": 320.0, "gps_length_m": 400.0,
        "measured_profiles": ["tests/data/erpug/low_dx_50mm.txt"]}


def test_every_kind_is_drawn_once_and_seeds_reproduce():
    drawn = realism.draw_drives(SPEC)
    assert [d["kind"] for d in drawn] == list(realism.KINDS)
    assert drawn == realism.draw_drives(SPEC)
    assert drawn[0] != realism.draw_drives({**SPEC, "seed": 1})[0]
    with pytest.raises(ValueError, match="unknown key"):
        realism.settings({"drive": 3})


@pytest.mark.parametrize("kind", ["gps", "slow", "one_channel", "truck"])
def test_a_drive_is_written_as_a_logger_writes_it_without_its_truth(tmp_path, kind):
    spec = realism.settings(SPEC)
    d = realism.draw_drive(spec, realism.KINDS.index(kind))
    cols, truth = realism.simulate_drive(d, spec, vehicle.load_parameters("haul_truck"), 0.25)
    path = realism.write_drive(tmp_path / "drive.csv", cols)
    header = path.read_text().splitlines()[0].split(",")
    assert not {"distance_m", "road_front_m", "road_rear_m"} & set(header)
    assert set(d["channels"]) <= set(header)
    assert ("lat" in header) == (kind == "gps")
    assert truth["distance_m"][-1] >= d["length_m"] - 1.0
    if kind == "slow":
        assert (truth["speed_kmh"] < 10.0).any()
    rec = readers.read_record(path, d["channels"], per_sample_speed=True)
    assert rec.distance_m[-1] > 0.9 * truth["distance_m"][-1]


def test_registration_recovers_a_known_scale_and_offset():
    x, z = road.synthesize_profile(610.0, 0.25, road.gd_n0("C"), 3, amplitudes="random")
    xr = np.arange(0.0, 590.0, 0.25)
    est = np.interp(1.012 * xr + 3.3, x, z)
    est[800:900] = np.nan                            # a masked stretch
    reg = ra.register(xr, est, x, z, 0.25)
    assert reg["scale"] == pytest.approx(1.012, abs=2e-4)
    assert reg["offset_m"] == pytest.approx(3.3, abs=0.3)
    assert reg["r_band"] > 0.98


def test_a_refused_drive_counts_as_a_failure():
    import pandas as pd

    m = ra.score_drive(None, np.arange(10.0), np.zeros(10), 0.25)
    assert m["status"] == "refused" and m["r_band_reported"] == 0.0 and np.isinf(m["iri_error_pct"])
    row = {"route": "x", "drive": "d", "kind": "k", "iso_class": "C", "error": "refused", "has_gps": False,
           "stationing_error_pct": np.nan, **m}
    row["segment_errors_pct"] = "[Infinity]"
    ok = {**row, "status": "ok", "r_band_reported": 0.99, "r_band_registered": 0.99,
          "iri_error_pct": 1.0, "segment_errors_pct": "[1.0]", "error": ""}
    summary = ra.summary_rows(pd.DataFrame([row, ok]))[0]
    assert summary["refused"] == 1 and np.isinf(summary["iri_abs_error_p90_pct"])
    assert ra.worst_rows(pd.DataFrame([row, ok]))[0]["note"] == "refused"


def test_the_truth_file_states_units_and_what_made_it(tmp_path):
    from roadpipe import io

    spec = realism.settings({**SPEC, "drives": 2, "kinds": ["gps", "slow"]})
    drawn = realism.draw_drives(spec)
    params = vehicle.load_parameters("haul_truck")
    truths = [realism.simulate_drive(d, spec, params, 0.25)[1] for d in drawn]
    path = io.write_netcdf(realism.truth_dataset(drawn, truths, spec, params), tmp_path / "truth.nc")
    ds = io.read_netcdf(path, kind="realism_truth")
    assert list(ds["kind"].values) == ["gps", "slow"]
    assert ds["true_distance_m"].attrs["units"] == "m" and "parameters_json" in ds.attrs
