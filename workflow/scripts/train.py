"""Train one network on a class's drives (rules train_network and train_table4)."""
import torch

from roadpipe.applications import training
from roadpipe.applications.specs import TrainingSpec, network_spec
from roadpipe import io
from roadpipe.estimators import narx
from roadpipe.applications.scripting import run


def main(inputs, outputs, params, threads):
    network = network_spec(params.family, params.network)
    train_spec = TrainingSpec.from_config(params.training)
    speeds_kmh = None if params.speeds_kmh is None else [float(v) for v in params.speeds_kmh]
    torch.set_num_threads(threads)
    roads = io.read_netcdf(inputs.roads, kind="training_roads")
    responses = io.read_netcdf(inputs.responses, kind="vehicle_responses")
    model, record = training.train_network(params.family, roads, responses, network, train_spec, speeds_kmh)
    record.attrs["combo"] = getattr(params, "combo", "")
    print(f"{params.family} {params.iso_class}: {model.n_weights} weights, stop {record.attrs['stop_reason']}, "
          f"gamma {record.attrs['gamma']:.1f}, R_train {record.attrs['r_train']:.4f}, "
          f"{record.attrs['duration_s']:.1f} s")
    with io.atomic_path(outputs.model) as tmp:
        narx.save_model(model, tmp)
    io.write_netcdf(record, outputs.record)


run(main, globals())
