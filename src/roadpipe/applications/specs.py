"""Typed configuration of the simulation and training side: small frozen dataclasses, built
once from the validated config (``workflow/schemas/config.schema.yaml``) at a script's
boundary and passed to :mod:`roadpipe.applications.simulation`,
:mod:`~roadpipe.applications.training` and :mod:`~roadpipe.applications.generalisation`.

Every spec has

- ``Spec.from_config(mapping, block=None)``: the config block as the YAML gives it. A key the
  spec does not know is refused with one line naming the key and the block
  (``ValueError: config road.psd: unknown key 'n00' (known: n0_cpm, waviness, ...)``), as is
  a missing required key or a value of the wrong type; numbers become ``float`` (``int``
  where the schema says integer), lists become tuples.
- ``spec.to_dict()``: the block back as plain JSON-able dicts and lists (the provenance
  recorded in netCDF ``parameters_json`` and model metadata): the same keys and values as the
  config block (an optional key absent from the config is absent here too; a number the
  schema calls ``number`` comes back as a float, e.g. ``speeds_kmh: [50]`` as ``[50.0]``).

Before any spec, the Snakefiles check the whole config against its schema with
:func:`validate_config` (one line per refusal: an unknown key with its path and the nearest
known key; ``key: null`` in a user config removes that default, :func:`drop_nulls`).

Specs are immutable and hashable (nested specs and tuples only), so two equal configs give
equal specs. Which spec is which config block:

=========================  ================================================================
:class:`RoadSpec`          ``road`` (its ``psd`` a :class:`PsdSpec`)
:class:`SimulationSpec`    ``simulation``
:class:`ScenarioSpec`      ``scenarios.<classes|pothole|damage|noise|payload>``
:class:`DamageScenariosSpec` ``damage_scenarios`` (sections :class:`SectionSpec`)
:class:`GeneralisationSpec` ``scenarios.generalisation`` (and the range drives drawn like it)
:class:`NarxSpec`          ``networks.narx`` (and each Table 4 combination)
:class:`LookaheadSpec`     ``networks.lookahead``
:class:`LinearSpec`        ``baselines.linear``
:class:`TrainingSpec`      ``training``
:class:`RangeLinearSpec`   ``range_models.range_linear``
:class:`RangeModelsSpec`   ``range_models``
=========================  ================================================================
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass, field, fields
from typing import Any, Callable, ClassVar, Mapping

__all__ = [
    "PsdSpec", "RoadSpec", "SimulationSpec", "PotholeSpec", "ScenarioSpec", "SectionSpec",
    "DamageScenariosSpec", "SpeedProfilesSpec", "DefectRatesSpec", "GeneralisationSpec",
    "NarxSpec", "LookaheadSpec", "LinearSpec", "TrainingSpec", "SpeedBasisSpec",
    "RangeLinearSpec", "DriveSetSpec", "RangeModelsSpec", "NETWORK_SPECS", "RANGE_MODEL_SPECS",
    "network_spec", "range_model_spec", "scenario_spec", "as_spec", "validate_config",
    "drop_nulls", "unknown_key_message",
]


# ----------------------------------------------------------------------------- converters
# Each converter takes (value, where) and returns the typed value or raises ValueError with
# one line "config <where>: ..." (where = the key's dotted path).
def _fail(where: str, expected: str, value) -> ValueError:
    return ValueError(f"config {where}: expected {expected}, got {value!r}")


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _fail(where, "a number", value)
    return float(value)


def _integer(value, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _fail(where, "an integer", value)
    return int(value)


def _string(value, where: str) -> str:
    if not isinstance(value, str):
        raise _fail(where, "a string", value)
    return value


def _boolean(value, where: str) -> bool:
    if not isinstance(value, bool):
        raise _fail(where, "true or false", value)
    return value


def _nullable(conv: Callable) -> Callable:
    def convert(value, where):
        return None if value is None else conv(value, where)
    return convert


def _seq(value, where: str, length: int | None = None) -> list:
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
        raise _fail(where, "a list", value)
    items = list(value)
    if length is not None and len(items) != length:
        raise _fail(where, f"a list of {length}", value)
    return items


def _tuple_of(conv: Callable, length: int | None = None) -> Callable:
    def convert(value, where):
        return tuple(conv(v, f"{where}[{i}]") for i, v in enumerate(_seq(value, where, length)))
    return convert


_numbers = _tuple_of(_number)
_pair = _tuple_of(_number, 2)
_strings = _tuple_of(_string)
_taps = _tuple_of(_tuple_of(_number, 3))


def _antialias(value, where: str):
    """``zero_phase`` / ``causal`` / ``none`` (the config), or a bool (the CLI, old callers):
    :func:`roadpipe.physics.vehicle.simulate` takes either."""
    if isinstance(value, (bool, str)):
        return value
    raise _fail(where, "a string or true/false", value)


def _ridge(value, where: str):
    """``"gcv"`` or a relative ridge > 0."""
    if value == "gcv":
        return value
    return _number(value, where)


def _nested(spec_cls) -> Callable:
    def convert(value, where):
        return spec_cls.from_config(value, block=where)
    return convert


def _required(conv: Callable):
    return field(metadata={"conv": conv})


def _optional(conv: Callable):
    return field(default=None, metadata={"conv": conv, "optional": True})


def _plain(value):
    """A spec value as JSON-able plain data (tuples -> lists, specs -> dicts)."""
    if isinstance(value, _Spec):
        return value.to_dict()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _check_mapping(mapping, block: str) -> None:
    if not isinstance(mapping, Mapping):
        raise ValueError(f"config {block}: expected a mapping of keys, got {type(mapping).__name__}")


def _check_keys(mapping: Mapping, block: str, known) -> None:
    for key in mapping:
        if key not in known:
            raise ValueError(f"config {block}: unknown key {key!r} (known: {', '.join(known)})")


# ----------------------------------------------------------------------------- base
class _Spec:
    """A config block's typed form: one dataclass field per config key (same name).

    Fields made with ``_required(conv)`` must be in the block; ``_optional(conv)`` ones may be
    absent (None, and then absent from :meth:`to_dict` too).
    """

    #: The block's dotted path in the config (error messages; ``block=`` overrides it).
    BLOCK: ClassVar[str] = ""

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """The config keys this spec knows, in the schema's order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_config(cls, mapping: Mapping, block: str | None = None):
        """The spec of one config block; ValueError (one line naming the key and the block)
        on an unknown key, a missing required key or a value of the wrong type."""
        block = block or cls.BLOCK
        _check_mapping(mapping, block)
        _check_keys(mapping, block, cls.keys())
        values = {}
        for f in fields(cls):
            if f.name not in mapping:
                if f.metadata.get("optional"):
                    continue
                raise ValueError(f"config {block}: missing key {f.name!r}")
            values[f.name] = f.metadata["conv"](mapping[f.name], f"{block}.{f.name}")
        spec = cls(**values)
        spec._check(block)
        return spec

    def _check(self, block: str) -> None:
        """Checks across keys (overridden where a block has them)."""

    def to_dict(self) -> dict:
        """The block as plain dicts/lists: the keys the config gave, in schema order."""
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.metadata.get("optional"):
                continue
            out[f.name] = _plain(value)
        return out

    def replace(self, **changes):
        """A copy with some keys changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


# ----------------------------------------------------------------------------- roads
@dataclass(frozen=True, kw_only=True)
class PsdSpec(_Spec):
    """``road.psd``: the ISO 8608 displacement PSD the roads are synthesised from."""

    BLOCK: ClassVar[str] = "road.psd"
    n0_cpm: float = _required(_number)
    waviness: float = _required(_number)
    waviness_high: float | None = _required(_nullable(_number))
    band_cpm: tuple[float, float] = _required(_pair)


@dataclass(frozen=True, kw_only=True)
class RoadSpec(_Spec):
    """``road``: length and spacing of every synthesised road, and its PSD."""

    BLOCK: ClassVar[str] = "road"
    length_m: float = _required(_number)
    dx_m: float = _required(_number)
    psd: PsdSpec = _required(_nested(PsdSpec))


# ----------------------------------------------------------------------------- simulation
@dataclass(frozen=True, kw_only=True)
class SimulationSpec(_Spec):
    """``simulation``: how the truck is integrated and sampled.

    ``extraneous_forces`` and ``force_seed`` are required by the workflow's schema and by
    :func:`roadpipe.applications.simulation.drive`; the drives logged in time
    (:func:`roadpipe.applications.generalisation.drives`, the survey) do not use them.
    """

    BLOCK: ClassVar[str] = "simulation"
    internal_rate_hz: float = _required(_number)
    antialias: str | bool = _required(_antialias)
    extraneous_forces: bool | None = _optional(_boolean)
    force_seed: int | None = _optional(_integer)


# ----------------------------------------------------------------------------- scenarios
@dataclass(frozen=True, kw_only=True)
class PotholeSpec(_Spec):
    """``scenarios.<name>.pothole``: the paper's Eq. 12 pothole."""

    BLOCK: ClassVar[str] = "scenarios.pothole.pothole"
    start_m: float = _required(_number)
    width_m: float = _required(_number)
    amplitude_m: float = _required(_number)


