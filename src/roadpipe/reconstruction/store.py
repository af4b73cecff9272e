"""The model store: the only reader and writer of a models directory's ``MANIFEST.json``
(format, version, SHA-256 of every file), the model sets it lists, loaded once per process,
the calibrated vehicle it may list and the Kalman route's IRI calibration.
"""

from __future__ import annotations

import copy
import datetime

import functools
import hashlib
import importlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
import numpy as np
from roadpipe.physics import vehicle as _vehicle
from roadpipe.reconstruction.registry import FAMILY_LOADERS
from roadpipe.io import InputError, sha256_file
from roadpipe import __version__
from roadpipe import io
from roadpipe.physics import vehicle as vmod


#: File name of the manifest in a models directory.
MANIFEST_NAME = "MANIFEST.json"


#: Version of the manifest layout written by :func:`write_manifest`. A model set is compatible
#: when its manifest has this format AND was written by the same major.minor roadpipe version.
MANIFEST_FORMAT = 1


#: Assessment settings stored in the manifest (the workflow's ``assessment`` config keys) and
#: their defaults (``classify_band_cpm`` 0.05-1.0 cycles/m, Welch segments of 256 samples).
ASSESSMENT_DEFAULTS = {"classify_band_cpm": [0.05, 1.0], "welch_nperseg": 256}


def _major_minor(version: str) -> tuple[str, ...]:
    return tuple(str(version).split(".")[:2])


def _loader(family: str):
    module, func = FAMILY_LOADERS[family].split(":")
    try:
        return getattr(importlib.import_module(module), func)
    except ImportError:
        raise InputError(f"models of family {family!r} need {module}, which this roadpipe "
                           "does not have") from None


def _window(model) -> tuple[int, int]:
    """(past, future) samples a model's tap window needs around each reconstructed sample."""
    delays = list(getattr(model, "input_delays", (0,))) or [0]
    fb = list(getattr(model, "feedback_delays", ()) or ())
    past = max(max(delays), max(fb) if fb else 0, 0)
    future = max(0, -min(delays))
    return int(past), int(future)


#: The range models' channel sets: name -> (file name in the family's folder, channels).
#: ``roadpipe reconstruct`` reconstructs with the set of the most channels the record has.
RANGE_CHANNEL_SETS = {
    "both": ("ALL.npz", ("accel_sprung_mps2", "accel_front_axle_mps2")),
    "body": ("ALL_body.npz", ("accel_sprung_mps2",)),
    "front_axle": ("ALL_front_axle.npz", ("accel_front_axle_mps2",)),
}


def channel_set_name(channels) -> str:
    """The :data:`RANGE_CHANNEL_SETS` name of ``channels`` (any order), else the channels
    joined by ``+``."""
    for name, (_, chans) in RANGE_CHANNEL_SETS.items():
        if set(chans) == set(channels):
            return name
    return "+".join(channels)


def _parse_stem(stem: str) -> tuple[str, float | None]:
    """``C`` -> ("C", None); ``C_20kmh`` -> ("C", 20.0) (the workflow's file names);
    ``ALL_body`` -> ("ALL", None) (a range model's channel set, :data:`RANGE_CHANNEL_SETS`)."""
    if "_" not in stem:
        return stem, None
    if any(stem + ".npz" == f for f, _ in RANGE_CHANNEL_SETS.values()):
        return "ALL", None
    cls, speed = stem.split("_", 1)
    if not speed.endswith("kmh"):
        raise ValueError(f"model file name {stem!r}: expected CLASS.npz or CLASS_<speed>kmh.npz")
    return cls, float(speed.removesuffix("kmh"))


