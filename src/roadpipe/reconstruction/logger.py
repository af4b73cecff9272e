"""Logger files as they come: one reader that normalises them for ``roadpipe reconstruct``.

A fleet's data logger writes what it writes: its own column names, accelerations in g or
m/s^2 with or without gravity, a GPS speed in km/h or m/s at 1-10 Hz beside a 50-1000 Hz
IMU (empty cells on the rows without a fix), perhaps ``lat``/``lon``. :func:`read_logger`
reads such a file (CSV or netCDF), decides what it holds by the rules below, says in
``notes`` what it decided, and returns a :class:`LoggerRecord` in roadpipe's units
(time [s], speed [km/h], accelerations [m/s^2] without gravity, distance [m]).
:meth:`LoggerRecord.to_csv` writes the layout :func:`roadpipe.reconstruction.readers.read_record`
reads, so ``roadpipe reconstruct`` consumes a normalised logger file unchanged.

Formats
    CSV with a header row (``#`` comment lines and blank lines ignored; line numbers in
    messages are the file's own) or netCDF (HDF5-based netCDF4 or classic netCDF3, told
    apart by the file's first bytes): 1-D numeric variables on one dimension. A
    ``time_s`` variable decoded by xarray as datetimes counts seconds from its first value.

Column mapping
    ``mapping = {roadpipe name: file column}`` for the names of :data:`NAMES`; a name not
    mapped is looked up under its own name. A mapped column missing from the file is one
    error naming it and listing the columns found. Needed: ``time_s``, at least one of
    :data:`ACCEL_NAMES`, and ``speed_kmh`` or ``distance_m``. Empty (or ``nan``) cells are
    allowed only in ``speed_kmh``, ``lat``, ``lon`` (the rows without a GPS fix).

Sampling
    The IMU rate is 1 / median step of ``time_s``; outside 50-1000 Hz is a
    :class:`LoggerWarning` (and a note), not an error. ``time_s`` must increase strictly.

Acceleration units (``accel_units``: "auto", "g", "mps2"), the first rule that applies:

1. forced by the argument;
2. declared by a netCDF ``units`` attribute the reader recognises (:data:`G_UNITS`,
   :data:`MPS2_UNITS`) — all accelerometer channels must agree;
3. the gravity level: a channel whose mean |m| lies in 0.8-1.2 is in g with gravity, in
   7.8-11.8 in m/s^2 with gravity (:data:`GRAVITY_BAND_G`, :data:`GRAVITY_BAND_MPS2`);
4. the magnitude, for channels without a gravity level: the rms r of the channel about its
   mean must be plausible for that sensor (:data:`PLAUSIBLE_RMS_MPS2`: body 0.05-5 m/s^2,
   axle 0.3-50 m/s^2); "mps2" is plausible when r is in the range, "g" when 9.80665 r is.
   Exactly one plausible: that unit. Both (r in 0.05-0.51 for the body, 0.3-5.1 for an
   axle: most gravity-free records) or neither: **refused** as ambiguous — scale alone
   cannot tell g from m/s^2 there (the factor 9.81 is smaller than the spread of road
   roughness x speed).

   Channels giving different definite verdicts are refused. Channels are converted to
   m/s^2 with g = 9.80665 m/s^2.

Gravity (``gravity``: "auto", "remove", "keep"), per channel, on the mean m in m/s^2:

- "auto": 7.8 <= |m| <= 11.8 -> gravity present: the record's mean is subtracted (static
  gravity plus the sensor's offset; the note gives m, its difference from 9.80665 and how
  much the mean of each tenth of the record differs — a slowly varying offset, tilt or
  temperature drift, would need a high-pass, which is not applied); |m| < 1 -> no gravity,
  the channel is left unchanged (the note gives its mean); anything else -> **refused** (a
  static level that is neither ~0 nor ~1 g: a tilted or mis-scaled sensor).
- "remove": the record's mean is subtracted whatever it is; "keep": nothing is changed.

A negative gravity level (sensor axis pointing down) is noted, the sign is not changed.

Speed units (``speed_units``: "auto", "kmh", "mps"), the first rule that applies:

1. forced; 2. a recognised netCDF ``units`` attribute (:data:`KMH_UNITS`, :data:`MPS_UNITS`);
3. a reference distance: the ``distance_m`` column's span, or the GPS track (great-circle
   length along the fixes of ``lat``/``lon``, between the first and last fix), if it is at
   least :data:`MIN_REFERENCE_M` long. The speed integrated over the same time span read as
   km/h and as m/s (they differ by 3.6): the one within :data:`SPEED_REFERENCE_TOLERANCE`
   (25 %) of the reference is taken; neither -> **refused** (inconsistent);
4. without a reference, the maximum: above :data:`MAX_SPEED_MPS` (40; 144 km/h as m/s) the
   column is km/h; at or below it **refused** (30 km/h and 30 m/s are both road speeds).

Speed gaps: :func:`roadpipe.reconstruction.readers.fill_speed_gaps` (linear in time between GPS
values, the nearest value held at the ends; a gap longer than
:data:`roadpipe.reconstruction.readers.MAX_SPEED_GAP_S` is an error). A stop (speed 0) is allowed; a
negative speed is an error. Without a speed column the speed is the gradient of
``distance_m`` over time. ``lat``/``lon``: a fix is a row with both; the rows between
fixes are interpolated linearly in time, those before the first or after the last fix stay
NaN. Distance: the ``distance_m`` column when there is one (non-decreasing), else the
speed integrated by :func:`roadpipe.physics.sampling.distance_from_speed` from 0.

Every refusal is one :class:`roadpipe.io.InputError` line naming the file and the problem.

Imports: numpy and the standard library at import time; xarray inside the netCDF reader.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from roadpipe.io import InputError
from roadpipe.io import atomic_path
from roadpipe.physics import sampling
from roadpipe.reconstruction.readers import fill_speed_gaps

#: Standard gravity [m/s^2] (the g of a record in g).
STANDARD_GRAVITY = 9.80665
#: Accelerometer channels (vertical accelerations) a logger record may hold.
ACCEL_NAMES = ("accel_sprung_mps2", "accel_front_axle_mps2")
#: roadpipe names a mapping may map (file columns are looked up by these when not mapped).
NAMES = ("time_s", "speed_kmh", *ACCEL_NAMES, "lat", "lon", "distance_m")
#: Columns that may be empty or NaN on some rows (no GPS fix there).
GAPPY = ("speed_kmh", "lat", "lon")
#: IMU sampling rates outside this range [Hz] get a warning.
RATE_RANGE_HZ = (50.0, 1000.0)
#: |mean| of a channel in g that means gravity is included.
GRAVITY_BAND_G = (0.8, 1.2)
#: |mean| of a channel in m/s^2 that means gravity is included.
GRAVITY_BAND_MPS2 = (7.8, 11.8)
#: |mean| [m/s^2] below which a channel has no gravity level (gravity="auto").
NO_GRAVITY_MPS2 = 1.0
#: Plausible rms [m/s^2] of a channel's dynamic part (magnitude rule of the unit check).
PLAUSIBLE_RMS_MPS2 = {"accel_sprung_mps2": (0.05, 5.0), "accel_front_axle_mps2": (0.3, 50.0)}
#: A speed column that never exceeds this [its own units] cannot be told km/h from m/s
#: by its maximum.
MAX_SPEED_MPS = 40.0
#: Shortest reference distance [m] the speed unit check trusts.
MIN_REFERENCE_M = 50.0
#: Relative agreement the speed integral needs with the reference distance.
SPEED_REFERENCE_TOLERANCE = 0.25
#: Mean Earth radius [m] (IUGG) for the GPS track length.
EARTH_RADIUS_M = 6371008.8
#: Recognised ``units`` attributes (lower case, spaces removed).
G_UNITS = frozenset({"g", "g0", "gn", "g_n", "g_0"})
MPS2_UNITS = frozenset({"m/s2", "m/s^2", "m/s**2", "ms-2", "m.s-2", "ms^-2", "mps2"})
KMH_UNITS = frozenset({"km/h", "kmh", "kph", "kmh-1", "km.h-1", "km/hr"})
MPS_UNITS = frozenset({"m/s", "ms-1", "m.s-1", "mps", "ms^-1"})
ACCEL_UNIT_CHOICES = ("auto", "g", "mps2")
SPEED_UNIT_CHOICES = ("auto", "kmh", "mps")
GRAVITY_CHOICES = ("auto", "remove", "keep")


class LoggerWarning(UserWarning):
    """A logger file outside the expected ranges that is still read (e.g. its IMU rate)."""


@dataclass
class LoggerRecord:
    """A logger file normalised to roadpipe's units.

    Attributes
    ----------
    time_s : ndarray, shape (N,)
        Sample times [s], strictly increasing (as logged).
    speed_kmh : ndarray, shape (N,)
        Speed at every sample [km/h], >= 0, GPS gaps interpolated.
    channels : dict of str to ndarray
        Vertical accelerations [m/s^2] (gravity removed unless ``gravity="keep"``), keyed by
        :data:`ACCEL_NAMES`.
    lat, lon : ndarray or None
        Position [degrees], interpolated between fixes; NaN before the first / after the
        last fix; None without lat/lon columns.
    distance_m : ndarray, shape (N,)
        Travelled distance [m], non-decreasing.
    notes : list of str
        What was assumed and done (units, gravity, gaps, rate), one sentence each.
    source : dict
        ``file``, ``sha256``, ``format``, ``mapping`` (roadpipe name -> file column used),
        ``rate_hz`` and the decisions (``accel_units``, ``speed_units``, ``gravity``).
    """

    time_s: np.ndarray
    speed_kmh: np.ndarray
    channels: dict
    lat: np.ndarray | None
    lon: np.ndarray | None
    distance_m: np.ndarray
    notes: list = field(default_factory=list)
    source: dict = field(default_factory=dict)

    def to_csv(self, path) -> Path:
        """Write the record as the CSV ``roadpipe reconstruct`` reads, atomically.

        Columns: ``time_s, speed_kmh``, the accelerations, ``distance_m`` (and ``lat, lon``
        when present, ``nan`` where there is no fix; the reconstruction ignores them). The
        notes and the source file go first as ``#`` comment lines. ``read_record`` takes
        such a file as time-logged: its distance is the integral of ``speed_kmh`` from the
        first ``distance_m`` value (equal to ``distance_m`` unless that came from the file).
        """
        cols = {"time_s": self.time_s, "speed_kmh": self.speed_kmh, **self.channels,
                "distance_m": self.distance_m}
        fmts = ["%.12g", "%.9g", *["%.9g"] * len(self.channels), "%.10g"]
        if self.lat is not None:
            cols.update(lat=self.lat, lon=self.lon)
            fmts += ["%.10f", "%.10f"]
        comments = [f"# normalised by roadpipe.reconstruction.logger.read_logger from {self.source.get('file')} "
                    f"(sha256 {self.source.get('sha256')})"]
        comments += ["# " + " ".join(str(n).split()) for n in self.notes]
        data = np.column_stack([np.asarray(v, dtype=float) for v in cols.values()])
        path = Path(path)
        with atomic_path(path) as tmp:
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write("\n".join(comments) + "\n")
                np.savetxt(fh, data, delimiter=",", header=",".join(cols), comments="", fmt=fmts)
        return path


# ----------------------------------------------------------------------------- reading
def _error(path, message: str):
    return InputError(f"{path}: {' '.join(str(message).split())}")


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _resolve(path: Path, found: list[str], mapping: dict) -> dict[str, str]:
    """roadpipe name -> file column, for the names present; errors for missing mapped ones."""
    missing = [f"{col!r} (for {name})" for name, col in mapping.items() if col not in found]
    if missing:
        raise _error(path, f"mapped column(s) {', '.join(missing)} not in the file; "
                           f"found {', '.join(found) or 'none'}")
    used = {name: mapping.get(name, name) for name in NAMES}
    return {name: col for name, col in used.items() if col in found}


def _check_mapping(mapping) -> dict:
    mapping = dict(mapping or {})
    bad = [k for k in mapping if k not in NAMES]
    if bad:
        raise InputError(f"logger mapping: unknown roadpipe name(s) {', '.join(map(repr, bad))}; "
                         f"known: {', '.join(NAMES)}")
    nonstr = [k for k, v in mapping.items() if not isinstance(v, str) or not v.strip()]
    if nonstr:
        raise InputError(f"logger mapping: the column for {', '.join(nonstr)} must be a "
                         "non-empty string")
    return {k: v.strip() for k, v in mapping.items()}


def _data_line_numbers(text: str) -> np.ndarray:
    """The file's line numbers (1-based) of the data rows: after the header, skipping blank
    and ``#`` lines (what :func:`_read_csv` reads)."""
    rows = [i for i, ln in enumerate(text.splitlines(), start=1)
            if ln.strip() and not ln.lstrip().startswith("#")]
    return np.array(rows[1:])


