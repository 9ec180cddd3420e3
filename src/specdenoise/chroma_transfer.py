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

from concurrent.futures import ThreadPoolExecutor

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
# Of the wide transfer's joint bilateral upsampling: below this summed weight (of 1 for
# a pixel equal to its neighbours) a pixel keeps OIDN's own chromaticity.
UPSAMPLING_MIN_WEIGHT = 1e-3
# Its range σ are the transfer's × 0.25: a binned pixel across an edge has mixed values,
# and only narrow weights reject it (validation views and unseen rooms, docs/decisions.md).
UPSAMPLING_SIGMA_SCALE = 0.25


def chroma_transfer(
    noisy: np.ndarray,
    oidn: np.ndarray,
    albedo: np.ndarray,
    normal: np.ndarray,
    threads: int = 1,
    **settings,
) -> np.ndarray:
    """H×W×3 float32: OIDN's luminance with the noisy image's local chromaticity.

    Inputs are finite H×W×3 arrays (linear noisy and OIDN colors, albedo, normal);
    ``settings``: ``radius``, ``sigma_spatial``, ``sigma_range``, ``sigma_aux``.
    Scale-equivariant: k·noisy with k·oidn gives k·out (the range term compares
    log colors, which a scale shifts alike; the offset is relative to the image)."""
    return ChromaTransfer(noisy, oidn, albedo, normal, **settings).rows(0, noisy.shape[0], threads)


class ChromaTransfer:
    """The transfer of one frame, computed for any band of rows (:meth:`rows`), so a
    4K frame needs the whole-frame arrays of only a few planes. Every pixel's
    arithmetic is the same whatever the bands: the result is bit-identical to one
    whole-frame pass. The planes whose values come from reductions or matrix products
    (log offset, luminances, log guide) are computed once here, on the whole frame."""

    def __init__(
        self,
        noisy: np.ndarray,
        oidn: np.ndarray,
        albedo: np.ndarray,
        normal: np.ndarray,
        radius: int = RADIUS,
        sigma_spatial: float = SIGMA_SPATIAL,
        sigma_range: float = SIGMA_RANGE,
        sigma_aux: float = SIGMA_AUX,
    ):
        self.noisy, self.oidn, self.albedo, self.normal = noisy, oidn, albedo, normal
        self.settings = (radius, sigma_spatial, sigma_range, sigma_aux)
        guide = np.maximum(oidn, 0.0).astype(np.float32)
        # The log offset follows the image's brightness, so the weights are scale-free.
        offset = np.float32(LOG_OFFSET * max(float(guide.mean()), 1e-30))
        self.log_guide = np.log(guide + offset)
        self.guide_luma = guide @ LUMA_WEIGHTS
        del guide
        self.luma = np.maximum(noisy, 0.0).astype(np.float32) @ LUMA_WEIGHTS

    def rows(self, top: int, bottom: int, threads: int = 1) -> np.ndarray:
        """Rows top … bottom−1 of the transfer, (bottom−top)×W×3 float32. ``threads``
        bands of these rows run side by side (numpy releases the GIL)."""
        radius = self.settings[0]
        h, w = self.noisy.shape[:2]
        lo, hi = max(0, top - radius), min(h, bottom + radius)
        # Zero rows and columns beyond the image, with zero weight (``inside``): a border
        # pixel must not count once per padded copy of it.
        margins = ((radius - (top - lo), radius - (hi - bottom)), (radius, radius))

        def pad(a):
            # Channel-first planes: every step of the window loop is then an operation
            # on contiguous rows, not a reduction over a short axis.
            a = np.pad(a, (*margins, (0, 0)))
            return np.ascontiguousarray(a.transpose(2, 0, 1))

        aux = np.concatenate([self.albedo[lo:hi], self.normal[lo:hi]], axis=-1)
        aux = aux.astype(np.float32, copy=False)
        padded = {
            "color": pad(np.maximum(self.noisy[lo:hi], 0.0).astype(np.float32, copy=False)),
            "log": pad(self.log_guide[lo:hi]),
            "aux": pad(aux),
            "inside": pad(np.ones((hi - lo, w, 1), np.float32))[0],
            "luma": np.pad(self.luma[lo:hi], margins),
        }
        centre = slice(top - lo, bottom - lo)
        planes = {
            "log": np.ascontiguousarray(self.log_guide[top:bottom].transpose(2, 0, 1)),
            "aux": np.ascontiguousarray(aux[centre].transpose(2, 0, 1)),
        }
        del aux
        guide = np.maximum(self.oidn[top:bottom], 0.0).astype(np.float32)
        guide_luma = self.guide_luma[top:bottom]
        out = np.empty_like(guide)
        bands = np.array_split(np.arange(bottom - top), max(1, min(threads, bottom - top)))
        jobs = [(b[0], b[-1] + 1) for b in bands if b.size]

        def run(band: tuple[int, int]) -> None:
            first, last = band
            out[first:last] = _transfer_rows(
                padded, planes, guide, guide_luma, first, last, self.settings
            )

        if len(jobs) == 1:
            run(jobs[0])
        else:
            with ThreadPoolExecutor(len(jobs)) as pool:
                list(pool.map(run, jobs))
        return out


