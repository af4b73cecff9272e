"""Passes registered to each other: each pass's reconstructed profile over a link, placed by
its GPS stationing to within metres, aligned to the link's reference to within centimetres by
cross-correlating band-passed profiles.

* :func:`align_profiles` — the offset [m] and distance scale that best map one profile onto
  another, with the quality of the match (peak correlation, sharpness, overlap).
* :func:`register_link` — every pass over one link aligned to the link's reference: first
  the best pass (the one the others agree with most), then the mean of the aligned passes
  with the pass itself left out; passes below the quality thresholds are reported with a
  reason and not used; the frame is then put at the passes' consensus (their mean offset and
  mean scale are the GPS stationing's, whose errors average out), not the reference pass's.

The map of a pass's GPS station s [m] to its registered station is
``centre + offset_m + scale * (s - centre)``, ``centre`` the link's middle station: the offset
is the correction at the middle of the link, the scale the drive's distance scale relative to
the consensus (an odometer or GPS speed 0.3 % long gives scale 0.997).

Method (:func:`align_profiles`): both profiles band-passed to ``band_m`` (default 1-20 m:
the waveband every reconstruction carries well; longer waves are weakly observable, shorter
ones are where a reconstruction is noisiest), edges trimmed, onto the link's grid; for each
scale on a grid of steps that move the profile's ends by at most a quarter sample, the
normalised cross-correlation over every lag within ``search_m`` (masked: only where both have
data, Padfield 2012's FFT form); the best (scale, lag) refined by a parabola through its
neighbours in lag and in scale. Quality: ``correlation`` the peak's Pearson correlation over
the overlap; ``sharpness`` the peak less the highest correlation more than ``side_m`` from it
(a periodic or featureless road, or the wrong road, has no single clear peak).

The distance scale is the pass's against the others'. The wheelbase-delay estimate
(:func:`roadpipe.estimators.selfcal.estimate_distance_scale`, ``roadpipe reconstruct
--distance-scale auto``) is a record's absolute scale from its accelerations alone, for a
record without GPS; here every pass has GPS, whose stationing errors average out over the
passes, so the consensus sets the absolute frame and the profiles give each pass's scale
against it, without a vehicle model.

Measured (``bench/bench_fleet_fusion.py``: 4 seeds, 60 passes of 3 km each by four cars, REAL
range-model reconstructions, GPS 5 m at 1 Hz map-matched; links 430-800 m): of 1253 pieces
1219 aligned (32 overlapped the reference by less than 80 m — a pass that only clips a link —
and 2 had a peak correlation below 0.5); their GPS stationing was off by 0.94 m rms (median
piece); registered, each pass's station error about the link's common offset (the passes
registered *to each other*) 0.094 m rms median, 0.19 m p90, 0.12 m over all samples; against
the true stations (the consensus frame's own error included) 0.20 m median, 0.43 m p90,
0.26 m over all samples.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.interpolate import CubicSpline

from roadpipe.fleet.passes import PassPiece
from roadpipe.io import InputError
from roadpipe.physics import assess

#: Waveband [m] the profiles are correlated on.
BAND_M = (1.0, 20.0)
#: Half-width [m] of the offset search about the GPS stationing.
SEARCH_M = 25.0
#: Largest distance-scale error searched (|scale - 1|).
MAX_SCALE_ERROR = 0.01
#: A pass aligns when its peak correlation, sharpness and overlap reach these.
MIN_CORRELATION = 0.5
MIN_SHARPNESS = 0.2
MIN_OVERLAP_M = 80.0
#: Distance [m] from the peak beyond which the runner-up peak is looked for.
SIDE_M = 1.5
#: Metres trimmed off each end of a band-passed piece (the filter's edge transient).
TRIM_M = 5.0
#: Reference kept beyond the stations a profile can reach [m] before band-passing it.
CROP_MARGIN_M = 30.0


@dataclass(frozen=True)
class Alignment:
    """How a profile maps onto a reference: ``offset_m`` [m] at ``centre_m``, ``scale``,
    ``correlation`` (Pearson, band-passed, over ``overlap_m`` [m]), ``sharpness`` (peak less
    the runner-up more than :data:`SIDE_M` away)."""

    offset_m: float
    scale: float
    correlation: float
    sharpness: float
    overlap_m: float
    centre_m: float

    def station(self, station_m) -> np.ndarray:
        """Registered station [m] of stations ``station_m`` [m] of the aligned profile."""
        return self.centre_m + self.offset_m + self.scale * (np.asarray(station_m, float)
                                                             - self.centre_m)


def _banded(station_m, elevation_m, dx_m, band_m, trim_m):
    """Band-passed elevations (NaN where the input is NaN or within ``trim_m`` of an end or a
    gap), on the piece's own stations."""
    z = np.asarray(elevation_m, float)
    ok = np.isfinite(z)
    if ok.sum() < 8:
        return np.full(z.shape, np.nan)
    filled = np.where(ok, z - np.mean(z[ok]), 0.0)
    out = assess.bandpass(filled, dx_m, band_m)
    k = int(round(trim_m / dx_m))
    bad = ~ok
    if k > 0:
        bad = np.convolve(bad.astype(float), np.ones(2 * k + 1), mode="same") > 0
        bad[:k] = True
        bad[-k:] = True
    out[bad] = np.nan
    return out


