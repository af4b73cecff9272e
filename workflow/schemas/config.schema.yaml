$schema: "https://json-schema.org/draft/2020-12/schema"
description: roadpipe workflow configuration (see config/README.md for every key)
type: object
additionalProperties: false
definitions:
  iso_class: {type: string, enum: [A, B, C, D, E, F, G, H]}
  bound: {type: string, enum: [lower, mean, upper]}
  positive: {type: number, exclusiveMinimum: 0}
  speeds: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0, maximum: 200}}
  channel: {type: string, enum: [accel_sprung_mps2, accel_pitch_radps2, accel_front_axle_mps2, accel_rear_axle_mps2, accel_seat_mps2, accel_torso_mps2, accel_head_mps2, accel_upper_body_mps2]}
  channels: {type: array, minItems: 1, uniqueItems: true, items: {$ref: "#/definitions/channel"}}
  pothole:
    type: object
    additionalProperties: false
    required: [start_m, width_m, amplitude_m]
    properties:
      start_m: {type: number, minimum: 0}
      width_m: {$ref: "#/definitions/positive"}
      amplitude_m: {type: number}
  section:
    type: object
    additionalProperties: false
    required: [start_m, length_m, wavelength_m, amplitude_m]
    properties:
      start_m: {type: number, minimum: 0}
      length_m: {$ref: "#/definitions/positive"}
      wavelength_m: {$ref: "#/definitions/positive"}
      amplitude_m: {type: number}
  scenario:
    type: object
    additionalProperties: false
    required: [bound, speeds_kmh, repetitions, seed]
    oneOf:
      - {required: [iso_class]}
      - {required: [iso_classes]}
    properties:
      iso_class: {$ref: "#/definitions/iso_class"}
      iso_classes: {type: array, minItems: 1, items: {$ref: "#/definitions/iso_class"}}
      bound: {$ref: "#/definitions/bound"}
      speeds_kmh: {$ref: "#/definitions/speeds"}
      repetitions: {type: integer, minimum: 1}
      seed: {type: integer, minimum: 0}
      pothole: {$ref: "#/definitions/pothole"}
      noise_band_hz: {type: array, minItems: 2, maxItems: 2, items: {$ref: "#/definitions/positive"}}
      noise_to_signal: {type: array, minItems: 1, items: {type: number, minimum: 0, maximum: 5}}
      payload_fraction: {type: array, minItems: 1, items: {type: number, minimum: 0, maximum: 2}}
  drive_set:
    type: object
    additionalProperties: false
    required: [drives, seed]
    properties:
      drives: {type: integer, minimum: 1}
      seed: {type: integer, minimum: 0}
  range:
    type: array
    minItems: 2
    maxItems: 2
    items: {type: number, minimum: 0}
  generalisation:
    type: object
    additionalProperties: false
    required: [drives, seed, iso_classes, amplitudes, speed_range_kmh, speed_profiles, min_speed_kmh,
               log_rate_hz, payload_range, noise_range, defects, pothole_width_m, pothole_depth_m]
    properties:
      drives: {type: integer, minimum: 1}
      seed: {type: integer, minimum: 0}
      iso_classes: {type: array, minItems: 1, items: {$ref: "#/definitions/iso_class"}}
      amplitudes: {type: string, enum: [deterministic, random]}
      speed_range_kmh: {$ref: "#/definitions/range"}
      speed_profiles:
        type: object
        additionalProperties: false
        minProperties: 1
        properties:
          constant: {type: integer, minimum: 0}
          sinusoid: {type: integer, minimum: 0}
          ramps: {type: integer, minimum: 0}
          stop_and_go: {type: integer, minimum: 0}
      min_speed_kmh: {type: number, exclusiveMinimum: 0}
      sinusoid_kmh: {$ref: "#/definitions/range"}   # default [30, 70]
      cruise_kmh: {$ref: "#/definitions/range"}     # default [30, 60]
      log_rate_hz: {type: number, minimum: 20}
      payload_range: {$ref: "#/definitions/range"}
      noise_range: {$ref: "#/definitions/range"}
      defects:
        type: object
        additionalProperties: false
        required: [pothole, patch]
        properties:
          pothole: {type: number, minimum: 0, maximum: 1}
          patch: {type: number, minimum: 0, maximum: 1}
      pothole_width_m: {$ref: "#/definitions/range"}
      pothole_depth_m: {$ref: "#/definitions/range"}
  network_narx:
    type: object
    additionalProperties: false
    required: [channels, input_delays, feedback_delays, hidden]
    properties:
      channels: {$ref: "#/definitions/channels"}
      input_delays: {type: integer, minimum: 1, maximum: 200}
      feedback_delays: {type: integer, minimum: 1, maximum: 200}
      hidden: {type: integer, minimum: 1, maximum: 500}
  network_lookahead:
    type: object
    additionalProperties: false
    required: [channels, taps_m, hidden]
    properties:
      epochs: {type: integer, minimum: 1}
      channels: {$ref: "#/definitions/channels"}
      taps_m:
        type: array
        minItems: 1
        items: {type: array, minItems: 3, maxItems: 3, items: {type: number}}
      hidden: {type: integer, minimum: 1, maximum: 500}
