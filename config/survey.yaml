# roadpipe survey (workflow/Snakefile.survey): your own vehicle on your own roads.
#   snakemake -j2 -s workflow/Snakefile.survey --keep-going all                  # this example
#   snakemake -j2 -s /path/to/workflow/Snakefile.survey --keep-going all --configfile mine.yaml
#   snakemake -s workflow/Snakefile.survey --configfile mine.yaml --report survey.html
# (the target before --configfile: that option takes several files and would swallow "all")
# These are the DEFAULTS: the workflow always reads this file first (found beside the
# Snakefile, whatever directory snakemake runs in), and your --configfile is an overlay that
# holds only the keys you change (mappings merge key by key, a list replaces the default's,
# `key: null` removes a default; config/README.md, "The survey config"). Do not edit this
# copy for your survey: a config of your own, e.g. these lines, is enough:
#   results_dir: /data/survey_2027
#   survey_files: "/data/fleet/2027-*/*.csv"
#   calibration_files: [{logger: /data/cal/run1.csv, profile: /data/cal/stretch.csv}]
#   vehicle: /data/vehicles/my_van.yaml
#   logger: {mapping: {time_s: Time, accel_sprung_mps2: AccZ, accel_front_axle_mps2: null,
#                      speed_kmh: Speed, lat: Lat, lon: Lon}}
# (logger.mapping merges too: map each of your columns, and null each example column your
# logger does not have, here the axle accelerometer)
# validated against workflow/schemas/survey.schema.yaml (roadpipe.applications.specs.validate_config).
#
# This default is the full example: the data-sheet car calibrated on a 2 km known road, 100
# training drives of 500 m of the calibrated car for its range model, 50 logger files of 1 km
# (50 km of road) + 10 repeats of earlier roads + 1 malformed file, all from the example's true
# car. Measured (2 cores, beside a test run: 3 min 12 s wall): 60 of 61 files reconstructed
# (52 ok, 8 partial: a slow-down below the 30 km/h the model was trained for, masked), 591
# segments (56.7 km); against the simulated truth median band R 0.975 (target >= 0.95),
# |IRI error| per segment median 2.0 %, 90th percentile 5.4 % (target <= 15 %); repeats: 100
# segments in 10 pairs, median |difference| 1.9 %, R 0.999. The test
# (tests/test_survey.py) runs a tiny copy.

# YOUR OWN FILES. survey_files: a glob (quoted, e.g. "/data/fleet/2024-*/*.csv") or a
# directory (its *.csv, *.nc files) of logger files as roadpipe.reconstruction.logger.read_logger reads them
# (CSV or netCDF, columns per logger.mapping below; relative paths are from the directory
# snakemake runs in, or its --directory, not from the config file); each file is one drive,
# named by its stem
# (two files with one stem, or a glob matching nothing, are refused when the workflow starts).
# calibration_files: [{logger: <logger file>, profile: <measured profile of the same stretch,
# CSV (columns and units: profile, below), ERD, OpenCRG or netCDF>, offset_m: <optional: where
# the log started on the profile's stationing, as known, e.g. -30 for 30 m before its zero>},
# ...] -- the log need not start at the profile's zero (calibration.search_m, below) -- one
# entry or several (runs of the same vehicle at
# the same load: each is calibrated on its own and the factors combined by inverse-variance
# weighting, roadpipe.estimators.selfcal.combine_known_road_calibrations; runs that disagree beyond their
# standard errors are warned in survey/calibration.json); with vehicle: unknown at least 3 (see
# vehicle below).
# Either given replaces the simulated example's survey files / calibration stretch; absent or
# null keeps the example. With survey_files the accuracy outputs (survey/accuracy.*, against
# the simulated truth) are not made: real files have no truth. The example's blocks below
# (example:, calibration: length_m ... route, runs) are then unused and not checked: with both
# survey_files and calibration_files nothing is simulated (`example: null` drops it); with one
# of them the example's other part still runs and needs its keys
# (roadpipe.applications.survey_example.check_example).
survey_files: null
calibration_files: null

# Everything goes under this directory (models/, example/, drives/, survey/, logs/); a
# relative one is under the directory snakemake runs in (or its --directory).
results_dir: results/survey

