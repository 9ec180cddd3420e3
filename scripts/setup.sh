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

# A C compiler and Python's headers build the chroma transfer's kernel (setup.py).
if ! command -v cc >/dev/null; then
  if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    echo "setup: installing Debian's gcc (it builds the chroma transfer's C kernel)"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq gcc libc6-dev >/dev/null
  else
    echo "setup: ERROR: no C compiler (cc) and cannot apt-get; install gcc" >&2
    exit 1
  fi
fi
if ! "$PYTHON" -c 'import os, sys, sysconfig; sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")))'; then
  echo "setup: ERROR: $PYTHON has no C headers (Python.h); on Debian: apt-get install python3-dev" >&2
  exit 1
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
# The editable install builds the C kernel beside its source; rebuild it when that changed.
kernel=src/specdenoise/_transfer.c
header=src/specdenoise/_transfer_kernel.h
built=$(ls src/specdenoise/_transfer.*.so 2>/dev/null | head -1)
if [ -z "$built" ] || [ "$kernel" -nt "$built" ] || [ "$header" -nt "$built" ] || [ setup.py -nt "$built" ]; then
  .venv/bin/pip install -q --no-deps -e .
fi
