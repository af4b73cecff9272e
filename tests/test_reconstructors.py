"""The reconstruction layer (issue 11): records with a speed at every sample, the range linear
reconstructor (speed-varying FIR), files without pickle."""
import numpy as np
import pytest

from roadpipe.physics import assess, road, vehicle
from roadpipe.reconstruction import reconstructors
from roadpipe.reconstruction import readers

TAPS = [[-6.0, 8.0, 0.25]]
TRUCK = vehicle.assemble_lpp()


def _drive(seed, speed_kmh, length=256.0):
    x, z = road.synthesize_profile(length, 0.25, road.gd_n0("C"), seed)
    sim = vehicle.simulate(x, z, speed_kmh, TRUCK, antialias="zero_phase")
    rec = readers.DriveRecord(x, {"accel_sprung_mps2": sim["accel_sprung_mps2"],
                                         "accel_front_axle_mps2": sim["accel_front_axle_mps2"]},
                                     np.full(x.size, speed_kmh))
    return rec, sim["road_front_m"]


def _band_r(est, true):
    ok = np.isfinite(est)
    return assess.pearson_r(assess.bandpass(est[ok], 0.25), assess.bandpass(true[ok], 0.25))


@pytest.fixture(scope="module")
def training():
    speeds = np.random.default_rng(1).uniform(20.0, 80.0, 16)
    drives = [_drive(100 + i, v, length=512.0) for i, v in enumerate(speeds)]
    return [d[0] for d in drives], [d[1] for d in drives]


def _fit(training, degree, channels=("accel_sprung_mps2", "accel_front_axle_mps2")):
    recs, targets = training
    return reconstructors.RangeLinear.fit(recs, targets, channels=list(channels), taps_m=TAPS,
                                          speed_basis={"centre_kmh": 50.0, "scale_kmh": 30.0,
                                                       "degree": degree})


def test_record_checks_its_speed_and_lengths():
    x = np.arange(10) * 0.25
    with pytest.raises(ValueError, match="speed_kmh"):
        readers.DriveRecord(x, {"a": np.zeros(10)}, np.r_[np.ones(9), -1.0])
    with pytest.raises(ValueError, match="channel a"):
        readers.DriveRecord(x, {"a": np.zeros(9)}, 50.0)
    rec = readers.DriveRecord(x, {"a": np.zeros(10)}, 50.0)
    assert rec.speed_kmh.shape == (10,) and rec.dx_m == pytest.approx(0.25)
    with pytest.raises(ValueError, match="lacks channel"):
        rec.inputs(["b"])


@pytest.mark.slow
def test_weights_that_vary_with_speed_beat_one_fir_off_the_training_speeds(training):
    """Measured: one FIR for all speeds 0.19 / 0.76 / 0.75 band R at 27 / 58 / 73 km/h, cubic
    speed-varying weights 0.93 / 0.93 / 0.94 (16 training drives at 20-80 km/h)."""
    one, _ = _fit(training, 0)
    varying, rec = _fit(training, 3)
    assert 20.0 <= rec.attrs["speed_min_kmh"] < rec.attrs["speed_max_kmh"] <= 80.0
    for seed, v in ((7, 27.0), (8, 58.0), (9, 73.0)):
        test, true = _drive(seed, v)
        r_one, r_var = _band_r(one.reconstruct(test), true), _band_r(varying.reconstruct(test), true)
        assert r_var > r_one + 0.01, (v, r_one, r_var)
        assert r_var > 0.9, (v, r_var)


def test_file_round_trip_and_tamper_detection(training, tmp_path):
    model, _ = _fit(training, 2)
    path = model.save(tmp_path / "ALL.npz")
    back = reconstructors.load(path)
    assert isinstance(back, reconstructors.RangeLinear)
    test, _ = _drive(11, 42.0)
    np.testing.assert_array_equal(back.reconstruct(test), model.reconstruct(test))
    assert back.info()["speed_range_kmh"] == list(model.speed_range_kmh)
    assert back.info()["window_samples"] == [24, 32]
    with np.load(path, allow_pickle=False) as f:
        data = {k: f[k] for k in f.files}
    data["weights"] = data["weights"] * 1.01
    np.savez(tmp_path / "bad.npz", **data)
    with pytest.raises(ValueError, match="SHA-256"):
        reconstructors.load(tmp_path / "bad.npz")


def test_reconstruct_refuses_another_spacing(training):
    model, _ = _fit(training, 1, channels=("accel_sprung_mps2",))
    x = np.arange(400) * 0.5
    rec = readers.DriveRecord(x, {"accel_sprung_mps2": np.zeros(400)}, 50.0)
    with pytest.raises(ValueError, match="spacing"):
        model.reconstruct(rec)


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="unknown reconstructor kind"):
        reconstructors.fit("nonsense", [], [], {})


