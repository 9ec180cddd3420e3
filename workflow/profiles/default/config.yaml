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

# Each pass of the ILP scheduler builds and solves a problem over every waiting job;
# the greedy one does the same choice here at half the main process's CPU
# (docs/decisions.md, "Snakemake's scheduler timers").
scheduler: greedy