def describe_family(family: str, files) -> tuple[dict, float]:
    """The manifest entry of one family's model files (layout in :func:`write_manifest`),
    each file loaded to read its channels, spacing, tap window and training input range, and
    hashed; and the models' common spacing [m]."""
    load = _loader(family)
    folder = Path(files[0]).parent
    dxs = set()
    entries, classes, speeds, channels, protocols = {}, set(), set(), [], set()
    per_speed = None
    for path in files:
        cls, speed = _parse_stem(path.stem)
        if per_speed is None:
            per_speed = speed is not None
        elif per_speed != (speed is not None):
            raise ValueError(f"{folder}: mixes per-class and per-speed model files")
        model = load(path)
        dxs.add(round(float(model.dx_m), 12))
        meta = dict(getattr(model, "metadata", {}) or {})
        roads = meta.get("roads_parameters", {}).get("road", {})
        lo = np.asarray(model.input_min, dtype=float).tolist()
        hi = np.asarray(model.input_max, dtype=float).tolist()
        entries[f"{family}/{path.name}"] = {
            "sha256": sha256_file(path),
            "bytes": path.stat().st_size,
            "iso_class": cls,
            "speed_kmh": speed,
            "channels": list(model.channels),
            "window_samples": list(_window(model)),
            "input_min": lo,
            "input_max": hi,
            # one model for every class: the smoothest training drive's half-range per
            # channel, so that the scale rule of check_units does not take a smooth road
            # for a record in g (absent for per-class models: their range is the class's)
            "input_half_range_min": meta.get("input_half_range_min"),
            # a range model's accuracy on the range validation drives (train_range)
            **({"validation": meta["validation"]} if meta.get("validation") else {}),
            "trained_on": {
                "iso_class": meta.get("iso_class", cls),
                "bounds": meta.get("bounds"),
                "speeds_kmh": meta.get("speeds_kmh", [speed] if speed is not None else None),
                "road_length_m": roads.get("length_m"),
            },
        }
        classes.add(cls)
        if speed is not None:
            speeds.add(speed)
        for s in meta.get("speeds_kmh") or []:
            if speed is None:
                speeds.add(float(s))
        channels += [c for c in model.channels if c not in channels]
        protocols.update(getattr(model, "protocols", ()) or ())
    entry = {
        "per_speed": bool(per_speed),
        "classes": sorted(classes),
        "speeds_kmh": sorted(speeds),
        "channels": channels,
        "protocols": sorted(protocols),
        "files": entries,
    }
    if len(dxs) != 1:
        raise ValueError(f"{folder}: models disagree on the sample spacing: {sorted(dxs)} m")
    return entry, dxs.pop()


def model_set_from_files(family: str, files, assessment: dict | None = None) -> "ModelSet":
    """A :class:`ModelSet` of model files given by path (the workflow's rule inputs), described
    exactly as :func:`write_manifest` describes them and loaded as :func:`load_model_set` loads
    them, without a manifest file: the workflow reconstructs with the objects the command
    loads from the models directory."""
    from roadpipe.estimators import narx

    files = [Path(f) for f in files]
    entry, dx = describe_family(family, files)
    manifest = {"manifest_format": MANIFEST_FORMAT, "roadpipe_version": __version__,
                "model_format_version": narx.FORMAT_VERSION, "dx_m": dx,
                "assessment": {**ASSESSMENT_DEFAULTS, **dict(assessment or {})},
                "families": {family: entry}}
    by_name = {f"{family}/{f.name}": f for f in files}
    return ModelSet(family, _load_models(family, entry["files"], by_name.get), manifest,
                    files[0].parent.parent, "")


def _load_models(family: str, entries: dict, path_of) -> dict:
    """``{class: model}`` or ``{class: {grid speed: model}}`` of a family's manifest entries."""
    load = _loader(family)
    models: dict = {}
    for rel, entry in entries.items():
        try:
            model = load(path_of(rel))
        except ValueError as exc:
            raise InputError(str(exc).splitlines()[0]) from None
        if entry["speed_kmh"] is None:
            stem = Path(rel).stem
            # a range model's other channel sets (ALL_body.npz ...) beside ALL.npz
            models[stem if stem.startswith(f"{entry['iso_class']}_") else entry["iso_class"]] = model
        else:
            models.setdefault(entry["iso_class"], {})[float(entry["speed_kmh"])] = model
    return models


