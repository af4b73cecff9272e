"""Fuzz suite: damaged and edge-case inputs for every reader, run through every command.

Inputs are generated with Hypothesis from small valid ones (an acceleration record simulated
over a synthetic class C road, that road as a profile, a small range model set, the packaged
truck's YAML), then damaged. The contract every outcome must satisfy:

EITHER a result that satisfies the stated invariants
    - the output files the command promises are present, and no other file (hidden
      temporaries included) is in a fresh output folder;
    - profile.nc: every variable and coordinate has a ``units`` attribute;
    - lengths consistent: profile.csv rows == profile.nc stations == summary.json "samples";
      segment lists of equal length;
    - all values finite (CSV cells, netCDF variables, JSON numbers);
    - stationing (``distance_m``) strictly increasing;
    - summary.json and any ``--json`` stdout parse with a STRICT parser
      (``json.loads(text, parse_constant=<raise>)``: NaN/Infinity are refused);
    - a result that would silently misread the input is not a result: accelerations in g or
      mm/s^2, time in ms, a hole in time longer than the 2 s the readers bridge, a sensor
      delay longer than the record, duplicate column names, a profile in mm read as m, a
      profile too short for the index, a tampered or incomplete models folder — these must be
      refused (or, for units, converted to the right values / warned about, where stated);
OR a refusal
    - exactly one line on stderr (no traceback), naming the input file (or the offending
      option / models folder / vehicle file) and the problem, exit status 2;
    - NOTHING new in the output folder — including hidden temporaries (files starting with
      '.'); the models folder is not touched;
    - and a rerun into the same ``--out`` does not keep files of an earlier run that this run
      does not write.

Commands run in-process (``roadpipe.applications.cli.main(argv)``, stdout/stderr redirected,
``SystemExit`` codes taken; Python warnings count as stderr lines) except the SIGKILL test,
which needs a process to kill. ``reconstruct`` uses ``--method range`` with a small range
model set built once (like tests/test_reconstruct.py's, 3 drives) and ``--method kalman
--no-selfcal`` (the packaged vehicle, no trained models).

Speed: the Hypothesis profiles of tests/conftest.py: "fast" (default, derandomized, few
examples) runs the non-slow tests here; the ``slow``-marked ``[full]`` variants run the same
properties under the "full" profile (many more examples, shrinking).
"""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io as _io
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from roadpipe.applications import cli

ROOT = Path(__file__).resolve().parents[1]
CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")
G = 9.80665
SPEED_KMH = 40.0
RECORD_LENGTH_M = 150.0
LOG_RATE_HZ = 100.0


# ============================================================================ helpers
def _refuse_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


def strict_json(text: str):
    """json.loads that refuses NaN, Infinity and -Infinity."""
    return json.loads(text, parse_constant=_refuse_constant)


@dataclasses.dataclass
class Outcome:
    argv: list
    code: int | None
    stdout: str
    stderr: str
    exc: str | None          # formatted traceback of an exception that escaped main()
    warns: list

    def stderr_lines(self) -> list[str]:
        return [l for l in self.stderr.splitlines() if l.strip()] + self.warns

    def describe(self) -> str:
        tail = self.exc.strip().splitlines()[-1] if self.exc else None
        return (f"argv={self.argv}\nexit={self.code}\nexception={tail}\n"
                f"stderr={self.stderr[-1500:]!r}\nwarnings={self.warns}\n"
                f"stdout={self.stdout[-500:]!r}")


def run_cli(argv) -> Outcome:
    argv = [str(a) for a in argv]
    out, err = _io.StringIO(), _io.StringIO()
    exc = None
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            code = cli.main(argv)
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
        except BaseException:  # noqa: BLE001 - a traceback is what the contract forbids
            code, exc = None, traceback.format_exc()
    # a Python warning is printed on stderr by a real process (one or two lines)
    warns = [f"{w.category.__name__}: {w.message}" for w in caught
             if not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning,
                                            ResourceWarning))]
    return Outcome(argv, code, out.getvalue(), err.getvalue(), exc, warns)


def snapshot(folder: Path) -> dict:
    """{relative path: sha256} of every file under ``folder`` (hidden ones too); {} if absent."""
    folder = Path(folder)
    if not folder.exists():
        return {}
    snap = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            snap[str(p.relative_to(folder))] = hashlib.sha256(p.read_bytes()).hexdigest()
        elif p.is_dir():
            snap[str(p.relative_to(folder)) + "/"] = "dir"
    return snap


def hidden(folder: Path) -> list[str]:
    folder = Path(folder)
    return [] if not folder.exists() else sorted(
        str(p.relative_to(folder)) for p in folder.rglob(".*"))


def assert_refusal(o: Outcome, names, before: dict[Path, dict], problem: str | None = None):
    """The refusal half of the contract: one line, exit 2, names something of ``names``,
    nothing new in the folders of ``before`` ({folder: snapshot before the run})."""
    assert o.exc is None, "traceback instead of a one-line error:\n" + o.describe() + "\n" + o.exc
    assert o.code == 2, "exit status is not 2:\n" + o.describe()
    lines = o.stderr_lines()
    assert len(lines) == 1, f"{len(lines)} stderr lines, expected exactly 1:\n" + o.describe()
    assert "Traceback" not in lines[0]
    names = [str(n) for n in names]
    assert any(n in lines[0] for n in names), (
        f"the error line names none of {names}:\n" + o.describe())
    if problem is not None:
        assert re.search(problem, lines[0], re.I), (
            f"the error line does not name the problem (/{problem}/):\n" + o.describe())
    for folder, snap in before.items():
        after = snapshot(folder)
        assert after == snap, (f"{folder} changed by a refused run: new/changed "
                               f"{sorted(k for k in after if after.get(k) != snap.get(k))}, "
                               f"gone {sorted(set(snap) - set(after))}\n" + o.describe())


def check_csv_table(path: Path) -> dict:
    """A CSV result fully parsed: header, equal field counts, every cell a finite number."""
    text = path.read_text()
    lines = [l for l in text.splitlines() if l.strip() and not l.startswith("#")]
    assert lines, f"{path}: empty"
    header = lines[0].split(",")
    assert len(set(header)) == len(header), f"{path}: duplicate header names {header}"
    rows = [l.split(",") for l in lines[1:]]
    assert rows, f"{path}: no data rows"
    bad = [i for i, r in enumerate(rows) if len(r) != len(header)]
    assert not bad, f"{path}: rows {bad[:5]} do not have {len(header)} fields (half-written?)"
    data = np.array([[float(c) for c in r] for r in rows])
    assert np.all(np.isfinite(data)), f"{path}: non-finite values"
    return {h: data[:, i] for i, h in enumerate(header)}


def assert_strictly_increasing(x, what):
    x = np.asarray(x, dtype=float)
    assert x.size >= 2 and np.all(np.diff(x) > 0), f"{what}: stationing not strictly increasing"


