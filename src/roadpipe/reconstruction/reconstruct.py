"""``roadpipe reconstruct``: a user's own acceleration record in; road profile, ISO class, IRI out.

The command uses the networks the workflow trained (``results/models``) and never sees a true
profile, so the paper's ``open_loop`` protocol (true profile in the feedback taps, DESIGN: the
trap) is refused. Steps, each a pure function here:

1. :func:`load_model_set` — the model set of one family, validated against its
   ``MANIFEST.json`` (:func:`write_manifest`): format and version, SHA-256 of every file.
2. :func:`read_record` — the acceleration record (CSV or netCDF), its position in distance
   (the true travelled distance: ``distance_m``, or ``time_s`` mapped through the speed,
   offset by the input's stationing) and the speed at every sample. A time-logged record
   (``time_s`` with ``speed_kmh``; the speed may be empty on rows without a GPS value, gaps
   up to :data:`MAX_SPEED_GAP_S` bridged in time by :func:`fill_speed_gaps`) is mapped by
   :func:`roadpipe.reconstruction.records.distance_from_speed`; a known logger delay (``--sensor-delay-s``)
   moves the samples back by delay x speed (:func:`roadpipe.reconstruction.records.apply_sensor_delay`).
3. :func:`resample` — the accelerations and the speed onto the models' spacing dx by
   :func:`roadpipe.reconstruction.records.to_distance_grid`,
   the code the generalisation set uses too: when downsampling, the training logger's
   8th-order Butterworth at 0.4 x the output rate applied forwards and backwards (zero
   phase, no delay, as ``vehicle.simulate(antialias="zero_phase")`` samples the training
   data; DESIGN: sensor timing); interpolation only when upsampling; a stop's samples merged.
4. :func:`check_units` — zero-mean dynamic accelerations in m/s^2 within the amplitude range
   the models were trained on (rule in its docstring); for a range family also
   :func:`check_speed_range` — the speed at every grid sample within the trained range.
5. Range families (:data:`RANGE_FAMILIES`, the default ``--method range``): the one model
   reconstructs from :class:`roadpipe.reconstruction.reconstructors.DriveRecord` (accelerations and the
   speed at every sample), no class selection. Per-class families: :func:`reconstruct_all` +
   :func:`roadpipe.estimators.select.select_psd_consistency` — every class network reconstructs the
   record at its mean speed; the class network is chosen from the accelerations alone.
6. :func:`assess_profile` — ISO 8608 class (Welch PSD, fixed-slope fit of Gd(n0)), IRI (ASTM
   E1926) per record and per segment, and :func:`roadpipe.physics.defects.detect_depressions` (the
   workflow's detector too).
7. :func:`write_outputs` — ``profile.csv``, ``profile.nc``, ``summary.json``, ``profile.png``,
   ``psd.png``, all or nothing (:func:`roadpipe.io.atomic_outputs`).

Methods and protocols: :data:`ROUTES` maps ``(--method, --protocol)`` to a model family
(a folder of ``results/models``) and :data:`FAMILY_LOADERS` names each family's loader;
:data:`DEFAULT_METHOD` (``range``) and :data:`DEFAULT_PROTOCOLS` the defaults (a
``--protocol`` alone implies its method).
A new family is a :data:`FAMILY_LOADERS` entry and a :data:`ROUTES` line (and a
:data:`RANGE_FAMILIES` entry when it is one model taking the speed at every sample).

Import cost: this module imports only the standard library and numpy at import time (it is
imported by :mod:`roadpipe.applications.cli` to register the subcommand); everything else is imported
inside the functions.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: File name of the manifest in a models directory.
MANIFEST_NAME = "MANIFEST.json"
#: Version of the manifest layout written by :func:`write_manifest`. A model set is compatible
#: when its manifest has this format AND was written by the same major.minor roadpipe version.
MANIFEST_FORMAT = 1
#: Family folders :func:`write_manifest` scans, and the loader of each (``module:function``;
#: ``roadpipe.estimators.linear`` may not exist yet — its folder is then refused with a message).
FAMILY_LOADERS = {
    "narx": "roadpipe.estimators.narx:load_model",
    "lookahead": "roadpipe.estimators.narx:load_model",
    "linear": "roadpipe.estimators.linear:load_any",
    "range_linear": "roadpipe.reconstruction.reconstructors:load",
}
#: (method, protocol) -> model family. ``open_loop`` is never here: it needs the true profile.
ROUTES = {
    ("range", "range_linear"): "range_linear",
    ("network", "lookahead"): "lookahead",
    ("network", "closed_loop"): "narx",
    ("linear", "linear"): "linear",
    ("kalman", "kalman_selfcal"): "kalman",
    ("kalman", "kalman"): "kalman",
}
#: ``--method`` when none is given: one range model for every speed and class (issue 11).
DEFAULT_METHOD = "range"
#: ``--protocol`` when none is given, per method.
DEFAULT_PROTOCOLS = {"range": "range_linear", "network": "lookahead", "linear": "linear",
                     "kalman": "kalman_selfcal"}
#: Families that need no trained models: model-based (the vehicle's parameters instead;
#: :func:`run_kalman`). ``kalman_selfcal`` estimates the vehicle factors from the record,
#: ``kalman`` (``--no-selfcal``) smooths with the nominal vehicle as it is.
MODEL_FREE_FAMILIES = frozenset({"kalman"})
#: Families of :mod:`roadpipe.reconstruction.reconstructors`: ONE model for every speed, payload and class
#: (no class selection), applied with the speed at every sample of the record
#: (:class:`roadpipe.reconstruction.reconstructors.DriveRecord`). The other families are per class (and per
#: grid speed) and assume a constant speed.
RANGE_FAMILIES = frozenset({"range_linear"})
#: Longest stretch [s] of a time-logged record without a speed value (a GPS beside a faster
#: IMU logs speed on some rows only, and loses its fix in tunnels or under trees) that
#: :func:`read_record` bridges by linear interpolation in time. Measured from the last fix
#: before the gap to the first after it (from the record's start / to its end for a gap there,
#: where the nearest fix is held). 2 s at 50 km/h is 28 m of assumed constant acceleration.
MAX_SPEED_GAP_S = 2.0
#: Assessment settings stored in the manifest (the workflow's ``assessment`` config keys) and
#: their defaults (``classify_band_cpm`` 0.05-1.0 cycles/m, Welch segments of 256 samples).
ASSESSMENT_DEFAULTS = {"classify_band_cpm": [0.05, 1.0], "welch_nperseg": 256}
#: Relative speed variation above which a variable-speed record gets a warning.
SPEED_VARIATION_WARN = 0.10
#: Amplitude tolerance of the unit check (see :func:`check_units`).
SCALE_TOLERANCE = 2.0
OUTPUT_FILES = ("profile.csv", "profile.nc", "summary.json", "profile.png", "psd.png")


def _input_error(message: str):
    from roadpipe.io import InputError

    return InputError(message)


def _sha256_file(path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _major_minor(version: str) -> tuple[str, ...]:
    return tuple(str(version).split(".")[:2])


def _loader(family: str):
    module, func = FAMILY_LOADERS[family].split(":")
    try:
        return getattr(importlib.import_module(module), func)
    except ImportError:
        raise _input_error(f"models of family {family!r} need {module}, which this roadpipe "
                           "does not have") from None


def _window(model) -> tuple[int, int]:
    """(past, future) samples a model's tap window needs around each reconstructed sample."""
    delays = list(getattr(model, "input_delays", (0,))) or [0]
    fb = list(getattr(model, "feedback_delays", ()) or ())
    past = max(max(delays), max(fb) if fb else 0, 0)
    future = max(0, -min(delays))
    return int(past), int(future)


def _parse_stem(stem: str) -> tuple[str, float | None]:
    """``C`` -> ("C", None); ``C_20kmh`` -> ("C", 20.0) (the workflow's file names)."""
    if "_" not in stem:
        return stem, None
    cls, speed = stem.split("_", 1)
    if not speed.endswith("kmh"):
        raise ValueError(f"model file name {stem!r}: expected CLASS.npz or CLASS_<speed>kmh.npz")
    return cls, float(speed.removesuffix("kmh"))


