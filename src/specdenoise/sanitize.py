"""Make pixel values finite before a denoiser sees them, and say how many were not.

Why: OIDN's docs warn that NaN/Inf input propagates into the output (its issue
#210), and a network's convolutions spread one NaN over its whole receptive
field. Measured with pyoidn 2.5.1 (HDR): one pixel of 1e20 in a 64×64 image
raises the output's mean to ~5e10, and values of 1e37 overflow its
autoexposure (all-black output); 1e34 everywhere still works.

Rule, the same for every denoiser input:

* a non-finite value (NaN, +Inf, −Inf) becomes the median of the finite values
  of the same channel in its 3×3 neighbourhood, 0 if there are none. Such a
  sample says nothing about its pixel; its neighbours are the best guess, and
  unlike a large finite cap it cannot turn into a bright blob after denoising.
* a finite value beyond ±``MAX_ABS`` (1e30) is clipped to ±``MAX_ABS``: far above any
  physical radiance, far below OIDN's overflow.

Every replacement is counted; a nonzero count is one warning naming the source.

Fireflies (:func:`clamp_fireflies`, color only): a finite pixel far brighter than
its neighbourhood is a path with a tiny pdf, and OIDN spreads it over its whole
receptive field (one 1e10 pixel in a 64×48 image of mean ≈ 1 raised OIDN's output
mean to 21.7). A pixel whose largest absolute channel exceeds ``FIREFLY_RATIO``
times its level (the larger of its 5×5 median and the image's 99th percentile of
non-zero pixels) is scaled down to that bound, hue kept. The bound sits 4.8× above
the largest ratio in the 195 noisy renders of the default run (21.0), so real
renders pass unchanged; ``docs/decisions.md`` has the measurement.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass

import numpy as np

from specdenoise.color import over_channels

log = logging.getLogger(__name__)

MAX_ABS = 1e30
FIREFLY_RATIO = 100.0
FIREFLY_WINDOW = 5


@dataclass(frozen=True)
class Replaced:
    """How many values :func:`sanitize` replaced, by kind."""

    nan: int = 0
    posinf: int = 0
    neginf: int = 0
    clipped: int = 0

    @property
    def total(self) -> int:
        return self.nan + self.posinf + self.neginf + self.clipped

    def __str__(self) -> str:
        return (
            f"{self.nan} NaN, {self.posinf} +Inf, {self.neginf} -Inf value(s) replaced by their "
            f"3×3 neighbourhood median; {self.clipped} beyond ±{MAX_ABS:g} clipped"
        )


def sanitize(image: np.ndarray, source: str) -> tuple[np.ndarray, Replaced]:
    """A finite float32 version of an H×W or H×W×C ``image`` and the counts of what changed.

    ``source`` names the image (file and feature) in the warning. A float32 image
    that needs no change is returned as it is, not copied (a 4K frame's features are
    hundreds of MB); callers never write into the result.
    """
    image = np.asarray(image, dtype=np.float32)
    if image.ndim not in (2, 3):
        raise ValueError(f"{source}: expected an H×W or H×W×C image, got shape {image.shape}")
    # One pass: the maximum of |x| is NaN if any value is (np.max propagates NaN), and
    # beyond MAX_ABS if any is infinite.
    if image.size and np.abs(image).max() <= MAX_ABS:
        return image, Replaced()
    planes = image[..., None] if image.ndim == 2 else image
    bad = ~np.isfinite(planes)
    replaced = Replaced(
        nan=int(np.isnan(planes).sum()),
        posinf=int(np.isposinf(planes).sum()),
        neginf=int(np.isneginf(planes).sum()),
        clipped=int((np.abs(np.where(bad, 0.0, planes)) > MAX_ABS).sum()),
    )
    out = np.clip(planes, -MAX_ABS, MAX_ABS)
    if bad.any():
        out[bad] = _neighbourhood_median(np.where(bad, np.float32(np.nan), out), bad)
    if replaced.total:
        log.warning("%s: %s", source, replaced)
    return (out[..., 0] if image.ndim == 2 else out), replaced


def _neighbourhood_median(planes: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """Median of the non-NaN values in the 3×3 window (same channel) of each ``bad`` position."""
    padded = np.pad(planes, ((1, 1), (1, 1), (0, 0)), constant_values=np.nan)
    ys, xs, cs = np.nonzero(bad)
    windows = np.stack([padded[ys + dy, xs + dx, cs] for dy in range(3) for dx in range(3)], axis=1)
    with warnings.catch_warnings():  # an all-NaN window is expected; it becomes 0 below
        warnings.simplefilter("ignore", RuntimeWarning)
        median = np.nanmedian(windows, axis=1)
    return np.nan_to_num(median, nan=0.0)


def clamp_fireflies(
    rgb: np.ndarray, source: str, ratio: float = FIREFLY_RATIO
) -> tuple[np.ndarray, int]:
    """``rgb`` (finite H×W×3) with each firefly scaled down to ``ratio`` × its level, and
    how many pixels were. Scale-free: clamp(k·x) = k·clamp(x). An image without
    fireflies is returned as it is (the same array)."""
    magnitude = over_channels(np.maximum, np.abs(rgb))
    lit = magnitude[magnitude > 0]
    if lit.size == 0:
        return rgb, 0
    image_level = np.float32(np.percentile(lit, 99))
    # A firefly exceeds ratio × the image level, so only those pixels need their median.
    ys, xs = np.nonzero(magnitude > ratio * image_level)
    if ys.size == 0:
        return rgb, 0
    r = FIREFLY_WINDOW // 2
    padded = np.pad(magnitude, r, mode="edge")
    windows = np.stack(
        [padded[ys + dy, xs + dx] for dy in range(2 * r + 1) for dx in range(2 * r + 1)], axis=1
    )
    level = np.maximum(np.median(windows, axis=1), image_level)
    bound = ratio * level
    fireflies = magnitude[ys, xs] > bound
    if not fireflies.any():
        return rgb, 0
    ys, xs = ys[fireflies], xs[fireflies]
    out = rgb.copy()
    out[ys, xs] *= (bound[fireflies] / magnitude[ys, xs])[:, None].astype(np.float32)
    log.warning(
        "%s: %d firefly pixel(s) above %g× their neighbourhood's level scaled down to it "
        "(--keep-fireflies: leave them)",
        source,
        ys.size,
        ratio,
    )
    return out, int(ys.size)
