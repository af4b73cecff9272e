"""Profile file formats of the pavement and vehicle-dynamics tool chains: ERD and OpenCRG.

* **ERD** (UMTRI's "Engineering Research Division" file, read and written by RoadRuf, ProVAL
  and most profilers): a text header and the numbers. roadpipe reads and writes the text
  form, in which header and data share one file:

  - line 1 starts with ``ERDFILEV`` (roadpipe writes ``ERDFILEV2.00``);
  - line 2 describes the data, comma-separated; roadpipe reads field 1 (NCHAN, the number
    of channels = wheel tracks), field 2 (NSAMPLE, samples per channel) and field 6 (DT, the
    sample spacing in XUNITS). It writes fields 3-5 and 7 as the LTPP text ERD files have
    them (``-1, 1, 5, ..., -1``) and does not interpret them when reading;
  - keyword lines: the keyword in columns 1-8, its value after. roadpipe uses ``TITLE``,
    ``SHORTNAM`` (one label per channel), ``XUNITS`` (units of DT) and ``UNITSNAM`` (units
    of each channel; ``YUNITS``, one unit for all channels, is accepted too). Lengths in
    m, cm, mm, km, ft/feet, in/inches, mils and miles are converted to metres and the
    conversion is recorded. ``XSTART`` (distance of the first sample, in XUNITS) is
    roadpipe's own keyword; without it the first sample is at 0. Other keywords are kept
    verbatim in the attributes and otherwise ignored;
  - a line ``END`` closes the header (a header without it is refused);
  - the data: NCHAN x NSAMPLE numbers, sample by sample (one row per sample with NCHAN
    columns, or the same numbers wrapped over several rows; whitespace or commas
    separate them). A count that differs from the header's is refused.

  The binary form (the header in the ``.erd`` file, the numbers in a ``.bin`` companion) is
  **not** supported: the public description available here gives no byte layout to test a
  reader against. A header followed by no numbers but with a ``.bin`` beside it is refused
  with that reason.

  The writer puts distances in metres and elevations in metres with Python's shortest
  round-trip float text, so write -> read -> write reproduces the file byte for byte
  (``digits=9``, which the reconstruction's profile.erd uses, writes profile.csv's 9
  significant digits instead).

* **OpenCRG** (ASAM; ``.crg``, a road surface on a curved regular grid along a reference
  line): read with the pyopencrg library (Apache-2.0, pure Python); a longitudinal profile
  is the long section at a lateral offset ``v`` [m] from the reference line (positive to the
  left, OpenCRG's convention). A file whose header defines no reference line (no
  ``REFERENCE_LINE_INCREMENT`` in ``$ROAD_CRG``, no ``U:`` channel) is refused: pyopencrg
  would silently take a 0.01 m increment.

Every reader raises :class:`roadpipe.io.InputError` with one line naming the file and the
problem.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from roadpipe.io import (InputError, atomic_path, profile_dataset, provenance_attrs,
                         read_csv_columns, read_netcdf, uniform_spacing, write_csv_columns,
                         write_netcdf)

#: Length units recognised in headers -> metres per unit.
LENGTH_UNITS: dict[str, float] = {
    "m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0,
    "mm": 1e-3, "millimeter": 1e-3, "millimeters": 1e-3, "millimetre": 1e-3,
    "millimetres": 1e-3,
    "cm": 1e-2, "km": 1e3,
    "ft": 0.3048, "feet": 0.3048, "foot": 0.3048,
    "in": 0.0254, "inch": 0.0254, "inches": 0.0254,
    "mil": 2.54e-5, "mils": 2.54e-5,
    "mi": 1609.344, "mile": 1609.344, "miles": 1609.344,
}

ERD_MAGIC = "ERDFILEV2.00"
#: the extensions dispatched here
SUFFIXES = (".erd", ".crg")


def _input_error(msg: str):

    return InputError(msg)


def length_factor(unit: str, path, what: str) -> float:
    """Metres per ``unit``; :class:`InputError` naming ``path`` and ``what`` if unknown."""
    key = unit.strip().strip("()[]").strip().lower()
    if key not in LENGTH_UNITS:
        known = "m, mm, cm, km, ft, in, mils, mi"
        raise _input_error(f"{path}: {what} units {unit.strip()!r} not recognised (known: {known})")
    return LENGTH_UNITS[key]


@dataclass
class TrackProfile:
    """Profiles along one or more wheel tracks on a common uniform stationing [m]."""

    distance_m: np.ndarray
    tracks: list                    # elevation [m] per track, each like distance_m
    labels: list
    attrs: dict = field(default_factory=dict)

    def select(self, track=None) -> tuple[np.ndarray, str]:
        """The elevation of one track: ``None`` -> the first, an int from 1, or a label."""
        if track is None or (isinstance(track, str) and track.strip() == ""):
            return self.tracks[0], self.labels[0]
        text = str(track).strip()
        if text in self.labels:
            i = self.labels.index(text)
            return self.tracks[i], self.labels[i]
        try:
            i = int(text)
        except ValueError:
            i = None
        if i is not None and 1 <= i <= len(self.tracks):
            return self.tracks[i - 1], self.labels[i - 1]
        src = self.attrs.get("source", "profile")
        raise _input_error(f"{src}: no track {text!r}; it has {len(self.tracks)} "
                           f"({', '.join(self.labels)}); give 1..{len(self.tracks)} or a label")


# --------------------------------------------------------------------------- ERD
def _erd_keywords(lines: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for line in lines:
        if not line.strip():
            continue
        key, value = line[:8].strip().upper(), line[8:].rstrip()
        if key:
            out.setdefault(key, value)   # the first occurrence counts
    return out


def read_erd(path) -> TrackProfile:
    """Read a text ERD file: every channel a wheel-track profile, in metres.

    One function because the ERD header and data blocks are parsed in one pass that names the
    line of any error.
    """
    path = Path(path)
    if not path.is_file():
        raise _input_error(f"{path}: no such file")
    text = path.read_text(encoding="latin-1")
    lines = text.splitlines()
    if not lines or not lines[0].strip().upper().startswith("ERDFILEV"):
        first = lines[0].strip()[:20] if lines else ""
        raise _input_error(f"{path}: not an ERD file (line 1 is {first!r}, expected {ERD_MAGIC})")
    if len(lines) < 2:
        raise _input_error(f"{path}: ERD header has no second (format) line")
    fields = [f.strip() for f in lines[1].split(",")]
    try:
        nchan, nsample = int(fields[0]), int(fields[1])
        dt = float(fields[5])
    except (IndexError, ValueError):
        raise _input_error(f"{path}: ERD line 2 must be 'NCHAN, NSAMPLE, ..., DT, ...' "
                           f"(7 comma-separated values), got {lines[1].strip()!r}") from None
    if nchan < 1 or nsample < 1:
        raise _input_error(f"{path}: ERD line 2 gives NCHAN = {nchan}, NSAMPLE = {nsample}; "
                           "both must be >= 1")
    if not (math.isfinite(dt) and dt > 0):
        raise _input_error(f"{path}: ERD line 2 gives spacing DT = {fields[5]}; must be > 0")
    end = next((i for i in range(2, len(lines)) if lines[i].strip().upper() == "END"), None)
    if end is None:
        raise _input_error(f"{path}: ERD header has no END line (the header must end with "
                           "a line 'END' before the data)")
    kw = _erd_keywords(lines[2:end])
    if "XUNITS" not in kw or not kw["XUNITS"].strip():
        raise _input_error(f"{path}: ERD header has no XUNITS line: the units of the spacing "
                           "DT are unknown")
    fx = length_factor(kw["XUNITS"], path, "XUNITS (distance)")
    if "UNITSNAM" in kw and kw["UNITSNAM"].split():
        yunits = kw["UNITSNAM"].split()
        if len(yunits) == 1:
            yunits = yunits * nchan
        if len(yunits) != nchan:
            raise _input_error(f"{path}: UNITSNAM names {len(yunits)} units for "
                               f"{nchan} channel(s)")
    elif "YUNITS" in kw and kw["YUNITS"].split():
        yunits = [kw["YUNITS"].split()[0]] * nchan
    else:
        raise _input_error(f"{path}: ERD header has no UNITSNAM (or YUNITS) line: the units "
                           "of the elevations are unknown")
    fy = [length_factor(u, path, f"UNITSNAM (channel {i + 1})") for i, u in enumerate(yunits)]
    labels = kw.get("SHORTNAM", "").split()
    if len(labels) != nchan:
        labels = [f"ch{i + 1}" for i in range(nchan)]
    data_lines = lines[end + 1:]
    tokens: list[str] = []
    token_line: list[int] = []        # the file line (1-based) of each number
    rows_len = set()
    for k, line in enumerate(data_lines):
        parts = [p for p in re.split(r"[\s,]+", line.strip()) if p]
        if parts:
            rows_len.add(len(parts))
            tokens.extend(parts)
            token_line.extend([end + 2 + k] * len(parts))
    if not tokens:
        bin_path = path.with_name(path.name + ".bin")
        alt = path.with_suffix(".bin")
        if bin_path.exists() or alt.exists():
            raise _input_error(f"{path}: ERD data are in a binary .bin companion, which "
                               "roadpipe does not read (text ERD only)")
        raise _input_error(f"{path}: ERD file has a header but no data after END")
    expected = nchan * nsample
    if len(tokens) != expected:
        rows = len(tokens) / nchan
        raise _input_error(
            f"{path}: header says NSAMPLE = {nsample} samples x NCHAN = {nchan} channel(s) "
            f"= {expected} numbers, the data after END have {len(tokens)} "
            f"({rows:g} samples)")
    values = np.empty(expected)
    for i, tok in enumerate(tokens):
        try:
            values[i] = float(tok)
        except ValueError:
            raise _input_error(f"{path}: line {token_line[i]}: {tok!r} is not a number") from None
    if not np.all(np.isfinite(values)):
        raise _input_error(f"{path}: ERD data have NaN/inf values")
    block = values.reshape(nsample, nchan)
    x0 = 0.0
    if "XSTART" in kw:
        try:
            x0 = float(kw["XSTART"].split()[0])
        except (IndexError, ValueError):
            raise _input_error(f"{path}: XSTART {kw['XSTART'].strip()!r} is not a number") from None
    distance = (x0 + dt * np.arange(nsample)) * fx
    tracks = [block[:, j] * fy[j] for j in range(nchan)]
    layout = ("one row per sample" if rows_len == {nchan}
              else "free format (samples wrapped over rows)")
    conv = [f"distance {kw['XUNITS'].strip()} x {fx:g} -> m"] if fx != 1.0 else []
    conv += sorted({f"elevation {u} x {f:g} -> m" for u, f in zip(yunits, fy) if f != 1.0})
    conv = conv or ["none (metres)"]
    attrs = {
        "source": str(path), "source_format": "ERD (text)",
        "erd_title": kw.get("TITLE", "").strip(),
        "erd_layout": layout,
        "erd_nchan": nchan, "erd_nsample": nsample, "erd_dt": dt,
        "erd_xunits": kw["XUNITS"].strip(), "erd_units": " ".join(yunits),
        "units_conversion": "; ".join(conv),
        "erd_keywords": "; ".join(f"{k}={v.strip()}" for k, v in kw.items()),
        "tracks": " ".join(labels),
    }
    return TrackProfile(distance, tracks, labels, attrs)


def _clean_spacing(distance_m) -> tuple[float, float]:
    """(x0, dx) of a uniform stationing, rounded to 12 significant digits (idempotent)."""

    x = np.asarray(distance_m, dtype=float)
    dx = float(f"{uniform_spacing(x):.12g}")
    x0 = float(f"{float(x[0]):.12g}")
    return x0, dx


def format_erd(distance_m, tracks, labels=None, title: str = "", digits: int | None = None) -> str:
    """The text of an ERD file (metres) for profiles ``tracks`` on ``distance_m``.

    ``digits``: None writes each elevation as its shortest round-trip number (``repr``:
    :func:`read_erd` gives the array back exactly); an integer writes ``%.<digits>g``
    (``digits=9`` is profile.csv's precision, about 3x faster to format, which matters when a
    survey writes one ERD per drive).
    """
    tracks = [np.asarray(t, dtype=float) for t in tracks]
    n = len(np.asarray(distance_m))
    if not tracks or any(t.shape != (n,) for t in tracks):
        raise ValueError("every track must have one elevation per distance")
    if any(not np.all(np.isfinite(t)) for t in tracks):
        raise ValueError("an ERD profile cannot hold NaN/inf elevations")
    x0, dx = _clean_spacing(distance_m)
    nchan = len(tracks)
    labels = [re.sub(r"\s+", "_", str(s)) or f"ch{i + 1}"
              for i, s in enumerate(labels or [f"ch{i + 1}" for i in range(nchan)])]
    title = " ".join(str(title or "roadpipe profile").split())
    head = [
        ERD_MAGIC,
        f"{nchan:7d},{n:7d},{-1:7d},{1:7d},{5:7d},{dx!r:>13},{-1:7d},",
        f"{'TITLE':<8}{title}",
        f"{'SHORTNAM':<8}" + "".join(f"{s:<7} " for s in labels).rstrip(),
        f"{'UNITSNAM':<8}" + "".join(f"{'m':<7} " for _ in labels).rstrip(),
        f"{'XUNITS':<8}m",
        f"{'XSTART':<8}{x0!r}",
        "END",
    ]
    if digits is None:   # shortest round-trip numbers
        body = "\n".join(map(" ".join, zip(*(map(repr, t.tolist()) for t in tracks)))) + "\n"
    else:
        digits = int(digits)
        if not 1 <= digits <= 17:
            raise ValueError(f"digits must be 1-17 (or None), got {digits}")
        data = np.column_stack(tracks)
        row = " ".join([f"%.{digits}g"] * nchan) + "\n"
        body = "".join((row * part.shape[0]) % tuple(part.ravel().tolist())
                       for part in (data[k:k + 8192] for k in range(0, n, 8192)))
    return "\n".join(head) + "\n" + body


def write_erd(path, distance_m, tracks, labels=None, title: str = "",
              digits: int | None = None) -> Path:
    """Write :func:`format_erd` to ``path`` atomically."""

    text = format_erd(distance_m, tracks, labels, title, digits)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="ascii")
    return Path(path)


# --------------------------------------------------------------------------- OpenCRG
def _crg_has_reference_line(text: str) -> bool:
    """True if the header defines the reference line's increment (``$ROAD_CRG`` or ``U:``)."""
    block = None
    for raw in text.splitlines():
        line = raw.split("!", 1)[0].rstrip() if not raw.startswith("*") else ""
        s = line.strip()
        if s.startswith("$$$$"):
            break
        if s.startswith("$"):
            block = s[1:].strip().upper()
            continue
        if block == "ROAD_CRG" and s.upper().replace(" ", "").startswith("REFERENCE_LINE_INCREMENT="):
            return True
        if block == "KD_DEFINITION" and s.upper().startswith("U:"):
            return True
    return False


