"""The survey's per-drive exports of issue 14 (roadpipe.applications.survey.drive_exports, localized_table,
schema_error) on hand-made drive folders: no workflow run (tests/test_survey.py has the run)."""
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from roadpipe.physics import formats, road
from roadpipe import io
from roadpipe.applications import survey

ROOT = Path(__file__).resolve().parents[1]
BUMP_AT_M, BUMP_WIDTH_M = 150.0, 1.0


def _drive(folder: Path, bump_m: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """A drive folder as survey_drive leaves it: profile.csv of a class A road from 15.25 m
    (the range model's past taps) to 300 m, with a bump of ``bump_m`` over BUMP_WIDTH_M at
    BUMP_AT_M; returns the stations and elevations as profile.csv holds them."""
    folder.mkdir(parents=True, exist_ok=True)
    x, z = road.synthesize_profile(300.0, 0.25, road.gd_n0("A", "mean"), np.random.default_rng(3))
    z = z + road.pothole(x, start_m=BUMP_AT_M, width_m=BUMP_WIDTH_M, amplitude_m=bump_m)
    keep = x >= 15.25
    io.write_csv_columns(folder / "profile.csv", {"distance_m": x[keep], "elevation_m": z[keep]})
    p = io.read_csv_columns(folder / "profile.csv", ["distance_m", "elevation_m"])
    return p["distance_m"], p["elevation_m"]


#: lat/lon of the hand-made record: due north from (-25.7, 28.2), 1e-5 deg per metre
REC = SimpleNamespace(distance_m=np.array([0.0, 400.0]), lat=np.array([-25.7, -25.7 + 400e-5]),
                      lon=np.array([28.2, 28.2]))


def _cfg(**over):
    cfg = yaml.safe_load((ROOT / "config" / "survey.yaml").read_text())
    cfg.update(over)
    return cfg


def test_erd_round_trips_to_profile_csv(tmp_path):
    """profile_format: erd -> profile.erd that formats.read_erd reads back as profile.csv's
    stations and (exactly) its elevations; csv removes a stale one."""
    x, z = _drive(tmp_path / "d")
    out = survey.drive_exports("d", tmp_path / "d", REC, _cfg(profile_format="erd"))
    assert out["erd"]
    erd = formats.read_erd(tmp_path / "d" / survey.ERD_FILE)
    assert erd.labels == ["elevation_est"] and len(erd.tracks) == 1
    assert np.array_equal(erd.tracks[0], z)
    assert np.allclose(erd.distance_m, x, rtol=0, atol=1e-9)
    survey.drive_exports("d", tmp_path / "d", REC, _cfg(profile_format="csv"))
    assert not (tmp_path / "d" / survey.ERD_FILE).exists()


def test_localized_table_finds_the_bump(tmp_path):
    """A 5 cm bump on a class A road: with the survey's default localized settings one
    exceedance, over the bump, in the drive's localized.csv and in the network table, with
    lat/lon at its ends; the same road without the bump has none."""
    cfg = _cfg()
    x, _ = _drive(tmp_path / "bump")
    n = survey.drive_exports("bump", tmp_path / "bump", REC, cfg)["exceedances"]
    _drive(tmp_path / "flat", bump_m=0.0)
    assert survey.drive_exports("flat", tmp_path / "flat", REC, cfg)["exceedances"] == 0
    statuses = []
    for d in ("bump", "flat"):
        io.write_json(tmp_path / d / "status.json", {"file": f"{d}.csv", "status": "ok",
                                                     "km": (x[-1] - x[0]) / 1000.0})
        statuses.append(tmp_path / d / "status.json")
    io.write_json(tmp_path / "bad" / "status.json", {"file": "bad.csv", "status": "refused",
                                                     "reason": "x"})
    statuses.append(tmp_path / "bad" / "status.json")
    s = survey.localized_table(statuses, tmp_path / "localized.csv", tmp_path / "localized.json",
                               cfg["localized"])
    rows = survey._read_rows(tmp_path / "localized.csv")
    assert n == 1 and len(rows) == 1 and tuple(rows[0]) == survey.LOCALIZED_COLUMNS
    e = rows[0]
    assert e["drive"] == "bump" and e["segment"] == "1"     # 115.25-215.25 m: the second
    base = cfg["localized"]["base_m"]
    assert float(e["start_m"]) < BUMP_AT_M < BUMP_AT_M + BUMP_WIDTH_M < float(e["end_m"])
    assert float(e["end_m"]) - float(e["start_m"]) < base + BUMP_WIDTH_M + 4.0
    assert abs(float(e["peak_at_m"]) - BUMP_AT_M) < base
    assert float(e["peak_m_per_km"]) > cfg["localized"]["threshold_m_per_km"]
    for end in ("start", "end"):
        assert float(e[f"{end}_lat"]) == pytest.approx(-25.7 + float(e[f"{end}_m"]) * 1e-5, abs=1e-9)
    assert s["exceedances"] == 1 and s["drives_ok"] == 2 and s["drives_with_exceedances"] == 1
    assert s["max_peak_drive"] == "bump" and 0 < s["percent_of_length"] < 5
    assert json.loads((tmp_path / "localized.json").read_text())["exceedances"] == 1


def test_bad_config_value_is_one_line():
    """The schema's refusal as one line naming the key (the workflow raises it; the dry run
    in tests/test_survey.py checks the printed line)."""
    from snakemake.exceptions import WorkflowError
    from snakemake.utils import validate

    schema = str(ROOT / "workflow" / "schemas" / "survey.schema.yaml")
    for change, line in (
            ({"profile_format": "pdf"},
             "survey config: profile_format: 'pdf' is not one of ['csv', 'erd']"),
            ({"localized": {"threshold_m_per_km": 0}},
             "survey config: localized.threshold_m_per_km: 0 is less than or equal to the "
             "minimum of 0"),
            ({"localized": {"treshold_m_per_km": 3}},
             "survey config: localized: Additional properties are not allowed "
             "('treshold_m_per_km' was unexpected)")):
        with pytest.raises(WorkflowError) as exc:
            validate(_cfg(**change), schema)
        assert survey.schema_error(exc.value) == line
    cfg = _cfg()
    del cfg["localized"], cfg["profile_format"]
    validate(cfg, schema)                                  # an older config: the defaults
    assert cfg["profile_format"] == "csv" and cfg["localized"] == survey.LOCALIZED_DEFAULTS
