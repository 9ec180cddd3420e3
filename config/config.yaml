# Default run: the whole pipeline from nothing on 2 CPU cores (see README for timings).
seed: 20261214
image: {width: 128, height: 96}
render:
  spp_ladder: [16, 64, 256]
  input_spp: 64
  reference_spp: 2048
  aux_spp: 32
  train_realizations: 3
scenes:
  cornell_lamp:
    views: {count: 10}
  # Caustics through dispersive glass (hero-wavelength collapse), a phenomenon the
  # denoisers never train on. At 2048 spp two references differ ~10x less (chroma MSE)
  # than a 64-spp render does; 4096 spp would double that margin for ~6 more minutes.
  dispersion:
    views: {count: 10}
    usage: evaluation
    exposure: 0.7
  metals:
    views: {count: 10}
    # Halves of 1024 spp: a square (stratified) and a power of two (bit-reproducible on 2 threads).
    reference_spp: 2048
  thin_film:
    views: {count: 10}
    exposure: 2.5
  # Procedural training rooms, each view its own (docs/decisions.md: training on them
  # too made unseen rooms' worst view −0.10 dB instead of −0.29). Training targets may
  # be noisier than test references: halves of 256 spp (16², a power of two).
  random_rooms:
    views: {count: 24}
    usage: training
    reference_spp: 512
split:
  test_fraction: 0.3
