"""The one pipeline from a record on the grid to a reconstruction and its assessment
(ISO class, IRI, defects): what ``roadpipe reconstruct``, the survey and the workflow call.
"""

from __future__ import annotations

import numpy as np


def _finite_span(z) -> slice:
    ok = np.flatnonzero(np.isfinite(z))
    return slice(int(ok[0]), int(ok[-1]) + 1) if ok.size else slice(0, 0)


def assess_profile(distance_m, elevation_m, dx_m: float, segment_m: float, assessment: dict) -> dict:
    """ISO 8608 class, Gd(n0), PSD, IRI (whole and per segment) and depressions of a profile."""
    from roadpipe.physics import assess, defects

    band = tuple(assessment["classify_band_cpm"])
    nperseg = int(assessment["welch_nperseg"])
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
