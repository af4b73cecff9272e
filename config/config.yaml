# roadpipe workflow configuration: the paper's experimental grid (Ngwangwa et al. 2010).
# Every key is explained in config/README.md; the schema is workflow/schemas/config.schema.yaml.
# Defaults reproduce the paper where it gives a number; where it does not, the choice is ours
# and README says so.

results_dir: results

road:
  length_m: 512.0            # paper: 512 m
  dx_m: 0.25                 # paper: 4 samples per metre
  psd:
    n0_cpm: 0.1              # ISO 8608 datum [cycles/m]; the paper's Eq. 7 writes 1/(2 pi)
    waviness: 2.0            # w (n <= n0)
    waviness_high: null      # null = one slope (ISO 8608); 1.5 = the paper's two-slope Eq. 7
    band_cpm: [0.01, 2.0]    # synthesised wave-number band [cycles/m] (100 m .. 0.5 m)

speeds_kmh: [20, 30, 50, 80]

# The classes that get a network (one per class, the paper's structure), and per class the
# seed of its training roads at the class's lower and upper bound PSD.
train_classes: [A, B, C, D, E, F, G, H]
# One entry per ISO class: the training roads at the class's lower and upper bound PSD.
# Editing one class here reruns that class's roads, responses and networks only (plus the
# reconstructions that use every class network).
classes:
  A: {train_seed: 1001}
  B: {train_seed: 1002}
  C: {train_seed: 1003}
  D: {train_seed: 1004}
  E: {train_seed: 1005}
  F: {train_seed: 1006}
  G: {train_seed: 1007}
  H: {train_seed: 1008}
train_bounds: [lower, upper]

simulation:
  internal_rate_hz: 2000.0   # exact (matrix-exponential) discretisation rate, >= 1 kHz
  antialias: zero_phase      # ideal, delay-free sampling (a logger sampling fast, resampled
                             # offline); causal = the logger's analogue filter (~2 samples late)
  extraneous_forces: false   # engine/driveline and tyre non-uniformity forces (paper: f_ed, f_w)
  force_seed: 0

networks:
  narx:                      # the paper's network: trained open loop, used open or closed loop
    channels: [accel_sprung_mps2]
    input_delays: 15
    feedback_delays: 15
    hidden: 20
  lookahead:                 # beyond the paper: no output feedback, past and future inputs;
    channels: [accel_sprung_mps2]   # one network per class and grid speed
    epochs: 100              # overrides training.epochs (small networks, cheap epochs)
    # taps [from_m, to_m, step_m]: every sample around the axles (0 and +5.5 m), 1 m further out
    taps_m: [[-15.0, -5.0, 1.0], [-5.0, 15.0, 0.25], [15.0, 30.0, 1.0]]
    hidden: 4                # small on purpose: 10-20 neurons overfit (see config/README.md)

# Baselines beside the networks: a learned linear inverse and a model-based smoother.
baselines:
  linear:                    # non-causal FIR by ridge regression, one per class and grid speed
    channels: [accel_sprung_mps2]
    taps_m: [[-15.0, -5.0, 1.0], [-5.0, 15.0, 0.25], [15.0, 30.0, 1.0]]   # as lookahead
    ridge: gcv               # generalised cross-validation; or a number (relative ridge)
  kalman:                    # Kalman filter + RTS smoother on the 8-DOF model + road model
    channels: [accel_sprung_mps2, accel_front_axle_mps2]   # as roadpipe reconstruct --method kalman
    selfcal_scenarios: [classes, payload, generalisation]  # kalman_selfcal (self-calibrated): ~1-5 s a record
    noise_to_signal: 0.01    # assumed sensor noise (rms relative to each channel)
    corner_cpm: 0.005        # road prior: n^-2 with a corner at 1/(200 m), beyond the observable
                             # band (not the synthesis band's 0.01; see roadpipe.estimators.kalman)
    nominal:                 # the vehicle the smoother believes in (no inverse crime):
      uncertainty: 0.10      # each mass, stiffness, damping x U(1 - u, 1 + u), one seeded draw
      seed: 11

