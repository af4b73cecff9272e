# Training: one network per ISO class and family, and the Table 4 input/delay study.


def _training_inputs(cls):
    return {
        "roads": res("roads", "train", f"{cls}.nc"),
        "responses": res("responses", "train", f"{cls}.nc"),
    }


rule train_network:
    """One class network (family `narx`: trained open loop, the paper's; `lookahead`: ours)."""
    input:
        unpack(lambda w: _training_inputs(w.cls)),
    output:
        model=res("models", "{family}", "{cls}.npz"),
        record=res("models", "{family}", "{cls}_record.nc"),
    wildcard_constraints:
        family="narx|lookahead",
    params:
        family="{family}",
        iso_class="{cls}",
        network=lambda w: plain(config["networks"][w.family]),
        training=plain(config["training"]),
        code=code("narx", "trainbr", "experiment"),
    threads: config["training"]["threads"]
    log:
        log_("train_{family}_{cls}"),
    benchmark:
        bench_("train_{family}_{cls}")
    script:
        "../scripts/train.py"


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
        code=code("narx", "trainbr", "experiment"),
    threads: config["training"]["threads"]
    log:
        log_("train_table4_{combo}"),
    benchmark:
        bench_("train_table4_{combo}")
    script:
        "../scripts/train.py"
