#!/usr/bin/env bash
# Remove Snakemake's lock left by a killed run (SIGKILL, power loss), so that the same
# command resumes; never while a Snakemake process runs in that folder. The folder is
# $WORKDIR (default: the repository); arguments go to `snakemake --unlock` (e.g. the
# --configfile of the run).
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd -P)
workdir=$(cd "${WORKDIR:-.}" 2>/dev/null && pwd -P) || exit 0
[ -n "$(ls -A "$workdir/.snakemake/locks" 2>/dev/null)" ] || exit 0
for pid in $(pgrep -f snakemake || true); do
  [ "$(readlink -f "/proc/$pid/cwd" 2>/dev/null)" = "$workdir" ] || continue
  echo "unlock: Snakemake (pid $pid) is running in $workdir; leaving its lock alone" >&2
  exit 0
done
echo "unlock: removing the lock of a run that was killed ($workdir)"
PATH=$repo/.venv/bin:$PATH .venv/bin/snakemake -s Snakefile --directory "$workdir" \
  --unlock --cores 1 "$@" >/dev/null