# ----------------------------------------------------------------------------- manifest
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
    from roadpipe import __version__, io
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
        load = _loader(family)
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
                "sha256": _sha256_file(path),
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
        families[family] = {
            "per_speed": bool(per_speed),
            "classes": sorted(classes),
            "speeds_kmh": sorted(speeds),
            "channels": channels,
            "protocols": sorted(protocols),
            "files": entries,
        }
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
    from roadpipe import __version__
    from roadpipe.io import InputError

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
        float(manifest["dx_m"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, UnicodeDecodeError):
        raise InputError(f"{path}: not a valid roadpipe model manifest; {hint}") from None
    if fmt != MANIFEST_FORMAT or _major_minor(version) != _major_minor(__version__):
        raise InputError(
            f"{models_dir}: model set written by roadpipe {version} (manifest format {fmt}); "
            f"this is roadpipe {__version__} (format {MANIFEST_FORMAT}), which needs the same "
            "major.minor version: retrain with `make all`")
    if family not in families:
        raise InputError(f"{models_dir}: no {family} models in {MANIFEST_NAME} "
                         f"(it lists {', '.join(sorted(families)) or 'none'}); {hint}")
    load = _loader(family)
    models: dict = {}
    for rel, entry in families[family]["files"].items():
        file = models_dir / rel
        if not file.is_file():
            raise InputError(f"{file}: listed in {MANIFEST_NAME} but missing; {hint}")
        if _sha256_file(file) != entry["sha256"]:
            raise InputError(f"{file}: SHA-256 differs from {MANIFEST_NAME} (file altered or "
                             f"replaced since the manifest was written); {hint}")
        try:
            model = load(file)
        except ValueError as exc:
            raise InputError(str(exc).splitlines()[0]) from None
        if entry["speed_kmh"] is None:
            models[entry["iso_class"]] = model
        else:
            models.setdefault(entry["iso_class"], {})[float(entry["speed_kmh"])] = model
    return ModelSet(family, models, manifest, models_dir, _sha256_file(path))


# ----------------------------------------------------------------------------- input record
@dataclass
class Record:
    """An acceleration record in the distance domain.

    Attributes
    ----------
    distance_m : ndarray
        Front-axle position [m], non-decreasing (not necessarily uniform; repeated at a
        stop of a time-logged drive). The true travelled distance: the input's stationing
        (``distance_m``), or the integral of the speed over ``time_s`` from the first
        ``distance_m`` value (0 without one); ``source["stationing"]`` says which.
    channels : dict of str to ndarray
        Accelerations [m/s^2] at ``distance_m``.
    speed_kmh : float
        The drive's (mean) speed [km/h].
    source : dict
        Input file, its SHA-256, position column, where the speed came from.
    warnings : list of str
    sample_speed_kmh : ndarray or None
        Speed [km/h] at every sample of ``distance_m`` (>= 0; 0 at a stop): the speed column
        at each sample (gaps bridged in time, :data:`MAX_SPEED_GAP_S`), or the constant
        speed. The range families reconstruct with it sample by sample.
    """

    distance_m: np.ndarray
    channels: dict
    speed_kmh: float
    source: dict
    warnings: list = field(default_factory=list)
    sample_speed_kmh: np.ndarray | None = None


def _csv_header(path: Path) -> list[str]:
    for line in path.read_text(errors="replace").splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            return [h.strip() for h in line.split(",")]
    return []


def _suggest(missing: str, found) -> str:
    import difflib

    close = difflib.get_close_matches(missing, list(found), n=1, cutoff=0.6)
    return f" (is {close[0]!r} meant to be {missing}?)" if close else ""


def _read_csv_column_with_gaps(path: Path, name: str) -> np.ndarray:
    """One numeric CSV column in which empty and ``nan`` cells are allowed (NaN); the rows
    as :func:`roadpipe.io.read_csv_columns` counts them (``#`` and blank lines skipped, its
    line numbers in messages). Other non-numbers and +-inf are an InputError."""
    from roadpipe.io import InputError

    lines = [ln for ln in path.read_text(errors="replace").splitlines()
             if ln.strip() and not ln.lstrip().startswith("#")]
    header = [h.strip() for h in lines[0].split(",")]
    i = header.index(name)
    out = np.empty(len(lines) - 1)
    for row, line in enumerate(lines[1:], start=2):
        cells = line.split(",")
        cell = cells[i].strip() if i < len(cells) else ""
        if cell == "" or cell.lower() == "nan":
            out[row - 2] = np.nan
            continue
        try:
            out[row - 2] = float(cell)
        except ValueError:
            raise InputError(f"{path}: line {row}, column {name}: {cell!r} is not a number") from None
        if not math.isfinite(out[row - 2]):
            raise InputError(f"{path}: line {row}, column {name}: {cell!r} is not finite "
                             "(leave the cell empty where there is no value)")
    return out


#: Columns that may be empty or NaN on some rows (bridged by :func:`read_record`).
_GAPPY_COLUMNS = ("speed_kmh",)


def _increasing(values) -> bool:
    return bool((np.diff(values) > 0).all())


def _read_columns(path: Path, channels, extra=("speed_kmh",), *,
                  prefer_time: bool = False) -> tuple[dict, str]:
    """Numeric columns of a CSV or netCDF record, validated; and the position column used.

    Every column must be complete (no empty, NaN or inf value) except those of
    :data:`_GAPPY_COLUMNS` (``speed_kmh``), which may be empty or NaN on some rows. The
    position column is ``distance_m`` when present, else ``time_s``; with ``prefer_time``
    (no ``--speed-kmh``) a strictly increasing ``time_s`` beside a ``speed_kmh`` column is
    the position (a time-logged record: its ``distance_m``, if any, gives only the
    stationing offset and need not increase). The position must increase strictly.
    """
    from roadpipe import io

    if not path.is_file():
        raise io.InputError(f"{path}: no such file")
    if path.suffix == ".nc":
        ds = io.read_netcdf(path)
        found = [str(v) for v in ds.variables]
        raw = {k: np.asarray(ds[k].values, dtype=float) for k in found
               if ds[k].ndim == 1 and np.issubdtype(ds[k].dtype, np.number)}
    else:
        if path.stat().st_size == 0 or not _csv_header(path):
            raise io.InputError(f"{path}: empty file")
        found = _csv_header(path)
        raw = None
    if "distance_m" not in found and "time_s" not in found:
        raise io.InputError(f"{path}: no position column: need distance_m, or time_s with "
                            f"--speed-kmh or a speed_kmh column; found {', '.join(found) or 'none'}")
    for c in channels:
        if c not in found:
            raise io.InputError(f"{path}: missing column {c} (needed by the models){_suggest(c, found)}; "
                                f"found {', '.join(found)}")
    positions = [c for c in ("distance_m", "time_s") if c in found]
    wanted = positions[:1] + list(channels)
    optional = [c for c in (*positions[1:], *extra) if c not in wanted and c in found]
    if raw is None:
        gappy = [c for c in optional if c in _GAPPY_COLUMNS]
        cols = io.read_csv_columns(path, wanted, [c for c in optional if c not in gappy])
        for c in gappy:
            cols[c] = _read_csv_column_with_gaps(path, c)
        where = lambda i: f"line {i + 2}"  # noqa: E731  (io.read_csv_columns' numbering)
    else:
        cols = {c: raw[c] for c in wanted + optional if c in raw}
        missing = [c for c in wanted if c not in cols]
        if missing:
            raise io.InputError(f"{path}: variable(s) {', '.join(missing)} are not 1-D numeric")
        for c, v in cols.items():
            bad = np.isinf(v) if c in _GAPPY_COLUMNS else ~np.isfinite(v)
            if bad.any():
                raise io.InputError(f"{path}: {c} has {int(bad.sum())} "
                                    f"{'inf' if c in _GAPPY_COLUMNS else 'NaN/inf'} value(s), "
                                    f"first at index {int(np.argmax(bad))}")
        where = lambda i: f"index {i}"  # noqa: E731
    return cols, _position_column(path, cols, positions[0], prefer_time, where)


def _position_column(path, cols: dict, first: str, prefer_time: bool, where) -> str:
    """The position column of a record's columns (rule of :func:`_read_columns`), checked to
    increase strictly; ``first`` is the one present of ``distance_m``, ``time_s`` in that order."""
    from roadpipe import io

    if (prefer_time and "time_s" in cols and "speed_kmh" in cols
            and _increasing(cols["time_s"])):
        position = "time_s"
    else:
        position = first
    if cols[position].size < 2:
        raise io.InputError(f"{path}: only {cols[position].size} sample(s)")
    steps = np.diff(cols[position])
    if (steps <= 0).any():
        raise io.InputError(f"{path}: column {position} does not increase strictly "
                            f"({where(int(np.argmax(steps <= 0)) + 1)})")
    return position


def _sensor_delay(value) -> float:
    """``--sensor-delay-s`` checked by :func:`roadpipe.reconstruction.records.check_delay`, as an InputError."""
    from roadpipe.reconstruction import records

    try:
        return records.check_delay(value)
    except ValueError as exc:
        raise _input_error(f"--sensor-delay-s: {exc}") from None


def fill_speed_gaps(path, time_s, speed_kmh) -> tuple[np.ndarray, dict | None]:
    """Bridge the rows without a speed (NaN) of a time-logged record.

    A GPS logs the speed at 1-10 Hz beside a 100-1000 Hz IMU, so most rows may have none,
    and it loses its fix under trees or in a tunnel. Between two values the speed is
    interpolated linearly in time; before the first (after the last) value the nearest is
    held. A gap is measured from the last value before it to the first after it (from the
    record's start / to its end at the ends); one longer than :data:`MAX_SPEED_GAP_S` is an
    InputError naming its time and length (and how many such gaps there are).

    Returns
    -------
    (speed_kmh, note)
        The speed at every row [km/h]; ``note`` (for ``source["speed_gaps"]``) says how many
        rows had a value and the longest gap, None when no row lacked one.
    """
    from roadpipe.io import InputError

    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_kmh, dtype=float)
    ok = np.isfinite(v)
    if ok.all():
        return v, None
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        raise InputError(f"{path}: speed_kmh has no value on any row")
    inner = np.flatnonzero(np.diff(idx) > 1)   # gaps in time order: start, between, end
    head, tail = int(idx[0] > 0), int(idx[-1] < t.size - 1)
    g_from = np.concatenate([t[:1]] * head + [t[idx[inner]]] + [t[idx[-1:]]] * tail)
    g_to = np.concatenate([t[idx[:1]]] * head + [t[idx[inner + 1]]] + [t[-1:]] * tail)
    where = (["at the start of the record"] * head + ["between speed values"] * inner.size
             + ["at the end of the record"] * tail)
    lengths = g_to - g_from
    long = np.flatnonzero(lengths > MAX_SPEED_GAP_S * (1 + 1e-9))
    if long.size:
        a, b, where = g_from[long[0]], g_to[long[0]], where[long[0]]
        more = f" ({long.size} such gaps, the longest {lengths[long].max():.3g} s)" if long.size > 1 else ""
        raise InputError(
            f"{path}: speed_kmh has a gap of {b - a:.3g} s from t = {a:.6g} s to {b:.6g} s "
            f"({where}){more}, longer than the {MAX_SPEED_GAP_S:g} s bridged by interpolation "
            "(MAX_SPEED_GAP_S); cut the record there or supply the speed")
    filled = np.interp(t, t[idx], v[idx])
    step = np.median(np.diff(t[idx])) if idx.size > 1 else math.nan
    note = (f"speed_kmh given on {idx.size} of {t.size} rows (median {step:.3g} s apart), "
            f"interpolated linearly in time between them; longest gap {lengths.max():.3g} s "
            f"(at most {MAX_SPEED_GAP_S:g} s is bridged)")
    return filled, note


def read_record(path, channels, speed_kmh: float | None = None,
                sensor_delay_s: float = 0.0, *, per_sample_speed: bool = False) -> Record:
    """Read an acceleration record and put it in the distance domain.

    Position (all through :mod:`roadpipe.reconstruction.records`, the code the generalisation set uses),
    always the true travelled distance of the front axle:

    - **time-logged** (a strictly increasing ``time_s`` and a ``speed_kmh`` column, no
      ``--speed-kmh``): the trapezoidal integral of the speed over time
      (:func:`roadpipe.reconstruction.records.distance_from_speed`), starting at the input's stationing
      (the first value of a ``distance_m`` column, whose other values are not used) or at 0
      without one. A stop (speed 0) gives repeated positions that :func:`resample` merges.
    - else ``distance_m`` when present (the input's stationing);
    - else ``time_s`` x the constant ``--speed-kmh``, from 0.

    ``source["distance_from"]`` and ``source["stationing"]`` say which.

    Speed at every sample (``Record.sample_speed_kmh``; the range families use it sample by
    sample): the ``speed_kmh`` column at each sample, the constant ``--speed-kmh``, or
    ``distance_m / time_s`` differentiated (``numpy.gradient``). The drive's (mean) speed
    ``Record.speed_kmh`` is ``--speed-kmh``, else the time mean of the column for a time-logged
    record (distance over time), the harmonic mean for a distance-logged one, else distance /
    time. For the per-speed families (``per_sample_speed`` False), a speed that varies by more
    than 10 % around its mean gets a warning (those models assume a constant speed and are
    applied at the mean); with ``per_sample_speed`` the varying speed is handled, no warning.

    Speed gaps: in a time-logged record ``speed_kmh`` may be empty (or NaN) on rows without a
    GPS fix (a 1-10 Hz GPS beside a 100-1000 Hz IMU). :func:`fill_speed_gaps` interpolates it
    linearly in time across gaps up to :data:`MAX_SPEED_GAP_S` (2 s), holding the nearest value
    at the record's ends; a longer gap is an InputError naming its time and length. Without a
    usable ``time_s`` the speed column must be complete. The accelerations (and
    ``distance_m``, ``time_s``) must always be complete.

    A known logger delay ``sensor_delay_s`` (accelerations logged at t describe the vehicle
    at t - delay, :func:`roadpipe.reconstruction.records.apply_sensor_delay`) moves every sample back: with
    ``time_s`` the corrected times are mapped through the drive's track
    (:func:`roadpipe.reconstruction.records.positions_at`, the speed per sample likewise taken at the
    corrected times); a ``distance_m`` record without (a strictly increasing) ``time_s``
    moves back by delay x speed (the ``speed_kmh`` column per sample, else the constant
    speed). It is recorded in ``source`` (``sensor_delay_s``, and a ``sensor_delay_note``
    when > 0), not as a warning.

    Parameters
    ----------
    path : path-like
        CSV with a header (``#`` lines ignored) or netCDF (``.nc``).
    channels : sequence of str
        Acceleration columns the models need [m/s^2].
    speed_kmh : float, optional
        Constant speed [km/h] (``--speed-kmh``); overrides a ``speed_kmh`` column.
    sensor_delay_s : float
        The logger's known delay [s], >= 0 (``--sensor-delay-s``; default 0).
    per_sample_speed : bool
        The models take the speed at every sample (range families): no constant-speed warning.

    Raises
    ------
    roadpipe.io.InputError
        Missing/empty file, missing columns, non-numeric or NaN/inf values, non-increasing
        position, missing or negative speed (0 only in a time-logged record), a speed gap
        longer than :data:`MAX_SPEED_GAP_S`, a negative or NaN delay. NaN/inf gaps in the
        accelerations are not bridged: the tap windows would read invented data.
    """
    path = Path(path)
    delay = _sensor_delay(sensor_delay_s)
    cols, position = _read_columns(path, channels, prefer_time=speed_kmh is None)
    source = {"input_file": str(path), "input_sha256": _sha256_file(path),
              "position_column": position}
    return _record_from_columns(path, cols, channels, source, speed_kmh, delay, per_sample_speed)


