# The survey's rules (workflow/Snakefile.survey; settings and helpers in rules/survey_common.smk).
# the example's calibration stretch: only without calibration_files
if SURVEY_EXAMPLE_USE["calibration"]:

    rule survey_calibration_logs:
        """The example's calibration drives (config calibration; roadpipe.applications.survey_example.calibration_files):
        the "profilometer" profile of a known road and one logger file of the TRUE car per run over
        it (same writer as the survey files): one run at calibration.speed_kmh, or calibration.runs."""
        output:
            runs=[e["logger"] for e in SURVEY_EXAMPLE_CAL],
            profile=SURVEY_EXAMPLE_CAL[0]["profile"],
        params:
            cfg=SURVEY_CFG,
            vehicle=SURVEY_TRUE_VEHICLE,
            code=survey_code("survey_calibration_logs.py"),
        log:
            sres("logs", "survey_calibration_logs.log"),
        benchmark:
            sbench("survey_calibration_logs")
        conda:
            "../envs/roadpipe.yaml"
        script:
            "../scripts/survey_calibration_logs.py"


rule survey_calibrate:
    """The NOMINAL vehicle calibrated on the known road (roadpipe.estimators.selfcal.calibrate_on_known_road,
    as roadpipe calibrate; several runs: each on its own, the factors combined,
    roadpipe.applications.survey_model.calibrate) -> models/vehicle/calibrated.yaml + survey/calibration.json
    (factors, residuals, warnings). The manifest lists it once survey_model has written the
    manifest."""
    input:
        loggers=SURVEY_CAL_LOGGERS,
        profiles=SURVEY_CAL_PROFILES,
    output:
        vehicle=sres("models", "vehicle", "calibrated.yaml"),
        summary=sres("survey", "calibration.json"),
        normalised=([sres("calibration", "normalised.csv")] if len(SURVEY_CAL_SET) == 1 else
                    [sres("calibration", f"normalised_{k:02d}.csv")
                     for k in range(len(SURVEY_CAL_SET))]),
    params:
        cfg=SURVEY_CFG,
        vehicle=SURVEY_VEHICLE,
        offsets=SURVEY_CAL_OFFSETS,
        code=survey_code("survey_calibrate.py"),
    log:
        sres("logs", "survey_calibrate.log"),
    benchmark:
        sbench("survey_calibrate")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/survey_calibrate.py"


rule survey_training:
    """Simulated drives of the CALIBRATED vehicle across its operating range (responses netCDF)."""
    input:
        vehicle=sres("models", "vehicle", "calibrated.yaml"),
    output:
        sres("training", "responses.nc"),
    params:
        cfg=SURVEY_CFG,
        code=survey_code("survey_training.py"),
    log:
        sres("logs", "survey_training.log"),
    benchmark:
        sbench("survey_training")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/survey_training.py"


rule survey_model:
    """RangeLinear fitted on the training drives (the simulated ones and, with
    training.include_calibration_drives, the calibration drives, each aligned by its run's
    fitted offset_m) -> models/range_linear/ALL.npz + MANIFEST.json,
    then the calibrated vehicle registered in the manifest (after write_manifest, which
    rewrites it), so roadpipe reconstruct --method kalman --models <dir> starts from it."""
    input:
        responses=sres("training", "responses.nc"),
        vehicle=sres("models", "vehicle", "calibrated.yaml"),
        calibration=sres("survey", "calibration.json"),
        # training.include_calibration_drives: the calibration drives are training drives too
        cal_loggers=SURVEY_CAL_LOGGERS,
        cal_profiles=SURVEY_CAL_PROFILES,
    output:
        model=sres("models", "range_linear", "ALL.npz"),
        manifest=sres("models", "MANIFEST.json"),
    params:
        cfg=SURVEY_CFG,
        code=survey_code("survey_model.py"),
    log:
        sres("logs", "survey_model.log"),
    benchmark:
        sbench("survey_model")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/survey_model.py"