def test_fast_fir_equals_the_design_matrix_prediction(training):
    from roadpipe.reconstruction.reconstructors import _fir_apply

    model, _ = _fit(training, 2)
    test, _ = _drive(12, 47.0)
    feats = model._features(test)
    ref = model.inner.predict(feats)
    fast = _fir_apply(feats, model.offsets, model.inner.weights)
    np.testing.assert_allclose(fast, ref, rtol=1e-10, atol=1e-12)
    assert np.array_equal(np.isnan(fast), np.isnan(ref))


def test_amplitude_gains_undo_a_known_band_gain():
    """A profile whose 0.5-1 cycles/m content was doubled gets gains ~0.5 there, ~1 elsewhere,
    and applying them restores the PSD."""
    from roadpipe.physics import assess

    x, z = road.synthesize_profile(1024.0, 0.25, road.gd_n0("C"), 3)
    edges = reconstructors.AMPLITUDE_BANDS_CPM
    boosted = reconstructors.apply_gains(z, 0.25, np.where((edges[:-1] >= 0.5) & (edges[1:] <= 1.0), 2.0, 1.0))
    gains = reconstructors.amplitude_gains([boosted], [z], 0.25)
    centres = np.sqrt(edges[:-1] * edges[1:])
    inside = (centres > 0.6) & (centres < 0.9)
    outside = (centres < 0.3) & (centres > 0.03)
    assert np.allclose(gains[inside], 0.5, atol=0.08) and np.allclose(gains[outside], 1.0, atol=0.08)
    fixed = reconstructors.apply_gains(boosted, 0.25, gains)
    assert abs(assess.iri(fixed, 0.25) / assess.iri(z, 0.25) - 1) < 0.05 < abs(assess.iri(boosted, 0.25) / assess.iri(z, 0.25) - 1)


def test_payload_proxy_reads_the_payload_from_the_accelerations():
    """Drives of one road at several payloads: the proxy (body/axle rms ratio in 2-8 Hz and
    the speed) fitted on some drives estimates the payload of others within 0.08 GVW."""
    x, z = road.synthesize_profile(512.0, 0.25, road.gd_n0("C"), 31)
    recs = []
    for i, (p, v) in enumerate([(p, v) for p in (0.0, 0.15, 0.3, 0.45) for v in (30.0, 50.0, 70.0)]):
        sim = vehicle.simulate(x, z, v, vehicle.assemble_lpp(payload_fraction=p), antialias="zero_phase")
        recs.append(readers.DriveRecord(
            x, {c: sim[c] for c in ("accel_sprung_mps2", "accel_front_axle_mps2")}, v, payload_fraction=p))
    proxy = reconstructors.PayloadProxy.fit(recs[::2])
    errors = [abs(proxy.estimate(r) - r.payload_fraction) for r in recs[1::2]]
    assert max(errors) < 0.08, errors
    with pytest.raises(ValueError, match="payload of every training drive"):
        reconstructors.PayloadProxy.fit([readers.DriveRecord(x, recs[0].channels, 50.0)])


def test_log_speed_basis_is_zero_at_the_centre_and_one_at_centre_plus_scale(training, tmp_path):
    """The ``log_speed`` variable: s = ln(v / c) / ln((c + k) / c), so s(c) = 0, s(c + k) = 1,
    and equal speed RATIOS get equal steps (s(c^2 / v) = -s(v)); it survives a file round trip
    and a model saved without the key loads as ``speed``."""
    recs, targets = training
    model, _ = reconstructors.RangeLinear.fit(
        recs, targets, channels=["accel_sprung_mps2"], taps_m=TAPS,
        speed_basis={"centre_kmh": 40.0, "scale_kmh": 40.0, "degree": 2, "variable": "log_speed"})
    s = model.speed_variable([40.0, 80.0, 20.0])
    np.testing.assert_allclose(s, [0.0, 1.0, -1.0], atol=1e-12)
    assert model.info()["speed_basis"]["variable"] == "log_speed"
    back = reconstructors.load(model.save(tmp_path / "ALL.npz"))
    assert back.variable == "log_speed"
    test, _ = _drive(11, 42.0)
    np.testing.assert_array_equal(back.reconstruct(test), model.reconstruct(test))
    linear_basis, _ = _fit(training, 1, channels=("accel_sprung_mps2",))
    assert linear_basis.variable == "speed"
    np.testing.assert_allclose(linear_basis.speed_variable([50.0, 80.0]), [0.0, 1.0])
    with pytest.raises(ValueError, match="speed_basis.variable"):
        reconstructors.RangeLinear.fit(recs, targets, channels=["accel_sprung_mps2"], taps_m=TAPS,
                                       speed_basis={"centre_kmh": 40.0, "scale_kmh": 40.0,
                                                    "degree": 2, "variable": "kmh"})
