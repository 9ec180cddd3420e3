# Default run: the whole pipeline from nothing on 2 CPU cores (see README for timings).
seed: 20261214
image: {width: 128, height: 96}
render:
  # 1024: the equal-error points of metals and thin_film interpolated, cornell_lamp's
  # (≈ 1100 spp) just beyond it. dispersion and thin_film leave it out: their reference
  # halves (independent sampler) are the ladder's top rung at 2048 spp, for free.
  spp_ladder: [16, 64, 256, 1024]
  input_spp: 64
  reference_spp: 2048
  # Training targets: halves of 256 = 16² (docs/decisions.md, "Reference spp"); the time
  # goes to the test references of dispersion and thin_film.
  train_reference_spp: 512
  aux_spp: 32
  train_realizations: 3
scenes:
  cornell_lamp:
    views: {count: 10}
  # Caustics through dispersive glass (hero-wavelength collapse), a phenomenon the
  # denoisers never train on. Its references are the noisiest (at 2048 spp their own
  # chroma error was 0.65 of OIDN's): 4096 spp, on `independent`, which is as good as
  # `stratified` here and takes halves of 2048 (not a square).
  dispersion:
    views: {count: 10}
    usage: evaluation
    exposure: 0.7
    reference_spp: 4096
    reference_sampler: independent
    spp_ladder: [16, 64, 256]
  metals:
    views: {count: 10}
    # Halves of 1024 spp: a square (stratified) and a power of two (bit-reproducible on 2 threads).
    reference_spp: 2048
  thin_film:
    views: {count: 10}
    exposure: 2.5
    reference_spp: 4096  # as dispersion: stratified gains nothing here
    reference_sampler: independent
    spp_ladder: [16, 64, 256]
  # Procedural training rooms, each view its own (docs/decisions.md: training on them
  # too made unseen rooms' worst view −0.10 dB instead of −0.29). Training targets may
  # be noisier than test references (render.train_reference_spp).
  random_rooms:
    views: {count: 24}
    usage: training
    # Pairs at 16 and 1024 spp for the design told the sample count (train.design
    # gated_spp; other designs leave them out of the DAG): 1024-spp inputs need cleaner
    # targets than the training references, so those 12 rooms get 2048-spp ones
    # (≈ 10 job-minutes of renders; docs/decisions.md, "The sample-count input, built").
    extra_input_spp:
      - {spp: 16, views: 12}
      - {spp: 1024, views: 12, reference_spp: 2048}
  # Rooms with dispersive glass, for SRd's glass expert only (a fine-tune of srd used
  # inside the glass mask; docs/decisions.md: +0.8 dB of chroma on unseen glass rooms,
  # ±0.05 elsewhere). ≈ 2.5 min of renders and ≈ 3 min of fine-tune.
  glass_rooms:
    views: {count: 24}
    usage: glass_expert
split:
  test_fraction: 0.3
# The design chosen on validation views (docs/decisions.md, "The sample-count input,
# built"): the gated design told the input's sample count, trained also on random_rooms'
# 16- and 1024-spp pairs; 15 epochs keep the 64-spp crops' count of the gated design's 10.
# int8: srd's network quantized at export, calibrated on its training views; validation
# views and unseen rooms scored as fp32 to ±0.01 dB, ≈ 1.6× faster network on AVX-512
# VNNI (docs/decisions.md, "SRd in int8"). The poster's model stays fp32.
# transfer_cap: at inference each noisy pixel's light is capped at 2× OIDN's luminance in
# the chroma transfer (set at export, no retraining; docs/decisions.md, "The chroma
# transfer with each pixel's light capped").
train:
  design: gated_spp
  epochs: 15
  precision: int8
  transfer_cap: 2.0
