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

import logging
import os
import sys
import time

import numpy as np

from specdenoise import color
from specdenoise.errors import SpecdenoiseError
from specdenoise.sanitize import sanitize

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
    return out, preparation + execution


_devices: dict = {}  # one committed CPU device per process, as pyoidn.denoise keeps


def run_filter(pyoidn, color: np.ndarray, aux: dict, quality: str, max_memory_mb: int):
    """OIDN's RT filter in HDR mode on contiguous float32 images; the filter (and its
    scratch memory) is released before returning. pyoidn's one-call ``denoise`` keeps
    its filter for the process's life and takes no ``maxMemoryMB``. Returns the output
    and the seconds of ``execute()`` alone."""
    if "cpu" not in _devices:
        device = pyoidn.Device()
        device.commit()
        _devices["cpu"] = device
    device = _devices["cpu"]
    images = {"color": color, **aux}
    images = {name: np.ascontiguousarray(a, dtype=np.float32) for name, a in images.items()}
    output = np.empty_like(images["color"])
    flt = pyoidn.Filter(device, pyoidn.OIDN_FILTER_TYPE_RT)
    try:
        for name, image in {**images, "output": output}.items():
            flt.set_image(name, image, pyoidn.OIDN_FORMAT_FLOAT3)
        flt.set_bool("hdr", True)
        # cleanAux off: our aux is a 32-spp anti-aliased render, not noise-free; OIDN prefilters it.
        flt.set_bool("cleanAux", False)
        flt.set_int("quality", getattr(pyoidn, f"OIDN_QUALITY_{quality.upper()}"))
        if max_memory_mb > 0:
            flt.set_int("maxMemoryMB", int(max_memory_mb))
        flt.commit()
        start = time.perf_counter()
        flt.execute()
        execution = time.perf_counter() - start
        error = device.get_error()
    finally:
        flt.release()
    if error:
        raise SpecdenoiseError(f"OIDN failed: {error}")
    return output, execution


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
