"""`roadpipe reconstruct` on several files or a glob (issue 13, "4. Scale"): one folder per file
under --out, the models loaded once, a refused file alone (one line, no folder), the rest done.

A module fixture fits a small range model (one RangeLinear for every speed, ``--method
range``) on 8 simulated drives and writes three short user records (distance_m, speed_kmh and
the two acceleration channels).
"""
import json
import re
import shutil

import numpy as np
import pytest

from roadpipe.applications import cli
from roadpipe import io
from roadpipe.applications import outputs
from roadpipe.reconstruction import store

CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")
ASSESSMENT = {"classify_band_cpm": [0.05, 1.0], "welch_nperseg": 256, "iri_segment_m": 20.0,
              "observable_band_m": [1.0, 50.0]}
NAMES = ("drive_a", "drive_b", "drive_c")


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from roadpipe.reconstruction import reconstructors
    from roadpipe.reconstruction import readers
    from roadpipe.physics import road, vehicle

    tmp = tmp_path_factory.mktemp("many")
    truck = vehicle.assemble_lpp()
    noise = np.random.default_rng(5)
    recs, targets = [], []
    for i, v in enumerate(np.linspace(25.0, 75.0, 8)):
        x, z = road.synthesize_profile(384.0, 0.25, road.gd_n0("BCD"[i % 3]), 700 + i)
        sim = vehicle.simulate(x, z, v, truck, antialias="zero_phase")
        chans = {c: sim[c] + 0.02 * np.std(sim[c]) * noise.standard_normal(x.size)
                 for c in CHANNELS}
        recs.append(readers.DriveRecord(x, chans, np.full(x.size, v)))
        targets.append(sim["road_front_m"])
    model, _ = reconstructors.RangeLinear.fit(
        recs, targets, channels=list(CHANNELS), taps_m=[[-6.0, 8.0, 0.5]],
        speed_basis={"centre_kmh": 50.0, "scale_kmh": 30.0, "degree": 2})
    models = tmp / "models"
    (models / "range_linear").mkdir(parents=True)
    model.save(models / "range_linear" / "ALL.npz")
    store.write_manifest(models, ASSESSMENT)

    inputs = tmp / "in"
    inputs.mkdir()
    for k, (name, v) in enumerate(zip(NAMES, (35.0, 50.0, 65.0))):
        x, z = road.synthesize_profile(320.0, 0.25, road.gd_n0("C"), 900 + k)
        sim = vehicle.simulate(x, z, v, truck, antialias="zero_phase")
        io.write_csv_columns(inputs / f"{name}.csv", {"distance_m": x,
                                                       "speed_kmh": np.full(x.size, v),
                                                       **{c: sim[c] for c in CHANNELS}})
    return models, inputs


def _main(capsys, *args):
    status = cli.main(["reconstruct", "--quiet", "--method", "range", *map(str, args)])
    return status, capsys.readouterr()


def _complete(folder):
    names = sorted(p.name for p in folder.iterdir())
    assert names == sorted(outputs.OUTPUT_FILES), names   # no temporaries left either


@pytest.mark.slow
def test_several_files_one_folder_each_same_as_one_by_one(setup, tmp_path, capsys):
    models, inputs = setup
    files = [inputs / f"{n}.csv" for n in NAMES]
    status, cap = _main(capsys, *files, "--models", models, "--out", tmp_path / "batch")
    assert status == 0 and cap.err == "", cap.err
    assert sorted(p.name for p in (tmp_path / "batch").iterdir()) == list(NAMES)
    for n in NAMES:
        _complete(tmp_path / "batch" / n)
    # one file alone: --out is the folder itself (the single-file rule, unchanged)
    status, _ = _main(capsys, files[1], "--models", models, "--out", tmp_path / "single")
    assert status == 0
    _complete(tmp_path / "single")
    one, many = tmp_path / "single", tmp_path / "batch" / NAMES[1]
    assert (one / "profile.csv").read_bytes() == (many / "profile.csv").read_bytes()
    assert json.loads((one / "summary.json").read_text()) == \
        json.loads((many / "summary.json").read_text())


def test_malformed_file_among_three_fails_alone(setup, tmp_path, capsys):
    models, inputs = setup
    bad = tmp_path / "drive_bad.csv"   # drive_b's file with a row cut short by the logger
    lines = (inputs / "drive_b.csv").read_text().splitlines()
    lines[500] = lines[500].rsplit(",", 2)[0] + ",oops"
    bad.write_text("\n".join(lines) + "\n")
    files = [inputs / "drive_a.csv", bad, inputs / "drive_c.csv"]
    out = tmp_path / "out"
    status, cap = _main(capsys, *files, "--models", models, "--out", out)
    assert status != 0
    lines = cap.err.strip().splitlines()
    assert len(lines) == 2, lines
    assert lines[0].startswith("roadpipe reconstruct: error: ") and str(bad) in lines[0], lines
    assert lines[1] == "roadpipe reconstruct: error: 1 of 3 files refused"
    assert not (out / "drive_bad").exists()
    assert sorted(p.name for p in out.iterdir()) == ["drive_a", "drive_c"]
    _complete(out / "drive_a")
    _complete(out / "drive_c")