# The vehicle as its data sheet gives it (the NOMINAL vehicle the user believes in): a packaged
# parameter file (roadpipe.physics.vehicle.load_parameters: haul_truck, passenger_car) or a path to one.
# "unknown" (no vehicle model): the range model is trained on the calibration drives alone
# (config/survey_unknown.yaml is that example); it needs at least 3 calibration drives at speeds
# spanning the survey's and no payload_basis, and is refused when the workflow starts otherwise.
# It is calibrated on the known road (calibration, below); the range model is trained on drives
# of the CALIBRATED vehicle. The example's logger files come from another car, example.true_vehicle.
# The car's wheel hop is at ~11 Hz: below 30 km/h its
# response there lies above the 2 cycles/m Nyquist of the 0.25 m grid (config/README.md,
# range_models), so every drive below keeps >= 30 km/h.
vehicle: passenger_car

# How the calibration stretches' measured profiles (calibration_files[].profile) name their
# columns and in what units (roadpipe.physics.formats.read_csv_profile; `roadpipe calibrate
# --profile-columns/--profile-units` are the same for the command). A CSV: {roadpipe name:
# column}; a column's unit is the one stated under units, else the one its name carries
# (distance_m and elevation_m: metres; Station_ft, "Elev (in)", z_mm), else the file is
# refused (the data cannot tell metres from feet or inches). E.g. a profilometer's
#   profile: {columns: {distance_m: Station, elevation_m: Elev}, units: {distance: ft, elevation: in}}
# units: distance m, mm, ft, in, km, mi; elevation m, mm, in, ft; auto = the name's. Elevations
# not stated are refused when no road in metres is that rough (in mm?). One block for every
# calibration profile (one profilometer); ERD, OpenCRG and netCDF profiles name and unit their
# own distances and tracks (a mapping or a distance unit is refused for them).
profile:
  columns: {distance_m: distance_m, elevation_m: elevation_m}
  units: {distance: auto, elevation: auto}

# How the logger names its columns: {roadpipe name: column in the logger file}
# (roadpipe.reconstruction.logger.read_logger). The example's files are written with these names.
# A logger without GPS: `lat: null` and `lon: null` in your config remove these two (a null
# removes a default key; config/README.md, "A logger without GPS"), with speed_units kmh or mps.
logger:
  mapping:
    time_s: t_s
    accel_sprung_mps2: imu_body_az
    accel_front_axle_mps2: imu_hub_fl_az
    speed_kmh: gps_speed
    lat: gps_lat
    lon: gps_lon
  accel_units: auto      # auto | g | mps2   (the example logs g, with gravity)
  speed_units: auto      # auto | kmh | mps  (the example logs m/s; auto checks it on lat/lon)
  gravity: auto          # auto | remove | keep
  # survey_files only (the example's files are never joined): consecutive | none. consecutive:
  # back-to-back files of one trip (a logger that rotates its file every few minutes; times
  # abutting within join_max_gap_s, default 3 sample steps, same columns and rate, GPS
  # positions that follow on) are one drive, named by its first file (drives.csv lists them in
  # its files column); none: every file its own drive (config/README.md, "logger.join")
  join: consecutive
  join_max_gap_s: null   # [s]; null: 3 sample steps

