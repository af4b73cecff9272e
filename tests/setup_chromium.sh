#!/bin/sh
# Headless Chromium for tests/test_fleet_outputs.py (the fleet map's screenshot) and
# bench/bench_fleet_map.py; `make test` runs this first. Nothing to do when chromium or
# chromium-browser is on PATH; else, as root with apt-get (CI, a developer's machine), Debian's
# chromium package. Never fails: without it the screenshot test skips and says why.
for b in chromium chromium-browser; do
    command -v "$b" >/dev/null 2>&1 && exit 0
done
if ! command -v apt-get >/dev/null 2>&1 || [ "$(id -u)" != 0 ]; then
    echo "setup_chromium: no chromium on PATH and no root apt-get: the map screenshot test will skip" >&2
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
install() { apt-get install -y -qq --no-install-recommends chromium >/dev/null; }
install || { apt-get update -qq >/dev/null && install; } ||
    echo "setup_chromium: apt-get install chromium failed: the map screenshot test will skip" >&2
exit 0
