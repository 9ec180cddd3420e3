$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  specdenoise workflow configuration. Every key has a description and a default;
  this schema is the config's documentation.
type: object
additionalProperties: false
properties:
  seed:
    type: integer
    minimum: 0
    default: 20261214
    description: Root seed. Every random choice (render samplers, view jitter, split, training) derives from it through numpy's SeedSequence.
  image:
    type: object
    additionalProperties: false
    default: {}
    description: Render resolution.
    properties:
      width: {type: integer, minimum: 1, default: 128, description: Image width in pixels.}
      height: {type: integer, minimum: 1, default: 96, description: Image height in pixels.}
  render:
    type: object
    additionalProperties: false
    default: {}
    description: Sample counts and render jobs.
    properties:
      spp_ladder:
        type: array
        items: {type: integer, minimum: 1}
        minItems: 1
        uniqueItems: true
        default: [16, 64, 256]
        description: Noisy sample counts rendered for scenes in the error-vs-run-time study (convergence true). Must contain input_spp.
      input_spp:
        type: integer
        minimum: 1
        default: 64
        description: The rung of the ladder that the denoisers take as input (training and test).
      reference_spp:
        type: integer
        minimum: 1
        default: 2048
        description: Samples per pixel of the reference (ground truth) renders; a scene may override it.
      aux_spp:
        type: integer
        minimum: 1
        default: 32
        description: Samples per pixel of the aux-feature render (RGB AOVs; only anti-aliasing needs more than one).
      train_realizations:
        type: integer
        minimum: 1
        default: 3
        description: Independent noisy renders (different seeds) of each training view at input_spp; more pairs per expensive reference.
      noise_floor_views:
        type: integer
        minimum: 0
        default: 2
        description: Number of views per scene that also get a second, independent reference, to measure the reference noise floor.
      reference_threads:
        type: integer
        minimum: 1
        default: 2
        description: Threads of one reference render job (noisy and aux jobs use one thread each and run side by side).
  scenes:
    type: object
    minProperties: 1
    default: {cornell_lamp: {}}
    description: Scenes to render, by registered name (see specdenoise.scenes), each with its own options.
    additionalProperties:
      type: object
      additionalProperties: false
      default: {}
      properties:
        views:
          type: object
          additionalProperties: false
          default: {}
          description: Camera orbit; keys left out take the scene's registered defaults.
          properties:
            count: {type: integer, minimum: 1, default: 10, description: Number of viewpoints.}
            radius: {type: number, exclusiveMinimum: 0, description: Distance from camera to target.}
            azimuth: {type: array, items: {type: number}, minItems: 2, maxItems: 2, description: "Azimuth range in degrees (0 = front, +z)."}
            elevation: {type: array, items: {type: number}, minItems: 2, maxItems: 2, description: Elevation range in degrees.}
            target: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Look-at point.}
            up: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Camera up vector.}
            fov: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 180, description: Horizontal field of view in degrees.}
            jitter_deg: {type: number, minimum: 0, default: 2.0, description: Uniform random perturbation of each view's angles (seeded from the root seed).}
        reference_spp:
          type: integer
          minimum: 1
          description: Override of render.reference_spp for this scene (caustics need more).
        convergence:
          type: boolean
          default: true
          description: Render the full spp_ladder for the error-vs-run-time study; false renders only input_spp.
        usage:
          type: string
          enum: [train_test, evaluation]
          default: train_test
          description: train_test scenes are split by view into train and test; evaluation scenes are test-only (never trained on).
        exposure:
          type: number
          exclusiveMinimum: 0
          default: 1.0
          description: Exposure multiplier of this scene's display tonemap (previews and display-referred metrics).
  split:
    type: object
    additionalProperties: false
    default: {}
    description: Train/test split by viewpoint.
    properties:
      test_fraction: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.3, description: Fraction of each train_test scene's views held out for testing (the seed's 210/700).}
  train:
    # Section owned by the SRd stage (workflow/rules/train.smk).
    type: object
    additionalProperties: false
    default: {}
    description: SRd training, export and inference.
    properties: {}
  denoise:
    # Section owned by the OIDN + composition stage (workflow/rules/denoise.smk).
    type: object
    additionalProperties: false
    default: {}
    description: OIDN luminance denoising and YUV composition.
    properties: {}
  evaluate:
    # Section owned by the evaluation stage (workflow/rules/evaluate.smk).
    type: object
    additionalProperties: false
    default: {}
    description: Metrics, tables, error against run time and the report.
    properties: {}