@dataclass(frozen=True, kw_only=True)
class ScenarioSpec(_Spec):
    """``scenarios.<name>`` of the paper's scenarios (classes, pothole, damage, noise, payload)."""

    BLOCK: ClassVar[str] = "scenarios"
    iso_class: str | None = _optional(_string)
    iso_classes: tuple[str, ...] | None = _optional(_strings)
    bound: str = _required(_string)
    speeds_kmh: tuple[float, ...] = _required(_numbers)
    repetitions: int = _required(_integer)
    seed: int = _required(_integer)
    pothole: PotholeSpec | None = _optional(_nested(PotholeSpec))
    noise_band_hz: tuple[float, float] | None = _optional(_pair)
    noise_to_signal: tuple[float, ...] | None = _optional(_numbers)
    payload_fraction: tuple[float, ...] | None = _optional(_numbers)

    def _check(self, block):
        if (self.iso_class is None) == (self.iso_classes is None):
            raise ValueError(f"config {block}: give exactly one of 'iso_class' and 'iso_classes'")

    @property
    def classes(self) -> tuple[str, ...]:
        """The ISO classes of the scenario's roads (``iso_classes``, or ``iso_class`` alone)."""
        return self.iso_classes or (self.iso_class,)


@dataclass(frozen=True, kw_only=True)
class SectionSpec(_Spec):
    """One section of ``damage_scenarios.<name>``: sinusoidal deterioration over a stretch."""

    BLOCK: ClassVar[str] = "damage_scenarios.<name>[i]"
    start_m: float = _required(_number)
    length_m: float = _required(_number)
    wavelength_m: float = _required(_number)
    amplitude_m: float = _required(_number)


