# The fleet's settings and helpers (workflow/Snakefile.fleet includes this before
# rules/fleet.smk). Paths under config["results_dir"] (default results/fleet).
import json
from pathlib import Path

from roadpipe.applications import fleet as _fleet
from roadpipe.applications.workflow_support import code_hash

FLEET = config["results_dir"]
FLEET_REPO = Path(workflow.basedir).parent
FLEET_SRC = FLEET_REPO / "src" / "roadpipe"
FLEET_SCRIPTS = FLEET_REPO / "workflow" / "scripts"
# the pass files, found when the workflow starts: <drives_dir>/<YYYY-MM-DD>/<vehicle id>/<file>
FLEET_DRIVES, FLEET_IGNORED = _fleet.discover_drives(config["drives_dir"])
FLEET_BY_DAY = {}
for _row in FLEET_DRIVES:
    FLEET_BY_DAY.setdefault(_row["date"], []).append(_row)
FLEET_DAYS = sorted(FLEET_BY_DAY)
if not FLEET_DAYS:
    raise WorkflowError(f"fleet: no pass files under {config['drives_dir']} "
                        "(<YYYY-MM-DD>/<vehicle id>/<file>.csv|.nc)")
FLEET_REF_DAYS = _fleet.reference_days(FLEET_DAYS, int(config["reference_days"]))
FLEET_VEHICLES = _fleet.read_vehicles(config["vehicles"])
FLEET_NETWORK = config.get("network") or f"{FLEET}/network.gpkg"
# what a drive's processing depends on (not the map's or the change test's keys)
FLEET_DRIVE_CFG = json.loads(json.dumps({k: config.get(k) for k in ("matching", "cut", "logger")},
                                        sort_keys=True))
FLEET_MAP_CFG = json.loads(json.dumps({k: config.get(k) for k in ("segment_m", "change", "title")},
                                      sort_keys=True))


def fleet_code(script):
    return code_hash(FLEET_SCRIPTS / script, FLEET_SRC)


def fleet_day_rows(wildcards):
    return FLEET_BY_DAY[wildcards.day]


def fleet_day_models(wildcards):
    """The MANIFEST.json of each calibrated vehicle with a pass that day (retrained models
    rerun its days); a vehicle without calibration has none: its passes are refused."""
    vids = sorted({r["vehicle_id"] for r in FLEET_BY_DAY[wildcards.day]})
    return [str(Path(FLEET_VEHICLES[v]) / "MANIFEST.json") for v in vids if v in FLEET_VEHICLES]