def record_from_logger(logged, channels, speed_kmh: float | None = None,
                       sensor_delay_s: float = 0.0, *, per_sample_speed: bool = False) -> Record:
    """:func:`read_record` of a logger record already read by
    :func:`roadpipe.reconstruction.logger.read_logger`, without the file round trip.

    The same :class:`Record` as ``read_record`` of the file
    :meth:`~roadpipe.reconstruction.logger.LoggerRecord.to_csv` writes (that CSV, read back, differs only by
    its 9-10 significant digits): its columns ``time_s``, ``speed_kmh`` (gaps already
    bridged), the accelerations and ``distance_m``, taken as time-logged unless ``speed_kmh``
    is given. ``source`` names the logger file and its SHA-256, and carries the logger
    reader's notes (``logger_notes``: units, gravity, gaps, rate) and decisions (``logger``).

    Raises
    ------
    roadpipe.io.InputError
        A channel the models need is not in the record; otherwise as :func:`read_record`.
    """
    from roadpipe.io import InputError

    path = Path(logged.source.get("file", "<logger record>"))
    delay = _sensor_delay(sensor_delay_s)
    missing = [c for c in channels if c not in logged.channels]
    if missing:
        raise InputError(f"{path}: no {' or '.join(missing)} in the logger record (needed by the "
                         f"models); it has {', '.join(logged.channels) or 'no acceleration'} "
                         "(map the file's column with the logger mapping)")
    cols = {"time_s": np.asarray(logged.time_s, dtype=float),
            "speed_kmh": np.asarray(logged.speed_kmh, dtype=float),
            **{c: np.asarray(logged.channels[c], dtype=float) for c in channels},
            "distance_m": np.asarray(logged.distance_m, dtype=float)}
    position = _position_column(path, cols, "distance_m", speed_kmh is None,
                                lambda i: f"sample {i}")
    source = {"input_file": str(path), "input_sha256": logged.source.get("sha256"),
              "position_column": position, "logger_notes": list(logged.notes),
              "logger": {k: v for k, v in logged.source.items() if k not in ("file", "sha256")}}
    return _record_from_columns(path, cols, channels, source, speed_kmh, delay, per_sample_speed)


def _record_from_columns(path: Path, cols: dict, channels, source: dict, speed_kmh, delay: float,
                         per_sample_speed: bool) -> Record:
    """The body of :func:`read_record` once the columns are read: position, speed, delay."""
    from roadpipe.reconstruction import records
    from roadpipe.io import InputError

    warnings = []
    position = source["position_column"]
    t = cols.get("time_s")
    timed = t is not None and bool((np.diff(t) > 0).all())  # a usable time track
    v_col = cols.get("speed_kmh")
    if speed_kmh is not None and v_col is not None:
        mean = float(np.nanmean(v_col)) if np.isfinite(v_col).any() else math.nan
        if not abs(mean - speed_kmh) <= 0.05 * speed_kmh:
            warnings.append(f"--speed-kmh {speed_kmh:g} used; the speed_kmh column "
                            f"(mean {mean:.3g} km/h) was ignored")
        v_col = None
    if v_col is not None and not np.isfinite(v_col).all():
        if not timed:
            bad = ~np.isfinite(v_col)
            raise InputError(f"{path}: speed_kmh has {int(bad.sum())} empty/NaN value(s), first "
                             f"at sample {int(np.argmax(bad))}; gaps in the speed are bridged only "
                             "in a time-logged record (a strictly increasing time_s column)")
        v_col, gap_note = fill_speed_gaps(path, t, v_col)
        source["speed_gaps"] = gap_note
    time_logged = v_col is not None and timed
    if v_col is not None:
        # a time-logged drive may stop; a distance-sampled one cannot (positions increase)
        bad = v_col < 0 if time_logged else v_col <= 0
        if bad.any():
            raise InputError(f"{path}: speed_kmh must be {'>= 0' if time_logged else '> 0'} "
                             f"(first bad value at sample {int(np.argmax(bad))})")
    if time_logged:
        if "distance_m" in cols:
            start = float(cols["distance_m"][0])
            source["stationing"] = (f"offset {start:g} m: the first value of the input's "
                                    "distance_m column; distances from the integrated speed")
        else:
            start = 0.0
            source["stationing"] = "from 0 m at the first sample (no distance_m column)"
        x = records.distance_from_speed(t, v_col, start_m=start)
        speed = 3.6 * (x[-1] - x[0]) / (t[-1] - t[0])
        v_samples = v_col
        source["speed_from"] = "speed_kmh column (time mean)"
        source["distance_from"] = "time_s x speed (integral of speed_kmh over time_s)"
        track = (t, x)
    elif position == "distance_m":
        x = cols["distance_m"]
        if speed_kmh is not None:
            speed, source["speed_from"] = float(speed_kmh), "--speed-kmh"
            v_samples = np.full(x.size, speed)
        elif v_col is not None:
            speed = float(1.0 / np.mean(1.0 / v_col))  # distance-sampled: harmonic mean
            v_samples = v_col
            source["speed_from"] = "speed_kmh column (mean)"
        elif t is not None:
            if not timed:
                raise InputError(f"{path}: column time_s does not increase strictly")
            speed = 3.6 * (x[-1] - x[0]) / (t[-1] - t[0])
            v_samples = 3.6 * np.gradient(x, t)
            source["speed_from"] = "distance_m / time_s"
        else:
            raise InputError(f"{path}: no speed: pass --speed-kmh or add a speed_kmh column")
        source["distance_from"] = "distance_m"
        source["stationing"] = "the input's distance_m column"
        track = (t, x) if timed else None
    else:
        if speed_kmh is None:
            raise InputError(f"{path}: time_s needs a speed: pass --speed-kmh or add a "
                             "speed_kmh column")
        x = records.distance_from_speed(t, speed_kmh)
        speed, source["speed_from"] = float(speed_kmh), "--speed-kmh"
        v_samples = np.full(x.size, speed)
        source["distance_from"] = "time_s x speed"
        source["stationing"] = "from 0 m at the first sample (no distance_m column)"
        track = (t, x)
    if not (math.isfinite(speed) and speed > 0):
        raise InputError(f"{path}: speed {speed:g} km/h is not > 0")
    source["sensor_delay_s"] = delay
    if delay > 0:
        if track is not None:  # where the drive was at the corrected times
            corrected = records.apply_sensor_delay(track[0], delay)
            x = records.positions_at(*track, corrected)
            v_samples = np.interp(corrected, track[0], v_samples)
            how = "applied to time_s before the mapping to distance"
        else:
            v = v_samples / 3.6  # [m/s], per sample
            x = x - delay * v
            how = "applied as delay x speed to distance_m"
            if (np.diff(x) <= 0).any():
                raise InputError(f"{path}: --sensor-delay-s {delay:g} x speed_kmh makes "
                                 f"distance_m non-increasing (sample "
                                 f"{int(np.argmax(np.diff(x) <= 0)) + 1}); add a time_s column")
        source["sensor_delay_note"] = (
            f"known logger delay {delay:g} s {how}: samples moved back by "
            f"{delay * speed / 3.6:.3g} m at the mean speed {speed:.3g} km/h")
    spread = float(np.max(np.abs(v_samples - speed)) / speed)
    if spread > SPEED_VARIATION_WARN and not per_sample_speed:
        warnings.append(f"speed varies by up to {100 * spread:.0f} % around its mean "
                        f"{speed:.3g} km/h; the models assume a constant speed and were "
                        "applied at the mean")
    source["speed_kmh"] = speed
    return Record(np.asarray(x, dtype=float), {c: cols[c] for c in channels}, speed, source,
                  warnings, np.asarray(v_samples, dtype=float))


def resample(distance_m, channels: dict, dx_m: float,
             linear: tuple = ("speed_kmh",)) -> tuple[np.ndarray, dict, str | None]:
    """Put a record on the models' uniform spacing ``dx_m``: :func:`roadpipe.reconstruction.records.to_distance_grid`.

    Zero phase, consistent with the training data: a record finer than ``dx_m`` is
    interpolated to a fine uniform grid, low-passed by the training logger's 8th-order
    Butterworth at 0.4 / dx cycles/m forwards and backwards (no delay, as
    ``vehicle.simulate(antialias="zero_phase")`` samples the training responses) and sampled
    at ``x0 + k dx`` (x0 the first position); a coarser record is interpolated only; samples
    at one position (a stop) are averaged. A record already at ``dx_m`` is returned as it is.
    The channels of ``linear`` that the record has (by default the speed, ``speed_kmh``) are
    interpolated linearly, neither splined nor filtered (``to_distance_grid``'s item 5).

    Returns
    -------
    (distance_m, channels, note)
        ``note`` says what was done (None when nothing was).

    Raises
    ------
    roadpipe.io.InputError
        The record cannot be put on the grid (message of ``to_distance_grid``).
    """
    from roadpipe.reconstruction import records

    try:
        return records.to_distance_grid(distance_m, channels, dx_m, antialias="zero_phase",
                                        linear=tuple(k for k in linear if k in channels))
    except ValueError as exc:
        raise _input_error(f"resampling to {dx_m:g} m: {exc}") from None


# ----------------------------------------------------------------------------- checks
def _models_at(model_set: ModelSet, speed_kmh: float, extrapolate: bool):
    """Grid speeds (with blend weights) used at ``speed_kmh``; warnings; raises outside range."""
    from roadpipe.applications import experiment
    from roadpipe.io import InputError

    grid = model_set.speeds_kmh
    if not grid:
        return None, []
    lo, hi = min(grid), max(grid)
    if lo - 1e-9 <= speed_kmh <= hi + 1e-9:
        if model_set.per_speed:
            return experiment.speed_weights(speed_kmh, grid), []
        return None, []
    if not extrapolate:
        raise InputError(f"speed {speed_kmh:.3g} km/h is outside the range the {model_set.family} "
                         f"models were trained for ({lo:g}-{hi:g} km/h); pass "
                         "--allow-extrapolation to use the nearest trained speed")
    nearest = min(grid, key=lambda g: abs(g - speed_kmh))
    warn = (f"speed {speed_kmh:.3g} km/h is outside the trained range {lo:g}-{hi:g} km/h: "
            + (f"used the {nearest:g} km/h models (--allow-extrapolation)" if model_set.per_speed
               else "extrapolating (--allow-extrapolation)"))
    return ([(nearest, 1.0)] if model_set.per_speed else None), [warn]


