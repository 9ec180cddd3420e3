#!/usr/bin/env bash
# One-time set-up on a fresh machine, safe to rerun: a libLLVM >= 16 for Mitsuba's
# llvm_* variants, then a virtual environment with the pinned requirements.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null || PYTHON=python3

have_llvm() {
  ls /usr/lib/*/libLLVM*.so* /usr/lib/llvm-*/lib/libLLVM*.so* 2>/dev/null \
    | grep -Eq 'libLLVM[-.]?(1[6-9]|[2-9][0-9])'
}
if ! have_llvm; then
  if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    echo "setup: installing Debian's libllvm19 (Mitsuba's llvm_* variants need libLLVM >= 16)"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19 >/dev/null
  else
    echo "setup: WARNING: no libLLVM >= 16 and cannot apt-get; renders will use the slow scalar_* variants" >&2
  fi
fi

stamp=.venv/.requirements.sha
want=$(cat requirements.txt pyproject.toml | sha256sum | cut -d' ' -f1)
if [ ! -x .venv/bin/python ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  "$PYTHON" -m venv .venv
  .venv/bin/pip install -q --upgrade pip
  # torch==2.13.0 is pinned in requirements.txt: an unpinned torch pulls a multi-GB CUDA build.
  .venv/bin/pip install -q -r requirements.txt
  .venv/bin/pip install -q --no-deps -e .
  echo "$want" > "$stamp"
fi
# Compile the chroma transfer's kernel once (numba caches it beside the source), so the
# workflow's first parallel jobs do not each compile it.
.venv/bin/python -c "import specdenoise.chroma_transfer as t; t.warm_up()"
