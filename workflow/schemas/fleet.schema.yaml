$schema: "https://json-schema.org/draft/2020-12/schema"
description: roadpipe fleet config (config/fleet.yaml)
type: object
additionalProperties: false
definitions:
  positive: {type: number, exclusiveMinimum: 0}
properties:
  results_dir: {type: string, minLength: 1}
  drives_dir: {type: string, minLength: 1}
  network: {type: [string, "null"]}
  vehicles:
    oneOf:
      - {type: string, minLength: 1}
      - type: object
        minProperties: 1
        additionalProperties:
          type: object
          additionalProperties: false
          required: [models]
          properties:
            models: {type: string, minLength: 1}
  reference_days: {type: integer, minimum: 1}
  segment_m: {type: number, enum: [10, 100, 10.0, 100.0]}
  matching:
    type: object
    additionalProperties: false
    properties:
      noise_m: {$ref: "#/definitions/positive"}
      max_distance_m: {$ref: "#/definitions/positive"}
      min_matched_share: {type: number, minimum: 0, maximum: 1}
      jump_m: {$ref: "#/definitions/positive"}
      hmm_spacing_m: {type: [number, "null"], exclusiveMinimum: 0}
  cut:
    type: object
    additionalProperties: false
    properties:
      margin_m: {type: number, minimum: 0}
      min_span_m: {$ref: "#/definitions/positive"}
  change:
    type: object
    additionalProperties: false
    properties:
      window_days: {$ref: "#/definitions/positive"}
      alpha: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      events: {type: boolean}
      event_min_days: {type: integer, minimum: 1}
  logger:
    type: object
    additionalProperties: false
    properties:
      mapping: {type: [object, "null"], additionalProperties: {type: string}}
  title: {type: string}
required: [results_dir, drives_dir, vehicles, reference_days, segment_m]