def check_units(channels: dict, model_set: ModelSet, speeds=None, allow: bool = False) -> list[str]:
    """Reject accelerations whose offset or scale suggests the wrong unit.

    Rule, per channel ``a`` the models use (their training range ``input_min``/``input_max``
    is in the manifest):

    1. **Static offset** — dynamic accelerations of a drive are zero-mean (the networks were
       trained on such); ``|mean(a)| > 3 std(a)`` and ``|mean(a)| > 0.05`` is an error. The
       message says "gravity included" when the mean is 7.8-11.8 (9.81 m/s^2) and "in g with
       gravity" when it is 0.8-1.2.
    2. **Scale** — the peak ``p = max|a - mean(a)|`` is compared with the training ranges of
       the models used at this speed (all classes): ``r_lo`` the smallest half-range
       ``(input_max - input_min) / 2`` (smoothest class, its upper-bound road dominating),
       ``r_hi`` the largest. The smoothest drive trained on is the lower-bound road of that
       class, about ``r_lo / 2`` (a factor 4 in PSD is 2 in amplitude). With the tolerance
       ``SCALE_TOLERANCE = 2``: ``p < r_lo / 4`` is "too small — in g?" (a record in g is
       9.81 x smaller), ``p > 2 r_hi`` is "too large — in mm/s^2, cm/s^2 or milli-g?".
       With ``allow`` (``--allow-extrapolation``) the scale rule warns instead.

    What it cannot catch: a record in g with gravity removed, of a road rough enough that
    ``p`` lands inside the trained range (for an A-H model set, roads rougher than about
    class B look like a smoother road in m/s^2). Scale alone cannot tell these apart.

    Returns
    -------
    list of str
        Warnings (also: the record's peak beyond the whole training range).
    """
    from roadpipe.io import InputError

    warnings = []
    entries = model_set.entries(speeds)
    for c, a in channels.items():
        lo_hi = [(e["input_min"][e["channels"].index(c)], e["input_max"][e["channels"].index(c)])
                 for e in entries if c in e["channels"]]
        if not lo_hi:
            continue
        a = np.asarray(a, dtype=float)
        mean, std = float(np.mean(a)), float(np.std(a))
        if abs(mean) > 3 * std and abs(mean) > 0.05:
            if 7.8 <= abs(mean) <= 11.8:
                why = "gravity (9.81 m/s^2) is included: subtract the static mean"
            elif 0.8 <= abs(mean) <= 1.2:
                why = "looks like g with gravity included: convert to m/s^2 (x 9.81) and remove gravity"
            else:
                why = "the networks expect dynamic (zero-mean) accelerations in m/s^2"
            raise InputError(f"{c}: mean {mean:.3g} is {abs(mean) / max(std, 1e-300):.0f} x its "
                             f"standard deviation; {why}")
        half = [(hi - lo) / 2 for lo, hi in lo_hi]
        r_lo, r_hi = min(half), max(half)
        smallest = [e["input_half_range_min"][e["channels"].index(c)] for e in entries
                    if c in e["channels"] and e.get("input_half_range_min")]
        if smallest:   # a model trained on every class: its smoothest drive sets the floor
            r_lo = min(r_lo, 2.0 * min(smallest))
        peak = float(np.max(np.abs(a - mean)))
        message = None
        if peak < r_lo / (2 * SCALE_TOLERANCE):
            message = (f"{c}: peak {peak:.3g} m/s^2 is {r_lo / max(peak, 1e-300):.1f} x below the "
                       f"smallest training range ({r_lo:.3g} m/s^2): in g? (x 9.81 for m/s^2)")
        elif peak > SCALE_TOLERANCE * r_hi:
            message = (f"{c}: peak {peak:.3g} m/s^2 is {peak / r_hi:.1f} x above the largest "
                       f"training range ({r_hi:.3g} m/s^2): in mm/s^2, cm/s^2 or milli-g?")
        if message and not allow:
            raise InputError(message + "; if the unit is right, pass --allow-extrapolation")
        if message:
            warnings.append(message + " (--allow-extrapolation: reconstructed anyway)")
        elif peak > r_hi:
            warnings.append(f"{c}: peak {peak:.3g} m/s^2 exceeds every training range "
                            f"(largest {r_hi:.3g} m/s^2): the networks extrapolate")
    return warnings


# ----------------------------------------------------------------------------- reconstruction
def reconstruct_all(model_set: ModelSet, channels: dict, speed_kmh: float, protocol: str,
                    weights=None, progress=None) -> dict:
    """Every class network's reconstruction of the record ``{class: elevation [m]}``.

    Per-speed families blend the grid speeds of ``weights`` (``[(speed, weight), ...]``, see
    :func:`roadpipe.applications.experiment.speed_weights`); NaN where a network's window is incomplete.
    """
    out = {}
    for i, cls in enumerate(model_set.classes):
        if progress:
            progress(f"reconstructing with the class {cls} network ({i + 1}/{len(model_set.classes)})")
        entry = model_set.models[cls]
        pairs = weights if isinstance(entry, dict) else [(None, 1.0)]
        z = 0.0
        for speed, w in pairs:
            model = entry[speed] if isinstance(entry, dict) else entry
            u = np.column_stack([channels[c] for c in model.channels])
            z = z + w * model.predict(u, protocol)
        out[cls] = np.asarray(z, dtype=float)
    return out


def _finite_span(z) -> slice:
    ok = np.flatnonzero(np.isfinite(z))
    return slice(int(ok[0]), int(ok[-1]) + 1) if ok.size else slice(0, 0)


def assess_profile(distance_m, elevation_m, dx_m: float, segment_m: float, assessment: dict) -> dict:
    """ISO 8608 class, Gd(n0), PSD, IRI (whole and per segment) and depressions of a profile."""
    from roadpipe.physics import assess, defects

    band = tuple(assessment["classify_band_cpm"])
    nperseg = int(assessment["welch_nperseg"])
    n, g = assess.welch_psd(elevation_m, dx_m, nperseg=nperseg)   # classify_profile's, once
    gd = assess.fit_gd_n0(n, g, band_cpm=band)
    iri = assess.iri(elevation_m, dx_m, segment_m=segment_m)
    return {
        "iso_class": assess.iso_class_of(gd), "gd_n0_m3": gd,
        "iri_m_per_km": iri["iri_m_per_km"],
        "segments_iri_m_per_km": [float(v) for v in iri["segments_iri_m_per_km"]],
        "segment_end_m": [float(distance_m[0] + e) for e in iri["segment_end_m"]],
        "n_cpm": n, "psd_m3": g, "band_cpm": band,
        "defects": defects.detect_depressions(distance_m, elevation_m, dx_m),
    }


# ----------------------------------------------------------------------------- figures
def profile_figure(x, z, result: dict, title: str, elevation_std=None, segment_interval=None):
    """The reconstructed profile with detected depressions marked, and IRI per segment.

    ``elevation_std`` [m] (the Kalman route): the +-2 sigma band around the profile.
    ``segment_interval`` (``[{"low", "high", ...}]`` per segment): the IRI interval of each
    segment as error bars on its bar.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 4.6), layout="constrained")
    ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
    if elevation_std is not None:
        sd = 1000 * np.asarray(elevation_std, dtype=float)
        ax.fill_between(x, 1000 * z - 2 * sd, 1000 * z + 2 * sd, color="tab:green", alpha=0.25,
                        linewidth=0, label="+-2 sigma (posterior)")
    ax.plot(x, 1000 * z, color="tab:green", linewidth=0.8, label="reconstructed profile")
    for i, d in enumerate(result["defects"]):
        zi = 1000 * float(np.interp(d["position_m"], x, z))
        ax.plot(d["position_m"], zi, "v", color="tab:red", markersize=7,
                label="detected depression" if i == 0 else None)
        ax.annotate(f"{d['position_m']:.1f} m", (d["position_m"], zi), textcoords="offset points",
                    xytext=(0, -14), ha="center", fontsize="x-small", color="tab:red")
    ax.set_ylabel("Elevation [mm]")
    ax.set_title(title, fontsize="small")
    ax.legend(fontsize="x-small", loc="upper right")
    ends = np.asarray(result["segment_end_m"])
    starts = np.concatenate([[x[0]], ends[:-1]])
    ax2.bar(starts, result["segments_iri_m_per_km"], width=ends - starts, align="edge",
            color="0.7", edgecolor="0.3", linewidth=0.5)
    if segment_interval is not None:
        med = np.asarray(result["segments_iri_m_per_km"], dtype=float)
        lo = np.array([s["low"] for s in segment_interval], dtype=float)
        hi = np.array([s["high"] for s in segment_interval], dtype=float)
        ax2.errorbar(0.5 * (starts + ends), med, yerr=[med - lo, hi - med], fmt="none",
                     ecolor="tab:red", elinewidth=0.8, capsize=2,
                     label=f"{100 * segment_interval[0].get('level', IRI_LEVEL):.0f} % interval")
    ax2.axhline(result["iri_m_per_km"], color="tab:blue", linewidth=0.8,
                label=f"whole record {result['iri_m_per_km']:.2f} m/km")
    ax2.set_ylabel("IRI [m/km]")
    ax2.set_xlabel("Distance [m]")
    ax2.legend(fontsize="x-small", loc="upper right")
    return fig


def psd_figure(result: dict, title: str):
    """Welch PSD of the reconstruction on the ISO 8608 chart, with the fitted Gd(n0) line."""
    from matplotlib.figure import Figure

    from roadpipe.applications.plots import iso_chart
    from roadpipe.physics.road import ISO_N0_CPM, displacement_psd

    fig = Figure(figsize=(6.0, 4.6), layout="constrained")
    ax = fig.subplots()
    n, g = result["n_cpm"], result["psd_m3"]
    ok = g > 0
    ylim = (float(g[ok].min()) / 30, float(g[ok].max()) * 30) if ok.any() else None
    iso_chart(ax, n_range=(0.01, 10.0), ylim=ylim)
    ax.plot(n[ok], g[ok], color="tab:green", linewidth=1.0, label="reconstruction (Welch)")
    lo, hi = result["band_cpm"]
    nb = np.geomspace(lo, hi, 32)
    ax.plot(nb, displacement_psd(nb, result["gd_n0_m3"]), color="tab:red", linewidth=1.6,
            label=f"fit Gd(n0) = {result['gd_n0_m3']:.3g} m$^3$ (class {result['iso_class']})")
    ax.axvline(ISO_N0_CPM, color="0.5", linewidth=0.5, linestyle=":")
    ax.set_title(title, fontsize="small")
    ax.legend(fontsize="x-small", loc="lower left")
    return fig


# ----------------------------------------------------------------------------- command
def check_speed_range(speed_kmh, trained_kmh, family: str, allow: bool = False):
    """The speed at every grid sample against a range model's trained range.

    A sample is outside when its speed is below ``trained_kmh[0]`` or above
    ``trained_kmh[1]`` (1e-9 km/h tolerance); a stop, merged by the resampling, is a sample
    at (or near) 0 km/h and counts as outside. Any sample outside is an InputError naming the
    range, the lowest and highest speed seen and the share of the record outside, unless
    ``allow`` (``--allow-extrapolation``): then the speed the model uses is clipped to the
    range and a warning says how many samples were affected.

    Returns
    -------
    (speed_used_kmh, warnings, info)
        ``info`` for the summary: min/max seen, trained range, share outside, clipped.
    """
    from roadpipe.io import InputError

    v = np.asarray(speed_kmh, dtype=float)
    lo, hi = (float(s) for s in trained_kmh)
    outside = (v < lo - 1e-9) | (v > hi + 1e-9)
    share = float(outside.mean())
    info = {"per_sample": True, "min_kmh": float(v.min()), "max_kmh": float(v.max()),
            "mean_kmh": float(v.mean()), "trained_range_kmh": [lo, hi],
            "outside_share": share, "outside_samples": int(outside.sum()),
            "clipped": bool(outside.any())}
    if not outside.any():
        return v, [], info
    seen = (f"the record's speed spans {v.min():.3g}-{v.max():.3g} km/h: {100 * share:.3g} % of "
            f"its {v.size} samples ({int(outside.sum())}) are outside the {lo:.3g}-{hi:.3g} km/h "
            f"the {family} model was trained for")
    if not allow:
        raise InputError(f"{seen} (a stop counts as outside); pass --allow-extrapolation to "
                         "clip the speed the model uses to that range")
    return np.clip(v, lo, hi), [f"{seen}: the speed the model uses was clipped to the range "
                                "there (--allow-extrapolation)"], info


# ----------------------------------------------------------------------------- kalman route
#: Acceleration columns the Kalman route uses, those of the record among these (both when
#: present: the sprung mass sees the long waves, the front axle the short ones and the hop).
KALMAN_CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")
#: Station spacing [m] of the Kalman route (the workflow's; no model set fixes it).
KALMAN_DX_M = 0.25
#: The packaged vehicle used when neither ``--vehicle`` nor a calibrated vehicle of the models
#: directory is given: the nominal vehicle the user believes in.
DEFAULT_KALMAN_VEHICLE = "haul_truck"
#: Calibrated vehicle of a models directory (written by calibration from a known road, listed
#: in MANIFEST.json under "vehicle").
CALIBRATED_VEHICLE = "vehicle/calibrated.yaml"
#: Floor of each channel's measurement noise rms, relative to the channel's rms (see
#: :func:`kalman_measurement_variance`).
NOISE_FLOOR = 0.05
#: Posterior draws (``--samples``) and the central probability of the IRI interval.
DEFAULT_SAMPLES = 100
IRI_LEVEL = 0.9
#: Slowest speed [km/h] at a grid station the time-domain model accepts: a stop (merged by
#: :func:`resample` into one station at ~0 km/h) has no sampling interval dx / v.
KALMAN_MIN_SPEED_KMH = 5.0
#: Self-calibration needs at least this many segments of ``selfcal.SEGMENT_M``.
MIN_SELFCAL_SEGMENTS = 2


#: Conformal calibration of the self-calibrated smoother's IRI interval, in a models directory
#: (rule kalman_iri_calibration).
KALMAN_IRI_CALIBRATION = "kalman/iri_calibration.json"


def kalman_iri_calibration_of(models_dir) -> dict | None:
    """The conformal IRI calibration of ``models_dir`` (:data:`KALMAN_IRI_CALIBRATION`,
    :func:`roadpipe.estimators.kalman.conformal_iri_calibration`), or None when there is none."""
    from roadpipe.io import InputError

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


def kalman_measurement_variance(noise_psd, channels: dict, speed_kmh, dx_m: float,
                                floor: float = NOISE_FLOOR):
    """Measurement noise variance per distance sample [(m/s^2)^2] of each channel.

    Derivation: the calibration's sensor noise is white in TIME with one-sided PSD ``N_c``
    [(m/s^2)^2/Hz]. At speed v [m/s] a frequency f is the wave number n = f / v, so in
    distance its PSD is ``N_c v`` per cycle/m (what :mod:`roadpipe.estimators.selfcal`'s likelihood adds
    to the spectral matrix). White noise of variance R on stations dx apart has the one-sided
    PSD ``2 R dx`` over 0 .. 1/(2 dx); equating the two in the band the calibration saw gives

        R_c = N_c v / (2 dx).

    The smoother takes one R per channel: v is the record's mean speed (R scales with v; at
    varying speed the noise is then slightly over-told at the slow stations, under-told at
    the fast ones).

    Floor: ``R_c >= (floor std_c)^2`` (default :data:`NOISE_FLOOR` = 5 % of the channel's
    rms). The smoother's zero-phase model has unit gain up to the Nyquist wave number, while
    the resampled record was low-passed above ~0.3/dx (the logger's Butterworth, forwards and
    backwards): the calibration band stops at 0.35/dx and does not see that model error. On a
    noise-free simulated record the sprung channel's noise comes out at the optimiser's lower
    bound (1e-11 (m/s^2)^2/Hz, R ~ 5e-10), the smoother then trusts the low-passed record to
    say there is no road above the cutoff, and the posterior collapses onto its mean (draws'
    IRI = the mean's, interval < 1 % wide). Measured on a 512 m class C drive of the exact
    truck +0.3 GVW at 30-60 km/h (seed 4242), both channels, 128 m calibration segments: 90 %
    IRI interval 8.38-8.44 m/km without a floor (2 of 26 20 m segments covered), 8.32-8.52
    with 5 % (25 of 26); true 8.51. (With the earlier 64 m segments: 7.78-7.87 without a floor,
    8.32-8.46 with 2 %.)

    Returns
    -------
    (variances, notes)
        ``variances`` in the order of ``channels``; ``notes`` says which channels got the floor.
    """
    v = float(np.mean(np.asarray(speed_kmh, dtype=float))) / 3.6
    out, notes = [], []
    for c, a in channels.items():
        told = float(noise_psd[c]) * v / (2.0 * dx_m)
        low = (floor * float(np.std(a))) ** 2
        out.append(max(told, low))
        if low > told:
            notes.append(f"{c}: estimated sensor noise {math.sqrt(told):.3g} m/s^2 rms is below "
                         f"the floor {floor:g} x the channel's rms ({math.sqrt(low):.3g} m/s^2), "
                         "which the smoother uses (model error above the anti-alias cutoff)")
    return out, notes


def _record_names(path: Path) -> list[str]:
    """The column (CSV) or variable (netCDF) names of a record."""
    from roadpipe import io

    if not path.is_file():
        raise io.InputError(f"{path}: no such file")
    if path.suffix == ".nc":
        return [str(v) for v in io.read_netcdf(path).variables]
    if path.stat().st_size == 0:
        raise io.InputError(f"{path}: empty file")
    return _csv_header(path)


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
    calibrated file the manifest does not list is ignored with a warning. A models directory
    whose manifest says it was trained without a vehicle model (``vehicle: unknown`` survey) is
    an InputError without ``--vehicle``: the packaged default would be a guess.
    """
    from roadpipe.physics import vehicle as vmod
    from roadpipe.io import InputError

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
        if not file.is_file() and _trained_without_vehicle(manifest_path):
            raise InputError(f"{models_dir}: its models were trained without a vehicle model "
                             "(survey vehicle: unknown); --method kalman needs one: pass "
                             "--vehicle NAME_OR_YAML (a packaged name such as passenger_car, or "
                             "a parameter file)")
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
                if sha and sha != _sha256_file(file):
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
                    "manifest_sha256": _sha256_file(manifest_path),
                    "calibration": {k: v for k, v in entry.items() if k != "sha256"}}, warnings
    params = vmod.load_parameters(DEFAULT_KALMAN_VEHICLE)
    return params, 0.0, {
        "source": f"packaged {DEFAULT_KALMAN_VEHICLE}: the nominal vehicle the user believes in "
                  "(no --vehicle, no calibrated vehicle in the models directory)",
        "vehicle": DEFAULT_KALMAN_VEHICLE,
        "name": str(params.get("name", DEFAULT_KALMAN_VEHICLE))}, warnings


