# Small configuration for CI and the workflow tests: the whole DAG end to end in a few
# minutes. Used as `snakemake --configfile config/ci.yaml`; it is merged over
# config/config.yaml, so only what differs is here (lists replace, dicts merge).
results_dir: results-ci
road:
  length_m: 128.0
speeds_kmh: [20, 50]
train_classes: [A, C]
networks:
  narx: {input_delays: 4, feedback_delays: 4, hidden: 4}
  lookahead: {taps_m: [[-5.0, 10.0, 0.25]], hidden: 4}
baselines:
  linear: {taps_m: [[-5.0, 10.0, 0.25]]}
  kalman: {selfcal_segment_m: 64.0, selfcal_scenarios: [generalisation]}   # 128 m roads: two likelihood segments; the full config also runs classes and payload
range_models:
  train: {drives: 12}
  validation: {drives: 9}   # >= 9: the conformal IRI calibration's 90 % guarantee
  range_linear: {taps_m: [[-5.0, 10.0, 0.25]]}
training:
  epochs: 4
table4:
  train_class: C
  epochs: 3
  rows: [zs_d8, zuf_d15]
scenarios:
  classes: {iso_classes: [A, C], speeds_kmh: [50], repetitions: 2}
  pothole: {speeds_kmh: [20, 50]}
  damage: {speeds_kmh: [20]}
  noise: {speeds_kmh: [50], repetitions: 2, noise_to_signal: [0.0, 0.2]}
  payload: {iso_class: C, payload_fraction: [0.0, 0.3]}
  generalisation: {drives: 12, iso_classes: [A, C]}
damage_scenarios:
  dam1: [{start_m: 40.0, length_m: 10.0, wavelength_m: 1.0, amplitude_m: 0.002}]
  dam2: [{start_m: 40.0, length_m: 20.0, wavelength_m: 2.0, amplitude_m: 0.003}]
  dam3: [{start_m: 40.0, length_m: 30.0, wavelength_m: 2.0, amplitude_m: 0.004}]
  dam4: [{start_m: 30.0, length_m: 40.0, wavelength_m: 4.0, amplitude_m: 0.006}]
figures:
  dpi: 60
realism:
  drives: 12                 # one drive of each kind
  length_m: 400.0
  gps_length_m: 600.0
  # the default route and the range model (the +scale routes cost 330 of this config's 770
  # job-seconds; the full config runs every route)
  routes: [range_linear, kalman_selfcal]
