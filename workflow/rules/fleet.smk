# The fleet's rules (workflow/Snakefile.fleet). Paths under config["results_dir"].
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


rule all:
    input:
        [f"{FLEET}/map/{name}" for name in _fleet.MAP_FILES.values()],


if not config.get("network"):

    rule fleet_network:
        """No network given: links built from the reference days' own GPS tracks."""
        input:
            files=[r["path"] for d in FLEET_REF_DAYS for r in FLEET_BY_DAY[d]],
        output:
            f"{FLEET}/network.gpkg",
        params:
            cfg=FLEET_DRIVE_CFG,
            code=fleet_code("fleet_network.py"),
        log:
            f"{FLEET}/logs/fleet_network.log",
        conda:
            "../envs/roadpipe.yaml"
        script:
            "../scripts/fleet_network.py"


rule fleet_day_drives:
    """One day's pass files: each reconstructed with its vehicle's models, its GPS fixes
    checked for jumps and map-matched, its profile cut per link -> drives/<day>/<vehicle>/<name>/
    (status.json; pieces.nc when used). A file that cannot be used is refused in its status;
    the job succeeds."""
    input:
        files=lambda w: [r["path"] for r in FLEET_BY_DAY[w.day]],
        network=FLEET_NETWORK,
        models=fleet_day_models,
    output:
        directory(f"{FLEET}/drives/{{day}}"),
    params:
        rows=fleet_day_rows,
        vehicles=FLEET_VEHICLES,
        cfg=FLEET_DRIVE_CFG,
        code=fleet_code("fleet_day_drives.py"),
    group:
        "drives"
    log:
        f"{FLEET}/logs/fleet_day_drives/{{day}}.log",
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/fleet_day_drives.py"


rule fleet_references:
    """Each link's reference profile: the reference days' passes registered to each other and
    fused (roadpipe.fleet.incremental.build_references)."""
    input:
        drives=[f"{FLEET}/drives/{d}" for d in FLEET_REF_DAYS],
        network=FLEET_NETWORK,
    output:
        f"{FLEET}/references.nc",
    params:
        reference_days=FLEET_REF_DAYS,
        code=fleet_code("fleet_references.py"),
    log:
        f"{FLEET}/logs/fleet_references.log",
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/fleet_references.py"


rule fleet_day_summary:
    """One day's passes registered to the references and summarised: per piece its alignment
    and segment IRIs, per link and vehicle the profile sums, new localized events, the day's
    drives table -> days/<day>/."""
    input:
        drives=f"{FLEET}/drives/{{day}}",
        references=f"{FLEET}/references.nc",
        network=FLEET_NETWORK,
    output:
        directory(f"{FLEET}/days/{{day}}"),
    params:
        change=config.get("change"),
        code=fleet_code("fleet_day_summary.py"),
    group:
        "summaries"
    log:
        f"{FLEET}/logs/fleet_day_summary/{{day}}.log",
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/fleet_day_summary.py"


rule fleet_map:
    """Every day fused: the segments' GeoPackage/GeoJSON, links.csv, the offline HTML map,
    changes.csv, events.csv, rejected.csv, drives.csv (every file, its status and reason) and
    summary.json."""
    input:
        days=[f"{FLEET}/days/{d}" for d in FLEET_DAYS],
        network=FLEET_NETWORK,
    output:
        [f"{FLEET}/map/{name}" for name in _fleet.MAP_FILES.values()],
    params:
        cfg=FLEET_MAP_CFG,
        ignored=FLEET_IGNORED,
        code=fleet_code("fleet_map.py"),
    log:
        f"{FLEET}/logs/fleet_map.log",
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/fleet_map.py"
