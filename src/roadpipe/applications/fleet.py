"""The fleet map's stages: the functions the fleet workflow's rules call
(``workflow/Snakefile.fleet``) and ``roadpipe fleet run`` runs (through that workflow).

Input layout (config ``drives_dir``): ``<drives_dir>/<YYYY-MM-DD>/<vehicle id>/<file>``, one
logger file (CSV or netCDF, read by :func:`roadpipe.reconstruction.logger.read_logger`) per
pass, with GPS (lat/lon). The folder's date is the pass's date; the vehicle id names its
calibrated models (config ``vehicles``: {id: {models: directory}}, a models directory the
survey workflow or ``roadpipe calibrate`` made).

Stages, each a function here:

1. :func:`process_day_drives` — every file of one day: read, reconstructed with its vehicle's
   models (:func:`roadpipe.applications.reconstruct.run`, the command's pipeline, figures off),
   its fixes checked for jumps (:func:`gps_jumps`), map-matched
   (:func:`roadpipe.fleet.matching.match_track`), the profile cut per link
   (:func:`roadpipe.fleet.passes.cut_by_link`); per file a folder with ``status.json``,
   ``pieces.nc`` and the reconstruction's own outputs. A file that cannot be used is a
   result, not a failure: its status says why, in one line.
2. :func:`make_references` — the links' reference profiles from the reference days' passes.
3. :func:`summarise_day` — one day's passes registered to the references and summarised
   (:func:`roadpipe.fleet.incremental.register_day`); duplicates within the day left out.
4. :func:`make_map` — every day's summary fused (:func:`roadpipe.fleet.incremental.fuse_days`);
   duplicates across days left out; the segments' GeoPackage/GeoJSON, the per-link CSV, the
   offline HTML map, the change and event tables, the drives table and ``summary.json``.

Adding a day adds its stage 1 and 3 jobs and reruns stage 4 (numbers per pass and segment, not
profiles). Drive statuses: ``ok``; ``partial`` (used, with a reason: a GPS jump dropped, a part
off the network); ``refused`` (not used: unreadable, no GPS, off the network, a vehicle
without calibration); ``duplicate`` (the same bytes as an earlier file).
"""

from __future__ import annotations

import hashlib
import json
import re
import time
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from roadpipe.fleet import incremental, matching, network as fleet_network, outputs, passes
from roadpipe.io import InputError, atomic_path

#: Columns of the drives table (``drives.csv``), one row per file.
DRIVE_COLUMNS = ("drive", "date", "vehicle_id", "file", "status", "reason", "km",
                 "matched_share", "pieces", "links", "sha256", "cpu_s")
#: Drive statuses whose pieces are used.
USED = ("ok", "partial")
#: What the fleet map writes (:func:`make_map`), by key.
MAP_FILES = {"segments_gpkg": "segments.gpkg", "segments_geojson": "segments.geojson",
             "links": "links.csv", "map": "map.html", "changes": "changes.csv",
             "events": "events.csv", "rejected": "rejected.csv", "drives": "drives.csv",
             "summary": "summary.json"}
_DAY = re.compile(r"^\d{4}-\d{2}-\d{2}$")
_SUFFIXES = (".csv", ".nc", ".csv.gz")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def drive_name(path: Path) -> str:
    """A file's drive name: its name without the logger suffix."""
    name = path.name
    for suf in _SUFFIXES:
        if name.endswith(suf):
            return name[: -len(suf)]
    return path.stem


