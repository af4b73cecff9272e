# Helpers shared by the rule files (paths, config subtrees for params, code hashes, targets)
import json
from pathlib import Path

from roadpipe.physics.vehicle import load_parameters, nominal_parameters
from roadpipe.reconstruction import registry as _methods
from roadpipe.applications.workflow_support import code_hash

RESULTS = config["results_dir"]

SRC = Path(workflow.basedir) / "src" / "roadpipe"
SCRIPTS = Path(workflow.basedir) / "workflow" / "scripts"
CLASSES = list(config["train_classes"])
COMBOS = list(config["table4"]["rows"])
#: The methods and their families come from one registry (roadpipe.reconstruction.registry);
#: the range families run only when the config has range_models.
FAMILIES = [f for f in _methods.FAMILIES
            if f not in _methods.RANGE_FAMILIES or "range_models" in config]
RANGE_FAMILIES = [f for f in FAMILIES if f in _methods.RANGE_FAMILIES]
#: Range family -> its reconstructor kind and config block (range_models.<kind>).
RANGE_MODEL_KINDS = {f: _methods.RANGE_MODEL_KINDS[f] for f in RANGE_FAMILIES}
#: Families without trained model files: the trap's baseline and the model-based smoother.
MODEL_FREE_FAMILIES = [f for f in FAMILIES if f in _methods.MODEL_FREE_FAMILIES]
#: Families with one model per class and grid speed (reconstruction blends the two speeds
#: bracketing a drive's speed); "narx" has one model per class for all speeds (the paper's).
PER_SPEED_FAMILIES = [f for f in FAMILIES if f in _methods.PER_SPEED_FAMILIES]
SCENARIOS = sorted(config["scenarios"])


for _cls in CLASSES:
    if _cls not in config["classes"]:
        raise ValueError(f"config: train_classes lists {_cls!r}, which has no entry under classes")
for _row in COMBOS:
    if _row not in config["table4"]["combos"]:
        raise ValueError(f"config: table4.rows lists {_row!r}, which has no entry under table4.combos")
if config["table4"]["train_class"] not in CLASSES:
    raise ValueError("config: table4.train_class must be one of train_classes")
if "range_models" in config:
    if "generalisation" not in config["scenarios"]:
        raise ValueError("config: range_models draws its drives like scenarios.generalisation, "
                         "which is missing")
    _seeds = [config["range_models"][s]["seed"] for s in ("train", "validation")]
    _others = {config["classes"][c]["train_seed"] for c in config["classes"]}
    _others |= {v["seed"] for v in config["scenarios"].values()}
    if len(set(_seeds)) < 2 or set(_seeds) & _others:
        raise ValueError("config: range_models.train.seed and .validation.seed must differ from "
                         "each other and from every training and scenario seed")
if "generalisation" in config["scenarios"]:
    # its streams are three-word seed sequences, so a shared seed would not share a stream;
    # a distinct seed still makes "disjoint from training" obvious to a reader
    _used = {config["classes"][c]["train_seed"] for c in config["classes"]}
    _used |= {v["seed"] for k, v in config["scenarios"].items() if k != "generalisation"}
    if config["scenarios"]["generalisation"]["seed"] in _used:
        raise ValueError("config: scenarios.generalisation.seed must differ from every training "
                         "and scenario seed")


def res(*parts):
    """A path under the results directory."""
    return str(Path(RESULTS, *parts))


def plain(obj):
    """A config subtree as plain, key-sorted dicts/lists (stable params for rerun checks)."""
    return json.loads(json.dumps(obj, sort_keys=True))


# The vehicle's parameters, read once from the file `vehicle` names (a packaged name or a path)
# and passed to rules as the plain dict, so editing the file's values reruns what uses them.
try:
    VEHICLE = plain(load_parameters(config["vehicle"]))
except ValueError as _exc:
    raise ValueError(f"config: {_exc}") from None


