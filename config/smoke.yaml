# Tiny run for tests and CI: every stage, in about a minute.
seed: 7
image: {width: 48, height: 32}
render:
  spp_ladder: [4, 16]
  input_spp: 16
  reference_spp: 128
  aux_spp: 4
  train_realizations: 2
  reference_threads: 1
scenes:
  cornell_lamp:
    views: {count: 3}
  # The one smoke scene with Python plugins (dispersive glass, hero_path integrator);
  # metals and thin_film use built-in or per-lane code paths that unit tests cover.
  dispersion:
    views: {count: 3}
    usage: evaluation
    exposure: 0.7
  # Train-only procedural rooms (each view its own room): the training-scene path.
  random_rooms:
    views: {count: 2}
    usage: training
    # The sample-count path: pairs at another spp, with cleaner references.
    extra_input_spp:
      - {spp: 64, views: 1, reference_spp: 512}
  # The glass expert's path: a fine-tune on these rooms exported into srd.onnx.
  glass_rooms:
    views: {count: 2}
    usage: glass_expert
split:
  test_fraction: 0.34
train:
  design: gated_spp
  precision: int8  # as the default run: the int8 export and its calibration
  epochs: 2
  poster_epochs: 2
  steps_per_epoch: 5
  batch_size: 4
  crop: 32
  val_views: 1
  glass_expert: {epochs: 1}