def _read_csv_fast(path: Path, mapping: dict):
    """:func:`_read_csv`'s result through Apache Arrow's CSV reader (``pyarrow.csv``, one
    thread), or None when the file is not plainly clean (then the row loop reads it and names
    the bad line).

    Clean: every row has the header's number of fields (Arrow checks), every cell
    of a used column a number, "nan" or empty, empty/NaN only in :data:`GAPPY` columns,
    nothing infinite, no ``#`` except at the start of a comment line, no repeated column name.
    Arrow converts decimal text to the nearest double (as Python's ``float``, which the row
    loop uses). Arrow, not pandas' C parser: 2.8 against 13 ms CPU for a 10 000-row file
    (bench/bench_survey.py's files), the largest single share of a survey drive.
    """
    import pyarrow
    import pyarrow.csv

    raw = path.read_bytes()
    if b"#" in raw:   # drop the comment lines; a '#' inside a data line: the row loop
        kept = [ln for ln in raw.split(b"\n") if not ln.lstrip().startswith(b"#")]
        raw = b"\n".join(kept)
        if b"#" in raw:
            return None
    start = 0
    while True:   # the header: the first non-blank line
        end = raw.find(b"\n", start)
        line = raw[start:] if end < 0 else raw[start:end]
        if line.strip() or end < 0:
            break
        start = end + 1
    try:
        header = [h.strip().strip('"').strip() for h in line.decode().split(",")]
    except UnicodeDecodeError:
        return None
    if not line.strip() or len(set(header)) != len(header):
        return None
    used = _resolve(path, header, mapping)
    body = raw[start:]
    names = [f"c{i}" for i in range(len(header))]   # the file's own names may be anything
    want = {name: names[header.index(col)] for name, col in used.items()}
    try:
        table = pyarrow.csv.read_csv(
            pyarrow.BufferReader(body),
            read_options=pyarrow.csv.ReadOptions(use_threads=False, skip_rows=1,
                                                 column_names=names),
            parse_options=pyarrow.csv.ParseOptions(delimiter=",", quote_char=False),
            convert_options=pyarrow.csv.ConvertOptions(
                include_columns=sorted(set(want.values())),
                column_types={c: pyarrow.float64() for c in set(want.values())},
                null_values=["", "nan", "NaN", "NAN", "Nan"], strings_can_be_null=False))
    except (pyarrow.ArrowInvalid, pyarrow.ArrowTypeError):   # the row loop says what
        return None
    if table.num_rows < 1:   # Arrow itself refuses a row with another number of fields
        return None
    values = {}
    for name, c in want.items():
        a = np.ascontiguousarray(table.column(c).to_numpy(), dtype=float)
        if np.isinf(a).any() or (name not in GAPPY and np.isnan(a).any()):
            return None
        values[name] = a
    text = None

    def where(k):
        nonlocal text
        if text is None:
            text = path.read_text(errors="replace")
        return f"line {_data_line_numbers(text)[k]}"

    return values, used, {}, where, header


