# roadpipe survey with vehicle: unknown (no vehicle model; workflow/Snakefile.survey):
#   snakemake -j2 -s workflow/Snakefile.survey --keep-going all --configfile config/survey_unknown.yaml
# Merged over config/survey.yaml (the Snakefile's configfile; dictionaries merge key by key,
# lists replace): everything not set here is the known-vehicle example's -- the same true car,
# the same 61 survey files (same seeds), the same known 2 km stretch (calibration: length,
# class, seed, route) -- so the two runs differ in the vehicle knowledge only.
# Measured (this command; 30 min 51 s wall on 2 cores loaded by other sessions): 60 of 61 files,
# 600 segments; median band R 0.936, |IRI error| per segment median 19.6 %, 90th percentile
# 53.3 %, mean +24.4 % (the known vehicle, config/survey.yaml: 0.975, 2.0 %, 5.4 %). The runs
# below are driven empty and the survey files carry 0-0.3 of the payload capacity: each drive's
# IRI error follows its payload (R = 0.96, about +20 % per 0.1 of payload). survey/calibration.json's
# held-out check (each run reconstructed by the model of the other four: band R 0.958, |IRI
# error| median 4.7 %, p90 16.0 %) cannot see that, as no run is loaded. With the commented
# payload_fractions below (chosen after seeing this, so not a blind result): band R 0.959,
# |IRI error| median 3.4 %, p90 15.1 %, mean +4.1 %.
results_dir: results/survey_unknown

# No vehicle model: no known-road calibration, no simulated training drives. The range model
# is trained on the calibration drives alone (roadpipe.applications.survey_model.fit_calibration_model), each a
# logger file + the measured profile of its stretch; at least 3 of them, at speeds spanning the
# survey's (checked when the workflow starts; survey.check_calibration_set).
vehicle: unknown

# Payload basis off: it is fitted on each training drive's known payload, which only simulated
# drives of a vehicle model have (refused otherwise).
range_linear:
  payload_basis: false

calibration:
  # Several runs over the same known stretch (config/survey.yaml's calibration length_m, iso_class,
  # seed), each a logger file of the true car: speed knots evenly spaced from start to
  # end (one knot: constant), driven empty (calibration.payload_fraction) with the calibration
  # noise. Run 0 is the known-vehicle example's calibration drive (same file). Together they
  # span 30-95 km/h, the survey files 30.0-86.5 (survey.example_speed_span: the sinusoid and
  # stop-and-go profiles reach 30).
  runs:
    - {speed_kmh: [60.0]}
    - {speed_kmh: [30.0]}                                # , payload_fraction: 0.3}
    - {speed_kmh: [95.0]}                                # , payload_fraction: 0.15}
    - {speed_kmh: [30.0, 95.0]}                          # , payload_fraction: 0.15}
    - {speed_kmh: [90.0, 40.0, 85.0, 30.0, 70.0]}        # , payload_fraction: 0.3}

example:
  # the example's data sheet, from which its true car is drawn (vehicle is unknown): the same
  # true car as config/survey.yaml's
  true_vehicle: {vehicle: passenger_car, uncertainty: 0.10, seed: 9400}
