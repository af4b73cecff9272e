"""A fleet map kept up to date day by day: each day's passes registered to fixed link
references, summarised per pass, and the network fused from the days' summaries.

:func:`roadpipe.fleet.fusion.fuse_network` registers and fuses all passes over a link at once:
adding a day would redo every pass of the month. Here the work is split so that adding a day
costs in proportion to that day's passes:

* :func:`build_references` — once, from the reference days' passes: each link's fused profile
  (:func:`~roadpipe.fleet.fusion.fuse_network`: registered to each other, frame at their
  consensus, vehicles' biases removed). It is the frame every later pass is registered to.
* :func:`register_day` — one day: each of its pieces aligned to its link's reference
  (:func:`~roadpipe.fleet.registration.align_profiles`, a coarse search then a fine one, as
  :func:`~roadpipe.fleet.registration.register_link`'s rounds), with the quality thresholds;
  per piece a row (the alignment, the shape residual against the reference, its IRI over the
  link) and its 10 m / 100 m segment log IRIs; per link and vehicle the sum of the day's
  registered profiles (for the fused profile and the class); the day's new localized events
  (:func:`~roadpipe.fleet.change.localized_events` against the reference). A link without a
  reference (not driven on the reference days) is stationed by GPS alone (``registration``
  ``"gps"``).
* :func:`fuse_days` — the network from every day's :class:`DaySummary`: outliers rejected, each
  vehicle's bias (:func:`~roadpipe.fleet.fusion.vehicle_biases` on the 100 m segments) removed,
  each segment's IRI and interval (:func:`~roadpipe.fleet.fusion.segment_fusion`, the same
  estimator as :func:`~roadpipe.fleet.fusion.fuse_link`), the fused profile from the sums, and
  per segment the date of the last pass, the IRI trend and the deterioration test between the
  latest window of days and the one before it. Its cost grows with the number of pass-segment
  rows (numbers, not profiles): memory for profiles is one link grid per link and vehicle,
  whatever the number of passes.

Differences from :func:`~roadpipe.fleet.fusion.fuse_link`, by design: a pass's weight in the
fused *profile* is 1 (the sums are the day's, not the pass's; the segment IRI, which the map
reports, has the per-pass weights), and a pass is an outlier by its shape residual against the
reference (the link's passes' median over all days), not against the mean of the others.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from roadpipe.fleet import change, fusion, registration
from roadpipe.fleet.passes import PassPiece
from roadpipe.fleet.registration import Alignment, align_profiles, on_grid
from roadpipe.io import InputError

#: Scale error searched in the coarse (+-25 m) and the fine (+-2 m) stage of
#: :func:`register_to_reference`.
COARSE_SCALE_ERROR = 0.0
FINE_SCALE_ERROR = 0.003

#: Columns of :attr:`DaySummary.pieces` (one row per piece of a day's passes).
PIECE_COLUMNS = ("date", "pass_id", "vehicle_id", "link_id", "direction", "aligned",
                 "registration", "reason", "offset_m", "scale", "correlation", "sharpness",
                 "overlap_m", "start_m", "end_m", "shape_var_m2", "link_log_iri")
#: Columns of :attr:`DaySummary.segments` (one row per piece and segment it covers wholly).
SEGMENT_ROW_COLUMNS = ("pass_id", "link_id", "segment_m", "segment", "log_iri")
#: Columns of :attr:`DaySummary.events`.
EVENT_COLUMNS = ("date", "link_id", "station_m", "passes", "apparent_depth_m", "peak_m_per_km")


@dataclass(frozen=True)
class LinkReference:
    """A link's reference profile: ``grid_m`` [m] from 0 at ``dx_m``, ``elevation_m`` [m]
    (NaN where no reference pass covered it), and the number of reference ``passes``."""

    link_id: str
    grid_m: np.ndarray
    elevation_m: np.ndarray
    passes: int

    @property
    def dx_m(self) -> float:
        """Grid spacing [m]."""
        return float(self.grid_m[1] - self.grid_m[0]) if self.grid_m.size > 1 else 0.25


def build_references(pieces_by_link: dict, link_length_m: dict, dx_m: float = 0.25,
                     **fuse_kw) -> dict:
    """{link id: :class:`LinkReference`}: each link's fused profile from ``pieces_by_link``
    ({link id: [PassPiece]}, the reference days' passes) by
    :func:`~roadpipe.fleet.fusion.fuse_network` (``fuse_kw`` go to it)."""
    nf = fusion.fuse_network(pieces_by_link, link_length_m, dx_m, **fuse_kw)
    return {link_id: LinkReference(link_id, lf.grid_m, lf.elevation_m, len(lf.weights))
            for link_id, lf in nf.links.items() if np.isfinite(lf.elevation_m).any()}


def register_to_reference(piece: PassPiece, reference: LinkReference,
                          search_m: float = registration.SEARCH_M,
                          max_scale_error: float = COARSE_SCALE_ERROR,
                          fine_scale_error: float = FINE_SCALE_ERROR,
                          fine_scales: bool = True, band_m=registration.BAND_M,
                          min_correlation: float = registration.MIN_CORRELATION,
                          min_sharpness: float = registration.MIN_SHARPNESS,
                          min_overlap_m: float = registration.MIN_OVERLAP_M):
    """One piece aligned to its link's reference: ``(Alignment, reason)``, ``reason`` empty
    when it meets the quality thresholds. A search of +-``search_m`` [m] and
    ``max_scale_error`` about the GPS stationing, then a fine one of +-2 m and
    ``fine_scale_error`` about that (:func:`~roadpipe.fleet.registration.register_link`'s
    rounds). The defaults (:data:`COARSE_SCALE_ERROR`, :data:`FINE_SCALE_ERROR`) search the
    offset alone first: a piece's stations come from its own GPS fixes on the link
    (:func:`~roadpipe.fleet.passes.link_stationing`), which leave little scale error."""
    grid, ref, dx = reference.grid_m, reference.elevation_m, reference.dx_m
    centre = 0.5 * float(grid[-1])
    kw = dict(dx_m=dx, band_m=band_m, centre_m=centre, min_overlap_m=min_overlap_m)
    coarse = align_profiles(grid, ref, piece.station_m, piece.elevation_m, search_m=search_m,
                            max_scale_error=max_scale_error, **kw)
    pre = coarse.station(piece.station_m)
    fine = align_profiles(grid, ref, pre, piece.elevation_m, search_m=2.0,
                          max_scale_error=fine_scale_error, fine_scales=fine_scales, **kw)
    al = Alignment(coarse.offset_m * fine.scale + fine.offset_m, coarse.scale * fine.scale,
                   fine.correlation, fine.sharpness, fine.overlap_m, centre)
    reason = registration._quality_reason(al, min_correlation, min_sharpness, min_overlap_m)
    return al, reason


def _shape_var(z, ref, dx_m) -> float:
    """Band-passed variance [m^2] of a registered profile less its best multiple of the
    reference (its amplitude, i.e. its vehicle's bias, does not count)."""
    both = np.isfinite(z) & np.isfinite(ref)
    if both.sum() < 100:
        return float("nan")
    zz, rr = np.where(both, z, np.nan), np.where(both, ref, np.nan)
    a = float(np.nansum(zz * rr) / max(np.nansum(rr * rr), 1e-30))
    return fusion._band_var(zz - a * rr, dx_m)


@dataclass
class DaySummary:
    """One day's passes registered and summarised (:func:`register_day`).

    ``pieces``: a :data:`PIECE_COLUMNS` frame; ``segments``: a :data:`SEGMENT_ROW_COLUMNS`
    frame (log IRI [log(m/km)] of the registered profile, the vehicle's bias still in);
    ``sums`` {(link id, vehicle id): (sum of elevations [m], count) on the link's grid} of the
    aligned, non-outlier pieces; ``events``: an :data:`EVENT_COLUMNS` frame."""

    date: str
    pieces: pd.DataFrame
    segments: pd.DataFrame
    sums: dict = field(default_factory=dict)
    events: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=EVENT_COLUMNS))


