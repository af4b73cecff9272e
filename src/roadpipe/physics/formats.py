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

* **netCDF** and **CSV** (:func:`read_profile`): the elevation and distance of a netCDF file
  are found by their role when they are not named ``elevation_m`` / ``distance_m`` (the one
  1-D data variable with a length unit, on its dimension's coordinate), and their ``units``
  attributes are honoured. A CSV's columns are ``distance_m`` and ``elevation_m`` (metres by
  their names) unless the caller maps others (a profilometer's ``Station_ft``, ``Elev (in)``,
  :func:`read_csv_profile`): a mapped column's unit is the caller's statement, else the one
  its name carries, else refused (the data cannot tell metres from feet or inches).

Every reader raises :class:`roadpipe.io.InputError` with one line naming the file and the
problem. The checks a profile must pass before an IRI or an ISO 8608 class is computed from
it (:func:`check_profile_length`, :func:`check_elevation_scale`) are here too, with their
limits as module constants.
"""

from __future__ import annotations

import inspect
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from roadpipe.io import (InputError, atomic_path, profile_dataset, provenance_attrs,
                         read_netcdf, read_table, uniform_spacing,
                         write_csv_columns, write_netcdf)
from roadpipe.physics import assess
from roadpipe.physics.road import ISO_N0_CPM, gd_n0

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


def write_profile_erd(path, distance_m, elevation_m, title: str = "") -> dict:
    """A reconstructed profile as text ERD (one channel ``elevation_est``, metres, 9
    significant digits, :func:`write_erd`). ERD has no missing value: a profile with masked
    (NaN) stations is written over its longest unmasked run (the rest stays in profile.csv),
    and the title says which span. Returns ``{"span_m": [first, last], "whole": bool}``."""
    x, z = np.asarray(distance_m, float), np.asarray(elevation_m, float)
    runs = assess.finite_runs(z, 2)
    if not runs:
        raise ValueError("an ERD profile needs at least two unmasked stations")
    whole = len(runs) == 1 and runs[0] == slice(0, z.size)
    run = max(runs, key=lambda r: r.stop - r.start)
    if not whole:
        title = (f"{title} | longest unmasked run {x[run.start]:.6g}-{x[run.stop - 1]:.6g} m "
                 "(masked stretches: see profile.csv)")
    write_erd(path, x[run], [z[run]], labels=["elevation_est"], title=title, digits=9)
    return {"span_m": [float(x[run.start]), float(x[run.stop - 1])], "whole": bool(whole)}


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


# --------------------------------------------------------------------------- limits of use
#: ASTM E1926's initialisation base [m]: the Golden Car starts from the profile's slope over
#: its first 11 m, so :func:`roadpipe.physics.assess.iri` needs nint(11 / dx) + 2 samples (the
#: 11 m base, one step of slope after it, and the first sample).
IRI_INIT_BASE_M = 11.0

#: Welch segment of the ISO 8608 classification [samples]: the default ``nperseg`` of
#: :func:`roadpipe.physics.assess.classify_profile` (the paper's 256 points: 64 m at 0.25 m).
CLASSIFY_NPERSEG = int(inspect.signature(assess.classify_profile).parameters["nperseg"].default)

#: Fewest full Welch segments (50 % overlap) the ISO 8608 classification accepts. A shorter
#: profile makes :func:`roadpipe.physics.assess.welch_psd` shrink the segment to the profile,
#: which moves its lowest line above the fit band's 0.05 cycles/m and leaves Gd(n0) at
#: n0 = 0.1 cycles/m extrapolated from short waves: a 5 m profile was "classified". Measured on
#: 40 class-C roads (random amplitudes) at dx = 0.25 m, the class was right for 65 % at 5 m, 72 %
#: at 64 m (1 segment), 100 % from 96 m (2 segments); at dx = 0.1 m 97 % at 48 m, 100 % from 64 m.
#: One segment is the floor (a shorter profile changes the method itself);
#: :data:`CLASSIFY_RELIABLE_WELCH_SEGMENTS` is where the estimate settles.
CLASSIFY_MIN_WELCH_SEGMENTS = 1

#: Welch segments from which the classification is reliable (see
#: :data:`CLASSIFY_MIN_WELCH_SEGMENTS`): 3 segments, 128 m at 0.25 m, where the measured bias of
#: Gd(n0) is a factor 0.81 (-0.21 in log, sd 0.11) and every class-C road was classed C; at one
#: segment (64 m) the bias was a factor 0.54, at two (96 m) 0.73. A profile between one and
#: three segments is classified with a note.
CLASSIFY_RELIABLE_WELCH_SEGMENTS = 3

#: Fewest wavelengths of n0 = 0.1 cycles/m (10 m) the classified profile must hold, whatever its
#: spacing: at a fine spacing 256 samples are only a few metres (6.4 m at 25 mm).
CLASSIFY_MIN_N0_WAVELENGTHS = 5

#: Largest plausible Gd(n0) of a profile in metres [m^3]: 4 x ISO 8608 class H's upper bound
#: (2 x 16e-6 x 4**7 = 0.524 m^3), i.e. the upper bound of one class beyond H. Class H is the
#: roughest class the standard names (about 0.3 m rms in 1-20 m waves at its upper bound);
#: the factor 4 leaves room for the estimate's scatter (measured on 20 class-H upper-bound
#: roads of 512 m: 0.96-1.14 x the bound, dx 0.25-0.025 m). Elevations in mm read as metres
#: are 1e6 times too large in Gd: a class-A lower-bound road then gives 8 m^3, 15 times H's
#: upper bound and 3.8 times this limit.
GD_N0_MAX_M3 = 4.0 * gd_n0("H", "upper")

#: Largest plausible IRI of a profile in metres [m/km]. Measured with roadpipe's own synthesis
#: (:func:`roadpipe.physics.road.synthesize_profile`, 512 m, 20 seeds) and IRI: a class-H
#: upper-bound road gives 379-398 m/km (deterministic amplitudes; dx 0.25 m band 0.01-2
#: cycles/m up to dx 0.025 m band 0.01-20 cycles/m), at most 410 m/km with random amplitudes;
#: the limit is that maximum x 1.2, rounded. A class-A lower-bound road in mm read as metres
#: gives 1491 m/km.
IRI_MAX_M_PER_KM = 500.0


def min_iri_samples(dx_m: float) -> int:
    """Fewest samples at spacing ``dx_m`` [m] the IRI accepts (:data:`IRI_INIT_BASE_M`).

    As :func:`roadpipe.physics.assess.iri` counts them: the 11 m base and the 250 mm slope base
    in whole samples (nearest, halves up), plus the first sample and one step of slope.
    """
    n11 = assess._samples_half_up(IRI_INIT_BASE_M, dx_m)
    base = max(1, assess._samples_half_up(0.25, dx_m))
    return max(n11, base) + 2


def min_classify_samples(dx_m: float, segments: int = CLASSIFY_MIN_WELCH_SEGMENTS,
                         nperseg: int = CLASSIFY_NPERSEG) -> int:
    """Fewest samples at spacing ``dx_m`` [m] for ``segments`` full Welch segments of
    ``nperseg`` samples at 50 % overlap, and :data:`CLASSIFY_MIN_N0_WAVELENGTHS` wavelengths
    of 10 m (n0 = 0.1 cycles/m)."""
    welch = nperseg + (segments - 1) * (nperseg - nperseg // 2)
    waves = math.ceil(CLASSIFY_MIN_N0_WAVELENGTHS / ISO_N0_CPM / dx_m * (1 - 1e-9))
    return max(welch, waves)


def check_profile_length(n_samples: int, dx_m: float, source, purpose: str) -> None:
    """Refuse a profile too short for ``purpose`` ("iri" or "classify").

    Parameters
    ----------
    n_samples : int
        Samples of the profile; its length is ``n_samples * dx_m`` [m] (each sample stands for
        dx of road, as the commands report it).
    dx_m : float
        Sample spacing [m].
    source : str or path
        The file, named in the message.
    purpose : {"iri", "classify"}

    Raises
    ------
    InputError
        One line naming the file, its length and the minimum at this spacing.
    """
    if purpose == "iri":
        need = min_iri_samples(dx_m)
        what = (f"IRI needs at least {need * dx_m:g} m at this spacing (ASTM E1926's "
                f"{IRI_INIT_BASE_M:g} m initialisation base and one step)")
    elif purpose == "classify":
        need = min_classify_samples(dx_m)
        what = (f"ISO 8608 classification needs at least {need * dx_m:g} m at this spacing "
                f"(a full {CLASSIFY_NPERSEG}-sample Welch segment and "
                f"{CLASSIFY_MIN_N0_WAVELENGTHS} wavelengths of 10 m)")
    else:
        raise ValueError(f"unknown purpose {purpose!r}: expected 'iri' or 'classify'")
    if n_samples < need:
        raise InputError(f"{source}: the profile is {n_samples * dx_m:g} m long ({n_samples} "
                         f"samples at {dx_m:g} m); {what}")


def classify_length_note(n_samples: int, dx_m: float) -> str | None:
    """A note when the profile is classifiable but shorter than
    :data:`CLASSIFY_RELIABLE_WELCH_SEGMENTS` Welch segments (None otherwise)."""
    need = min_classify_samples(dx_m, CLASSIFY_RELIABLE_WELCH_SEGMENTS)
    if n_samples >= need:
        return None
    return (f"{n_samples * dx_m:g} m is shorter than the {need * dx_m:g} m "
            f"({CLASSIFY_RELIABLE_WELCH_SEGMENTS} Welch segments) from which the class is "
            "reliable: Gd(n0) was measured biased low, by a factor 0.54 at one segment and "
            "0.73 at two (0.81 at three)")


def check_elevation_scale(elevation_m, dx_m: float, source, hint: str = "") -> dict:
    """Refuse elevations whose roughness no road in metres has (elevations in mm, say).

    Gd(n0) (:func:`roadpipe.physics.assess.classify_profile`) is compared with
    :data:`GD_N0_MAX_M3` when the profile is long enough to classify
    (:func:`min_classify_samples`), and the IRI with :data:`IRI_MAX_M_PER_KM` when it is long
    enough for an IRI (:func:`min_iri_samples`); a shorter profile is not checked.

    Parameters
    ----------
    elevation_m : array_like
        Elevation [m, as read], evenly spaced.
    dx_m : float
        Sample spacing [m].
    source : str or path
        The file, named in the message.
    hint : str
        Appended to the message (e.g. how to state the unit).

    Returns
    -------
    dict
        ``{"gd_n0_m3": float or None, "iri_m_per_km": float or None}``, what was measured.

    Raises
    ------
    InputError
        One line with the evidence: the value, the limit and how far above it.
    """
    out, why = _scale_verdict(elevation_m, dx_m)
    if why is not None:
        tail = f" {hint.strip()}" if hint.strip() else ""
        raise InputError(f"{source}: {why}: elevations in mm?{tail}")
    return out


def _scale_verdict(elevation_m, dx_m: float) -> tuple[dict, str | None]:
    """(what was measured, why no road in metres is this rough or None) of
    :func:`check_elevation_scale`; the reason quotes the rms about the linear trend."""
    z = np.asarray(elevation_m, dtype=float)
    out = {"gd_n0_m3": None, "iri_m_per_km": None}
    rms = f"; rms about the linear trend {detrended_rms(z):.4g} as read"
    if z.size >= min_classify_samples(dx_m):
        gd = assess.classify_profile(z, dx_m)["gd_n0_m3"]
        out["gd_n0_m3"] = gd
        h_upper = gd_n0("H", "upper")
        if gd > GD_N0_MAX_M3:
            return out, (f"Gd(n0) = {gd:.3g} m^3 is {gd / h_upper:.3g} times above ISO 8608 "
                         f"class H's upper bound ({h_upper:.3g} m^3; limit for a profile in "
                         f"metres {GD_N0_MAX_M3:.3g} m^3{rms})")
    if z.size >= min_iri_samples(dx_m):
        value = assess.iri(z, dx_m)
        out["iri_m_per_km"] = value
        if value > IRI_MAX_M_PER_KM:
            return out, (f"IRI = {value:.4g} m/km is {value / IRI_MAX_M_PER_KM:.3g} times the "
                         f"{IRI_MAX_M_PER_KM:g} m/km a profile in metres stays below (a class-H "
                         f"upper-bound road measures about 400 m/km{rms})")
    return out, None


def detrended_rms(elevation) -> float:
    """The rms of elevations about their least-squares line (the grade removed): the
    evidence a unit refusal quotes. NaN for fewer than 2 values."""
    z = np.asarray(elevation, dtype=float)
    if z.size < 2:
        return math.nan
    k = np.arange(z.size, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        fit = np.polyval(np.polyfit(k, z, 1), k)
        return float(np.sqrt(np.mean((z - fit) ** 2)))


# --------------------------------------------------------------------------- netCDF, units
#: Values of ``read_profile(elevation_units=...)`` besides a length unit: the file's own.
AUTO_UNITS = ("auto", "")


def _stated_factor(path, stated, declared: list[str] | None) -> float | None:
    """Metres per unit of the stated elevation unit (None: not stated, use the file's).

    ``declared`` is the file's own elevation unit(s) (None when it states none); a stated unit
    that contradicts them is refused.
    """
    if stated is None or str(stated).strip().lower() in AUTO_UNITS:
        return None
    factor = length_factor(str(stated), path, "stated elevation")
    if declared:
        bad = [u for u in declared if not math.isclose(length_factor(u, path, "elevation"),
                                                       factor)]
        if bad:
            raise InputError(f"{path}: the file gives its elevations in {bad[0]!r}; the stated "
                             f"elevation unit {str(stated).strip()!r} contradicts it (state "
                             "none, or fix the file)")
    return factor


def _units_of(var) -> str | None:
    """The ``units`` attribute of an xarray variable, stripped; None when absent or empty."""
    units = var.attrs.get("units")
    if units is None or not str(units).strip():
        return None
    return str(units).strip()


def _is_numeric(var) -> bool:
    return np.issubdtype(var.dtype, np.number) and not np.issubdtype(var.dtype, np.bool_)


def _is_length_unit(units: str | None) -> bool:
    return units is not None and units.strip("()[]").strip().lower() in LENGTH_UNITS


def _describe(ds, name) -> str:
    var = ds[name]
    dims = ", ".join(f"{d}: {n}" for d, n in var.sizes.items()) or "scalar"
    units = _units_of(var)
    return f"{name} ({dims}" + (f"; {units})" if units else ")")


def _elevation_variable(path, ds, track) -> str:
    """The elevation variable of a profile netCDF: ``track`` if given, else ``elevation_m``,
    else the one 1-D numeric data variable with a length unit (not ``distance_m``)."""
    if track is not None and str(track).strip():
        name = str(track).strip()
        if name not in ds.data_vars:
            raise InputError(f"{path}: no variable {name!r} to use as the elevation; data "
                             f"variables: {', '.join(_describe(ds, v) for v in ds.data_vars) or 'none'}")
        return name
    if "elevation_m" in ds.variables:
        return "elevation_m"
    numeric = [str(v) for v in ds.data_vars if v != "distance_m" and _is_numeric(ds[v])]
    lengths = [v for v in numeric if _is_length_unit(_units_of(ds[v]))]
    found = [v for v in lengths if ds[v].ndim == 1]
    if len(found) == 1:
        return found[0]
    if not found:
        if len(lengths) == 1:          # the one length variable, not 1-D: said by the caller
            return lengths[0]
        one_d = [v for v in numeric if ds[v].ndim == 1]
        if len(one_d) == 1:            # one 1-D variable without a length unit: say why not
            units = _units_of(ds[one_d[0]])
            if units is None:
                raise InputError(f"{path}: variable {one_d[0]!r} has no units attribute, so it "
                                 "is not taken as the elevation; give it units (m, mm, ...) "
                                 "or name it elevation_m")
            length_factor(units, path, f"variable {one_d[0]!r}")   # refuses the unknown unit
        listed = ", ".join(_describe(ds, v) for v in ds.data_vars) or "none"
        raise InputError(f"{path}: no elevation variable: no elevation_m and no 1-D numeric data "
                         f"variable with a length unit (units m, mm, ...); data variables: "
                         f"{listed}")
    raise InputError(f"{path}: {len(found)} variables could be the elevation "
                     f"({', '.join(_describe(ds, v) for v in found)}); name the one to use "
                     "elevation_m, or pick it as the track (roadpipe iri/classify --track NAME)")


def _netcdf_distance(path, ds, dim: str) -> tuple[np.ndarray, float, str]:
    """(values, metres per unit, name) of the distance along dimension ``dim``: its coordinate
    variable, else a ``distance_m`` variable on it. Units from the ``units`` attribute; without
    one only a name ending in ``_m`` is taken as metres."""
    if dim in ds.coords and ds[dim].dims == (dim,):
        name = dim
    elif "distance_m" in ds.variables and ds["distance_m"].dims == (dim,):
        name = "distance_m"
    else:
        raise InputError(f"{path}: dimension {dim!r} of the elevation has no coordinate "
                         "variable, so the distances are unknown (add a coordinate "
                         f"{dim!r} with units m, or a variable distance_m on it)")
    var = ds[name]
    if not _is_numeric(var):
        raise InputError(f"{path}: coordinate {name!r} holds {var.dtype} values, not distances "
                         "along the road")
    units = _units_of(var)
    if units is None:
        if not name.endswith("_m"):
            raise InputError(f"{path}: coordinate {name!r} has no units attribute; give it "
                             "units (m, mm, km, ft, ...) or name it distance_m")
        factor = 1.0
    elif _is_length_unit(units):
        factor = length_factor(units, path, f"coordinate {name!r}")
    else:
        raise InputError(f"{path}: coordinate {name!r} has units {units!r}, not a length: a "
                         "profile is elevation against distance along the road")
    return np.asarray(var.values, dtype=float), factor, name


def read_netcdf_profile(path, track=None, elevation_units=None) -> tuple[np.ndarray, np.ndarray, dict]:
    """Distance [m], elevation [m] and attributes of a profile netCDF, found by role.

    The elevation: ``track`` (a variable name) if given, else ``elevation_m``, else the one
    1-D numeric data variable with a length unit (several: refused, naming them). It must be
    1-D; its distances are its dimension's coordinate variable (or a ``distance_m`` variable
    on that dimension). ``units`` attributes are honoured (any length unit of
    :data:`LENGTH_UNITS`, converted to metres; an unknown unit is refused); an elevation
    without one is in metres, or in ``elevation_units`` when stated (a stated unit that
    contradicts the file's is refused).

    Returns
    -------
    distance_m, elevation_m : numpy.ndarray
        [m], the distance strictly increasing, both finite.
    attrs : dict
        The file's attributes; ``units_conversion`` says what was converted and
        ``source_variables`` which variables were read when not the standard names.
    """
    path = Path(path)
    ds = read_netcdf(path)
    name = _elevation_variable(path, ds, track)
    var = ds[name]
    if var.ndim != 1:
        dims = ", ".join(f"{d}: {n}" for d, n in var.sizes.items()) or "none"
        raise InputError(f"{path}: elevation variable {name!r} has {var.ndim} dimensions "
                         f"({dims}); a profile needs one, along the road (write one track "
                         "per variable)")
    if not _is_numeric(var):
        raise InputError(f"{path}: elevation variable {name!r} holds {var.dtype} values, "
                         "not numbers")
    units = _units_of(var)
    stated = _stated_factor(path, elevation_units, [units] if units else None)
    if stated is not None:
        fz, zunit, how = stated, str(elevation_units).strip(), " (stated)"
    elif units is not None:
        fz, zunit, how = length_factor(units, path, f"elevation variable {name!r}"), units, ""
    else:
        fz, zunit, how = 1.0, "m", ""
    elevation = np.asarray(var.values, dtype=float) * fz
    raw_x, fx, xname = _netcdf_distance(path, ds, var.dims[0])
    if not np.all(np.isfinite(elevation)):
        raise InputError(f"{path}: {name} has NaN/inf values")
    if not np.all(np.isfinite(raw_x)):
        raise InputError(f"{path}: {xname} has NaN/inf values")
    if (np.diff(raw_x) <= 0).any():
        raise InputError(f"{path}: {xname} does not increase strictly")
    distance = raw_x * fx
    attrs = dict(ds.attrs)
    _note_conversion(attrs, f"distance {_units_of(ds[xname])}", fx, "",
                     f"elevation {zunit}", fz, how)
    if (name, xname) != ("elevation_m", "distance_m"):
        attrs["source_variables"] = f"elevation {name!r} on distance {xname!r}"
    return distance, elevation, attrs


def _note_conversion(attrs: dict, x_what: str, fx: float, x_how: str, z_what: str, fz: float,
                     z_how: str) -> None:
    """``attrs["units_conversion"]``: each column scaled to metres (none: left unset)."""
    conv = [f"{what} x {f:g} -> m{how}" for what, f, how in
            ((x_what, fx, x_how), (z_what, fz, z_how)) if f != 1.0]
    if conv:
        attrs["units_conversion"] = "; ".join(conv)


# --------------------------------------------------------------------------- CSV profiles
#: roadpipe's names of a profile CSV's two columns (their names state metres).
PROFILE_COLUMNS = ("distance_m", "elevation_m")
#: Optional columns of a profile CSV: each station's WGS84 latitude and longitude [deg]
#: (:func:`read_profile_positions`; a known-road calibration starts its offset search from
#: them when the record has GPS fixes).
PROFILE_POSITION_COLUMNS = ("lat", "lon")
#: Units a profile CSV's distance column may be stated in (config ``profile.units.distance``,
#: ``roadpipe calibrate --profile-units distance=``).
PROFILE_DISTANCE_UNITS = ("m", "mm", "ft", "in", "km", "mi")
#: Units its elevation column may be stated in (``profile.units.elevation``).
PROFILE_ELEVATION_UNITS = ("m", "mm", "in", "ft")
#: How the generic messages name the statements (callers pass their own option names).
UNIT_OPTIONS = {"distance": "distance_units", "elevation": "elevation_units",
                "columns": "the column mapping"}
_NAME_UNIT = (re.compile(r"[(\[]\s*([A-Za-z]+)\s*[)\]]\s*$"), re.compile(r"[_\s]([A-Za-z]+)$"))


def unit_in_name(name: str) -> str | None:
    """The length unit a column's name states, lower case, or None: a ``_unit`` suffix
    (``distance_m``, ``Station_ft``, ``Elev_in``) or a unit in brackets (``Station (ft)``,
    ``z [mm]``), of :data:`LENGTH_UNITS`."""
    for pattern in _NAME_UNIT:
        m = pattern.search(str(name).strip())
        if m and m.group(1).lower() in LENGTH_UNITS:
            return m.group(1).lower()
    return None


def check_profile_columns(columns, option: str = UNIT_OPTIONS["columns"]) -> dict:
    """``{distance_m: column, elevation_m: column}`` of a mapping (None: roadpipe's own names;
    a role it does not give keeps its own name); an unknown role or an empty column name is
    an InputError naming ``option``."""
    columns = dict(columns or {})
    bad = [k for k in columns if k not in PROFILE_COLUMNS + PROFILE_POSITION_COLUMNS]
    if bad:
        raise InputError(f"{option}: unknown profile column role(s) {', '.join(map(repr, bad))}; "
                         f"known: {', '.join(PROFILE_COLUMNS + PROFILE_POSITION_COLUMNS)}")
    empty = [k for k, v in columns.items() if not isinstance(v, str) or not v.strip()]
    if empty:
        raise InputError(f"{option}: the column for {', '.join(empty)} must be a non-empty string")
    return {role: str(columns.get(role, role)).strip() for role in PROFILE_COLUMNS}


def _stated_unit(unit, choices, what: str) -> str | None:
    """A stated unit's key of :data:`LENGTH_UNITS` (None: auto); ``choices`` are the ones the
    message offers."""
    if unit is None or str(unit).strip().lower() in AUTO_UNITS:
        return None
    key = str(unit).strip().strip("()[]").strip().lower()
    if key not in LENGTH_UNITS:
        raise InputError(f"{what} must be one of auto, {', '.join(choices)}; got {unit!r}")
    return key


def _column_unit(path, role: str, col: str, stated: str | None, options: dict):
    """(metres per unit, unit, how) of one profile column: the caller's statement (a mapped
    column's name stating another unit is refused; roadpipe's own ``distance_m`` /
    ``elevation_m`` yield to it, as they always have), else its name's unit, else (None,
    None, None)."""
    named = unit_in_name(col)
    if stated is not None:
        factor = LENGTH_UNITS[stated]
        if named is not None and col not in PROFILE_COLUMNS and not math.isclose(
                LENGTH_UNITS[named], factor):
            raise InputError(f"{path}: {role} column {col!r} is in {named} by its name; the stated "
                             f"{options[role]} {stated} contradicts it (state none, or rename "
                             "the column)")
        return factor, stated, "stated"
    if named is not None:
        return LENGTH_UNITS[named], named, f"the column name {col!r}"
    return None, None, None


def read_csv_profile(path, columns=None, distance_units=None, elevation_units=None,
                     options: dict | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """Distance [m], elevation [m] and attributes of a profile CSV, its columns mapped.

    ``columns`` maps roadpipe's roles to the file's columns, ``{"distance_m": "Station_ft",
    "elevation_m": "Elev_in"}`` (None, or a role not given: roadpipe's own name). Units, per
    column, the first rule that applies:

    1. stated (``distance_units``: :data:`PROFILE_DISTANCE_UNITS`, ``elevation_units``:
       :data:`PROFILE_ELEVATION_UNITS`; ``"auto"`` or None states none): trusted, but a
       column whose name states another unit is refused;
    2. the unit the column's name states (:func:`unit_in_name`: ``distance_m`` -> m,
       ``Station_ft`` -> ft, ``Elev (in)`` -> in);
    3. none: refused. Decision: the data cannot tell metres from feet (a spacing of 0.25
       is a profilometer's in either) nor from inches (a road's elevations in inches read as
       metres are a rougher road, not an impossible one), and a wrong unit changes every IRI
       by the factor without a word. The refusal quotes the evidence there is -- the median
       spacing, the elevations' rms about their trend and whether no road in metres is that
       rough (:func:`check_elevation_scale`: in mm?) -- and the statement that fixes it.

    ``options``: how the messages name the statements (:data:`UNIT_OPTIONS`'s keys; the
    survey passes its config keys, ``roadpipe calibrate`` its options). Whether elevations
    in metres are plausible is the caller's check (:func:`check_elevation_scale`), as for
    every profile. ``units_conversion`` says what was converted, ``source_columns`` which
    columns were read when they are not roadpipe's names.
    """
    path = Path(path)
    options = {**UNIT_OPTIONS, **(options or {})}
    cols = check_profile_columns(columns, options["columns"])
    stated = {"distance": _stated_unit(distance_units, PROFILE_DISTANCE_UNITS, options["distance"]),
              "elevation": _stated_unit(elevation_units, PROFILE_ELEVATION_UNITS,
                                        options["elevation"])}
    wanted = [cols["distance_m"], cols["elevation_m"]]
    labels = {cols["distance_m"]: "distance_m", cols["elevation_m"]: "elevation_m"}
    table = read_table(path, wanted, labels=labels)
    missing = [f"{c!r}" + ("" if c == role else f" (for {role}, {options['columns']})")
               for role, c in cols.items() if c not in table.columns]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)}; found "
                         f"{', '.join(table.names) or 'none'}")
    x, z = table.columns[cols["distance_m"]], table.columns[cols["elevation_m"]]
    steps = np.diff(x)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0)) + 1
        raise InputError(f"{path}: column {cols['distance_m']} does not increase strictly "
                         f"({table.where(k)})")
    fx, xunit, xhow = _column_unit(path, "distance", cols["distance_m"], stated["distance"], options)
    fz, zunit, zhow = _column_unit(path, "elevation", cols["elevation_m"], stated["elevation"],
                                   options)
    if fx is None:
        dx = float(np.median(steps)) if steps.size else math.nan
        raise InputError(
            f"{path}: distance column {cols['distance_m']!r} states no unit (it is not "
            f"distance_m and its name carries none, as Station_ft or 'Station (m)' do); its "
            f"median spacing {dx:.4g} is a profilometer's as m ({dx:.4g} m) and as ft "
            f"({dx * LENGTH_UNITS['ft']:.4g} m) alike: the data cannot tell; state it: "
            f"{options['distance']}, one of {', '.join(PROFILE_DISTANCE_UNITS)}")
    if fz is None:
        dx = float(np.median(steps)) * fx if steps.size else math.nan
        why = _scale_verdict(z, dx)[1] if math.isfinite(dx) and dx > 0 else None
        verdict = ("plausible for a road in metres, in feet and in inches alike" if why is None
                   else f"as metres {why.split('; rms')[0]}): in mm?")
        raise InputError(
            f"{path}: elevation column {cols['elevation_m']!r} states no unit (it is not "
            f"elevation_m and its name carries none, as Elev_mm or 'Elev (in)' do); its rms "
            f"about the linear trend is {detrended_rms(z):.4g}, {verdict}; state it: "
            f"{options['elevation']}, one of {', '.join(PROFILE_ELEVATION_UNITS)}")
    attrs = provenance_attrs("road_profile", source=str(path))
    _note_conversion(attrs, f"distance {xunit}", fx, f" ({xhow})", f"elevation {zunit}", fz,
                     f" ({zhow})")
    if (cols["distance_m"], cols["elevation_m"]) != PROFILE_COLUMNS:
        attrs["source_columns"] = (f"distance {cols['distance_m']!r} ({xunit}), elevation "
                                   f"{cols['elevation_m']!r} ({zunit})")
    return x * fx, z * fz, attrs


def read_profile_positions(path, columns=None, distance_units=None, elevation_units=None,
                           options: dict | None = None):
    """Each station's position of a profile CSV: ``(distance [m], lat [deg], lon [deg])`` as
    the file has them (irregular stations as they are; NaN where a row has no position), or
    None when the file is no CSV or has no ``lat``/``lon`` columns (roles
    :data:`PROFILE_POSITION_COLUMNS` of ``columns``, default those names). The distance is
    read and converted as :func:`read_csv_profile` reads it (same arguments).

    Raises
    ------
    InputError
        Only one of the two columns, or a latitude (longitude) beyond +-90 (+-180) degrees.
    """
    path = Path(path)
    if path.suffix.lower() != ".csv":
        return None
    columns = dict(columns or {})
    names = {role: str(columns.get(role, role)).strip() for role in PROFILE_POSITION_COLUMNS}
    table = read_table(path, list(names.values()), gappy=list(names.values()))
    have = [role for role, c in names.items() if c in table.columns]
    if not have:
        return None
    if len(have) == 1:
        raise InputError(f"{path}: column {names[have[0]]!r} ({have[0]}) without "
                         f"{names[({'lat', 'lon'} - set(have)).pop()]!r}: give both or neither")
    lat, lon = (np.asarray(table.columns[names[r]], float) for r in PROFILE_POSITION_COLUMNS)
    for role, a, lim in (("lat", lat, 90.0), ("lon", lon, 180.0)):
        if np.any(np.abs(a[np.isfinite(a)]) > lim):
            raise InputError(f"{path}: {role} column {names[role]!r} beyond +-{lim:g} degrees: "
                             "not WGS84 degrees")
    x, _, _ = read_csv_profile(path, {k: v for k, v in columns.items() if k in PROFILE_COLUMNS},
                               distance_units=distance_units,
                               elevation_units=elevation_units, options=options)
    return x, lat, lon


def read_profile(path: str | os.PathLike, *, track=None, offset_m: float = 0.0,
                 allow_irregular: bool = False, elevation_units: str | None = None,
                 columns=None, distance_units: str | None = None,
                 unit_options: dict | None = None) -> xr.Dataset:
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

    ``.nc``: the elevation and distance are found by role (:func:`read_netcdf_profile`;
    ``track`` names the elevation variable), and their ``units`` attributes are honoured.

    ``elevation_units``: None or ``"auto"`` takes the file's own units (netCDF ``units``, ERD
    ``UNITSNAM``; OpenCRG is in metres) and metres where it states none (CSV); a length unit
    (``"m"``, ``"mm"``, ...) states the unit of the elevation values: a CSV's are converted,
    a file whose own unit contradicts it is refused. Whatever the unit, the dataset is in
    metres; ``units_conversion`` says what was converted. Whether the values are plausible
    is not checked here (:func:`check_elevation_scale`).

    ``columns`` (``{"distance_m": ..., "elevation_m": ...}``) and ``distance_units``: a CSV
    with other column names or units (:func:`read_csv_profile`, whose messages name the
    statements as ``unit_options`` says). The other formats name and unit their own
    distances and tracks: a mapping other than roadpipe's names, or a stated distance unit,
    is refused for them (``track`` picks an ERD channel or netCDF variable).
    """
    path = Path(path)
    tracks = None
    is_csv = path.suffix.lower() not in (*SUFFIXES, ".nc")
    if not is_csv:
        opts = {**UNIT_OPTIONS, **(unit_options or {})}
        if check_profile_columns(columns, opts["columns"]) != dict(zip(PROFILE_COLUMNS,
                                                                       PROFILE_COLUMNS)):
            raise InputError(f"{path}: {opts['columns']} applies to CSV profiles; a "
                             f"{path.suffix} file names its own tracks (pick one as the track)")
        if _stated_unit(distance_units, PROFILE_DISTANCE_UNITS, opts["distance"]) is not None:
            raise InputError(f"{path}: {opts['distance']} applies to CSV profiles; a "
                             f"{path.suffix} file states its own distance unit")
    if path.suffix.lower() in SUFFIXES:
        reader = read_erd if path.suffix.lower() == ".erd" else (
            lambda p: read_crg(p, offset_m=offset_m))
        tp = reader(path)
        distance = tp.distance_m
        elevation, label = tp.select(track)
        declared = (tp.attrs.get("erd_units", "").split() if "erd_units" in tp.attrs
                    else ["m"])
        _stated_factor(path, elevation_units, declared)     # converted already; a clash refused
        attrs = provenance_attrs("road_profile", source=str(path))
        attrs.update({k: v for k, v in tp.attrs.items() if k != "source"})
        attrs["track"] = label
        if len(tp.tracks) > 1:
            tracks = (tp.labels, np.vstack(tp.tracks))
    elif path.suffix == ".nc":
        distance, elevation, attrs = read_netcdf_profile(path, track, elevation_units)
    else:
        distance, elevation, attrs = read_csv_profile(path, columns, distance_units,
                                                      elevation_units, unit_options)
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