def _read_csv(path: Path, mapping: dict):
    """(values, used mapping, declared units, position labels) of a CSV logger file.

    :func:`_read_csv_fast` first; the row loop below for a file it does not take, which
    either reads it (blank-looking rows, quoted cells) or refuses the first bad cell by line.
    """
    fast = _read_csv_fast(path, mapping)
    if fast is not None:
        return fast
    text = path.read_text(errors="replace")
    rows = [(i, ln) for i, ln in enumerate(text.splitlines(), start=1)
            if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise _error(path, "empty file (no header row)")
    header = [h.strip().strip('"').strip() for h in rows[0][1].split(",")]
    used = _resolve(path, header, mapping)
    if len(rows) < 2:
        raise _error(path, "header but no data rows")
    index = {name: header.index(col) for name, col in used.items()}
    values = {name: np.empty(len(rows) - 1) for name in used}
    lines = np.array([i for i, _ in rows[1:]])
    for r, (lineno, line) in enumerate(rows[1:]):
        cells = line.split(",")
        if len(cells) != len(header):
            raise _error(path, f"line {lineno} has {len(cells)} fields, the header {len(header)}")
        for name, i in index.items():
            cell = cells[i].strip().strip('"').strip()
            if cell == "" or cell.lower() == "nan":
                if name in GAPPY:
                    values[name][r] = np.nan
                    continue
                raise _error(path, f"line {lineno}, column {used[name]!r} ({name}): "
                                   f"{'empty cell' if cell == '' else 'nan'}; only "
                                   f"{', '.join(GAPPY)} may have gaps")
            try:
                v = float(cell)
            except ValueError:
                raise _error(path, f"line {lineno}, column {used[name]!r} ({name}): "
                                   f"{cell!r} is not a number") from None
            if not math.isfinite(v):
                raise _error(path, f"line {lineno}, column {used[name]!r} ({name}): "
                                   f"{cell!r} is not finite")
            values[name][r] = v
    return values, used, {}, (lambda k: f"line {lines[k]}"), header


def _is_netcdf(path: Path) -> str | None:
    with open(path, "rb") as fh:
        head = fh.read(8)
    if head.startswith(b"\x89HDF"):
        return "h5netcdf"
    if head.startswith(b"CDF"):
        return "scipy"
    return None


def _read_netcdf(path: Path, mapping: dict, engine: str):
    import xarray as xr

    try:
        with xr.open_dataset(path, engine=engine) as ds:
            ds = ds.load()
    except Exception as exc:  # noqa: BLE001 - any reader failure is bad input
        raise _error(path, f"not a readable netCDF file ({exc.__class__.__name__})") from None
    found = [str(v) for v in ds.variables]
    used = _resolve(path, found, mapping)
    dims = {name: ds[col].dims for name, col in used.items()}
    not_1d = [f"{used[n]!r} {d}" for n, d in dims.items() if len(d) != 1]
    if not_1d:
        raise _error(path, f"variable(s) {', '.join(not_1d)} are not 1-D")
    if len({d for d in dims.values()}) > 1:
        raise _error(path, "variables on different dimensions: "
                           + ", ".join(f"{used[n]!r} {d[0]}" for n, d in dims.items()))
    values, declared = {}, {}
    for name, col in used.items():
        var = ds[col]
        a = var.values
        if name == "time_s" and np.issubdtype(a.dtype, np.datetime64):
            a = (a - a[0]) / np.timedelta64(1, "ns") * 1e-9
        elif np.issubdtype(a.dtype, np.timedelta64):
            a = a / np.timedelta64(1, "ns") * 1e-9
        elif not (np.issubdtype(a.dtype, np.number) or a.dtype == bool):
            raise _error(path, f"variable {col!r} ({name}) is not numeric (dtype {a.dtype})")
        a = np.asarray(a, dtype=float)
        bad = np.isinf(a) if name in GAPPY else ~np.isfinite(a)
        if bad.any():
            raise _error(path, f"variable {col!r} ({name}) has {int(bad.sum())} "
                               f"{'inf' if name in GAPPY else 'NaN/inf'} value(s), first at "
                               f"index {int(np.argmax(bad))}; only {', '.join(GAPPY)} may have gaps")
        values[name] = a
        units = var.attrs.get("units", var.encoding.get("units"))
        if isinstance(units, str) and name not in ("time_s",):
            declared[name] = units
    return values, used, declared, (lambda k: f"index {k}"), found


def _unit_key(units: str) -> str:
    return units.strip().lower().replace(" ", "")


# ----------------------------------------------------------------------------- decisions
def _accel_units(path, raw: dict, declared: dict, forced: str, notes: list) -> str:
    """'g' or 'mps2' for all accelerometer channels (rules in the module docstring)."""
    if forced != "auto":
        notes.append(f"accelerations taken as {'g' if forced == 'g' else 'm/s^2'} "
                     f"(accel_units={forced!r} given)")
        return forced
    said = {}
    for name in raw:
        if name in declared:
            key = _unit_key(declared[name])
            if key in G_UNITS:
                said[name] = "g"
            elif key in MPS2_UNITS:
                said[name] = "mps2"
            else:
                notes.append(f"{name}: units attribute {declared[name]!r} not recognised, ignored")
    if said:
        if len(set(said.values())) > 1:
            raise _error(path, "accelerometer units attributes disagree ("
                               + ", ".join(f"{n} {declared[n]!r}" for n in said)
                               + "); pass accel_units")
        unit = next(iter(said.values()))
        notes.append(f"accelerations in {'g' if unit == 'g' else 'm/s^2'}: the file's units "
                     f"attribute ({', '.join(f'{n} {declared[n]!r}' for n in said)})")
        return unit
    verdicts, why = {}, {}
    for name, a in raw.items():
        m = float(np.mean(a))
        if GRAVITY_BAND_G[0] <= abs(m) <= GRAVITY_BAND_G[1]:
            verdicts[name], why[name] = "g", f"mean {m:.4g} ~ 1 g (gravity level)"
        elif GRAVITY_BAND_MPS2[0] <= abs(m) <= GRAVITY_BAND_MPS2[1]:
            verdicts[name], why[name] = "mps2", f"mean {m:.4g} ~ 9.81 m/s^2 (gravity level)"
    ambiguous = []
    for name, a in raw.items():
        if name in verdicts:
            continue
        r = float(np.std(a))
        lo, hi = PLAUSIBLE_RMS_MPS2[name]
        ok = [u for u, f in (("mps2", 1.0), ("g", STANDARD_GRAVITY)) if lo <= r * f <= hi]
        if len(ok) == 1:
            verdicts[name] = ok[0]
            why[name] = (f"no gravity level (mean {np.mean(a):.3g}); rms {r:.3g} is plausible "
                         f"only as {'g' if ok[0] == 'g' else 'm/s^2'} (range {lo:g}-{hi:g} m/s^2)")
        else:
            what = ("plausible both as m/s^2 and as g" if ok else "plausible neither as m/s^2 "
                    "nor as g")
            ambiguous.append(f"{name} has no gravity level (mean {np.mean(a):.3g}) and its rms "
                             f"{r:.3g} is {what} (dynamic range {lo:g}-{hi:g} m/s^2)")
    units = set(verdicts.values())
    if len(units) > 1:
        raise _error(path, "accelerometer channels disagree on the unit ("
                           + "; ".join(f"{n}: {why[n]}" for n in verdicts)
                           + "); pass accel_units")
    if not units:
        raise _error(path, "cannot tell g from m/s^2: " + "; ".join(ambiguous)
                           + "; pass accel_units='g' or 'mps2'")
    unit = units.pop()
    notes.append(f"accelerations assumed in {'g (x 9.80665 to m/s^2)' if unit == 'g' else 'm/s^2'}: "
                 + "; ".join(f"{n} {why[n]}" for n in verdicts)
                 + ("" if len(verdicts) == len(raw) else
                    f"; {', '.join(n for n in raw if n not in verdicts)} taken in the same unit"))
    return unit


def _remove_gravity(path, name: str, a: np.ndarray, mode: str, notes: list) -> tuple[np.ndarray, str]:
    """The channel [m/s^2] with gravity handled per ``mode``; and what was done."""
    m = float(np.mean(a))
    blocks = [float(np.mean(b)) for b in np.array_split(a, 10) if b.size]
    drift = max(blocks) - min(blocks)
    drift_txt = (f"the means of the record's tenths differ by up to {drift:.3g} m/s^2; a slowly "
                 "varying offset would need a high-pass, not applied")
    sign = (" (negative: the sensor axis may point down; the sign was not changed)"
            if m < 0 else "")
    if mode == "keep":
        notes.append(f"{name}: kept as logged (gravity='keep'), mean {m:.4g} m/s^2")
        return a, "kept"
    if mode == "remove":
        notes.append(f"{name}: subtracted the record's mean {m:.4g} m/s^2 (gravity='remove'){sign}; "
                     + drift_txt)
        return a - m, "removed (forced): record mean subtracted"
    if GRAVITY_BAND_MPS2[0] <= abs(m) <= GRAVITY_BAND_MPS2[1]:
        notes.append(f"{name}: gravity included (mean {m:.4g} m/s^2); subtracted the record's mean "
                     f"{m:.4g} m/s^2 (static gravity {STANDARD_GRAVITY:g} + sensor offset "
                     f"{abs(m) - STANDARD_GRAVITY:+.3g}){sign}; {drift_txt}")
        return a - m, "removed: record mean subtracted"
    if abs(m) < NO_GRAVITY_MPS2:
        notes.append(f"{name}: no gravity level (mean {m:.3g} m/s^2), left unchanged")
        return a, "absent"
    raise _error(path, f"{name}: mean {m:.3g} m/s^2 is neither ~0 nor ~{STANDARD_GRAVITY:.2f} "
                       "(gravity): cannot tell whether gravity is included (tilted or mis-scaled "
                       "sensor?); pass gravity='remove' or 'keep'" + (
                           "" if not 0.8 <= abs(m) <= 1.2 else " (or accel_units='g')"))


def _track_length(lat: np.ndarray, lon: np.ndarray) -> float:
    """Great-circle length [m] along consecutive fixes (haversine)."""
    p, q = np.radians(lat), np.radians(lon)
    h = (np.sin(np.diff(p) / 2) ** 2
         + np.cos(p[:-1]) * np.cos(p[1:]) * np.sin(np.diff(q) / 2) ** 2)
    return float(np.sum(2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(h, 0, 1)))))