def _squared_distance(padded: np.ndarray, centre: np.ndarray, rows, cols) -> np.ndarray:
    """Σ_c (padded[c][rows, cols] − centre[c])² over the channel planes."""
    total = None
    for c in range(centre.shape[0]):
        d = padded[c, rows, cols] - centre[c]
        d *= d
        total = d if total is None else total + d
    return total


def _transfer_rows(padded, planes, guide, guide_luma, top, bottom, settings) -> np.ndarray:
    """The transfer of image rows top … bottom−1 (the padded planes hold their halo)."""
    radius, sigma_spatial, sigma_range, sigma_aux = settings
    h, w = bottom - top, guide.shape[1]
    log_rows, aux_rows = planes["log"][:, top:bottom], planes["aux"][:, top:bottom]
    numerator = np.zeros((3, h, w), np.float32)
    denominator = np.zeros((h, w), np.float32)
    inv_range, inv_aux = 1.0 / (2.0 * sigma_range**2), 1.0 / (2.0 * sigma_aux**2)
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            rows = slice(top + radius + dy, top + radius + dy + h)
            cols = slice(radius + dx, radius + dx + w)
            exponent = _squared_distance(padded["log"], log_rows, rows, cols) * inv_range
            exponent += _squared_distance(padded["aux"], aux_rows, rows, cols) * inv_aux
            weight = np.exp(-exponent - (dy * dy + dx * dx) / (2.0 * sigma_spatial**2))
            weight *= padded["inside"][rows, cols]
            for c in range(3):
                numerator[c] += weight * padded["color"][c, rows, cols]
            denominator += weight * padded["luma"][rows, cols]
    luma = guide_luma[top:bottom]
    # Where the window holds no light at all, keep OIDN's color.
    lit = denominator > 0
    out = guide[top:bottom].copy()
    ratio = numerator.transpose(1, 2, 0)
    out[lit] = ratio[lit] / denominator[lit, None] * luma[lit, None]
    return out


