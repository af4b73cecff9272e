$schema: "https://json-schema.org/draft/2020-12/schema"
description: roadpipe survey config (config/survey.yaml)
# Every object refuses a key it does not list (additionalProperties: false): a misspelt key is
# refused with the nearest known one (roadpipe.applications.specs.validate_config) instead of
# running with the default. A user config's `key: null` removes the default's key where null
# is not a value of its own (config/README.md, "Removing a default").
type: object
additionalProperties: false
definitions:
  range2:
    type: array
    items: {type: number}
    minItems: 2
    maxItems: 2
  positive: {type: number, exclusiveMinimum: 0}
  iso_class: {type: string, pattern: "^[A-H]$"}
  channel: {type: string, enum: [accel_sprung_mps2, accel_pitch_radps2, accel_front_axle_mps2, accel_rear_axle_mps2, accel_seat_mps2, accel_torso_mps2, accel_head_mps2, accel_upper_body_mps2]}
  route:
    type: object
    additionalProperties: false
    required: [lat, lon, heading_deg, meander_deg, meander_wavelength_m]
    properties:
      lat: {type: number, minimum: -90, maximum: 90}
      lon: {type: number, minimum: -180, maximum: 180}
      heading_deg: {type: number}
      meander_deg: {type: number}
      meander_wavelength_m: {$ref: "#/definitions/positive"}
  # how drives are drawn (drive_conditions; training and example may override any of these)
  iso_classes: {type: array, items: {$ref: "#/definitions/iso_class"}, minItems: 1}
  amplitudes: {type: string, enum: [deterministic, random]}
  speed_profiles:
    type: object
    additionalProperties: false
    minProperties: 1
    properties:
      constant: {type: integer, minimum: 0}
      sinusoid: {type: integer, minimum: 0}
      ramps: {type: integer, minimum: 0}
      stop_and_go: {type: integer, minimum: 0}
  min_speed_kmh: {type: number, exclusiveMinimum: 0}   # the vehicle's own: no car-specific floor
  # lowest and highest speed of a sinusoid profile; cruise speeds of a stop_and_go one [km/h]
  sinusoid_kmh: {$ref: "#/definitions/range2"}
  cruise_kmh: {$ref: "#/definitions/range2"}
  log_rate_hz: {type: number, minimum: 50, maximum: 1000}
  defects:
    type: object
    additionalProperties: false
    required: [pothole, patch]
    properties:
      pothole: {type: number, minimum: 0, maximum: 1}
      patch: {type: number, minimum: 0, maximum: 1}