# Reconstruction of every drive (roadpipe.reconstruction.reconstruct.run) and the table's segment length.
method: range
# IRI per segment of segment_m [m] (survey/segments.csv; 20, 100 and 160.9344 = 0.1 mile are
# the standard lengths). Segment convention (roadpipe.physics.indices, as `roadpipe iri --segment-m`
# with its index options): laid end to end from each drive's first reconstructed station at
# exact multiples of segment_m (no drift when it is not a whole number of 0.25 m samples), one
# continuous Golden-Car run over the drive, the last, shorter segment reported with its own
# length and flagged (column partial = True), as ProVAL's fixed-interval report does.
# The IRI is of the ONE wheel track the vehicle's pitch-plane model reconstructs (the track of
# the instrumented wheel). MRI (the mean of the left and right tracks' IRI) and HRI (the IRI
# of their average) need two tracks, and a pitch-plane model sees one: they are not offered
# here (`roadpipe iri --right` computes them from a two-track profile).
segment_m: 100.0
# Each drive's profile for ProVAL & co.: csv (profile.csv and profile.nc, always written) or
# erd (also drives/<drive>/profile.erd: text ERD in metres, one channel elevation_est, as
# `roadpipe reconstruct --profile-format erd`). The first station is in roadpipe's own XSTART
# keyword; readers that do not know it (ProVAL) start the profile at 0, so add XSTART to their
# distances for the survey's chainage.
profile_format: erd
# Localized roughness (roadpipe.physics.indices.localized_roughness; rule survey_localized): the
# continuous IRI of each drive's reconstructed profile over base_m [m], the window sliding one
# sample (0.25 m), and every run above threshold_m_per_km [m/km], listed per drive
# (drives/<drive>/localized.csv) and for the survey (survey/localized.csv: chainage, lat/lon,
# length, peak, area above the threshold; survey/localized.json: counts); runs at most
# merge_gap_m [m] apart are one exceedance. One track, as the IRI above.
# Why 10 m/km and 7.62 m (measured on this example's reconstructions, 60 drives, 57.75 km, by
# bench/survey_localized.py; the reconstructions' continuous IRI has per-class 50th/90th/99th
# percentiles within 0.5 m/km of the truth's): away from its potholes and patches the 7.62 m
# continuous IRI stays below 6.24 m/km on the class A roads and 11.12 m/km on class B (99th
# percentiles 3.86 and 8.15), while each of the 21 drives over a defect (12 over a pothole
# 2-6 cm deep and 0.5-2 m wide, 9 over a patch; repeats included) peaks at 11.4-30.3 m/km over
# it. 10 m/km flags all 21 with 3 other exceedances on class B roads and none on class A;
# 12 m/km misses a 0.65 m pothole on a class C road. On class C and D roads (99th percentiles 16.1 and 32.6
# m/km) the road's own roughness exceeds 10 m/km in many places: there the 100 m IRI already
# says the road is rough, and localized.csv lists where it is roughest. A merge gap of one base
# joins the fragments of one rough spot (two runs less than a base apart cannot be told apart
# at this base): 1034 exceedances with gap 0, 301 with 7.62 m, the same 21 defects found.
# Construction-acceptance specifications use much lower thresholds on two-track continuous MRI
# of NEW pavement (e.g. MnDOT's area of localized roughness: 25 ft continuous MRI >= 125 in/mi
# = 1.97 m/km); a network of in-service roads would be one exceedance end to end at that level.
# Those figures are of the example survey, the survey's TEST set. The values below were
# re-chosen on VALIDATION drives only (bench/choose_on_validation.py: 80 x 1 km drives of the
# example's simulator on seed 9651, another true car, seed 9601, its own calibration and range
# model; 37 planted defects, 38.5 km of class A/B road). Rule fixed beforehand: at most 0.1
# false alarms per km of class A/B road (an exceedance on no defect), every found defect one
# exceedance, then the most defects found (found = overlapped within 4 m by an exceedance of at
# most 50 m). 14 m/km with a 3.81 m gap: 30/37 found (13/17 on A/B roads, 17/20 on C/D), no
# false alarm; 10 m/km with 7.62 m: 28/37 (17/17 on A/B, 11/20 on C/D), 0.16 false alarms per
# km (6 on 38.5 km). On smooth roads only, 10 m/km finds the small potholes 14 misses.
localized:
  base_m: 7.62               # 25 ft, ProVAL's smoothness assurance base (30 samples = 7.5 m at 0.25 m)
  threshold_m_per_km: 14.0   # chosen on validation drives (above)
  merge_gap_m: 3.81          # half a base; chosen on validation drives (above)