def discover_drives(drives_dir) -> tuple[list[dict], list[str]]:
    """The logger files under ``drives_dir`` (``<YYYY-MM-DD>/<vehicle id>/<file>``), sorted by
    day, vehicle and name: rows ``{"date", "vehicle_id", "name", "path"}``; and one line per
    file or folder that is not where a pass file belongs (listed, not read)."""
    root = Path(drives_dir)
    if not root.is_dir():
        raise InputError(f"fleet: drives_dir {root} is not a directory (point drives_dir at "
                         "your pass files; the example's: roadpipe fleet simulate "
                         "results/fleet_example, or make fleet)")
    rows, ignored = [], []
    for day in sorted(root.iterdir()):
        if not day.is_dir() or not _DAY.match(day.name):
            ignored.append(f"{day}: not a YYYY-MM-DD folder of pass files; ignored")
            continue
        try:
            pd.Timestamp(day.name)
        except ValueError:
            ignored.append(f"{day}: {day.name} is not a date; ignored")
            continue
        for veh in sorted(day.iterdir()):
            if not veh.is_dir():
                ignored.append(f"{veh}: a file directly in a day folder (files go in "
                               f"<day>/<vehicle id>/); ignored")
                continue
            for f in sorted(veh.iterdir()):
                if f.is_file() and f.name.endswith(_SUFFIXES):
                    rows.append({"date": day.name, "vehicle_id": veh.name,
                                 "name": drive_name(f), "path": str(f)})
                elif not f.name.startswith("."):
                    ignored.append(f"{f}: not a logger file (.csv, .csv.gz, .nc); ignored")
    return rows, ignored


def reference_days(days: list[str], count: int) -> list[str]:
    """The first ``count`` days (sorted): the days whose passes make the links' references."""
    if count < 1:
        raise InputError(f"fleet: reference_days must be >= 1, got {count}")
    return sorted(days)[:count]


@lru_cache(maxsize=4)
def load_network(path: str):
    """The network file (GeoJSON/GeoPackage), read once per process."""
    return fleet_network.read_network(path)


def gps_jumps(time_s, x_m, y_m, speed_kmh, jump_m: float = 50.0) -> np.ndarray:
    """Fixes inside a GPS jump (bool per fix): where the step between two fixes exceeds the
    distance driven in between (speed x time) by more than ``jump_m`` [m], a jump starts; the
    fixes from it until the next such step back (or the end) are inside it."""
    t, x, y = (np.asarray(a, float) for a in (time_s, x_m, y_m))
    v = np.asarray(speed_kmh, float) / 3.6
    bad = np.zeros(t.size, bool)
    if t.size < 3:
        return bad
    step = np.hypot(np.diff(x), np.diff(y))
    driven = 0.5 * (v[1:] + v[:-1]) * np.diff(t)
    jumps = np.flatnonzero(step - driven > jump_m) + 1
    for k in range(0, jumps.size, 2):
        end = jumps[k + 1] if k + 1 < jumps.size else t.size
        bad[jumps[k]:end] = True
    return bad


def _status(row: dict, **kw) -> dict:
    out = {"drive": f"{row['date']}/{row['vehicle_id']}/{row['name']}", "date": row["date"],
           "vehicle_id": row["vehicle_id"], "file": str(row["path"]), "status": "ok",
           "reason": "", "km": 0.0, "matched_share": float("nan"), "pieces": 0, "links": 0,
           "sha256": "", "cpu_s": 0.0}
    out.update(kw)
    return out