#: The trucks the range drives are simulated with (results/responses/range/{vehicle}/):
#: "nominal", the truck the Kalman route believes in (baselines.kalman.nominal: the data sheet
#: with its errors), for the default; "exact", the simulator's own, for the bounds.
RANGE_VEHICLES = {
    "nominal": plain(nominal_parameters(VEHICLE, **config["baselines"]["kalman"]["nominal"])),
    "exact": VEHICLE,
}


def range_vehicle(family):
    """The truck of a range family's training and validation drives: "exact" for a bound
    (a method of the registry's with true_vehicle), else range_models.vehicle ("nominal")."""
    if any(_methods.method(p).true_vehicle for p in _methods.FAMILY_PROTOCOLS[family]):
        return "exact"
    return config["range_models"].get("vehicle", "nominal")


def range_responses(family, split):
    """The range drives a range family is trained (split "train") or validated on."""
    return res("responses", "range", range_vehicle(family), f"{split}.nc")


def script_code(script):
    """Hash of a rule's script (a file in workflow/scripts) and of every roadpipe module it
    imports, directly or through other modules (roadpipe.applications.workflow_support).

    Snakemake does not track modules a script imports; passing this as a param makes a
    change in that source code rerun the rule (params are a rerun trigger).
    """
    return code_hash(SCRIPTS / script, SRC)


def speed_tag(speed):
    """File-name form of a grid speed: 20 -> "20", 22.5 -> "22.5"."""
    return f"{float(speed):g}"


SPEED_TAGS = [speed_tag(s) for s in config["speeds_kmh"]]


def method_config(family):
    """The config block of a reconstruction method (network, baseline or range model)."""
    if family in RANGE_FAMILIES:
        return config["range_models"][_methods.RANGE_MODEL_KINDS[family]]
    return config["networks"].get(family) or config["baselines"][family]


def range_drive_spec(split):
    """The generalisation drive settings on the range set's own seed, drive count and speeds."""
    rm = config["range_models"]
    return plain({**config["scenarios"]["generalisation"], "drives": rm[split]["drives"],
                  "seed": rm[split]["seed"], "speed_range_kmh": rm["speed_range_kmh"]})


#: Conformal calibration of kalman_selfcal's IRI interval (rule kalman_iri_calibration).
KALMAN_IRI_CALIBRATION = res("models", "kalman", "iri_calibration.json")


def kalman_selfcal(family, scenario):
    """Whether the kalman family also runs kalman_selfcal on this scenario
    (baselines.kalman.selfcal_scenarios)."""
    return family == "kalman" and scenario in config["baselines"]["kalman"].get("selfcal_scenarios", [])


def family_protocols(family, scenario):
    """The methods a family runs on a scenario (the registry's; kalman_selfcal only on the
    scenarios of baselines.kalman.selfcal_scenarios)."""
    return [p for p in _methods.FAMILY_PROTOCOLS[family]
            if p != "kalman_selfcal" or kalman_selfcal(family, scenario)]


def reads_truth(family, scenario):
    """Whether one of the family's methods on this scenario reads the truth (the true profile
    or the true payload): only then does its reconstruct job get the responses file."""
    return any(_methods.method(p).reads_truth for p in family_protocols(family, scenario))


def kalman_config():
    """baselines.kalman without the workflow-only selfcal_scenarios (which stays in the rules:
    editing it reruns only the kalman jobs of the scenarios it adds or drops)."""
    return plain({k: v for k, v in config["baselines"]["kalman"].items() if k != "selfcal_scenarios"})


#: What the class selection reads of the assessment config (as the models' manifest gives it
#: to the command).
SELECTION_ASSESSMENT = plain({k: config["assessment"][k] for k in ("classify_band_cpm", "welch_nperseg")})


def model_files(family):
    """Every model file of a family: per class, and per grid speed where the family has that
    (the model-based `kalman` has none)."""
    if family in MODEL_FREE_FAMILIES:
        return []
    if family in RANGE_FAMILIES:
        return [res("models", family, "ALL.npz")]
    if family in PER_SPEED_FAMILIES:
        return [res("models", family, f"{c}_{speed_tag(s)}kmh.npz") for c in CLASSES for s in config["speeds_kmh"]]
    return [res("models", family, f"{c}.npz") for c in CLASSES]