@dataclass(frozen=True, kw_only=True)
class DamageScenariosSpec(_Spec):
    """``damage_scenarios``: each damage scenario's sections, by name (names are free)."""

    BLOCK: ClassVar[str] = "damage_scenarios"
    scenarios: tuple[tuple[str, tuple[SectionSpec, ...]], ...] = ()

    @classmethod
    def keys(cls):
        return ()

    @classmethod
    def from_config(cls, mapping: Mapping, block: str | None = None):
        block = block or cls.BLOCK
        _check_mapping(mapping, block)
        out = []
        for name in sorted(mapping):
            where = f"{block}.{name}"
            sections = tuple(SectionSpec.from_config(s, block=f"{where}[{i}]")
                             for i, s in enumerate(_seq(mapping[name], where)))
            out.append((_string(name, where), sections))
        return cls(scenarios=tuple(out))

    def to_dict(self) -> dict:
        return {name: [s.to_dict() for s in sections] for name, sections in self.scenarios}

    @property
    def names(self) -> tuple[str, ...]:
        """The damage scenarios' names, sorted."""
        return tuple(name for name, _ in self.scenarios)

    def sections(self, name: str) -> tuple[SectionSpec, ...]:
        for key, sections in self.scenarios:
            if key == name:
                return sections
        raise KeyError(f"no damage scenario {name!r} (known: {', '.join(self.names)})")

    def __bool__(self) -> bool:
        return bool(self.scenarios)


