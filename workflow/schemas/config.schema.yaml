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
    properties:
      features:
        type: array
        items: {type: string, enum: [color, albedo, normal, depth]}
        minItems: 1
        uniqueItems: true
        default: [color, albedo, normal, depth]
        description: Network input features, in order; must start with color. Recorded in the model (config.json and ONNX metadata); resuming with another set is refused.
      head: {type: string, enum: [direct, kpcn], default: direct, description: "direct: the U-Net predicts the color; kpcn: it predicts per-pixel softmax kernels applied to the noisy color (Bako et al. 2017)."}
      kernel_size: {type: integer, minimum: 1, default: 5, description: Side of the kpcn head's per-pixel kernels (odd).}
      epochs: {type: integer, minimum: 1, default: 20, description: Training epochs (validation and a checkpoint after each).}
      steps_per_epoch: {type: integer, minimum: 1, default: 110, description: "Optimizer steps per epoch (default: 2200 steps in total, about 10 minutes on 2 cores)."}
      batch_size: {type: integer, minimum: 1, default: 16, description: Crops per step.}
      crop: {type: integer, minimum: 16, default: 64, description: Side of the square training and validation crops in pixels; sets the MS-SSIM window and scales (see specdenoise.train.ms_ssim_settings).}
      lr: {type: number, exclusiveMinimum: 0, default: 0.001, description: Peak learning rate of Adam's one-cycle schedule.}
      val_views: {type: integer, minimum: 1, default: 2, description: "Training views held out (seeded choice, across scenes) for per-epoch validation on their centred crops; never test views."}
      chroma_weight: {type: number, minimum: 0, default: 0.0, description: "Weight of an extra L1 term on the BT.709 U,V difference (transformed space) added to the seed's 0.8·(1−MS-SSIM)+0.2·L1; 0 is the seed's loss."}
      exposure: {type: number, exclusiveMinimum: 0, default: 1.0, description: "Fixed exposure of the color transform sign(x)·log1p(|x|·exposure), stored with the model."}
      threads: {type: integer, minimum: 1, default: 2, description: Torch threads of the training job.}
      infer_threads: {type: integer, minimum: 1, default: 1, description: onnxruntime threads of one per-view SRd denoising job.}
      tile: {type: integer, minimum: 16, default: 512, description: Tile side of SRd inference in pixels (bounds memory on large frames).}
      tile_overlap: {type: integer, minimum: 0, default: 32, description: Overlap of neighbouring inference tiles in pixels, blended with linear ramps (at most tile/2).}
  denoise:
    # Section owned by the OIDN + composition stage (workflow/rules/denoise.smk).
    type: object
    additionalProperties: false
    default: {}
    description: OIDN luminance denoising and YUV composition.
    properties:
      oidn_quality:
        type: string
        enum: [high, balanced, fast, default]
        default: high
        description: OIDN filter quality (pyoidn's quality argument); high is the slowest and best.
      oidn_aux:
        type: boolean
        default: false
        description: Also give OIDN the albedo and normal features (for comparison); false is the method as designed, OIDN on the noisy color alone.
      oidn_threads:
        type: integer
        minimum: 1
        default: 1
        description: Threads of one denoise_oidn job (views are small; jobs run side by side).
      compose_domain:
        type: string
        enum: [linear, display]
        default: display
        description: "YUV of display-encoded values (the scene's exposure + sRGB OETF, with an invertible log shoulder above 1 and mirrored negatives), decoded back to linear; or of the linear HDR values. display won on validation views (see specdenoise.compose)."
  evaluate:
    # Section owned by the evaluation stage (workflow/rules/evaluate.smk).
    type: object
    additionalProperties: false
    default: {}
    description: Metrics, tables, error against run time and the report.
    properties:
      runtime_metric:
        type: string
        enum: [mse, mse_sum3, relmse, flip, luma_mse, chroma_mse]
        default: relmse
        description: "Error of the error-against-run-time study and the equal-error speedup: one of the per-view metrics (relmse: linear relative MSE, ε = 0.01)."
