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
        description: Samples per pixel of the reference (ground truth), rendered as two independent halves of reference_spp/2 (reference_a, reference_b) whose mean is the reference; a scene may override it.
      train_reference_spp:
        type: integer
        minimum: 2
        description: "Samples per pixel of the references of training views (train split and training scenes); default reference_spp. Training targets may be noisier than test references (the loss averages over many crops; only test references must rank chroma): the default run uses 512 (halves of 256 = 16²) and spends the time on test references. A scene may override it."
      train_reference_halves:
        type: integer
        enum: [1, 2]
        default: 1
        description: "Reference halves rendered for the training views that no training holds out for validation: 2 (the reference is their mean) or 1 (the reference is reference_a alone, train_reference_spp/2 spp: about 6 core-minutes less in the default run). Validation views keep both halves, which their dual-reference scores need. One half measured for SRd (validation views, unseen rooms) and its glass expert (unseen glass rooms): no visible loss (docs/decisions.md, section Training targets from one 256-spp reference half)."
      aux_spp:
        type: integer
        minimum: 1
        default: 32
        description: Samples per pixel of the aux-feature render (RGB AOVs; only anti-aliasing needs more than one).
      aux_features:
        type: string
        enum: [first_hit, through_delta]
        default: first_hit
        description: "What the aux render's albedo and normal describe: the first surface hit (Mitsuba's aov integrator), or the first non-delta surface, seen through glass and smooth mirrors (specdenoise.plugins.delta_aux, as Open Image Denoise recommends for specular surfaces). Depth is the first hit's either way."
      train_realizations:
        type: integer
        minimum: 1
        default: 3
        description: Independent noisy renders (different seeds) of each training view at input_spp; more pairs per expensive reference.
      reference_sampler:
        type: string
        enum: [independent, stratified, multijitter, orthogonal, ldsampler]
        default: stratified
        description: "Mitsuba sampler of the reference halves (noisy inputs always use independent: that is the noise users have). stratified (default): up to 2.2x less chroma noise at equal time, unbiased (docs/decisions.md); it needs a square half spp (reference_spp/2 = 1024 = 32²). A count the sampler would round is refused."
      reference_threads:
        type: integer
        minimum: 1
        default: 1
        description: "Threads of one reference render job (noisy and aux jobs use one thread each and run side by side). 1 (default): bit-reproducible at any spp, and on a few cores a two-thread job cannot start while one-thread jobs keep a core busy, whatever its priority (docs/decisions.md); on a cluster, more threads finish each reference sooner."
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
          description: Override of render.reference_spp for this scene (caustics need more). Even, since the reference is the mean of two halves of reference_spp/2.
        train_reference_spp:
          type: integer
          minimum: 2
          description: Override of render.train_reference_spp for this scene's training views.
        reference_sampler:
          type: string
          enum: [independent, stratified, multijitter, orthogonal, ldsampler]
          description: Override of render.reference_sampler for this scene (stratified needs square halves and gains nothing on dispersion and thin_film, docs/decisions.md).
        extra_input_spp:
          type: array
          default: []
          description: "Training pairs at other input sample counts, for a design told the sample count (train.design gated_spp; otherwise not rendered): each group renders its spp on the scene's first `views` training views (validation views left out), which SRd then also trains on; reference_spp gives those views cleaner references (both halves rendered), for inputs as clean as their usual targets."
          items:
            type: object
            additionalProperties: false
            required: [spp, views]
            properties:
              spp: {type: integer, minimum: 1, description: "The input sample count (within the spp_level range, 16 … 1024)."}
              views: {type: integer, minimum: 1, description: "How many of the scene's training views."}
              reference_spp: {type: integer, minimum: 2, description: "The reference spp of those views (default: the training reference's)."}
        convergence:
          type: boolean
          default: true
          description: Render the full spp_ladder for the error-vs-run-time study; false renders only input_spp.
        spp_ladder:
          type: array
          items: {type: integer, minimum: 1}
          minItems: 1
          uniqueItems: true
          description: "Override of render.spp_ladder for this scene (must contain input_spp). Where the scene's reference halves use the independent sampler and evaluate.runtime_metric is a linear dual metric, reference_a is the ladder's top rung at reference_spp/2 at no render cost (specdenoise.runtime), so a rung between the ladder's and that one can be left out."
        usage:
          type: string
          enum: [train_test, evaluation, training, glass_expert]
          default: train_test
          description: "train_test scenes are split by view into train and test; evaluation scenes are test-only (never trained on); training scenes are train-only (e.g. the procedural random_rooms; no convergence ladder); glass_expert scenes are trained on only by SRd's glass expert (e.g. glass_rooms): a fine-tune of the srd model on these scenes alone, which srd.onnx carries and inference uses inside the glass mask (specdenoise.features.glass_mask; docs/decisions.md)."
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
      test_fraction: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.3, description: Fraction of each train_test scene's views held out for testing (the poster's 210/700).}
  train:
    # Section owned by the SRd stage (workflow/rules/train.smk).
    type: object
    additionalProperties: false
    default: {}
    description: SRd training, export and inference.
    properties:
      design:
        type: string
        enum: [gated, gated_half, gated_luma, gated_narrow, gated_spp, gated_wide, guided, poster]
        default: gated
        description: "SRd's design (specdenoise.design). gated (chosen on validation views and unseen rooms): a per-pixel blend of OIDN's output and the noisy render's edge-aware chroma transfer, loss with a chroma term; gated_half: the same with the U-Net at half resolution (space_to_depth 2); gated_wide: the same with a second candidate, the transfer over a window twice as wide; gated_luma: the same with a second candidate, the transfer whose windows only OIDN's luminance (not its color), albedo and normal stop; gated_narrow: the same with a second candidate, the transfer at the narrow σ of the models before train.transfer_sigmas (5 px, 0.5, 0.3); gated_spp: the same told the input's sample count (an spp_level input plane, log2(spp/64)/4 with spp clamped to the counts it trained on) and trained also on the scenes' extra_input_spp pairs; guided: also fed OIDN's output, predicts an unbounded correction to it; poster: the published design (noisy color + albedo + normal + depth, full RGB out, 0.8·(1−MS-SSIM)+0.2·L1). features, head, loss, lr, widths, space_to_depth, full_resolution_convs and gate_channels override parts of it."
      poster_baseline:
        type: boolean
        default: true
        description: Also train the poster's design (model srd_poster) and report it in the tables next to the configured design.
      poster_epochs:
        type: integer
        minimum: 1
        default: 14
        description: "Epochs of the srd_poster model. Its wider U-Net costs 2.5× more per step than the gated design's: 14 epochs take ≈ 3.5× the gated design's 10, and the poster's validation loss still falls at 14 (docs/decisions.md, section Run budget)."
      features:
        type: array
        items: {type: string, enum: [color, oidn, chroma_transfer, chroma_transfer_wide, chroma_transfer_luma, chroma_transfer_narrow, albedo, normal, depth]}
        minItems: 1
        uniqueItems: true
        description: "Network input features, in order; must start with color (default: the design's). oidn is OIDN's output of the same noisy color; chroma_transfer the noisy color's local chromaticity on OIDN's luminance (needs oidn, albedo, normal); chroma_transfer_wide the same over a window twice as wide, at half resolution; chroma_transfer_luma the same with OIDN's luminance as its range guide; chroma_transfer_narrow the same at σ 5 px, 0.5, 0.3 whatever train.transfer_sigmas says. Recorded in the model (config.json and ONNX metadata); resuming with another set is refused."
      head: {type: string, enum: [direct, kpcn, residual, gate], description: "direct: the U-Net predicts the color; kpcn: per-pixel softmax kernels applied to the noisy color (Bako et al. 2017); residual: a correction added to the oidn feature, starting at zero; gate: a per-pixel blend of the oidn feature and the chroma transfer features (default: the design's)."}
      loss:
        type: object
        additionalProperties: false
        description: "Weights of the loss terms, in the transformed color space (default: the design's; the poster's is 0.8/0.2/0)."
        properties:
          ms_ssim: {type: number, minimum: 0, description: Weight of 1 − MS-SSIM.}
          l1: {type: number, minimum: 0, description: Weight of the L1 of R,G,B.}
          chroma_l1: {type: number, minimum: 0, description: "Weight of the L1 of BT.709 U,V: the part of SRd that Final keeps."}
          chroma_l2: {type: number, minimum: 0, description: "Weight of the squared error of linear U,V over the output's luminance (held constant; specdenoise.train.chroma_l2): unbiased against noisy training references, weighted as the display-referred tables (default 0)."}
      widths:
        type: array
        items: {type: integer, minimum: 1}
        minItems: 5
        maxItems: 5
        description: "Channels of the U-Net's five encoder levels (default: the design's; the poster's are 32, 43, 57, 76, 101)."
      gate_channels: {type: integer, enum: [1, 3], description: "Blend weights per pixel of the gate head with one candidate: 1 for all three color channels, 3 one per channel (default: the design's, 1)."}
      full_resolution_convs: {type: integer, enum: [1, 2], description: "Convolutions of the U-Net's first encoder and last decoder level (the full-resolution ones, ≈ half of its cost per pixel): 2 as Chaitanya et al.; 1 as OIDN (default: the design's)."}
      space_to_depth: {type: integer, minimum: 1, description: "The U-Net runs at 1/f resolution on f×f blocks of the input (pixel-unshuffle; default: the design's, 2 for gated_half, else 1)."}
      kernel_size: {type: integer, minimum: 1, default: 5, description: Side of the kpcn head's per-pixel kernels (odd).}
      epochs: {type: integer, minimum: 1, default: 10, description: "Training epochs of the configured design (validation and a checkpoint after each). Default 10 × 110 steps: the gated design's validation views and unseen rooms score as after 20 (and 20 as after 35; docs/decisions.md, sections Run budget and Gated training: 10 epochs), its validation loss flat from epoch 8."}
      steps_per_epoch: {type: integer, minimum: 1, default: 110, description: "Optimizer steps per epoch."}
      batch_size: {type: integer, minimum: 1, default: 16, description: Crops per step.}
      crop: {type: integer, minimum: 16, default: 64, description: Side of the square training and validation crops in pixels; sets the MS-SSIM window and scales (see specdenoise.train.ms_ssim_settings).}
      lr: {type: number, exclusiveMinimum: 0, description: "Peak learning rate of Adam's one-cycle schedule (default: the design's; guided 3e-4, poster 1e-3)."}
      grad_clip: {type: number, minimum: 0, default: 1.0, description: "Largest gradient norm of a step (torch clip_grad_norm_); 0 turns clipping off. Without it the guided design diverged at the one-cycle peak of the default run (docs/decisions.md)."}
      replicate: {type: integer, minimum: 0, default: 0, description: "Which of independent training runs of one design: r > 0 draws other initial weights and batches from the root seed (same validation split), so that design comparisons can be set against the run-to-run spread (docs/decisions.md). 0: the default run's seeds."}
      val_views: {type: integer, minimum: 1, default: 1, description: "Training views held out (seeded) per scene that a model trains on (train_test and training scenes alike; the glass expert's scenes for its fine-tune) for per-epoch validation and for choosing designs (benchmarks/validate_designs.py); never test views."}
      exposure: {type: number, exclusiveMinimum: 0, default: 1.0, description: "Fixed factor of the color transform sign(x)·log1p(|x|·s), s = exposure × autoexposure; stored with the model."}
      autoexposure: {type: boolean, default: true, description: "Scale each image by OIDN's autoexposure (0.18 / geometric mean of 16-px block luminances) before the color curve, so that SRd does not depend on the render's absolute brightness; false: the fixed exposure alone."}
      transfer_albedo:
        enum: [demodulate, ignore]
        default: demodulate
        description: "What the chroma transfer (the gated designs' candidate) does with albedo: demodulate averages rgb / albedo over its window (the light on the surfaces) and puts it back on each pixel's albedo, so that texture colors do not bleed into each other; ignore averages rgb itself (the models before it). Stored with the model; demodulate gained 1.6 dB of SRd chroma on textured views and held on flat ones (docs/decisions.md, Chroma transfer: albedo demodulated)."
      transfer_sigmas:
        type: object
        additionalProperties: false
        default: {sigma_spatial: 12.0, sigma_range: 0.7, sigma_aux: 0.45}
        description: "The chroma transfer's window σ, stored with the model: sigma_spatial (px), sigma_range (of OIDN's log color) and sigma_aux (of albedo and normal); a σ not given is the transfer's own default (5, 0.5, 0.3: the models before this key). The default, wider, was chosen on validation views and unseen rooms after the albedo demodulation (docs/decisions.md, The chroma transfer's σ, re-chosen after the demodulation), its sigma_aux narrowed from 0.7 to 0.45 for the typical unseen room (The transfer's albedo/normal σ 0.45 instead of 0.7)."
        properties:
          sigma_spatial: {type: number, exclusiveMinimum: 0}
          sigma_range: {type: number, exclusiveMinimum: 0}
          sigma_aux: {type: number, exclusiveMinimum: 0}
      transfer_radius: {type: integer, minimum: 1, maximum: 16, default: 7, description: "The chroma transfer's window radius in px ((2r + 1)² taps; the kernel's cost grows with them), stored with the model; the models before this key used 7."}
      transfer_cap: {type: ["number", "null"], exclusiveMinimum: 0, default: 2.0, description: "At inference, each noisy pixel's light capped at this multiple of OIDN's luminance there (its hue kept) before the chroma transfer's window sums, so that a rare bright path (a caustic, a dispersed spike) does not set its window's hue. Set at export (specdenoise export --transfer-cap) and stored with the srd model; the gate trains on the uncapped transfer, so another value re-exports and never retrains. 2.0 was chosen on validation views, unseen rooms and unseen glass rooms (docs/decisions.md, The chroma transfer with each pixel's light capped); null: no cap, as the models before it."}
      glass_expert:
        type: object
        additionalProperties: false
        default: {}
        description: "The glass expert's fine-tune of the srd model (only where a scene has usage glass_expert): its epochs (of steps_per_epoch steps) and one-cycle peak learning rate; the other training settings are srd's."
        properties:
          epochs: {type: integer, minimum: 1, default: 4, description: "Fine-tune epochs (4 × 110 = 440 steps, ≈ 2 min on one thread here; 7 scored alike on unseen glass rooms, docs/decisions.md, section Gated training: 10 epochs)."}
          lr: {type: number, exclusiveMinimum: 0, default: 1.0e-4, description: "Peak learning rate (a tenth of what training from scratch needs: the fine-tune starts from srd's weights)."}
      device: {type: string, enum: [cpu, cuda, auto], default: cpu, description: "Training device: cpu; cuda (fails clearly where torch sees no CUDA device); auto: cuda where there is one. On a cluster, ask for a GPU in the SLURM profile's train_srd resources."}
      threads: {type: integer, minimum: 1, default: 1, description: "Torch threads of one training job. The default run trains two models (srd, srd_poster) side by side on one thread each: torch's thread pool spin-waits, and two threads on a core shared with another job ran over 5× slower here (docs/decisions.md)."}
      precision: {type: string, enum: [fp32, int8], default: fp32, description: "Arithmetic of the exported srd network (srd_poster's stays fp32): int8 quantizes its convolutions, calibrated on its own training views (specdenoise.quantize; the head that blends OIDN's output and the chroma transfer stays float). On AVX-512 VNNI the network ran ≈ 1.6× faster and validation views and unseen rooms scored as fp32 to ±0.01 dB (docs/decisions.md, SRd in int8)."}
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
        enum: [linear, display, chromaticity]
        default: linear
        description: "YUV of the linear HDR values; or of display-encoded values (the scene's exposure + sRGB OETF, with an invertible log shoulder above 1 and mirrored negatives), decoded back to linear; or chromaticity: SRd's pixel scaled to OIDN's luminance (equal to linear for the gated SRd, whose luminance is OIDN's). linear won on validation views and unseen rooms with the gated SRd (docs/decisions.md, Composition domain)."
  evaluate:
    # Section owned by the evaluation stage (workflow/rules/evaluate.smk).
    type: object
    additionalProperties: false
    default: {}
    description: Metrics, tables, error against run time and the report.
    properties:
      bootstrap_seed:
        type: integer
        minimum: 0
        maximum: 4294967295
        default: 0
        description: "Seed of the paired comparisons' bootstrap intervals (results/tables/comparisons.*); the README's intervals were drawn with 0."
      runtime_metric:
        type: string
        enum: [mse, mse_sum3, relmse, relmse_dual, flip, luma_mse, chroma_mse, chroma_relmse_dual]
        default: relmse_dual
        description: "Error of the error-against-run-time study and the equal-error speedup: one of the per-view metrics (relmse: linear relative MSE, ε = 0.01; relmse_dual: its dual-reference estimate, without the reference's own noise, which would otherwise flatten the noisy ladder's curve near the reference's spp)."