def process_drive(row: dict, out_dir, vehicles: dict, network_path: str,
                  cfg: dict) -> tuple[dict, list]:
    """One pass file (a :func:`discover_drives` row) -> ``out_dir/status.json`` (always) and,
    when used, the reconstruction's outputs in ``out_dir/reconstruction/``. Returns the status
    (:data:`DRIVE_COLUMNS`) and the pass's pieces (none unless used)."""
    from roadpipe.applications import reconstruct   # noqa: PLC0415 -- torch: only here
    from roadpipe.reconstruction.logger import read_logger   # noqa: PLC0415

    start = time.process_time()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = Path(row["path"])
    status = _status(row)
    pieces: list = []
    try:
        status["sha256"] = _sha256(path)
        vid = row["vehicle_id"]
        if vid not in vehicles:
            raise InputError(f"{path}: vehicle {vid!r} has no calibration: add it to the "
                             f"config's vehicles (its models directory, from the survey "
                             f"workflow or roadpipe calibrate); known: "
                             f"{', '.join(sorted(vehicles)) or 'none'}")
        logged = read_logger(path, (cfg.get("logger") or {}).get("mapping"))
        if logged.lat is None or logged.fix is None or not np.any(logged.fix):
            raise InputError(f"{path}: no GPS fixes (lat/lon): a fleet pass is put on the "
                             "network by its fixes")
        net = load_network(network_path)
        po: dict = {}
        rec_cfg = cfg.get("reconstruction") or {}
        reconstruct.run(path, out_dir / "reconstruction", models_dir=vehicles[vid],
                        method="range", record=logged, figures=False, netcdf=False,
                        profile_out=po, segment_m=float(rec_cfg.get("segment_m", 100.0)))
        fix = np.flatnonzero(logged.fix)
        rec_d = po["record_distance_m"]
        if rec_d.size != logged.time_s.size:
            raise InputError(f"{path}: the record has {rec_d.size} samples, the file "
                             f"{logged.time_s.size}: cannot put its fixes on its profile")
        m_cfg = cfg.get("matching") or {}
        x, y = net.to_local(logged.lat[fix], logged.lon[fix])
        jump = gps_jumps(logged.time_s[fix], x, y, logged.speed_kmh[fix],
                         float(m_cfg.get("jump_m", 50.0)))
        reasons = []
        lat, lon = logged.lat[fix].copy(), logged.lon[fix].copy()
        if jump.any():
            lat[jump] = lon[jump] = np.nan
            reasons.append(f"GPS jump: {int(jump.sum())} of {fix.size} fixes dropped "
                           f"(from {logged.time_s[fix][jump][0] - logged.time_s[0]:.0f} s)")
        kw = {k: m_cfg[k] for k in ("noise_m", "max_distance_m") if m_cfg.get(k) is not None}
        if "hmm_spacing_m" in m_cfg:     # null: every fix through the HMM
            kw["hmm_spacing_m"] = m_cfg["hmm_spacing_m"]
        m = matching.match_track(net, lat, lon, **kw)
        good = np.isfinite(lat)
        share = float(np.mean(m.direction[good] != 0)) if good.any() else 0.0
        status["matched_share"] = share
        min_share = float(m_cfg.get("min_matched_share", 0.5))
        if share < min_share:
            raise InputError(f"{path}: off the network: {100 * share:.0f} % of its fixes "
                             f"matched to a link within {kw.get('max_distance_m', 50):g} m "
                             f"(< {100 * min_share:.0f} %)")
        if share < 0.95:
            reasons.append(f"{100 * (1 - share):.0f} % of its fixes off the network")
        lengths = {i: link.length_m for i, link in net.links.items()}
        runs = passes.link_stationing(rec_d[fix], m.link_id, m.direction, m.station_m, lengths)
        pass_id = status["drive"]
        cut = cfg.get("cut") or {}
        pieces = passes.cut_by_link(po["distance_m"], po["elevation_m"], runs, pass_id, vid,
                                    margin_m=float(cut.get("margin_m", 5.0)),
                                    min_span_m=float(cut.get("min_span_m", 50.0)))
        if not pieces:
            raise InputError(f"{path}: no piece of its profile lies on one link for "
                             f"{cut.get('min_span_m', 50.0):g} m or more")
        status.update(status="partial" if reasons else "ok", reason="; ".join(reasons),
                      km=float(np.ptp(po["distance_m"]) / 1000.0), pieces=len(pieces),
                      links=len({p.link_id for p in pieces}))
    except (InputError, ValueError, OSError) as exc:
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        status.update(status="refused", reason=text if text.startswith(str(path))
                      else f"{path}: {text}")
        pieces = []
    status["cpu_s"] = time.process_time() - start
    with atomic_path(out_dir / "status.json") as tmp:
        tmp.write_text(json.dumps(status, indent=1, allow_nan=True))
    return status, pieces


#: The file of a day's pass pieces, in its drives folder (:func:`process_day_drives`).
DAY_PIECES = "pieces.nc"


def process_day_drives(rows: list[dict], out_root, vehicles: dict, network_path: str,
                       cfg: dict) -> list[dict]:
    """:func:`process_drive` on each of a day's files (one process: each vehicle's models
    and the network loaded once), each into ``out_root/<vehicle id>/<name>/``; the used
    drives' pieces into one file, ``out_root/pieces.nc`` (one netCDF file per day: a file
    costs ~50 ms to write). Returns the statuses."""
    out_root = Path(out_root)
    statuses, pieces = [], []
    for r in rows:
        st, pc = process_drive(r, out_root / r["vehicle_id"] / r["name"], vehicles,
                               network_path, cfg)
        statuses.append(st)
        pieces += pc
    passes.write_pieces(pieces, out_root / DAY_PIECES,
                        {k: cfg.get(k) for k in ("matching", "cut")},
                        drives=len(rows), date=rows[0]["date"] if rows else "")
    return statuses


