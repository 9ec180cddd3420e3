# Settings that suit any single machine; cluster settings are in workflow/profiles/slurm.
# Use: snakemake --profile workflow/profiles/default [--configfile ...]
# (the Snakefile sits at the repository root, so Snakemake does not pick this
# profile up by itself: it looks for profiles/default next to the Snakefile).

# Use every core of this machine (override with --cores N).
cores: all

# After an interrupted run, redo the jobs whose outputs may be half-written.
rerun-incomplete: true

# Print each job's shell command, and the logs of failed jobs.
printshellcmds: true
show-failed-logs: true

# The gated SRd's training is the run's critical path: render its training views
# first, so that it starts after a few minutes and the test views' ladders and
# references fill the cores around it (measured: docs/decisions.md, "Run budget").
prioritize: results/models/srd/model.pt
