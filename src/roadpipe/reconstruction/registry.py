"""The one registry of reconstruction methods: every list of methods in the project (the
workflow's families, the command's ``--method``/``--protocol`` choices and defaults, the model
store's family folders and loaders, the report's labels, the figures' styles) is read from
:data:`REGISTRY`. Each method's object is in :mod:`roadpipe.reconstruction.methods`.

Standard library only: the workflow reads it while Snakemake parses the rules.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping


# ----------------------------------------------------------------------------- the registry
@dataclass(frozen=True)
class Method:
    """One reconstruction method as the rest of the project sees it.

    Attributes
    ----------
    name : str
        The protocol its results carry (``summary.json``'s ``protocol``, the datasets'
        ``protocol`` coordinate).
    family : str
        The model family: a folder of the models directory and a workflow family (the
        workflow's rule ``reconstruct`` runs every method of a family in one job).
    command : str or None
        The ``roadpipe reconstruct --method`` that runs it; None: not offered to users (it
        reads the truth, or is a bound).
    label : str
        The report's one-line description.
    style : mapping
        matplotlib line style of the figures.
    needs_models : bool
        Trained model files of ``family`` (False: model-based, a vehicle instead).
    layout : {"per_class", "per_speed", "range", "vehicle", "none"}
        How its models are organised: one per class (the paper's NARX), one per class and grid
        speed (blended between speeds), one for every class and speed, a vehicle model, none.
    reads_true_profile : bool
        Fed the TRUE profile: a protocol for reproducing the paper or a trap's baseline, never
        a reconstruction (``open_loop``, ``persistence``).
    true_vehicle : bool
        Uses the simulator's exact vehicle (a vehicle model: and each drive's true payload) or
        was trained on drives simulated with it (a range model): a bound, not a result.
    default : bool
        The ``--protocol`` its ``--method`` takes when none is given.
    loader : str
        ``module:function`` that reads one of its model files (methods with model files).
    model_kind : str
        A range family's reconstructor kind and config block (``range_models.<kind>``, the
        kind :func:`roadpipe.reconstruction.reconstructors.fit` takes) when it is not the
        family's own name: a bound trained like the default on other drives.
    """

    name: str
    family: str
    command: str | None
    label: str
    style: Mapping = field(default_factory=dict)
    needs_models: bool = True
    layout: str = "per_class"
    reads_true_profile: bool = False
    true_vehicle: bool = False
    default: bool = False
    loader: str = ""
    model_kind: str = ""

    @property
    def reads_truth(self) -> bool:
        """Given a drive's truth when run: its true profile, or (a vehicle-model bound) its
        true payload. A range bound's exact truck is in its training drives instead."""
        return self.reads_true_profile or (self.true_vehicle and self.layout == "vehicle")

    @property
    def honest(self) -> bool:
        """What a user with accelerations alone could run."""
        return not (self.reads_true_profile or self.true_vehicle)