def test_glob_pattern(setup, tmp_path, capsys):
    models, inputs = setup
    out = tmp_path / "out"
    # the pattern as a quoted shell argument arrives: unexpanded
    status, cap = _main(capsys, inputs / "drive_*.csv", "--models", models, "--out", out)
    assert status == 0, cap.err
    assert sorted(p.name for p in out.iterdir()) == list(NAMES)
    # a pattern is a batch even when it matches one file: OUT/<stem>/, not OUT itself
    status, _ = _main(capsys, inputs / "drive_[b].csv", "--models", models, "--out", tmp_path / "one")
    assert status == 0 and [p.name for p in (tmp_path / "one").iterdir()] == ["drive_b"]
    status, cap = _main(capsys, inputs / "nothing_*.csv", "--models", models,
                        "--out", tmp_path / "none")
    assert status == 2 and len(cap.err.strip().splitlines()) == 1
    assert "nothing_*.csv: no file matches" in cap.err and not (tmp_path / "none").exists()


def test_same_stem_twice_is_refused_before_any_work(setup, tmp_path, capsys):
    models, inputs = setup
    other = tmp_path / "elsewhere"
    other.mkdir()
    shutil.copy(inputs / "drive_a.csv", other / "drive_a.csv")
    out = tmp_path / "out"
    status, cap = _main(capsys, inputs / "drive_a.csv", other / "drive_a.csv", "--models", models,
                        "--out", out)
    assert status == 2 and len(cap.err.strip().splitlines()) == 1
    assert "would both write" in cap.err and not out.exists()


def test_models_loaded_once_per_batch(setup, tmp_path, capsys, monkeypatch):
    models, inputs = setup
    calls = []
    real = store.load_model_set

    def counting(models_dir, family):
        calls.append((str(models_dir), family))
        return real(models_dir, family)

    monkeypatch.setattr(store, "load_model_set", counting)
    store.clear_model_cache()
    # in this process (--jobs 1): a worker process of --jobs N loads once in its own cache
    status, _ = _main(capsys, inputs / "*.csv", "--models", models, "--out", tmp_path / "out",
                      "--jobs", 1)
    assert status == 0 and calls == [(str(models), "range_linear")]
    # a model file replaced after it was cached is read and checked again: refused by SHA-256
    copy = tmp_path / "models"
    shutil.copytree(models, copy)
    assert _main(capsys, inputs / "drive_a.csv", "--models", copy, "--out", tmp_path / "o1")[0] == 0
    assert len(calls) == 2
    target = copy / "range_linear" / "ALL.npz"
    data = bytearray(target.read_bytes())
    data[-1] ^= 1
    target.write_bytes(bytes(data))
    status, cap = _main(capsys, inputs / "drive_a.csv", "--models", copy, "--out", tmp_path / "o2")
    assert status == 2 and "SHA-256" in cap.err and len(calls) == 3
    store.clear_model_cache()


def test_no_figures_writes_the_data_files_only_and_the_same_data(setup, tmp_path, capsys):
    """--no-figures: profile.csv, profile.nc and summary.json, no PNG; the same profile and
    summary as with the figures (the figures are only drawn, nothing is computed for them)."""
    models, inputs = setup
    src = inputs / f"{NAMES[0]}.csv"
    full, bare = tmp_path / "full", tmp_path / "bare"
    assert _main(capsys, src, "--models", models, "--out", full)[0] == 0
    assert _main(capsys, src, "--models", models, "--out", bare, "--no-figures")[0] == 0
    assert sorted(p.name for p in bare.iterdir()) == ["profile.csv", "profile.nc", "summary.json"]
    assert {"profile.png", "psd.png"} <= {p.name for p in full.iterdir()}
    assert (full / "profile.csv").read_text() == (bare / "profile.csv").read_text()
    a, b = (json.loads((d / "summary.json").read_text()) for d in (full, bare))
    assert a["iri_m_per_km"] == b["iri_m_per_km"] and a["segments_iri_m_per_km"] == b["segments_iri_m_per_km"]


# ----------------------------------------------------------------------------- --jobs
def _loud(capsys, *args):
    """The command without --quiet (progress bar off: stderr is not a terminal)."""
    status = cli.main(["reconstruct", "--method", "range", *map(str, args)])
    return status, capsys.readouterr()