def finite_json(obj, where="$"):
    """Every number in a parsed JSON object is finite (strict_json already refused NaN/Inf)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            finite_json(v, f"{where}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            finite_json(v, f"{where}[{i}]")
    elif isinstance(obj, float):
        assert math.isfinite(obj), f"{where}: {obj}"


def check_reconstruction(out: Path, expected: set[str], fresh: bool = True) -> dict:
    """The success half of the contract for `roadpipe reconstruct`; returns summary.json."""
    import xarray as xr

    names = set(os.listdir(out))
    assert expected <= names, f"{out}: missing outputs {sorted(expected - names)}"
    assert not hidden(out), f"{out}: hidden temporaries left: {hidden(out)}"
    if fresh:
        assert names == expected, f"{out}: unexpected files {sorted(names - expected)}"
    csv = check_csv_table(out / "profile.csv")
    assert {"distance_m", "elevation_m"} <= set(csv)
    assert_strictly_increasing(csv["distance_m"], out / "profile.csv")
    summary = strict_json((out / "summary.json").read_text())
    finite_json(summary)
    assert summary["samples"] == csv["distance_m"].size, "summary samples != profile.csv rows"
    assert len(summary["segments_iri_m_per_km"]) == len(summary["segment_end_m"])
    assert math.isfinite(summary["iri_m_per_km"]) and summary["iri_m_per_km"] >= 0
    if "profile.nc" in expected:
        with xr.open_dataset(out / "profile.nc", engine="h5netcdf") as ds:
            ds = ds.load()
        for v in ds.variables:
            assert "units" in ds[v].attrs, f"profile.nc: {v} has no units attribute"
            vals = np.asarray(ds[v].values, dtype=float)
            assert np.all(np.isfinite(vals)), f"profile.nc: {v} not finite"
            assert vals.size == csv["distance_m"].size, f"profile.nc: {v} length != profile.csv"
        assert_strictly_increasing(ds["distance_m"].values, out / "profile.nc")
        np.testing.assert_allclose(ds["elevation_m"].values, csv["elevation_m"], rtol=1e-6,
                                   atol=1e-9)
    if "profile.erd" in expected:
        from roadpipe.physics import formats

        tp = formats.read_erd(out / "profile.erd")
        assert np.asarray(tp.distance_m).size == csv["distance_m"].size
    for png in ("profile.png", "psd.png"):
        if png in expected:
            assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return summary


class Case(tuple):
    """A generated input (a tuple whose last item is its damage log) with a short repr."""

    def __repr__(self):
        return f"Case({self[-1]})"


@contextlib.contextmanager
def scratch():
    d = Path(tempfile.mkdtemp(prefix="roadpipe-fuzz-"))
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


def run_property(tier: str, prop, **strategies):
    """Run ``prop(**drawn)`` as a Hypothesis test under the profile ``tier`` ("fast"/"full")."""
    import os

    full = os.environ.get("HYPOTHESIS_PROFILE", "full")   # "explore": a wider random search
    profile = settings.get_profile(full if tier == "full" else "fast")
    settings(profile)(given(**strategies)(prop))()


TIERS = [pytest.param("fast", id="fast"), pytest.param("full", id="full", marks=pytest.mark.slow)]


# ============================================================================ base inputs
@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """The valid inputs every generator starts from, built once."""
    from roadpipe import io
    from roadpipe.physics import road, vehicle
    from roadpipe.reconstruction import readers, reconstructors, store

    tmp = tmp_path_factory.mktemp("fuzz_world")
    truck = vehicle.assemble_lpp()
    rng = np.random.default_rng(5)
    recs, targets = [], []
    for i, v in enumerate((25.0, 45.0, 70.0)):
        x, z = road.synthesize_profile(200.0, 0.25, road.gd_n0("C"), 100 + i)
        sim = vehicle.simulate(x, z, v, truck, antialias="zero_phase")
        chans = {c: sim[c] + 0.02 * np.std(sim[c]) * rng.standard_normal(x.size) for c in CHANNELS}
        recs.append(readers.DriveRecord(x, chans, np.full(x.size, v)))
        targets.append(sim["road_front_m"])
    model, _ = reconstructors.RangeLinear.fit(
        recs, targets, channels=list(CHANNELS), taps_m=[[-6.0, 8.0, 0.25]],
        speed_basis={"centre_kmh": 47.5, "scale_kmh": 22.5, "degree": 2})
    models = tmp / "models"
    (models / "range_linear").mkdir(parents=True)
    model.save(models / "range_linear" / "ALL.npz")
    store.write_manifest(models, {"welch_nperseg": 256})

    # the same set with a calibrated vehicle listed (what `roadpipe calibrate` leaves)
    kmodels = tmp / "kmodels"
    shutil.copytree(models, kmodels)
    params = vehicle.load_parameters("haul_truck")
    path = store.save_calibrated_vehicle(params, kmodels / store.CALIBRATED_VEHICLE_FILE,
                                         {"command": "tests/test_fuzz.py"})
    store.register_vehicle(kmodels, path, info={"payload_fraction": 0.0})
    lock = kmodels / ".MANIFEST.json.lock"
    if lock.exists():
        lock.unlink()

    # the road and a drive over it: time-logged at 100 Hz and distance-logged at 0.25 m
    x, z = road.synthesize_profile(RECORD_LENGTH_M, 0.25, road.gd_n0("C"), 4242)
    drive = vehicle.simulate_drive(x, z, truck, np.full(x.size, SPEED_KMH),
                                   log_rate_hz=LOG_RATE_HZ)
    timed = {"time_s": drive["time_s"], "speed_kmh": drive["speed_kmh"],
             "distance_m": drive["distance_m"], **{c: drive[c] for c in CHANNELS}}
    sim = vehicle.simulate(x, z, SPEED_KMH, truck, antialias="zero_phase")
    spaced = {"distance_m": x, "time_s": x / (SPEED_KMH / 3.6), **{c: sim[c] for c in CHANNELS}}

    road_csv = tmp / "road.csv"
    io.write_csv_columns(road_csv, {"distance_m": x, "elevation_m": z})
    ref_iri = strict_json(run_cli(["iri", road_csv, "--json"]).stdout)["iri_m_per_km"]
    ref_class = strict_json(run_cli(["classify", road_csv, "--json"]).stdout)
    vehicle_yaml = yaml.safe_load((ROOT / "src/roadpipe/data/haul_truck.yaml").read_text())
    return dict(tmp=tmp, models=models, kmodels=kmodels, timed=timed, spaced=spaced,
                profile=(x, z), road_csv=road_csv, ref_iri=ref_iri, ref_class=ref_class,
                vehicle_yaml=vehicle_yaml)


# ============================================================================ record tables
def fmt(v) -> str:
    return "%.10g" % v


@dataclasses.dataclass
class Table:
    header: list
    rows: list            # list of lists of str
    kind: str = "timed"   # timed | spaced
    tags: set = dataclasses.field(default_factory=set)   # what the damage means (expectations)
    log: list = dataclasses.field(default_factory=list)
    prefix: bytes = b""
    cut: float | None = None
    replace: bytes | None = None
    crlf: bool = False

    @classmethod
    def of(cls, cols: dict, kind: str):
        names = list(cols)
        data = np.column_stack([np.asarray(cols[n], float) for n in names])
        return cls(names, [[fmt(v) for v in row] for row in data], kind)

    def col(self, name) -> int | None:
        return self.header.index(name) if name in self.header else None

    def values(self, name) -> np.ndarray:
        i = self.col(name)
        return np.array([float(r[i]) for r in self.rows])

    def set_values(self, name, vals):
        i = self.col(name)
        for r, v in zip(self.rows, vals):
            r[i] = fmt(v)

    def __repr__(self):
        return f"Table({self.kind}, {len(self.rows)} rows, header {self.header}, damage {self.log})"

    def to_bytes(self) -> bytes:
        nl = "\r\n" if self.crlf else "\n"
        text = nl.join([",".join(self.header)] + [",".join(r) for r in self.rows]) + nl
        data = self.prefix + text.encode()
        if self.replace is not None:
            return self.replace
        if self.cut is not None:
            data = data[: max(1, int(len(data) * self.cut))]
        return data


def used_columns(t: Table) -> list[str]:
    return [c for c in ("time_s", "speed_kmh", "distance_m", *CHANNELS) if c in t.header]


# Each damage: (name, strategy of a function Table -> None). Families group them by what the
# contract expects of the outcome.
@st.composite
def d_drop(draw, t):
    c = draw(st.sampled_from(t.header))
    i = t.col(c)
    t.header.pop(i)
    for r in t.rows:
        r.pop(i)
    t.log.append(f"drop column {c}")


@st.composite
def d_rename(draw, t):
    c = draw(st.sampled_from(t.header))
    new = draw(st.sampled_from(["Time", "time", "t", "accel", "Accel_Sprung_mps2", "speed",
                                "", " time_s", "distance", "x"]) | st.text(min_size=1, max_size=8))
    new = new.replace(",", ";").replace("\n", " ").replace("\r", " ")
    t.header[t.col(c)] = new
    t.log.append(f"rename {c} -> {new!r}")


@st.composite
def d_cell(draw, t):
    c = draw(st.sampled_from(used_columns(t)))
    k = draw(st.integers(0, len(t.rows) - 1))
    v = draw(st.sampled_from(["nan", "NaN", "inf", "-inf", "", " ", "abc", "1,5", "0x10",
                              "1e400", "--1", "1.2.3", "null", "N/A"]))
    t.rows[k][t.col(c)] = v
    t.log.append(f"cell {c}[{k}] = {v!r}")


@st.composite
def d_fields(draw, t):
    k = draw(st.integers(0, len(t.rows) - 1))
    if draw(st.booleans()):
        t.rows[k].append("0")
        t.log.append(f"row {k}: one field too many")
    else:
        t.rows[k].pop()
        t.log.append(f"row {k}: one field missing")


@st.composite
def d_truncate(draw, t):
    t.cut = draw(st.floats(0.0, 0.999))
    t.log.append(f"truncated at {t.cut:.3f} of the bytes")


@st.composite
def d_random_bytes(draw, t):
    t.replace = draw(st.binary(min_size=1, max_size=400))
    t.log.append(f"random bytes {t.replace[:20]!r}...")


@st.composite
def d_backwards(draw, t):
    c = "time_s" if "time_s" in t.header and t.kind == "timed" else "distance_m"
    n = len(t.rows)
    k = draw(st.integers(1, n - 2))
    i = t.col(c)
    t.rows[k][i], t.rows[k + 1][i] = t.rows[k + 1][i], t.rows[k][i]
    t.log.append(f"{c} goes backwards at row {k}")


@st.composite
def d_short(draw, t):
    n = draw(st.integers(0, 40))
    t.rows = t.rows[:n]
    t.log.append(f"only {n} rows")


@st.composite
def d_negative_huge(draw, t):
    c = draw(st.sampled_from(used_columns(t)))
    f = draw(st.sampled_from([-1.0, 1e6, 1e12, 1e300, -1e300, 0.0]))
    t.set_values(c, t.values(c) * f)
    t.log.append(f"{c} x {f:g}")


@st.composite
def d_crlf(draw, t):
    t.crlf = draw(st.just(True))
    t.log.append("CRLF line ends")


@st.composite
def d_time_ms(draw, t):
    t.set_values("time_s", t.values("time_s") * draw(st.just(1000.0)))
    t.tags.add("time_ms")
    t.log.append("time_s in milliseconds")


@st.composite
def d_time_hole(draw, t):
    n = len(t.rows)
    k = draw(st.integers(n // 4, 3 * n // 4))
    gap = draw(st.floats(3.0, 60.0))
    v = t.values("time_s")
    v[k:] += gap
    t.set_values("time_s", v)
    t.tags.add("time_hole")
    t.log.append(f"hole of {gap:.3g} s in time_s at row {k}")


@st.composite
def d_accel_scale(draw, t):
    how = draw(st.sampled_from(["g", "mm"]))
    for c in CHANNELS:
        if c in t.header:
            t.set_values(c, t.values(c) / G if how == "g" else t.values(c) * 1000.0)
    t.tags.add(f"accel_{how}")
    t.log.append({"g": "accelerations in g", "mm": "accelerations in mm/s^2"}[how])


@st.composite
def d_gravity(draw, t):
    c = draw(st.sampled_from([c for c in CHANNELS if c in t.header]))
    t.set_values(c, t.values(c) + G)
    t.tags.add("gravity")
    t.log.append(f"{c} + 9.81 (gravity)")


@st.composite
def d_speed_mps(draw, t):
    t.set_values("speed_kmh", t.values("speed_kmh") / draw(st.just(3.6)))
    t.tags.add("speed_mps")
    t.log.append("speed_kmh in m/s")


@st.composite
def d_bom(draw, t):
    t.prefix = draw(st.just(b"\xef\xbb\xbf"))
    t.tags.add("bom")
    t.log.append("UTF-8 BOM")


@st.composite
def d_duplicate(draw, t):
    c = draw(st.sampled_from([c for c in used_columns(t) if c != "time_s"] or used_columns(t)))
    i = t.col(c)
    vals = t.values(c)
    other = draw(st.sampled_from(["negated", "shifted", "zeros"]))
    new = {"negated": -vals, "shifted": np.roll(vals, 7), "zeros": np.zeros_like(vals)}[other]
    if c in ("time_s", "distance_m"):
        new = vals * 2 + 1
    t.header.append(c)
    for r, v in zip(t.rows, new):
        r.append(fmt(v))
    t.tags.add("duplicate")
    t.log.append(f"duplicate column {c} ({other} values) at the end")


FAMILIES = {
    # generic: the contract only (a result with its invariants, or a one-line refusal)
    "columns": [d_drop, d_rename],
    "cells": [d_cell, d_fields, d_crlf],
    "bytes": [d_truncate, d_random_bytes],
    "order": [d_backwards, d_short, d_negative_huge],
    # semantic: the result must not misread the record
    "units": [d_time_ms, d_accel_scale, d_gravity, d_speed_mps],
    "hole": [d_time_hole],
    "bom": [d_bom],
    "duplicate": [d_duplicate],
}


@st.composite
def damaged_record(draw, base_cols, kind, family):
    t = Table.of(base_cols, kind)
    ops = FAMILIES[family]
    n = 1 if family in ("bom", "hole", "duplicate", "units") else draw(st.integers(1, 2))
    for _ in range(n):
        op = draw(st.sampled_from(ops))
        if op in (d_time_ms, d_time_hole) and "time_s" not in t.header:
            continue
        if op is d_speed_mps and "speed_kmh" not in t.header:
            continue
        if op in (d_accel_scale, d_gravity, d_duplicate, d_cell, d_negative_huge) and \
                not any(c in t.header for c in CHANNELS):
            continue
        if op in (d_backwards, d_fields, d_cell) and len(t.rows) < 3:
            continue
        draw(op(t))
    return t


def expectations_on_success(t: Table, o: Outcome, summary: dict | None):
    """The semantic half of the contract, for a record the command accepted."""
    # a conversion the data confirm (gravity removed, units decided) is a routine note
    warned = " ".join(o.stderr_lines() + list((summary or {}).get("warnings", []))
                      + list((summary or {}).get("notes", [])))
    if "accel_g" in t.tags:
        assert re.search(r"\bin g\b|\bg\b.*m/s\^?2|units", warned), (
            "accelerations in g (1/9.81 of the values) accepted without a word:\n" + o.describe())
    if "accel_mm" in t.tags:
        assert re.search(r"mm/s|milli|units", warned), (
            "accelerations in mm/s^2 (x1000) accepted without a word:\n" + o.describe())
    if "time_ms" in t.tags:
        assert re.search(r"\bms\b|millisecond|units", warned), (
            "time_s in milliseconds (x1000) accepted without a word:\n" + o.describe())
    assert "gravity" not in t.tags or re.search("gravity", warned), (
        "a channel with gravity (+9.81) accepted without a word:\n" + o.describe())
    assert "time_hole" not in t.tags, (
        "a hole in time_s longer than the 2 s the readers bridge was bridged (invented "
        "accelerations over the hole):\n" + o.describe())
    assert "duplicate" not in t.tags, (
        "a duplicate column name accepted (which copy was used?):\n" + o.describe())


def check_refusal_semantics(t: Table, o: Outcome):
    line = o.stderr_lines()[0] if o.stderr_lines() else ""
    if "time_hole" in t.tags:
        assert re.search(r"gap|hole|jump|missing|pause|step", line, re.I) and not re.search(
            r"km/h or m/s|g from m/s|mm/s\^2|in g\?|units", line), (
            "a hole in time refused, but the message blames something else:\n" + o.describe())
    if "bom" in t.tags:
        assert re.search(r"BOM|byte.order", line, re.I), (
            "a UTF-8 BOM (valid UTF-8 CSV) refused with a message that does not say so:\n"
            + o.describe())


# ============================================================================ reconstruct
ROUTES = {
    "range": lambda w: ["--method", "range", "--models", w["models"]],
    "kalman": lambda w: ["--method", "kalman", "--no-selfcal", "--samples", "3",
                         "--models", w["models"]],
}


def _reconstruct_case(world, route, t: Table, suffix=".csv", extra=()):
    with scratch() as d:
        inp = d / f"drive{suffix}"
        inp.write_bytes(t.to_bytes())
        out = d / "out"
        args = list(extra)
        if t.kind == "spaced" and "--speed-kmh" not in args:
            args += ["--speed-kmh", str(SPEED_KMH)]
        before = {out: snapshot(out), world["models"]: snapshot(world["models"])}
        o = run_cli(["reconstruct", inp, "--quiet", "--no-figures", *ROUTES[route](world),
                     *args, "--out", out])
        print("\n".join(t.log))
        if o.code == 0 and o.exc is None:
            summary = check_reconstruction(out, {"profile.csv", "profile.nc", "summary.json"})
            expectations_on_success(t, o, summary)
        else:
            assert_refusal(o, [inp], before)
            check_refusal_semantics(t, o)


@pytest.mark.parametrize("tier", TIERS)
@pytest.mark.parametrize("family", list(FAMILIES))
@pytest.mark.parametrize("route", list(ROUTES))
def test_reconstruct_damaged_csv_record(world, route, family, tier):
    def prop(data):
        kind = data.draw(st.sampled_from(["timed", "spaced"]) if family not in
                         ("units", "hole") else st.just("timed"), label="layout")
        base = world["timed"] if kind == "timed" else world["spaced"]
        if kind == "spaced":
            base = {k: v for k, v in base.items() if k != "time_s"} if family != "units" else base
        t = data.draw(damaged_record(base, kind, family), label="record")
        _reconstruct_case(world, route, t)

    run_property(tier, prop, data=st.data())


def _nc_bytes(cols: dict, attrs: dict, drop=(), nan_at=None) -> bytes:
    import xarray as xr

    with scratch() as d:
        ds = xr.Dataset({k: ("sample", np.array(v, float), {"units": attrs.get(k, "")})
                         for k, v in cols.items() if k not in drop})
        if nan_at is not None:
            name, k = nan_at
            if name in ds:
                ds[name].values[k] = np.nan
        p = d / "r.nc"
        ds.to_netcdf(p, engine="h5netcdf")
        return p.read_bytes()


UNITS = {"time_s": "s", "speed_kmh": "km/h", "distance_m": "m",
         "accel_sprung_mps2": "m/s^2", "accel_front_axle_mps2": "m/s^2"}


@st.composite
def damaged_nc_record(draw, base):
    cols = dict(base)
    attrs = dict(UNITS)
    tags, log = set(), []
    what = draw(st.sampled_from(["drop", "nan", "g_declared", "g_undeclared", "ms",
                                 "truncate", "random", "short", "rename", "hole"]))
    drop, nan_at = (), None
    if what == "drop":
        drop = (draw(st.sampled_from(list(cols))),)
    elif what == "nan":
        nan_at = (draw(st.sampled_from(list(cols))), draw(st.integers(0, len(cols["time_s"]) - 1)))
    elif what in ("g_declared", "g_undeclared"):
        for c in CHANNELS:
            cols[c] = cols[c] / G
            if what == "g_declared":
                attrs[c] = "g"
        if what == "g_undeclared":
            tags.add("accel_g")
        else:
            tags.add("accel_g_declared")
    elif what == "ms":
        cols["time_s"] = cols["time_s"] * 1000
        tags.add("time_ms")
        if draw(st.booleans()):
            attrs["time_s"] = "ms"
    elif what == "short":
        n = draw(st.integers(0, 30))
        cols = {k: v[:n] for k, v in cols.items()}
    elif what == "rename":
        old = draw(st.sampled_from(list(cols)))
        cols[draw(st.sampled_from(["t", "Time", "accel", "x"]))] = cols.pop(old)
    elif what == "hole":
        k = len(cols["time_s"]) // 2
        tt = cols["time_s"].copy()
        tt[k:] += draw(st.floats(3.0, 60.0))
        cols["time_s"] = tt
        tags.add("time_hole")
    data = _nc_bytes(cols, attrs, drop, nan_at)
    if what == "truncate":
        data = data[: int(len(data) * draw(st.floats(0.0, 0.99)))]
    elif what == "random":
        data = draw(st.binary(min_size=1, max_size=300))
    log.append(f"netCDF record: {what} {drop or ''} {nan_at or ''}")
    return Case((data, tags, log))


@pytest.mark.parametrize("tier", TIERS)
@pytest.mark.parametrize("route", list(ROUTES))
def test_reconstruct_damaged_netcdf_record(world, route, tier):
    def prop(case):
        data, tags, log = case
        t = Table([], [], "timed", tags, log)
        t.replace = data
        _reconstruct_case(world, route, t, suffix=".nc")
        if "accel_g_declared" in tags:
            pass  # declared g: converting (a plain result) or refusing both satisfy the contract

    run_property(tier, prop, case=damaged_nc_record({k: v for k, v in world["timed"].items()}))


# ----------------------------------------------------------------------------- options
@pytest.mark.parametrize("tier", TIERS)
@pytest.mark.parametrize("route", list(ROUTES))
def test_reconstruct_extreme_options(world, route, tier):
    duration = float(world["timed"]["time_s"][-1])

    def prop(delay, speed, layout):
        base = world["timed"] if layout == "timed" else {
            k: v for k, v in world["spaced"].items() if k != "time_s"}
        t = Table.of(base, layout)
        extra = []
        if delay is not None:
            extra += [f"--sensor-delay-s={delay}"]
        if speed is not None:
            extra += [f"--speed-kmh={speed}"]
        if layout == "spaced" and speed is None:
            extra += ["--speed-kmh", str(SPEED_KMH)]
        with scratch() as d:
            inp = d / "drive.csv"
            inp.write_bytes(t.to_bytes())
            out = d / "out"
            o = run_cli(["reconstruct", inp, "--quiet", "--no-figures", *ROUTES[route](world),
                         *extra, "--out", out])
            if o.code == 0 and o.exc is None:
                check_reconstruction(out, {"profile.csv", "profile.nc", "summary.json"})
                # a delay is the time between the vehicle passing and the sample being logged:
                # one longer than the whole record moves every sample off the record
                if delay is not None and layout == "timed":
                    assert float(delay) < duration, (
                        f"--sensor-delay-s {delay} longer than the record ({duration:.3g} s) "
                        "accepted:\n" + o.describe())
            else:
                assert_refusal(o, [inp, "--sensor-delay-s", "--speed-kmh"], {out: {}})

    run_property(tier, prop,
                 delay=st.none() | st.sampled_from(["0", "1e-12", "0.05", "2", "30", "1e9",
                                                    "1e308", "-1", "-0", "nan", "inf", "abc"]),
                 speed=st.none() | st.sampled_from(["1e-300", "1e-3", "0.5", "4.9", "40",
                                                    "300", "1e6", "1e308", "0", "-40", "nan"]),
                 layout=st.sampled_from(["timed", "spaced"]))


def test_sensor_delay_1e9_refused(world):
    """The known case, deterministically (the property above may not draw it)."""
    with scratch() as d:
        inp = d / "drive.csv"
        inp.write_bytes(Table.of(world["timed"], "timed").to_bytes())
        out = d / "out"
        o = run_cli(["reconstruct", inp, "--quiet", "--no-figures", "--method", "range",
                     "--models", world["models"], "--sensor-delay-s", "1e9", "--out", out])
        assert_refusal(o, [inp, "--sensor-delay-s"], {out: {}})


# ----------------------------------------------------------------------------- reruns
def test_rerun_keeps_no_stale_outputs(world):
    """A rerun into the same --out writes exactly its own files: no profile.erd or PNGs of
    the earlier run it does not write."""
    with scratch() as d:
        inp = d / "drive.csv"
        inp.write_bytes(Table.of(world["timed"], "timed").to_bytes())
        out = d / "out"
        o = run_cli(["reconstruct", inp, "--quiet", "--method", "range", "--models",
                     world["models"], "--profile-format", "erd", "--out", out])
        assert o.code == 0, o.describe()
        check_reconstruction(out, {"profile.csv", "profile.nc", "summary.json", "profile.png",
                                   "psd.png", "profile.erd"})
        o = run_cli(["reconstruct", inp, "--quiet", "--no-figures", "--method", "range",
                     "--models", world["models"], "--out", out])
        assert o.code == 0, o.describe()
        check_reconstruction(out, {"profile.csv", "profile.nc", "summary.json"}, fresh=True)


def test_refused_rerun_leaves_earlier_results_alone(world):
    with scratch() as d:
        inp = d / "drive.csv"
        inp.write_bytes(Table.of(world["timed"], "timed").to_bytes())
        out = d / "out"
        assert run_cli(["reconstruct", inp, "--quiet", "--no-figures", "--method", "range",
                        "--models", world["models"], "--out", out]).code == 0
        before = snapshot(out)
        bad = d / "bad.csv"
        bad.write_text("time_s,speed_kmh\n0,40\n")
        o = run_cli(["reconstruct", bad, "--quiet", "--no-figures", "--method", "range",
                     "--models", world["models"], "--out", out])
        assert_refusal(o, [bad], {out: before})


# ============================================================================ logger reader
@st.composite
def damaged_logger_csv(draw, base, family):
    return draw(damaged_record(base, "timed", family))


@pytest.mark.parametrize("tier", TIERS)
@pytest.mark.parametrize("family", list(FAMILIES))
def test_logger_reader_damaged_csv(world, family, tier):
    """roadpipe.reconstruction.logger.read_logger: a LoggerRecord whose values are the true
    ones in roadpipe's units (units decided right or refused), or one InputError line naming
    the file."""
    from roadpipe.io import InputError
    from roadpipe.reconstruction import logger

    truth = world["timed"]
    # a logger's accelerometers keep gravity: the reader removes it (module docstring)
    base = {**truth, **{c: truth[c] + G for c in CHANNELS}}

    def prop(t):
        with scratch() as d:
            p = d / "log.csv"
            p.write_bytes(t.to_bytes())
            before = snapshot(d)
            print("\n".join(t.log))
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    rec = logger.read_logger(p)
            except InputError as exc:
                msg = str(exc)
                assert "\n" not in msg.strip(), f"multi-line error: {msg!r}"
                assert str(p) in msg, f"the error does not name the file: {msg!r}"
                assert snapshot(d) == before
                o = Outcome([str(p)], 2, "", msg, None, [])
                check_refusal_semantics(t, o)
                return
            except Exception as exc:  # noqa: BLE001
                pytest.fail(f"{t.log}: read_logger raised {exc.__class__.__name__}: {exc} "
                            "instead of one InputError line naming the file")
            notes = " ".join(map(str, rec.notes)) + " ".join(str(w.message) for w in caught)
            n = rec.time_s.size
            assert n >= 2
            for name, v in [("speed_kmh", rec.speed_kmh), ("distance_m", rec.distance_m),
                            *rec.channels.items()]:
                v = np.asarray(v, float)
                assert v.shape == (n,), f"{name}: length {v.shape} != time_s {n}"
                assert np.all(np.isfinite(v)), f"{name}: non-finite values"
            assert np.all(np.diff(rec.time_s) > 0), "time_s not strictly increasing"
            assert np.all(np.diff(rec.distance_m) >= 0), "distance_m decreasing"
            # the decided units must give the true values (the damage only relabels them)
            if family in ("units", "hole", "bom"):
                for c, v in rec.channels.items():
                    if c in truth and v.size == truth[c].size:
                        ref = truth[c] - truth[c].mean()
                        assert np.allclose(v - v.mean(), ref, atol=1e-3 * ref.std()), (
                            f"{t.log}: {c} not in m/s^2 after the reader's unit decision "
                            f"(rms {v.std():.3g}, true {ref.std():.3g}); notes: {notes}")
                if rec.speed_kmh.size == truth["speed_kmh"].size:
                    assert np.allclose(rec.speed_kmh, truth["speed_kmh"], rtol=1e-3), (
                        f"{t.log}: speed not in km/h after the unit decision; notes: {notes}")
                if "time_ms" in t.tags:
                    assert np.allclose(rec.time_s, truth["time_s"], rtol=1e-6) or \
                        re.search(r"\bms\b|millisecond", notes), (
                        f"{t.log}: time_s in ms accepted as s; notes: {notes}")
                assert "time_hole" not in t.tags, (
                    f"{t.log}: a hole in time accepted; notes: {notes}")
            assert "duplicate" not in t.tags, f"{t.log}: a duplicate column name accepted"

    run_property(tier, prop, t=damaged_logger_csv(base, family))


# ============================================================================ profiles
def _profile_csv(x, z, xname="distance_m", zname="elevation_m") -> bytes:
    return (f"{xname},{zname}\n" + "".join(f"{a:.10g},{b:.10g}\n" for a, b in zip(x, z))).encode()


def _profile_nc(x, z, xname="distance_m", xunits="m", zunits="m", zname="elevation_m") -> bytes:
    import xarray as xr

    from roadpipe import io

    ds = xr.Dataset({zname: (xname, z, {"units": zunits})},
                    coords={xname: (xname, x, {"units": xunits})},
                    attrs=io.provenance_attrs("road_profile", {}))
    with scratch() as d:
        ds.to_netcdf(d / "p.nc", engine="h5netcdf")
        return (d / "p.nc").read_bytes()


def _profile_erd(x, z, units="M") -> bytes:
    from roadpipe.physics import formats

    text = formats.format_erd(x, [z], labels=["Left"])
    if units != "M":
        text = re.sub(r"(?m)^(UNITSNAM\s*=?\s*).*$", lambda m: m.group(1) + units, text)
        text = re.sub(r"(?m)^(YUNITS\s*=?\s*).*$", lambda m: m.group(1) + units, text)
    return text.encode()


@st.composite
def damaged_profile(draw, x, z):
    """(suffix, bytes, tags, log): tags 'same' = the same road, whatever the encoding
    (a result must give the reference IRI/class), 'short:<m>' its length."""
    fmt_ = draw(st.sampled_from([".csv", ".nc", ".erd"]))
    what = draw(st.sampled_from(["mm_declared", "mm_named", "coord_name", "tiny", "irregular",
                                 "nan", "backwards", "truncate", "random", "bom", "km_x"]))
    tags, log = set(), [f"{fmt_} profile: {what}"]
    xs, zs = x.copy(), z.copy()
    kw = {}
    if what == "mm_declared":
        zs, tags = z * 1000, {"same"}
        kw = {".csv": {"zname": "elevation_mm"}, ".nc": {"zunits": "mm"},
              ".erd": {"units": "MM"}}[fmt_]
    elif what == "mm_named":
        zs, tags = z * 1000, {"same"}
        kw = {".csv": {"zname": "elevation_mm"}, ".nc": {"zname": "elevation_mm", "zunits": "mm"},
              ".erd": {"units": "MILLIMETRES"}}[fmt_]
    elif what == "km_x":
        xs, tags = x / 1000, {"same"}
        kw = {".csv": {"xname": "distance_km"}, ".nc": {"xunits": "km"}, ".erd": {}}[fmt_]
        if fmt_ == ".erd":
            xs, tags = x, {"same"}
    elif what == "coord_name":
        name = draw(st.sampled_from(["station_m", "x", "distance", "chainage_m", "s"]))
        tags = {"same"}
        kw = {"xname": name} if fmt_ != ".erd" else {}
    elif what == "tiny":
        n = draw(st.integers(0, 120))
        xs, zs = x[:n], z[:n]
        tags = {f"short:{max(n - 1, 0) * 0.25}"}
    elif what == "irregular":
        jit = draw(st.floats(0.0, 0.45))
        rng = np.random.default_rng(draw(st.integers(0, 100)))
        xs = x + jit * 0.25 * rng.uniform(-1, 1, x.size)
        xs[0], xs[-1] = x[0], x[-1]
    elif what == "nan":
        zs[draw(st.integers(0, z.size - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    elif what == "backwards":
        k = draw(st.integers(1, x.size - 2))
        xs[k], xs[k + 1] = xs[k + 1], xs[k]
    if fmt_ == ".csv":
        data = _profile_csv(xs, zs, **kw)
    elif fmt_ == ".nc":
        try:
            data = _profile_nc(xs, zs, **kw)
        except Exception:  # noqa: BLE001 - xarray refuses some damages itself
            data = b"\x89HDF\r\n\x1a\n"
    else:
        try:
            data = _profile_erd(xs, zs, **kw)
        except Exception:  # noqa: BLE001 - the writer refuses non-finite/non-monotonic
            data = _profile_erd(x, z, **kw).replace(b"\nEND", b"\nEN")
    if what == "truncate":
        data = data[: int(len(data) * draw(st.floats(0.0, 0.99)))]
    elif what == "random":
        data = draw(st.binary(min_size=1, max_size=300))
    elif what == "bom":
        data = b"\xef\xbb\xbf" + data
    log.append(f"{sorted(tags)} {len(data)} bytes")
    return Case((fmt_, data, tags, log))


def _check_profile_command(world, command, case):
    fmt_, data, tags, log = case
    x, z = world["profile"]
    with scratch() as d:
        p = d / f"profile{fmt_}"
        p.write_bytes(data)
        before = snapshot(d)
        o = run_cli([command, p, "--json"])
        print("\n".join(log))
        short = [float(t.split(":")[1]) for t in tags if t.startswith("short:")]
        if o.code == 0 and o.exc is None:
            out = strict_json(o.stdout)
            finite_json(out)
            assert snapshot(d) == before, "iri/classify wrote files"
            if command == "iri":
                assert out["iri_m_per_km"] >= 0
                assert len(out["segments_iri_m_per_km"]) == len(out["segment_end_m"])
                assert_strictly_increasing(out["segment_end_m"], "segment_end_m") \
                    if len(out["segment_end_m"]) > 1 else None
                if "same" in tags:
                    assert out["iri_m_per_km"] == pytest.approx(world["ref_iri"], rel=0.02), (
                        f"{log}: the same road gives IRI {out['iri_m_per_km']:.4g} m/km, the "
                        f"reference {world['ref_iri']:.4g} (units misread?)\n" + o.describe())
                if short:
                    assert short[0] > 11.0, f"{log}: IRI of a {short[0]} m profile"
            else:
                assert out["gd_n0_m3"] > 0
                if "same" in tags:
                    assert out["iso_class"] == world["ref_class"]["iso_class"] and \
                        out["gd_n0_m3"] == pytest.approx(world["ref_class"]["gd_n0_m3"],
                                                         rel=0.05), (
                        f"{log}: the same road classified {out['iso_class']} "
                        f"(Gd {out['gd_n0_m3']:.3g}), reference "
                        f"{world['ref_class']['iso_class']} "
                        f"({world['ref_class']['gd_n0_m3']:.3g}) (units misread?)\n" + o.describe())
                if short:
                    # the classification band starts at 0.05 cycles/m: a 20 m wavelength
                    assert short[0] >= 20.0, (
                        f"{log}: a {short[0]} m profile classified (shorter than one "
                        "wavelength of the classification band's lowest wavenumber):\n"
                        + o.describe())
        else:
            assert_refusal(o, [p], {d: before})
            if "bom" in " ".join(log) and fmt_ == ".csv":
                check_refusal_semantics(Table([], [], tags={"bom"}), o)


@pytest.mark.parametrize("tier", TIERS)
@pytest.mark.parametrize("command", ["iri", "classify"])
def test_profile_commands_damaged_profile(world, command, tier):
    x, z = world["profile"]
    run_property(tier, lambda case: _check_profile_command(world, command, case),
                 case=damaged_profile(x, z))


@pytest.mark.parametrize("command", ["iri", "classify"])
@pytest.mark.parametrize("name", ["station_m", "x"])
def test_netcdf_profile_other_coordinate_name(world, command, name):
    """The known case, deterministically."""
    x, z = world["profile"]
    _check_profile_command(world, command, (".nc", _profile_nc(x, z, xname=name), {"same"},
                                            [f".nc profile, coordinate {name}"]))


@pytest.mark.parametrize("command", ["iri", "classify"])
def test_netcdf_profile_in_mm(world, command):
    x, z = world["profile"]
    _check_profile_command(world, command, (".nc", _profile_nc(x, z * 1000, zunits="mm"),
                                            {"same"}, [".nc profile, elevation units mm"]))


@pytest.mark.parametrize("command", ["iri", "classify"])
def test_too_short_profile(world, command):
    x, z = world["profile"]
    n = 40  # 9.75 m
    _check_profile_command(world, command, (".csv", _profile_csv(x[:n], z[:n]),
                                            {f"short:{(n - 1) * 0.25}"}, ["9.75 m csv profile"]))


# ============================================================================ models folders
@st.composite
def damaged_models(draw, kalman: bool):
    files = ["MANIFEST.json", *(["vehicle/calibrated.yaml"] if kalman
                                else ["range_linear/ALL.npz"])]
    target = draw(st.sampled_from(files))
    what = draw(st.sampled_from(["truncate", "flip_byte", "delete", "append", "empty"]
                                + (["nan_json", "drop_key"] if target == "MANIFEST.json" else [])))
    frac = draw(st.floats(0.0, 0.99))
    return target, what, frac


def _damage_file(path: Path, what: str, frac: float):
    data = path.read_bytes()
    if what == "truncate":
        path.write_bytes(data[: int(len(data) * frac)])
    elif what == "flip_byte":
        k = min(int(len(data) * frac), len(data) - 1)
        path.write_bytes(data[:k] + bytes([data[k] ^ 0x5A]) + data[k + 1:])
    elif what == "delete":
        path.unlink()
    elif what == "append":
        path.write_bytes(data + b"\n# extra\n")
    elif what == "empty":
        path.write_bytes(b"")
    elif what == "nan_json":
        m = json.loads(data)
        m["dx_m"] = float("nan")
        path.write_text(json.dumps(m))
    elif what == "drop_key":
        m = json.loads(data)
        key = sorted(m)[int(frac * len(m))]
        del m[key]
        path.write_text(json.dumps(m))


@pytest.mark.parametrize("tier", TIERS)
@pytest.mark.parametrize("route", ["range", "kalman"])
def test_reconstruct_damaged_models_folder(world, route, tier):
    """Every damage leaves the models folder invalid for the route: the command must refuse
    it (one line naming the folder or its file) and write nothing."""
    src = world["kmodels"] if route == "kalman" else world["models"]

    def prop(case):
        target, what, frac = case
        with scratch() as d:
            models = d / "models"
            shutil.copytree(src, models)
            _damage_file(models / target, what, frac)
            if snapshot(models) == snapshot(src):
                return      # the damage changed nothing (e.g. flipping into the same byte)
            inp = d / "drive.csv"
            inp.write_bytes(Table.of(world["timed"], "timed").to_bytes())
            out = d / "out"
            argv = (["--method", "kalman", "--no-selfcal", "--samples", "3"]
                    if route == "kalman" else ["--method", "range"])
            before = {out: {}, models: snapshot(models)}
            o = run_cli(["reconstruct", inp, "--quiet", "--no-figures", *argv, "--models",
                         models, "--out", out])
            print(f"models: {target} {what} {frac:.3f}")
            if o.code == 0 and o.exc is None:
                pytest.fail(f"--models with {target} damaged ({what}) accepted:\n" + o.describe())
            assert_refusal(o, [models], before)

    run_property(tier, prop, case=damaged_models(route == "kalman"))


def test_truncated_manifest_refused_by_kalman(world):
    with scratch() as d:
        models = d / "models"
        shutil.copytree(world["kmodels"], models)
        m = models / "MANIFEST.json"
        m.write_bytes(m.read_bytes()[: len(m.read_bytes()) // 2])
        inp = d / "drive.csv"
        inp.write_bytes(Table.of(world["timed"], "timed").to_bytes())
        out = d / "out"
        o = run_cli(["reconstruct", inp, "--quiet", "--no-figures", "--method", "kalman",
                     "--no-selfcal", "--samples", "3", "--models", models, "--out", out])
        assert_refusal(o, [models], {out: {}})


# ============================================================================ vehicle YAML
def _set_path(d: dict, path, value):
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


def _leaves(d, prefix=()):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, prefix + (k,))
        else:
            yield prefix + (k,)


@st.composite
def damaged_vehicle(draw, base):
    params = json.loads(json.dumps(base))
    what = draw(st.sampled_from(["unknown_key", "wrong_type", "negative_mass", "nan", "huge",
                                 "truncate", "garbage", "not_mapping"]))
    tags = {what}
    leaves = [p for p in _leaves(params) if p[-1] != "name"]   # numeric leaves (name is text)
    if what == "unknown_key":
        where = draw(st.sampled_from([(), ("body",), ("front_axle",)]))
        key = draw(st.sampled_from(["sprung_mass_kgs", "payload_kg", "colour", "tyre_presure"]))
        _set_path(params, where + (key,), 1234.0)
        tags.add(f"key:{key}")
    elif what == "wrong_type":
        _set_path(params, draw(st.sampled_from(leaves)),
                  draw(st.sampled_from(["heavy", [1, 2], {"a": 1}, True, None, "1e3 kg"])))
    elif what == "negative_mass":
        path = draw(st.sampled_from([p for p in leaves if "mass" in p[-1]]))
        value = draw(st.sampled_from([-1.0, 0.0, -65790.0]))
        if path[-1] == "masses_kg":
            value = [value, 6.0, 2.0, 42.5]
        _set_path(params, path, value)
    elif what == "nan":
        path = draw(st.sampled_from([p for p in leaves if p[-1] not in ("name",)]))
        _set_path(params, path, draw(st.sampled_from([float("nan"), float("inf")])))
    elif what == "huge":
        path = draw(st.sampled_from([p for p in leaves if "kg" in p[-1] and p[-1] != "masses_kg"]))
        _set_path(params, path, 1e300)
    text = yaml.safe_dump(params, sort_keys=False)
    if what == "truncate":
        text = text[: int(len(text) * draw(st.floats(0.0, 0.95)))]
    elif what == "garbage":
        text = draw(st.text(max_size=60)) + "\n: - [\n"
    elif what == "not_mapping":
        text = draw(st.sampled_from(["- 1\n- 2\n", "42\n", "~\n", ""]))
    return text, tags


def _check_vehicle_outcome(o: Outcome, f: Path, tags, before):
    if o.code == 0 and o.exc is None:
        assert not tags & {"wrong_type", "negative_mass", "nan", "garbage", "not_mapping"}, (
            f"an invalid vehicle file ({tags}) accepted:\n" + o.describe())
        return True
    assert_refusal(o, [f], before)
    return False


@pytest.mark.parametrize("tier", TIERS)
@pytest.mark.parametrize("command", ["vehicle", "reconstruct", "simulate"])
def test_commands_with_damaged_vehicle_yaml(world, command, tier):
    def prop(case):
        text, tags = case
        with scratch() as d:
            f = d / "truck.yaml"
            f.write_text(text)
            out = d / "out"
            if command == "vehicle":
                before = {d: snapshot(d)}
                o = run_cli(["vehicle", "--vehicle", f, "--json"])
                if _check_vehicle_outcome(o, f, tags, before):
                    res = strict_json(o.stdout)
                    finite_json(res)
                    assert all(m > 0 for m in res["modes_hz"])
            elif command == "simulate":
                before = {d: snapshot(d)}
                o = run_cli(["simulate", world["road_csv"], "--speed-kmh", "40", "--vehicle", f,
                             "--internal-rate-hz", "1000", "--out", d / "acc.csv"])
                if _check_vehicle_outcome(o, f, tags, before):
                    check_csv_table(d / "acc.csv")
            else:
                inp = d / "drive.csv"
                inp.write_bytes(Table.of(world["timed"], "timed").to_bytes())
                before = {out: {}}
                o = run_cli(["reconstruct", inp, "--quiet", "--no-figures", "--method", "kalman",
                             "--no-selfcal", "--samples", "3", "--vehicle", f, "--out", out])
                if _check_vehicle_outcome(o, f, tags, before):
                    check_reconstruction(out, {"profile.csv", "profile.nc", "summary.json"})

    run_property(tier, prop, case=damaged_vehicle(world["vehicle_yaml"]))


def test_unknown_vehicle_key_is_not_ignored_silently(world):
    """A misspelt key (body.sprung_mass_kgs beside sprung_mass_kg) changes nothing in the
    vehicle: taken silently, the user believes the truck heavier than the model is."""
    params = json.loads(json.dumps(world["vehicle_yaml"]))
    params["body"]["sprung_mass_kgs"] = 90000.0
    with scratch() as d:
        f = d / "truck.yaml"
        f.write_text(yaml.safe_dump(params, sort_keys=False))
        o = run_cli(["vehicle", "--vehicle", f, "--json"])
        assert o.code == 2 or "sprung_mass_kgs" in o.stderr, (
            "unknown key body.sprung_mass_kgs accepted without a word:\n" + o.describe())


# ============================================================================ calibrate
@pytest.fixture(scope="module")
def calib_inputs(world):
    """A record over the world's road (distance-logged, 0.25 m) of the truck laden with 0.3
    GVW (an unladen truck puts the payload on its bound 0: refused without --allow-bounds)
    and that road's profile."""
    from roadpipe.physics import vehicle

    x, z = world["profile"]
    truck = vehicle.assemble_lpp(vehicle.load_parameters("haul_truck"), payload_fraction=0.3)
    sim = vehicle.simulate(x, z, SPEED_KMH, truck, antialias="zero_phase")
    return {"distance_m": x, **{c: sim[c] for c in CHANNELS}}, world["road_csv"]