def _speed_units(path, t, v_raw_filled, v_max, declared: str | None, forced: str,
                 distance, fixes, notes: list) -> str:
    """'kmh' or 'mps' for the speed column (rules in the module docstring)."""
    if forced != "auto":
        notes.append(f"speed taken as {'km/h' if forced == 'kmh' else 'm/s'} "
                     f"(speed_units={forced!r} given)")
        return forced
    if declared is not None:
        key = _unit_key(declared)
        if key in KMH_UNITS or key in MPS_UNITS:
            unit = "kmh" if key in KMH_UNITS else "mps"
            notes.append(f"speed in {'km/h' if unit == 'kmh' else 'm/s'}: the file's units "
                         f"attribute {declared!r}")
            return unit
        notes.append(f"speed_kmh: units attribute {declared!r} not recognised, ignored")
    ref = None
    if distance is not None and distance[-1] - distance[0] >= MIN_REFERENCE_M:
        ref = (float(distance[-1] - distance[0]), 0, t.size - 1, "the distance_m column")
    elif fixes is not None and fixes[0].size >= 2:
        idx, lat, lon = fixes
        length = _track_length(lat[idx], lon[idx])
        if length >= MIN_REFERENCE_M:
            ref = (length, int(idx[0]), int(idx[-1]), "the GPS track (lat/lon fixes)")
    if ref is not None:
        length, i0, i1, what = ref
        as_kmh = float(np.ptp(sampling.distance_from_speed(t[i0:i1 + 1], v_raw_filled[i0:i1 + 1])))
        ratios = {"kmh": as_kmh / length, "mps": 3.6 * as_kmh / length}
        unit = min(ratios, key=lambda u: abs(math.log(max(ratios[u], 1e-300))))
        if abs(ratios[unit] - 1) > SPEED_REFERENCE_TOLERANCE:
            raise _error(path, f"speed_kmh integrated over {t[i1] - t[i0]:.4g} s gives "
                               f"{as_kmh:.4g} m as km/h and {3.6 * as_kmh:.4g} m as m/s; {what} "
                               f"gives {length:.4g} m: neither within "
                               f"{100 * SPEED_REFERENCE_TOLERANCE:g} %; pass speed_units")
        notes.append(f"speed assumed in {'km/h' if unit == 'kmh' else 'm/s (x 3.6 to km/h)'}: "
                     f"integrated over {t[i1] - t[i0]:.4g} s it gives {ratios[unit] * length:.4g} m "
                     f"against {length:.4g} m from {what} (as "
                     f"{'m/s' if unit == 'kmh' else 'km/h'}: {ratios['mps' if unit == 'kmh' else 'kmh'] * length:.4g} m)")
        return unit
    if v_max > MAX_SPEED_MPS:
        notes.append(f"speed assumed in km/h: its maximum {v_max:.4g} exceeds {MAX_SPEED_MPS:g} "
                     f"({MAX_SPEED_MPS * 3.6:g} km/h as m/s); no distance column or GPS track to check")
        return "kmh"
    raise _error(path, f"cannot tell whether the speed column is in km/h or m/s: its maximum "
                       f"{v_max:.4g} does not exceed {MAX_SPEED_MPS:g} and there is no distance_m "
                       f"column or lat/lon track (>= {MIN_REFERENCE_M:g} m) to check it against; "
                       "pass speed_units='kmh' or 'mps'")