def _check_offsets(channels: dict) -> None:
    """Zero-mean dynamic accelerations (the first rule of :func:`check_units`; the Kalman
    route has no training range to check the scale against)."""
    from roadpipe.io import InputError

    for c, a in channels.items():
        mean, std = float(np.mean(a)), float(np.std(a))
        if std <= 0:
            raise InputError(f"{c}: constant ({mean:g}); not an acceleration record")
        if abs(mean) > 3 * std and abs(mean) > 0.05:
            why = ("gravity (9.81 m/s^2) is included: subtract the static mean"
                   if 7.8 <= abs(mean) <= 11.8 else
                   "the model expects dynamic (zero-mean) accelerations in m/s^2")
            raise InputError(f"{c}: mean {mean:.3g} is {abs(mean) / std:.0f} x its standard "
                             f"deviation; {why}")


def run_kalman(input_path, out_dir, *, protocol="kalman_selfcal", speed_kmh=None,
               models_dir="results/models", vehicle=None, segment_m=20.0,
               sensor_delay_s=0.0, samples=DEFAULT_SAMPLES, seed=0, progress=None,
               profile_format="csv", figures: bool = True, record=None,
               profile_out: dict | None = None, netcdf: bool = True) -> dict:
    """``roadpipe reconstruct --method kalman``: model-based, no trained models.

    1. :func:`read_record` (channels: those of :data:`KALMAN_CHANNELS` in the record) and
       :func:`resample` onto :data:`KALMAN_DX_M` with the speed per station, as the other
       routes; a station slower than :data:`KALMAN_MIN_SPEED_KMH` (a stop) is refused.
    2. The vehicle (:func:`kalman_vehicle`).
    3. ``kalman_selfcal``: :func:`roadpipe.estimators.selfcal.self_calibrate` on the record (payload,
       suspension stiffness/damping and tyre stiffness factors, road level and waviness, noise
       per channel); an estimate on its bound or not identifiable is a warning in
       summary.json. ``kalman`` (``--no-selfcal``): the vehicle as it is, noise
       :data:`NOISE_FLOOR` x each channel's rms.
    4. :class:`roadpipe.estimators.kalman.KalmanSmoother` with the (calibrated) vehicle at the speed per
       station, measurement noise :func:`kalman_measurement_variance`, road level
       moment-matched to the record (the prior is ISO w = 2; the calibration's Gd(n0) and
       waviness are reported, not imposed: with w != 2 a fixed Gd(n0) would mis-scale the
       prior in the band the accelerations carry); the smoothed mean and standard deviation.
    5. ``samples`` posterior draws (seeded), IRI 90 % interval overall and per segment
       (:func:`roadpipe.estimators.kalman.iri_interval`) and ISO class probabilities
       (:func:`roadpipe.estimators.kalman.class_probabilities`). The reported IRI and class are those of
       the draws (median, most probable class): the mean profile is shrunk where the data say
       little (DESIGN "Shrinkage"); the mean's own values are in ``mean_profile``.
    """
    import time

    from roadpipe import io
    from roadpipe.estimators import kalman, selfcal

    say = progress or (lambda msg: None)
    samples = int(samples)
    if samples < 2:
        raise io.InputError(f"--samples must be >= 2, got {samples}")
    input_path = Path(input_path)
    names = _record_names(input_path) if record is None else list(record.channels)
    chans_used = [c for c in KALMAN_CHANNELS if c in names]
    if not chans_used:
        raise io.InputError(f"{input_path}: no acceleration column the Kalman route uses: need "
                            f"{' and/or '.join(KALMAN_CHANNELS)}; found {', '.join(names) or 'none'}")
    params, payload0, vinfo, warnings = kalman_vehicle(vehicle, models_dir)
    conformal = kalman_iri_calibration_of(models_dir) if protocol == "kalman_selfcal" else None
    say(f"reading {input_path} ({', '.join(chans_used)})")
    rec = (read_record(input_path, chans_used, speed_kmh, sensor_delay_s, per_sample_speed=True)
           if record is None else
           record_from_logger(record, chans_used, speed_kmh, sensor_delay_s, per_sample_speed=True))
    warnings += list(rec.warnings)
    v_rec = np.asarray(rec.sample_speed_kmh, dtype=float)
    slow = v_rec < KALMAN_MIN_SPEED_KMH
    if slow.any():   # before resampling, which merges a stop into one station between others
        i = int(np.argmax(slow))
        raise io.InputError(
            f"{input_path}: the speed is {v_rec[i]:.3g} km/h at sample {i} ({rec.distance_m[i]:.6g} m; "
            f"{int(slow.sum())} sample(s) below {KALMAN_MIN_SPEED_KMH:g} km/h: a stop); the "
            "time-domain model needs the vehicle moving: cut the record there")
    dx = KALMAN_DX_M
    x, chans, note = resample(rec.distance_m, {**rec.channels, "speed_kmh": rec.sample_speed_kmh}, dx)
    v_grid = np.maximum(chans.pop("speed_kmh"), 0.0)
    if note:
        warnings.append(note)
    need_m = MIN_SELFCAL_SEGMENTS * selfcal.SEGMENT_M
    if (x.size - 1) * dx < need_m - 1e-9 or x.size < MIN_SELFCAL_SEGMENTS * round(selfcal.SEGMENT_M / dx):
        raise io.InputError(
            f"{input_path}: record is {(x.size - 1) * dx:g} m; the Kalman route needs at least "
            f"{need_m:g} m ({MIN_SELFCAL_SEGMENTS} segments of {selfcal.SEGMENT_M:g} m) to "
            "identify the vehicle and the road level")
    slow = v_grid < KALMAN_MIN_SPEED_KMH
    if slow.any():
        i = int(np.argmax(slow))
        raise io.InputError(
            f"{input_path}: the speed is {v_grid[i]:.3g} km/h at {x[i]:.6g} m ({int(slow.sum())} "
            f"station(s) below {KALMAN_MIN_SPEED_KMH:g} km/h: a stop); the time-domain model "
            "needs the vehicle moving: cut the record there")
    _check_offsets(chans)
    u = np.column_stack([chans[c] for c in chans_used])
    band = tuple(ASSESSMENT_DEFAULTS["classify_band_cpm"])
    nperseg = int(ASSESSMENT_DEFAULTS["welch_nperseg"])
    assessment = dict(ASSESSMENT_DEFAULTS)
    if protocol == "kalman_selfcal":
        say(f"self-calibrating {vinfo['name']} on the record ({', '.join(chans_used)})")
        try:
            cal = selfcal.self_calibrate(u, v_grid, dx, params, chans_used)
        except ValueError as exc:
            raise io.InputError(f"self-calibration: {str(exc).splitlines()[0]}") from None
        payload = cal.payload_fraction
        used_params = cal.vehicle_parameters(params)
        Rd, notes = kalman_measurement_variance(cal.noise_psd, chans, v_grid, dx)
        warnings += [f"self-calibration: {w}" for w in cal.warnings]
        calibration = {
            "method": "roadpipe.estimators.selfcal.self_calibrate (Whittle likelihood)",
            "factors": cal.factors, "std_error": cal.std_error,
            "road": {"gd_n0_m3": cal.gd_n0_m3, "waviness": cal.waviness},
            "noise_psd_per_hz": cal.noise_psd, "nll": cal.nll,
            "evaluations": cal.evaluations, "seconds": cal.seconds,
            "seconds_per_evaluation": cal.seconds_per_evaluation, "warnings": cal.warnings,
            "bounds": {p: list(selfcal.factor_bounds(p)) for p in selfcal.PARAMETERS},
            "segment_m": selfcal.SEGMENT_M, "noise_floor_notes": notes}
        say(f"payload {payload:.3f} GVW, {cal.evaluations} likelihood evaluations in "
            f"{cal.seconds:.1f} s")
    else:
        payload, used_params, notes = payload0, params, []
        Rd = [(NOISE_FLOOR * float(np.std(chans[c]))) ** 2 for c in chans_used]
        calibration = None
    say("smoothing (Kalman/RTS at the speed of every station)")
    t0 = time.perf_counter()
    try:
        ks = kalman.KalmanSmoother(used_params, payload_fraction=payload, channels=chans_used,
                                   measurement_var_m2ps4=Rd, antialias="zero_phase")
        mean, std = ks.predict(u, v_grid, dx, return_std=True)
        info = dict(ks.last_info)
        say(f"drawing {samples} profiles from the posterior")
        draws = ks.posterior_samples(u, v_grid, dx, samples, seed=seed)
    except ValueError as exc:
        raise io.InputError(f"Kalman smoother: {str(exc).splitlines()[0]}") from None
    smooth_s = time.perf_counter() - t0
    say("assessing")
    result = assess_profile(x, mean, dx, segment_m, assessment)
    iv = kalman.iri_interval(draws, dx, segment_m=segment_m, level=IRI_LEVEL)
    probs = kalman.class_probabilities(draws, dx, band_cpm=band, nperseg=nperseg)
    most = max(probs, key=lambda c: probs[c])
    seg_ends = [float(x[0] + e) for e in iv["segment_end_m"]]
    interval = {"median": iv["iri_m_per_km"], "low": iv["iri_low_m_per_km"],
                "high": iv["iri_high_m_per_km"], "level": IRI_LEVEL, "n_samples": samples,
                "kind": "posterior (the smoother's draws; model error not included)"}
    if conformal is not None:
        lo_c, hi_c = kalman.calibrated_iri_interval(iv["iri_m_per_km"], iv["iri_low_m_per_km"],
                                                    iv["iri_high_m_per_km"], conformal)
        interval.update(low=lo_c, high=hi_c, posterior_low=iv["iri_low_m_per_km"],
                        posterior_high=iv["iri_high_m_per_km"],
                        kind=(f"posterior widened by x{conformal['widening_factor']:.4g} (conformal, "
                              f"{conformal['n_drives']} validation drives: {KALMAN_IRI_CALIBRATION}); "
                              "the segments' intervals are the posterior's"),
                        calibration={k: conformal[k] for k in ("method", "level", "n_drives",
                                                               "widening_factor", "guaranteed")})
    elif protocol == "kalman_selfcal":
        warnings.append(f"no {KALMAN_IRI_CALIBRATION} in {models_dir}: the IRI interval is the "
                        "posterior's alone, which does not include the vehicle model's error "
                        "(too narrow; `make all` writes the calibration)")
    segments = [{"end_m": e, "median": float(m), "low": float(lo), "high": float(hi)}
                for e, m, lo, hi in zip(seg_ends, iv["segments_iri_m_per_km"],
                                        iv["segments_low_m_per_km"], iv["segments_high_m_per_km"])]
    mean_profile = {"iso_class": result["iso_class"], "gd_n0_m3": result["gd_n0_m3"],
                    "iri_m_per_km": result["iri_m_per_km"],
                    "segments_iri_m_per_km": result["segments_iri_m_per_km"]}
    # the figures: IRI of the draws per segment; the PSD figure keeps the mean's fit and class
    result.update(iri_m_per_km=iv["iri_m_per_km"],
                  segments_iri_m_per_km=[float(v) for v in iv["segments_iri_m_per_km"]],
                  segment_end_m=seg_ends)
    speed_info = {"per_sample": True, "min_kmh": float(v_grid.min()),
                  "max_kmh": float(v_grid.max()), "mean_kmh": float(v_grid.mean())}
    summary = {
        "iso_class": most,
        "gd_n0_m3": result["gd_n0_m3"],
        "iri_m_per_km": iv["iri_m_per_km"],
        "iri_interval_m_per_km": interval,
        "segments_iri_m_per_km": result["segments_iri_m_per_km"],
        "segments_iri_interval_m_per_km": segments,
        "segment_end_m": seg_ends,
        "segment_m": float(segment_m),
        "class_probabilities": probs,
        "mean_profile": mean_profile,
        "protocol": protocol,
        "method": "kalman",
        "model": {
            "family": "kalman", "class": None, "speeds_kmh": [], "files": [],
            "models_dir": str(models_dir), "manifest_sha256": vinfo.get("manifest_sha256", ""),
            "vehicle": vinfo, "payload_fraction": payload,
            "nominal_payload_fraction": payload0,
            "channels": chans_used, "antialias": "zero_phase",
            "measurement_var_m2ps4": dict(zip(chans_used, map(float, Rd))),
            "gd_n0_m3_prior": info.get("gd_n0_m3"), "road_prior": "ISO 8608 w = 2, "
            "moment-matched level, corner 1/(200 m) (roadpipe.estimators.kalman)",
            "smoothing_seconds": smooth_s, "seed": seed,
        },
        "calibration": calibration,
        "selection": {"method": "none: model-based (Kalman/RTS smoother)", "class": most,
                      "confidence": None, "distances": {}},
        "speed_kmh": rec.speed_kmh,
        "speed": speed_info,
        "samples": int(x.size),
        "dx_m": dx,
        "reconstructed_span_m": [float(x[0]), float(x[-1])],
        "channels": chans_used,
        "resampling": note,
        "defects": result["defects"],
        "defect_detector": None,
        "assessment": assessment,
        "source": rec.source,
        "warnings": warnings,
    }
    from roadpipe.physics import defects

    summary["defect_detector"] = {"function": "roadpipe.physics.defects.detect_depressions (on the mean)",
                                  "highpass_m": defects.HIGHPASS_M,
                                  "k_robust_rms": defects.K_ROBUST_RMS,
                                  "max_width_m": defects.MAX_WIDTH_M}
    if profile_out is not None:
        profile_out.update(distance_m=x, elevation_m=mean, speed_kmh=v_grid)
    say(f"writing {out_dir}/")
    write_outputs(out_dir, x, mean, result, summary, speed_kmh=v_grid,
                  profile_format=profile_format, elevation_std=std, figures=figures,
                  netcdf=netcdf)
    return summary


