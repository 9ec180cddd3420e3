# Snakemake profile for a SLURM cluster (snakemake-executor-plugin-slurm 2.8).
# Use: snakemake --profile workflow/profiles/slurm [--configfile config/paper.yaml]
# Every key is a snakemake command-line option without its leading "--".
# Rules stay cluster-agnostic: partitions, accounts, GPUs and grouping live here.

# Submit every job (or group of jobs) with sbatch instead of running it locally.
executor: slurm

# At most this many SLURM jobs queued or running at once.
jobs: 100

# The most CPUs one submission asks for: a rule's threads are capped at it, and a
# group job (below) runs at most this many of its renders side by side. Set it to
# the core count of your nodes.
cores: 16

# Wait this long (s) for an output to appear on the shared file system after a job
# ends: NFS/Lustre attribute caches lag behind the node that wrote the file.
latency-wait: 60

# Resubmit a failed job once (a node failure, a preempted job, a wall-time hit).
retries: 1

# After an interrupted run, redo the jobs whose outputs may be half-written.
rerun-incomplete: true

# Print each job's shell command, and the logs of failed jobs, into the main log.
printshellcmds: true
show-failed-logs: true

# Status of submitted jobs: 'squeue' works whether or not the cluster keeps job
# accounting; 'sacct' (the plugin's choice whenever the sacct binary exists) hangs
# silently where AccountingStorageType=accounting_storage/none. squeue sees a job
# only for MinJobAge seconds after it ends (default 300; `scontrol show config`):
# the plugin itself switches back to sacct if MinJobAge < 3 x the initial delay
# below. On a cluster with slurmdbd, 'sacct' also reports why a job failed:
# set it here or on the command line.
slurm-status-command: squeue

# Seconds before the first status check of a submitted job (plugin default 40);
# renders take seconds to minutes, so check early.
slurm-init-seconds-before-status-checks: 20

# Resources of rules that declare none (split, noise_floor, ...): MB and minutes.
# Rules that need more declare it (mem_mb, runtime, threads in workflow/rules/).
default-resources:
  mem_mb: 2000
  runtime: 30
  # The partition and account of your cluster: uncomment and fill in (or pass
  # --default-resources slurm_partition=... slurm_account=... on the command line).
  # Without an account the plugin guesses one from sacctmgr, or submits without.
  # slurm_partition: "<partition>"
  # slurm_account: "<account>"

# Per-rule resources that depend on the cluster, not on the workflow.
set-resources:
  # SRd training (workflow/rules/train.smk). On CPU nodes the rule's own threads,
  # mem_mb and runtime apply. For a GPU node (config: train.device: cuda or auto),
  # uncomment the lines that fit your cluster: `gpu` (+ `gpu_model`) becomes
  # sbatch --gpus=[model:]N; or give the generic resource directly with slurm_extra.
  train_srd:
    runtime: 720
    # gpu: 1
    # gpu_model: "a100"
    # slurm_partition: "<gpu partition>"
    # slurm_extra: "'--gres=gpu:1'"
  # The glass expert's fine-tune (4 epochs, 0.4 of train_srd's 10): the same lines apply.
  train_glass_expert:
    runtime: 240

# Grouping: many small jobs go to SLURM in batches rather than one sbatch each.
# A group job asks for the widest layer of its jobs (at most `cores` CPUs, their
# summed mem_mb) and the summed runtime of its layers, and runs its jobs side by
# side inside the allocation, each with its own threads.
groups:
  # Noisy, realization and aux renders: views x (ladder + realizations + 1) per
  # scene, seconds to minutes each. References (minutes to hours) stay single jobs.
  render_noisy: render_batch
  render_noisy_realization: render_batch
  render_aux: render_batch
  # Per test view: OIDN, SRd inference, composition, metrics and figure (seconds each).
  denoise_oidn: view_batch
  denoise_srd: view_batch
  compose: view_batch
  compose_poster: view_batch
  # The mean of each view's two reference halves (a second each); its own group:
  # in view_batch it would feed training, which feeds view_batch again (a cycle).
  reference_mean: mean_batch
  metrics_noisy: view_batch
  metrics_denoised: view_batch
  metrics_noise_floor: view_batch
  figures: view_batch

# How many independent pieces (connected components of the job graph: one render,
# or one view's denoise-to-figure chain) one group submission takes.
group-components:
  render_batch: 40
  view_batch: 20
  mean_batch: 40