# false (the default): a stretch of a drive outside the speed range the range model was
# trained for (training.speed_range_kmh: the vehicle's operating range) is masked: not
# reported (empty IRI, segment flag "masked"), the drive's status "partial" in
# survey/drives.csv with the share and the reason; a drive with nothing inside is refused.
# true: such stretches are reconstructed with the speed clipped to the range, and the drive
# is "extrapolated" (never "ok"), its segments flagged. Set training.speed_range_kmh to
# the speeds the vehicle is driven at (a city bus 10-60 km/h) rather than extrapolating.
allow_extrapolation: false
# Each drive's own profile.png and psd.png (roadpipe reconstruct's figures). Off: the survey has
# its own figures, and drawing these two is most of a drive's time (reconstruct --no-figures):
# on the default example the 60 drives' jobs took 92.9 s with them, 49.9 s without (reading +
# reconstruction + segments, status.json "seconds" summed; 2 cores beside another workflow).
drive_figures: false
# Each drive's normalised.csv (the logger record in roadpipe's units and column names, the
# file `roadpipe reconstruct` reads; for re-running one drive by hand). Off: the record goes
# to the reconstruction in memory and its notes (units, gravity, gaps) are in summary.json's
# source.logger_notes; writing and re-reading this file was ~40 % of a drive's CPU time.
write_normalised: false
# Each drive's profile.nc beside profile.csv (the same arrays, with units and provenance
# attributes). Off: profile.csv and summary.json carry the same, and the h5netcdf write was
# ~30 % of a drive's CPU time without figures (bench/bench_survey.py).
drive_netcdf: false
# Logger files reconstructed by one job (one process: Python, the imports and the model load,
# ~3 CPU-s, once for all of them; a 1 km file is ~0.05 CPU-s of work). 1: a job per file.
# A refused file is still its own result (survey/drives.csv); another error fails its batch.
drives_per_job: 10

# Road synthesis and simulation, as in config/config.yaml.
road:
  dx_m: 0.25
  psd: {n0_cpm: 0.1, waviness: 2.0, waviness_high: null, band_cpm: [0.01, 2.0]}
simulation:
  internal_rate_hz: 2000.0
  antialias: zero_phase
assessment:
  observable_band_m: [1.0, 50.0]
  iri_segment_m: 20.0
  classify_band_cpm: [0.05, 1.0]
  welch_nperseg: 256
  selection: psd_consistency

# How drives are drawn (as config.yaml's scenarios.generalisation): shared by the training
# drives and the example survey; either may override any key.
drive_conditions:
  iso_classes: [A, B, C, D]
  amplitudes: random
  speed_profiles: {constant: 3, sinusoid: 1, ramps: 1, stop_and_go: 1}
  min_speed_kmh: 30.0        # stop_and_go slows to this (the car: >= 30 km/h, see vehicle)
  log_rate_hz: 200.0         # the IMU rate
  payload_range: [0.0, 0.3]  # payload as a fraction of the unladen gross mass (`roadpipe vehicle --check` gives it in kg)
  noise_range: [0.0, 0.05]
  defects: {pothole: 0.2, patch: 0.1}
  pothole_width_m: [0.5, 2.0]
  pothole_depth_m: [0.02, 0.06]