# ----------------------------------------------------------------------------- loaded once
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


def run(input_path, out_dir, *, speed_kmh=None, models_dir="results/models",
        method=None, protocol=None, segment_m: float = 20.0,
        allow_extrapolation: bool = False, sensor_delay_s: float = 0.0, progress=None,
        profile_format: str = "csv", vehicle=None, selfcal: bool = True,
        samples: int = DEFAULT_SAMPLES, seed: int = 0, figures: bool = True,
        record=None, profile_out: dict | None = None, netcdf: bool = True) -> dict:
    """The whole command: returns the summary dict; writes the five files of OUTDIR or none.

    ``record``: a :class:`roadpipe.reconstruction.logger.LoggerRecord` of ``input_path`` already read
    (:func:`roadpipe.reconstruction.logger.read_logger`; the survey), taken through
    :func:`record_from_logger` instead of reading ``input_path`` again. ``profile_out``: a
    dict that gets the written profile's arrays (``distance_m``, ``elevation_m``,
    ``speed_kmh``), so a caller need not read profile.csv back.

    ``profile_format="erd"`` writes ``profile.erd`` (text ERD, metres, profile.csv's 9
    significant digits) besides the five;
    ``figures=False`` (``--no-figures``) leaves out profile.png and psd.png, ``netcdf=False``
    profile.nc (the survey's per-drive outputs).

    The trained models are loaded and checked once per process (:func:`cached_model_set`):
    a batch (:func:`run_many`) or a survey calling this per file reuses them.

    ``method`` and ``protocol`` pick the model family (:data:`ROUTES`): neither given, the
    default ``--method range``; ``protocol`` alone implies its method (``closed_loop`` ->
    ``network``, as before the range method existed); ``method`` alone takes its default
    protocol (:data:`DEFAULT_PROTOCOLS`). A range family
    (:data:`RANGE_FAMILIES`) is one model for every class: no class selection; the record's
    speed at every sample is resampled onto the grid with the accelerations and the model
    reconstructs with it (:class:`roadpipe.reconstruction.reconstructors.DriveRecord`), after
    :func:`check_speed_range`. The per-class families reconstruct with every class network at
    the record's mean speed and select the class from the accelerations.

    ``sensor_delay_s`` [s] is a known logger delay (``--sensor-delay-s``, default 0), applied
    by :func:`read_record` and recorded in the summary's ``source``.

    ``method="kalman"`` (:data:`MODEL_FREE_FAMILIES`) needs no trained models:
    :func:`run_kalman` with ``vehicle`` (``--vehicle``), ``samples``/``seed``
    (``--samples``/``--seed``); ``selfcal=False`` (``--no-selfcal``) is the ``kalman``
    protocol (nominal vehicle, no estimation).
    """
    from roadpipe.physics import defects
    from roadpipe import io
    from roadpipe.estimators import select

    say = progress or (lambda msg: None)
    if method is None:
        method = next((m for m, p in ROUTES if p == protocol), DEFAULT_METHOD)
    if method == "kalman" and protocol is None and not selfcal:
        protocol = "kalman"
    if method not in DEFAULT_PROTOCOLS:
        raise io.InputError(f"unknown --method {method!r}; choose from {', '.join(DEFAULT_PROTOCOLS)}")
    if protocol is None:
        protocol = DEFAULT_PROTOCOLS[method]
    if protocol == "open_loop":
        raise io.InputError("protocol open_loop is refused: it feeds the TRUE road profile back "
                            "into the network (the paper's protocol, for reproducing the paper "
                            "only); a measured record has none. Use lookahead or closed_loop")
    if (method, protocol) not in ROUTES:
        raise io.InputError(f"no {method} models run the {protocol} protocol; choose from "
                            + ", ".join(f"--method {m} --protocol {p}" for m, p in ROUTES))
    if not (math.isfinite(segment_m) and segment_m > 0):
        raise io.InputError(f"--segment-m must be > 0, got {segment_m}")
    sensor_delay_s = _sensor_delay(sensor_delay_s)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise io.InputError(f"{out_dir}: exists and is not a directory")
    input_path = Path(input_path)
    if not input_path.is_file():
        raise io.InputError(f"{input_path}: no such file")
    family = ROUTES[(method, protocol)]
    if family in MODEL_FREE_FAMILIES:
        if protocol == "kalman_selfcal" and not selfcal:
            raise io.InputError("--no-selfcal contradicts --protocol kalman_selfcal; use "
                                "--protocol kalman (or drop one of them)")
        return run_kalman(input_path, out_dir, protocol=protocol, speed_kmh=speed_kmh,
                          models_dir=models_dir, vehicle=vehicle, segment_m=segment_m,
                          sensor_delay_s=sensor_delay_s, samples=samples, seed=seed,
                          progress=say, profile_format=profile_format, figures=figures,
                          record=record, profile_out=profile_out, netcdf=netcdf)
    if vehicle is not None:
        raise io.InputError("--vehicle is for --method kalman only (the trained models "
                            "carry their own vehicle)")
    one_model = family in RANGE_FAMILIES
    say(f"loading the {family} models from {models_dir}")
    try:
        ms = cached_model_set(models_dir, family)
    except io.InputError as exc:
        if one_model and f"no {family} models" in str(exc):
            others = ", ".join(f"--method {m} --protocol {p}" for (m, p), f in ROUTES.items()
                               if f != family)
            raise io.InputError(f"{exc} (the default --method {method} needs them; for older "
                                f"model sets: {others})") from None
        raise
    say(f"reading {input_path}")
    if record is None:
        rec = read_record(input_path, ms.channels, speed_kmh, sensor_delay_s,
                          per_sample_speed=one_model)
    else:
        rec = record_from_logger(record, ms.channels, speed_kmh, sensor_delay_s,
                                 per_sample_speed=one_model)
    warnings = list(rec.warnings)
    if one_model:
        weights = None
    else:
        weights, w = _models_at(ms, rec.speed_kmh, allow_extrapolation)
        warnings += w
    speed_key = "speed_kmh"
    x, chans, note = resample(rec.distance_m, {**rec.channels, speed_key: rec.sample_speed_kmh},
                              ms.dx_m)
    # the speed on the grid, linearly (a stop merged into one position at 0 km/h)
    v_grid = np.maximum(chans.pop(speed_key), 0.0)
    if note:
        warnings.append(note)
    dx = ms.dx_m
    past, future = ms.window_samples
    nperseg = int(ms.assessment["welch_nperseg"])
    need = past + future + max(nperseg, int(math.ceil(11.0 / dx)) + 2)
    if x.size < need:
        raise io.InputError(
            f"{input_path}: record is {(x.size - 1) * dx:g} m at {dx:g} m spacing; the {family} "
            f"{'model needs' if one_model else 'networks need'} {(past + future) * dx:g} m of "
            f"tap window (back {past * dx:g} m, ahead {future * dx:g} m) plus "
            f"{(need - past - future) * dx:g} m to assess: at least {(need - 1) * dx:g} m")
    grid_speeds = [s for s, _ in weights] if weights else None
    if one_model:
        from roadpipe.reconstruction import reconstructors

        (chosen, model), = ms.models.items()
        v_used, w, speed_info = check_speed_range(v_grid, model.info()["speed_range_kmh"],
                                                  family, allow_extrapolation)
        warnings += w
        warnings += check_units(chans, ms, None, allow_extrapolation)
        say(f"reconstructing with the {family} model (one for every class, the speed at "
            f"every sample: {speed_info['min_kmh']:.3g}-{speed_info['max_kmh']:.3g} km/h)")
        drive = reconstructors.DriveRecord(x, {c: chans[c] for c in model.channels}, v_used)
        z_full = np.asarray(model.reconstruct(drive), dtype=float)
        selection = {"method": "none: one model for every class", "class": chosen,
                     "confidence": None, "distances": {}}
    else:
        warnings += check_units(chans, ms, grid_speeds, allow_extrapolation)
        estimates = reconstruct_all(ms, chans, rec.speed_kmh, protocol, weights, say)
        band = tuple(ms.assessment["classify_band_cpm"])
        chosen, confidence, distances = select.select_psd_consistency(estimates, dx, band, nperseg)
        z_full = estimates[chosen]
        speed_info = {"per_sample": False, "min_kmh": float(np.min(v_grid)),
                      "max_kmh": float(np.max(v_grid)), "mean_kmh": float(rec.speed_kmh),
                      "applied_at_kmh": float(rec.speed_kmh)}
        selection = {"method": "psd_consistency", "class": chosen, "confidence": confidence,
                     "distances": {c: float(d) for c, d in distances.items()}}
        say(f"chose the class {chosen} network (confidence {confidence:.2f})")
    span = _finite_span(z_full)
    xs, zs, vs = x[span], z_full[span], v_grid[span]
    say("assessing")
    result = assess_profile(xs, zs, dx, segment_m, ms.assessment)
    entries = [e for e in ms.entries(grid_speeds) if e["iso_class"] == chosen]
    rel = {e_rel: e for e_rel, e in ms.info["files"].items()}
    files = sorted(k for k, e in rel.items() if e in entries)
    summary = {
        "iso_class": result["iso_class"],
        "gd_n0_m3": result["gd_n0_m3"],
        "iri_m_per_km": result["iri_m_per_km"],
        "segments_iri_m_per_km": result["segments_iri_m_per_km"],
        "segment_end_m": result["segment_end_m"],
        "segment_m": float(segment_m),
        "protocol": protocol,
        "method": method,
        "model": {
            "family": family,
            "class": chosen,
            "speeds_kmh": [{"speed_kmh": s, "weight": wt} for s, wt in (weights or [])],
            "files": files,
            "trained_on": [e["trained_on"] for e in entries],
            "models_dir": str(ms.models_dir),
            "manifest_sha256": ms.manifest_sha256,
            "roadpipe_version": ms.manifest["roadpipe_version"],
        },
        "selection": selection,
        "speed_kmh": rec.speed_kmh,
        "speed": speed_info,
        "samples": int(zs.size),
        "dx_m": dx,
        "reconstructed_span_m": [float(xs[0]), float(xs[-1])],
        "channels": ms.channels,
        "resampling": note,
        "defects": result["defects"],
        "defect_detector": {"function": "roadpipe.physics.defects.detect_depressions",
                            "highpass_m": defects.HIGHPASS_M, "k_robust_rms": defects.K_ROBUST_RMS,
                            "max_width_m": defects.MAX_WIDTH_M},
        "assessment": ms.assessment,
        "source": rec.source,
        "warnings": warnings,
    }
    if one_model:
        summary["model"]["speed_range_kmh"] = list(model.info()["speed_range_kmh"])
    if profile_out is not None:
        profile_out.update(distance_m=xs, elevation_m=zs, speed_kmh=vs)
    say(f"writing {out_dir}/")
    write_outputs(out_dir, xs, zs, result, summary, speed_kmh=vs, profile_format=profile_format,
                  figures=figures, netcdf=netcdf)
    return summary


