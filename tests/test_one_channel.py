"""One accelerometer: the range models of each channel set a logger gives (both, body only,
front axle only), picked by the channels the record has, named in summary.json with the
model's validation accuracy; the Kalman route on one channel."""
import json

import numpy as np
import pytest

import test_reconstruct as tr
from roadpipe.applications import cli, reconstruct
from roadpipe.physics import assess, road, vehicle
from roadpipe.reconstruction import readers, reconstructors, store

SETS = store.RANGE_CHANNEL_SETS
#: Band R floors on the test drive (measured: both 0.92, body 0.63, front axle 0.86; the
#: models' own validation medians 0.92, 0.68, 0.83: the body alone sees least of the short waves).
FLOOR = {"both": 0.85, "body": 0.5, "front_axle": 0.75}


@pytest.fixture(scope="module")
def one_channel_models(tmp_path_factory):
    """A range model per channel set on the same 12 drives (class C, 20-80 km/h, 2 % noise;
    taps -6..+8 m), each scored on 4 validation drives as train_range.py scores it, the
    medians in its metadata; then the manifest."""
    truck = vehicle.assemble_lpp()
    noise = np.random.default_rng(5)

    def drives(n, seed0, rng):
        recs, targets = [], []
        for i, v in enumerate(np.random.default_rng(rng).uniform(20.0, 80.0, n)):
            x, z = road.synthesize_profile(512.0, 0.25, road.gd_n0("C"), seed0 + i)
            sim = vehicle.simulate(x, z, v, truck, antialias="zero_phase")
            chans = {c: sim[c] + 0.02 * np.std(sim[c]) * noise.standard_normal(x.size)
                     for c in tr.RANGE_CHANNELS}
            recs.append(readers.DriveRecord(x, chans, np.full(x.size, v)))
            targets.append(sim["road_front_m"])
        return recs, targets

    train, targets = drives(12, 100, 1)
    val, val_true = drives(4, 900, 2)
    models = tmp_path_factory.mktemp("one_channel_models")
    (models / "range_linear").mkdir()
    scores = {}
    for name, (file, channels) in SETS.items():
        model, _ = reconstructors.RangeLinear.fit(
            train, targets, channels=list(channels), taps_m=tr.RANGE_TAPS,
            speed_basis={"centre_kmh": 50.0, "scale_kmh": 30.0, "degree": 3})
        rs, errs = [], []
        for rec, true in zip(val, val_true):
            est = model.reconstruct(rec)
            ok = np.isfinite(est)
            rs.append(assess.pearson_r(assess.bandpass(est[ok], 0.25), assess.bandpass(true[ok], 0.25)))
            errs.append(100 * abs(assess.iri(est[ok], 0.25) / assess.iri(true[ok], 0.25) - 1))
        model.metadata["validation"] = {"drives": 4, "r_band_median": float(np.median(rs)),
                                        "iri_error_pct_median": float(np.median(errs))}
        scores[name] = model.metadata["validation"]
        model.save(models / "range_linear" / file)
    store.write_manifest(models, tr.ASSESSMENT)
    return models, scores


@pytest.fixture(scope="module")
def drive_csvs(tmp_path_factory):
    """A 30-60-30 km/h drive over a fresh class C road (200 Hz, time-logged), as three CSVs:
    both channels, body only, front axle only."""
    tmp = tmp_path_factory.mktemp("one_channel_drive")
    x, z = road.synthesize_profile(512.0, 0.25, road.gd_n0("C"), 4242)
    sim = vehicle.simulate_drive(x, z, vehicle.assemble_lpp(), 45.0 - 15.0 * np.cos(2 * np.pi * x / 512.0),
                                 log_rate_hz=200.0)
    base = {"time_s": sim["time_s"], "speed_kmh": sim["speed_kmh"]}
    out = {}
    for name, (_, channels) in SETS.items():
        out[name] = tr._table(tmp / f"{name}.csv", {**base, **{c: sim[c] for c in channels}})
    return out, (x, z)


def test_the_manifest_lists_every_channel_set_with_its_validation(one_channel_models):
    models, scores = one_channel_models
    files = json.loads((models / "MANIFEST.json").read_text())["families"]["range_linear"]["files"]
    assert sorted(files) == sorted(f"range_linear/{f}" for f, _ in SETS.values())
    for name, (file, channels) in SETS.items():
        entry = files[f"range_linear/{file}"]
        assert entry["channels"] == list(channels) and entry["iso_class"] == "ALL"
        assert entry["validation"] == scores[name]


@pytest.mark.parametrize("name", list(SETS))
def test_the_record_is_reconstructed_by_the_model_of_its_channels(one_channel_models, drive_csvs,
                                                                   name, tmp_path):
    """Both channels -> ALL.npz; body only -> ALL_body.npz; front axle only ->
    ALL_front_axle.npz; the summary names the set, its file and its validation accuracy."""
    models, scores = one_channel_models
    paths, truth = drive_csvs
    out = tmp_path / "out"
    assert cli.main(["reconstruct", "--quiet", str(paths[name]), "--method", "range",
                     "--models", str(models), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    file, channels = SETS[name]
    assert s["channel_set"] == {"name": name, "channels": list(channels),
                                "file": f"range_linear/{file}", "validation": scores[name]}
    assert s["model"]["files"] == [f"range_linear/{file}"] and s["channels"] == list(channels)
    r = tr._band_r(tr._profile(out), truth)
    assert r > FLOOR[name], r      # one channel reads less of the road than two
    assert np.isfinite(s["iri_m_per_km"]) and s["masked"]["stations"] == 0


def test_a_one_channel_record_without_its_model_names_what_is_there(drive_csvs, tmp_path, capsys):
    """A models directory with the both-channel model only: a body-only record is refused
    naming the missing channel and the channel sets the directory has."""
    models = tr.build_range_models(tmp_path / "models")
    paths, _ = drive_csvs
    status, err = tr.fails(capsys, paths["body"], "--method", "range", "--models", models,
                           "--out", tmp_path / "out")
    assert "accel_front_axle_mps2" in err and "accel_sprung_mps2 + accel_front_axle_mps2" in err, err


@pytest.mark.parametrize("name", ["body", "front_axle"])
def test_the_kalman_route_runs_on_one_channel(drive_csvs, name, tmp_path):
    paths, truth = drive_csvs
    s = reconstruct.run(paths[name], tmp_path / "k", method="kalman", protocol="kalman",
                        models_dir=tmp_path / "none", samples=8, figures=False)
    assert s["model"]["channels"] == list(SETS[name][1]) and s["channels"] == list(SETS[name][1])
    assert np.isfinite(s["iri_m_per_km"]) and s["masked"]["stations"] == 0
    true_iri = assess.iri(truth[1], 0.25)
    assert s["iri_m_per_km"] == pytest.approx(true_iri, rel=0.5)
