"""The range look-ahead network (issue 11): a TappedDelayNetwork over the whole speed range,
speed as an input channel or as the linear model's basis; files without pickle."""
import numpy as np
import pytest

from roadpipe.reconstruction import reconstructors
from roadpipe.reconstruction import readers
from roadpipe.physics import road, vehicle

TAPS = [[-6.0, 8.0, 1.0]]
TRUCK = vehicle.assemble_lpp()
CHANNELS = ("accel_sprung_mps2", "accel_front_axle_mps2")


def _drive(seed, speed_kmh, length=128.0):
    x, z = road.synthesize_profile(length, 0.25, road.gd_n0("C"), seed)
    sim = vehicle.simulate(x, z, speed_kmh, TRUCK, antialias="zero_phase")
    v = np.full(x.size, speed_kmh) if np.ndim(speed_kmh) == 0 else speed_kmh
    rec = readers.DriveRecord(x, {c: sim[c] for c in CHANNELS}, v)
    return rec, sim["road_front_m"]


@pytest.fixture(scope="module")
def training():
    drives = [_drive(200 + i, v) for i, v in enumerate((25.0, 50.0, 75.0))]
    return [d[0] for d in drives], [d[1] for d in drives]


def _fit(training, speed_input, **kw):
    recs, targets = training
    return reconstructors.RangeNetwork.fit(recs, targets, channels=list(CHANNELS), taps_m=TAPS,
                                           speed_input=speed_input, hidden=2, epochs=4, seed=3,
                                           speed_basis={"centre_kmh": 50.0, "scale_kmh": 30.0,
                                                        "degree": 2},
                                           training={"threads": 1}, **kw)


@pytest.mark.parametrize("speed_input", ["channel", "basis"])
def test_file_round_trip_and_tamper_detection(training, tmp_path, speed_input):
    model, rec = _fit(training, speed_input)
    assert rec.attrs["family"] == "range_lookahead" and rec.sizes["epoch"] == 5
    assert reconstructors.REGISTRY["range_lookahead"] is reconstructors.RangeNetwork
    n_feat = 3 if speed_input == "channel" else 6
    assert model.net.n_channels == n_feat and model.channels == CHANNELS
    path = model.save(tmp_path / "ALL.npz")
    back = reconstructors.load(path)
    assert isinstance(back, reconstructors.RangeNetwork) and back.speed_input == speed_input
    test, _ = _drive(11, 42.0)
    out = model.reconstruct(test)
    assert np.isfinite(out).sum() > 0.8 * out.size
    np.testing.assert_array_equal(back.reconstruct(test), out)
    info = back.info()
    assert info["speed_range_kmh"] == [25.0, 75.0] and info["window_samples"] == [24, 32]
    assert back.input_delays == model.input_delays and back.protocols == ("range_lookahead",)
    assert back.metadata["speeds_kmh"] == [25.0, 75.0]
    np.testing.assert_array_equal(back.input_min, model.input_min)
    assert back.input_min.shape == (2,)
    with np.load(path, allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    bad = dict(data, weights=data["weights"] * 1.01)
    np.savez(tmp_path / "bad.npz", **bad)
    with pytest.raises(ValueError, match="SHA-256"):
        reconstructors.load(tmp_path / "bad.npz")


def test_a_linear_model_file_is_not_a_network(training, tmp_path):
    recs, targets = training
    lin, _ = reconstructors.RangeLinear.fit(recs, targets, channels=list(CHANNELS), taps_m=TAPS,
                                            speed_basis={"centre_kmh": 50.0, "scale_kmh": 30.0,
                                                         "degree": 1})
    path = lin.save(tmp_path / "lin.npz")
    with pytest.raises(ValueError):
        reconstructors.RangeNetwork.load(path)


@pytest.mark.parametrize("speed_input", ["channel", "basis"])
def test_the_speed_input_changes_the_output(training, speed_input):
    model, _ = _fit(training, speed_input)
    test, _ = _drive(12, 40.0)
    other = readers.DriveRecord(test.distance_m, test.channels, np.full(test.distance_m.size, 70.0))
    a, b = model.reconstruct(test), model.reconstruct(other)
    ok = np.isfinite(a)
    assert np.all(np.isfinite(b[ok]))
    assert np.max(np.abs(a[ok] - b[ok])) > 1e-3 * np.std(a[ok])


def test_bad_options_are_refused(training):
    with pytest.raises(ValueError, match="speed_input"):
        _fit(training, "both")
    model, _ = _fit(training, "channel")
    test, _ = _drive(13, 40.0)
    coarse = readers.DriveRecord(test.distance_m[::2], {c: a[::2] for c, a in test.channels.items()},
                                        test.speed_kmh[::2])
    with pytest.raises(ValueError, match="spacing"):
        model.reconstruct(coarse)
