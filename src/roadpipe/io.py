"""Dataset schemas, netCDF read/write and CSV import/export.

Every dataset roadpipe writes is an :class:`xarray.Dataset` stored as netCDF4/HDF5 through
h5netcdf, with

* ``units`` and ``long_name`` on every data variable and coordinate,
* coordinates in metres (``distance_m``) or seconds (``time_s``),
* the parameters and seed that made it as attributes: scalars as they are, nested
  dictionaries as one JSON string attribute ``parameters_json`` (netCDF attributes cannot
  hold dictionaries), plus ``roadpipe_version`` and ``kind`` (what the file holds).

Writes are atomic: data go to a temporary file beside the target, which is renamed over it
only once complete, so a failed or interrupted job leaves no half-written output.

User-facing readers raise :class:`InputError` (a ``ValueError``) with one line that names
the file and the problem.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
from pathlib import Path
from collections.abc import Iterable, Iterator, Mapping

import numpy as np
import xarray as xr

from roadpipe import __version__

#: (units, long_name) of the variables roadpipe writes; looked up by :func:`annotate`.
VARIABLES: dict[str, tuple[str, str]] = {
    "distance_m": ("m", "distance along the road"),
    "time_s": ("s", "time since the front wheel passed distance 0"),
    "elevation_m": ("m", "road profile elevation"),
    "elevation_true_m": ("m", "true road profile elevation"),
    "elevation_est_m": ("m", "reconstructed road profile elevation"),
    "road_front_m": ("m", "road elevation under the front tyre"),
    "road_rear_m": ("m", "road elevation under the rear tyre"),
    "speed_kmh": ("km/h", "vehicle speed"),
    "n_cpm": ("cycles/m", "spatial frequency (wave number)"),
    "gd_m3": ("m^3", "displacement power spectral density Gd(n)"),
}

_ATTR_TYPES = (str, int, float, np.integer, np.floating)


class InputError(ValueError):
    """Bad user input: the message is one line naming the file and the problem."""


# --------------------------------------------------------------------------- attributes
def _jsonable(obj, nan_as_none: bool = False):
    """``obj`` with str keys (sorted), lists for tuples and arrays, Python scalars for NumPy's;
    with ``nan_as_none`` also NaN and +-inf as None (strict JSON's null)."""
    if isinstance(obj, (np.ndarray, np.generic)):
        return _jsonable(obj.tolist(), nan_as_none) if nan_as_none else obj.tolist()
    if isinstance(obj, float):
        return None if nan_as_none and not math.isfinite(obj) else obj
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v, nan_as_none)
                for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v, nan_as_none) for v in obj]
    return obj


def provenance_attrs(kind: str, parameters: Mapping | None = None, **scalars) -> dict:
    """Attributes recording what made a dataset.

    Parameters
    ----------
    kind : str
        What the file holds, e.g. ``"road_profile"``, ``"vehicle_response"``.
    parameters : mapping, optional
        The (possibly nested) parameters that made it; stored as sorted JSON in
        ``parameters_json``.
    **scalars
        Extra scalar attributes (seed, speed_kmh, protocol, ...). ``None`` values are dropped;
        booleans are stored as ``"true"``/``"false"``.
    """
    attrs: dict = {"kind": kind, "roadpipe_version": __version__}
    if parameters is not None:
        attrs["parameters_json"] = json.dumps(_jsonable(parameters), sort_keys=True)
    for key, value in scalars.items():
        if value is None:
            continue
        if isinstance(value, bool):
            value = "true" if value else "false"
        elif not isinstance(value, _ATTR_TYPES):
            value = json.dumps(_jsonable(value), sort_keys=True)
        attrs[key] = value
    return attrs


def parameters_of(ds: xr.Dataset) -> dict:
    """The ``parameters_json`` attribute of ``ds`` decoded (empty dict when absent)."""
    text = ds.attrs.get("parameters_json")
    return json.loads(text) if text else {}


