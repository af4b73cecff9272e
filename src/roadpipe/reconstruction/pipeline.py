"""The one pipeline from a record to a reconstruction and its assessment — what
``roadpipe reconstruct``, the survey and the workflow's rule ``reconstruct`` all call, the
composing layer (as pvlib's ModelChain) that alone knows the order of the steps:

1. :func:`to_grid` — a record as read (:class:`roadpipe.reconstruction.readers.Record`) onto
   the method's spacing, the speed at every station (:func:`roadpipe.reconstruction.readers.resample`);
   a workflow dataset's drives are on the grid already
   (:func:`roadpipe.applications.experiment.drive_records`).
2. :func:`reconstruct_record` — the method's :class:`roadpipe.reconstruction.methods.Reconstructor`
   (built by :func:`roadpipe.reconstruction.methods.build` with the same settings everywhere):
   its checks, then the profile.
3. :func:`assess_reconstruction` — ISO 8608 class, IRI per record and per segment and the
   depressions of the reconstructed span; a method that reports its own IRI (the posterior
   draws of the Kalman route) keeps the mean profile's values under ``mean_profile``.
"""

from __future__ import annotations

import numpy as np

from roadpipe.io import InputError
from roadpipe.physics import assess, defects
from roadpipe.reconstruction.methods import Reconstruction, Reconstructor
from roadpipe.reconstruction.readers import DriveRecord, Record, resample
from roadpipe.reconstruction.store import ASSESSMENT_DEFAULTS



def to_grid(record: Record, dx_m: float) -> tuple[DriveRecord, str | None]:
    """A record as read, on the uniform spacing ``dx_m`` with the speed at every station.

    The accelerations go through :func:`roadpipe.reconstruction.readers.resample` (zero-phase
    anti-alias filter when downsampling, nothing when the record is already at ``dx_m``), the
    speed linearly; a stop's samples merge into one station at (about) 0 km/h.

    Returns
    -------
    (DriveRecord, note)
        ``note`` says what the resampling did (None: nothing).
    """
    try:
        x, chans, note = resample(record.distance_m, {**record.channels,
                                                      "speed_kmh": record.sample_speed_kmh}, dx_m)
    except InputError as exc:   # name the record's file
        source = record.source.get("input_file")
        raise InputError(f"{source}: {exc}" if source else str(exc)) from None
    v = np.maximum(chans.pop("speed_kmh"), 0.0)
    mask = stretch_mask(x, record.masked)
    return DriveRecord(x, chans, v, nominal_speed_kmh=float(record.speed_kmh),
                       antialias="zero_phase", source=record.source, mask=mask,
                       mask_reasons=list(record.masked)), note


def resampling_is_routine(record: Record, dx_m: float) -> bool:
    """Whether putting ``record`` on the ``dx_m`` grid (:func:`to_grid`) is a routine note
    rather than a warning: True for a record finer than the grid (median step between its
    distinct positions below ``dx_m``), which is low-passed and sampled as the models'
    training drives were -- every time-logged drive (a 200 Hz IMU at 60 km/h is 0.08 m apart)
    goes through it, nothing to act on; False for one as coarse as the grid or coarser, which
    is interpolated only, so wavelengths shorter than two of its steps are missing from the
    profile (say so where a user reads warnings)."""
    x = np.unique(np.asarray(record.distance_m, dtype=float))
    steps = np.diff(x)
    return bool(steps.size and float(np.median(steps)) < dx_m * (1 - 1e-6))


def stretch_mask(distance_m, stretches) -> np.ndarray | None:
    """Stations of ``distance_m`` inside any stretch ``{"start_m", "end_m", ...}`` (True);
    None when there is none."""
    if not stretches:
        return None
    x = np.asarray(distance_m, dtype=float)
    mask = np.zeros(x.size, dtype=bool)
    for s in stretches:
        mask |= (x >= float(s["start_m"])) & (x <= float(s["end_m"]))
    return mask


def reconstruct_record(record: DriveRecord, reconstructor: Reconstructor,
                       true_profile=None) -> Reconstruction:
    """The record's reconstruction by one method.

    ``true_profile`` [m] on the record's stations is given only to a method that reads the
    truth (``open_loop``, ``persistence``: protocols for reproducing the paper) and is refused
    for every other: an honest method must not see it.

    Raises
    ------
    roadpipe.io.InputError
        One line naming what the record lacks for this method (a channel, the speed range,
        the units, the length).
    """
    m = reconstructor.method
    if true_profile is not None and not m.reads_true_profile:
        raise ValueError(f"{m.name} does not read the true profile; it must not be given one")
    return reconstructor.reconstruct(record, true_profile)


def finite_span(z) -> slice:
    """The slice from the first to the last finite value of ``z`` (empty: none)."""
    ok = np.flatnonzero(np.isfinite(z))
    return slice(int(ok[0]), int(ok[-1]) + 1) if ok.size else slice(0, 0)


