# Default run: the whole pipeline from nothing on 2 CPU cores (see README for timings).
seed: 20261214
image: {width: 128, height: 96}
render:
  spp_ladder: [16, 64, 256]
  input_spp: 64
  reference_spp: 2048
  aux_spp: 32
  train_realizations: 3
  noise_floor_views: 2
scenes:
  cornell_lamp:
    views: {count: 10}
split:
  test_fraction: 0.3
