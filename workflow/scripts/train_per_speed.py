"""One class's per-speed networks: one model per grid speed (rule train_per_speed)."""
from roadpipe import experiment, io
from roadpipe.scripting import run


def main(inputs, outputs, params, threads):
    roads = io.read_netcdf(inputs.roads, kind="training_roads")
    responses = io.read_netcdf(inputs.responses, kind="vehicle_responses")
    for speed, model_path, record_path in zip(params.speeds_kmh, outputs.models, outputs.records):
        model, record = experiment.train_network(params.family, roads, responses, params.network,
                                                 params.training, [speed])
        print(f"{params.family} {params.iso_class} {speed:g} km/h: {model.n_weights} weights, "
              f"stop {record.attrs['stop_reason']}, gamma {record.attrs['gamma']:.1f}, "
              f"R_train {record.attrs['r_train']:.4f}, {record.attrs['duration_s']:.1f} s")
        with io.atomic_path(model_path) as tmp:
            experiment.save_model(model, tmp)
        io.write_netcdf(record, record_path)


run(main, globals())
