"""Paired comparisons with confidence intervals: is method A better than B, and by how much?

Errors are compared per image tile (16×16 px by default), the unit that
:func:`tile_means` makes from a per-pixel error map. The interval comes from a
two-level bootstrap: views are resampled with replacement, then tiles within each
drawn view, so both the choice of viewpoints and the spatial variation within an
image count toward the uncertainty. The statistic is the ratio of mean errors in
dB, ``10·log10(mean_B / mean_A)``: positive means A has the lower error (for an
MSE this is A's PSNR gain over B).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TILE = 16
BOOTSTRAP_SAMPLES = 2000
CONFIDENCE = 0.95


def tile_means(error_map: np.ndarray, tile: int = TILE) -> np.ndarray:
    """Mean of an H×W error map over tile×tile blocks (edge blocks partial), flattened."""
    error_map = np.asarray(error_map, dtype=np.float64)
    h, w = error_map.shape
    rows, cols = np.arange(0, h, tile), np.arange(0, w, tile)
    sums = np.add.reduceat(np.add.reduceat(error_map, rows, axis=0), cols, axis=1)
    counts = np.outer(np.diff(np.append(rows, h)), np.diff(np.append(cols, w)))
    return (sums / counts).ravel()


@dataclass(frozen=True)
class Comparison:
    """A's gain over B in dB (positive: A has the lower error), with its interval."""

    gain_db: float
    low_db: float
    high_db: float
    n_views: int

    @property
    def significant(self) -> bool:
        """The interval excludes 0."""
        return self.low_db > 0 or self.high_db < 0

    def text(self) -> str:
        return f"{self.gain_db:+.2f} dB [{self.low_db:+.2f}, {self.high_db:+.2f}]"


def gain_db(error_a: float, error_b: float) -> float:
    if error_a <= 0 or error_b <= 0:
        return math.nan
    return 10.0 * math.log10(error_b / error_a)


def paired_gain(
    tiles_a: list[np.ndarray],
    tiles_b: list[np.ndarray],
    samples: int = BOOTSTRAP_SAMPLES,
    confidence: float = CONFIDENCE,
    seed: int = 0,
) -> Comparison:
    """Gain of A over B from per-view tile errors of both (same views, same tiles).

    Each view weighs by its number of tiles, as in the mean over all pixels. The
    resampling is paired: a drawn tile contributes A's and B's error of the same
    pixels, so what they share (the reference's own noise, the view's difficulty)
    cancels in the ratio.
    """
    if len(tiles_a) != len(tiles_b) or not tiles_a:
        raise ValueError("need the same, non-empty list of views for A and B")
    a = [np.asarray(t, dtype=np.float64) for t in tiles_a]
    b = [np.asarray(t, dtype=np.float64) for t in tiles_b]
    for ta, tb in zip(a, b, strict=True):
        if ta.shape != tb.shape:
            raise ValueError(f"tile counts differ: {ta.shape} vs {tb.shape}")
    estimate = gain_db(np.concatenate(a).mean(), np.concatenate(b).mean())
    rng = np.random.default_rng(seed)
    n_views = len(a)
    gains = np.empty(samples)
    for i in range(samples):
        sum_a = sum_b = 0.0
        count = 0
        for v in rng.integers(n_views, size=n_views):
            pick = rng.integers(a[v].size, size=a[v].size)
            sum_a += a[v][pick].sum()
            sum_b += b[v][pick].sum()
            count += pick.size
        gains[i] = gain_db(sum_a / count, sum_b / count)
    alpha = (1.0 - confidence) / 2.0
    low, high = np.nanquantile(gains, [alpha, 1.0 - alpha])
    return Comparison(float(estimate), float(low), float(high), n_views)