def _calibrate(world, record: Path, profile: Path, models: Path, extra=()):
    return run_cli(["calibrate", record, "--profile", profile, "--models", models, "--json",
                    *extra])


def _check_calibrate(o: Outcome, models: Path, names, before):
    if o.code == 0 and o.exc is None:
        res = strict_json(o.stdout)    # NaN/Infinity refused
        finite_json(res)
        assert (models / "vehicle" / "calibrated.yaml").is_file()
        m = strict_json((models / "MANIFEST.json").read_text())
        assert m["vehicle"]["file"] == "vehicle/calibrated.yaml"
        assert not [h for h in hidden(models) if not h.endswith(".lock")], hidden(models)
    else:
        assert_refusal(o, names, before)


@pytest.mark.parametrize("extra", [(), ("--no-offset",)], ids=["offset", "no-offset"])
def test_calibrate_json_is_strict(world, calib_inputs, extra):
    cols, profile = calib_inputs
    with scratch() as d:
        rec = d / "cal.csv"
        rec.write_bytes(Table.of(cols, "spaced").to_bytes())
        models = d / "models"
        o = _calibrate(world, rec, profile, models, ("--speed-kmh", "40", *extra))
        _check_calibrate(o, models, [rec, profile], {models: {}})


@pytest.mark.parametrize("tier", TIERS)
def test_calibrate_damaged_inputs(world, calib_inputs, tier):
    cols, profile = calib_inputs
    x, z = world["profile"]

    def prop(which, t, pcase):
        with scratch() as d:
            rec = d / "cal.csv"
            prof = d / "road.csv"
            if which == "record":
                rec.write_bytes(t.to_bytes())
                prof.write_bytes(_profile_csv(x, z))
                log = t.log
            else:
                rec.write_bytes(Table.of(cols, "spaced").to_bytes())
                prof = d / f"road{pcase[0]}"
                prof.write_bytes(pcase[1])
                log = pcase[3]
            models = d / "models"
            o = _calibrate(world, rec, prof, models, ("--speed-kmh", "40"))
            print(log)
            _check_calibrate(o, models, [rec if which == "record" else prof], {models: {}})

    run_property(tier, prop, which=st.sampled_from(["record", "profile"]),
                 t=damaged_record(cols, "spaced", "cells") | damaged_record(cols, "spaced", "order"),
                 pcase=damaged_profile(x, z))


