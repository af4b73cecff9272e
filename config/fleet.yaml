# roadpipe fleet map (workflow/Snakefile.fleet): one road-condition map of a network from the
# passes of a fleet, kept up to date day by day.
#   roadpipe fleet run                      # this config: the simulated example fleet
#   roadpipe fleet run --configfile mine.yaml
#   (or: snakemake -s workflow/Snakefile.fleet -j2 --keep-going all --configfile mine.yaml)
# A user config is an overlay on this file: only what differs. Relative paths are relative to
# the directory the workflow runs in. See config/README.md, "The fleet config".
results_dir: results/fleet

# The pass files: <drives_dir>/<YYYY-MM-DD>/<vehicle id>/<file>.csv|.csv.gz|.nc, one logger
# file per pass with GPS (lat/lon). The folder's date is the pass's date. Add a day by adding its
# folder: the next run processes that day's files and refreshes the map, nothing else.
drives_dir: results/fleet_example/drives

# The road network: GeoJSON or GeoPackage line strings (any CRS). null: built from the
# reference days' own GPS tracks (roadpipe.fleet.network.network_from_tracks).
network: results/fleet_example/network.geojson

# Each vehicle id's calibrated models (a models directory with MANIFEST.json, from the survey
# workflow or roadpipe calibrate): a mapping {id: {models: dir}}, or a YAML file holding
# {vehicles: that mapping}. A pass of a vehicle not listed is refused in drives.csv.
vehicles: results/fleet_example/vehicles.yaml

# The first N days (by date) make each link's reference profile, the frame every later pass is
# registered to. Adding an earlier day than these changes the references: everything reruns.
reference_days: 3

# Segment length of the map, the link table and the change test [m] (10 or 100).
segment_m: 100

matching:
  noise_m: 5.0               # GPS error the matcher assumes [m]
  max_distance_m: 50.0       # a fix farther than this from every link is off the network [m]
  min_matched_share: 0.5     # fewer fixes on the network than this: the drive is refused
  jump_m: 50.0               # a step between fixes this much longer than the distance driven: a GPS jump [m]
  hmm_spacing_m: 200.0       # fixes ~this far apart [m] through the matcher's HMM, the rest projected onto its route (capped at half the median link length); null: every fix (~20x slower, as accurate: roadpipe.fleet.matching)

cut:
  margin_m: 5.0              # left off both ends of a pass's piece of a link [m]
  min_span_m: 50.0           # shorter pieces are dropped [m]

change:
  window_days: 14            # the latest window of days tested against the one before it [d]
  alpha: 0.05                # per-segment false-alarm rate of the deterioration test
  events: true               # search each day's passes for new potholes / bumps
  event_min_days: 3          # a place's event is confirmed when seen on this many days

# drives.csv lists every file; the logger's column names (as the survey's logger.mapping).
logger:
  mapping: null

title: Road condition