def _interpolate_fixes(path, t, lat, lon, notes: list):
    """lat/lon interpolated linearly in time between fixes (NaN outside); the fix indices."""
    if (lat is None) != (lon is None):
        raise _error(path, f"{'lat' if lon is None else 'lon'} without "
                           f"{'lon' if lon is None else 'lat'}: give both or neither")
    if lat is None:
        return None, None, None
    fix = np.isfinite(lat) & np.isfinite(lon)
    idx = np.flatnonzero(fix)
    if idx.size == 0:
        notes.append("lat/lon: no row has a fix; kept as NaN")
        return np.full(t.size, np.nan), np.full(t.size, np.nan), None
    for name, a, lim in (("lat", lat, 90.0), ("lon", lon, 180.0)):
        bad = np.abs(a[idx]) > lim
        if bad.any():
            raise _error(path, f"{name} {a[idx][bad][0]:g} is outside +-{lim:g} degrees "
                               f"(sample {int(idx[bad][0])})")
    out = []
    for a in (lat, lon):
        b = np.full(t.size, np.nan)
        inside = slice(idx[0], idx[-1] + 1)
        b[inside] = np.interp(t[inside], t[idx], a[idx])
        out.append(b)
    gaps = np.diff(t[idx]) if idx.size > 1 else np.array([0.0])
    notes.append(f"lat/lon: {idx.size} fixes (median {np.median(gaps):.3g} s apart, longest gap "
                 f"{gaps.max():.3g} s), interpolated linearly in time between them; "
                 f"{idx[0] + t.size - 1 - idx[-1]} row(s) before the first / after the last fix "
                 "left NaN")
    return out[0], out[1], (idx, lat, lon)


