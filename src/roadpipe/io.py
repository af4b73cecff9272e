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
import re
import tempfile
from dataclasses import dataclass, field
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
        attrs["parameters_json"] = json.dumps(_jsonable(parameters, nan_as_none=True),
                                              sort_keys=True, allow_nan=False)
    for key, value in scalars.items():
        if value is None:
            continue
        if isinstance(value, bool):
            value = "true" if value else "false"
        elif not isinstance(value, _ATTR_TYPES):
            value = json.dumps(_jsonable(value, nan_as_none=True), sort_keys=True,
                               allow_nan=False)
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


#: Name prefix of every temporary file roadpipe writes beside a target (then renames over it):
#: a writer killed mid-write leaves only such files, which :func:`remove_temporaries` finds.
TEMP_PREFIX = ".rp-tmp-"


def _temporary(target: Path, suffix: str) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{target.name}.", suffix=suffix,
                               dir=target.parent)
    os.close(fd)
    return Path(tmp)


def remove_temporaries(directory: str | os.PathLike, names: Iterable[str]) -> list[Path]:
    """Remove the temporaries a killed writer of the files ``names`` left in ``directory``.

    They are the hidden files named ``.rp-tmp-<name>.*`` (:data:`TEMP_PREFIX`, nested ones
    included) and the older forms ``.<name>.*`` / ``..<name>.*``. For a folder one command owns
    (``roadpipe reconstruct --out``): two runs into one folder at once are not supported.
    Returns the paths removed.
    """
    directory = Path(directory)
    if not directory.is_dir():
        return []
    removed = []
    for name in names:
        for pattern in (f"{TEMP_PREFIX}*{name}.*", f".{name}.*", f"..{name}.*"):
            for p in directory.glob(pattern):
                if p.is_file() and p.name != name:
                    p.unlink(missing_ok=True)
                    removed.append(p)
    return removed


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` only on success.

    The file gets the mode of any newly created file (0o666 & ~umask, e.g. 0o644), not the
    temporary file's 0o600.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(path, ".part")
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
def atomic_outputs(paths: Iterable[str | os.PathLike],
                   replaces: Iterable[str | os.PathLike] = ()) -> Iterator[list[Path]]:
    """Temporary paths for several outputs; all are renamed into place only if the block succeeds.

    Used by the CLI so that a command either writes every one of its files or none. Modes
    as :func:`atomic_path` (0o666 & ~umask). Before anything is written, the temporaries a
    killed earlier run left for these files (and ``replaces``) are removed
    (:func:`remove_temporaries`). ``replaces``: files an earlier run into the same folder may
    have written that this run does not (e.g. ``profile.erd`` without ``--profile-format
    erd``); they are removed once the new set is in place, so the folder holds one run's
    files. On failure nothing changes: an earlier run's files stay as they were.
    """
    targets = [Path(p) for p in paths]
    stale = [Path(p) for p in replaces]
    for directory in {t.parent for t in targets + stale}:
        remove_temporaries(directory, [t.name for t in targets + stale if t.parent == directory])
    with contextlib.ExitStack() as stack:
        tmps = []
        for target in targets:
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = _temporary(target, target.suffix)
            tmps.append(tmp)
            stack.callback(lambda t=tmp: t.unlink() if t.exists() else None)
        yield tmps
        for tmp, target in zip(tmps, targets):
            _publish(tmp, target)
        for old in stale:
            if old not in targets:
                old.unlink(missing_ok=True)


# --------------------------------------------------------------------------- tables
#: Byte-order marks a spreadsheet may put before a CSV header (UTF-8, UTF-16 LE/BE).
BOMS = (b"\xef\xbb\xbf",)
#: Cells read as "no value" in a column that may have gaps.
EMPTY_CELLS = frozenset({"", "nan"})
#: How a date-time cell starts (ISO 8601, extended or basic, with a time of day): a column of
#: ``read_table(timestamps=...)`` whose first cell matches is read as text.
_DATETIME_START = re.compile(r"^\d{4}-?\d{2}-?\d{2}[T ]\d")


def looks_like_datetime(cell) -> bool:
    """Whether a cell's text starts like an ISO-8601 date-time (``2026-12-21T10:15...``)."""
    return bool(_DATETIME_START.match(str(cell).strip().strip('"').strip()))


@dataclass
class Table:
    """Numeric columns of a CSV or netCDF file, as :func:`read_table` read them.

    Attributes
    ----------
    path : Path
    names : list of str
        Every column (CSV header) or variable (netCDF) name in the file, in file order.
    columns : dict of str to ndarray (float64)
        The columns asked for that the file has, keyed by the file's own names; NaN only in
        the columns allowed gaps.
    units : dict of str to str
        The ``units`` attribute of a netCDF variable asked for (CSV: none).
    format : str
        ``"CSV"``, ``"netCDF4/HDF5"`` or ``"netCDF3"``.
    rows : ndarray of int or None
        The file's line number (1-based) of each CSV data row (computed on first use by
        :meth:`where`); None for netCDF.
    roles : dict
        ``{name: coordinate}``: the columns read under a role name from a netCDF coordinate of
        another name (``roles`` of :func:`read_table`).
    strings : dict of str to ndarray (object)
        The columns of :func:`read_table`'s ``timestamps`` that hold date-times, not numbers:
        their cells as text (stripped, unparsed), keyed like ``columns`` (and absent from it);
        :func:`roadpipe.reconstruction.units.timestamp_seconds` parses them.
    datetime_start : dict of str to numpy.datetime64
        The first value of each netCDF datetime variable read (its column counts seconds
        from it).
    """

    path: Path
    names: list
    columns: dict
    units: dict
    format: str
    rows: np.ndarray | None = None
    roles: dict = None
    text: str | None = field(default=None, repr=False)
    strings: dict = field(default_factory=dict)
    datetime_start: dict = field(default_factory=dict)

    def where(self, k: int) -> str:
        """Where sample ``k`` is in the file: ``line N`` (CSV) or ``index k`` (netCDF)."""
        if self.rows is None and self.text is not None:   # a CSV read by the fast path
            self.rows = _data_rows(self.text)
        return f"index {k}" if self.rows is None else f"line {int(self.rows[k])}"


def _label(name: str, labels: Mapping[str, str] | None) -> str:
    role = labels.get(name) if labels is not None else None
    return f"{name!r}" + (f" ({role})" if role and role != name else "")


def _netcdf_engine(path: Path) -> str | None:
    """``h5netcdf`` or ``scipy`` by the file's first bytes (HDF5 or classic netCDF), else None."""
    with open(path, "rb") as fh:
        head = fh.read(8)
    if head.startswith(b"\x89HDF"):
        return "h5netcdf"
    if head.startswith(b"CDF"):
        return "scipy"
    return None


def _header_cells(line: str) -> list[str]:
    return [h.strip().strip('"').strip() for h in line.split(",")]


def _check_duplicates(path: Path, header: list[str], wanted) -> None:
    """Refuse a column the caller reads that appears more than once in the header."""
    for name in wanted:
        at = [i + 1 for i, h in enumerate(header) if h == name]
        if len(at) > 1:
            raise InputError(f"{path}: column {name!r} appears {len(at)} times in the header "
                             f"(fields {', '.join(map(str, at))}); rename or drop the copies")


def _csv_text(path: Path) -> str:
    """The file's text, a leading byte-order mark removed; an InputError for non-text bytes."""
    raw = path.read_bytes()
    for bom in BOMS:
        if raw.startswith(bom):
            raw = raw[len(bom):]
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise InputError(f"{path}: UTF-16 text; save the CSV as UTF-8")
    if b"\x00" in raw:
        raise InputError(f"{path}: not a text CSV file (NUL bytes; a binary file?)")
    return raw.decode("utf-8", errors="replace")


def _csv_fast(path: Path, text: str, header: list[str], wanted: list[str], gappy,
              labels, timestamps=()) -> tuple[dict, dict] | None:
    """The columns through Apache Arrow's CSV reader (``pyarrow.csv``, one thread), or None
    when the file is not plainly clean (the row loop of :func:`read_table` then reads it or
    names the bad line).

    Clean: every row has the header's number of fields (Arrow checks), every cell of a wanted
    column a number, "nan" or empty, empty/NaN only in ``gappy`` columns, nothing infinite,
    no ``#`` except at the start of a comment line. Arrow converts decimal text to the nearest
    double, as Python's ``float`` (the row loop) does. Arrow, not pandas' C parser: 2.8
    against 13 ms CPU for a 10 000-row file. A column of ``timestamps`` is read as text and
    cast to numbers when it holds them; when its first cell starts like a date-time its
    cells come back as text (the second dict), else the row loop names the bad cell.
    """
    import pyarrow
    import pyarrow.compute
    import pyarrow.csv

    if "#" in text:   # drop the comment lines; a '#' inside a data line: the row loop
        text = "\n".join(ln for ln in text.split("\n") if not ln.lstrip().startswith("#"))
        if "#" in text:
            return None
    start = 0
    while True:   # the header: the first non-blank line
        end = text.find("\n", start)
        line = text[start:] if end < 0 else text[start:end]
        if line.strip() or end < 0:
            break
        start = end + 1
    body = text[start:].encode()
    names = [f"c{i}" for i in range(len(header))]   # the file's own names may be anything
    want = {name: names[header.index(name)] for name in wanted}
    try:
        table = pyarrow.csv.read_csv(
            pyarrow.BufferReader(body),
            read_options=pyarrow.csv.ReadOptions(use_threads=False, skip_rows=1,
                                                 column_names=names),
            parse_options=pyarrow.csv.ParseOptions(delimiter=",", quote_char=False),
            convert_options=pyarrow.csv.ConvertOptions(
                include_columns=sorted(set(want.values())),
                column_types={c: pyarrow.string() if name in timestamps else pyarrow.float64()
                              for name, c in want.items()},
                null_values=["", "nan", "NaN", "NAN", "Nan"], strings_can_be_null=False))
    except (pyarrow.ArrowInvalid, pyarrow.ArrowTypeError):
        return None
    if table.num_rows < 1:
        return None
    values, strings = {}, {}
    for name, c in want.items():
        col = table.column(c)
        if name in timestamps:
            try:
                col = pyarrow.compute.cast(col, pyarrow.float64())
            except (pyarrow.ArrowInvalid, pyarrow.ArrowTypeError):
                cells = col.to_pylist()
                if not looks_like_datetime(cells[0]):
                    return None
                strings[name] = np.array([str(v).strip().strip('"').strip() for v in cells],
                                         dtype=object)
                continue
        a = np.ascontiguousarray(col.to_numpy(zero_copy_only=False), dtype=float)
        if np.isinf(a).any() or (name not in gappy and np.isnan(a).any()):
            return None
        values[name] = a
    return values, strings


def _csv_rows(path: Path, text: str, header: list[str], wanted: list[str], gappy,
              labels, timestamps=(), strings_out: dict | None = None) -> dict:
    """The row loop: reads what the fast path does not take, or names the first bad cell.
    A column of ``timestamps`` whose first cell starts like a date-time is kept as text, in
    ``strings_out`` (not in the returned values)."""
    rows = [(i, ln) for i, ln in enumerate(text.splitlines(), start=1)
            if ln.strip() and not ln.lstrip().startswith("#")]
    index = {name: header.index(name) for name in wanted}
    values = {name: np.empty(len(rows) - 1) for name in wanted}
    strings: dict = {}
    if len(rows) > 1:
        first = rows[1][1].split(",")
        strings = {name: [] for name, i in index.items() if name in timestamps
                   and i < len(first) and looks_like_datetime(first[i])}
    for r, (lineno, line) in enumerate(rows[1:]):
        cells = line.split(",")
        if len(cells) != len(header):
            raise InputError(f"{path}: line {lineno} has {len(cells)} fields, the header "
                             f"{len(header)}")
        for name, i in index.items():
            cell = cells[i].strip().strip('"').strip()
            if name in strings:
                strings[name].append(cell)
                continue
            if cell.lower() in EMPTY_CELLS:
                if name in gappy:
                    values[name][r] = np.nan
                    continue
                what = "empty cell" if cell == "" else f"{cell!r}: NaN/inf not allowed"
                only = f"; only {', '.join(gappy)} may have gaps" if gappy else ""
                raise InputError(f"{path}: line {lineno}, column {_label(name, labels)}: "
                                 f"{what}{only}")
            try:
                v = float(cell)
            except ValueError:
                raise InputError(f"{path}: line {lineno}, column {_label(name, labels)}: "
                                 f"{cell!r} is not a number") from None
            if not math.isfinite(v):
                raise InputError(f"{path}: line {lineno}, column {_label(name, labels)}: "
                                 f"{cell!r} is not finite (NaN/inf not allowed; leave a gap "
                                 "empty where gaps are allowed)")
            values[name][r] = v
    for name, cells in strings.items():
        values.pop(name)
        if strings_out is not None:
            strings_out[name] = np.array(cells, dtype=object)
    return values


def _read_csv_table(path: Path, wanted, gappy, labels, timestamps=()) -> Table:
    text = _csv_text(path)
    header_line = next((ln for ln in _lines_from(text, 0) if ln.strip()
                        and not ln.lstrip().startswith("#")), None)
    if header_line is None:
        raise InputError(f"{path}: empty file (no header row)")
    header = _header_cells(header_line)
    names = [c for c in (wanted(header) if callable(wanted) else wanted) if c in header]
    _check_duplicates(path, header, names)
    fast = _csv_fast(path, text, header, names, gappy, labels, timestamps)
    if fast is not None:   # line numbers only when a message needs them (the hot path)
        return Table(path, header, fast[0], {}, "CSV", None, {}, text, fast[1])
    rows = _data_rows(text)
    if rows.size == 0:
        raise InputError(f"{path}: header but no data rows")
    strings: dict = {}
    values = _csv_rows(path, text, header, names, gappy, labels, timestamps, strings)
    return Table(path, header, values, {}, "CSV", rows, {}, None, strings)


def _lines_from(text: str, start: int):
    """The lines of ``text`` one at a time (a header is found without splitting a large file)."""
    while start <= len(text):
        end = text.find("\n", start)
        end = len(text) if end < 0 else end
        yield text[start:end]
        start = end + 1


def _data_rows(text: str) -> np.ndarray:
    """The file's line numbers (1-based) of the data rows: after the header, blank and ``#``
    lines skipped."""
    rows = [i for i, ln in enumerate(text.splitlines(), start=1)
            if ln.strip() and not ln.lstrip().startswith("#")]
    return np.array(rows[1:], dtype=int)


def _read_netcdf_table(path: Path, engine: str, wanted, gappy, labels, roles=None,
                       timestamps=()) -> Table:
    import xarray as xr

    try:
        with xr.open_dataset(path, engine=engine) as ds:
            ds = ds.load()
    except Exception as exc:  # noqa: BLE001 - any reader failure is bad input
        raise InputError(f"{path}: not a readable netCDF file ({exc.__class__.__name__})") from None
    found = [str(v) for v in ds.variables]
    names = [c for c in (wanted(found) if callable(wanted) else wanted) if c in found]
    roles = _coordinate_roles(ds, names, [r for r in (roles or {}) if r not in found], roles or {})
    for role, coord in roles.items():   # a coordinate found by its role: read under the role
        ds = ds.rename({coord: role}) if coord != role else ds
        found, names = [role if f == coord else f for f in found], [*names, role]
    dims = {name: ds[name].dims for name in names}
    not_1d = [f"{_label(n, labels)} {tuple(map(str, d))}" for n, d in dims.items() if len(d) != 1]
    if not_1d:
        raise InputError(f"{path}: variable(s) {', '.join(not_1d)} are not 1-D")
    if len(set(dims.values())) > 1:
        raise InputError(f"{path}: variables on different dimensions: "
                         + ", ".join(f"{_label(n, labels)} {d[0]}" for n, d in dims.items()))
    values, units, strings, starts = {}, {}, {}, {}
    for name in names:
        var = ds[name]
        a = var.values
        seconds = False   # decoded from CF time units: now in seconds, whatever they said
        if (name in timestamps and a.dtype.kind in "OUS" and a.size
                and looks_like_datetime(a.flat[0] if a.dtype.kind != "S" else a.flat[0].decode())):
            strings[name] = np.array([(v.decode() if isinstance(v, bytes) else str(v)).strip()
                                      for v in a.ravel()], dtype=object)
            continue
        if np.issubdtype(a.dtype, np.datetime64):
            if a.size:
                starts[name] = a[0]
            a, seconds = (a - a[0]) / np.timedelta64(1, "ns") * 1e-9, True
        elif np.issubdtype(a.dtype, np.timedelta64):
            a, seconds = a / np.timedelta64(1, "ns") * 1e-9, True
        elif not (np.issubdtype(a.dtype, np.number) or a.dtype == bool):
            raise InputError(f"{path}: variable {_label(name, labels)} is not numeric "
                             f"(dtype {a.dtype})")
        a = np.asarray(a, dtype=float)
        bad = np.isinf(a) if name in gappy else ~np.isfinite(a)
        if bad.any():
            only = f"; only {', '.join(gappy)} may have gaps" if gappy else ""
            raise InputError(f"{path}: variable {_label(name, labels)} has {int(bad.sum())} "
                             f"{'inf' if name in gappy else 'NaN/inf'} value(s), first at "
                             f"index {int(np.argmax(bad))}{only}")
        values[name] = a
        declared = "s" if seconds else var.attrs.get("units", var.encoding.get("units"))
        if isinstance(declared, str):
            units[name] = declared
    fmt = "netCDF4/HDF5" if engine == "h5netcdf" else "netCDF3"
    return Table(path, found, values, units, fmt, None, roles, None, strings, starts)


#: Units that give a netCDF coordinate a role (:func:`read_table`'s ``roles``).
ROLE_UNITS = {"time": ("s", "sec", "second", "seconds", "ms", "milliseconds", "us",
                       "microseconds", "ns", "nanoseconds"),
              "length": ("m", "metre", "metres", "meter", "meters", "km", "mm", "cm")}


def _coordinate_roles(ds, names, missing, roles) -> dict:
    """{role name: coordinate name} for the roles (``time_s``: "time", ``distance_m``:
    "length") the file lacks under their own name: the dimension coordinate of the variables
    read whose ``units`` are of that kind (or whose values are datetimes, for time)."""
    if not missing:
        return {}
    dims = {d for n in names for d in ds[n].dims}
    out = {}
    for role in missing:
        kind = roles[role]
        for d in dims:
            if d not in ds.coords or d in out.values():
                continue
            c = ds[d]
            unit = str(c.attrs.get("units", c.encoding.get("units", ""))).strip().lower()
            unit = unit.split(" since ")[0]
            if unit in ROLE_UNITS[kind] or (kind == "time" and (
                    np.issubdtype(c.dtype, np.datetime64) or np.issubdtype(c.dtype, np.timedelta64))):
                out[role] = str(d)
                break
    return out


def read_table(path: str | os.PathLike, wanted, gappy: Iterable[str] = (),
               labels: Mapping[str, str] | None = None,
               roles: Mapping[str, str] | None = None, timestamps: Iterable[str] = ()) -> Table:
    """Read numeric columns of a CSV or netCDF file: the one table reader of every record.

    Parameters
    ----------
    path : path-like
        A CSV file with a header row (``#`` comment lines and blank lines ignored; a UTF-8
        byte-order mark removed; cells may be quoted) or a netCDF file (HDF5-based netCDF4 or
        classic netCDF3, told apart by the file's first bytes, whatever its suffix).
    wanted : iterable of str, or callable
        The file's column names to read, or a function of the file's names returning them
        (to resolve a mapping against the header). Names the file lacks are not returned:
        the caller decides what is required.
    gappy : iterable of str
        Columns that may be empty or ``nan`` on some rows (NaN in the result); +-inf is
        refused everywhere.
    labels : mapping, optional
        ``{file column: roadpipe name}`` for the messages.
    roles : mapping, optional
        netCDF only: ``{name: "time" | "length"}`` for names that may come from a coordinate
        under another name: when the file has no variable ``name``, the dimension coordinate
        of the other variables read whose ``units`` are a time (or whose values are
        datetimes) or a length is read as ``name`` (``Table.roles`` says which; a length
        coordinate's unit is the caller's to convert, from ``Table.units``).
    timestamps : iterable of str
        Columns that may hold ISO-8601 date-times instead of numbers (a logger's time
        column): one whose first cell starts like a date-time (``2026-12-21T10:15...``) is
        returned as text in ``Table.strings``, for the caller's rules to parse; numbers are
        read as in any column.

    Returns
    -------
    Table

    Raises
    ------
    InputError
        One line naming the file: missing or empty file, a header without rows, a wanted
        column twice in the header, a row with another number of fields, a non-numeric,
        empty or non-finite cell (its line and column), UTF-16 or binary content; for netCDF
        an unreadable file, variables that are not 1-D, on different dimensions or not
        numeric. A netCDF datetime or timedelta variable is read as seconds (a datetime from
        its first value).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file")
    if not hasattr(gappy, "__contains__"):
        gappy = tuple(gappy)
    if not hasattr(timestamps, "__contains__"):
        timestamps = tuple(timestamps)
    engine = _netcdf_engine(path)
    if engine:
        return _read_netcdf_table(path, engine, wanted, gappy, labels, roles, timestamps)
    return _read_csv_table(path, wanted, gappy, labels, timestamps)


def table_names(path: str | os.PathLike) -> list[str]:
    """The column (CSV header) or variable (netCDF) names of a file, as :func:`read_table`
    sees them (byte-order mark removed); a CSV's rows are not parsed."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file")
    if _netcdf_engine(path):
        return read_table(path, ()).names
    for line in _csv_text(path).splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            return _header_cells(line)
    raise InputError(f"{path}: empty file (no header row)")


# --------------------------------------------------------------------------- CSV
def read_csv_columns(
    path: str | os.PathLike,
    required: Iterable[str],
    optional: Iterable[str] = (),
    *,
    position: str | None = None,
    gappy: Iterable[str] = (),
) -> dict[str, np.ndarray]:
    """Read numeric columns from a CSV file with a header, validating them (:func:`read_table`).

    Parameters
    ----------
    path : path-like
        CSV file; the first line that is not blank or a ``#`` comment is the header.
    required, optional : iterable of str
        Column names that must / may be present. Other columns are ignored.
    position : str, optional
        Name of the position column (e.g. ``distance_m`` or ``time_s``) that must be strictly
        increasing.
    gappy : iterable of str
        Columns that may be empty or ``nan`` (NaN in the result: a reconstructed profile's
        masked stations), as :func:`read_table`'s.

    Returns
    -------
    dict of str to ndarray (float64)

    Raises
    ------
    InputError
        As :func:`read_table` (every cell finite), missing columns (the message lists the
        columns found), a position column that does not strictly increase.
    """
    required, optional = list(required), list(optional)
    table = read_table(path, required + optional, gappy=gappy)
    missing = [c for c in required if c not in table.columns]
    if missing:
        raise InputError(f"{table.path}: missing column(s) {', '.join(missing)}; found "
                         f"{', '.join(table.names) or 'none'}")
    values = table.columns
    if position is not None:
        if position not in values:
            raise InputError(f"{table.path}: missing column {position}")
        steps = np.diff(values[position])
        if (steps <= 0).any():
            k = int(np.argmax(steps <= 0)) + 1
            raise InputError(f"{table.path}: column {position} does not increase strictly "
                             f"({table.where(k)})")
    return {c: values[c] for c in required + optional if c in values}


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
        tmp.write_text(json.dumps(_jsonable(obj, nan_as_none=True), indent=2,
                                  allow_nan=False) + "\n")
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