# ----------------------------------------------------------------------------- generalisation
@dataclass(frozen=True, kw_only=True)
class SpeedProfilesSpec(_Spec):
    """``scenarios.generalisation.speed_profiles``: weight of each speed-profile kind."""

    BLOCK: ClassVar[str] = "scenarios.generalisation.speed_profiles"
    constant: int | None = _optional(_integer)
    sinusoid: int | None = _optional(_integer)
    ramps: int | None = _optional(_integer)
    stop_and_go: int | None = _optional(_integer)

    def weight(self, kind: str) -> int:
        """The kind's weight (0 when the config does not name it)."""
        return int(getattr(self, kind) or 0)


@dataclass(frozen=True, kw_only=True)
class DefectRatesSpec(_Spec):
    """``scenarios.generalisation.defects``: share of drives with a pothole / damaged patch."""

    BLOCK: ClassVar[str] = "scenarios.generalisation.defects"
    pothole: float = _required(_number)
    patch: float = _required(_number)


@dataclass(frozen=True, kw_only=True)
class GeneralisationSpec(_Spec):
    """``scenarios.generalisation``: the drawn drives unlike the training grid; the
    range drives (``range_models``) are drawn from the same block on their own seed, drive
    count and speed range (:meth:`RangeModelsSpec.drive_spec`)."""

    BLOCK: ClassVar[str] = "scenarios.generalisation"
    drives: int = _required(_integer)
    seed: int = _required(_integer)
    iso_classes: tuple[str, ...] = _required(_strings)
    amplitudes: str = _required(_string)
    speed_range_kmh: tuple[float, float] = _required(_pair)
    speed_profiles: SpeedProfilesSpec = _required(_nested(SpeedProfilesSpec))
    min_speed_kmh: float = _required(_number)
    #: lowest and highest speed of a ``sinusoid`` profile [km/h] (None: 30-70, the car's)
    sinusoid_kmh: tuple[float, float] | None = _optional(_pair)
    #: range of a ``stop_and_go`` profile's cruise speed [km/h] (None: 30-60, the car's)
    cruise_kmh: tuple[float, float] | None = _optional(_pair)
    log_rate_hz: float = _required(_number)
    payload_range: tuple[float, float] = _required(_pair)
    noise_range: tuple[float, float] = _required(_pair)
    defects: DefectRatesSpec = _required(_nested(DefectRatesSpec))
    pothole_width_m: tuple[float, float] = _required(_pair)
    pothole_depth_m: tuple[float, float] = _required(_pair)


def scenario_spec(name: str, mapping: Mapping):
    """The spec of ``scenarios.<name>``: a :class:`GeneralisationSpec` for ``generalisation``,
    else a :class:`ScenarioSpec`."""
    if name == "generalisation":
        return GeneralisationSpec.from_config(mapping)
    return ScenarioSpec.from_config(mapping, block=f"scenarios.{name}")


# ----------------------------------------------------------------------------- networks
@dataclass(frozen=True, kw_only=True)
class NarxSpec(_Spec):
    """``networks.narx``: the paper's NARX network (a Table 4 row: its channels and delays)."""

    BLOCK: ClassVar[str] = "networks.narx"
    FAMILY: ClassVar[str] = "narx"
    channels: tuple[str, ...] = _required(_strings)
    input_delays: int = _required(_integer)
    feedback_delays: int = _required(_integer)
    hidden: int = _required(_integer)


@dataclass(frozen=True, kw_only=True)
class LookaheadSpec(_Spec):
    """``networks.lookahead``: past and future inputs, no output feedback; ``epochs``
    overrides ``training.epochs``."""

    BLOCK: ClassVar[str] = "networks.lookahead"
    FAMILY: ClassVar[str] = "lookahead"
    epochs: int | None = _optional(_integer)
    channels: tuple[str, ...] = _required(_strings)
    taps_m: tuple[tuple[float, float, float], ...] = _required(_taps)
    hidden: int = _required(_integer)