class _Reference:
    """A reference profile's transforms, kept for masked normalised cross-correlation
    (Padfield 2012) against many profiles."""

    def __init__(self, a, nfft):
        self.nfft = nfft
        ma = np.isfinite(a).astype(float)
        a0 = np.nan_to_num(a)
        self.fm, self.fa, self.faa = (np.fft.rfft(v, nfft) for v in (ma, a0, a0 * a0))

    def ncc(self, b, min_n):
        """rho[t]: Pearson correlation of a[i + t] with b[i] over where both have data (NaN:
        none); n[t] that overlap's count."""
        nfft = self.nfft
        mb = np.isfinite(b).astype(float)
        b0 = np.nan_to_num(b)
        gm, gb, gbb = (np.conj(np.fft.rfft(v, nfft)) for v in (mb, b0, b0 * b0))
        n, sa, sb, saa, sbb, sab = (np.fft.irfft(x, nfft) for x in (
            self.fm * gm, self.fa * gm, self.fm * gb, self.faa * gm, self.fm * gbb,
            self.fa * gb))
        n = np.rint(n)
        return _rho(n, sa, sb, saa, sbb, sab, min_n), n


def _ncc_direct(a, b, lags, min_n):
    """:meth:`_Reference.ncc` at ``lags`` only, summed directly (cheaper than the transforms
    for a few lags: the fine search's +-2 m): the same sums, the same rho and overlap."""
    ma, mb = np.isfinite(a), np.isfinite(b)
    a0, b0 = np.where(ma, a, 0.0), np.where(mb, b, 0.0)
    k = int(np.max(np.abs(lags))) if lags.size else 0
    pad = np.zeros(k)
    win = np.lib.stride_tricks.sliding_window_view
    # row j: a[i + lags[j]] for i = 0..N-1 (zero outside a)
    A = win(np.concatenate([pad, a0, pad]), a.size)[lags + k]
    M = win(np.concatenate([pad, ma.astype(float), pad]), a.size)[lags + k]
    mbf = mb.astype(float)
    n = np.rint(M @ mbf)
    sa, sb = A @ mbf, M @ b0
    saa, sbb, sab = (A * A) @ mbf, M @ (b0 * b0), A @ b0
    return _rho(n, sa, sb, saa, sbb, sab, min_n), n


#: At most this many lags, :func:`align_profiles` sums the correlation directly.
DIRECT_MAX_LAGS = 33


def _rho(n, sa, sb, saa, sbb, sab, min_n):
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = sab - sa * sb / n
        va, vb = saa - sa * sa / n, sbb - sb * sb / n
        rho = cov / np.sqrt(va * vb)
    rho[(n < min_n) | ~np.isfinite(rho)] = -1.0
    return rho


def _parabola(ym, y0, yp) -> float:
    """Vertex offset (in steps, within +-0.5) of the parabola through three equally spaced
    values with the middle one highest."""
    den = ym - 2 * y0 + yp
    return float(np.clip(0.5 * (ym - yp) / den, -0.5, 0.5)) if den < 0 else 0.0


