"""One of the paper's tables as CSV and Markdown (rule table).

params: table ("table1".."table4"), vehicle (parameter dict as in roadpipe/data/haul_truck.yaml),
combos (config table4.combos). inputs: for table4 the training records, one per combo.
"""
from roadpipe import io
from roadpipe.applications import tables
from roadpipe.applications.scripting import run

TITLES = {
    "table1": "Table 1 — seat cushion c0, k0 by static pre-load (Wei and Griffin)",
    "table2": "Table 2 — quarter-car (QC) and pitch-plane (LPP) truck parameters",
    "table3": "Table 3 — seated driver model (ISO 5982, Stein and Múčka)",
    "table4": "Table 4 — NARX efficiency for inputs and delays, ours beside the paper's",
}

NOTES = {
    "table1": ["Last row: the value roadpipe uses, k0 and c0 linearly interpolated at the "
               "driver's seated pre-load."],
    "table2": ["Tyre damping ct as configured (the paper: negligible). QC values in the _f columns."],
    "table3": ["Row 0's c0, k0 are the seat cushion's, interpolated in Table 1."],
    "table4": ["ENOP γ/N: effective number of parameters (Bayesian regularisation) over the "
               "number of weights and biases N.",
               "Correlation: Pearson's R on the training data, in %.",
               "'(paper)' columns: Ngwangwa et al. (2010), Table 4, as published; duration is "
               "the authors' MATLAB wall time, not comparable with ours.",
               "Networks trained open loop (series-parallel, true profile in the feedback taps).",
               "SSE, SSW: trainbr's sums of squared errors (mapminmax-scaled targets) and of squared "
               "weights at the end of training, the quantities MATLAB prints as SSE and SSW; the paper's "
               "columns carry a % sign but no stated normalisation. SSE / Σt²: roadpipe's normalised SSE."],
}


def _get(params, name, default=None):
    if isinstance(params, dict):
        return params.get(name, default)
    return getattr(params, name, default)


def main(inputs, outputs, params, threads):
    name = _get(params, "table")
    vehicle_params = _get(params, "vehicle")
    if name == "table1":
        df = tables.table1(vehicle_params)
    elif name == "table2":
        df = tables.table2(vehicle_params)
    elif name == "table3":
        df = tables.table3(vehicle_params)
    elif name == "table4":
        records = [io.read_netcdf(path) for path in inputs]
        combos = _get(params, "combos")
        df = tables.table4(records, {row: combos[row] for row in _get(params, "rows", list(combos))})
    else:
        raise ValueError(f"unknown table {name!r}: expected table1..table4")
    tables.write_table(df, outputs[0], outputs[1], TITLES[name], NOTES[name])


run(main, globals())