def _profile_netcdf(x, z, columns: dict, summary: dict):
    """profile.nc's dataset: the profile.csv columns with units and the summary as provenance."""
    from roadpipe import io

    src = summary["source"]
    attrs = io.provenance_attrs(
        "reconstructed_profile",
        {"summary": {k: v for k, v in summary.items() if k not in ("segments_iri_m_per_km",
                                                                  "segment_end_m")}},
        input_file=src["input_file"], input_sha256=src["input_sha256"],
        model_set=summary["model"]["models_dir"], manifest_sha256=summary["model"]["manifest_sha256"],
        model_family=summary["model"]["family"], protocol=summary["protocol"],
        chosen_class=summary["model"]["class"], speed_kmh=summary["speed_kmh"],
        resampling=summary["resampling"] or "none", iso_class=summary["iso_class"],
        gd_n0_m3=summary["gd_n0_m3"], iri_m_per_km=summary["iri_m_per_km"],
    )
    ds = io.profile_dataset(x, z, attrs)
    ds["elevation_m"].attrs.update(long_name="reconstructed road profile elevation",
                                   protocol=summary["protocol"])
    if "elevation_std_m" in columns:
        ds["elevation_std_m"] = ("distance_m", columns["elevation_std_m"])
        ds["elevation_std_m"].attrs.update(units="m", long_name="posterior standard deviation "
                                           "of the elevation (Kalman/RTS smoother)")
    if "speed_kmh" in columns:
        ds["speed_kmh"] = ("distance_m", columns["speed_kmh"])
        ds["speed_kmh"].attrs.update(units="km/h", long_name="speed of the record at each "
                                     "station (resampled with the accelerations)")
    return ds


def write_outputs(out_dir, x, z, result: dict, summary: dict, speed_kmh=None,
                  profile_format: str = "csv", elevation_std=None, figures: bool = True,
                  netcdf: bool = True) -> list[Path]:
    """Write the five files of OUTDIR via :func:`roadpipe.io.atomic_outputs`: all or none
    (``figures=False``: the three data files without profile.png and psd.png — drawing them is
    ~3/4 of a survey drive's time, measured by bench/bench_survey.py; ``netcdf=False``: no
    profile.nc, the h5netcdf write being ~30 % of a survey drive's time without figures).

    ``profile.csv`` has ``distance_m`` (the true travelled distance, ``source["stationing"]``)
    and ``elevation_m``, ``elevation_std_m`` (the posterior standard deviation, Kalman route)
    when given, and ``speed_kmh`` (the record's speed at each station, before any clipping)
    when given; ``profile.nc`` the same as variables. The Kalman route's profile.png draws the
    +-2 sigma band and the per-segment IRI intervals (``summary["segments_iri_interval_m_per_km"]``).
    """
    from roadpipe import io

    out_dir = Path(out_dir)
    columns = {"distance_m": x, "elevation_m": z}
    if elevation_std is not None:
        columns["elevation_std_m"] = np.asarray(elevation_std, dtype=float)
    if speed_kmh is not None:
        columns["speed_kmh"] = np.asarray(speed_kmh, dtype=float)
    ds = _profile_netcdf(x, z, columns, summary) if netcdf else None
    if summary["model"]["family"] == "kalman":
        sp, iv = summary["speed"], summary["iri_interval_m_per_km"]
        which = (f"payload {summary['model']['payload_fraction']:.2f} GVW | "
                 f"{sp['min_kmh']:.3g}-{sp['max_kmh']:.3g} km/h")
    elif summary["selection"]["confidence"] is None:  # one model for every class
        sp = summary["speed"]
        which = f"one model for every class | {sp['min_kmh']:.3g}-{sp['max_kmh']:.3g} km/h"
    else:
        which = f"class {summary['model']['class']} network | {summary['speed_kmh']:.3g} km/h"
    title = (f"{summary['protocol']} | {which} | ISO {summary['iso_class']}, "
             f"IRI {summary['iri_m_per_km']:.2f} m/km")
    if summary["model"]["family"] == "kalman":
        title = (f"{summary['protocol']} | {which} | ISO {summary['iso_class']} "
                 f"(p {summary['class_probabilities'][summary['iso_class']]:.2f}), IRI "
                 f"{iv['median']:.2f} [{iv['low']:.2f}, {iv['high']:.2f}] m/km")
    if profile_format not in ("csv", "erd"):
        raise io.InputError(f"--profile-format must be csv or erd, got {profile_format!r}")
    figs = (profile_figure(x, z, result, title, elevation_std,
                           summary.get("segments_iri_interval_m_per_km")),
            psd_figure(result, title)) if figures else ()
    names = ["profile.csv", *(["profile.nc"] if netcdf else []), "summary.json",
             *(["profile.png", "psd.png"] if figures else []),
             *(["profile.erd"] if profile_format == "erd" else [])]
    with io.atomic_outputs([out_dir / name for name in names]) as tmp:
        tmp = dict(zip(names, tmp))
        io.write_csv_columns(tmp["profile.csv"], columns)
        if netcdf:
            io.write_netcdf(ds, tmp["profile.nc"])
        io.write_json(tmp["summary.json"], summary)
        for fig, name in zip(figs, ("profile.png", "psd.png")):
            fig.savefig(tmp[name], format="png", dpi=120)
        if "profile.erd" in tmp:   # the reconstructed profile for ProVAL & co. (speed_kmh stays in the csv)
            from roadpipe.physics import formats

            formats.write_erd(tmp["profile.erd"], x, [z], labels=["elevation_est"],
                              title=f"roadpipe reconstructed profile | {title}", digits=9)
    return [out_dir / name for name in names]