def annotate(ds: xr.Dataset, extra: Mapping[str, tuple[str, str]] | None = None) -> xr.Dataset:
    """Fill in ``units``/``long_name`` from :data:`VARIABLES` (and ``extra``) where missing."""
    table = {**VARIABLES, **(extra or {})}
    for name in list(ds.variables):
        if name in table:
            units, long_name = table[name]
            ds[name].attrs.setdefault("units", units)
            ds[name].attrs.setdefault("long_name", long_name)
    return ds


def check_annotated(ds: xr.Dataset) -> None:
    """Raise ``ValueError`` if any variable or coordinate lacks ``units`` or ``long_name``."""
    missing = [
        name
        for name in ds.variables
        if "units" not in ds[name].attrs or "long_name" not in ds[name].attrs
    ]
    if missing:
        raise ValueError(f"variables without units/long_name: {', '.join(map(str, missing))}")


# --------------------------------------------------------------------------- atomic files
def _umask() -> int:
    """The process's umask, read without changing it where Linux exposes it."""
    try:
        with open("/proc/self/status", "rb") as fh:
            status = fh.read()
        at = status.index(b"Umask:")
        return int(status[at + 6:status.index(b"\n", at)].strip(), 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # no read-only query elsewhere: set and restore at once
    os.umask(mask)
    return mask


def _publish(tmp: Path, target: Path) -> None:
    """Give ``tmp`` the mode a new file gets (0o666 & ~umask; mkstemp made it 0o600), rename it."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, target)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` only on success.

    The file gets the mode of any newly created file (0o666 & ~umask, e.g. 0o644), not the
    temporary file's 0o600.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        _publish(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_netcdf(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write ``ds`` as netCDF4 (h5netcdf engine), atomically, after checking its annotations."""
    annotate(ds)
    check_annotated(ds)
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf", invalid_netcdf=False)
    return Path(path)


def read_netcdf(path: str | os.PathLike, kind: str | None = None) -> xr.Dataset:
    """Load a roadpipe netCDF file fully into memory (the file is closed on return).

    Raises :class:`InputError` when the file is missing, unreadable, or of another ``kind``.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            ds = ds.load()
    except Exception as exc:  # noqa: BLE001 - report any reader failure as bad input
        raise InputError(f"{path}: not a readable netCDF file ({exc.__class__.__name__})") from None
    if kind is not None and ds.attrs.get("kind") != kind:
        raise InputError(f"{path}: holds {ds.attrs.get('kind', 'unknown data')!r}, expected {kind!r}")
    return ds


@contextlib.contextmanager
def atomic_outputs(paths: Iterable[str | os.PathLike]) -> Iterator[list[Path]]:
    """Temporary paths for several outputs; all are renamed into place only if the block succeeds.

    Used by the CLI so that a command either writes every one of its files or none. Modes
    as :func:`atomic_path` (0o666 & ~umask).
    """
    targets = [Path(p) for p in paths]
    with contextlib.ExitStack() as stack:
        tmps = []
        for target in targets:
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=target.parent)
            os.close(fd)
            tmps.append(Path(tmp))
            stack.callback(lambda t=Path(tmp): t.unlink() if t.exists() else None)
        yield tmps
        for tmp, target in zip(tmps, targets):
            _publish(tmp, target)


# --------------------------------------------------------------------------- CSV
def read_csv_columns(
    path: str | os.PathLike,
    required: Iterable[str],
    optional: Iterable[str] = (),
    *,
    position: str | None = None,
) -> dict[str, np.ndarray]:
    """Read numeric columns from a CSV file with a header, validating them.

    Parameters
    ----------
    path : path-like
        CSV file; the first line is the header.
    required, optional : iterable of str
        Column names that must / may be present. Other columns are ignored.
    position : str, optional
        Name of the position column (e.g. ``distance_m`` or ``time_s``) that must be strictly
        increasing.

    Returns
    -------
    dict of str to ndarray (float64)

    Raises
    ------
    InputError
        Missing or empty file, missing columns (the message lists the columns found),
        non-numeric cells (row and column named), NaN/inf values (first row named),
        a position column that does not strictly increase.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    text = path.read_text(errors="replace")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError(f"{path}: empty file")
    header = [h.strip() for h in lines[0].split(",")]
    required, optional = list(required), list(optional)
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(
            f"{path}: missing column(s) {', '.join(missing)}; found {', '.join(header) or 'none'}"
        )
    if len(lines) < 2:
        raise InputError(f"{path}: header but no data rows")
    wanted = [c for c in required + optional if c in header]
    index = {c: header.index(c) for c in wanted}
    values = {c: np.empty(len(lines) - 1) for c in wanted}
    for row, line in enumerate(lines[1:], start=2):
        cells = line.split(",")
        if len(cells) != len(header):
            raise InputError(f"{path}: line {row} has {len(cells)} fields, header has {len(header)}")
        for c in wanted:
            cell = cells[index[c]].strip()
            try:
                values[c][row - 2] = float(cell)
            except ValueError:
                raise InputError(f"{path}: line {row}, column {c}: {cell!r} is not a number") from None
    for c, v in values.items():
        bad = ~np.isfinite(v)
        if bad.any():
            first = int(np.argmax(bad)) + 2
            raise InputError(
                f"{path}: column {c} has {int(bad.sum())} NaN/inf value(s), first at line {first}"
            )
    if position is not None:
        if position not in values:
            raise InputError(f"{path}: missing column {position}")
        steps = np.diff(values[position])
        if (steps <= 0).any():
            first = int(np.argmax(steps <= 0)) + 3
            raise InputError(f"{path}: column {position} does not increase strictly (line {first})")
    return values


def write_csv_columns(path: str | os.PathLike, columns: Mapping[str, np.ndarray], fmt: str = "%.9g") -> Path:
    """Write equal-length numeric columns as CSV with a header, atomically.

    The text is ``numpy.savetxt``'s (``fmt`` per value, ``,`` between), formatted a block of
    rows at a time with one %-operation (a third of savetxt's row-by-row time); a column
    holding one value throughout (a reconstruction's speed at constant speed) is formatted
    once and written into the row template.
    """
    names = list(columns)
    cols = [np.asarray(columns[n], dtype=float) for n in names]
    same = [c.size > 0 and bool((c == c[0]).all()) for c in cols]
    cells = [(fmt % c[0]).replace("%", "%%") if k else fmt for c, k in zip(cols, same)]
    row = ",".join(cells) + "\n"
    varying = [c for c, k in zip(cols, same) if not k]
    data = (np.column_stack(varying) if varying
            else np.empty((cols[0].size if cols else 0, 0)))
    block = 8192
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(",".join(names) + "\n")
            for start in range(0, data.shape[0], block):
                part = data[start:start + block]
                fh.write((row * part.shape[0]) % tuple(part.ravel().tolist()) if varying
                         else row * part.shape[0])
    return Path(path)


def write_json(path: str | os.PathLike, obj) -> Path:
    """Write ``obj`` as indented JSON (NaN written as null), atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(_jsonable(obj, nan_as_none=True), indent=2) + "\n")
    return Path(path)


# --------------------------------------------------------------------------- profiles
def profile_dataset(
    distance_m: np.ndarray,
    elevation_m: np.ndarray,
    attrs: Mapping | None = None,
    name: str = "elevation_m",
) -> xr.Dataset:
    """A road profile as a dataset: ``elevation_m`` [m] on coordinate ``distance_m`` [m]."""
    ds = xr.Dataset(
        {name: ("distance_m", np.asarray(elevation_m, dtype=float))},
        coords={"distance_m": np.asarray(distance_m, dtype=float)},
        attrs=dict(attrs or {}),
    )
    return annotate(ds)


def uniform_spacing(distance_m: np.ndarray, rtol: float = 1e-6) -> float:
    """The constant sample spacing [m] of ``distance_m``; ``ValueError`` if it is not uniform."""
    steps = np.diff(np.asarray(distance_m, dtype=float))
    if steps.size == 0:
        raise ValueError("need at least two samples to define a spacing")
    dx = float(np.median(steps))
    if dx <= 0 or np.max(np.abs(steps - dx)) > rtol * max(dx, 1.0) + 1e-9:
        raise ValueError("distance_m is not uniformly spaced")
    return dx


def sha256_file(path) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