def write_manifest(models_dir, assessment_cfg: dict | None = None) -> Path:
    """Write ``MANIFEST.json`` describing every model file under ``models_dir``.

    Scans the family folders of :data:`FAMILY_LOADERS` (``narx/{cls}.npz``,
    ``lookahead/{cls}_{speed}kmh.npz``, ``linear/{cls}_{speed}kmh.npz``; training records
    ``*_record.nc`` and other folders such as ``table4/`` are ignored), loads each model to
    read its channels, spacing, tap window and training input range, and records the file's
    SHA-256.

    Manifest layout (``manifest_format`` 1)::

        {"manifest_format": 1, "roadpipe_version": "0.1.0", "model_format_version": 1,
         "dx_m": 0.25,
         "assessment": {"classify_band_cpm": [0.05, 1.0], "welch_nperseg": 256, ...},
         "families": {"lookahead": {
             "per_speed": true, "classes": ["A", ...], "speeds_kmh": [20.0, ...],
             "channels": ["accel_sprung_mps2"], "protocols": ["lookahead"],
             "files": {"lookahead/A_20kmh.npz": {
                 "sha256": "...", "bytes": 12345, "iso_class": "A", "speed_kmh": 20.0,
                 "channels": [...], "window_samples": [past, future],
                 "input_min": [...], "input_max": [...],
                 "trained_on": {"iso_class": "A", "bounds": [...], "speeds_kmh": [...],
                                "road_length_m": 512.0}}}}}}

    Parameters
    ----------
    models_dir : path-like
        The workflow's ``results/models``.
    assessment_cfg : dict, optional
        The workflow's ``assessment`` config; ``classify_band_cpm`` and ``welch_nperseg``
        (and any other keys given) are stored; missing ones take :data:`ASSESSMENT_DEFAULTS`.

    Returns
    -------
    pathlib.Path
        The manifest written (atomically).
    """
    from roadpipe.estimators import narx

    models_dir = Path(models_dir)
    if not models_dir.is_dir():
        raise io.InputError(f"{models_dir}: no such models directory")
    assessment = {**ASSESSMENT_DEFAULTS, **dict(assessment_cfg or {})}
    families, dxs = {}, set()
    for family in FAMILY_LOADERS:
        folder = models_dir / family
        files = sorted(p for p in folder.glob("*.npz")) if folder.is_dir() else []
        if not files:
            continue
        families[family], dx = describe_family(family, files)
        dxs.add(dx)
    if not families:
        raise io.InputError(f"{models_dir}: no model files in any of "
                            f"{', '.join(f'{f}/' for f in FAMILY_LOADERS)}")
    if len(dxs) != 1:
        raise ValueError(f"{models_dir}: models disagree on the sample spacing: {sorted(dxs)} m")
    manifest = {
        "manifest_format": MANIFEST_FORMAT,
        "roadpipe_version": __version__,
        "model_format_version": narx.FORMAT_VERSION,
        "dx_m": dxs.pop(),
        "assessment": assessment,
        "families": families,
    }
    return io.write_json(models_dir / MANIFEST_NAME, manifest)