def register_day(pieces: list[PassPiece], references: dict, link_length_m: dict, date: str,
                 dx_m: float = 0.25, segments_m=fusion.SEGMENTS_M, events: bool = True,
                 **align_kw) -> DaySummary:
    """Register one day's pieces to the links' references and summarise them.

    ``references`` {link id: :class:`LinkReference`} (:func:`build_references`); a piece on a
    link without one is stationed by its GPS alone. ``date`` (ISO text) labels the rows.
    ``align_kw`` go to :func:`register_to_reference`. Pieces on links not in
    ``link_length_m`` are refused (a network that is not the pieces').
    """
    unknown = sorted({p.link_id for p in pieces} - set(link_length_m))
    if unknown:
        raise InputError(f"register_day: pieces on links not in the network: "
                         f"{', '.join(unknown[:5])}")
    rows, seg_rows, profiles = [], [], {}
    for p in pieces:
        L = float(link_length_m[p.link_id])
        ref = references.get(p.link_id)
        if ref is not None:
            al, reason = register_to_reference(p, ref, **align_kw)
            grid, how = ref.grid_m, "profile"
        else:
            grid = np.arange(0.0, L + 0.5 * dx_m, dx_m)
            al, reason, how = Alignment(0.0, 1.0, np.nan, np.nan, p.span_m, 0.5 * L), "", "gps"
        z = on_grid(p, al, grid)
        shape = _shape_var(z, ref.elevation_m, dx_m) if ref is not None and not reason else np.nan
        st = al.station(p.station_m[[0, -1]])
        rows.append({"date": date, "pass_id": p.pass_id, "vehicle_id": p.vehicle_id,
                     "link_id": p.link_id, "direction": int(p.direction),
                     "aligned": not reason, "registration": how, "reason": reason,
                     "offset_m": al.offset_m, "scale": al.scale, "correlation": al.correlation,
                     "sharpness": al.sharpness, "overlap_m": al.overlap_m,
                     "start_m": float(st[0]), "end_m": float(st[1]), "shape_var_m2": shape,
                     "link_log_iri": float(np.log(fusion._link_iri(z, dx_m)))
                     if not reason else np.nan})
        if reason:
            continue
        profiles.setdefault(p.link_id, []).append((p, z))
        for seg in segments_m:
            with np.errstate(divide="ignore", invalid="ignore"):
                logs = np.log(fusion.segment_iri(z, dx_m, seg))
            k = np.flatnonzero(np.isfinite(logs))
            seg_rows += [(p.pass_id, p.link_id, float(seg), int(i), float(logs[i])) for i in k]
    frame = pd.DataFrame(rows, columns=PIECE_COLUMNS)
    # the day's outliers by shape against the reference are left out of the sums
    sums, event_rows = {}, []
    for link_id, items in profiles.items():
        var = frame.loc[(frame.link_id == link_id) & frame.aligned, "shape_var_m2"].to_numpy()
        med = float(np.nanmedian(var)) if np.isfinite(var).any() else np.nan
        kept = []
        for p, z in items:
            v = frame.loc[(frame.pass_id == p.pass_id) & (frame.link_id == link_id),
                          "shape_var_m2"].to_numpy()
            if np.isfinite(med) and len(items) >= 3 and np.nanmax(v) > \
                    fusion.MAX_RESIDUAL_RATIO * med:
                continue
            kept.append(z)
            key = (link_id, p.vehicle_id)
            s, c = sums.get(key, (np.zeros(z.size), np.zeros(z.size, np.int32)))
            ok = np.isfinite(z)
            sums[key] = (s + np.where(ok, z, 0.0), c + ok)
        ref = references.get(link_id)
        if events and ref is not None and len(kept) >= 2:
            for e in change.localized_events(ref.grid_m, ref.elevation_m, np.array(kept), dx_m):
                event_rows.append({"date": date, "link_id": link_id,
                                   "station_m": float(e.station_m), "passes": int(e.passes),
                                   "apparent_depth_m": float(e.apparent_depth_m),
                                   "peak_m_per_km": float(e.peak_m_per_km)})
    segs = pd.DataFrame(seg_rows, columns=SEGMENT_ROW_COLUMNS)
    return DaySummary(date, frame, segs, sums, pd.DataFrame(event_rows, columns=EVENT_COLUMNS))


