# Vehicle: the truck's responses on the training and test roads, and its step response.


rule training_responses:
    """The truck driven over the class's training roads at every grid speed."""
    input:
        road=res("roads", "train", "{cls}.nc"),
    output:
        res("responses", "train", "{cls}.nc"),
    params:
        speeds_kmh=config["speeds_kmh"],
        vehicle=VEHICLE,
        simulation=plain(config["simulation"]),
        code=script_code("simulate_training.py"),
    log:
        log_("training_responses_{cls}"),
    benchmark:
        bench_("training_responses_{cls}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/simulate_training.py"


rule test_responses:
    """The truck's responses on one scenario's test roads (speeds, payloads, sensor noise)."""
    input:
        road=res("roads", "test", "{scenario}.nc"),
    output:
        res("responses", "test", "{scenario}.nc"),
    params:
        spec=lambda w: plain(config["scenarios"][w.scenario]),
        vehicle=VEHICLE,
        simulation=plain(config["simulation"]),
        code=script_code("simulate_test.py"),
    log:
        log_("test_responses_{scenario}"),
    benchmark:
        bench_("test_responses_{scenario}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/simulate_test.py"


rule test_records:
    """What a reconstruction step receives of a scenario's drives: accelerations, logged speed
    and the logger's filter (no road, payload or generator conditions: those stay in the
    responses, which the assessment alone reads)."""
    input:
        res("responses", "test", "{scenario}.nc"),
    output:
        res("records", "test", "{scenario}.nc"),
    params:
        code=script_code("test_records.py"),
    log:
        log_("test_records_{scenario}"),
    benchmark:
        bench_("test_records_{scenario}")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/test_records.py"


rule step_response:
    """Quarter-car and pitch-plane responses to a step in the road (Fig. 5)."""
    output:
        res("responses", "step_response.nc"),
    params:
        vehicle=VEHICLE,
        speed_kmh=min(config["speeds_kmh"]),
        code=script_code("step_response.py"),
    log:
        log_("step_response"),
    benchmark:
        bench_("step_response")
    conda:
        "../envs/roadpipe.yaml"
    script:
        "../scripts/step_response.py"
