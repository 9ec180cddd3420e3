"""How far the firefly bound (specdenoise.sanitize.FIREFLY_RATIO) sits above real renders.

For every noisy render under a results folder: the largest ratio of a pixel's largest
absolute channel to its level (the larger of its 5×5 median and the image's 99th
percentile of non-zero pixels), i.e. the ratio the pre-pass compares with its bound.

    .venv/bin/python benchmarks/firefly_ratios.py [results/renders]
"""

import sys
from pathlib import Path

import numpy as np
from scipy.ndimage import median_filter

from specdenoise import exr
from specdenoise.sanitize import FIREFLY_RATIO, FIREFLY_WINDOW, clamp_fireflies


def largest_ratio(rgb: np.ndarray) -> float:
    magnitude = np.abs(rgb).max(axis=-1)
    lit = magnitude[magnitude > 0]
    if lit.size == 0:
        return 0.0
    level = np.maximum(
        median_filter(magnitude, FIREFLY_WINDOW, mode="nearest"), np.percentile(lit, 99)
    )
    return float((magnitude / level).max())


def main(root: Path) -> None:
    rows = []
    for path in sorted(root.glob("*/*/noisy_*spp*.exr")):
        rgb = exr.read_rgb(path)
        rows.append((largest_ratio(rgb), clamp_fireflies(rgb, str(path))[1], path))
    rows.sort(key=lambda r: r[0])
    for ratio, clamped, path in rows[-5:]:
        print(f"{ratio:7.1f}  clamped {clamped}  {path}")
    print(
        f"{len(rows)} renders; largest ratio {rows[-1][0]:.1f}; bound {FIREFLY_RATIO:g} "
        f"({FIREFLY_RATIO / rows[-1][0]:.1f}x above); renders the pre-pass changes: "
        f"{sum(1 for r in rows if r[1])}"
    )


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "results/renders"))