@dataclass
class ModelSet:
    """One family's validated models.

    Attributes
    ----------
    family : str
    models : dict
        ``{class: model}`` (narx) or ``{class: {grid speed [km/h]: model}}`` (per-speed).
    manifest : dict
        The whole manifest.
    models_dir : pathlib.Path
    """

    family: str
    models: dict
    manifest: dict
    models_dir: Path
    manifest_sha256: str = ""

    @property
    def info(self) -> dict:
        return self.manifest["families"][self.family]

    @property
    def dx_m(self) -> float:
        return float(self.manifest["dx_m"])

    @property
    def classes(self) -> list[str]:
        return list(self.info["classes"])

    @property
    def speeds_kmh(self) -> list[float]:
        return [float(s) for s in self.info["speeds_kmh"]]

    @property
    def per_speed(self) -> bool:
        return bool(self.info["per_speed"])

    @property
    def channels(self) -> list[str]:
        return list(self.info["channels"])

    @property
    def assessment(self) -> dict:
        return {**ASSESSMENT_DEFAULTS, **self.manifest.get("assessment", {})}

    @property
    def window_samples(self) -> tuple[int, int]:
        w = [e["window_samples"] for e in self.info["files"].values()]
        return max(p for p, _ in w), max(f for _, f in w)

    def provenance(self) -> dict:
        """Where the models came from, for a summary: directory, manifest hash, version."""
        return {"models_dir": str(self.models_dir), "manifest_sha256": self.manifest_sha256,
                "roadpipe_version": self.manifest["roadpipe_version"]}

    def channel_variants(self) -> list["ModelSet"]:
        """One model set per file of a one-model family (the range models' channel sets,
        :data:`RANGE_CHANNEL_SETS`), the most channels first (``ALL.npz`` before another
        of as many); ``[self]`` for a family of class models."""
        files = self.info["files"]
        if len(self.models) < 2 or any(e["speed_kmh"] is not None for e in files.values()) \
                or len({e["iso_class"] for e in files.values()}) != 1:
            return [self]
        out = []
        for rel, entry in files.items():
            stem = Path(rel).stem
            model = self.models.get(stem, self.models.get(entry["iso_class"]))
            info = {**self.info, "files": {rel: entry}, "channels": list(entry["channels"])}
            manifest = {**self.manifest, "families": {**self.manifest["families"], self.family: info}}
            out.append(ModelSet(self.family, {entry["iso_class"]: model}, manifest,
                                self.models_dir, self.manifest_sha256))
        return sorted(out, key=lambda m: (-len(m.channels), "_" in Path(next(iter(m.info["files"]))).stem))

    def channel_set(self) -> dict:
        """What a one-model set reads and how well it did on the validation drives:
        ``name`` (:func:`channel_set_name`), ``channels``, ``file`` and ``validation`` (the
        training record's medians, None when the file does not carry them)."""
        (rel, entry), = self.info["files"].items()
        return {"name": channel_set_name(entry["channels"]), "channels": list(entry["channels"]),
                "file": rel, "validation": entry.get("validation")}

    def entries(self, speeds=None) -> list[dict]:
        """Manifest entries of the models at the given grid speeds (all when None)."""
        out = []
        for entry in self.info["files"].values():
            if speeds is None or entry["speed_kmh"] is None or entry["speed_kmh"] in speeds:
                out.append(entry)
        return out


