"""Mitsuba variant selection: the one place that calls ``mi.set_variant``.

The ``llvm_ad_*`` variants are ~25× faster than ``scalar_*`` on a CPU, but
Dr.Jit's LLVM backend aborts ("Cannot select … fminimum") with libLLVM 15,
Debian 12's default. We look for a libLLVM ≥ 16, point Dr.Jit at it through
``DRJIT_LIBLLVM_PATH`` before Mitsuba is imported, and otherwise fall back to
the scalar variant with a warning that names the fix.
"""

from __future__ import annotations

import glob
import os
import re
import warnings

from specdenoise.errors import SpecdenoiseError

MIN_LLVM = 16
LLVM_GLOBS = (
    "/usr/lib/x86_64-linux-gnu/libLLVM*.so*",
    "/usr/lib/aarch64-linux-gnu/libLLVM*.so*",
    "/usr/lib/llvm-*/lib/libLLVM*.so*",
    "/usr/lib64/libLLVM*.so*",
    "/usr/local/lib/libLLVM*.so*",
    "/opt/homebrew/opt/llvm/lib/libLLVM*.dylib",
)
FIX = "install a newer libLLVM (Debian/Ubuntu: `apt-get install -y libllvm19`) or set DRJIT_LIBLLVM_PATH"


class VariantError(SpecdenoiseError):
    """The requested Mitsuba variant cannot be used on this machine."""


def _llvm_major(path: str) -> int | None:
    m = re.search(r"libLLVM(?:\.so\.|-|\.)(\d+)", os.path.basename(path))
    return int(m.group(1)) if m else None


def find_libllvm() -> str | None:
    """Path of the newest libLLVM ≥ 16 on this machine, or ``None``."""
    env = os.environ.get("DRJIT_LIBLLVM_PATH")
    if env:
        return env if os.path.exists(env) else None
    found = []
    for pattern in LLVM_GLOBS:
        for path in glob.glob(pattern):
            major = _llvm_major(path)
            if major is not None and major >= MIN_LLVM:
                found.append((major, len(path), path))
    return max(found)[2] if found else None


_active: str | None = None


def set_variant(requested: str, fallback: bool = True) -> str:
    """Select a Mitsuba variant and return the one actually set.

    ``requested`` is e.g. ``llvm_ad_spectral``. If it is an ``llvm_*`` variant
    and no usable libLLVM exists, ``fallback=True`` switches to the matching
    ``scalar_*`` variant (``llvm_ad_spectral`` → ``scalar_spectral``) with a
    warning; ``fallback=False`` raises :class:`VariantError`.
    """
    global _active
    variant = requested
    if requested.startswith("llvm_"):
        lib = find_libllvm()
        if lib is None:
            scalar = "scalar_" + requested.removeprefix("llvm_ad_").removeprefix("llvm_")
            if not fallback:
                raise VariantError(f"variant {requested!r} needs libLLVM >= {MIN_LLVM}: {FIX}")
            warnings.warn(
                f"no libLLVM >= {MIN_LLVM} found: using the slow {scalar!r} instead of {requested!r}; "
                f"to fix, {FIX}",
                RuntimeWarning,
                stacklevel=2,
            )
            variant = scalar
        else:
            os.environ["DRJIT_LIBLLVM_PATH"] = lib
    import mitsuba as mi

    if variant not in mi.variants():
        raise VariantError(f"unknown Mitsuba variant {variant!r}; this build has {mi.variants()}")
    if _active != variant:
        mi.set_variant(variant)
        _active = variant
    return variant


def mitsuba(requested: str):
    """Set the variant and return the ``mitsuba`` module, ready to use."""
    set_variant(requested)
    import mitsuba as mi

    return mi