def _tree(root):
    return {str(p.relative_to(root)): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_parallel_outputs_are_the_serial_outputs_byte_for_byte(setup, tmp_path, capsys):
    """--jobs 2 (a pool of worker processes) writes the same files as --jobs 1, figures included,
    and prints the per-file result lines in input order."""
    models, inputs = setup
    files = [inputs / f"{n}.csv" for n in NAMES]
    serial, parallel = tmp_path / "serial", tmp_path / "parallel"
    s1, c1 = _loud(capsys, *files, "--models", models, "-o", serial, "--jobs", 1)
    s2, c2 = _loud(capsys, *files, "--models", models, "-o", parallel, "--jobs", 2)
    assert s1 == s2 == 0, (c1.err, c2.err)
    a, b = _tree(serial), _tree(parallel)
    assert sorted(a) == sorted(b) and len(a) == len(NAMES) * len(outputs.OUTPUT_FILES)
    assert all(a[k] == b[k] for k in a), [k for k in a if a[k] != b[k]]
    assert c1.out.replace(str(serial), "OUT") == c2.out.replace(str(parallel), "OUT")
    assert [line.rsplit("/", 1)[-1] for line in c2.out.splitlines()] == list(NAMES)


def test_summary_line_counts_files_and_km(setup, tmp_path, capsys):
    models, inputs = setup
    out = tmp_path / "out"
    status, cap = _loud(capsys, inputs / "drive_*.csv", "--models", models, "-o", out,
                        "--jobs", 2, "--no-figures")
    assert status == 0, cap.err
    last = cap.err.strip().splitlines()[-1]
    m = re.fullmatch(r"roadpipe reconstruct: 3 files, 3 done, 0 refused, ([0-9.]+) km of road in "
                     r"([0-9.]+) s \(([0-9.]+|inf) km/s\) -> (.+)/<file stem>/", last)
    assert m, last
    spans = [json.loads((out / n / "summary.json").read_text())["reconstructed_span_m"]
             for n in NAMES]
    assert float(m.group(1)) == pytest.approx(sum(b - a for a, b in spans) / 1000.0, abs=0.05)
    assert m.group(4) == str(out)


def test_refused_file_listed_while_the_others_complete_in_parallel(setup, tmp_path, capsys):
    models, inputs = setup
    bad = tmp_path / "drive_bad.csv"   # a header only: no samples to reconstruct
    bad.write_text((inputs / "drive_b.csv").read_text().splitlines()[0] + "\n")
    files = [inputs / "drive_a.csv", bad, inputs / "drive_c.csv"]
    out = tmp_path / "out"
    status, cap = _loud(capsys, *files, "--models", models, "-o", out, "--jobs", 2, "--no-figures")
    assert status == 2
    err = cap.err.strip().splitlines()
    assert sum(line.startswith("roadpipe reconstruct: error: ") and str(bad) in line
               for line in err) == 1, err
    assert re.match(r"roadpipe reconstruct: 3 files, 2 done, 1 refused, [0-9.]+ km of road",
                    err[-2]), err
    assert err[-1] == "roadpipe reconstruct: error: 1 of 3 files refused"
    assert sorted(p.name for p in out.iterdir()) == ["drive_a", "drive_c"]
    for n in ("drive_a", "drive_c"):
        assert sorted(p.name for p in (out / n).iterdir()) == ["profile.csv", "profile.nc",
                                                              "summary.json"]


@pytest.mark.parametrize("jobs", ["0", "-1"])
def test_jobs_below_one_is_refused_in_one_line(setup, tmp_path, capsys, jobs):
    models, inputs = setup
    out = tmp_path / "out"
    status, cap = _main(capsys, inputs / "drive_*.csv", "--models", models, "-o", out,
                        "--jobs", jobs)
    assert status == 2 and not out.exists()
    assert cap.err.strip() == (f"roadpipe reconstruct: error: --jobs must be a whole number >= 1 "
                               f"(1: in this process), got {jobs}")


def test_check_jobs_and_default_jobs():
    from roadpipe.applications import reconstruct

    assert reconstruct.check_jobs(3) == 3 and reconstruct.default_jobs() >= 1
    for bad in (0, -2, 1.5, True, "2"):
        with pytest.raises(io.InputError, match="--jobs must be"):
            reconstruct.check_jobs(bad)


@pytest.mark.slow
@pytest.mark.skipif("fork" not in __import__("multiprocessing").get_all_start_methods(),
                    reason="the crash is planted by a patch that only forked workers inherit")
def test_a_worker_that_dies_refuses_its_own_file_only(setup, tmp_path, monkeypatch):
    """A file whose worker process dies (os._exit: killed, out of memory) breaks the pool; the
    files it took down with it are run again alone and done, the killer alone is refused."""
    import multiprocessing
    import os

    from roadpipe.applications import reconstruct

    models, inputs = setup
    real = reconstruct.run

    def dying(path, folder, **kw):
        if "drive_b" in str(path):
            os._exit(3)
        return real(path, folder, **kw)

    monkeypatch.setattr(reconstruct, "run", dying)
    monkeypatch.setattr(reconstruct, "_pool_context", lambda: multiprocessing.get_context("fork"))
    out = tmp_path / "out"
    seen = []
    items = reconstruct.run_many([inputs / f"{n}.csv" for n in NAMES], out, jobs=2,
                                 on_result=lambda it: seen.append(it["input"].stem),
                                 models_dir=models, method="range", figures=False)
    assert seen == list(NAMES)
    assert [it["error"] is None for it in items] == [True, False, True]
    assert "worker process died" in items[1]["error"]
    assert str(inputs / "drive_b.csv") in items[1]["error"]
    assert sorted(p.name for p in out.iterdir()) == ["drive_a", "drive_c"]