required: [results_dir, road, speeds_kmh, train_classes, classes, train_bounds, simulation, networks, baselines, training, table4, scenarios, damage_scenarios, assessment, figures, vehicle]
properties:
  range_models:
    type: object
    additionalProperties: false
    required: [train, validation, speed_range_kmh, range_linear]
    properties:
      train: {$ref: "#/definitions/drive_set"}
      validation: {$ref: "#/definitions/drive_set"}
      speed_range_kmh: {$ref: "#/definitions/range"}
      # the truck of the default's range drives: nominal = baselines.kalman.nominal (the one
      # the Kalman route believes in); the bounds (range_linear_true_vehicle) use the exact one
      vehicle: {type: string, enum: [nominal]}
      range_linear:
        type: object
        additionalProperties: false
        required: [channels, taps_m, speed_basis, ridge]
        properties:
          channels: {$ref: "#/definitions/channels"}
          taps_m:
            type: array
            minItems: 1
            items: {type: array, minItems: 3, maxItems: 3, items: {type: number}}
          speed_basis:
            type: object
            additionalProperties: false
            required: [centre_kmh, scale_kmh, degree]
            properties:
              centre_kmh: {type: number, exclusiveMinimum: 0}
              scale_kmh: {type: number, exclusiveMinimum: 0}
              degree: {type: integer, minimum: 0, maximum: 8}
              variable: {type: string, enum: [speed, log_speed]}   # default speed
          ridge: {oneOf: [{type: string, enum: [gcv]}, {type: number, exclusiveMinimum: 0}]}
          amplitude_correction: {type: boolean}
          payload_basis: {type: boolean}
  results_dir: {type: string, minLength: 1}
  road:
    type: object
    additionalProperties: false
    required: [length_m, dx_m, psd]
    properties:
      length_m: {type: number, minimum: 16}
      dx_m: {$ref: "#/definitions/positive"}
      psd:
        type: object
        additionalProperties: false
        required: [n0_cpm, waviness, waviness_high, band_cpm]
        properties:
          n0_cpm: {$ref: "#/definitions/positive"}
          waviness: {$ref: "#/definitions/positive"}
          waviness_high: {type: [number, "null"], exclusiveMinimum: 0}
          band_cpm: {type: array, minItems: 2, maxItems: 2, items: {$ref: "#/definitions/positive"}}
  speeds_kmh: {$ref: "#/definitions/speeds"}
  train_classes: {type: array, minItems: 1, uniqueItems: true, items: {$ref: "#/definitions/iso_class"}}
  classes:
    type: object
    minProperties: 1
    propertyNames: {$ref: "#/definitions/iso_class"}
    additionalProperties:
      type: object
      additionalProperties: false
      required: [train_seed]
      properties:
        train_seed: {type: integer, minimum: 0}
  train_bounds: {type: array, minItems: 1, uniqueItems: true, items: {$ref: "#/definitions/bound"}}
  simulation:
    type: object
    additionalProperties: false
    required: [internal_rate_hz, antialias, extraneous_forces, force_seed]
    properties:
      internal_rate_hz: {type: number, minimum: 1000}
      antialias: {type: string, enum: [zero_phase, causal, none]}
      extraneous_forces: {type: boolean}
      force_seed: {type: integer, minimum: 0}
  networks:
    type: object
    additionalProperties: false
    required: [narx, lookahead]
    properties:
      narx: {$ref: "#/definitions/network_narx"}
      lookahead: {$ref: "#/definitions/network_lookahead"}
  baselines:
    type: object
    additionalProperties: false
    required: [linear, kalman]
    properties:
      linear:
        type: object
        additionalProperties: false
        required: [channels, taps_m, ridge]
        properties:
          channels: {$ref: "#/definitions/channels"}
          taps_m:
            type: array
            minItems: 1
            items: {type: array, minItems: 3, maxItems: 3, items: {type: number}}
          ridge: {oneOf: [{type: string, enum: [gcv]}, {type: number, exclusiveMinimum: 0}]}
      kalman:
        type: object
        additionalProperties: false
        required: [channels, noise_to_signal, corner_cpm, nominal]
        properties:
          channels: {$ref: "#/definitions/channels"}
          noise_to_signal: {type: number, exclusiveMinimum: 0}
          corner_cpm: {type: number, exclusiveMinimum: 0}
          antialias: {type: string, enum: [zero_phase, causal, none]}
          selfcal_scenarios:
            description: scenarios kalman_selfcal runs on (it calibrates on every record, ~1-5 s each)
            type: array
            items: {type: string}
          selfcal_segment_m: {type: number, minimum: 16, description: "kalman_selfcal's likelihood segment [m] (default 128)"}
          nominal:
            type: object
            additionalProperties: false
            required: [uncertainty, seed]
            properties:
              uncertainty: {type: number, minimum: 0, exclusiveMaximum: 0.5}
              seed: {type: integer, minimum: 0}
  training:
    type: object
    additionalProperties: false
    required: [epochs, mu, mu_dec, mu_inc, mu_max, min_grad, seed, threads]
    properties:
      epochs: {type: integer, minimum: 1}
      mu: {$ref: "#/definitions/positive"}
      mu_dec: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      mu_inc: {type: number, exclusiveMinimum: 1}
      mu_max: {$ref: "#/definitions/positive"}
      min_grad: {type: number, minimum: 0}
      seed: {type: integer, minimum: 0}
      threads: {type: integer, minimum: 1}
  table4:
    type: object
    additionalProperties: false
    required: [train_class, epochs, rows, combos]
    properties:
      train_class: {$ref: "#/definitions/iso_class"}
      rows: {type: array, minItems: 1, uniqueItems: true, items: {type: string}}
      epochs: {type: integer, minimum: 1}
      combos:
        type: object
        minProperties: 1
        additionalProperties:
          type: object
          additionalProperties: false
          required: [channels, delays]
          properties:
            channels: {$ref: "#/definitions/channels"}
            delays: {type: integer, minimum: 1, maximum: 200}
  scenarios:
    type: object
    additionalProperties: false
    properties:
      classes: {$ref: "#/definitions/scenario"}
      pothole: {$ref: "#/definitions/scenario"}
      damage: {$ref: "#/definitions/scenario"}
      noise: {$ref: "#/definitions/scenario"}
      payload: {$ref: "#/definitions/scenario"}
      generalisation: {$ref: "#/definitions/generalisation"}
    required: [classes, pothole, damage, noise, payload]
  damage_scenarios:
    type: object
    minProperties: 1
    additionalProperties: {type: array, minItems: 1, items: {$ref: "#/definitions/section"}}
  assessment:
    type: object
    additionalProperties: false
    required: [observable_band_m, iri_segment_m, classify_band_cpm, welch_nperseg, selection]
    properties:
      observable_band_m: {type: array, minItems: 2, maxItems: 2, items: {$ref: "#/definitions/positive"}}
      iri_segment_m: {$ref: "#/definitions/positive"}
      classify_band_cpm: {type: array, minItems: 2, maxItems: 2, items: {$ref: "#/definitions/positive"}}
      welch_nperseg: {type: integer, minimum: 16}
      selection: {type: string, enum: [psd_consistency]}
  figures:
    type: object
    additionalProperties: false
    required: [dpi, protocols, style, per_figure]
    properties:
      dpi: {type: integer, minimum: 50, maximum: 1200}
      protocols:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: string, enum: [persistence, open_loop, closed_loop, lookahead, linear, kalman, kalman_true_vehicle, kalman_selfcal]}
      style:
        type: object
        additionalProperties: false
        properties:
          font_size: {$ref: "#/definitions/positive"}
          line_width: {$ref: "#/definitions/positive"}
          width_in: {$ref: "#/definitions/positive"}
      per_figure:
        type: object
        propertyNames: {pattern: "^fig[0-9]{2}$"}
        additionalProperties:
          type: object
          additionalProperties: false
          properties:
            font_size: {$ref: "#/definitions/positive"}
            line_width: {$ref: "#/definitions/positive"}
            width_in: {$ref: "#/definitions/positive"}
  # a packaged parameter file's name (roadpipe.physics.vehicle.packaged_vehicles) or a YAML path;
  # common.smk loads and validates it (roadpipe.physics.vehicle.load_parameters)
  realism:
    type: object
    additionalProperties: false
    description: the realism scenario (roadpipe.applications.realism); absent = not run
    properties:
      drives: {type: integer, minimum: 1}
      seed: {type: integer}
      length_m: {type: number, minimum: 300}
      gps_length_m: {type: number, minimum: 300}
      kinds:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: string, enum: [truck, forces, odometer, gps, road_law, changing, very_rough, measured, sensor, slow, one_channel, everything]}
      log_rate_hz: {type: number, minimum: 50}
      iso_classes: {type: array, minItems: 1, items: {$ref: "#/definitions/iso_class"}}
      speed_range_kmh: {type: array, minItems: 2, maxItems: 2, items: {type: number, exclusiveMinimum: 0, maximum: 200}}
      payload_range: {type: array, minItems: 2, maxItems: 2, items: {type: number, minimum: 0, maximum: 1}}
      noise_range: {type: array, minItems: 2, maxItems: 2, items: {type: number, minimum: 0, maximum: 1}}
      spread: {type: number, minimum: 0, maximum: 0.4}
      measured_profiles: {type: array, items: {type: string, minLength: 1}}
      # the routes run (roadpipe reconstruct's honest routes, and range_linear+scale,
      # kalman_selfcal+scale with --distance-scale auto); absent = every one
      routes: {type: array, minItems: 1, uniqueItems: true, items: {type: string, minLength: 1}}
  vehicle: {type: string, minLength: 1}