@dataclass(frozen=True)
class FleetFusion:
    """The network fused from its days (:func:`fuse_days`).

    ``links`` {link id: :class:`~roadpipe.fleet.fusion.LinkFusion`} (what
    :func:`roadpipe.fleet.outputs.segments_frame` maps), ``vehicle_bias`` {vehicle id:
    :class:`~roadpipe.fleet.fusion.VehicleBias`}; per link and ``change_segment_m`` segment:
    ``last_pass`` (ISO date text), ``trend_per_year`` (of the IRI [m/km per year]) and the
    ``change`` frame (:data:`CHANGE_COLUMNS`); ``events``: the localized events, one row per
    place (:data:`FUSED_EVENT_COLUMNS`); ``rejected``: one row per piece not fused, with the
    reason."""

    links: dict
    vehicle_bias: dict
    last_pass: dict
    trend_per_year: dict
    change: pd.DataFrame
    events: pd.DataFrame
    rejected: pd.DataFrame


#: Columns of :attr:`FleetFusion.change` (one row per link segment tested).
CHANGE_COLUMNS = ("link_id", "segment", "start_m", "end_m", "n_before", "n_after", "ratio",
                  "p_value", "flagged", "flagged_bh", "trend_per_year")
#: Columns of :attr:`FleetFusion.events`.
FUSED_EVENT_COLUMNS = ("link_id", "station_m", "first_seen", "last_seen", "days", "passes",
                       "apparent_depth_m", "confirmed")