def read_logger(path, mapping=None, *, accel_units: str = "auto", speed_units: str = "auto",
                gravity: str = "auto") -> LoggerRecord:
    """Read a logger file as it comes (CSV or netCDF) and normalise it.

    One function because one pass over a logger file's columns, deciding units and gaps from
    the data; each message names the line.

    Parameters
    ----------
    path : path-like
        The logger file.
    mapping : dict, optional
        ``{roadpipe name: file column}`` for names of :data:`NAMES`; unmapped names are looked
        up under their own name.
    accel_units : {"auto", "g", "mps2"}
        Unit of the accelerometer channels; "auto" decides (module docstring).
    speed_units : {"auto", "kmh", "mps"}
        Unit of the speed column; "auto" decides.
    gravity : {"auto", "remove", "keep"}
        "auto" subtracts the record mean of a channel at the gravity level (7.8-11.8 m/s^2),
        leaves a channel with |mean| < 1 m/s^2, refuses other levels.

    Returns
    -------
    LoggerRecord

    Raises
    ------
    roadpipe.io.InputError
        One line naming the file and the problem: missing file or mapped column, non-numeric
        or non-finite cells, time not strictly increasing, a GPS speed gap longer than
        :data:`roadpipe.reconstruction.readers.MAX_SPEED_GAP_S`, negative speed, ambiguous units or
        gravity level (unless forced), lat/lon out of range.
    """
    for arg, value, choices in (("accel_units", accel_units, ACCEL_UNIT_CHOICES),
                                ("speed_units", speed_units, SPEED_UNIT_CHOICES),
                                ("gravity", gravity, GRAVITY_CHOICES)):
        if value not in choices:
            raise InputError(f"read_logger: {arg} must be one of {', '.join(choices)}, got {value!r}")
    mapping = _check_mapping(mapping)
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file")
    engine = _is_netcdf(path)
    if engine:
        values, used, declared, where, found = _read_netcdf(path, mapping, engine)
        fmt = "netCDF4/HDF5" if engine == "h5netcdf" else "netCDF3"
    else:
        values, used, declared, where, found = _read_csv(path, mapping)
        fmt = "CSV"
    accel = [n for n in ACCEL_NAMES if n in used]
    missing = []
    if "time_s" not in used:
        missing.append("time_s")
    if not accel:
        missing.append(f"an acceleration ({' or '.join(ACCEL_NAMES)})")
    if "speed_kmh" not in used and "distance_m" not in used:
        missing.append("speed_kmh or distance_m")
    if missing:
        raise _error(path, f"no column for {', '.join(missing)} (map it: mapping="
                           f"{{roadpipe name: file column}}); found {', '.join(found) or 'none'}")
    notes: list[str] = []
    t = values["time_s"]
    if t.size < 2:
        raise _error(path, f"only {t.size} sample(s)")
    steps = np.diff(t)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0)) + 1
        raise _error(path, f"time column {used['time_s']!r} does not increase strictly "
                           f"({where(k)}: {t[k]:.9g} after {t[k - 1]:.9g})")
    dt = float(np.median(steps))
    rate = 1.0 / dt
    rate_note = (f"IMU sampled at {rate:.4g} Hz (1 / median step of time_s; steps "
                 f"{steps.min():.4g}-{steps.max():.4g} s)")
    if not RATE_RANGE_HZ[0] <= rate <= RATE_RANGE_HZ[1]:
        message = (f"{path}: IMU rate {rate:.4g} Hz is outside {RATE_RANGE_HZ[0]:g}-"
                   f"{RATE_RANGE_HZ[1]:g} Hz; read anyway")
        warnings.warn(message, LoggerWarning, stacklevel=2)
        rate_note += f"; outside {RATE_RANGE_HZ[0]:g}-{RATE_RANGE_HZ[1]:g} Hz (warning)"
    notes.append(rate_note)

    # accelerations: unit, then gravity
    a_unit = _accel_units(path, {n: values[n] for n in accel}, declared, accel_units, notes)
    factor = STANDARD_GRAVITY if a_unit == "g" else 1.0
    channels, gravity_done = {}, {}
    for n in accel:
        channels[n], gravity_done[n] = _remove_gravity(path, n, values[n] * factor, gravity, notes)

    # position track and speed
    lat, lon, fixes = _interpolate_fixes(path, t, values.get("lat"), values.get("lon"), notes)
    distance = values.get("distance_m")
    if distance is not None and (np.diff(distance) < 0).any():
        k = int(np.argmax(np.diff(distance) < 0)) + 1
        raise _error(path, f"distance column {used['distance_m']!r} decreases ({where(k)})")
    s_unit = None
    if "speed_kmh" in used:
        v_raw = values["speed_kmh"]
        if not np.isfinite(v_raw).any():
            raise _error(path, f"speed column {used['speed_kmh']!r} has no value on any row")
        neg = np.isfinite(v_raw) & (v_raw < 0)
        if neg.any():
            k = int(np.argmax(neg))
            raise _error(path, f"speed column {used['speed_kmh']!r} is negative ({where(k)}: "
                               f"{v_raw[k]:g}); a stop is 0")
        try:
            filled, gap_note = fill_speed_gaps(path, t, v_raw)
        except InputError as exc:  # name the file's column too
            raise InputError(str(exc).replace(
                "speed_kmh has", f"speed_kmh (column {used['speed_kmh']!r}) has", 1)) from None
        s_unit = _speed_units(path, t, filled, float(np.nanmax(v_raw)),
                              declared.get("speed_kmh"), speed_units, distance, fixes, notes)
        speed = filled * (3.6 if s_unit == "mps" else 1.0)
        if gap_note:
            notes.append("GPS speed: " + gap_note.replace("speed_kmh given", "given"))
        if (speed == 0).any():
            notes.append(f"the vehicle stands still (speed 0) on {int((speed == 0).sum())} row(s)")
    else:
        speed = 3.6 * np.gradient(distance, t)
        speed = np.maximum(speed, 0.0)
        notes.append("no speed column: speed_kmh is the gradient of distance_m over time_s")
    if distance is not None:
        x = distance
        notes.append(f"distance_m from the file's column {used['distance_m']!r}")
        distance_from = f"column {used['distance_m']!r}"
    else:
        try:
            x = sampling.distance_from_speed(t, speed)
        except ValueError as exc:
            raise _error(path, f"distance from speed: {exc}") from None
        notes.append(f"distance_m integrated from the speed over time (trapezoidal, "
                     f"{x[-1] - x[0]:.6g} m in total)")
        distance_from = "integral of speed_kmh over time_s (sampling.distance_from_speed)"
    source = {"file": str(path), "sha256": _sha256(path), "format": fmt, "mapping": used,
              "rate_hz": rate, "accel_units": a_unit, "speed_units": s_unit,
              "gravity": gravity_done, "distance_from": distance_from}
    return LoggerRecord(np.asarray(t, dtype=float), np.asarray(speed, dtype=float), channels,
                        lat, lon, np.asarray(x, dtype=float), notes, source)