# Beyond the paper: ONE reconstructor for the whole operating range, trained on
# drives like the generalisation set's (every other drive setting — classes, payload, noise,
# speed profiles, defects, logging — follows scenarios.generalisation) on their own seeds.
range_models:
  train: {drives: 100, seed: 8100}
  validation: {drives: 30, seed: 8200}   # for tuning; never a test set
  speed_range_kmh: [15.0, 85.0]           # constant speeds of the training drives
  vehicle: nominal           # the truck of range_linear's drives: baselines.kalman.nominal, the one
                             # the Kalman route believes in (range_linear_true_vehicle: the exact one, a bound)
  range_linear:              # speed-varying FIR by ridge regression (roadpipe.reconstruction.reconstructors)
    channels: [accel_sprung_mps2, accel_front_axle_mps2]
    taps_m: [[-15.0, -5.0, 1.0], [-5.0, 15.0, 0.25], [15.0, 30.0, 1.0]]
    speed_basis: {centre_kmh: 50.0, scale_kmh: 30.0, degree: 3}   # weights cubic in speed
    ridge: gcv
    amplitude_correction: true   # per-band gains from the training drives (IRI, class)
    payload_basis: true      # weights also linear in a payload estimated from the record itself

training:
  epochs: 40                 # trainbr's default is 1000; capped for the 15-minute budget
                             # (the NARX's E_D is within 10 % of its 120-epoch value by epoch 10)
  mu: 0.005
  mu_dec: 0.1
  mu_inc: 10.0
  mu_max: 1.0e+10
  min_grad: 1.0e-7
  seed: 7
  threads: 1

# Table 4: input channels and delays (paper trains these on one data set; ours: class C).
table4:
  train_class: C
  epochs: 30
  rows: [zs_d8, zs_d15, zuf_d15, zs_zuf_d15, zs_zuf_z1_d8, zs_zuf_z1_d15]
  combos:
    zs_d8:        {channels: [accel_sprung_mps2], delays: 8}
    zs_d15:       {channels: [accel_sprung_mps2], delays: 15}
    zuf_d15:      {channels: [accel_front_axle_mps2], delays: 15}
    zs_zuf_d15:   {channels: [accel_sprung_mps2, accel_front_axle_mps2], delays: 15}
    zs_zuf_z1_d8: {channels: [accel_sprung_mps2, accel_front_axle_mps2, accel_torso_mps2], delays: 8}
    zs_zuf_z1_d15: {channels: [accel_sprung_mps2, accel_front_axle_mps2, accel_torso_mps2], delays: 15}

# Held-out test sets (fresh seeds). Each scenario is one simulation job and one
# reconstruction job per network family.
scenarios:
  classes:                   # Section 5.1, Figs 6-7
    iso_classes: [A, C, D, F]
    bound: mean
    speeds_kmh: [50]
    repetitions: 10
    seed: 5100
  pothole:                   # Section 5.2, Fig 8
    iso_class: A
    bound: mean
    speeds_kmh: [20, 30, 50, 80]
    repetitions: 1
    seed: 5200
    pothole: {start_m: 50.0, width_m: 2.0, amplitude_m: -0.012}
  damage:                    # Section 5.3, Figs 9-13
    iso_class: A
    bound: mean
    speeds_kmh: [20, 30, 50, 80]
    repetitions: 1
    seed: 5300
  noise:                     # Section 5.5, Figs 14-15
    iso_class: A
    bound: mean
    speeds_kmh: [20, 30, 50, 80]
    repetitions: 10
    seed: 5500
    pothole: {start_m: 50.0, width_m: 2.0, amplitude_m: -0.012}
    noise_band_hz: [1.0, 25.0]
    noise_to_signal: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
  payload:                   # Section 5.6, Figs 16-17
    iso_class: E
    bound: lower
    speeds_kmh: [20]
    repetitions: 1
    seed: 5600
    payload_fraction: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]

  generalisation:            # beyond the paper: drives unlike the training grid, every method's test set
    drives: 120              # one road per drive; class cycles through iso_classes
    seed: 7100               # streams SeedSequence([seed, purpose, drive]), disjoint from training
    iso_classes: [A, B, C, D, E, F]   # Gd(n0) log-uniform between the class bounds
    amplitudes: random       # complex-Gaussian spectral coefficients (road.amplitudes)
    speed_range_kmh: [20.0, 80.0]     # constant speeds drawn uniformly (not the grid speeds)
    speed_profiles: {constant: 3, sinusoid: 1, ramps: 1, stop_and_go: 1}   # weights, cycled
    min_speed_kmh: 10.0      # lowest speed of a stop-and-go slow-down
    log_rate_hz: 200.0       # drives are logged in time (GPS speed + IMU), then resampled
    payload_range: [0.0, 0.5]         # payload / unladen GVW, uniform
    noise_range: [0.0, 0.05]          # white sensor noise rms / signal rms, uniform
    defects: {pothole: 0.35, patch: 0.15}   # share of drives with a pothole / damaged patch
    pothole_width_m: [0.5, 2.0]
    pothole_depth_m: [0.02, 0.06]