# ----------------------------------------------------------------------------- several files
def expand_inputs(inputs) -> tuple[list[Path], bool]:
    """The files named by ``inputs`` and whether they are a batch.

    Each argument is a path, or a glob pattern the shell did not expand (quoted, or matching
    nothing there): an argument with ``*``, ``?`` or ``[`` that is not an existing path is
    expanded with :func:`glob.glob` (``**`` recursive), sorted, files only; a pattern matching
    no file is an :class:`~roadpipe.io.InputError`. Order kept, each file once (same resolved
    path). A batch is two or more arguments, or any pattern (even one matching a single
    file): its files go to ``OUT/<stem>/``; a single path is today's ``OUT`` itself.
    """
    import glob

    from roadpipe.io import InputError

    paths, seen, pattern = [], set(), False
    for arg in map(str, inputs):
        if glob.has_magic(arg) and not Path(arg).exists():
            matches = sorted(m for m in glob.glob(arg, recursive=True) if Path(m).is_file())
            if not matches:
                raise InputError(f"{arg}: no file matches this pattern")
            pattern = True
        else:
            matches = [arg]
        for m in matches:
            key = str(Path(m).resolve())
            if key not in seen:
                seen.add(key)
                paths.append(Path(m))
    return paths, pattern or len(inputs) > 1


def batch_folders(paths, out_dir) -> list[Path]:
    """``out_dir/<file stem>`` of each path; two files of the same stem are refused (one line)."""
    from roadpipe.io import InputError

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"{out_dir}: exists and is not a directory")
    first: dict[str, Path] = {}
    for p in paths:
        if p.stem in first:
            raise InputError(f"{first[p.stem]} and {p} would both write {out_dir / p.stem}/: "
                             "rename one, or run them separately")
        first[p.stem] = p
    return [out_dir / p.stem for p in paths]


def _refusal(path: Path, exc: BaseException, expected: bool) -> str:
    """One line naming the file and why it was refused."""
    text = str(exc).strip()
    msg = text.splitlines()[0] if text else exc.__class__.__name__
    if not expected:
        msg = f"unexpected {exc.__class__.__name__}: {msg} (a bug in roadpipe: please report it)"
    return msg if msg.startswith(str(path)) else f"{path}: {msg}"


def run_many(paths, out_dir, *, on_result=None, progress_bar: bool = False, **kwargs) -> list[dict]:
    """:func:`run` on each file, writing ``out_dir/<file stem>/`` (:func:`batch_folders`).

    The trained models are loaded once (:func:`cached_model_set`). A file :func:`run` refuses
    (:class:`~roadpipe.io.InputError`, ValueError, OSError; any other exception too, reported
    as unexpected) does not stop the others; its folder is not written (outputs are atomic,
    and a folder this call created for it is removed). ``kwargs`` go to :func:`run` (not
    ``progress``: with ``progress_bar`` the batch shows a tqdm bar on stderr when that is a
    terminal).
    ``on_result(item)`` is called after each file, printing through ``tqdm.write`` keeps the
    bar intact. Returns one dict per file: ``input``, ``out``, ``summary`` (None if refused),
    ``error`` (one line, None if done), ``cpu_s`` (process time of the file).
    """
    import shutil
    import time

    from tqdm import tqdm

    from roadpipe.io import InputError

    paths = [Path(p) for p in paths]
    folders = batch_folders(paths, out_dir)
    results = []
    bar = tqdm(total=len(paths), unit="file", file=sys.stderr, dynamic_ncols=True,
               disable=None if progress_bar else True, desc="roadpipe reconstruct")
    try:
        for path, folder in zip(paths, folders):
            bar.set_postfix_str(path.name, refresh=False)
            existed = folder.exists()
            start = time.process_time()
            item = {"input": path, "out": folder, "summary": None, "error": None}
            try:
                item["summary"] = run(path, folder, **kwargs)
            except (InputError, ValueError, OSError) as exc:
                item["error"] = _refusal(path, exc, expected=True)
            except Exception as exc:   # noqa: BLE001 -- one bad file must not stop a survey
                item["error"] = _refusal(path, exc, expected=False)
            if item["error"] is not None and not existed and folder.is_dir():
                shutil.rmtree(folder, ignore_errors=True)
            item["cpu_s"] = time.process_time() - start
            results.append(item)
            if on_result is not None:
                on_result(item)
            bar.update(1)
    finally:
        bar.close()
    return results


def _result_line(summary: dict, out) -> str:
    """The command's one-line result on stdout."""
    sel = summary["selection"]
    if summary["model"]["family"] == "kalman":
        iv, p = summary["iri_interval_m_per_km"], summary["class_probabilities"]
        return (f"ISO 8608 class {summary['iso_class']} (probability "
                f"{p[summary['iso_class']]:.2f}), IRI {iv['median']:.2f} m/km "
                f"({100 * iv['level']:.0f} % interval {iv['low']:.2f}-{iv['high']:.2f}) over "
                f"{summary['samples']} samples; {summary['protocol']}, payload "
                f"{summary['model']['payload_fraction']:.3f} GVW; "
                f"{len(summary['defects'])} depression(s) -> {out}")
    if sel["confidence"] is None:
        how = (f"{summary['model']['family']}, one model for every class, speed "
               f"{summary['speed']['min_kmh']:.3g}-{summary['speed']['max_kmh']:.3g} km/h "
               "at every sample")
    else:
        how = (f"class {summary['model']['class']} network (confidence "
               f"{sel['confidence']:.2f})")
    return (f"ISO 8608 class {summary['iso_class']} (Gd(n0) = {summary['gd_n0_m3']:.3g} m^3), "
            f"IRI {summary['iri_m_per_km']:.2f} m/km over {summary['samples']} samples; "
            f"{summary['protocol']}, {how}; "
            f"{len(summary['defects'])} depression(s) -> {out}")


def _run_kwargs(args) -> dict:
    return dict(speed_kmh=args.speed_kmh, models_dir=args.models, method=args.method,
                protocol=args.protocol, segment_m=args.segment_m,
                allow_extrapolation=args.allow_extrapolation,
                sensor_delay_s=args.sensor_delay_s, profile_format=args.profile_format,
                vehicle=args.vehicle, selfcal=not args.no_selfcal, samples=args.samples,
                seed=args.seed, figures=not args.no_figures)


def _cmd(args) -> int:
    paths, batch = expand_inputs(args.input)
    if batch:
        return _cmd_many(args, paths)
    progress = None if args.quiet else (lambda msg: print(f"roadpipe reconstruct: {msg}",
                                                          file=sys.stderr, flush=True))
    summary = run(paths[0], args.out, progress=progress, **_run_kwargs(args))
    if not args.quiet:
        for w in summary["warnings"]:
            print(f"roadpipe reconstruct: warning: {w}", file=sys.stderr)
        print(_result_line(summary, args.out))
    return 0


def _cmd_many(args, paths) -> int:
    """Several files (or a pattern): one folder each under --out, one load, a progress bar."""
    from tqdm import tqdm

    def report(item):
        if item["error"] is not None:
            tqdm.write(f"roadpipe reconstruct: error: {item['error']}", file=sys.stderr)
        elif not args.quiet:
            for w in item["summary"]["warnings"]:
                tqdm.write(f"roadpipe reconstruct: warning: {item['input']}: {w}", file=sys.stderr)
            tqdm.write(_result_line(item["summary"], item["out"]), file=sys.stdout)

    results = run_many(paths, args.out, on_result=report, progress_bar=not args.quiet,
                       **_run_kwargs(args))
    refused = sum(r["error"] is not None for r in results)
    if refused:
        print(f"roadpipe reconstruct: error: {refused} of {len(results)} files refused",
              file=sys.stderr)
        return 2
    if not args.quiet:
        print(f"roadpipe reconstruct: {len(results)} files -> {Path(args.out)}/<file stem>/",
              file=sys.stderr)
    return 0


def add_subcommand(sub) -> None:
    """Register ``roadpipe reconstruct`` on the CLI's subparsers (``cli._EXTRA_COMMANDS``)."""
    from roadpipe.applications.cli import positive_arg

    p = sub.add_parser(
        "reconstruct",
        help="road profile, ISO 8608 class and IRI from an acceleration record",
        description="Reconstruct the road profile from a vehicle's accelerations with the "
                    "workflow's trained models; write profile.csv, profile.nc, summary.json, "
                    "profile.png and psd.png to OUTDIR (all or nothing). One input file: "
                    "OUTDIR is its folder. Several files or a glob pattern (quoted, e.g. "
                    "'logs/*.csv', or expanded by the shell): the models are loaded once, a "
                    "progress bar runs on a terminal, and each file goes to OUTDIR/<file "
                    "stem>/; a refused file gets one error line naming it and no folder, the "
                    "others go on, and the command ends with 'N of M files refused' and exit "
                    "status 2.")
    p.add_argument("input", nargs="+",
                   help="CSV with a header (or .nc): distance_m or time_s, and the "
                        "acceleration columns as `roadpipe simulate` writes them "
                        "[m/s^2]; time_s with a speed_kmh column (empty on rows without "
                        f"a GPS value, gaps up to {MAX_SPEED_GAP_S:g} s bridged) is a "
                        "time-logged drive. Several files, or glob patterns (*, ?, [..], "
                        "** recursive) expanded here when the shell did not")
    p.add_argument("--speed-kmh", type=positive_arg("--speed-kmh"),
                   help="constant speed [km/h]; default: a speed_kmh column, or distance_m/time_s")
    p.add_argument("--models", default="results/models",
                   help="models directory with MANIFEST.json (default: results/models, relative "
                        "to the current directory)")
    p.add_argument("--method", choices=list(DEFAULT_PROTOCOLS), default=None,
                   help="model kind (default: range, one model for every speed and class, with "
                        "the speed at every sample; network and linear are per class and "
                        "grid speed; kalman is model-based, needs no trained models, "
                        "self-calibrates the vehicle on the record and gives IRI intervals and "
                        "class probabilities; a --protocol alone implies its method)")
    p.add_argument("--protocol", choices=sorted({p_ for _, p_ in ROUTES} | {"open_loop"}),
                   default=None,
                   help="default per method: " + ", ".join(
                       f"{m} -> {p_}" for m, p_ in DEFAULT_PROTOCOLS.items())
                   + "; --method network also runs closed_loop; open_loop is refused (needs "
                     "the true profile)")
    p.add_argument("--segment-m", type=positive_arg("--segment-m"), default=20.0,
                   help="IRI segment length [m] (default 20)")
    p.add_argument("--sensor-delay-s", type=float, default=0.0,
                   help="known delay of the logger's accelerations [s], >= 0 (default 0): a "
                        "sample logged at t is taken as the vehicle at t - delay, i.e. moved "
                        "back by delay x speed")
    p.add_argument("--allow-extrapolation", action="store_true",
                   help="outside the trained speed range use the nearest trained speed (range "
                        "models: clip the speed at the samples outside), and accept amplitudes "
                        "outside the trained range, with a warning")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--no-figures", action="store_true",
                   help="write profile.csv, profile.nc and summary.json only (no profile.png, "
                        "psd.png: ~3/4 of the time of a survey drive)")
    p.add_argument("--profile-format", choices=["csv", "erd"], default="csv",
                   help="erd: also write the profile as profile.erd (text ERD, metres, for "
                        "ProVAL & co.); profile.csv stays (default csv)")
    p.add_argument("--vehicle", default=None,
                   help="--method kalman: the vehicle, a packaged name or a YAML file (default: "
                        f"the models directory's {CALIBRATED_VEHICLE} when MANIFEST.json lists "
                        f"it, else the packaged {DEFAULT_KALMAN_VEHICLE})")
    p.add_argument("--no-selfcal", action="store_true",
                   help="--method kalman: do not estimate payload and vehicle factors from the "
                        "record (= --protocol kalman)")
    p.add_argument("--samples", type=int, default=DEFAULT_SAMPLES,
                   help=f"--method kalman: posterior draws for the IRI interval and the class "
                        f"probabilities (default {DEFAULT_SAMPLES})")
    p.add_argument("--seed", type=int, default=0,
                   help="--method kalman: seed of the posterior draws (default 0)")
    p.add_argument("--out", required=True,
                   help="output directory: one input file -> its outputs in OUT itself; "
                        "several files or a pattern -> OUT/<file stem>/ for each (two files "
                        "of the same stem are refused)")
    p.set_defaults(func=_cmd)
