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

By default the window averages the light on its surfaces rather than their color
(``albedo_mode="demodulate"``): ``S = Σ w·rgb / Σ w·albedo`` per channel, put back on
the pixel's own albedo, ``out ∝ albedo(p)·S``, scaled to OIDN's luminance. Inside one
albedo that is the ratio above exactly; across a texture it keeps each tile's color
instead of blending neighbours whose albedos the range weights cannot tell apart
(docs/decisions.md, "Chroma transfer: albedo demodulated"). Each channel is
demodulated by at least ``DEMODULATION_FLOOR`` of the pixel's largest, because an
albedo AOV can be 0 in a channel that still gets light (a clipped saturated paint,
a specular lobe); pixels without albedo (delta surfaces, background) keep the ratio.

The noisy color's negative channels (out-of-gamut spectral samples) are summed as they
are: the mean of signed samples is unbiased, while clamping each pixel first biased
every window's chroma (``negatives="clamp"`` keeps that for models trained with it).
The (2r+1)²-tap window (225 taps at r = 7) is compiled C (``_transfer.c``, built at install) that weighs each pair
of pixels once (the weight is symmetric) and adds it to both, eight pixels of a row per
vector, sixteen where the CPU has AVX-512 (docs/decisions.md, "Chroma transfer kernel in C"
and "… in AVX-512").
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from specdenoise import _transfer
from specdenoise.color import RGB_TO_YUV, over_channels
from specdenoise.features import TRANSFER_ALBEDO, TRANSFER_NEGATIVES