# Damage scenarios Dam #1..#4 (the paper gives no numbers): sinusoidal deterioration added
# over road sections; each later scenario has longer sections and longer/deeper defects.
damage_scenarios:
  dam1: [{start_m: 100.0, length_m: 10.0, wavelength_m: 1.0, amplitude_m: 0.002}]
  dam2: [{start_m: 100.0, length_m: 20.0, wavelength_m: 1.0, amplitude_m: 0.003},
         {start_m: 300.0, length_m: 10.0, wavelength_m: 2.0, amplitude_m: 0.003}]
  dam3: [{start_m: 100.0, length_m: 30.0, wavelength_m: 2.0, amplitude_m: 0.004},
         {start_m: 250.0, length_m: 20.0, wavelength_m: 1.0, amplitude_m: 0.003},
         {start_m: 400.0, length_m: 12.0, wavelength_m: 3.0, amplitude_m: 0.004}]
  dam4: [{start_m: 80.0, length_m: 40.0, wavelength_m: 4.0, amplitude_m: 0.006},
         {start_m: 200.0, length_m: 30.0, wavelength_m: 2.0, amplitude_m: 0.005},
         {start_m: 320.0, length_m: 18.0, wavelength_m: 3.0, amplitude_m: 0.005},
         {start_m: 420.0, length_m: 12.0, wavelength_m: 1.0, amplitude_m: 0.004}]

assessment:
  observable_band_m: [1.0, 50.0]   # wavelengths kept for the band-limited R and error
  iri_segment_m: 20.0
  classify_band_cpm: [0.05, 1.0]   # band of the Gd(n0) fit (w fixed)
  welch_nperseg: 256
  # Class selection without the true profile: "psd_consistency" picks the class network
  # whose reconstruction's ISO class agrees with the class it was trained for, best fit
  # first (see roadpipe.estimators.select).  The paper's choice (minimum error against the true profile)
  # is also reported, labelled "oracle".
  selection: psd_consistency

figures:
  dpi: 150
  # protocols drawn in the paper's figures (all methods are in the compare_* figures)
  protocols: [persistence, open_loop, closed_loop, lookahead]
  style: {font_size: 9, line_width: 1.0, width_in: 7.0}
  per_figure: {}             # e.g. fig06: {width_in: 9.0}; editing one reruns only that figure

realism:                     # drives that break what the simulator shares with itself (never tuned on)
  drives: 48                 # kinds cycled: 4 drives of each of the 12, each on its own truck draw
  seed: 9100                 # its own seed: streams SeedSequence([seed, purpose, drive])
  length_m: 1000.0           # driven length [m]
  gps_length_m: 2000.0       # the drives with lat/lon fixes (stationing is judged over 2 km)
  kinds: [truck, forces, odometer, gps, road_law, changing, very_rough, measured, sensor, slow, one_channel, everything]
  log_rate_hz: 200.0
  iso_classes: [B, C, D, E]  # Gd(n0) log-uniform between the class bounds (kinds without a road law of their own)
  speed_range_kmh: [25.0, 75.0]   # cruise speed; +-5-15 % slow waves along the road
  payload_range: [0.0, 0.5]
  noise_range: [0.005, 0.03] # white sensor noise rms / signal rms
  spread: 0.10               # the true truck: every mass, stiffness, damping x U(0.9, 1.1) of the data sheet
  measured_profiles: [tests/data/erpug/low_dx_50mm.txt, tests/data/erpug/medium_dx_50mm.txt,
                      tests/data/erpug/high_dx_50mm.txt]   # relative to the repository

vehicle: haul_truck          # packaged src/roadpipe/data/haul_truck.yaml (Tables 1-3), or a
                             # path to a YAML file of the same layout
