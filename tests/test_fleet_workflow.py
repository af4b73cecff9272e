"""The fleet workflow (workflow/Snakefile.fleet) through ``roadpipe fleet run`` on the tiny
simulated fleet (tests/conftest.py): the map and its tables are made; every bad input is a
row of drives.csv with its one-line reason and the rest of the map is still made; adding a day
runs that day's two jobs and the map, nothing else; the command and the workflow are one
(after the command, snakemake has nothing left to do)."""
import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from roadpipe.applications import fleet
from roadpipe.applications.fleet_simulate import true_vehicles
from roadpipe.fleet import fleet_example as fe

pytestmark = pytest.mark.workflow
ROOT = Path(__file__).resolve().parents[1]


def _rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _smk(cfg, *args):
    return subprocess.run([sys.executable, "-m", "snakemake", "-s", "workflow/Snakefile.fleet",
                           "-j2", *args, "all", "--configfile", str(cfg)], cwd=ROOT,
                          capture_output=True, text=True, timeout=1200)


def test_map_and_tables_made_and_the_summary_line_printed(fleet_tiny):
    out = fleet_tiny["results"] / "map"
    for name in fleet.MAP_FILES.values():
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["days"] == 2 and summary["segments_with_iri"] >= 5   # ~4 km of good passes
    assert fleet_tiny["proc"].stdout.strip().splitlines()[-1].startswith(
        "roadpipe fleet: 2 days, ")
    links = _rows(out / "links.csv")
    assert any(float(r["iri_m_per_km"]) > 0 for r in links if r["iri_m_per_km"])
    html = (out / "map.html").read_text()
    assert "leaflet" in html.lower() and "unpkg.com" not in html   # offline: Leaflet inlined


def test_every_bad_input_listed_with_its_reason(fleet_tiny):
    drives = {Path(r["file"]).name: r for r in _rows(fleet_tiny["results"] / "map" / "drives.csv")}
    files = sorted(p.name for p in (fleet_tiny["fleet"] / "drives").rglob("*.nc"))
    assert sorted(drives) == files                       # every file once
    bad = _rows(fleet_tiny["fleet"] / "truth" / "bad_inputs.csv")
    expect = {"gps_jump": ("partial", "GPS jump"), "off_network": ("refused", "off the network"),
              "uncalibrated": ("refused", "has no calibration"),
              "duplicate": ("duplicate", "the same bytes as"),
              "truncated": ("refused", ""), "garbage": ("refused", "")}
    assert {b["kind"] for b in bad} >= {"gps_jump", "off_network", "uncalibrated", "duplicate"}
    for b in bad:
        row = drives[Path(b["file"]).name]
        status, text = expect[b["kind"]]
        assert row["status"] == status and text in row["reason"], (b, row)
        assert len(row["reason"].splitlines()) == 1 and row["reason"]
    ok = [r for r in drives.values() if r["status"] == "ok"]
    assert len(ok) >= 3


def test_adding_a_day_runs_that_day_and_the_map(fleet_tiny):
    fe.write_fleet(fleet_tiny["spec"], fleet_tiny["fleet"], true_vehicles(), days=[2])
    dry = _smk(fleet_tiny["config"], "-n")
    assert dry.returncode == 0, dry.stderr[-3000:]
    stats = (dry.stdout + dry.stderr).split("Job stats:")[1].split("total")[0]
    counts = dict(line.split() for line in stats.splitlines()
                  if len(line.split()) == 2 and line.split()[1].isdigit())
    assert counts == {"fleet_day_drives": "1", "fleet_day_summary": "1", "fleet_map": "1",
                      "all": "1"}, dry.stdout
    proc = subprocess.run([sys.executable, "-m", "roadpipe", "fleet", "run", "--configfile",
                           str(fleet_tiny["config"])], cwd=ROOT, capture_output=True, text=True,
                          timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip().splitlines()[-1].startswith("roadpipe fleet: 3 days, ")
    # the command ran the workflow's own target: nothing is left for snakemake to do
    again = _smk(fleet_tiny["config"], "-n")
    assert "Nothing to be done" in again.stdout + again.stderr, again.stdout[-2000:]


def test_a_wrong_config_key_is_refused_in_one_line(fleet_tiny, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(fleet_tiny["config"].read_text() + "matching: {noise: 5}\n")
    proc = _smk(bad, "-n")
    assert proc.returncode != 0
    text = proc.stdout + proc.stderr
    assert "fleet config: unknown key matching.noise (did you mean noise_m?)" in text, text[-2000:]
