"""The fleet application's pieces that need no models: the drives folder's layout, GPS jumps,
duplicates, the vehicles config, the command it runs."""
import numpy as np
import pytest

from roadpipe.applications import fleet
from roadpipe.io import InputError


def test_drives_found_by_day_and_vehicle_and_strays_listed(tmp_path):
    for rel in ("2026-03-02/car/a.csv", "2026-03-02/car/b.nc", "2026-03-02/bus/c.csv.gz",
                "2026-03-03/car/d.csv", "2026-03-02/car/notes.txt", "2026-03-02/loose.csv",
                "misc/car/e.csv", "2026-02-30/car/f.csv"):
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("x")
    rows, ignored = fleet.discover_drives(tmp_path)
    assert [(r["date"], r["vehicle_id"], r["name"]) for r in rows] == [
        ("2026-03-02", "bus", "c"), ("2026-03-02", "car", "a"), ("2026-03-02", "car", "b"),
        ("2026-03-03", "car", "d")]
    text = "\n".join(ignored)
    for stray in ("notes.txt", "loose.csv", "misc", "2026-02-30"):
        assert stray in text, (stray, text)
    with pytest.raises(InputError, match="not a directory"):
        fleet.discover_drives(tmp_path / "nothing")


def test_gps_jump_found_and_its_fixes_dropped():
    t = np.arange(60.0)
    x, y = 15.0 * t, np.zeros(60)
    x[20:40] += 300.0                       # a 300 m jump for 20 s, then back
    bad = fleet.gps_jumps(t, x, y, np.full(60, 54.0))
    assert bad[20:40].all() and not bad[:20].any() and not bad[40:].any()
    assert not fleet.gps_jumps(t, 15.0 * t, y, np.full(60, 54.0)).any()


def test_duplicates_marked_across_calls():
    st = [{"drive": "d1/a", "file": "a", "sha256": "s1", "status": "ok"},
          {"drive": "d1/b", "file": "b", "sha256": "s1", "status": "ok"},
          {"drive": "d1/c", "file": "c", "sha256": "s2", "status": "refused"}]
    seen = {}
    out = fleet.mark_duplicates(st, seen)
    assert [s["status"] for s in out] == ["ok", "duplicate", "refused"]
    assert "d1/a" in out[1]["reason"]
    later = fleet.mark_duplicates([{"drive": "d2/x", "file": "x", "sha256": "s1",
                                    "status": "partial"}], seen)
    assert later[0]["status"] == "duplicate"


def test_vehicles_from_a_mapping_or_a_file(tmp_path):
    assert fleet.read_vehicles({"car": {"models": "m/car"}}) == {"car": "m/car"}
    f = tmp_path / "vehicles.yaml"
    f.write_text("vehicles:\n  bus: {models: models/bus}\n  van: {models: /abs/van}\n")
    assert fleet.read_vehicles(str(f)) == {"bus": str(tmp_path / "models" / "bus"),
                                           "van": "/abs/van"}
    f.write_text("cars: 1\n")
    with pytest.raises(InputError, match="no 'vehicles:'"):
        fleet.read_vehicles(str(f))
    with pytest.raises(InputError, match="needs models"):
        fleet.read_vehicles({"car": {"model": "x"}})
    with pytest.raises(InputError, match="not found"):
        fleet.read_vehicles(str(tmp_path / "none.yaml"))


def test_the_command_runs_the_fleet_workflow():
    cmd = fleet.workflow_command(["mine.yaml"], 3, True, ["--executor", "slurm"])
    assert cmd[cmd.index("-s") + 1].endswith("workflow/Snakefile.fleet")
    assert cmd[cmd.index("-j") + 1] == "3" and "-n" in cmd and "--keep-going" in cmd
    assert cmd[-2:] == ["--configfile", "mine.yaml"]
    assert cmd.index("all") < cmd.index("--executor")     # not swallowed by a many-valued option
    with pytest.raises(InputError, match="--jobs"):
        fleet.workflow_command([], 0)
    line = fleet.summary_line({"days": 2, "drives": 5, "drives_by_status": {"ok": 3, "refused": 2},
                               "km_of_road_reconstructed": 9.5, "segments_with_iri": 40,
                               "segments": 50, "segments_deteriorated": 1, "events": 0},
                              "out/map.html")
    assert line.startswith("roadpipe fleet: 2 days, 5 drives (3 ok, 2 refused), 9.5 km")


def test_the_fleet_config_validates_and_every_key_is_documented():
    from pathlib import Path

    import yaml

    from roadpipe.applications.specs import validate_config

    root = Path(__file__).resolve().parents[1]
    cfg = yaml.safe_load((root / "config" / "fleet.yaml").read_text())
    validate_config(dict(cfg), root / "workflow" / "schemas" / "fleet.schema.yaml", "fleet config")
    text = (root / "config" / "README.md").read_text()
    section = text[text.index("## The fleet config"):]
    for key, value in cfg.items():
        if key not in ("results_dir", "title"):
            assert f"`{key}`" in section, key
        for sub in (value if isinstance(value, dict) else {}):
            assert f"`{sub}`" in section, f"{key}.{sub}"
    with pytest.raises(InputError, match="unknown key cut.margin"):
        validate_config({**cfg, "cut": {"margin": 5}},
                        root / "workflow" / "schemas" / "fleet.schema.yaml", "fleet config")
