"""One class's per-speed networks: one model per grid speed (rule train_per_speed)."""
import torch

from roadpipe.applications import training
from roadpipe.applications.specs import TrainingSpec, network_spec
from roadpipe import io
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    network = network_spec(params.family, params.network)
    train_spec = TrainingSpec.from_config(params.training)
    speeds_kmh = [float(v) for v in params.speeds_kmh]
    torch.set_num_threads(threads)
    roads = io.read_netcdf(inputs.roads, kind="training_roads")
    responses = io.read_netcdf(inputs.responses, kind="vehicle_responses")
    for speed, model_path, record_path in zip(speeds_kmh, outputs.models, outputs.records):
        model, record = training.train_network(params.family, roads, responses, network, train_spec, [speed])
        summary = ", ".join(f"{k} {record.attrs[k]}" for k in ("stop_reason", "gamma", "ridge_lambda", "r_train",
                                                                "duration_s") if k in record.attrs)
        print(f"{params.family} {params.iso_class} {speed:g} km/h: {model.n_weights} weights, {summary}")
        with io.atomic_path(model_path) as tmp:
            training.save_model(model, tmp)
        io.write_netcdf(record, record_path)


run(main, globals())
