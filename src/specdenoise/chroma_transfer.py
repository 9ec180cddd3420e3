"""Edge-aware chroma transfer: a second chroma estimate, made without learning.

For each pixel, the local chromaticity of the *noisy* render is estimated as a ratio
of weighted sums over a (2r+1)² window, ``Σ w·rgb / Σ w·Y``, and carried onto OIDN's
luminance: ``out = Y_oidn · Σ w·rgb / Σ w·Y``. The weights are a cross-bilateral
kernel: spatial (Gaussian, ``sigma_spatial`` px), OIDN's log color (``sigma_range``:
edges of the denoised image), albedo and normal (``sigma_aux``: material and
geometry edges). Numerator and denominator share every sample, so a firefly moves
the ratio only as far as its own hue; over a window of N pixels at s spp the ratio
averages about N·s samples, far more than OIDN's footprint holds for chroma. It
is wrong where chroma changes inside a window of equal albedo, normal and OIDN
color (colored shadows, caustics, interference fringes): SRd's ``gate`` head learns
per pixel how much of it to take (docs/decisions.md, "SRd design: gated chroma
transfer").
"""

from __future__ import annotations

import numpy as np

from specdenoise.color import RGB_TO_YUV

LUMA_WEIGHTS = RGB_TO_YUV[0].astype(np.float32)
# Chosen on validation views (docs/decisions.md): radius 7 px, σ 5 px, OIDN log-color σ 0.5,
# albedo/normal σ 0.3.
RADIUS = 7
SIGMA_SPATIAL = 5.0
SIGMA_RANGE = 0.5
SIGMA_AUX = 0.3
LOG_OFFSET = 1e-3  # of the log color: keeps black pixels finite


def chroma_transfer(
    noisy: np.ndarray,
    oidn: np.ndarray,
    albedo: np.ndarray,
    normal: np.ndarray,
    radius: int = RADIUS,
    sigma_spatial: float = SIGMA_SPATIAL,
    sigma_range: float = SIGMA_RANGE,
    sigma_aux: float = SIGMA_AUX,
) -> np.ndarray:
    """H×W×3 float32: OIDN's luminance with the noisy image's local chromaticity.

    Inputs are finite H×W×3 arrays (linear noisy and OIDN colors, albedo, normal).
    Scale-equivariant: k·noisy with k·oidn gives k·out (the range term compares
    log colors, which a scale shifts alike; the offset is relative to the image)."""
    h, w, _ = noisy.shape
    color = np.maximum(noisy, 0.0).astype(np.float32)
    guide = np.maximum(oidn, 0.0).astype(np.float32)
    # The log offset follows the image's brightness, so the weights are scale-free.
    offset = np.float32(LOG_OFFSET * max(float(guide.mean()), 1e-30))
    log_guide = np.log(guide + offset)
    aux = np.concatenate([albedo, normal], axis=-1).astype(np.float32)

    def pad(a):
        # Zeros outside the image, with zero weight (``inside``): a border pixel must
        # not count once per padded copy of it.
        return np.pad(a, ((radius, radius), (radius, radius), (0, 0)))

    color_p, log_p, aux_p = pad(color), pad(log_guide), pad(aux)
    inside = pad(np.ones((h, w, 1), np.float32))[..., 0]
    luma_p = color_p @ LUMA_WEIGHTS
    numerator = np.zeros((h, w, 3), np.float32)
    denominator = np.zeros((h, w), np.float32)
    inv_range, inv_aux = 1.0 / (2.0 * sigma_range**2), 1.0 / (2.0 * sigma_aux**2)
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            rows, cols = slice(radius + dy, radius + dy + h), slice(radius + dx, radius + dx + w)
            exponent = ((log_p[rows, cols] - log_guide) ** 2).sum(-1) * inv_range
            exponent += ((aux_p[rows, cols] - aux) ** 2).sum(-1) * inv_aux
            weight = np.exp(-exponent - (dy * dy + dx * dx) / (2.0 * sigma_spatial**2))
            weight *= inside[rows, cols]
            numerator += weight[..., None] * color_p[rows, cols]
            denominator += weight * luma_p[rows, cols]
    luma = guide @ LUMA_WEIGHTS
    # Where the window holds no light at all, keep OIDN's color.
    lit = denominator > 0
    out = guide.copy()
    out[lit] = numerator[lit] / denominator[lit, None] * luma[lit, None]
    return out.astype(np.float32)