def _concat(frames, columns) -> pd.DataFrame:
    frames = [f for f in frames if f is not None and len(f)]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=columns)


def add_sums(total: dict, day_sums: dict) -> dict:
    """``total`` {(link id, vehicle id): (sum, count)} with a day's sums added (in place):
    the profile sums of many days held as one grid per link and vehicle."""
    for key, (s, c) in day_sums.items():
        a, b = total.get(key, (0.0, 0))
        total[key] = (a + s, b + c)
    return total


def fuse_days(days: list[DaySummary], link_length_m: dict, dx_m: float = 0.25,
              segments_m=fusion.SEGMENTS_M, level: float = 0.90, remove_vehicle_bias: bool = True,
              reference_vehicles=None, change_segment_m: float = 100.0,
              change_window_days: float = 14.0, alpha: float = 0.05,
              event_cluster_m: float = 2.0, event_min_days: int = 3, sums: dict | None = None,
              **fuse_kw) -> FleetFusion:
    """Fuse the network from its days' summaries (module docstring).

    ``change_window_days`` [d]: the deterioration test compares the passes of the last window
    (ending at the latest date) with those of the window before it; ``alpha`` its per-segment
    false-alarm rate (``flagged_bh``: Benjamini-Hochberg at q = ``alpha`` over the network).
    ``fuse_kw``: ``single_pass_log_sd``, ``pass_spread_log_sd``, ``floor_log_sd``
    (:func:`~roadpipe.fleet.fusion.segment_fusion`). ``sums``: the days' profile sums already
    added up (:func:`add_sums`; then the days' own ``sums`` are not read): a caller reading
    the days one at a time holds one grid per link and vehicle, not one per day.
    ``event_min_days``: a place's localized event is ``confirmed`` when seen on this many days
    (a pothole stays; one day's spurious detection does not).
    """
    pieces = _concat([d.pieces for d in days], PIECE_COLUMNS)
    segs = _concat([d.segments for d in days], SEGMENT_ROW_COLUMNS)
    rejected = pieces.loc[~pieces.aligned.astype(bool), ["date", "pass_id", "vehicle_id",
                                                          "link_id", "reason"]].copy()
    ok = pieces.loc[pieces.aligned.astype(bool)].copy()
    # 1. outliers: shape against the reference, then IRI over the link against the others
    med = ok.groupby("link_id")["shape_var_m2"].transform("median")
    n_link = ok.groupby("link_id")["pass_id"].transform("size")
    out_shape = (n_link >= 3) & (ok.shape_var_m2 > fusion.MAX_RESIDUAL_RATIO * med)
    rows = [{"date": r.date, "pass_id": r.pass_id, "vehicle_id": r.vehicle_id,
             "link_id": r.link_id,
             "reason": f"outlier: its profile differs from the reference by "
                       f"{r.shape_var_m2 / m:.1f} x the link's passes' median variance "
                       f"(> {fusion.MAX_RESIDUAL_RATIO:g})"}
            for r, m in zip(ok.loc[out_shape].itertuples(), med[out_shape])]
    ok = ok.loc[~out_shape]
    key = ["pass_id", "link_id"]
    segs = segs.merge(ok[key + ["vehicle_id", "date"]], on=key, how="inner")
    # 2. each vehicle's bias on the 100 m (longest) segments
    longest = float(max(segments_m))
    s_long = segs.loc[segs.segment_m == longest]
    biases = (fusion.vehicle_biases(zip(s_long.vehicle_id, zip(s_long.link_id, s_long.segment),
                                        np.exp(s_long.log_iri)), reference_vehicles)
              if remove_vehicle_bias and len(s_long) else {})
    log_f = {v: np.log(b.factor) for v, b in biases.items()}
    ok["log_factor"] = ok.vehicle_id.map(log_f).fillna(0.0)
    segs["log_iri"] = segs.log_iri - segs.vehicle_id.map(log_f).fillna(0.0)
    corr = ok.link_log_iri - ok.log_factor
    med_link = corr.groupby(ok.link_id).transform("median")
    n_link = ok.groupby("link_id")["pass_id"].transform("size")
    out_iri = (n_link >= 3) & ((corr - med_link).abs() > fusion.MAX_IRI_LOG_RATIO)
    limit = 100 * (np.exp(fusion.MAX_IRI_LOG_RATIO) - 1)
    rows += [{"date": r.date, "pass_id": r.pass_id, "vehicle_id": r.vehicle_id,
              "link_id": r.link_id,
              "reason": f"outlier: its IRI over the link is {100 * (np.exp(d) - 1):+.0f} % "
                        f"against the other passes' median (beyond +-{limit:.0f} %)"}
             for r, d in zip(ok.loc[out_iri].itertuples(), (corr - med_link)[out_iri])]
    drop = set(zip(ok.loc[out_iri].pass_id, ok.loc[out_iri].link_id))
    if drop:
        segs = segs.loc[[k not in drop for k in zip(segs.pass_id, segs.link_id)]]
    rejected = _concat([rejected, pd.DataFrame(rows)], ["date", "pass_id", "vehicle_id",
                                                        "link_id", "reason"])
    # 3. per link: the fused profile from the sums, the segment IRIs
    if sums is None:
        sums = {}
        for d in days:
            add_sums(sums, d.sums)
    by_vehicle, sums = sums, {}
    for (link_id, v), (s, c) in by_vehicle.items():
        f = float(np.exp(log_f.get(v, 0.0)))
        a, b = sums.get(link_id, (0.0, 0))
        sums[link_id] = (a + s / f, b + c)
    links, last_pass, trend = {}, {}, {}
    change_rows = []
    latest = pd.to_datetime(pieces.date).max() if len(pieces) else None
    by_link = dict(tuple(segs.groupby("link_id"))) if len(segs) else {}
    for link_id, g in by_link.items():
        L = float(link_length_m[link_id])
        grid = np.arange(0.0, L + 0.5 * dx_m, dx_m)
        s, c = sums.get(link_id, (np.zeros(grid.size), np.zeros(grid.size)))
        with np.errstate(invalid="ignore", divide="ignore"):
            profile = np.where(np.asarray(c) > 0, s / np.maximum(c, 1), np.nan)
        passes = sorted(set(g.pass_id))
        row_of = {p: i for i, p in enumerate(passes)}
        out, weights, log_sds = {}, None, {}
        for seg in sorted(segments_m, reverse=True):
            n_seg = int(np.floor((grid.size - 1) * dx_m / seg + 1e-9))
            logs = np.full((len(passes), n_seg), np.nan)
            gs = g.loc[(g.segment_m == float(seg)) & (g.segment < n_seg)]
            logs[[row_of[p] for p in gs.pass_id], gs.segment.to_numpy(int)] = gs.log_iri
            out[float(seg)], log_sds[float(seg)], weights = fusion.segment_fusion(
                logs, seg, level, weights, **fuse_kw)
        out = {float(seg): out[float(seg)] for seg in segments_m}
        links[link_id] = fusion.LinkFusion(link_id, grid, profile, out,
                                           dict(zip(passes, map(float, weights))),
                                           [tuple(x) for x in rejected.loc[
                                               rejected.link_id == link_id,
                                               ["pass_id", "reason"]].to_numpy()],
                                           log_sds[longest])
        # 4. per change segment: last pass, trend, deterioration test
        gc = g.loc[g.segment_m == float(change_segment_m)]
        n_seg = int(np.floor((grid.size - 1) * dx_m / change_segment_m + 1e-9))
        dates = pd.to_datetime(gc.date)
        n_all = max(1, int(np.ceil(L / change_segment_m - 1e-9)))   # the map's rows
        last_pass[link_id] = [""] * n_all
        trend[link_id] = [np.nan] * n_all
        prior = fusion.at_length(fusion.PASS_SPREAD_LOG_SD, change_segment_m)
        window = pd.Timedelta(days=change_window_days)
        after = dates > latest - window
        before = (dates > latest - 2 * window) & ~after
        groups = [gc.log_iri[w & (gc.segment == k)].to_numpy() for k in range(n_seg)
                  for w in (after, before)]
        log_sd, dof = change.pooled_pass_sd(groups, prior)
        for k in range(n_seg):
            here = gc.segment == k
            if not here.any():
                continue
            last_pass[link_id][k] = dates[here].max().date().isoformat()
            tr = change.iri_trend(dates[here].to_numpy(), gc.log_iri[here].to_numpy(), log_sd)
            iri_now = float(out[float(change_segment_m)].iri_m_per_km[k]) \
                if float(change_segment_m) in out else np.nan
            trend[link_id][k] = float(tr.slope_per_year * iri_now)
            test = change.deterioration_test(gc.log_iri[before & here], gc.log_iri[after & here],
                                             alpha, 1.0, log_sd, dof)
            change_rows.append({"link_id": link_id, "segment": k, "start_m": k * change_segment_m,
                                "end_m": min((k + 1) * change_segment_m, L),
                                "n_before": test.n_before, "n_after": test.n_after,
                                "ratio": test.ratio, "p_value": test.p_value,
                                "flagged": test.flagged, "flagged_bh": False,
                                "trend_per_year": trend[link_id][k]})
    ch = pd.DataFrame(change_rows, columns=CHANGE_COLUMNS)
    if len(ch):
        ch["flagged_bh"] = change.benjamini_hochberg(ch.p_value.to_numpy(), alpha)
    return FleetFusion(links, biases, last_pass, trend, ch,
                       _cluster_events(_concat([d.events for d in days], EVENT_COLUMNS),
                                       event_cluster_m, event_min_days), rejected)