def align_profiles(ref_station_m, ref_elevation_m, station_m, elevation_m, dx_m: float = 0.25,
                   search_m: float = SEARCH_M, max_scale_error: float = MAX_SCALE_ERROR,
                   band_m=BAND_M, centre_m: float | None = None,
                   min_overlap_m: float = MIN_OVERLAP_M, fine_scales: bool = True) -> Alignment:
    """The offset and distance scale that map a profile onto a reference profile.

    Parameters
    ----------
    ref_station_m, ref_elevation_m : array_like
        The reference [m]: uniformly spaced stations at ``dx_m``, elevations (NaN: no data).
    station_m, elevation_m : array_like
        The profile to align [m]: increasing stations (by its GPS stationing), elevations.
    dx_m : float
        The reference's sample spacing [m].
    search_m : float
        Offsets within +- this [m] of the given stationing are searched.
    max_scale_error : float
        Scales within 1 +- this are searched.
    band_m : (float, float)
        Waveband [m] correlated.
    centre_m : float, optional
        Station [m] the offset is given at (default: the middle of the reference).
    min_overlap_m : float
        Lags with less overlap than this [m] are not considered.
    fine_scales : bool
        After the coarse scale grid (steps moving the profile's ends by one sample), search a
        grid four times finer about its best (default); False: the parabola through the
        coarse grid's best and its neighbours alone (half the work).

    Returns
    -------
    Alignment
        ``station`` maps the profile's stations to the reference's.
    """
    rs = np.asarray(ref_station_m, float)
    s = np.asarray(station_m, float)
    if rs.size < 8 or s.size < 8:
        raise InputError("align_profiles: each profile needs at least 8 samples")
    if not (dx_m > 0 and search_m > 0 and 0 <= max_scale_error < 0.2):
        raise InputError("align_profiles: need dx_m > 0, search_m > 0, 0 <= max_scale_error < 0.2")
    centre = float(0.5 * (rs[0] + rs[-1]) if centre_m is None else centre_m)
    ref_z = np.asarray(ref_elevation_m, float)
    # only the reference the profile can reach (a piece is often shorter than its link): the
    # transforms' length, the cost, follows the piece; CROP_MARGIN_M keeps the band-pass's
    # edge transient outside the stations searched
    ends = [centre + k * (e - centre) for k in (1 - max_scale_error, 1 + max_scale_error)
            for e in (s[0], s[-1])]
    lo = int(max(0, np.floor((min(ends) - search_m - CROP_MARGIN_M - rs[0]) / dx_m)))
    hi = int(min(rs.size, np.ceil((max(ends) + search_m + CROP_MARGIN_M - rs[0]) / dx_m) + 1))
    if hi - lo >= 8:
        rs, ref_z = rs[lo:hi], ref_z[lo:hi]
    a = _banded(rs, ref_z, dx_m, band_m, TRIM_M)
    ds = float(np.median(np.diff(s)))
    b_own = _banded(s, elevation_m, ds, band_m, TRIM_M)
    lag_max = int(np.ceil(search_m / dx_m))
    nfft = int(2 ** np.ceil(np.log2(rs.size + 2 * lag_max + 8)))
    half = max(abs(s[0] - centre), abs(s[-1] - centre), 1.0)
    lags = np.arange(-lag_max, lag_max + 1)
    min_n = int(min_overlap_m / dx_m)
    fa = _Reference(a, nfft) if lags.size > DIRECT_MAX_LAGS else None

    def scan(scales):
        table = np.full((scales.size, lags.size), -1.0)
        overlap = np.zeros_like(table)
        for i, k in enumerate(scales):
            # the profile resampled onto the reference's grid as if its stations were scaled
            b = np.interp(rs, centre + k * (s - centre), b_own, left=np.nan, right=np.nan)
            if fa is None:
                table[i], overlap[i] = _ncc_direct(a, b, lags, min_n)
            else:
                rho, n = fa.ncc(b, min_n)
                table[i], overlap[i] = rho[lags % nfft], n[lags % nfft]
        return table, overlap

    # coarse scales (the ends move by up to one sample per step), then fine about the best
    coarse = dx_m / half
    scales = (1.0 + np.arange(-max_scale_error, max_scale_error + 0.5 * coarse, coarse)
              if max_scale_error > coarse else np.array([1.0]))
    table, overlap = scan(scales)
    if (fine_scales or scales.size == 1) and max_scale_error > 0:
        best = scales[np.unravel_index(int(np.argmax(table)), table.shape)[0]]
        fine = 0.25 * dx_m / half
        scales = best + np.arange(-coarse, coarse + 0.5 * fine, fine) if scales.size > 1 \
            else 1.0 + np.arange(-max_scale_error, max_scale_error + 0.5 * fine, fine)
        if scales.size == 0:
            scales = np.array([1.0])
        table, overlap = scan(scales)
    i, j = np.unravel_index(int(np.argmax(table)), table.shape)
    peak = float(table[i, j])
    dj = _parabola(table[i, j - 1], peak, table[i, j + 1]) if 0 < j < lags.size - 1 else 0.0
    di = _parabola(table[i - 1, j], peak, table[i + 1, j]) if 0 < i < scales.size - 1 else 0.0
    far = np.abs(lags - lags[j]) * dx_m > SIDE_M
    runner = float(table[i, far].max()) if far.any() else -1.0
    scale = float(scales[i] + di * (scales[1] - scales[0] if scales.size > 1 else 0.0))
    offset = float((lags[j] + dj) * dx_m)
    return Alignment(offset, scale, peak, peak - max(runner, 0.0),
                     float(overlap[i, j] * dx_m), centre)


