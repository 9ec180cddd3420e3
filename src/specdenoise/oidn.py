"""OIDN: Intel Open Image Denoise (through ``pyoidn``) on the noisy color, for luminance.

OIDN runs on the CPU with the weights shipped in the wheel, in HDR mode, given
by default only the noisy color (``oidn_aux=true`` adds albedo and normal, for
comparison). The composition keeps only its luminance.

Inputs are made finite first (:mod:`specdenoise.sanitize`). OIDN's HDR mode
takes non-negative color and clamps negative channels to 0 itself (measured:
an image with 20% negative blue values comes out with none), which *adds*
luminance. Spectral renders have them (the lamp scene: 3–5% of the channel
values at 64 spp, 0.3% in the 2048-spp reference). So each pixel
with a negative channel is first pulled toward its own gray (Y, Y, Y) just far
enough that no channel is negative: its BT.709 luminance is kept exactly, only
saturation is lost, and only OIDN's output (whose chroma the composition drops)
sees it (measured against a plain clamp: ``docs/decisions.md``).

OptiX (the poster's third denoiser) is not a stage of this workflow: Mitsuba's
``mi.OptixDenoiser`` exists only in ``cuda_*`` variants, on an NVIDIA GPU; the tables keep
its row and say so.
"""

from __future__ import annotations

import atexit
import logging
import os
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from specdenoise import color
from specdenoise.errors import SpecdenoiseError
from specdenoise.sanitize import MAX_ABS, sanitize

log = logging.getLogger(__name__)

QUALITIES = ("high", "balanced", "fast", "default")


def into_nonnegative_gamut(rgb: np.ndarray) -> np.ndarray:
    """Move each pixel toward (Y, Y, Y) until no channel is negative; Y is unchanged.

    Pixels with Y <= 0 (no non-negative color has their luminance) become black.
    Only pixels with a negative channel are touched (in float64), so a 4K frame
    needs no full-frame float64 temporaries.
    """
    out = np.array(rgb, dtype=np.float32)
    outside = color.over_channels(np.logical_or, out < 0.0)
    if not outside.any():
        return out
    sub = out[outside].astype(np.float64)
    y = color.luminance(sub)[..., None]
    # Largest t in [0, 1] with y + t·(c − y) >= 0 for every channel c.
    with np.errstate(divide="ignore", invalid="ignore"):
        limit = np.where(sub < 0.0, y / (y - sub), 1.0)
    t = np.clip(np.min(limit, axis=-1, keepdims=True), 0.0, 1.0)
    mapped = np.where(y > 0.0, np.maximum(y + t * (sub - y), 0.0), 0.0)  # max: -1e-17 roundoff
    out[outside] = mapped
    return out


def denoise_oidn(
    noisy: np.ndarray,
    albedo: np.ndarray | None = None,
    normal: np.ndarray | None = None,
    quality: str = "high",
    source: str = "color",
    max_memory_mb: int = 0,
) -> tuple[np.ndarray, float]:
    """OIDN-denoised H×W×3 float32 image of the linear HDR ``noisy`` color, and its seconds.

    ``albedo`` and ``normal`` (H×W×3, optional, normal only with albedo, as in
    OIDN) are the aux features; ``source`` names the input in warnings;
    ``max_memory_mb`` > 0 bounds OIDN's own scratch memory (it then denoises in
    tiles; measured bit-identical to one pass). The seconds are the per-frame
    compute: input preparation and the filter's execution, not the Python import,
    OIDN's device creation or the filter's set-up (:mod:`specdenoise.timing`).
    """
    pyoidn = import_pyoidn()

    start = time.perf_counter()

    if quality not in QUALITIES:
        raise ValueError(f"OIDN quality {quality!r} is not one of {QUALITIES}")
    if normal is not None and albedo is None:
        raise ValueError("OIDN takes a normal image only together with an albedo image")
    finite, _ = sanitize(noisy, f"{source} color")
    aux = {}
    if albedo is not None:
        aux["albedo"] = np.clip(sanitize(albedo, f"{source} albedo")[0], 0.0, 1.0)
    if normal is not None:
        aux["normal"] = np.clip(sanitize(normal, f"{source} normal")[0], -1.0, 1.0)
    color = into_nonnegative_gamut(finite)
    preparation = time.perf_counter() - start
    out, execution = run_filter(pyoidn, color, aux, quality, max_memory_mb)
    # Held to the inputs' bound, as SRd's and Final's outputs are: OIDN can return a little
    # more than its largest input (an input of 1e30 gave 8.9e32).
    np.clip(out, -MAX_ABS, MAX_ABS, out=out)
    return out, preparation + execution