# vehicle: unknown: no calibration of a vehicle, no simulated training drives; these rules
# make the models directory and survey/calibration.json instead of survey_calibrate ->
# survey_training -> survey_model (ruleorder: they write the same files).
if SURVEY_UNKNOWN:
    ruleorder: survey_model_unknown > survey_model
    ruleorder: survey_model_unknown > survey_calibrate

    rule survey_model_unknown:
        """RangeLinear trained on the calibration drives alone, offsets and a held-out check
        leave one out (roadpipe.applications.survey_model.fit_calibration_model) -> models/range_linear/ALL.npz +
        MANIFEST.json ("vehicle": {"model": "unknown"}: no vehicle) + survey/calibration.json."""
        input:
            loggers=SURVEY_CAL_LOGGERS,
            profiles=SURVEY_CAL_PROFILES,
        output:
            model=sres("models", "range_linear", "ALL.npz"),
            manifest=sres("models", "MANIFEST.json"),
            summary=sres("survey", "calibration.json"),
        params:
            cfg=SURVEY_CFG,
            offsets=SURVEY_CAL_OFFSETS,
            code=survey_code("survey_model_unknown.py"),
        log:
            sres("logs", "survey_model_unknown.log"),
        benchmark:
            sbench("survey_model_unknown")
        conda:
            "../envs/roadpipe.yaml"
        script:
            "../scripts/survey_model_unknown.py"


# the example's logger files: only without survey_files
if SURVEY_EXAMPLE_USE["survey"]:

    rule survey_logs:
        """The example's logger files (roadpipe.applications.survey.example_files: survey, repeat, malformed),
        simulated from the example's TRUE car (the user's "logger files")."""
        output:
            logger=sres("example", "logger", "{drive}.csv"),
            truth=sres("example", "truth", "{drive}.csv"),
        wildcard_constraints:
            drive=r"drive_\d+",
        params:
            cfg=SURVEY_CFG,
            vehicle=SURVEY_TRUE_VEHICLE,
            index=lambda w: int(w.drive.split("_")[1]),
            code=survey_code("survey_logs.py"),
        log:
            sres("logs", "survey_logs_{drive}.log"),
        benchmark:
            sbench("survey_logs_{drive}")
        conda:
            "../envs/roadpipe.yaml"
        script:
            "../scripts/survey_logs.py"


for _batch, _drives in SURVEY_BATCHES.items():

    rule:
        """A batch of drives (a logger file, or the back-to-back files of one trip joined:
        logger.join), each: read_logger -> the record in memory ->
        reconstruct.run -> segments.csv, localized.csv and, with profile_format: erd,
        profile.erd (roadpipe.applications.survey.process_drive; its own folder drives/<drive>/).

        Declared outputs: each drive's status.json, written whatever the file holds. A file
        read_logger or the reconstruction refuses (one-line InputError) is a result, not a
        failure: status "refused" with the reason, the line printed once on stderr, no
        segments.csv — so one bad file neither fails the batch nor holds up survey_table
        (roadpipe.applications.survey.run_drive). On success status "ok" with km and seconds, and
        segments.csv beside it. Any other error fails the batch's job.

        Alone in its group (survey_drives; a Slurm job of its own): with the example's logger
        simulations (survey_logs) in it, a batch's group job asked one core per simulation that
        could run in parallel (Snakemake sums them), more than a node may have (3 of 2 on the
        test's node: pending for ever, reason PartitionConfig).
        """
        name:
            _batch
        input:
            logger=[f for d in _drives for f in survey_logger(d)],
            model=sres("models", "range_linear", "ALL.npz"),
            manifest=sres("models", "MANIFEST.json"),
        output:
            status=[sres("drives", d, "status.json") for d in _drives],
        params:
            cfg=SURVEY_DRIVE_CFG,
            models_dir=lambda w, input: str(Path(input.manifest).parent),
            drives=list(_drives),
            # each drive's logger files (one, or the back-to-back files of one trip)
            files=[survey_logger(d) for d in _drives],
            out_dirs=[sres("drives", d) for d in _drives],
            code=survey_code("survey_drive.py"),
        log:
            sres("logs", f"{_batch}.log"),
        benchmark:
            sbench(_batch)
        group:
            "survey_drives"
        conda:
            "../envs/roadpipe.yaml"
        script:
            "../scripts/survey_drive.py"


rule survey_table:
    """Every drive's status (survey/drives.csv: file, status, reason, km, segments, files) and every
    100 m segment of the ok ones: one CSV and GeoJSON LineStrings."""
    input:
        expand(sres("drives", "{drive}", "status.json"), drive=SURVEY_FILES),
    output:
        table=report(sres("survey", "segments.csv"), caption="../report/survey_segments.rst",
                     category=SURVEY_REPORT, subcategory="Tables", labels={"table": "segments"}),
        geojson=sres("survey", "segments.geojson"),
        drives=report(sres("survey", "drives.csv"), caption="../report/survey_drives.rst",
                      category=SURVEY_REPORT, subcategory="Tables", labels={"table": "drives"}),
    params:
        code=survey_code("survey_table.py"),
    log:
        sres("logs", "survey_table.log"),
    benchmark:
        sbench("survey_table")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/survey_table.py"