def _cluster_events(ev: pd.DataFrame, cluster_m: float, min_days: int) -> pd.DataFrame:
    """The days' events grouped by place (same link, within ``cluster_m`` [m]); ``confirmed``
    when seen on ``min_days`` days or more."""
    rows = []
    for link_id, g in ev.groupby("link_id") if len(ev) else []:
        g = g.sort_values("station_m")
        grp = np.concatenate([[0], np.cumsum(np.diff(g.station_m.to_numpy()) > cluster_m)])
        for _, h in g.groupby(grp):
            rows.append({"link_id": link_id, "station_m": float(h.station_m.median()),
                         "first_seen": str(min(h.date)), "last_seen": str(max(h.date)),
                         "days": int(h.date.nunique()), "passes": int(h.passes.sum()),
                         "apparent_depth_m": float(h.apparent_depth_m.median()),
                         "confirmed": bool(h.date.nunique() >= min_days)})
    return pd.DataFrame(rows, columns=FUSED_EVENT_COLUMNS)


# --------------------------------------------------------------------------- files
#: netCDF ``kind`` of :func:`write_references` and of a day's profile sums.
REFERENCES_KIND = "fleet_link_references"
SUMS_KIND = "fleet_day_profile_sums"
#: The files of a day's summary (:func:`write_day`).
DAY_FILES = {"pieces": "pieces.csv", "segments": "segments.csv", "events": "events.csv",
             "sums": "sums.nc"}