def assess_profile(distance_m, elevation_m, dx_m: float, segment_m: float, assessment: dict) -> dict:
    """ISO 8608 class, Gd(n0), PSD, IRI (whole and per segment) and depressions of a profile.

    A profile with gaps (NaN at masked stations) is assessed over its finite runs: the IRI
    of each run long enough for the 11 m initialisation, overall their length-weighted mean
    and per segment NaN where the segment is masked (:func:`roadpipe.physics.assess.iri_of_runs`);
    the PSD, Gd(n0) and class from Welch's periodograms over the runs of at least
    ``welch_nperseg`` samples (:func:`roadpipe.physics.assess.welch_psd_runs`); the
    depressions run by run. A profile without such runs is an InputError.
    """
    band = tuple(assessment["classify_band_cpm"])
    nperseg = int(assessment["welch_nperseg"])
    z = np.asarray(elevation_m, dtype=float)
    if not np.isfinite(z).all():
        return _assess_gapped(np.asarray(distance_m, float), z, dx_m, segment_m, band, nperseg)
    n, g = assess.welch_psd(elevation_m, dx_m, nperseg=nperseg)   # classify_profile's, once
    gd = assess.fit_gd_n0(n, g, band_cpm=band)
    iri = assess.iri(elevation_m, dx_m, segment_m=segment_m)
    return {
        "iso_class": assess.iso_class_of(gd), "gd_n0_m3": gd,
        "iri_m_per_km": iri["iri_m_per_km"],
        "segments_iri_m_per_km": [float(v) for v in iri["segments_iri_m_per_km"]],
        "segment_end_m": [float(distance_m[0] + e) for e in iri["segment_end_m"]],
        "n_cpm": n, "psd_m3": g, "band_cpm": band,
        "defects": defects.detect_depressions(distance_m, elevation_m, dx_m),
    }


def _assess_gapped(x, z, dx_m, segment_m, band, nperseg) -> dict:
    """:func:`assess_profile` of a profile NaN at masked stations."""
    iri = assess.iri_of_runs(z, dx_m, segment_m=segment_m)
    if not np.isfinite(iri["iri_m_per_km"]):
        raise InputError(f"no unmasked stretch of {assess.iri_min_samples(dx_m) * dx_m:g} m to "
                         "assess (the IRI's 11 m initialisation): the profile is masked too often")
    try:
        n, g = assess.welch_psd_runs(z, dx_m, nperseg=nperseg)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    gd = assess.fit_gd_n0(n, g, band_cpm=band)
    found = []
    for r in assess.finite_runs(z, assess.iri_min_samples(dx_m)):
        try:
            found += defects.detect_depressions(x[r], z[r], dx_m)
        except ValueError:   # a run too short for the detector's high-pass
            continue
    return {
        "iso_class": assess.iso_class_of(gd), "gd_n0_m3": gd,
        "iri_m_per_km": iri["iri_m_per_km"],
        "segments_iri_m_per_km": [float(v) for v in iri["segments_iri_m_per_km"]],
        "segment_end_m": [float(x[0] + e) for e in iri["segment_end_m"]],
        "n_cpm": n, "psd_m3": g, "band_cpm": band, "defects": found,
        "iri_runs_m": [[float(x[a]), float(x[b - 1])] for a, b in iri["runs"]],
    }


def assess_reconstruction(record: DriveRecord, reconstruction: Reconstruction, segment_m: float,
                          assessment: dict | None = None) -> tuple[slice, dict]:
    """:func:`assess_profile` of the reconstruction's finite span.

    A reconstruction that reports its own IRI (``reconstruction.iri``) keeps it: the result's
    ``iri_m_per_km``, ``segments_iri_m_per_km`` and ``segment_end_m`` are the method's, the
    profile's own values move to ``mean_profile``.

    Returns
    -------
    (span, result)
        ``span`` the slice of the record's stations assessed.
    """
    assessment = {**ASSESSMENT_DEFAULTS, **dict(assessment or {})}
    z = reconstruction.elevation_m
    span = finite_span(z)
    x = record.distance_m[span]
    if x.size < 2:
        raise InputError(f"{reconstruction.protocol}: no reconstructed station to assess")
    result = assess_profile(x, z[span], record.dx_m, segment_m, assessment)
    if reconstruction.iri is not None:
        iv = reconstruction.iri
        result["mean_profile"] = {k: result[k] for k in ("iso_class", "gd_n0_m3", "iri_m_per_km",
                                                          "segments_iri_m_per_km")}
        result.update(iri_m_per_km=float(iv["iri_m_per_km"]),
                      segments_iri_m_per_km=[s["median"] for s in iv["segments"]],
                      segment_end_m=list(iv["segment_end_m"]))
    return span, result