def read_crg(path, offset_m: float = 0.0) -> TrackProfile:
    """The long section of an OpenCRG surface at lateral offset ``offset_m`` [m] (+ left)."""
    path = Path(path)
    if not path.is_file():
        raise _input_error(f"{path}: no such file")
    head = path.read_bytes()[:200_000].decode("latin-1")
    if not _crg_has_reference_line(head):
        raise _input_error(f"{path}: OpenCRG file has no reference line (no "
                           "REFERENCE_LINE_INCREMENT in $ROAD_CRG and no U: channel in "
                           "$KD_Definition)")
    try:
        import pyopencrg
    except ImportError:  # pragma: no cover - a dependency of roadpipe
        raise _input_error(f"{path}: reading .crg needs the pyopencrg package "
                           "(pip install pyopencrg)") from None
    try:
        road = pyopencrg.read(os.fspath(path))
    except Exception as exc:  # noqa: BLE001 - any library failure is bad input here
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else exc.__class__.__name__
        raise _input_error(f"{path}: not a readable OpenCRG file ({msg})") from None
    v = float(offset_m)
    if not (math.isfinite(v) and road.v_min - 1e-9 <= v <= road.v_max + 1e-9):
        raise _input_error(f"{path}: lateral offset {offset_m:g} m is outside the surface "
                           f"(v from {road.v_min:g} to {road.v_max:g} m)")
    u, z = road.long_section(v=v)
    u, z = np.asarray(u, dtype=float), np.asarray(z, dtype=float)
    if not np.all(np.isfinite(z)):
        bad = int((~np.isfinite(z)).sum())
        raise _input_error(f"{path}: the long section at v = {v:g} m has {bad} missing "
                           "(NaN) value(s)")
    label = f"v={v:g}m"
    attrs = {"source": str(path), "source_format": f"OpenCRG ({road.format if hasattr(road, 'format') else 'crg'})",
             "crg_lateral_offset_m": v, "crg_u_inc_m": float(road.u_inc),
             "crg_v_range_m": f"{road.v_min:g} {road.v_max:g}",
             "units_conversion": "none (OpenCRG is in metres)", "tracks": label,
             "crg_reader": f"pyopencrg {getattr(pyopencrg, '__version__', '')}".strip()}
    return TrackProfile(u, [z], [label], attrs)