def _ragged(entries: list[tuple], arrays: list[dict], kind: str, parameters, attrs, names: dict):
    """A netCDF dataset of per-entry arrays laid end to end along ``sample``."""
    import xarray as xr   # noqa: PLC0415

    from roadpipe.io import provenance_attrs   # noqa: PLC0415

    sizes = np.array([next(iter(a.values())).size for a in arrays], np.int64)
    starts = (np.concatenate([[0], np.cumsum(sizes)[:-1]]) if sizes.size else sizes).astype(
        np.int64)
    data = {"entry_start": (("entry",), starts, {"units": "1", "long_name":
                                                 "first sample of the entry"}),
            "entry_samples": (("entry",), sizes, {"units": "1", "long_name":
                                                  "samples of the entry"})}
    for j, (col, long_name) in enumerate(names["keys"]):
        data[col] = (("entry",), np.array([e[j] for e in entries], dtype=object),
                     {"units": "1", "long_name": long_name})
    for var, (units, long_name, dtype) in names["arrays"].items():
        vals = [np.asarray(a[var], dtype) for a in arrays]
        data[var] = (("sample",), np.concatenate(vals) if vals else np.zeros(0, dtype),
                     {"units": units, "long_name": long_name})
    return xr.Dataset(data, attrs=provenance_attrs(kind, parameters, **attrs))