def log_(name):
    return res("logs", f"{name}.log")


def bench_(name):
    return res("benchmarks", f"{name}.tsv")


FIGURES = [f"fig{n:02d}" for n in range(3, 18)]
TABLES = ["table1", "table2", "table3", "table4"]


def all_outputs():
    figs = expand(res("figures", "{fig}.{ext}"), fig=FIGURES, ext=["png", "pdf"])
    tabs = expand(res("tables", "{table}.{ext}"), table=TABLES, ext=["csv", "md"])
    compare = expand(res("{kind}", "compare_{scenario}.{ext}"), kind=["tables"], scenario=SCENARIOS, ext=["csv", "md"])
    compare += expand(res("figures", "compare_{scenario}.{ext}"), scenario=SCENARIOS, ext=["png", "pdf"])
    if "generalisation" in SCENARIOS:
        compare += expand(res("tables", "generalisation{part}.{ext}"), part=["", "_splits"], ext=["csv", "md"])
        compare += expand(res("figures", "generalisation_{fig}.{ext}"), fig=GENERALISATION_FIGURES, ext=["png", "pdf"])
    realism = [res("tables", "realism.md")] if "realism" in config else []
    return figs + tabs + compare + realism + [res("REPORT.md"), res("models", "MANIFEST.json")]


GENERALISATION_FIGURES = ["r_speed", "r_payload", "iri"]


# ----------------------------------------------------------------------------- training
def _training_inputs(cls):
    return {
        "roads": res("roads", "train", f"{cls}.nc"),
        "responses": res("responses", "train", f"{cls}.nc"),
    }


# ----------------------------------------------------------------------------- figures and tables
def _assessment(scenario):
    return [res("assessments", f"{scenario}.nc")]


FIGURE_INPUTS = {
    "fig03": [],
    "fig04": [],
    "fig05": [res("responses", "step_response.nc")],
    "fig06": _assessment("classes"),
    "fig07": _assessment("classes"),
    "fig08": _assessment("pothole"),
    "fig09": _assessment("damage"),
    "fig10": _assessment("damage"),
    "fig11": _assessment("damage"),
    "fig12": _assessment("damage"),
    "fig13": _assessment("damage"),
    "fig14": _assessment("noise"),
    "fig15": _assessment("noise"),
    "fig16": _assessment("payload"),
    "fig17": _assessment("payload"),
}

# The config a figure draws on besides its input files.
FIGURE_CONTEXT = {
    "fig03": lambda: {"psd": config["road"]["psd"]},
    "fig04": lambda: {"narx": {k: config["networks"]["narx"][k] for k in
                               ("channels", "input_delays", "feedback_delays", "hidden")},
                      "lookahead": {k: config["networks"]["lookahead"][k] for k in ("channels", "taps_m")},
                      "dx_m": config["road"]["dx_m"]},
}


def _figure_style(fig):
    style = dict(config["figures"]["style"])
    style.update(config["figures"]["per_figure"].get(fig, {}))
    style["dpi"] = config["figures"]["dpi"]
    return plain(style)


TABLE_INPUTS = {
    "table1": [],
    "table2": [],
    "table3": [],
    "table4": expand(res("models", "table4", "{combo}_record.nc"), combo=COMBOS),
}


# ----------------------------------------------------------------------------- range models
from roadpipe.reconstruction.store import RANGE_CHANNEL_SETS as _RANGE_CHANNEL_SETS

#: The one-accelerometer channel sets of the range models (ALL_<set>.npz beside ALL.npz).
ONE_CHANNEL_SETS = [k for k in _RANGE_CHANNEL_SETS if k != "both"]


def range_channel_model_files(family):
    """A range family's one-accelerometer models (for the manifest and `roadpipe
    reconstruct`; the workflow's rule reconstruct reads ALL.npz alone, model_files); none for
    a family the command does not offer (a bound)."""
    if family not in RANGE_FAMILIES or family not in _methods.ROUTES.values():
        return []
    return [res("models", family, _RANGE_CHANNEL_SETS[c][0]) for c in ONE_CHANNEL_SETS]