def read_statuses(drive_dirs) -> list[dict]:
    """The ``status.json`` of each drive folder."""
    return [json.loads((Path(d) / "status.json").read_text()) for d in drive_dirs]


def mark_duplicates(statuses: list[dict], seen: dict | None = None) -> list[dict]:
    """Statuses with a later file of the same bytes (sha256) as an earlier one (in order, and
    in ``seen`` {sha256: drive}, updated) marked ``duplicate``; its pieces are not used."""
    seen = {} if seen is None else seen
    out = []
    for s in statuses:
        s = dict(s)
        sha = s.get("sha256") or ""
        if sha and sha in seen and s["status"] in USED:
            s.update(status="duplicate", reason=f"{s['file']}: the same bytes as "
                                                f"{seen[sha]} (sha256 {sha[:12]}); not used twice")
        elif sha and s["status"] in USED:
            seen[sha] = s["drive"]
        out.append(s)
    return out


def _day_pieces(day_dir, statuses) -> list:
    """The used (not duplicate) drives' pieces of a day's drives folder."""
    used = {s["drive"] for s in statuses if s["status"] in USED}
    return [p for p in passes.read_pieces(Path(day_dir) / DAY_PIECES)[0] if p.pass_id in used]


def day_statuses(day_dir) -> list[dict]:
    """The statuses of a day's drives folder (``<vehicle id>/<name>/status.json``), in order."""
    return read_statuses(sorted(d for d in Path(day_dir).glob("*/*")
                                if (d / "status.json").is_file()))


def make_references(day_dirs, network_path: str, out_path, cfg: dict) -> dict:
    """The links' reference profiles from the reference days' used drives (their drives
    folders ``day_dirs``) -> ``out_path``."""
    net = load_network(network_path)
    by_link: dict = {}
    statuses, seen = [], {}
    for d in day_dirs:
        st = mark_duplicates(day_statuses(d), seen)
        statuses += st
        for p in _day_pieces(d, st):
            by_link.setdefault(p.link_id, []).append(p)
    lengths = {i: link.length_m for i, link in net.links.items()}
    refs = incremental.build_references(by_link, lengths)
    incremental.write_references(refs, out_path, {"reference_days": cfg.get("reference_days")},
                                 drives=len([s for s in statuses if s["status"] in USED]))
    return refs


def summarise_day(date: str, day_dir, references_path, network_path: str, out_dir,
                  cfg: dict) -> incremental.DaySummary:
    """One day's used drives (its drives folder ``day_dir``) registered and summarised ->
    ``out_dir`` (the :data:`~roadpipe.fleet.incremental.DAY_FILES` and ``drives.csv``, the
    day's statuses)."""
    net = load_network(network_path)
    statuses = mark_duplicates(day_statuses(day_dir))
    refs = incremental.read_references(references_path)
    lengths = {i: link.length_m for i, link in net.links.items()}
    summary = incremental.register_day(_day_pieces(day_dir, statuses), refs, lengths, date,
                                       events=bool((cfg.get("change") or {}).get("events",
                                                                                  True)))
    incremental.write_day(summary, out_dir, {"date": date})
    with atomic_path(Path(out_dir) / "drives.csv") as tmp:
        pd.DataFrame(statuses, columns=DRIVE_COLUMNS).to_csv(tmp, index=False)
    return summary