#: Every method, in the report's order. The one list of the project.
REGISTRY: tuple[Method, ...] = (
    Method("persistence", "persistence", None,
           "persistence (TRUE profile one sample late: the trap's baseline, no accelerations)",
           {"color": "tab:gray", "linestyle": (0, (1, 2))}, needs_models=False, layout="none",
           reads_true_profile=True),
    Method("open_loop", "narx", None,
           "open_loop (paper's protocol: TRUE profile in the feedback taps; oracle selection)",
           {"color": "tab:red", "linestyle": ":"}, reads_true_profile=True,
           loader="roadpipe.estimators.narx:load_model"),
    Method("closed_loop", "narx", "network",
           "closed_loop (own estimates fed back; selection from accelerations only)",
           {"color": "tab:blue", "linestyle": "-."}, loader="roadpipe.estimators.narx:load_model"),
    Method("lookahead", "lookahead", "network",
           "lookahead (past and future accelerations; selection from accelerations only)",
           {"color": "tab:green", "linestyle": "--"}, layout="per_speed", default=True,
           loader="roadpipe.estimators.narx:load_model"),
    Method("linear", "linear", "linear",
           "linear (ridge FIR inverse, same window as lookahead)",
           {"color": "tab:purple", "linestyle": (0, (5, 1, 1, 1))}, layout="per_speed", default=True,
           loader="roadpipe.estimators.linear:load_any"),
    Method("kalman", "kalman", "kalman",
           "kalman (8-DOF model + RTS smoother, nominal truck ±10 %, payload unknown)",
           {"color": "tab:orange", "linestyle": (0, (3, 1))}, needs_models=False, layout="vehicle"),
    Method("kalman_true_vehicle", "kalman", None,
           "kalman_true_vehicle (smoother given the exact truck and payload: a bound)",
           {"color": "tab:brown", "linestyle": (0, (3, 1, 1, 1, 1, 1))}, needs_models=False, layout="vehicle",
           true_vehicle=True),
    Method("kalman_selfcal", "kalman", "kalman",
           "kalman_selfcal (nominal truck, payload and factors estimated from each record)",
           {"color": "tab:pink", "linestyle": (0, (5, 2))}, needs_models=False, layout="vehicle",
           default=True),
    Method("range_linear", "range_linear", "range",
           "range_linear (one speed-varying FIR for every speed, payload and class; trained on the nominal truck)",
           {"color": "tab:cyan", "linestyle": "-"}, layout="range", default=True,
           loader="roadpipe.reconstruction.reconstructors:load"),
    Method("range_linear_true_vehicle", "range_linear_true_vehicle", None,
           "range_linear_true_vehicle (range_linear trained on the simulator's exact truck: a bound, not a result)",
           {"color": "tab:olive", "linestyle": (0, (1, 1))}, layout="range", true_vehicle=True,
           loader="roadpipe.reconstruction.reconstructors:load", model_kind="range_linear"),
)

#: ``--method`` when none is given: the self-calibrated Kalman route, chosen by measurement on
#: the realism drives (README, "Which method by default"): it held there where the learned
#: range model did not (IRI error p90 15 % against 69 %, 100 m IRI p90 39 % against 159 %).
DEFAULT_METHOD = "kalman"


def method(name: str) -> Method:
    """The registry's entry of a protocol name; ``KeyError`` naming the known ones."""
    for m in REGISTRY:
        if m.name == name:
            return m
    raise KeyError(f"unknown method {name!r}; known: {', '.join(m.name for m in REGISTRY)}")


#: Model families, in the registry's order.
FAMILIES: tuple[str, ...] = tuple(dict.fromkeys(m.family for m in REGISTRY))
#: Protocols each family runs, in the registry's order.
FAMILY_PROTOCOLS: dict[str, tuple[str, ...]] = {
    f: tuple(m.name for m in REGISTRY if m.family == f) for f in FAMILIES}
#: (``--method``, ``--protocol``) -> model family: what the command offers.
ROUTES: dict[tuple[str, str], str] = {(m.command, m.name): m.family for m in REGISTRY if m.command}
#: ``--protocol`` when none is given, per ``--method``.
DEFAULT_PROTOCOLS: dict[str, str] = {m.command: m.name for m in REGISTRY if m.command and m.default}
#: Families without trained model files.
MODEL_FREE_FAMILIES = frozenset(m.family for m in REGISTRY if not m.needs_models)
#: Families of ONE model for every speed, payload and class, applied with the speed at every
#: sample (:class:`roadpipe.reconstruction.readers.DriveRecord`).
RANGE_FAMILIES = frozenset(m.family for m in REGISTRY if m.layout == "range")
#: Range family -> its reconstructor kind and config block (``range_models.<kind>``).
RANGE_MODEL_KINDS: dict[str, str] = {m.family: m.model_kind or m.family for m in REGISTRY
                                     if m.layout == "range"}
#: Families with one model per class and grid speed.
PER_SPEED_FAMILIES = frozenset(m.family for m in REGISTRY if m.layout == "per_speed")
#: Model families with files -> the loader of a file (``module:function``).
FAMILY_LOADERS: dict[str, str] = {m.family: m.loader for m in REGISTRY if m.needs_models}
#: Honest methods: what a user with accelerations alone could run.
HONEST = tuple(m.name for m in REGISTRY if m.honest)
