$schema: "https://json-schema.org/draft/2020-12/schema"
description: roadpipe survey config (config/survey.yaml)
type: object
definitions:
  range2:
    type: array
    items: {type: number}
    minItems: 2
    maxItems: 2
  route:
    type: object
    required: [lat, lon, heading_deg, meander_deg, meander_wavelength_m]
properties:
  results_dir: {type: string, default: results/survey}
  vehicle: {type: string, default: passenger_car}
  survey_files: {type: ["string", "null"], default: null}
  calibration_files:
    type: ["array", "null"]
    default: null
    items:
      type: object
      properties:
        logger: {type: string}
        profile: {type: string}
      required: [logger, profile]
      additionalProperties: false
    minItems: 1
  logger:
    type: object
    properties:
      mapping:
        type: object
        propertyNames:
          enum: [time_s, speed_kmh, accel_sprung_mps2, accel_front_axle_mps2, lat, lon, distance_m]
        additionalProperties: {type: string}
      accel_units: {enum: [auto, g, mps2], default: auto}
      speed_units: {enum: [auto, kmh, mps], default: auto}
      gravity: {enum: [auto, remove, keep], default: auto}
    required: [mapping]
  method: {type: string, enum: [range], default: range}
  segment_m: {type: number, exclusiveMinimum: 0, default: 100.0}
  profile_format: {enum: [csv, erd], default: csv}
  localized:
    type: object
    default: {}
    properties:
      base_m: {type: number, exclusiveMinimum: 0, default: 7.62}
      threshold_m_per_km: {type: number, exclusiveMinimum: 0, default: 10.0}
      merge_gap_m: {type: number, minimum: 0, default: 7.62}
    additionalProperties: false
  allow_extrapolation: {type: boolean, default: true}
  drive_figures: {type: boolean, default: false}
  write_normalised: {type: boolean, default: false}
  drive_netcdf: {type: boolean, default: false}
  drives_per_job: {type: integer, minimum: 1, default: 10}
  road:
    type: object
    properties:
      dx_m: {type: number, exclusiveMinimum: 0}
      psd: {type: object}
    required: [dx_m, psd]
  simulation:
    type: object
    required: [internal_rate_hz, antialias]
  assessment:
    type: object
    required: [observable_band_m, classify_band_cpm, welch_nperseg]
  drive_conditions:
    type: object
    properties:
      iso_classes: {type: array, items: {type: string, pattern: "^[A-H]$"}, minItems: 1}
      min_speed_kmh: {type: number, minimum: 30}
      log_rate_hz: {type: number, minimum: 50, maximum: 1000}
    required: [iso_classes, amplitudes, speed_profiles, min_speed_kmh, log_rate_hz, payload_range,
               noise_range, defects, pothole_width_m, pothole_depth_m]
  training:
    type: object
    properties:
      drives: {type: integer, minimum: 2}
      seed: {type: integer}
      length_m: {type: number, minimum: 100}
      speed_range_kmh: {$ref: "#/definitions/range2"}
      include_calibration_drives: {type: boolean, default: true}
    required: [drives, seed, length_m, speed_range_kmh]
  range_linear:
    type: object
    required: [channels, taps_m, speed_basis]
  example:
    type: object
    properties:
      files: {type: integer, minimum: 1}
      length_m: {type: number, minimum: 100}
      seed: {type: integer}
      speed_range_kmh: {$ref: "#/definitions/range2"}
      gps:
        type: object
        properties:
          rate_hz: {type: number, minimum: 1, maximum: 10}
          lost_fix_fraction: {type: number, minimum: 0, maximum: 0.05}
        required: [rate_hz, lost_fix_fraction]
      route: {$ref: "#/definitions/route"}
      malformed_files: {type: integer, minimum: 0, default: 1}
      repeats: {type: integer, minimum: 0, default: 10}
      true_vehicle:
        type: object
        properties:
          # the data sheet the true car is drawn from; default: vehicle (required when unknown)
          vehicle: {type: string}
          uncertainty: {type: number, minimum: 0, exclusiveMaximum: 0.5}
          seed: {type: integer}
        required: [uncertainty, seed]
    required: [files, length_m, seed, speed_range_kmh, gps, route, true_vehicle]
  calibration:
    type: object
    properties:
      length_m: {type: number, minimum: 200}
      iso_class: {type: string, pattern: "^[A-H]$"}
      seed: {type: integer}
      speed_kmh: {type: number, minimum: 30}
      payload_fraction: {type: number, minimum: 0, maximum: 1}
      noise_to_signal: {type: number, minimum: 0}
      max_offset_m: {type: number, exclusiveMinimum: 0, default: 5.0}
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
              items: {type: number, minimum: 30}
              minItems: 1
            payload_fraction: {type: number, minimum: 0, maximum: 1}
            noise_to_signal: {type: number, minimum: 0}
          required: [speed_kmh]
          additionalProperties: false
    required: [length_m, iso_class, seed, speed_kmh, payload_fraction, noise_to_signal, route]
  repeatability:
    type: object
    properties:
      tolerance_m: {type: number, exclusiveMinimum: 0}
    required: [tolerance_m]
required: [vehicle, logger, road, simulation, assessment, drive_conditions, training, range_linear,
           example, calibration, repeatability]