def make_map(day_dirs, network_path: str, out_dir, cfg: dict, ignored=()) -> dict:
    """Every day's summary fused -> :data:`MAP_FILES` in ``out_dir``; returns the summary.

    A file with the same bytes as one of an earlier day is listed as a duplicate and its rows
    are left out of the IRI, the biases and the change test; its profile stays in its day's
    profile sums (they are per day and vehicle, not per pass), so the fused profile — used for
    the ISO class only — counts it twice. A duplicate within a day is left out everywhere."""
    t0 = time.process_time()
    net = load_network(network_path)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    days, tables, seen, sums = [], [], {}, {}
    for d in sorted(day_dirs, key=lambda p: Path(p).name):
        day = incremental.read_day(d)
        # the profile sums added up as read: one grid per link and vehicle, not one per day
        incremental.add_sums(sums, day.sums)
        day.sums = {}
        drives = pd.read_csv(Path(d) / "drives.csv", dtype=str, keep_default_na=False)
        # the same bytes on an earlier day: listed as a duplicate, its rows left out
        st = mark_duplicates(drives.to_dict("records"), seen)
        dup = {s["drive"] for s in st if s["status"] == "duplicate"}
        if dup:
            keep = ~day.pieces.pass_id.isin(dup)
            day = incremental.DaySummary(day.date, day.pieces[keep],
                                         day.segments[~day.segments.pass_id.isin(dup)],
                                         {}, day.events)
        days.append(day)
        tables.append(pd.DataFrame(st, columns=DRIVE_COLUMNS))
    lengths = {i: link.length_m for i, link in net.links.items()}
    ch = cfg.get("change") or {}
    seg_m = float(cfg.get("segment_m", 100.0))
    ff = incremental.fuse_days(days, lengths, change_segment_m=seg_m,
                               change_window_days=float(ch.get("window_days", 14.0)),
                               alpha=float(ch.get("alpha", 0.05)),
                               event_min_days=int(ch.get("event_min_days", 3)), sums=sums)
    gdf = outputs.segments_frame(net, ff.links, seg_m, ff.last_pass, ff.trend_per_year)
    c = ff.change.set_index(["link_id", "segment"])
    idx = pd.MultiIndex.from_arrays([gdf.link_id, gdf.segment])
    for col in ("ratio", "p_value", "flagged_bh"):
        gdf["change_" + col if col != "flagged_bh" else "deteriorated"] = \
            c[col].reindex(idx).to_numpy()
    gdf["deteriorated"] = gdf["deteriorated"].astype("boolean").fillna(False).astype(bool)
    drives = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame(
        columns=DRIVE_COLUMNS)
    written = {}
    outputs.write_segments(gdf, out_dir / MAP_FILES["segments_gpkg"])
    outputs.write_segments(gdf, out_dir / MAP_FILES["segments_geojson"])
    outputs.write_link_table(outputs.link_table(gdf), out_dir / MAP_FILES["links"])
    outputs.write_map(gdf, out_dir / MAP_FILES["map"], title=cfg.get("title", "Road condition"))
    for key, frame in (("changes", ff.change), ("events", ff.events),
                       ("rejected", ff.rejected), ("drives", drives)):
        with atomic_path(out_dir / MAP_FILES[key]) as tmp:
            frame.to_csv(tmp, index=False)
        written[key] = str(out_dir / MAP_FILES[key])
    counts = drives.status.value_counts().to_dict() if len(drives) else {}
    km = pd.to_numeric(drives.km, errors="coerce").fillna(0.0)
    summary = {
        "days": len(days), "drives": int(len(drives)),
        "drives_by_status": {k: int(v) for k, v in counts.items()},
        "ignored": list(ignored),
        "km_of_road_reconstructed": float(km[drives.status.isin(USED)].sum()),
        "pieces_fused": int(sum(len(lf.weights) for lf in ff.links.values())),
        "links_with_iri": int(len(ff.links)), "links": int(len(net.links)),
        "segments": int(len(gdf)), "segments_with_iri": int(gdf.iri_m_per_km.notna().sum()),
        "segments_deteriorated": int(gdf.deteriorated.sum()),
        "events": int(ff.events.confirmed.sum()) if len(ff.events) else 0,
        "events_unconfirmed": int((~ff.events.confirmed.astype(bool)).sum())
        if len(ff.events) else 0,
        "rejected_pieces": int(len(ff.rejected)),
        "vehicle_bias": {v: {"factor": b.factor, "log_se": b.log_se, "segments": b.segments}
                         for v, b in ff.vehicle_bias.items()},
        "drive_cpu_s": float(pd.to_numeric(drives.cpu_s, errors="coerce").fillna(0).sum()),
        "map_cpu_s": time.process_time() - t0,
    }
    with atomic_path(out_dir / MAP_FILES["summary"]) as tmp:
        tmp.write_text(json.dumps(summary, indent=1, allow_nan=True))
    return summary


