#!/usr/bin/env bash
# Remove Snakemake's lock left by a killed run (SIGKILL, power loss), so that the same
# command resumes; never while a Snakemake process runs in this folder. Arguments go
# to `snakemake --unlock` (e.g. the --configfile of the run).
set -euo pipefail
cd "$(dirname "$0")/.."
[ -n "$(ls -A .snakemake/locks 2>/dev/null)" ] || exit 0
here=$(pwd -P)
for pid in $(pgrep -f snakemake || true); do
  [ "$(readlink -f "/proc/$pid/cwd" 2>/dev/null)" = "$here" ] || continue
  echo "unlock: Snakemake (pid $pid) is running in $here; leaving its lock alone" >&2
  exit 0
done
echo "unlock: removing the lock of a run that was killed"
PATH=$PWD/.venv/bin:$PATH .venv/bin/snakemake --unlock --cores 1 "$@" >/dev/null