def load_model_set(models_dir, family: str) -> ModelSet:
    """Load and validate the models of ``family`` listed in ``models_dir/MANIFEST.json``.

    Raises
    ------
    roadpipe.io.InputError
        One line naming the problem: the directory or its manifest is missing ("run `make
        all` first"); the manifest is unreadable, of another manifest format or from another
        major.minor roadpipe version (the rule for compatibility); the family is not in it;
        a listed file is missing, or its SHA-256 differs from the manifest (tampered or
        replaced); a file fails :func:`roadpipe.estimators.narx.load_model`'s own checks.
    """
    models_dir = Path(models_dir)
    hint = "run `make all` first, or pass --models DIR"
    if not models_dir.is_dir():
        raise InputError(f"{models_dir}: models directory not found; {hint}")
    path = models_dir / MANIFEST_NAME
    if not path.is_file():
        raise InputError(f"{models_dir}: no {MANIFEST_NAME} (not a complete model set); {hint}")
    try:
        manifest = json.loads(path.read_text())
        fmt, version = manifest["manifest_format"], manifest["roadpipe_version"]
        families = manifest["families"]
        dx = float(manifest["dx_m"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, UnicodeDecodeError):
        raise InputError(f"{path}: not a valid roadpipe model manifest; {hint}") from None
    if not (math.isfinite(dx) and 0 < dx <= 10):
        raise InputError(f"{path}: dx_m {manifest['dx_m']!r} is not a sample spacing "
                         f"(finite, 0-10 m); the manifest is damaged; {hint}")
    if fmt != MANIFEST_FORMAT or _major_minor(version) != _major_minor(__version__):
        raise InputError(
            f"{models_dir}: model set written by roadpipe {version} (manifest format {fmt}); "
            f"this is roadpipe {__version__} (format {MANIFEST_FORMAT}), which needs the same "
            "major.minor version: retrain with `make all`")
    if family not in families:
        raise InputError(f"{models_dir}: no {family} models in {MANIFEST_NAME} "
                         f"(it lists {', '.join(sorted(families)) or 'none'}); {hint}")
    for rel, entry in families[family]["files"].items():
        file = models_dir / rel
        if not file.is_file():
            raise InputError(f"{file}: listed in {MANIFEST_NAME} but missing; {hint}")
        if sha256_file(file) != entry["sha256"]:
            raise InputError(f"{file}: SHA-256 differs from {MANIFEST_NAME} (file altered or "
                             f"replaced since the manifest was written); {hint}")
    models = _load_models(family, families[family]["files"], lambda rel: models_dir / rel)
    return ModelSet(family, models, manifest, models_dir, sha256_file(path))


#: The packaged vehicle used when neither ``--vehicle`` nor a calibrated vehicle of the models
#: directory is given: the nominal vehicle the user believes in.
DEFAULT_KALMAN_VEHICLE = "haul_truck"


#: Calibrated vehicle of a models directory (written by calibration from a known road, listed
#: in MANIFEST.json under "vehicle").
CALIBRATED_VEHICLE = "vehicle/calibrated.yaml"


#: Conformal calibration of the self-calibrated smoother's IRI interval, in a models directory
#: (rule kalman_iri_calibration).
KALMAN_IRI_CALIBRATION = "kalman/iri_calibration.json"


def kalman_iri_calibration_of(models_dir) -> dict | None:
    """The conformal IRI calibration of ``models_dir`` (:data:`KALMAN_IRI_CALIBRATION`,
    :func:`roadpipe.estimators.kalman.conformal_iri_calibration`), or None when there is none."""
    if models_dir is None:
        return None
    path = Path(models_dir) / KALMAN_IRI_CALIBRATION
    if not path.is_file():
        return None
    need = {"widening_factor": (int, float), "n_drives": int, "level": (int, float),
            "guaranteed": bool, "method": str}
    try:
        cal = json.loads(path.read_text())
        bad = [k for k, t in need.items() if not isinstance(cal.get(k), t)
               or (t is not bool and isinstance(cal.get(k), bool))]
    except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
        bad = ["(not a JSON object)"]
    if bad:
        raise InputError(f"{path}: not an IRI calibration of roadpipe.estimators.kalman.conformal_iri_calibration "
                         f"(missing or mistyped: {', '.join(bad)}); delete it or rerun the workflow")
    factor = float(cal["widening_factor"])
    if not (math.isfinite(factor) and factor > 0):
        raise InputError(f"{path}: widening_factor must be finite and > 0, got {factor!r}")
    return cal


def _manifest_vehicle_entry(manifest: dict):
    """The manifest's entry for :data:`CALIBRATED_VEHICLE` (a dict, possibly empty), or None
    when the manifest does not list it. Accepted layouts of ``manifest["vehicle"]``: the
    relative path itself; ``{"file": path, ...}`` (or ``"path"``); ``{"files": {path: {...}}}``;
    ``{path: {...}}``."""
    entry = manifest.get("vehicle")
    if entry is None:
        return None
    if isinstance(entry, str):
        return {} if entry == CALIBRATED_VEHICLE else None
    if not isinstance(entry, dict):
        return None
    if entry.get("file", entry.get("path")) == CALIBRATED_VEHICLE:
        return entry
    files = entry.get("files", entry)
    if isinstance(files, dict) and CALIBRATED_VEHICLE in files:
        sub = files[CALIBRATED_VEHICLE]
        return {**{k: v for k, v in entry.items() if k != "files"},
                **(sub if isinstance(sub, dict) else {})}
    return None


def _trained_without_vehicle(manifest_path) -> bool:
    """Whether a models manifest says its models had no vehicle model (``"vehicle":
    {"model": "unknown"}``, :data:`roadpipe.applications.survey.NO_VEHICLE_ENTRY`)."""
    try:
        entry = json.loads(Path(manifest_path).read_text()).get("vehicle")
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, AttributeError):
        return False
    return isinstance(entry, dict) and entry.get("model") == "unknown"