# Calibration on a known road (rule survey_calibrate; roadpipe.estimators.selfcal.calibrate_on_known_road,
# as `roadpipe calibrate`): a stretch whose profile was measured once (a profilometer) and one
# logger file driven over it. The example simulates both: a road of length_m synthesised at the
# geometric-mean Gd(n0) of iso_class (seed), written as example/calibration/profile.csv (exact: a
# profilometer's error is far below the car's), and the TRUE car's logger file over it at a
# constant speed_kmh with payload_fraction and noise_to_signal, along its own route.
# Several runs over the stretch: runs: [{speed_kmh: [40.0]}, {speed_kmh: [80.0]}, ...] (each a
# speed profile's knots, optional payload_fraction / noise_to_signal; example/calibration/run_<k>.csv),
# each calibrated on its own and the factors combined (roadpipe.applications.survey_model.calibrate).
calibration:
  length_m: 2000.0
  iso_class: B
  seed: 9500
  speed_kmh: 60.0
  payload_fraction: 0.0      # driven empty (driver only): the payload is known, not fitted
  noise_to_signal: 0.02
  # Where the logger record lies on the measured profile is found first, by cross-correlation
  # over the WHOLE profile (roadpipe.estimators.selfcal.align_record_to_profile: the nominal
  # vehicle simulated over the profile, whitened, against the record's 50 m pieces; a line
  # through the pieces' offsets gives the offset and the distance scale), then refined with
  # the factors within +-max_offset_m. survey/calibration.json's "alignment" says how (the
  # coarse peak, its support and sharpness, the refined offset_m). Measured on the truck's
  # 1.2 km test road (logs 0, 30 and 100 m early or late): the start within 0.011 m by the
  # search, 0.0001 m after the fit; a stationing 0.5 % long or 1 % short: its scale within
  # 9e-6 / 2.1e-5.
  max_offset_m: 5.0          # refinement window: the fitted offset within +- this of the search's
  search_m: null             # half-width of the search about an entry's offset_m (else 0) [m];
                             # null: the longer of profile and record; 0: no search (the fit alone)
  fit_scale: true            # apply the distance scale the search finds (positions and speeds)
  # With lat/lon columns in the profile CSV (profile.columns lat/lon) and GPS fixes in the log,
  # the search starts where the log's fixes lie on the profile's polyline, within +-15 m of it
  # (calibration.json alignment.method "lat/lon: ..."; measured: a log 80 m late, 3 m GPS noise,
  # start 80.10 m from the fixes, 80.0002 m after the fit).
  # Fit the body accelerometer's position [m ahead of the c.o.g.] with the factors; the
  # calibrated vehicle's sensors block then holds it. auto: when the vehicle file declares no
  # sensors (the c.o.g. is then an assumption; a bus's sensor 1.5 m ahead left 0.263 of the
  # record unexplained, estimated 1.5003 m, residual 0.019 = the noise); true / false.
  estimate_sensor_position: auto
  # Fit the c.o.g.'s position along the body (axle distances, wheelbase fixed). Off: on the bus
  # (dynamic index 1.1) it is not identifiable (SE 0.18-0.30 m, correlated >= 0.997 with the
  # pitch inertia) and a c.o.g. 0.3 m off is absorbed by the other factors (residual 0.019); on
  # the truck (0.60) it is found within 3 mm and a 0.3 m error unfitted leaves 0.066 with factors
  # on their bounds: turn it on there (config/README.md, "The c.o.g.'s position").
  estimate_cog: false
  # A relative rms residual above 0.10 on any channel is warned first in calibration.json as a
  # poor fit naming the likely causes (misalignment, a noisy speed, the wrong profile), and when
  # a factor then sits on its bound the refusal says so before the bound: a good fit leaves the
  # sensor noise (0.02 for 2 % noise; this example 0.013 / 0.016 body / front axle), a GPS
  # speed with 0.05 m/s noise at 1 Hz integrated into the stationing 0.11 / 0.24.
  allow_bounds: false        # a factor on its bound refuses the calibration (nothing written)
  # Fitted factors (relative to the nominal vehicle). The overall mass scale cannot be told from
  # accelerations, so one mass is held: here the body's (sprung mass at its data-sheet value) and
  # the front unsprung mass is fitted. selfcal's default (KNOWN_ROAD_FACTORS) holds the front
  # unsprung mass and fits the payload instead; on the example's true car (sprung mass 0.918 x,
  # front unsprung mass 1.092 x the data sheet) that put payload_fraction on its bound 0 and the
  # calibration was refused: the equivalent body is LIGHTER than the data sheet, which a payload
  # >= 0 cannot express. With the body held, the calibrated car came out as the true car scaled
  # by one number (1.089 = 1 / 0.918, every fitted mass, stiffness and damping within 1.079-1.092;
  # pitch inertia 1.108), which leaves its accelerations, and so the trained model, unchanged.
  # What it buys (default example, 600 segments, the range model trained on each car in turn):
  # the data-sheet car |IRI error| median 4.7 %, 90th percentile 9.3 %, mean +5.1 %; the
  # calibrated car 2.0 %, 5.4 %, -0.5 %; the true car itself (the inverse crime, a bound) 2.0 %,
  # 5.4 %, -0.6 %. Band R is 0.975 in all three: the calibration corrects the IRI's scale.
  # Chosen on VALIDATION data (bench/choose_on_validation.py: five other true cars, seeds
  # 9601-9605, each on its own known stretch, seeds 9611-9615; none is the example's test car):
  # holding the body and fitting both unsprung masses was refused on 0 of 5 cars, calibrated car
  # = true car x one scale within 0.25 % rms (max 1.63 %), IRI of its range model within 0.17 %
  # (p90 per 100 m) of the true car's model; the selfcal default (front unsprung mass held,
  # payload fitted) was refused on 2 of 5, rear unsprung mass held on 3 of 5, all three masses
  # held 4.6 % rms and 3.6 % IRI. See config/README.md, "calibration.factors".
  factors: [pitch_inertia, front_suspension_stiffness, rear_suspension_stiffness,
            front_suspension_damping, rear_suspension_damping, front_tyre_stiffness,
            rear_tyre_stiffness, front_unsprung_mass, rear_unsprung_mass]
  route: {lat: -25.7700, lon: 28.2100, heading_deg: 90.0, meander_deg: 10.0, meander_wavelength_m: 1500.0}