rule survey_localized:
    """Every localized-roughness exceedance of the ok drives (each drive's localized.csv:
    continuous IRI over localized.base_m above localized.threshold_m_per_km, written by
    survey_drive_<k>) in one table, with a summary (count, length, share of the km, highest peak)
    -- roadpipe.applications.survey.localized_table."""
    input:
        expand(sres("drives", "{drive}", "status.json"), drive=SURVEY_FILES),
    output:
        csv=report(sres("survey", "localized.csv"), caption="../report/survey_localized.rst",
                   category=SURVEY_REPORT, subcategory="Tables", labels={"table": "localized"}),
        summary=sres("survey", "localized.json"),
    params:
        localized=_survey.localized_config(config),
        code=survey_code("survey_localized.py"),
    log:
        sres("logs", "survey_localized.log"),
    benchmark:
        sbench("survey_localized")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/survey_localized.py"


rule survey_repeatability:
    """Every pair of drives over the same stretch (segment ends within repeatability.tolerance_m
    by lat/lon): per-segment IRI of both, and the summary (count, median |difference| %,
    correlation, ISO 5725 repeatability limit) — roadpipe.applications.survey.repeatability_summary."""
    input:
        table=sres("survey", "segments.csv"),
    output:
        csv=report(sres("survey", "repeatability.csv"), caption="../report/survey_repeatability.rst",
                   category=SURVEY_REPORT, subcategory="Tables", labels={"table": "repeatability"}),
        summary=sres("survey", "repeatability.json"),
    params:
        tolerance_m=float(config["repeatability"]["tolerance_m"]),
        code=survey_code("survey_repeatability.py"),
    log:
        sres("logs", "survey_repeatability.log"),
    benchmark:
        sbench("survey_repeatability")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/survey_repeatability.py"


rule survey_figures:
    """IRI along each drive, IRI per ISO class, lat/lon map coloured by IRI (roadpipe.applications.plots)."""
    input:
        table=sres("survey", "segments.csv"),
    output:
        iri_along=report(sres("survey", "figures", "iri_along.png"),
                         caption="../report/survey_iri_along.rst", category=SURVEY_REPORT,
                         subcategory="Figures", labels={"figure": "IRI along each drive"}),
        iri_by_class=report(sres("survey", "figures", "iri_by_class.png"),
                            caption="../report/survey_iri_by_class.rst", category=SURVEY_REPORT,
                            subcategory="Figures", labels={"figure": "IRI per ISO class"}),
        map=report(sres("survey", "figures", "map.png"), caption="../report/survey_map.rst",
                   category=SURVEY_REPORT, subcategory="Figures", labels={"figure": "map"}),
    params:
        figures=list(SURVEY_FIGURE_NAMES),
        code=survey_code("survey_figures.py"),
    log:
        sres("logs", "survey_figures.log"),
    benchmark:
        sbench("survey_figures")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/survey_figures.py"


# the example only: real logger files have no truth (config survey_files)
if not SURVEY_USER:

    rule survey_accuracy:
        """The example against its simulated truth: per drive band R (1-50 m) and |IRI error| per
        segment, medians and 90th percentiles against the survey's accuracy targets, and the calibrated
        vehicle against the true car (roadpipe.applications.survey_example.accuracy). Example only: a real survey has no
        truth files."""
        input:
            statuses=expand(sres("drives", "{drive}", "status.json"), drive=SURVEY_FILES),
            truths=expand(sres("example", "truth", "{drive}.csv"), drive=SURVEY_FILES),
            # the calibrated vehicle against the true car; vehicle: unknown has none
            vehicle=[] if SURVEY_UNKNOWN else sres("models", "vehicle", "calibrated.yaml"),
        output:
            csv=report(sres("survey", "accuracy.csv"), caption="../report/survey_accuracy.rst",
                       category=SURVEY_REPORT, subcategory="Tables", labels={"table": "accuracy"}),
            md=sres("survey", "accuracy.md"),
            summary=sres("survey", "accuracy.json"),
            segments=sres("survey", "accuracy_segments.csv"),
        params:
            cfg=SURVEY_CFG,
            code=survey_code("survey_accuracy.py"),
        log:
            sres("logs", "survey_accuracy.log"),
        benchmark:
            sbench("survey_accuracy")
        conda:
            "../envs/roadpipe.yaml"
        script:
            "../scripts/survey_accuracy.py"