def read_vehicles(value) -> dict:
    """{vehicle id: models directory} from the config's ``vehicles``: a mapping {id: {models:
    dir}} or the path of a YAML file holding ``{vehicles: that mapping}`` (relative model
    directories in the file are relative to the file's folder)."""
    import yaml   # noqa: PLC0415

    base = None
    if isinstance(value, (str, Path)):
        path = Path(value)
        if not path.is_file():
            raise InputError(f"fleet config: vehicles file {path} not found")
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise InputError(f"fleet config: vehicles file {path} is not YAML "
                             f"({str(exc).splitlines()[0]})") from None
        value, base = data.get("vehicles") if isinstance(data, dict) else None, path.parent
        if not isinstance(value, dict) or not value:
            raise InputError(f"fleet config: {path} holds no 'vehicles:' mapping of "
                             "{id: {models: dir}}")
    out = {}
    for vid, v in value.items():
        models = v.get("models") if isinstance(v, dict) else None
        if not isinstance(models, str) or not models:
            raise InputError(f"fleet config: vehicle {vid!r} needs models: <directory>")
        p = Path(models)
        out[str(vid)] = str(p if p.is_absolute() or base is None else base / p)
    return out


def network_from_drives(paths, out_path, cfg: dict) -> Path:
    """A network built from the drives' own GPS tracks
    (:func:`roadpipe.fleet.network.network_from_tracks`) -> ``out_path`` (GeoPackage)."""
    from roadpipe.reconstruction.logger import read_logger   # noqa: PLC0415

    tracks = []
    for p in paths:
        try:
            logged = read_logger(p, (cfg.get("logger") or {}).get("mapping"))
        except (InputError, ValueError, OSError):
            continue      # refused in its drive's status; a track less here
        if logged.fix is not None and logged.fix.sum() >= 10:
            tracks.append((logged.lat[logged.fix], logged.lon[logged.fix]))
    if not tracks:
        raise InputError("fleet: network: null and no reference-day file has a GPS track "
                         "to build the network from")
    net = fleet_network.network_from_tracks(tracks)
    return fleet_network.write_network(net, out_path)


def workflow_file() -> Path:
    """The fleet workflow's Snakefile (the project's ``workflow/Snakefile.fleet``)."""
    path = Path(__file__).resolve().parents[3] / "workflow" / "Snakefile.fleet"
    if not path.is_file():
        raise InputError(f"roadpipe fleet: the workflow {path} is missing (roadpipe installed "
                         "without its workflow/ folder: install from the repository, pip "
                         "install -e .)")
    return path


def workflow_command(configfiles=(), jobs: int = 2, dry_run: bool = False,
                     extra=()) -> list[str]:
    """The Snakemake command ``roadpipe fleet run`` runs: the fleet workflow's ``all`` with the
    config overlays, ``jobs`` cores, keep-going (a failed day does not stop the others)."""
    import sys   # noqa: PLC0415

    if int(jobs) < 1:
        raise InputError(f"roadpipe fleet run: --jobs must be >= 1, got {jobs}")
    # the target first, after flags only: an option taking several values (--group-components
    # a=1 b=2) would swallow a target after it
    cmd = [sys.executable, "-m", "snakemake", "-s", str(workflow_file()), "-j", str(int(jobs)),
           "--keep-going", "--rerun-incomplete", *(["-n"] if dry_run else []), "all",
           *map(str, extra)]
    if configfiles:
        cmd += ["--configfile", *map(str, configfiles)]
    return cmd


def summary_line(summary: dict, map_path) -> str:
    """The command's closing line from the map's ``summary.json``."""
    by = summary.get("drives_by_status", {})
    parts = ", ".join(f"{by[k]} {k}" for k in ("ok", "partial", "refused", "duplicate") if by.get(k))
    return (f"roadpipe fleet: {summary['days']} days, {summary['drives']} drives ({parts}), "
            f"{summary['km_of_road_reconstructed']:.1f} km reconstructed; "
            f"{summary['segments_with_iri']} of {summary['segments']} segments with an IRI, "
            f"{summary['segments_deteriorated']} deteriorated, {summary['events']} events; "
            f"map {map_path}")
