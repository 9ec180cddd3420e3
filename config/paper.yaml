# The seed paper's scale, for a cluster (docs/cluster.md):
#   snakemake --profile workflow/profiles/slurm --configfile config/paper.yaml
# 4 scenes x 47 views at 1024x768, 1024-spp denoiser input, 500 training epochs.
# Sample ratios follow the default run (config.yaml): references at 32x the input
# spp (16x for the fast-converging metals), the ladder at 1/4, 1 and 4x the input.
seed: 20261214
image: {width: 1024, height: 768}
render:
  spp_ladder: [256, 1024, 4096]
  input_spp: 1024
  reference_spp: 32768  # two halves of 16384
  aux_spp: 64
  train_realizations: 3
  reference_threads: 16
scenes:
  cornell_lamp:
    views: {count: 47}
  dispersion:
    views: {count: 47}
    usage: evaluation
    exposure: 0.7
  metals:
    views: {count: 47}
    reference_spp: 8192  # two stratified halves of 4096 = 64²
  thin_film:
    views: {count: 47}
    exposure: 2.5
split:
  test_fraction: 0.3
train:
  epochs: 500
  poster_epochs: 500
  # 3 train_test scenes x 33 training views x 3 realizations at 1024x768 are about
  # 14,000 crops of 128 px: one pass over them per epoch at 16 crops a step.
  steps_per_epoch: 900
  batch_size: 16
  crop: 128
  val_views: 2  # per train_test scene
  threads: 16
  infer_threads: 4