@dataclass(frozen=True)
class Registration:
    """One pass over one link registered: ``pass_id``, ``vehicle_id``, ``link_id``; its
    :class:`Alignment` to the link's consensus frame; ``aligned`` and, if not, the
    ``reason`` it was not fused."""

    pass_id: str
    vehicle_id: str
    link_id: str
    alignment: Alignment
    aligned: bool
    reason: str = ""

    def station(self, station_m) -> np.ndarray:
        """Registered station [m] of the pass's GPS stations [m]."""
        return self.alignment.station(station_m)


def on_grid(piece: PassPiece, alignment: Alignment, grid_m: np.ndarray) -> np.ndarray:
    """A piece's elevations [m] at the link grid's stations [m] once aligned: a cubic spline
    through its samples (linear interpolation would low-pass its short waves, and so its IRI,
    by up to 30 % at 1 m), NaN off the piece and where it has NaN."""
    x = alignment.station(piece.station_m)
    z = np.asarray(piece.elevation_m, float)
    g = np.asarray(grid_m, float)
    ok = np.isfinite(z)
    out = np.full(g.shape, np.nan)
    if ok.sum() < 4:
        return out
    inside = (g >= x[0]) & (g <= x[-1])
    out[inside] = CubicSpline(x[ok], z[ok])(g[inside])
    if not ok.all():      # where the piece has a gap, the grid has one too
        gap = np.interp(g[inside], x, (~ok).astype(float)) > 0
        out[np.flatnonzero(inside)[gap]] = np.nan
    return out


def _quality_reason(al: Alignment, min_correlation, min_sharpness, min_overlap_m) -> str:
    if al.overlap_m < min_overlap_m:
        return f"overlap {al.overlap_m:.0f} m < {min_overlap_m:g} m with the link's reference"
    if al.correlation < min_correlation:
        return (f"peak correlation {al.correlation:.2f} < {min_correlation:g} with the link's "
                "reference (another road, or a reconstruction that failed)")
    if al.sharpness < min_sharpness:
        return (f"correlation peak not sharp: {al.sharpness:.2f} < {min_sharpness:g} above the "
                "runner-up (an ambiguous match)")
    return ""


@dataclass(frozen=True)
class LinkRegistration:
    """All passes over one link: ``link_id``, ``grid_m`` [m] (the link's stations at ``dx_m``),
    one :class:`Registration` per piece (in the pieces' order), the ``reference`` pass id the
    first round aligned to."""

    link_id: str
    grid_m: np.ndarray
    registrations: list
    reference: str

    @property
    def aligned(self) -> list:
        """The registrations that aligned."""
        return [r for r in self.registrations if r.aligned]