@dataclass(frozen=True, kw_only=True)
class LinearSpec(_Spec):
    """``baselines.linear``: the non-causal FIR inverse fitted by ridge regression."""

    BLOCK: ClassVar[str] = "baselines.linear"
    FAMILY: ClassVar[str] = "linear"
    channels: tuple[str, ...] = _required(_strings)
    taps_m: tuple[tuple[float, float, float], ...] = _required(_taps)
    ridge: str | float = _required(_ridge)


#: family -> spec class of its config block (:func:`roadpipe.applications.training.train_network`).
NETWORK_SPECS: dict[str, type] = {"narx": NarxSpec, "lookahead": LookaheadSpec, "linear": LinearSpec}


def network_spec(family: str, mapping: Mapping, block: str | None = None):
    """The spec of a trained family's config block (``networks.<family>`` / ``baselines.linear``)."""
    if family not in NETWORK_SPECS:
        raise ValueError(f"unknown network family {family!r}: expected one of {', '.join(NETWORK_SPECS)}")
    return NETWORK_SPECS[family].from_config(mapping, block=block)


@dataclass(frozen=True, kw_only=True)
class TrainingSpec(_Spec):
    """``training``: Bayesian-regularised Levenberg-Marquardt (trainbr) options and threads."""

    BLOCK: ClassVar[str] = "training"
    epochs: int = _required(_integer)
    mu: float = _required(_number)
    mu_dec: float = _required(_number)
    mu_inc: float = _required(_number)
    mu_max: float = _required(_number)
    min_grad: float = _required(_number)
    seed: int = _required(_integer)
    threads: int = _required(_integer)


# ----------------------------------------------------------------------------- range models
@dataclass(frozen=True, kw_only=True)
class SpeedBasisSpec(_Spec):
    """``range_models.range_linear.speed_basis``: the weights' polynomial in speed."""

    BLOCK: ClassVar[str] = "range_models.range_linear.speed_basis"
    centre_kmh: float = _required(_number)
    scale_kmh: float = _required(_number)
    degree: int = _required(_integer)
    #: ``speed`` (None: the default) or ``log_speed``: what the polynomial is in
    variable: str | None = _optional(_string)


@dataclass(frozen=True, kw_only=True)
class RangeLinearSpec(_Spec):
    """``range_models.range_linear``: the speed-varying FIR
    (:class:`roadpipe.reconstruction.reconstructors.RangeLinear`); :meth:`to_dict` is what
    :func:`roadpipe.reconstruction.reconstructors.fit` takes."""

    BLOCK: ClassVar[str] = "range_models.range_linear"
    KIND: ClassVar[str] = "range_linear"
    channels: tuple[str, ...] = _required(_strings)
    taps_m: tuple[tuple[float, float, float], ...] = _required(_taps)
    speed_basis: SpeedBasisSpec = _required(_nested(SpeedBasisSpec))
    ridge: str | float = _required(_ridge)
    amplitude_correction: bool | None = _optional(_boolean)
    payload_basis: bool | None = _optional(_boolean)


#: range model kind -> spec class of its config block (``range_models.<kind>``).
RANGE_MODEL_SPECS: dict[str, type] = {"range_linear": RangeLinearSpec}


def range_model_spec(kind: str, mapping: Mapping):
    """The spec of ``range_models.<kind>``."""
    if kind not in RANGE_MODEL_SPECS:
        raise ValueError(f"unknown range model {kind!r}: expected one of {', '.join(RANGE_MODEL_SPECS)}")
    return RANGE_MODEL_SPECS[kind].from_config(mapping, block=f"range_models.{kind}")


#: ``range_models.vehicle``: the truck of the default's range drives ("nominal":
#: ``baselines.kalman.nominal``, the truck the Kalman route believes in). The bounds'
#: drives use the simulator's exact truck, whatever this says.
RANGE_VEHICLES = ("nominal",)


def _range_vehicle(value, where: str) -> str:
    if value not in RANGE_VEHICLES:
        raise _fail(where, " or ".join(map(repr, RANGE_VEHICLES)), value)
    return value


@dataclass(frozen=True, kw_only=True)
class DriveSetSpec(_Spec):
    """``range_models.train`` / ``.validation``: how many drives, on which seed."""

    BLOCK: ClassVar[str] = "range_models.train"
    drives: int = _required(_integer)
    seed: int = _required(_integer)