def kalman_vehicle(vehicle=None, models_dir=None) -> tuple[dict, float, dict, list[str]]:
    """The vehicle the Kalman route starts from: ``(params, payload_fraction, info, warnings)``.

    ``--vehicle NAME_OR_YAML`` when given (:func:`roadpipe.physics.vehicle.load_parameters`); else the
    calibrated vehicle of the models directory, ``<models>/vehicle/calibrated.yaml``, when it
    exists AND ``MANIFEST.json`` lists it under ``"vehicle"`` (its ``sha256``, when listed, must
    match; its ``payload_fraction``, when listed, is the starting payload); else the packaged
    :data:`DEFAULT_KALMAN_VEHICLE`, stated as the nominal vehicle the user believes in. A
    calibrated file the manifest does not list is ignored with a warning (the manifest was
    rewritten by a retraining after the calibration); one without any manifest is an
    InputError (an incomplete directory), as is a corrupt manifest. A models directory
    whose manifest says it was trained without a vehicle model (``vehicle: unknown`` survey) is
    an InputError without ``--vehicle``: the packaged default would be a guess.
    """
    warnings = []
    if vehicle is not None:
        try:
            params = vmod.load_parameters(vehicle)
        except ValueError as exc:
            raise InputError(f"--vehicle: {str(exc).splitlines()[0]}") from None
        return params, 0.0, {"source": "--vehicle", "vehicle": str(vehicle),
                             "name": str(params.get("name", vehicle))}, warnings
    if models_dir is not None:
        models_dir = Path(models_dir)
        file = models_dir / CALIBRATED_VEHICLE
        manifest_path = models_dir / MANIFEST_NAME
        try:
            manifest = read_manifest(models_dir)   # corrupt: refused, not read as "no vehicle"
        except ValueError as exc:
            raise InputError(f"{exc}; restore the models directory (or pass --vehicle to use "
                             "a vehicle file instead)") from None
        if manifest is not None and not file.is_file() and \
                _manifest_vehicle_entry(manifest) is not None:
            raise InputError(f"{manifest_path} lists the calibrated vehicle {CALIBRATED_VEHICLE}, "
                             f"which is missing from {models_dir}; restore it, recalibrate, or "
                             "pass --vehicle")
        if not file.is_file() and _trained_without_vehicle(manifest_path):
            raise InputError(f"{models_dir}: its models were trained without a vehicle model "
                             "(survey vehicle: unknown); --method kalman needs one: pass "
                             "--vehicle NAME_OR_YAML (a packaged name such as passenger_car, or "
                             "a parameter file)")
        if file.is_file() and not manifest_path.is_file():
            raise InputError(f"{file}: a calibrated vehicle without the {MANIFEST_NAME} that "
                             f"vouches for it ({models_dir} is incomplete); restore the "
                             "manifest, recalibrate, or pass --vehicle FILE to use a vehicle "
                             "file as it is")
        if file.is_file():
            entry = None
            if manifest_path.is_file():
                try:
                    entry = _manifest_vehicle_entry(json.loads(manifest_path.read_text()))
                except (json.JSONDecodeError, UnicodeDecodeError):
                    entry = None
            if entry is None:
                warnings.append(f"{file} is not listed in {manifest_path} under \"vehicle\": "
                                f"ignored; using the packaged {DEFAULT_KALMAN_VEHICLE}")
            else:
                sha = entry.get("sha256")
                if sha and sha != sha256_file(file):
                    raise InputError(f"{file}: SHA-256 differs from {MANIFEST_NAME} (file altered "
                                     "since calibration); recalibrate or pass --vehicle")
                try:
                    params = vmod.load_parameters(file)
                except ValueError as exc:
                    raise InputError(str(exc).splitlines()[0]) from None
                payload = float(entry.get("payload_fraction", 0.0) or 0.0)
                return params, payload, {
                    "source": "calibrated vehicle of the models directory", "vehicle": str(file),
                    "name": str(params.get("name", "calibrated")),
                    "manifest_sha256": sha256_file(manifest_path),
                    "calibration": {k: v for k, v in entry.items() if k != "sha256"}}, warnings
    params = vmod.load_parameters(DEFAULT_KALMAN_VEHICLE)
    return params, 0.0, {
        "source": f"packaged {DEFAULT_KALMAN_VEHICLE}: the nominal vehicle the user believes in "
                  "(no --vehicle, no calibrated vehicle in the models directory)",
        "vehicle": DEFAULT_KALMAN_VEHICLE,
        "name": str(params.get("name", DEFAULT_KALMAN_VEHICLE))}, warnings


