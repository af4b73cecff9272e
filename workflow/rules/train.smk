# Training: one network per ISO class and family, and the Table 4 input/delay study.


rule train_narx:
    """One class's NARX network (the paper's): trained on the class's drives at every speed."""
    input:
        unpack(lambda w: _training_inputs(w.cls)),
    output:
        model=res("models", "narx", "{cls}.npz"),
        record=res("models", "narx", "{cls}_record.nc"),
    params:
        family="narx",
        iso_class="{cls}",
        speeds_kmh=None,
        network=plain(config["networks"]["narx"]),
        training=plain(config["training"]),
        code=script_code("train.py"),
    threads: config["training"]["threads"]
    log:
        log_("train_narx_{cls}"),
    benchmark:
        bench_("train_narx_{cls}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/train.py"


rule train_per_speed:
    """One class's look-ahead networks (or linear inverses), one per grid speed, in one job."""
    input:
        unpack(lambda w: _training_inputs(w.cls)),
    output:
        models=expand(res("models", "{{family}}", "{{cls}}_{speed}kmh.npz"), speed=SPEED_TAGS),
        records=expand(res("models", "{{family}}", "{{cls}}_{speed}kmh_record.nc"), speed=SPEED_TAGS),
    wildcard_constraints:
        family="|".join(PER_SPEED_FAMILIES),
        cls="[A-H]",
    params:
        family="{family}",
        iso_class="{cls}",
        speeds_kmh=[float(s) for s in config["speeds_kmh"]],
        network=lambda w: plain(method_config(w.family)),
        training=plain(config["training"]),
        code=script_code("train_per_speed.py"),
    threads: config["training"]["threads"]
    log:
        log_("train_{family}_{cls}"),
    benchmark:
        bench_("train_{family}_{cls}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/train_per_speed.py"


rule train_table4:
    """One Table 4 row: a NARX network with the row's input channels and delays."""
    input:
        **_training_inputs(config["table4"]["train_class"]),
    output:
        model=res("models", "table4", "{combo}.npz"),
        record=res("models", "table4", "{combo}_record.nc"),
    params:
        family="narx",
        combo="{combo}",
        speeds_kmh=None,
        iso_class=config["table4"]["train_class"],
        network=lambda w: plain(
            {
                **config["networks"]["narx"],
                "channels": config["table4"]["combos"][w.combo]["channels"],
                "input_delays": config["table4"]["combos"][w.combo]["delays"],
                "feedback_delays": config["table4"]["combos"][w.combo]["delays"],
            }
        ),
        training=plain({**config["training"], "epochs": config["table4"]["epochs"]}),
        code=script_code("train.py"),
    threads: config["training"]["threads"]
    log:
        log_("train_table4_{combo}"),
    benchmark:
        bench_("train_table4_{combo}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/train.py"


rule models_manifest:
    """results/models/MANIFEST.json: what `roadpipe reconstruct` checks before using the models."""
    input:
        # the range families' one-accelerometer models too (defined in range.smk)
        lambda w: [f for family in FAMILIES
                   for f in model_files(family) + range_channel_model_files(family)],
    output:
        res("models", "MANIFEST.json"),
    params:
        assessment=SELECTION_ASSESSMENT,
        code=script_code("models_manifest.py"),
    log:
        log_("models_manifest"),
    benchmark:
        bench_("models_manifest")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/models_manifest.py"