def _unragged(ds, keys, arrays):
    out = []
    for k in range(ds.sizes.get("entry", 0)):
        a = int(ds["entry_start"].values[k])
        b = a + int(ds["entry_samples"].values[k])
        out.append((tuple(str(ds[c].values[k]) for c in keys),
                    {v: ds[v].values[a:b].copy() for v in arrays}))
    return out


_REF_NAMES = {"keys": [("link_id", "link id"), ("passes", "reference passes")],
              "arrays": {"station_m": ("m", "station along the link", float),
                         "elevation_m": ("m", "reference elevation (NaN: not covered)", float)}}
_SUM_NAMES = {"keys": [("link_id", "link id"), ("vehicle_id", "vehicle id")],
              "arrays": {"elevation_sum_m": ("m", "sum of the registered elevations", float),
                         "count": ("1", "number of registered passes summed", np.int32)}}


def write_references(references: dict, path, parameters: dict | None = None, **attrs):
    """The links' :class:`LinkReference` to one netCDF file, atomically."""
    from roadpipe.io import write_netcdf   # noqa: PLC0415

    refs = list(references.values())
    ds = _ragged([(r.link_id, str(r.passes)) for r in refs],
                 [{"station_m": r.grid_m, "elevation_m": r.elevation_m} for r in refs],
                 REFERENCES_KIND, parameters, attrs, _REF_NAMES)
    return write_netcdf(ds, path)


def read_references(path) -> dict:
    """{link id: :class:`LinkReference`} of a :func:`write_references` file."""
    from roadpipe.io import read_netcdf   # noqa: PLC0415

    ds = read_netcdf(path, REFERENCES_KIND)
    return {k[0]: LinkReference(k[0], a["station_m"], a["elevation_m"], int(k[1]))
            for k, a in _unragged(ds, ["link_id", "passes"], ["station_m", "elevation_m"])}


def write_day(summary: DaySummary, directory, parameters: dict | None = None) -> list:
    """A :class:`DaySummary` as :data:`DAY_FILES` in ``directory`` (each atomically)."""
    from roadpipe.io import atomic_path, write_netcdf   # noqa: PLC0415
    from pathlib import Path   # noqa: PLC0415

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in ("pieces", "segments", "events"):
        p = d / DAY_FILES[name]
        with atomic_path(p) as tmp:
            getattr(summary, name).to_csv(tmp, index=False)
        paths.append(p)
    keys = sorted(summary.sums)
    ds = _ragged(keys, [{"elevation_sum_m": summary.sums[k][0], "count": summary.sums[k][1]}
                        for k in keys], SUMS_KIND, parameters, {"date": summary.date},
                 _SUM_NAMES)
    paths.append(write_netcdf(ds, d / DAY_FILES["sums"]))
    return paths


def read_day(directory) -> DaySummary:
    """The :class:`DaySummary` of a :func:`write_day` directory."""
    from pathlib import Path   # noqa: PLC0415

    from roadpipe.io import read_netcdf   # noqa: PLC0415

    d = Path(directory)
    types = {"pass_id": str, "vehicle_id": str, "link_id": str, "date": str, "reason": str,
             "registration": str}

    def table(name, columns):
        f = pd.read_csv(d / DAY_FILES[name], dtype={c: str for c in types if c in columns},
                        keep_default_na=False, na_values={c: ["", "nan", "NaN"] for c in columns
                                                          if c not in types})
        return f.reindex(columns=list(columns))

    pieces = table("pieces", PIECE_COLUMNS)
    pieces["aligned"] = pieces.aligned.astype(str).str.lower().isin(("true", "1"))
    ds = read_netcdf(d / DAY_FILES["sums"], SUMS_KIND)
    sums = {k: (a["elevation_sum_m"], a["count"]) for k, a in
            _unragged(ds, ["link_id", "vehicle_id"], ["elevation_sum_m", "count"])}
    return DaySummary(str(ds.attrs.get("date", "")), pieces,
                      table("segments", SEGMENT_ROW_COLUMNS), sums,
                      table("events", EVENT_COLUMNS))