def register_link(pieces: list[PassPiece], link_length_m: float, dx_m: float = 0.25,
                  rounds: int = 2, search_m: float = SEARCH_M,
                  max_scale_error: float = MAX_SCALE_ERROR, band_m=BAND_M,
                  min_correlation: float = MIN_CORRELATION, min_sharpness: float = MIN_SHARPNESS,
                  min_overlap_m: float = MIN_OVERLAP_M) -> LinkRegistration:
    """Register every pass's piece over one link to the others.

    Round 0: the reference is the longest piece (if the others' median peak correlation with
    it is below ``min_correlation``, the next longest, up to five; the best of them kept).
    Rounds 1..``rounds``: each piece aligned again, now to the mean of the
    *other* aligned pieces on the link's grid (itself left out, so it is not aligned to its own
    noise), within a search narrowed to 2 m and 0.1 % of scale. A piece whose quality falls below
    ``min_correlation``, ``min_sharpness`` or ``min_overlap_m`` (see :func:`align_profiles`) is
    reported with the reason and left out of the mean. Finally the frame is moved to the
    consensus of the aligned pieces: their offsets shifted so their mean is 0 and their
    scales divided by their geometric mean (each pass's GPS stationing is unbiased, so the
    mean of many is the best absolute frame; the reference pass's own error would otherwise
    be every pass's).
    """
    if not pieces:
        raise InputError("register_link: no pieces")
    link_id = pieces[0].link_id
    if any(p.link_id != link_id for p in pieces):
        raise InputError("register_link: the pieces are not all on one link")
    grid = np.arange(0.0, float(link_length_m) + 0.5 * dx_m, dx_m)
    centre = 0.5 * float(link_length_m)
    identity = Alignment(0.0, 1.0, 1.0, 1.0, 0.0, centre)
    kw = dict(dx_m=dx_m, max_scale_error=max_scale_error, band_m=band_m, centre_m=centre,
              min_overlap_m=min_overlap_m)
    thresholds = (min_correlation, min_sharpness, min_overlap_m)

    def gridded(p):
        return on_grid(p, identity, grid)

    # round 0: the longest piece as reference, unless the others do not agree with it
    best = None
    for r in np.argsort([-p.span_m for p in pieces])[:5]:
        ref = gridded(pieces[r])
        als = [identity if q == r else align_profiles(grid, ref, pieces[q].station_m,
                                                       pieces[q].elevation_m,
                                                       search_m=search_m, **kw)
               for q in range(len(pieces))]
        others = [al.correlation for q, al in enumerate(als) if q != r]
        score = float(np.median(others)) if others else 1.0
        if best is None or score > best[0]:
            best = (score, r, als)
        if score >= min_correlation:
            break
    _, ref_index, als = best
    ok = [q == ref_index or not _quality_reason(al, *thresholds) for q, al in enumerate(als)]
    for _ in range(rounds):
        stack = np.array([on_grid(p, al, grid) for p, al in zip(pieces, als)])
        use = np.array(ok)[:, None] & np.isfinite(stack)
        total, count = np.where(use, stack, 0.0).sum(0), use.sum(0)
        new = []
        for q, p in enumerate(pieces):
            own = use[q]
            n = count - own
            mean = np.where(n > 0, (total - np.where(own, stack[q], 0.0)) / np.maximum(n, 1),
                            np.nan)
            if np.isfinite(mean).sum() * dx_m < min_overlap_m:
                new.append(als[q])
                continue
            # re-search about the current alignment: the piece mapped by it, then refined
            pre = als[q].station(p.station_m)
            fine = align_profiles(grid, mean, pre, p.elevation_m, search_m=2.0,
                                  **{**kw, "max_scale_error": min(max_scale_error, 0.001)})
            new.append(Alignment(als[q].offset_m * fine.scale + fine.offset_m,
                                 als[q].scale * fine.scale, fine.correlation, fine.sharpness,
                                 fine.overlap_m, centre))
        als = new
        ok = [not _quality_reason(al, *thresholds) for al in als]
        if len(pieces) == 1:
            ok = [True]
    if len(pieces) > 1 and sum(ok) >= 2:
        off = np.mean([al.offset_m for al, k in zip(als, ok) if k])
        sc = float(np.exp(np.mean([np.log(al.scale) for al, k in zip(als, ok) if k])))
        als = [replace(al, offset_m=(al.offset_m - off) / sc, scale=al.scale / sc) for al in als]
    regs = []
    for p, al, k in zip(pieces, als, ok):
        reason = "" if k else _quality_reason(al, *thresholds)
        regs.append(Registration(p.pass_id, p.vehicle_id, link_id, al, bool(k), reason))
    return LinkRegistration(link_id, grid, regs, pieces[ref_index].pass_id)
