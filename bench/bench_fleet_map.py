"""The fleet map of a whole simulated network: its files' sizes and how fast the HTML map opens
in headless Chromium with the network blocked (target: under 2 s).

The network is :func:`roadpipe.fleet.simulate.simulate_network`'s default (9 x 9 nodes 1 km
apart, ~120 km of links, ~1250 segments of 100 m); its fusion a stand-in whose fused profile
is each link's true profile (:func:`roadpipe.fleet.passes.link_profiles`, classes A-D mixed), so
the classes, IRIs and geometry are of realistic size without running the fleet's passes. The
outputs are timed (segments frame with its classes, GeoPackage, link CSV, map), then the map is
opened ``--repeats`` times (default 5) in headless Chromium at 1000 x 800, every request sent to
a dead proxy (127.0.0.1:9), and three figures are given as medians:

* wall: the whole ``chromium --headless --screenshot`` run of the map, browser start included;
* blank: the same of an empty page, the browser's own start and shut-down on this machine;
* in page: from the navigation's start to the first animation frame after the map's script
  has run (Leaflet parsed and run, the segments added, the canvas drawn on that frame), taken
  by a timing script appended to a copy of the map and read back with ``--dump-dom``.

"Opening in under 2 s" is judged on wall - blank + nothing else: the time a user whose browser
is running waits; the cold wall time is printed too, it is what a headless check costs here.

The CPU time of each run (all of Chromium's processes) is printed too: on a shared machine
the wall times grow with the other load, the CPU time much less.

Measured (2026-12-25, 2 cores shared with other work at load average 7-9, Chromium 156,
folium 0.20, Leaflet 1.9.3 inline; three runs of 5): 120.4 km, 115 links, 1260 segments;
segments_frame 0.5-0.9 s, GeoPackage 0.42 MB, link CSV 8 kB, write_map 0.8-1.1 s, map.html
0.69 MB. Headless screenshot wall 3.4-5.2 s (min 2.04 s), blank page 2.3-2.8 s, so the map's
own share 0.7-2.6 s; its CPU time 0.19 s over the blank page's (1.01 against 0.82 s). In page:
the map's script done and its lines drawn 1.1-2.0 s after the navigation started (0.38 s of it
Leaflet parsed). So under 2 s to open in a running browser holds in these runs except one at
load 9 (2.6 s), the page's CPU time (0.19 s) says it holds with room on an idle machine; a cold
headless Chromium (its start alone 2.3-2.8 s here) does not open anything in under 2 s.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from roadpipe.fleet import fusion, outputs
from roadpipe.fleet.passes import link_profiles
from roadpipe.fleet.simulate import simulate_network

TIMING_JS = """
<script>
(function () {
  var t_script = performance.now();
  requestAnimationFrame(function () {
    requestAnimationFrame(function () {
      var d = document.createElement("div");
      d.id = "rp-timing";
      d.textContent = t_script.toFixed(1) + " " + performance.now().toFixed(1);
      document.body.appendChild(d);
    });
  });
})();
</script>
"""


def stand_in_fusion(network, seed: int = 0) -> dict:
    """{link id: LinkFusion} with each link's true profile as the fused one (IRI exact,
    interval +-10 %, 5 passes)."""
    out = {}
    for lid, p in link_profiles(network, seed=seed).items():
        iri = fusion.segment_iri(p.elevation_m, p.dx_m, 100.0)
        k = np.arange(iri.size)
        seg = fusion.SegmentIRI(100.0, k * 100.0, (k + 1) * 100.0, iri, iri / 1.1, iri * 1.1,
                                np.full(iri.size, 5), 0.9)
        out[lid] = fusion.LinkFusion(lid, p.station_m, p.elevation_m, {100.0: seg}, {}, [], 0.03)
    return out


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def run_chromium(url: str, workdir: Path, mode: list[str]) -> tuple[float, str]:
    """Wall time [s] and stdout of one headless Chromium run on ``url``, network blocked."""
    cmd = [chromium(), "--headless", "--disable-gpu", "--no-sandbox", "--no-first-run",
           "--disable-extensions", "--disable-background-networking", "--disable-component-update",
           "--proxy-server=127.0.0.1:9", "--proxy-bypass-list=<-loopback>",
           f"--user-data-dir={workdir / 'profile'}", "--hide-scrollbars",
           "--window-size=1000,800", *mode, url]
    env = dict(os.environ, DBUS_SESSION_BUS_ADDRESS="disabled:")
    t = time.perf_counter()
    res = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=120, env=env)
    return time.perf_counter() - t, res.stdout


def cpu_s() -> float:
    """CPU time [s] (user + system) of the finished child processes so far."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="keep the files here")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="bench_fleet_map."))
    out.mkdir(parents=True, exist_ok=True)

    net = simulate_network(seed=args.seed)
    fused = stand_in_fusion(net, args.seed)
    t = time.perf_counter()
    gdf = outputs.segments_frame(net, fused)
    t_frame = time.perf_counter() - t
    t = time.perf_counter()
    gpkg = outputs.write_segments(gdf, out / "segments.gpkg")
    t_gpkg = time.perf_counter() - t
    csv = outputs.write_link_table(outputs.link_table(gdf), out / "links.csv")
    t = time.perf_counter()
    html = outputs.write_map(gdf, out / "map.html")
    t_map = time.perf_counter() - t
    print(f"network {net.length_m / 1000:.1f} km, {len(net.links)} links, {len(gdf)} segments "
          f"of 100 m; classes {gdf.iri_class.value_counts().to_dict()}")
    print(f"segments_frame {t_frame:.2f} s, GeoPackage {t_gpkg:.2f} s "
          f"({gpkg.stat().st_size / 1e6:.2f} MB), link CSV {csv.stat().st_size / 1e3:.0f} kB, "
          f"write_map {t_map:.2f} s, map.html {html.stat().st_size / 1e6:.2f} MB")
    if chromium() is None:
        print("no chromium on PATH (tests/setup_chromium.sh installs it): browser figures skipped")
        return 0
    timed = out / "map_timed.html"
    text = html.read_text()
    at = text.rindex("</html>")          # after the map's script, which folium puts last
    timed.write_text(text[:at] + TIMING_JS + text[at:])
    blank = out / "blank.html"
    blank.write_text("<!DOCTYPE html><html><body></body></html>")
    wall, base, script, frame, cpu_map, cpu_blank = [], [], [], [], [], []
    for k in range(args.repeats):
        c = cpu_s()
        wall.append(run_chromium(html.as_uri(), out, [f"--screenshot={out / 'map.png'}"])[0])
        cpu_map.append(cpu_s() - c)
        c = cpu_s()
        base.append(run_chromium(blank.as_uri(), out, [f"--screenshot={out / 'blank.png'}"])[0])
        cpu_blank.append(cpu_s() - c)
        _, dom = run_chromium(timed.as_uri(), out, ["--dump-dom"])
        at = dom.find('id="rp-timing">')
        if at >= 0:
            a, b = dom[at + len('id="rp-timing">'):dom.index("<", at + 16)].split()
            script.append(float(a) / 1000)
            frame.append(float(b) / 1000)
    med = statistics.median
    print(f"headless Chromium, median of {args.repeats}: wall {med(wall):.2f} s "
          f"(min {min(wall):.2f}, max {max(wall):.2f}); blank page {med(base):.2f} s; "
          f"the map's own share (wall - blank) {med(wall) - med(base):.2f} s")
    print(f"CPU time of those runs (all Chromium processes, less sensitive to other load): "
          f"map {med(cpu_map):.2f} s, blank {med(cpu_blank):.2f} s, the map's own "
          f"{med(cpu_map) - med(cpu_blank):.2f} s; load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores")
    if frame:
        print(f"in page: map script done {med(script):.3f} s, lines drawn (next frame) "
              f"{med(frame):.3f} s after the navigation started")
    own = med(wall) - med(base)
    print(f"target < 2 s: {'met' if own < 2.0 else 'NOT met'} for the page in a running browser "
          f"({own:.2f} s); cold headless run {med(wall):.2f} s, of which the browser's start "
          f"{med(base):.2f} s ({'under' if med(wall) < 2.0 else 'over'} 2 s)")
    print(f"files in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