# --------------------------------------------------------------------------- irregular
def resample_uniform(distance_m, elevation_m) -> tuple[np.ndarray, np.ndarray, str]:
    """Linear interpolation of an irregularly stationed profile onto a uniform grid.

    The grid keeps the number of samples and both end stations: ``N`` samples from the first
    to the last station at the mean spacing ``(x[-1] - x[0]) / (N - 1)`` (the median spacing
    of jittered stations drifts from the nominal one, which would shift fixed-length
    segments). Stations must increase strictly (``ValueError`` otherwise).
    Returns ``(x, z, note)``.
    """
    x = np.asarray(distance_m, dtype=float)
    z = np.asarray(elevation_m, dtype=float)
    steps = np.diff(x)
    if (steps <= 0).any():
        raise ValueError("stations do not increase strictly")
    n = x.size
    dx = float((x[-1] - x[0]) / (n - 1))
    grid = x[0] + dx * np.arange(n)
    grid[-1] = x[-1]
    zi = np.interp(grid, x, z)
    note = (f"irregular stationing ({n} stations, spacing {steps.min():.4g}-"
            f"{steps.max():.4g} m) resampled by linear interpolation to {n} uniform samples "
            f"at the mean spacing {dx:.6g} m")
    return grid, zi, note


def read_profile(path: str | os.PathLike, *, track=None, offset_m: float = 0.0,
                 allow_irregular: bool = False) -> xr.Dataset:
    """Read a road profile from ``.nc``, ``.csv`` (``distance_m,elevation_m``), ``.erd`` or ``.crg``.

    ``.erd`` and ``.crg`` go through :mod:`roadpipe.physics.formats`: ``track`` picks the ERD channel
    (wheel track; 1-based number or SHORTNAM label, default the first) and ``offset_m`` the
    lateral position of the OpenCRG long section [m, + left of the reference line]. With
    several ERD channels every channel is also a variable named by its SHORTNAM label
    (``ch1``, ``ch2``, ... without labels), so ``roadpipe iri --right LABEL`` finds it.

    The profile must be finite and strictly increasing in distance (duplicate or
    decreasing stations are refused). It must be uniformly spaced unless
    ``allow_irregular``: then irregular stationing is resampled by linear interpolation
    to the mean spacing (:func:`roadpipe.physics.formats.resample_uniform`) and the attribute
    ``resampling`` says so.
    """
    path = Path(path)
    tracks = None
    if path.suffix.lower() in SUFFIXES:
        reader = read_erd if path.suffix.lower() == ".erd" else (
            lambda p: read_crg(p, offset_m=offset_m))
        tp = reader(path)
        distance = tp.distance_m
        elevation, label = tp.select(track)
        attrs = provenance_attrs("road_profile", source=str(path))
        attrs.update({k: v for k, v in tp.attrs.items() if k != "source"})
        attrs["track"] = label
        if len(tp.tracks) > 1:
            tracks = (tp.labels, np.vstack(tp.tracks))
    elif path.suffix == ".nc":
        ds = read_netcdf(path)
        if "elevation_m" not in ds:
            raise InputError(f"{path}: no variable elevation_m")
        distance, elevation = ds["distance_m"].values, ds["elevation_m"].values
        if not np.all(np.isfinite(elevation)):
            raise InputError(f"{path}: elevation_m has NaN/inf values")
        if (np.diff(distance) <= 0).any():
            raise InputError(f"{path}: distance_m does not increase strictly")
        attrs = dict(ds.attrs)
    else:
        cols = read_csv_columns(path, ["distance_m", "elevation_m"], position="distance_m")
        distance, elevation = cols["distance_m"], cols["elevation_m"]
        attrs = provenance_attrs("road_profile", source=str(path))
    if distance.size < 8:
        raise InputError(f"{path}: only {distance.size} samples; a profile needs at least 8")
    try:
        uniform_spacing(distance)
    except ValueError as exc:
        if not allow_irregular:
            raise InputError(f"{path}: {exc}") from None
        distance, elevation, note = resample_uniform(distance, elevation)
        attrs["resampling"] = note
    ds = profile_dataset(distance, elevation, attrs)
    if tracks is not None:          # every ERD channel also as a variable named by its label
        labels, block = tracks
        for label, z in zip(labels, block):
            if label not in ds.variables:
                ds[label] = ("distance_m", np.asarray(z, dtype=float),
                             {"units": "m", "long_name": f"road profile elevation, track {label}"})
    return ds


def write_profile(ds: xr.Dataset, path: str | os.PathLike, variable: str = "elevation_m") -> Path:
    """Write a profile dataset as ``.nc`` (everything), ``.csv`` (``distance_m,elevation_m``)
    or ``.erd`` (text ERD, one channel, metres: :func:`roadpipe.physics.formats.write_erd`)."""
    path = Path(path)
    if path.suffix.lower() == ".erd":
        title = f"roadpipe {ds.attrs.get('kind', 'profile')} ({variable})"
        return write_erd(path, ds["distance_m"].values, [ds[variable].values],
                                 labels=[variable.removesuffix("_m")], title=title)
    if path.suffix == ".nc":
        return write_netcdf(ds, path)
    if path.suffix == ".csv":
        return write_csv_columns(
            path, {"distance_m": ds["distance_m"].values, "elevation_m": ds[variable].values}
        )
    raise InputError(f"{path}: unknown output format {path.suffix!r}; use .nc, .csv or .erd")