@dataclass(frozen=True, kw_only=True)
class RangeModelsSpec(_Spec):
    """``range_models``: the range drives (drawn like ``scenarios.generalisation``) and the
    range models trained on them."""

    BLOCK: ClassVar[str] = "range_models"
    train: DriveSetSpec = _required(_nested(DriveSetSpec))
    validation: DriveSetSpec = _required(_nested(DriveSetSpec))
    speed_range_kmh: tuple[float, float] = _required(_pair)
    vehicle: str | None = _optional(_range_vehicle)
    range_linear: RangeLinearSpec = _required(_nested(RangeLinearSpec))

    def drive_spec(self, split: str, generalisation: GeneralisationSpec) -> GeneralisationSpec:
        """The drive settings of ``split`` (``train``/``validation``): the generalisation
        block on the split's own drive count and seed and the range's speeds (as the
        workflow's ``range_drive_spec``)."""
        drives = {"train": self.train, "validation": self.validation}[split]
        return generalisation.replace(drives=drives.drives, seed=drives.seed,
                                      speed_range_kmh=self.speed_range_kmh)


def as_spec(value: Any, spec_cls, block: str | None = None):
    """``value`` if it already is a ``spec_cls``; a mapping is checked and converted by
    ``spec_cls.from_config`` (unknown keys refused as at a script's top).

    For the callers that still pass config dicts (the ``roadpipe simulate`` command, the
    survey, some tests); the workflow's scripts build their specs themselves.
    """
    if isinstance(value, spec_cls):
        return value
    if isinstance(value, Mapping):
        return spec_cls.from_config(value, block=block)
    raise TypeError(f"expected a {spec_cls.__name__} (or its config block), got {type(value).__name__}")


# ----------------------------------------------------------------------------- schema check
def nearest_key(key: str, known) -> str | None:
    """The known key closest in spelling to ``key`` (:func:`difflib.get_close_matches`), or None."""
    import difflib

    found = difflib.get_close_matches(str(key), [str(k) for k in known], n=1, cutoff=0.6)
    return found[0] if found else None


def unknown_key_message(path: str, key: str, known) -> str:
    """``unknown key <path> (did you mean <nearest>?)``, or ``(known: ...)`` when nothing is
    near."""
    near = nearest_key(key, known)
    hint = f"did you mean {near}?" if near else f"known: {', '.join(map(str, known)) or 'none'}"
    return f"unknown key {path} ({hint})"


def _dotted(parts) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _resolve(root: dict, sub):
    """``sub`` with a local ``$ref`` (``#/...``) followed (its own keys over the target's)."""
    while isinstance(sub, dict) and str(sub.get("$ref", "")).startswith("#/"):
        target = root
        for part in sub["$ref"][2:].split("/"):
            target = target[part]
        sub = {**target, **{k: v for k, v in sub.items() if k != "$ref"}}
    return sub


def _allows_null(root: dict, sub) -> bool:
    sub = _resolve(root, sub)
    if not isinstance(sub, dict):
        return sub is not False
    types = sub.get("type")
    if types is not None:
        return "null" in (types if isinstance(types, list) else [types])
    if "enum" in sub:
        return None in sub["enum"]
    branches = sub.get("oneOf") or sub.get("anyOf")
    if branches:
        return any(_allows_null(root, b) for b in branches)
    return "const" not in sub or sub["const"] is None


def _key_schema(root: dict, obj_schema: dict, key: str):
    """The schema of ``key`` inside an object schema, or None for a key it does not allow."""
    import re

    props = obj_schema.get("properties", {})
    if key in props:
        return props[key]
    for pattern, sub in obj_schema.get("patternProperties", {}).items():
        if re.search(pattern, key):
            return sub
    extra = obj_schema.get("additionalProperties", True)
    return extra if extra is not False else None


