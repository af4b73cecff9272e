# The fleet's rules (workflow/Snakefile.fleet; settings and helpers in rules/fleet_common.smk).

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
        benchmark:
            f"{FLEET}/benchmarks/fleet_network.tsv"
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
    benchmark:
        f"{FLEET}/benchmarks/fleet_day_drives/{{day}}.tsv"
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
    benchmark:
        f"{FLEET}/benchmarks/fleet_references.tsv"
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
    benchmark:
        f"{FLEET}/benchmarks/fleet_day_summary/{{day}}.tsv"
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
    benchmark:
        f"{FLEET}/benchmarks/fleet_map.tsv"
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/fleet_map.py"