LUMA_WEIGHTS = RGB_TO_YUV[0].astype(np.float32)
# As the kernel takes them.
KERNEL_LUMA_WEIGHTS = tuple(float(c) for c in LUMA_WEIGHTS)
# The transfer's own defaults, those of the models trained before ``train.transfer_sigmas``
# (chosen then on validation views, docs/decisions.md); today's models carry their σ and
# radius in their transform (12 px, 0.7, 0.45, radius 7 by default).
RADIUS = 7
SIGMA_SPATIAL = 5.0
SIGMA_RANGE = 0.5
SIGMA_AUX = 0.3
LOG_OFFSET = 1e-3  # of the log color: keeps black pixels finite
# The window's net luminance Σw·Y must exceed this share of Σw·|Y|; below it negative
# samples cancel most of the light and the ratio's error is amplified (> 4×).
MIN_NET_LUMA = 0.25
# Of the wide transfer's joint bilateral upsampling: below this summed weight (of 1 for
# a pixel equal to its neighbours) a pixel keeps OIDN's own chromaticity.
UPSAMPLING_MIN_WEIGHT = 1e-3
# Its range σ are the transfer's × 0.25: a binned pixel across an edge has mixed values,
# and only narrow weights reject it (validation views and unseen rooms, docs/decisions.md).
UPSAMPLING_SIGMA_SCALE = 0.25
# What stops the windows besides albedo and normal: OIDN's log color (its three channels,
# the default) or its log luminance alone. Behind dispersive glass OIDN's output keeps
# blotches of chroma noise, which split the color-guided windows (docs/decisions.md).
RANGE_GUIDES = ("color", "luminance")
# What the window does with albedo: "demodulate" averages the light that falls on the
# surfaces, rgb / albedo as a ratio of sums, and puts it back on the pixel's own albedo,
# so that a texture's colors do not bleed into each other; "ignore" averages rgb itself
# (models trained before demodulation). docs/decisions.md, "Chroma transfer: albedo
# demodulated".
ALBEDO_MODES = TRANSFER_ALBEDO
# Below this albedo luminance (delta surfaces, the background) a pixel has no albedo
# to demodulate by and keeps the plain ratio Σw·rgb / Σw·Y.
MIN_DEMODULATION_ALBEDO = 0.02
# Each albedo channel is demodulated by at least this share of the pixel's largest one.
# An albedo AOV leaves out light that does not follow it (specular lobes; a saturated
# paint's sRGB albedo clipped to 0 in a channel its spectrum still reflects): by its
# raw value a 0 channel would stay 0 at the edge of such a surface (unseen rooms lost
# 1.7 dB of the transfer's chroma by it; docs/decisions.md).
DEMODULATION_FLOOR = 0.25
# Output rows per thread at least: a thread's block also weighs the pairs that reach into
# it from the radius rows above (≈ 2 % of its work at 192 rows).
MIN_THREAD_ROWS = 32
# Output rows of one pass of the kernel (ChromaTransfer.rows): its planes and sums (≈ 25
# floats a pixel) stay under glibc's 32 MB mmap ceiling at 1080p, so one pass reuses the
# memory of the one before, where a 384-row band's had been memory touched for the first
# time, at ≈ 1 s per GB on this machine (docs/decisions.md, "The chroma transfer in passes").
PASS_ROWS = 128
# The compiled kernel's widest vector: a plane row holds MAX_LANES − 1 floats beyond its
# right padding, so that a row's last vector reads inside its plane.
MAX_LANES = _transfer.MAX_LANES
# The widest instruction set the kernel may use (0 plain SSE2, 1 AVX2 + FMA, 2 AVX-512): the
# CPU's widest at or below it runs (``_transfer.isa(KERNEL_ISA)`` names it). Every copy
# sums each pixel alike; the plain one rounds without fused multiply-adds (tests compare).
KERNEL_ISA = 2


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
    ``settings``: ``radius``, ``sigma_spatial``, ``sigma_range``, ``sigma_aux``,
    ``negatives`` (one of :data:`specdenoise.features.TRANSFER_NEGATIVES`),
    ``range_guide`` (one of :data:`RANGE_GUIDES`), ``albedo_mode`` (one of :data:`ALBEDO_MODES`).
    Scale-equivariant: k·noisy with k·oidn gives k·out (the range term compares
    log colors, which a scale shifts alike; the offset is relative to the image)."""
    return ChromaTransfer(noisy, oidn, albedo, normal, **settings).rows(0, noisy.shape[0], threads)


class ChromaTransfer:
    """The transfer of one frame, computed for any band of rows (:meth:`rows`), so a
    4K frame needs no whole-frame array of its own. Every pixel's arithmetic is the
    same whatever the bands and threads: the result is bit-identical to one whole-frame
    pass. The one whole-frame quantity, the log offset (a mean), is computed here; the
    per-pixel planes (luminances, log guide, demodulation albedo) per band
    (:meth:`band_planes`)."""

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
        negatives: str = "keep",
        range_guide: str = "color",
        albedo_mode: str = "demodulate",
        cap: float | None = None,
    ):
        if cap is not None and not 0 < cap < math.inf:
            raise ValueError(f"cap={cap!r}; expected a number > 0 (or None)")
        self.cap = None if cap is None else np.float32(cap)
        if albedo_mode not in ALBEDO_MODES:
            raise ValueError(f"albedo_mode={albedo_mode!r}; expected one of {ALBEDO_MODES}")
        if negatives not in TRANSFER_NEGATIVES:
            raise ValueError(f"negatives={negatives!r}; expected one of {TRANSFER_NEGATIVES}")
        if range_guide not in RANGE_GUIDES:
            raise ValueError(f"range_guide={range_guide!r}; expected one of {RANGE_GUIDES}")
        # Clamped per pixel, the noisy color's negative channels (spectral renders have
        # them) bias each window's mean chroma; models trained before this keep "clamp".
        if negatives == "clamp":
            noisy = np.maximum(noisy, 0.0)
        self.noisy, self.oidn, self.albedo, self.normal = noisy, oidn, albedo, normal
        self.radius = int(radius)
        taps = np.arange(-self.radius, self.radius + 1, dtype=np.float64) ** 2
        self.spatial_exponent = ((taps[:, None] + taps[None]) / (2.0 * sigma_spatial**2)).astype(
            np.float32
        )
        # The range planes are divided by σ·√2, so that a tap's exponent is a plain sum of
        # squared differences (one fused multiply-add per channel in the kernel).
        self.aux_scale = np.float32(1.0 / (math.sqrt(2.0) * sigma_aux))
        self.demodulate = albedo_mode == "demodulate"
        self.range_guide = range_guide
        self.range_scale = np.float32(1.0 / (math.sqrt(2.0) * sigma_range))
        # The one whole-frame quantity; the other planes are made per band (rows()), so
        # that a frame's first pass touches one band's worth of new memory, not a
        # frame's (≈ 10 whole-frame arrays took 0.2 s in a fresh process at 1080p).
        self.offset = log_offset(np.maximum(oidn, 0.0).astype(np.float32))

    def band_planes(self, lo: int, hi: int) -> dict[str, np.ndarray]:
        """Rows lo … hi−1 of the per-pixel planes the kernel reads: OIDN's luminance and
        log color (or log luminance), the noisy color (capped, with ``cap``) and its
        luminance, and with demodulation the floored albedo and its luminance."""
        guide = np.maximum(self.oidn[lo:hi], 0.0).astype(np.float32)
        guide_luma = luma_of(guide)
        noisy = self.noisy[lo:hi]
        luma = luma_of(noisy)
        if self.cap is not None:
            noisy, luma = capped_light(noisy, luma, guide_luma, self.cap)
        planes = {"guide_luma": guide_luma, "noisy": noisy, "luma": luma}
        if self.range_guide == "color":
            planes["log_guide"] = np.log(guide + self.offset) * self.range_scale
        else:
            # Log luminance in the kernel's first range plane, zeros in the other two
            # (they add nothing to any tap's exponent): OIDN's chroma stops no window.
            planes["log_guide"] = np.zeros_like(guide)
            planes["log_guide"][..., 0] = (
                np.log(planes["guide_luma"] + self.offset) * self.range_scale
            )
        if self.demodulate:
            positive = np.maximum(np.asarray(self.albedo[lo:hi], np.float32), 0.0)
            planes["demodulation_albedo"] = np.maximum(
                positive,
                np.float32(DEMODULATION_FLOOR) * over_channels(np.maximum, positive)[..., None],
            )
            planes["albedo_luma"] = luma_of(positive)
        return planes

    def rows(self, top: int, bottom: int, threads: int = 1) -> np.ndarray:
        """Rows top … bottom−1 of the transfer, (bottom−top)×W×3 float32, in passes of
        at most ``PASS_ROWS`` rows, each split among ``threads`` (each row is one
        thread's, its bits the same in any split)."""
        out = np.empty((bottom - top, self.noisy.shape[1], 3), np.float32)
        chunks = max(1, int(threads))
        with ThreadPoolExecutor(chunks, "chroma-transfer") as pool:
            for first in range(top, bottom, PASS_ROWS):
                last = min(bottom, first + PASS_ROWS)
                out[first - top : last - top] = self._pass(first, last, chunks, pool)
        return out

    def _pass(self, top: int, bottom: int, threads: int, pool) -> np.ndarray:
        """Rows top … bottom−1, their planes made and summed at once."""
        h, w = self.noisy.shape[:2]
        radius, band_rows = self.radius, bottom - top
        # The band's planes, channel-first and zero-padded by the radius on every side,
        # as _transfer.c reads them: row j of a plane is the image's row top − radius + j.
        stride, plane_rows = w + 2 * radius + MAX_LANES - 1, band_rows + 2 * radius
        lo, hi = max(0, top - radius), min(h, bottom + radius)
        value_planes = _transfer.DEMODULATED_VALUES if self.demodulate else _transfer.PLAIN_VALUES
        guides = np.zeros((_transfer.GUIDES, plane_rows, stride), np.float32)
        values = np.zeros((value_planes, plane_rows, stride), np.float32)
        oidn = np.empty((band_rows, w, 3), np.float32)
        guide_luma = np.empty((band_rows, w), np.float32)
        albedo_luma = np.empty((band_rows if self.demodulate else 0, w), np.float32)
        aux_scale = float(self.aux_scale)

        def planes_of(first: int, last: int) -> None:
            """Image rows first … last−1 of the planes (each pixel's alone: any split of
            the rows gives the same bits), and of the kernel's per-pixel inputs."""
            band = self.band_planes(first, last)

            def pad(planes, *sources):
                plane = 0
                for array, scale, absolute in sources:
                    array = np.ascontiguousarray(array, np.float32)
                    count = 1 if array.ndim == 2 else array.shape[2]
                    _transfer.pad(
                        array, planes[plane : plane + count], last - first, w, count, stride,
                        plane_rows, first - (top - radius), radius, scale, absolute,
                    )  # fmt: skip
                    plane += count

            pad(
                guides,
                (band["log_guide"], 1.0, False),
                (self.albedo[first:last], aux_scale, False),
                (self.normal[first:last], aux_scale, False),
            )
            sources = [
                (band["noisy"], 1.0, False),
                (band["luma"], 1.0, False),
                (band["luma"], 1.0, True),
            ]
            if self.demodulate:
                sources.append((band["demodulation_albedo"], 1.0, False))
            pad(values, *sources)
            # The rows among them that this pass outputs.
            a, b = max(first, top), min(last, bottom)
            if a < b:
                guide_luma[a - top : b - top] = band["guide_luma"][a - first : b - first]
                if self.demodulate:
                    albedo_luma[a - top : b - top] = band["albedo_luma"][a - first : b - first]
                np.maximum(self.oidn[a:b], 0.0, out=oidn[a - top : b - top])

        # Made in blocks of rows on the kernel's threads: on one thread they took ≈ 1/4
        # of a one-thread pass while the other core idled (docs/decisions.md, "The chroma
        # transfer's planes made on its threads").
        in_blocks(planes_of, lo, hi, threads, pool)
        out = np.empty((band_rows, w, 3), np.float32)

        def rows_of(first: int, last: int) -> None:
            _transfer.rows(
                guides, values, self.spatial_exponent, oidn, guide_luma, albedo_luma, out,
                radius, w, stride, band_rows, first, last,
                KERNEL_LUMA_WEIGHTS, MIN_NET_LUMA, MIN_DEMODULATION_ALBEDO,
                KERNEL_ISA,
            )  # fmt: skip

        in_blocks(rows_of, 0, band_rows, threads, pool)  # the kernel releases the GIL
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
        # Binned before the transfer (which clamps negative channels in "clamp" mode): a
        # mean of four pixels has fewer of them, and clamping single pixels biases it.
        self.binned = [bin_2x2(a) for a in (noisy, oidn, albedo, normal)]
        self.settings = settings
        self.chromaticity = None  # of the binned transfer, made by the first rows() call
        self.guide = np.maximum(oidn, 0.0).astype(np.float32)
        self.offset = log_offset(self.guide)
        self.luma = luma_of(self.guide)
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
        luma = luma_of(np.maximum(self.binned[1], 0.0))[..., None]  # OIDN's, binned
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


def capped_light(
    noisy: np.ndarray, luma: np.ndarray, guide_luma: np.ndarray, cap: np.float32
) -> tuple[np.ndarray, np.ndarray]:
    """``noisy`` (and its luminance ``luma``) with each pixel whose luminance exceeds
    ``cap`` × OIDN's there scaled down to it, its hue kept: the window's ratio weighs
    each pixel by its light, so a rare bright path (a caustic, a dispersed spike) would
    otherwise set the hue of its whole window. Scale-equivariant (both luminances scale
    alike); without a pixel above the cap, the arrays themselves."""
    limit = cap * guide_luma
    over = luma > limit
    if not over.any():
        return noisy, luma
    scale = np.divide(limit, luma, out=np.ones_like(luma), where=over)
    return noisy * scale[..., None], luma * scale


def in_blocks(fn, first: int, last: int, threads: int, pool) -> None:
    """``fn(a, b)`` over rows first … last−1 in up to ``threads`` blocks of at least
    ``MIN_THREAD_ROWS`` rows, on ``pool``'s threads (one block: on this one)."""
    blocks = max(1, min(threads, (last - first) // MIN_THREAD_ROWS))
    cuts = [first + (last - first) * i // blocks for i in range(blocks + 1)]
    if blocks == 1:
        fn(first, last)
    else:
        list(pool.map(fn, cuts[:-1], cuts[1:]))


def log_offset(guide: np.ndarray) -> np.float32:
    """The log color's offset: it follows the image's brightness, so that the range
    weights are scale-free."""
    return np.float32(LOG_OFFSET * max(float(guide.mean()), 1e-30))


def luma_of(rgb: np.ndarray) -> np.ndarray:
    """BT.709 luminance of an H×W×3 array, float32, one multiply-add chain per pixel (not
    a matrix product, whose kernels may sum a row differently by its position: a band's
    pixels must get the whole frame's bits)."""
    rgb = np.asarray(rgb, np.float32)
    w0, w1, w2 = LUMA_WEIGHTS
    y = rgb[..., 0] * w0
    y += rgb[..., 1] * w1
    y += rgb[..., 2] * w2
    return y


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