class WideChromaTransfer:
    """The transfer over a window twice as wide, at a quarter of the cost: computed on
    2×2-binned planes (radius 7 there, 15 px here) and carried back to full
    resolution as a chromaticity, ``rgb / Y``, put on OIDN's full-resolution
    luminance. Its window averages about four times as many samples as
    :class:`ChromaTransfer`'s, which wins on flat regions. The upsampling is joint
    bilateral (Kopf et al. 2007): each of a pixel's four binned neighbours has its
    bilinear weight times the transfer's range weights (OIDN's log color, albedo,
    normal: this pixel's against the neighbour's binned values), so chroma does not
    cross the edges that the binning blurred; a pixel like none of its neighbours (a
    thin feature) keeps OIDN's own chromaticity. Same interface as
    :class:`ChromaTransfer`; bands of rows are bit-identical to one whole-frame pass
    (the binned transfer is computed once, on the whole frame)."""

    def __init__(self, noisy, oidn, albedo, normal, **settings):
        self.height, self.width = noisy.shape[:2]
        # Binned before the transfer clamps negative channels: a mean of four pixels has
        # fewer of them, and clamping single noisy pixels biases their mean.
        self.binned = [bin_2x2(a) for a in (noisy, oidn, albedo, normal)]
        self.settings = settings
        self.chromaticity = None  # of the binned transfer, made by the first rows() call
        self.guide = np.maximum(oidn, 0.0).astype(np.float32)
        self.offset = np.float32(LOG_OFFSET * max(float(self.guide.mean()), 1e-30))
        self.luma = self.guide @ LUMA_WEIGHTS
        self.albedo, self.normal = albedo, normal

    def _edges(self, guide, albedo, normal) -> np.ndarray:
        """Planes whose squared distance is the transfer's range exponent ×2."""
        sigma_range = self.settings.get("sigma_range", SIGMA_RANGE) * UPSAMPLING_SIGMA_SCALE
        sigma_aux = self.settings.get("sigma_aux", SIGMA_AUX) * UPSAMPLING_SIGMA_SCALE
        return np.concatenate(
            [
                np.log(np.maximum(guide, 0.0) + self.offset) / np.float32(sigma_range),
                np.asarray(albedo, np.float32) / np.float32(sigma_aux),
                np.asarray(normal, np.float32) / np.float32(sigma_aux),
            ],
            axis=-1,
        )

    def _make_coarse(self, threads: int) -> None:
        transfer = ChromaTransfer(*self.binned, **self.settings)
        coarse = transfer.rows(0, self.binned[0].shape[0], threads)
        luma = transfer.guide_luma[..., None]
        # rgb / Y of the binned transfer; gray where OIDN's binned pixel is black.
        safe = np.where(luma > 0, luma, np.float32(1.0))
        self.chromaticity = np.where(luma > 0, coarse / safe, np.float32(1.0)).astype(np.float32)
        self.coarse_edges = self._edges(*self.binned[1:])
        self.binned = None

    def rows(self, top: int, bottom: int, threads: int = 1) -> np.ndarray:
        """Rows top … bottom−1, (bottom−top)×W×3 float32; ``threads`` run the binned
        transfer (the upsampling is a few vector operations)."""
        if self.chromaticity is None:
            self._make_coarse(threads)
        c, coarse_edges = self.chromaticity, self.coarse_edges
        band = slice(top, bottom)
        edges = self._edges(self.guide[band], self.albedo[band], self.normal[band])
        r0, r1, rf = _bilinear_taps(top, bottom, c.shape[0])
        c0, c1, cf = _bilinear_taps(0, self.width, c.shape[1])
        total = np.zeros((bottom - top, self.width, 3), np.float32)
        weights = np.zeros((bottom - top, self.width), np.float32)
        for rows, row_weight in ((r0, 1 - rf), (r1, rf)):
            for cols, col_weight in ((c0, 1 - cf), (c1, cf)):
                d = edges - coarse_edges[rows][:, cols]
                w = row_weight[:, None] * col_weight[None, :] * np.exp(-0.5 * np.sum(d * d, -1))
                total += w[..., None] * c[rows][:, cols]
                weights += w
        luma = self.luma[band, :, None]
        own = np.where(luma > 0, self.guide[band] / np.where(luma > 0, luma, 1.0), 1.0)
        # A pixel like none of its binned neighbours keeps OIDN's chromaticity.
        alike = weights[..., None] > UPSAMPLING_MIN_WEIGHT
        chroma = np.where(alike, total / np.where(alike, weights[..., None], 1.0), own)
        return (chroma * luma).astype(np.float32)


def bin_2x2(a: np.ndarray) -> np.ndarray:
    """Means of 2×2 pixel blocks, float32 (an odd last row or column is repeated)."""
    h, w = a.shape[:2]
    a = np.pad(np.asarray(a, np.float32), ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
    return np.float32(0.25) * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2])


def _bilinear_taps(start: int, stop: int, coarse_size: int):
    """For full-resolution indices start … stop−1 along one axis, the two binned indices
    and the weight of the second (a binned pixel's centre lies between its two full-
    resolution pixels; beyond the outer centres, the edge value)."""
    position = (np.arange(start, stop) - 0.5) / 2.0
    first = np.floor(position).astype(np.int64)
    weight = (position - first).astype(np.float32)
    second = np.clip(first + 1, 0, coarse_size - 1)
    first = np.clip(first, 0, coarse_size - 1)
    return first, second, weight