# ============================================================================ SIGKILL
def _long_record(world, path: Path, repeats: int):
    """The distance-logged record tiled ``repeats`` times (a long drive at 40 km/h)."""
    cols = world["spaced"]
    n = cols["distance_m"].size
    dx = 0.25
    x = np.arange(n * repeats) * dx
    data = {"distance_m": x, **{c: np.tile(cols[c], repeats) for c in CHANNELS}}
    with open(path, "w") as fh:
        fh.write(",".join(data) + "\n")
        np.savetxt(fh, np.column_stack(list(data.values())), delimiter=",", fmt="%.9g")


def _fully_parses(path: Path):
    import xarray as xr

    name = path.name
    if name == "profile.csv":
        check_csv_table(path)
    elif name == "profile.nc":
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            ds.load()
    elif name == "summary.json":
        strict_json(path.read_text())
    elif name.endswith(".png"):
        from PIL import Image

        with Image.open(path) as im:
            im.load()
    elif name == "profile.erd":
        from roadpipe.physics import formats

        formats.read_erd(path)


@pytest.mark.slow   # a 15 s subprocess; test_careless_inputs checks the rerun's sweep in-process
def test_sigkill_while_writing_leaves_no_half_file_and_rerun_cleans_up(world):
    """SIGKILL `roadpipe reconstruct` while it writes (a hidden temporary is in --out): no
    final-named file may be half-written, and a rerun into the same --out succeeds and leaves
    no hidden temporary."""
    with scratch() as d:
        inp = d / "long.csv"
        _long_record(world, inp, 60)        # ~9 km: seconds of writing (figures, erd, nc)
        out = d / "out"
        argv = [sys.executable, "-m", "roadpipe", "reconstruct", str(inp), "--quiet",
                "--method", "range", "--models", str(world["models"]), "--speed-kmh", "40",
                "--profile-format", "erd", "--out", str(out)]
        killed_during_write = False
        for attempt in range(3):
            shutil.rmtree(out, ignore_errors=True)
            proc = subprocess.Popen(argv, cwd=d, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.PIPE)
            seen = False
            deadline = time.monotonic() + 300
            while proc.poll() is None and time.monotonic() < deadline:
                if out.is_dir() and any(n.startswith(".") for n in os.listdir(out)):
                    time.sleep(0.05 * attempt)      # later attempts: deeper into the write
                    seen = True
                    os.kill(proc.pid, signal.SIGKILL)
                    break
                time.sleep(0.002)
            proc.wait()
            proc.stderr.close()
            if seen and proc.returncode == -signal.SIGKILL:
                killed_during_write = True
                break
        assert killed_during_write, "could not catch the command while writing"
        for name in os.listdir(out):
            if not name.startswith("."):
                try:
                    _fully_parses(out / name)
                except Exception as exc:  # noqa: BLE001
                    pytest.fail(f"final-named {name} half-written after SIGKILL: "
                                f"{exc.__class__.__name__}: {exc}")
        left = hidden(out)
        r = subprocess.run(argv, cwd=d, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        names = set(os.listdir(out))
        assert not hidden(out), (f"hidden temporaries after the rerun: {hidden(out)} (left by "
                                 f"the killed run: {left})")
        assert names == {"profile.csv", "profile.nc", "summary.json", "profile.png", "psd.png",
                         "profile.erd"}, names
        for name in names:
            _fully_parses(out / name)