#: Model sets kept loaded by :func:`cached_model_set` in one process (a batch of files, the
#: survey's drives): the most recently used ones.
MODEL_CACHE_SIZE = 8


def _model_set_key(models_dir, family: str):
    """What a loaded model set depends on: the directory as given and resolved, the family,
    the SHA-256 of ``MANIFEST.json`` and (name, size, mtime, inode) of every file it lists
    for ``family``; None when that cannot be read (:func:`load_model_set` then says why)."""
    models_dir = Path(models_dir)
    try:
        raw = (models_dir / MANIFEST_NAME).read_bytes()
        files = json.loads(raw)["families"][family]["files"]
        stats = []
        for rel in sorted(files):
            st = (models_dir / rel).stat()
            stats.append((rel, st.st_size, st.st_mtime_ns, st.st_ino))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return (str(models_dir), str(models_dir.resolve()), family, hashlib.sha256(raw).hexdigest(),
            tuple(stats))


@functools.lru_cache(maxsize=MODEL_CACHE_SIZE)
def _load_model_set_cached(key) -> ModelSet:
    return load_model_set(key[0], key[2])


def cached_model_set(models_dir, family: str) -> ModelSet:
    """:func:`load_model_set`, once per process for the same models: kept while the manifest's
    SHA-256 and the size, mtime and inode of every listed file stay the same (a file replaced
    or retrained is read and SHA-256-checked again; a refused set is never kept). The models
    are shared by the calls (read-only); each call gets its own copy of the manifest, which
    summaries carry parts of. :func:`clear_model_cache` forgets them."""
    import copy
    import dataclasses

    key = _model_set_key(models_dir, family)
    if key is None:
        return load_model_set(models_dir, family)
    ms = _load_model_set_cached(key)
    return dataclasses.replace(ms, models=dict(ms.models), manifest=copy.deepcopy(ms.manifest))


def clear_model_cache() -> None:
    """Forget the model sets :func:`cached_model_set` keeps."""
    _load_model_set_cached.cache_clear()


#: Where :func:`register_vehicle` lists the calibrated vehicle in a models directory, and the
#: file's conventional place there.
MANIFEST_VEHICLE_KEY = "vehicle"


CALIBRATED_VEHICLE_FILE = "vehicle/calibrated.yaml"


def _yaml_scalar(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def _plain(obj):
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_plain(v) for v in list(obj)]
    return _yaml_scalar(obj)