_devices: dict = {}  # one committed CPU device per process, as pyoidn.denoise keeps


@dataclass
class RetainedFilter:
    """The process's last OIDN filter, kept with its scratch memory for the next frame
    of the same size and settings: made anew, a 1080p filter's ≈ 1.2 GB of scratch is
    memory touched for the first time, ≈ 0.5 s of each 2.2-s call on this machine
    (docs/decisions.md, "OIDN's filter kept between frames")."""

    key: tuple  # (height, width, aux image names, quality)
    handle: object  # pyoidn.Filter
    images: dict  # the arrays bound to it: OIDN holds pointers into them


_retained: dict[str, RetainedFilter] = {}
# Held while the kept filter is bound, run or released: calls from several threads take
# turns (each would otherwise re-bind the one filter under another's execution).
_filter_lock = threading.RLock()


def filter_key(color: np.ndarray, aux_names, quality: str) -> tuple:
    return (*color.shape[:2], tuple(sorted(aux_names)), quality)


def release_filter(unless_for: tuple | None = None) -> None:
    """Release the retained filter and its scratch memory, unless it was made for
    ``unless_for`` (a :func:`filter_key`)."""
    with _filter_lock:
        entry = _retained.get("rt")
        if entry is not None and entry.key != unless_for:
            del _retained["rt"]
            entry.handle.release()


atexit.register(release_filter)  # before the device, whose release would leave it dangling


def run_filter(pyoidn, color: np.ndarray, aux: dict, quality: str, max_memory_mb: int):
    """OIDN's RT filter in HDR mode on contiguous float32 images. Returns the output and
    the seconds of ``execute()`` alone.

    The filter is kept for the next call (:class:`RetainedFilter`); a call with another
    size, aux set or quality releases it first. ``max_memory_mb`` bounds a new filter;
    a kept one allocates nothing more (OIDN re-binds images of unchanged size without
    re-allocating), and its tiles are bit-identical to one pass whatever the bound."""
    with _filter_lock:
        if "cpu" not in _devices:
            device = pyoidn.Device()
            device.commit()
            _devices["cpu"] = device
        device = _devices["cpu"]
        images = {"color": color, **aux}
        images = {name: np.ascontiguousarray(a, dtype=np.float32) for name, a in images.items()}
        images["output"] = np.empty_like(images["color"])
        key = filter_key(color, aux, quality)
        release_filter(unless_for=key)
        entry = _retained.get("rt")
        try:
            if entry is None:
                flt = pyoidn.Filter(device, pyoidn.OIDN_FILTER_TYPE_RT)
                entry = _retained["rt"] = RetainedFilter(key, flt, images)
                flt.set_bool("hdr", True)
                # cleanAux off: our aux is a 32-spp anti-aliased render, not noise-free; OIDN prefilters it.
                flt.set_bool("cleanAux", False)
                flt.set_int("quality", getattr(pyoidn, f"OIDN_QUALITY_{quality.upper()}"))
                if max_memory_mb > 0:
                    flt.set_int("maxMemoryMB", int(max_memory_mb))
            for name, image in images.items():
                entry.handle.set_image(name, image, pyoidn.OIDN_FORMAT_FLOAT3)
            entry.images = images
            entry.handle.commit()
            start = time.perf_counter()
            entry.handle.execute()
            execution = time.perf_counter() - start
            error = device.get_error()
        except BaseException:
            release_filter()
            raise
        if error:
            release_filter()
            raise SpecdenoiseError(f"OIDN failed: {error}")
        return images["output"], execution


def import_pyoidn():
    """pyoidn, imported without torch unless torch is loaded already.

    pyoidn's ``utils`` tries ``import torch`` at import time for its optional tensor
    support (≈ 2.5 s here); we pass NumPy arrays only, whose code path never uses it.
    A ``None`` entry in ``sys.modules`` makes that import fail fast, as if torch were
    not installed; the entry is removed again right after.
    """
    if "pyoidn" in sys.modules or "torch" in sys.modules:
        import pyoidn

        return pyoidn
    sys.modules["torch"] = None
    try:
        import pyoidn
    finally:
        del sys.modules["torch"]
    return pyoidn


def set_threads(threads: int) -> None:
    """OIDN reads OIDN_NUM_THREADS when pyoidn creates its device, on the first call."""
    if threads > 0:
        os.environ["OIDN_NUM_THREADS"] = str(threads)