# The car's range model: simulated drives of the CALIBRATED vehicle across its operating range.
training:
  drives: 100
  seed: 9100
  length_m: 500.0
  speed_range_kmh: [30.0, 100.0]
  # The calibration drive itself (the real logger record over the measured stretch) as one more
  # training drive: put on the road.dx_m grid as every survey record is, its target the measured
  # profile shifted by the calibration's fitted offset_m (roadpipe.applications.survey_model.calibration_training_drive;
  # the model's metadata training_drives lists it). false: the simulated drives alone.
  # Measured (default example, 600 segments): with it median band R 0.9752, |IRI error| median
  # 2.04 %, p90 5.39 %; without 0.9755, 2.01 %, 5.40 % -- no change: 2 km of one steady speed
  # beside 50 km of simulated drives of a well-calibrated car. It matters where the model is poor.
  include_calibration_drives: true

range_linear:
  channels: [accel_sprung_mps2, accel_front_axle_mps2]
  taps_m: [[-15.0, -5.0, 1.0], [-5.0, 15.0, 0.25], [15.0, 30.0, 1.0]]
  speed_basis: {centre_kmh: 65.0, scale_kmh: 35.0, degree: 3}
  ridge: gcv
  amplitude_correction: true
  payload_basis: true

# The example survey: logger files simulated from the example's TRUE car (seeded; not committed data).
example:
  # The car that really drives: roadpipe.physics.vehicle.nominal_parameters(vehicle, uncertainty, seed),
  # every mass, stiffness and damping of the data sheet off by its own factor in [1-u, 1+u]
  # (as the main workflow's nominal truck). The survey never sees it: it calibrates the data
  # sheet's vehicle on the known road instead (no inverse crime).
  true_vehicle: {uncertainty: 0.10, seed: 9400}
  # Files that re-drive roads 0, 1, ... of the survey files (same profile, same lat/lon) with
  # a speed profile, payload and noise of their own, as a fleet re-drives a road on another day;
  # the repeatability check finds them by lat/lon only (the names do not say which they are).
  repeats: 10
  # Deliberately malformed logger files (a text cell, "overflow", in the body accelerometer's
  # column) after the others, so the example shows a refused file: a file read_logger or the
  # reconstruction refuses gets status "refused" with its one-line reason in survey/drives.csv
  # (and once on stderr), no segments; its job still succeeds and the other files complete
  # (rules survey_drive_<k>, roadpipe.applications.survey.run_drive). 0 for none.
  malformed_files: 1
  files: 50                  # >= 50 files ...
  length_m: 1000.0           # ... of >= 1 km: 50 km of road
  seed: 9300
  speed_range_kmh: [35.0, 90.0]
  min_speed_kmh: 35.0
  gps: {rate_hz: 5.0, lost_fix_fraction: 0.002}
  route: {lat: -25.7479, lon: 28.2293, heading_deg: 30.0, meander_deg: 40.0, meander_wavelength_m: 2500.0}

# Repeatability (rule survey_repeatability): two segments of different drives cover the same
# stretch when both their start points and their end points lie within tolerance_m by lat/lon
# (same direction). 10 m: about twice the ~4.9 m (95 %, open sky) horizontal error GPS.gov
# quotes for GPS-enabled smartphones; the example's simulated GPS has no position error.
repeatability:
  tolerance_m: 10.0