properties:
  results_dir: {type: string, minLength: 1, default: results/survey}
  vehicle: {type: string, minLength: 1, default: passenger_car}
  survey_files: {type: ["string", "null"], default: null}
  calibration_files:
    type: ["array", "null"]
    default: null
    items:
      type: object
      properties:
        logger: {type: string}
        profile: {type: string}
        # the log's start on the profile as known [m] (its sample at x is the vehicle at
        # x + offset_m of the profile's stationing): the centre of the offset search
        offset_m: {type: number}
      required: [logger, profile]
      additionalProperties: false
    minItems: 1
  logger:
    type: object
    additionalProperties: false
    properties:
      mapping:
        # roadpipe name -> the logger file's column; `lat: null` / `lon: null` in a user config
        # remove the example's GPS columns (a logger without GPS)
        type: object
        additionalProperties: false
        properties:
          time_s: {type: string, minLength: 1}
          speed_kmh: {type: string, minLength: 1}
          accel_sprung_mps2: {type: string, minLength: 1}
          accel_front_axle_mps2: {type: string, minLength: 1}
          lat: {type: string, minLength: 1}
          lon: {type: string, minLength: 1}
          distance_m: {type: string, minLength: 1}
      accel_units: {enum: [auto, g, mps2], default: auto}
      speed_units: {enum: [auto, kmh, mps], default: auto}
      gravity: {enum: [auto, remove, keep], default: auto}
      # survey_files: back-to-back files of one trip (a logger rotating its file) as one drive
      # (consecutive), or every file its own drive (none); roadpipe.applications.survey.group_files
      join: {enum: [consecutive, none], default: consecutive}
      # largest gap [s] between one file's last sample and the next's first (null: 3 sample steps)
      join_max_gap_s: {type: [number, "null"], exclusiveMinimum: 0, default: null}
    required: [mapping]
  profile:
    # the calibration stretches' measured profiles (calibration_files[].profile): a CSV's
    # columns and units (roadpipe.physics.formats.read_csv_profile); ERD, OpenCRG and netCDF
    # name and unit their own
    type: object
    default: {}
    additionalProperties: false
    properties:
      columns:
        type: object
        additionalProperties: false
        properties:
          distance_m: {type: string, minLength: 1}
          elevation_m: {type: string, minLength: 1}
          # each station's WGS84 position [deg], optional: the calibration's search starts
          # where the log's GPS fixes lie on the profile (default names lat, lon)
          lat: {type: string, minLength: 1}
          lon: {type: string, minLength: 1}
      units:
        type: object
        additionalProperties: false
        properties:
          distance: {enum: [auto, m, mm, ft, in, km, mi], default: auto}
          elevation: {enum: [auto, m, mm, in, ft], default: auto}
  method: {type: string, enum: [range], default: range}
  segment_m: {type: number, exclusiveMinimum: 0, default: 100.0}
  profile_format: {enum: [csv, erd], default: csv}
  localized:
    type: object
    default: {}
    properties:
      base_m: {type: number, exclusiveMinimum: 0, default: 7.62}
      threshold_m_per_km: {type: number, exclusiveMinimum: 0, default: 14.0}
      merge_gap_m: {type: number, minimum: 0, default: 3.81}
    additionalProperties: false
  allow_extrapolation: {type: boolean, default: false}
  drive_figures: {type: boolean, default: false}
  write_normalised: {type: boolean, default: false}
  drive_netcdf: {type: boolean, default: false}
  drives_per_job: {type: integer, minimum: 1, default: 10}
  road:
    type: object
    additionalProperties: false
    properties:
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
    required: [dx_m, psd]
  simulation:
    # drives logged in time (roadpipe.physics.vehicle.simulate_drive): no extraneous forces
    type: object
    additionalProperties: false
    properties:
      internal_rate_hz: {type: number, minimum: 1000}
      antialias: {type: string, enum: [zero_phase, causal, none]}
    required: [internal_rate_hz, antialias]
  assessment:
    type: object
    additionalProperties: false
    properties:
      observable_band_m: {type: array, minItems: 2, maxItems: 2, items: {$ref: "#/definitions/positive"}}
      iri_segment_m: {$ref: "#/definitions/positive"}
      classify_band_cpm: {type: array, minItems: 2, maxItems: 2, items: {$ref: "#/definitions/positive"}}
      welch_nperseg: {type: integer, minimum: 16}
      selection: {type: string, enum: [psd_consistency]}
    required: [observable_band_m, classify_band_cpm, welch_nperseg]
  drive_conditions:
    type: object
    additionalProperties: false
    properties:
      iso_classes: {$ref: "#/definitions/iso_classes"}
      amplitudes: {$ref: "#/definitions/amplitudes"}
      speed_profiles: {$ref: "#/definitions/speed_profiles"}
      min_speed_kmh: {$ref: "#/definitions/min_speed_kmh"}
      sinusoid_kmh: {$ref: "#/definitions/sinusoid_kmh"}
      cruise_kmh: {$ref: "#/definitions/cruise_kmh"}
      log_rate_hz: {$ref: "#/definitions/log_rate_hz"}
      payload_range: {$ref: "#/definitions/range2"}
      noise_range: {$ref: "#/definitions/range2"}
      defects: {$ref: "#/definitions/defects"}
      pothole_width_m: {$ref: "#/definitions/range2"}
      pothole_depth_m: {$ref: "#/definitions/range2"}
    required: [iso_classes, amplitudes, speed_profiles, min_speed_kmh, log_rate_hz, payload_range,
               noise_range, defects, pothole_width_m, pothole_depth_m]
  training:
    type: object
    additionalProperties: false
    properties:
      drives: {type: integer, minimum: 2}
      seed: {type: integer}
      length_m: {type: number, minimum: 100}
      speed_range_kmh: {$ref: "#/definitions/range2"}
      include_calibration_drives: {type: boolean, default: true}
      # drive_conditions overridden for the training drives
      iso_classes: {$ref: "#/definitions/iso_classes"}
      amplitudes: {$ref: "#/definitions/amplitudes"}
      speed_profiles: {$ref: "#/definitions/speed_profiles"}
      min_speed_kmh: {$ref: "#/definitions/min_speed_kmh"}
      sinusoid_kmh: {$ref: "#/definitions/sinusoid_kmh"}
      cruise_kmh: {$ref: "#/definitions/cruise_kmh"}
      log_rate_hz: {$ref: "#/definitions/log_rate_hz"}
      payload_range: {$ref: "#/definitions/range2"}
      noise_range: {$ref: "#/definitions/range2"}
      defects: {$ref: "#/definitions/defects"}
      pothole_width_m: {$ref: "#/definitions/range2"}
      pothole_depth_m: {$ref: "#/definitions/range2"}
    required: [drives, seed, length_m, speed_range_kmh]
  range_linear:
    type: object
    additionalProperties: false
    required: [channels, taps_m, speed_basis, ridge]
    properties:
      channels: {type: array, minItems: 1, uniqueItems: true, items: {$ref: "#/definitions/channel"}}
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
  # the simulated example: used without survey_files (its logger files) or without
  # calibration_files (its known stretch, driven by example.true_vehicle); its keys are checked
  # only then (roadpipe.applications.survey_example.check_example)
  example:
    type: object
    additionalProperties: false
    properties:
      files: {type: integer, minimum: 1}
      length_m: {type: number, minimum: 100}
      seed: {type: integer}
      speed_range_kmh: {$ref: "#/definitions/range2"}
      gps:
        type: object
        additionalProperties: false
        properties:
          rate_hz: {type: number, minimum: 1, maximum: 10}
          lost_fix_fraction: {type: number, minimum: 0, maximum: 0.05}
        required: [rate_hz, lost_fix_fraction]
      route: {$ref: "#/definitions/route"}
      malformed_files: {type: integer, minimum: 0, default: 1}
      repeats: {type: integer, minimum: 0, default: 10}
      true_vehicle:
        type: object
        additionalProperties: false
        properties:
          # the data sheet the true car is drawn from; default: vehicle (required when unknown)
          vehicle: {type: string, minLength: 1}
          uncertainty: {type: number, minimum: 0, exclusiveMaximum: 0.5}
          seed: {type: integer}
          # the true car's c.o.g. this far [m] ahead of the data sheet's (default 0)
          cog_shift_m: {type: number, minimum: -2, maximum: 2}
        required: [uncertainty, seed]
      # drive_conditions overridden for the example's survey files
      iso_classes: {$ref: "#/definitions/iso_classes"}
      amplitudes: {$ref: "#/definitions/amplitudes"}
      speed_profiles: {$ref: "#/definitions/speed_profiles"}
      min_speed_kmh: {$ref: "#/definitions/min_speed_kmh"}
      sinusoid_kmh: {$ref: "#/definitions/sinusoid_kmh"}
      cruise_kmh: {$ref: "#/definitions/cruise_kmh"}
      log_rate_hz: {$ref: "#/definitions/log_rate_hz"}
      payload_range: {$ref: "#/definitions/range2"}
      noise_range: {$ref: "#/definitions/range2"}
      defects: {$ref: "#/definitions/defects"}
      pothole_width_m: {$ref: "#/definitions/range2"}
      pothole_depth_m: {$ref: "#/definitions/range2"}
  calibration:
    # length_m ... route, runs: the example's known stretch (required only when it is used:
    # check_example); max_offset_m, allow_bounds, factors: every calibration
    type: object
    default: {}
    additionalProperties: false
    properties:
      length_m: {type: number, minimum: 200}
      iso_class: {$ref: "#/definitions/iso_class"}
      seed: {type: integer}
      speed_kmh: {type: number, exclusiveMinimum: 0}
      payload_fraction: {type: number, minimum: 0, maximum: 1}
      noise_to_signal: {type: number, minimum: 0}
      max_offset_m: {type: number, exclusiveMinimum: 0, default: 5.0}
      search_m: {type: ["number", "null"], minimum: 0, default: null}
      fit_scale: {type: boolean, default: true}
      # fit the body accelerometer's position (auto: when the vehicle file declares none)
      estimate_sensor_position: {enum: [auto, true, false], default: auto}
      # fit the c.o.g.'s position along the body (axle distances, wheelbase fixed)
      estimate_cog: {type: boolean, default: false}
      allow_bounds: {type: boolean, default: false}
      factors: {type: array, items: {type: string}, minItems: 1}
      route: {$ref: "#/definitions/route"}
      # several runs over the stretch (roadpipe.applications.survey_model.calibration_runs): vehicle: unknown's
      # training drives, or a named vehicle's calibration runs (combined; one payload_fraction)
      runs:
        type: array
        minItems: 1
        items:
          type: object
          properties:
            speed_kmh:
              type: array
              items: {type: number, exclusiveMinimum: 0}
              minItems: 1
            payload_fraction: {type: number, minimum: 0, maximum: 1}
            noise_to_signal: {type: number, minimum: 0}
          required: [speed_kmh]
          additionalProperties: false
  repeatability:
    type: object
    additionalProperties: false
    properties:
      tolerance_m: {type: number, exclusiveMinimum: 0}
    required: [tolerance_m]
required: [vehicle, logger, road, simulation, assessment, drive_conditions, training, range_linear,
           repeatability]