def save_calibrated_vehicle(params: dict, path, provenance: dict):
    """Write a calibrated vehicle as YAML of the layout of ``data/haul_truck.yaml``.

    ``params`` is a complete parameter dict (e.g. :meth:`KnownRoadCalibration.vehicle_parameters`:
    the payload folded into the body, so the file is the laden truck at payload 0); it is
    validated (:func:`roadpipe.physics.vehicle.validate_parameters`) before anything is written. The
    file starts with a comment block saying what made it: roadpipe's version, the UTC time and
    one ``# key: value`` line per ``provenance`` entry (values as one-line JSON). Written
    atomically (:func:`roadpipe.io.atomic_path`); loadable by
    :func:`roadpipe.physics.vehicle.load_parameters` (a path ending in ``.yaml``).

    Returns
    -------
    pathlib.Path
    """
    import json
    from pathlib import Path

    import yaml

    path = Path(path)
    if path.suffix not in (".yaml", ".yml"):
        raise ValueError(f"{path}: a vehicle file must end in .yaml or .yml")
    params = _plain(copy.deepcopy(params))
    _vehicle.validate_parameters(params)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    lines = [f"# Calibrated vehicle: written by roadpipe {__version__} "
             f"(roadpipe.reconstruction.store.save_calibrated_vehicle) at {stamp}.",
             "# Layout of roadpipe/data/haul_truck.yaml; load with "
             "roadpipe.physics.vehicle.load_parameters(path).",
             "# The payload of the calibration run is in body.sprung_mass_kg and "
             "pitch_inertia_kgm2 (use it at payload_fraction 0)."]
    for key, value in (provenance or {}).items():
        text = json.dumps(io._jsonable(value), sort_keys=False, default=str)
        lines.append(f"# {key}: {text}".replace("\n", " "))
    class _Dumper(yaml.SafeDumper):          # mappings in block style, lists in flow style
        pass

    _Dumper.add_representer(list, lambda d, v: d.represent_sequence(
        "tag:yaml.org,2002:seq", v, flow_style=True))
    body = yaml.dump(params, Dumper=_Dumper, sort_keys=False, default_flow_style=False, width=100)
    with io.atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n" + body)
    return path


def register_vehicle(models_dir, path, info: dict | None = None):
    """List the calibrated vehicle ``path`` in ``<models_dir>/MANIFEST.json``.

    Sets the top-level key ``"vehicle"`` to ``{"file": <path relative to models_dir, e.g.
    "vehicle/calibrated.yaml">, "sha256": <of the file>, "bytes": ..., **info}``, keeping every
    other key of the manifest (read-modify-write under an exclusive ``flock`` on the models
    directory itself, so no lock file is left; written atomically by
    :func:`roadpipe.io.write_json`).
    Without a manifest one is started with ``manifest_format`` and ``roadpipe_version`` (of
    :mod:`roadpipe.reconstruction.reconstruct`) and the vehicle only; note that
    :func:`roadpipe.reconstruction.store.write_manifest` rewrites the whole manifest (register again
    after it). ``path`` must lie inside ``models_dir``.

    Returns
    -------
    dict
        The ``"vehicle"`` entry written.
    """
    import fcntl
    import os
    import hashlib
    import json
    from pathlib import Path

    models_dir = Path(models_dir)
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such vehicle file")
    try:
        rel = path.resolve().relative_to(models_dir.resolve())
    except ValueError:
        raise ValueError(f"{path}: not inside the models directory {models_dir}") from None
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    entry = {"file": rel.as_posix(), "sha256": digest, "bytes": path.stat().st_size,
             **dict(info or {})}
    manifest_path = models_dir / "MANIFEST.json"
    fd = os.open(models_dir, os.O_RDONLY)   # lock the directory itself: no lock file left
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        manifest = read_manifest(models_dir)
        if manifest is None:
            from roadpipe.reconstruction import store
            manifest = {"manifest_format": store.MANIFEST_FORMAT,
                        "roadpipe_version": __version__}
        manifest[MANIFEST_VEHICLE_KEY] = entry
        io.write_json(manifest_path, manifest)
    finally:
        os.close(fd)   # releases the lock
    return json.loads(json.dumps(entry))


def read_manifest(models_dir):
    """``<models_dir>/MANIFEST.json`` as a dict, None when there is none; ValueError when it
    is not a JSON object."""
    import json
    from pathlib import Path

    p = Path(models_dir) / "MANIFEST.json"
    if not p.exists():
        return None
    def strict(token):   # roadpipe writes strict JSON: a NaN token is damage
        raise json.JSONDecodeError(f"non-strict token {token}", token, 0)

    try:
        manifest = json.loads(p.read_text(), parse_constant=strict)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{p}: corrupt: not a readable JSON manifest (truncated? "
                         f"{' '.join(str(exc).split())})") from None
    if not isinstance(manifest, dict):
        raise ValueError(f"{p}: the manifest is not a JSON object")
    return manifest