def drop_nulls(config: dict, schema: dict) -> list[str]:
    """Remove every ``key: null`` whose schema does not allow null, in place; returns the
    dotted paths removed.

    Snakemake merges a user's ``--configfile`` over the workflow's ``configfile:`` key by key,
    so a user could never remove a default: ``null`` is that removal. Where null is a value of
    its own (``survey_files: null``, ``road.psd.waviness_high: null``) it stays. A null under a
    key the schema does not know stays too, to be refused as an unknown key. Lists are values
    (a user's list replaces the default's), so nothing inside one is touched.
    """
    removed: list[str] = []

    def walk(node, sub, path):
        sub = _resolve(schema, sub)
        if not isinstance(node, dict) or not isinstance(sub, dict):
            return
        for key in list(node):
            ks = _key_schema(schema, sub, str(key))
            if ks is None:
                continue
            if node[key] is None and not _allows_null(schema, ks):
                del node[key]
                removed.append(_dotted([*path, key]))
            else:
                walk(node[key], ks, [*path, key])

    walk(config, schema, [])
    return removed


def schema_message(error, label: str, removed=()) -> str:
    """One line for one :class:`jsonschema.ValidationError`: ``<label>: unknown key <path>
    (did you mean <key>?)`` for a key the schema does not allow, else ``<label>: <path>:
    <jsonschema's message>``. ``removed``: the keys a null removed (:func:`drop_nulls`),
    named when the schema then misses one of them."""
    path = list(error.absolute_path)
    if error.validator == "additionalProperties" and error.validator_value is False \
            and isinstance(error.instance, dict):
        sub = error.schema
        extra = [k for k in error.instance if _key_schema({}, {**sub, "additionalProperties": False},
                                                          str(k)) is None]
        known = list(sub.get("properties", {}))
        return f"{label}: " + "; ".join(unknown_key_message(_dotted([*path, k]), k, known)
                                        for k in extra)
    if error.validator == "required":
        missing = [k for k in error.validator_value if k not in (error.instance or {})]
        key = _dotted([*path, missing[0]]) if missing else _dotted(path)
        if key in removed:
            return f"{label}: {key} is required: null removes a key only where it is optional"
        return f"{label}: missing key {key}"
    where = _dotted(path) or "(top level)"
    message = " ".join(str(error.message).split())
    if len(message) > 300:
        message = message[:297] + "..."
    return f"{label}: {where}: {message}"


def validate_config(config: dict, schema_path, label: str = "config") -> list[str]:
    """Check a workflow config against its JSON schema (YAML) and fill the schema's defaults,
    refusing it with ONE line (:class:`roadpipe.io.InputError`).

    The Snakefiles call this instead of Snakemake's ``validate``, whose refusal is
    jsonschema's multi-line dump of the schema and the instance. First ``key: null`` entries
    are removed where null is not a value (:func:`drop_nulls`, how a user config removes a
    default); then every error is collected and an unknown key wins (a misspelt key also
    makes its correctly spelt one "missing"): ``<label>: unknown key reconstruction.methd (did
    you mean method?)``; else jsonschema's most relevant error, ``<label>: <key>: <why>``.
    The schema's ``default`` of an absent key is filled in, as Snakemake's validate does.
    Returns the dotted paths the nulls removed.
    """
    import copy
    from pathlib import Path

    import jsonschema
    import yaml

    from roadpipe.io import InputError

    schema = yaml.safe_load(Path(schema_path).read_text())
    removed = drop_nulls(config, schema)
    base = jsonschema.validators.validator_for(schema)
    check_properties = base.VALIDATORS["properties"]

    def properties(validator, props, instance, sub):
        if isinstance(instance, dict):
            for key, ks in props.items():
                if isinstance(ks, dict) and "default" in ks:
                    instance.setdefault(key, copy.deepcopy(ks["default"]))
        yield from check_properties(validator, props, instance, sub)

    validator = jsonschema.validators.extend(base, {"properties": properties})(schema)
    errors = list(validator.iter_errors(config))
    if errors:
        unknown = [e for e in errors if e.validator == "additionalProperties"
                   and e.validator_value is False]
        if unknown:
            unknown.sort(key=lambda e: [str(p) for p in e.absolute_path])
            lines = [schema_message(e, label, removed) for e in unknown]
            raise InputError("; ".join([lines[0], *(ln[len(label) + 2:] for ln in lines[1:])]))
        raise InputError(schema_message(jsonschema.exceptions.best_match(errors), label, removed))
    return removed
