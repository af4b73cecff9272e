"""Every registered method through one contract (scikit-learn's ``check_estimator`` idea):
built from saved models (or a vehicle file) -> reconstruct a record -> built again from the
files -> the same profile; a record it cannot use is refused with one line; a method that reads
the truth refuses to run without it, and an honest one refuses to be given it."""
import shutil

import numpy as np
import pytest

from roadpipe.io import InputError
from roadpipe.physics import road, vehicle
from roadpipe.reconstruction import methods, pipeline, store
from roadpipe.reconstruction.readers import DriveRecord

import test_reconstruct as tr

#: Trains every family's small models and runs every method (about 2 min): the full suite's.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory):
    """A models directory with every trained family: the small narx and lookahead networks and
    the range model of test_reconstruct, and linear inverses per class and speed."""
    from roadpipe.applications import simulation, training

    d = tr.build_models(tmp_path_factory.mktemp("all_models"))
    tr.build_range_models(d)
    # the range bound: the same kind of model (here on the same drives; the workflow trains it
    # on the simulator's exact truck and range_linear on the nominal one)
    (d / "range_linear_true_vehicle").mkdir()
    shutil.copyfile(d / "range_linear" / "ALL.npz", d / "range_linear_true_vehicle" / "ALL.npz")
    params = vehicle.load_parameters()
    linear_cfg = {"channels": ["accel_sprung_mps2"], "taps_m": [[-5.0, 10.0, 0.25]], "ridge": "gcv"}
    (d / "linear").mkdir()
    for i, cls in enumerate(tr.CLASSES):
        roads = simulation.training_roads(cls, ["lower", "upper"], 2000 + i, tr.ROAD_CFG)
        resp = simulation.drive(roads, "bound", list(tr.SPEEDS), params, tr.SIM_CFG)
        for s in tr.SPEEDS:
            model, _ = training.train_network("linear", roads, resp, linear_cfg, tr.TRAINING, [s])
            from roadpipe.estimators import linear

            linear.save_linear(model, d / "linear" / f"{cls}_{s}kmh.npz")
    store.write_manifest(d, tr.ASSESSMENT)
    return d


@pytest.fixture(scope="module")
def drive():
    """An unladen class C drive at 40 km/h (off the grid speeds), 512 m, both channels, and its
    truth."""
    x, z = road.synthesize_profile(512.0, 0.25, road.gd_n0("C"), 777)
    sim = vehicle.simulate(x, z, 40.0, vehicle.assemble_lpp(payload_fraction=0.0),
                           antialias="zero_phase")
    chans = {c: sim[c] for c in ("accel_sprung_mps2", "accel_front_axle_mps2")}
    return DriveRecord(x, chans, np.full(x.size, 40.0), payload_fraction=0.0), sim["road_front_m"]


#: Band R (1-50 m) floors of the small test models on this drive where they sit below the
#: default 0.5 (the contract is not an accuracy test; these only catch a broken method).
FLOOR = {"closed_loop": 0.05,   # measured 0.134: the paper's network fed its own estimates
         "lookahead": 0.3}     # measured 0.401: one channel, 4 hidden units, 40 epochs


def _build(m, models_dir, loaded: bool):
    """The method's reconstructor: from the manifest (as the command loads it) or from the
    files themselves (as the workflow does)."""
    if m.layout == "none":
        return methods.build(m.name)
    if m.layout == "vehicle":
        params = vehicle.load_parameters()
        return methods.build(m.name, vehicle_params=params,
                             kalman_settings=methods.KalmanSettings(samples=8, selfcal_segment_m=128.0))
    if loaded:
        ms = store.load_model_set(models_dir, m.family)
    else:
        files = sorted((models_dir / m.family).glob("*.npz"))
        ms = store.model_set_from_files(m.family, files, tr.ASSESSMENT)
    return methods.build(m.name, model_set=ms, allow_extrapolation=True)


@pytest.mark.parametrize("m", methods.REGISTRY, ids=lambda m: m.name)
def test_every_method_keeps_the_contract(m, models_dir, drive):
    record, truth = drive
    truth_arg = truth if m.reads_true_profile else None
    first = pipeline.reconstruct_record(record, _build(m, models_dir, loaded=True), truth_arg)
    again = pipeline.reconstruct_record(record, _build(m, models_dir, loaded=False), truth_arg)
    assert first.protocol == m.name
    np.testing.assert_array_equal(first.elevation_m, again.elevation_m)
    z = first.elevation_m
    assert z.shape == record.distance_m.shape
    ok = np.isfinite(z)
    assert ok.sum() > 0.8 * z.size
    # the profile is a reconstruction of the road (or, for the baselines, the road itself)
    from roadpipe.physics import assess

    r = assess.pearson_r(assess.bandpass(z[ok], 0.25, (1.0, 50.0)),
                         assess.bandpass(truth[ok], 0.25, (1.0, 50.0)))
    print(f"{m.name}: band R {r:.3f}")
    assert np.isfinite(r) and r > FLOOR.get(m.name, 0.5), (m.name, r)
    span, result = pipeline.assess_reconstruction(record, first, 20.0, tr.ASSESSMENT)
    assert result["iri_m_per_km"] > 0 and result["iso_class"] in "ABCDEFGH"
    assert m.name in methods.FAMILY_PROTOCOLS[m.family]


@pytest.mark.parametrize("m", methods.REGISTRY, ids=lambda m: m.name)
def test_every_method_refuses_a_record_it_cannot_use_in_one_line(m, models_dir, drive):
    record, truth = drive
    rec = _build(m, models_dir, loaded=True)
    if m.reads_true_profile:
        with pytest.raises(InputError) as exc:
            pipeline.reconstruct_record(record, rec)              # no truth given
        assert "\n" not in str(exc.value) and "TRUE" in str(exc.value)
        return
    with pytest.raises(ValueError):                                 # honest: never the truth
        pipeline.reconstruct_record(record, rec, true_profile=truth)
    bare = DriveRecord(record.distance_m, {"accel_pitch_radps2": record.channels["accel_sprung_mps2"]},
                       record.speed_kmh, payload_fraction=record.payload_fraction)
    with pytest.raises(InputError) as exc:
        pipeline.reconstruct_record(bare, rec)
    msg = str(exc.value)
    assert "\n" not in msg and "accel_" in msg, msg


def test_the_registry_is_the_one_list():
    names = [m.name for m in methods.REGISTRY]
    assert len(set(names)) == len(names)
    assert set(methods.FAMILIES) == {m.family for m in methods.REGISTRY}
    assert set(methods.DEFAULT_PROTOCOLS) == {m.command for m in methods.REGISTRY if m.command}
    assert methods.DEFAULT_METHOD in methods.DEFAULT_PROTOCOLS
    # what reads the truth, or is a bound, is never offered to users
    for m in methods.REGISTRY:
        assert (m.command is None) == (not m.honest), m.name
    assert set(store.FAMILY_LOADERS) == {m.family for m in methods.REGISTRY if m.needs_models}
