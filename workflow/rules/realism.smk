# The realism scenario: drives that break what the simulator shares with itself, run through
# `roadpipe reconstruct` as a user runs it, scored against a truth file only the assessment reads.

#: The command's routes that a user can run (honest methods whose models the config trains),
#: with its defaults; and the candidates for the default with the distance scale estimated from
#: the accelerations (`--distance-scale auto`, name `<method>+scale`), to choose it by measurement.
REALISM_ROUTES = {p: {"method": m, "protocol": p} for (m, p), f in _methods.ROUTES.items()
                  if f in FAMILIES and not _methods.method(p).reads_true_profile
                  and not _methods.method(p).true_vehicle}
REALISM_ROUTES.update({f"{p}+scale": {**REALISM_ROUTES[p], "distance_scale": "auto"}
                       for p in ("range_linear", "kalman_selfcal") if p in REALISM_ROUTES})
# config realism.routes: the routes run (default: every one above)
_chosen = (config.get("realism") or {}).get("routes")
if _chosen is not None:
    _unknown = sorted(set(_chosen) - set(REALISM_ROUTES))
    if _unknown:
        raise ValueError(f"config realism.routes: unknown route(s) {', '.join(_unknown)} "
                         f"(known: {', '.join(REALISM_ROUTES)})")
    REALISM_ROUTES = {r: o for r, o in REALISM_ROUTES.items() if r in _chosen}


rule realism_drives:
    """The drives as the CSVs a logger writes, and their truth in a separate file."""
    output:
        records=directory(res("records", "realism")),
        truth=res("truth", "realism.nc"),
    params:
        spec=lambda w: plain({**{k: v for k, v in config["realism"].items() if k != "routes"},
                              "measured_profiles": [
            str(Path(workflow.basedir, p)) for p in config["realism"].get("measured_profiles", [])]}),
        vehicle=VEHICLE,
        dx_m=config["road"]["dx_m"],
        code=script_code("realism_drives.py"),
    log:
        log_("realism_drives"),
    benchmark:
        bench_("realism_drives")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/realism_drives.py"


rule realism_reconstruct:
    """`roadpipe reconstruct` (one route) on every realism drive, with its defaults."""
    input:
        records=res("records", "realism"),
        manifest=res("models", "MANIFEST.json"),
    output:
        directory(res("realism", "{route}")),
    wildcard_constraints:
        route="|".join(r.replace("+", r"\+") for r in REALISM_ROUTES) or "none",
    params:
        options=lambda w: {**REALISM_ROUTES[w.route], "segment_m": 100.0},
        code=script_code("realism_reconstruct.py"),
    threads: 1
    log:
        log_("realism_reconstruct_{route}"),
    benchmark:
        bench_("realism_reconstruct_{route}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/realism_reconstruct.py"


rule realism_assess:
    """Every route's outputs against the truth: band R reported and re-registered, IRI, class."""
    input:
        truth=res("truth", "realism.nc"),
        records=res("records", "realism"),
        routes=expand(res("realism", "{route}"), route=list(REALISM_ROUTES)),
    output:
        res("assessments", "realism.csv"),
    params:
        dx_m=config["road"]["dx_m"],
        band_m=plain(config["assessment"]["observable_band_m"]),
        assessment=plain({k: config["assessment"][k] for k in ("classify_band_cpm", "welch_nperseg")}),
        code=script_code("realism_assess.py"),
    log:
        log_("realism_assess"),
    benchmark:
        bench_("realism_assess")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/realism_assess.py"


rule realism_summary:
    """The realism tables (per method, per kind, worst drives, stationing) and figures."""
    input:
        res("assessments", "realism.csv"),
    output:
        md=res("tables", "realism.md"),
        summary_csv=res("tables", "realism.csv"),
        kinds_csv=res("tables", "realism_kinds.csv"),
        worst_csv=res("tables", "realism_worst.csv"),
        stationing_csv=res("tables", "realism_stationing.csv"),
        figures=expand(res("figures", "realism_{fig}.{ext}"), fig=["r", "iri"], ext=["png", "pdf"]),
    params:
        style=lambda w: _figure_style("realism"),
        code=script_code("realism_summary.py"),
    log:
        log_("realism_summary"),
    benchmark:
        bench_("realism_summary")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/realism_summary.py"
