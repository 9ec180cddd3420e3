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
The 225-tap window is one compiled numba kernel, cached beside this file, that weighs
each pair of pixels once (the weight is symmetric) and adds it to both (docs/decisions.md,
"Chroma transfer: a compiled kernel" and "each pair of pixels weighed once").
"""

from __future__ import annotations

import contextlib
import math
import sys

import llvmlite.ir
import numba
import numba.extending
import numpy as np

from specdenoise.color import RGB_TO_YUV, over_channels
from specdenoise.features import TRANSFER_ALBEDO, TRANSFER_NEGATIVES

LUMA_WEIGHTS = RGB_TO_YUV[0].astype(np.float32)
# Chosen on validation views (docs/decisions.md): radius 7 px, σ 5 px, OIDN log-color σ 0.5,
# albedo/normal σ 0.3.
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


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernel, on a 2×2 frame."""
    ones = np.ones((2, 2, 3), np.float32)
    with _without_scipy_linalg():
        chroma_transfer(ones, ones, ones, ones)


@contextlib.contextmanager
def _without_scipy_linalg():
    """Numba's first compile or cache load imports ``numba.np.arraymath``, which
    imports ``scipy.linalg`` only to find out whether np.linalg can be compiled (0.16 s
    of a 0.8-s small-image ``specdenoise denoise``); no kernel here uses it. Inside, the
    import fails fast (numba then leaves np.linalg out); afterwards it works again."""
    if "scipy.linalg" in sys.modules:
        yield
        return
    sys.modules["scipy.linalg"] = None  # the import system's "not importable" mark
    try:
        yield
    finally:
        if sys.modules.get("scipy.linalg", 0) is None:
            del sys.modules["scipy.linalg"]


class ChromaTransfer:
    """The transfer of one frame, computed for any band of rows (:meth:`rows`), so a
    4K frame needs the whole-frame arrays of only a few planes. Every pixel's
    arithmetic is the same whatever the bands and threads: the result is bit-identical
    to one whole-frame pass. The planes whose values come from reductions or matrix
    products (log offset, luminances, log guide) are computed once here, on the whole
    frame."""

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
    ):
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
        if self.demodulate:
            positive = np.maximum(np.asarray(albedo, np.float32), 0.0)
            self.demodulation_albedo = np.maximum(
                positive,
                np.float32(DEMODULATION_FLOOR) * over_channels(np.maximum, positive)[..., None],
            )
            self.albedo_luma = positive @ LUMA_WEIGHTS
        guide = np.maximum(oidn, 0.0).astype(np.float32)
        # The log offset follows the image's brightness, so the weights are scale-free.
        offset = np.float32(LOG_OFFSET * max(float(guide.mean()), 1e-30))
        self.guide_luma = guide @ LUMA_WEIGHTS
        range_scale = np.float32(1.0 / (math.sqrt(2.0) * sigma_range))
        if range_guide == "color":
            self.log_guide = np.log(guide + offset) * range_scale
        else:
            # Log luminance in the kernel's first range plane, zeros in the other two
            # (they add nothing to any tap's exponent): OIDN's chroma stops no window.
            self.log_guide = np.zeros_like(guide)
            self.log_guide[..., 0] = np.log(self.guide_luma + offset) * range_scale
        del guide
        self.luma = np.asarray(noisy, np.float32) @ LUMA_WEIGHTS

    def rows(self, top: int, bottom: int, threads: int = 1) -> np.ndarray:
        """Rows top … bottom−1 of the transfer, (bottom−top)×W×3 float32, rows split
        among ``threads`` (numba's; each row is one thread's, in one fixed order)."""
        h = self.noisy.shape[0]
        lo, hi = max(0, top - self.radius), min(h, bottom + self.radius)

        def planes(*arrays):
            # Channel-first planes of the band and its halo: every tap of the kernel is
            # then a pass over contiguous rows.
            bands = [np.asarray(x[lo:hi], np.float32) for x in arrays]
            out = np.empty((sum(b.shape[2] for b in bands), hi - lo, bands[0].shape[1]), np.float32)
            first = 0
            for band in bands:
                _channel_first(np.ascontiguousarray(band), out[first : first + band.shape[2]])
                first += band.shape[2]
            return out

        out = np.empty((bottom - top, self.noisy.shape[1], 3), np.float32)
        aux = planes(self.albedo, self.normal)
        aux *= self.aux_scale
        threads = max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS))
        numba.set_num_threads(threads)
        blocks = max(1, min(threads, (bottom - top) // MIN_BLOCK_ROWS))
        if self.demodulate:
            demodulation = planes(self.demodulation_albedo)
            albedo_luma = np.ascontiguousarray(self.albedo_luma[top:bottom])
        else:
            demodulation = np.zeros((3, 0, 0), np.float32)
            albedo_luma = np.zeros((0, 0), np.float32)
        _transfer_kernel(
            planes(self.noisy),
            np.ascontiguousarray(self.luma[lo:hi]),
            planes(self.log_guide),
            aux,
            np.maximum(self.oidn[top:bottom], 0.0).astype(np.float32),
            np.ascontiguousarray(self.guide_luma[top:bottom]),
            top - lo,
            self.spatial_exponent,
            blocks,
            self.demodulate,
            demodulation,
            albedo_luma,
            out,
        )
        return out


@numba.njit(parallel=True, cache=True, nogil=True, boundscheck=False)
def _channel_first(image, out):
    """H×W×C ``image`` into C×H×W ``out``, rows in parallel (numpy's transposed copy is
    one thread and cost half as much as the transfer itself)."""
    for y in numba.prange(image.shape[0]):
        for c in range(image.shape[2]):
            for x in range(image.shape[1]):
                out[c, y, x] = image[y, x, c]


@numba.extending.intrinsic
def _float32_from_bits(typingctx, bits):
    """The float32 whose IEEE bits are the int32 ``bits`` (a bitcast: vectorizes)."""

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvmlite.ir.FloatType())

    return numba.types.float32(numba.types.int32), codegen


_LOG2E = np.float32(1.0 / np.log(2.0))
_LN2 = np.float32(np.log(2.0))
# exp(x) on |x| ≤ ln2 / 2: Taylor to x⁶, relative error < 2e-7 (float32's own ≈ 6e-8).
_EXP_TAYLOR = tuple(np.float32(1.0 / math.factorial(k)) for k in range(7))


@numba.njit(inline="always")
def _exp_negative(z):
    """exp(−z) for float32 z ≥ 0, as z·log2(e) = n + f: 2⁻ⁿ from the exponent bits, e^(−f·ln2)
    from a polynomial. Unlike libm's expf it vectorizes, which makes the kernel ≈ 2× faster;
    z is clamped at 87 (e⁻⁸⁷ ≈ 1.6e-38, float32's smallest normal)."""
    t = min(z, np.float32(87.0)) * _LOG2E
    n = np.int32(t + np.float32(0.5))
    f = (t - np.float32(n)) * -_LN2
    c0, c1, c2, c3, c4, c5, c6 = _EXP_TAYLOR
    p = ((((((c6 * f + c5) * f + c4) * f + c3) * f + c2) * f + c1) * f) + c0
    return p * _float32_from_bits((np.int32(127) - n) << np.int32(23))


@numba.njit(inline="always")
def _pair_weight(s, i, h0, h1, h2, b0, b1, b2, b3, b4, b5, v0, v1, v2, c0, c1, c2, c3, c4, c5):
    """exp(−s − Σ (v − h)² − Σ (c − b)²) at index i of one pixel's 3 log-guide and 6 aux
    slices (h, b) and its partner's (v, c). The nine channels are written out: a loop
    over one 9-channel plane does not vectorize in numba (6× slower)."""
    z = s
    d = v0[i] - h0[i]
    z += d * d
    d = v1[i] - h1[i]
    z += d * d
    d = v2[i] - h2[i]
    z += d * d
    d = c0[i] - b0[i]
    z += d * d
    d = c1[i] - b1[i]
    z += d * d
    d = c2[i] - b2[i]
    z += d * d
    d = c3[i] - b3[i]
    z += d * d
    d = c4[i] - b4[i]
    z += d * d
    d = c5[i] - b5[i]
    z += d * d
    return _exp_negative(z)


@numba.njit(inline="always")
def _add_weighted(red, green, blue, luma_sum, absolute_sum, weight, r, g, b, luma):
    """The transfer's sums over a row slice: Σ w·rgb, Σ w·Y, Σ w·|Y|."""
    for i in range(len(weight)):
        wt = weight[i]
        red[i] += wt * r[i]
        green[i] += wt * g[i]
        blue[i] += wt * b[i]
        luma_sum[i] += wt * luma[i]
        absolute_sum[i] += wt * abs(luma[i])


@numba.njit(inline="always")
def _add_albedo(red, green, blue, weight, r, g, b):
    """Demodulation's sums over a row slice: Σ w·albedo."""
    for i in range(len(weight)):
        wt = weight[i]
        red[i] += wt * r[i]
        green[i] += wt * g[i]
        blue[i] += wt * b[i]


# Rows per block of the symmetric kernel at least: a block recomputes the pairs that
# reach into it from the rows above (radius·(radius+1)/2 row pairs), ≈ 2 % at 192 rows.
MIN_BLOCK_ROWS = 32


# "contract" lets LLVM fuse a·b + c into one multiply-add; nothing is reordered, so a
# pixel's result still does not depend on its band or thread.
@numba.njit(parallel=True, cache=True, nogil=True, boundscheck=False, fastmath={"contract"})
def _transfer_kernel(
    color, luma, log_guide, aux, guide, guide_luma, first, spatial, blocks, demodulate,
    demodulation, albedo_luma, out,
):  # fmt: skip
    """Rows first … first+len(out)−1 of the band planes (channel-first, with their halo;
    taps beyond them are beyond the image and count nothing) into ``out``, in ``blocks``
    of rows (one thread each). The range planes (3 log-guide, 6 aux) come scaled so that
    a tap's weight is exp(−spatial − Σ_c (plane_c(p) − plane_c(q))²).

    That weight is symmetric in p and q, so each pair of pixels is weighed once: a
    block walks its rows (and the ``radius`` rows above it) top to bottom, pairs each
    row with itself and the ``radius`` rows below, and adds the pair's weight to both
    pixels' sums where they lie in the block (≈ 0.6× the time of weighing every tap
    of every pixel). Every pixel receives its taps in one fixed order (from the rows
    above it, farthest first, then its own row and those below), whatever the blocks
    and bands: the bits do not depend on them.

    With ``demodulate`` the band planes ``demodulation`` (the albedo demodulated by) are
    summed alike, Σw·a, and a pixel whose albedo luminance (``albedo_luma``, of the
    output rows) exceeds MIN_DEMODULATION_ALBEDO gets a(p)·(Σw·rgb / Σw·a) (the light on
    the window's surfaces, on its own albedo), scaled to OIDN's luminance."""
    h, w = luma.shape
    radius = spatial.shape[0] // 2
    rows = out.shape[0]
    block = -(-rows // blocks)
    for b in numba.prange(blocks):
        top, bottom = first + b * block, first + min(rows, (b + 1) * block)
        if top >= bottom:
            continue
        numerator = np.zeros((3, bottom - top, w), np.float32)
        denominator = np.zeros((bottom - top, w), np.float32)
        absolute = np.zeros((bottom - top, w), np.float32)
        albedo = np.zeros((3, bottom - top if demodulate else 0, w), np.float32)
        weights = np.empty(w, np.float32)
        ones = np.ones(w, np.float32)
        for y in range(max(0, top - radius), bottom):
            g0, g1, g2 = log_guide[0, y], log_guide[1, y], log_guide[2, y]
            a0, a1, a2 = aux[0, y], aux[1, y], aux[2, y]
            a3, a4, a5 = aux[3, y], aux[4, y], aux[5, y]
            if demodulate:
                d0, d1, d2 = demodulation[0, y], demodulation[1, y], demodulation[2, y]
            own = y >= top
            if own:  # the pixel's own tap, of weight exp(−0) = 1
                k = y - top
                _add_weighted(
                    numerator[0, k], numerator[1, k], numerator[2, k], denominator[k],
                    absolute[k], ones, color[0, y], color[1, y], color[2, y], luma[y],
                )  # fmt: skip
                if demodulate:
                    _add_albedo(albedo[0, k], albedo[1, k], albedo[2, k], ones, d0, d1, d2)
            for ty in range(radius + 1):
                yy = y + ty
                if yy >= h:
                    break
                other = top <= yy < bottom
                if not (own or other):
                    continue
                t0, t1, t2 = log_guide[0, yy], log_guide[1, yy], log_guide[2, yy]
                u0, u1, u2 = aux[0, yy], aux[1, yy], aux[2, yy]
                u3, u4, u5 = aux[3, yy], aux[4, yy], aux[5, yy]
                if demodulate:
                    e0, e1, e2 = demodulation[0, yy], demodulation[1, yy], demodulation[2, yy]
                # Row pairs (y, yy): every dx; a row with itself: dx > 0 (each pair once).
                for dx in range(1 if ty == 0 else -radius, radius + 1):
                    # Pixel x of row y and pixel x + dx of row yy, over slices that start
                    # at 0 (numba's index wraparound then folds away and the loops vectorize).
                    x0, x1 = max(0, -dx), min(w, w - dx)
                    if x1 <= x0:
                        continue
                    here, there = slice(x0, x1), slice(x0 + dx, x1 + dx)
                    s = spatial[ty + radius, dx + radius]
                    h0, h1, h2 = g0[here], g1[here], g2[here]
                    b0, b1, bb2 = a0[here], a1[here], a2[here]
                    b3, b4, b5 = a3[here], a4[here], a5[here]
                    v0, v1, v2 = t0[there], t1[there], t2[there]
                    c0, c1, c2 = u0[there], u1[there], u2[there]
                    c3, c4, c5 = u3[there], u4[there], u5[there]
                    pair = weights[: x1 - x0]
                    for i in range(x1 - x0):
                        pair[i] = _pair_weight(
                            s, i, h0, h1, h2, b0, b1, bb2, b3, b4, b5,
                            v0, v1, v2, c0, c1, c2, c3, c4, c5,
                        )  # fmt: skip
                    if own:  # row y's pixels x, from row yy's pixels x + dx
                        k = y - top
                        _add_weighted(
                            numerator[0, k, here], numerator[1, k, here], numerator[2, k, here],
                            denominator[k, here], absolute[k, here], pair,
                            color[0, yy, there], color[1, yy, there], color[2, yy, there],
                            luma[yy, there],
                        )  # fmt: skip
                        if demodulate:
                            _add_albedo(
                                albedo[0, k, here], albedo[1, k, here], albedo[2, k, here],
                                pair, e0[there], e1[there], e2[there],
                            )  # fmt: skip
                    if other:  # and the other way round
                        k = yy - top
                        _add_weighted(
                            numerator[0, k, there], numerator[1, k, there], numerator[2, k, there],
                            denominator[k, there], absolute[k, there], pair,
                            color[0, y, here], color[1, y, here], color[2, y, here], luma[y, here],
                        )  # fmt: skip
                        if demodulate:
                            _add_albedo(
                                albedo[0, k, there], albedo[1, k, there], albedo[2, k, there],
                                pair, d0[here], d1[here], d2[here],
                            )  # fmt: skip
        for k in range(bottom - top):
            row = top - first + k
            for x in range(w):
                # Where the window holds no light, or so much negative light that the
                # ratio is unreliable, keep OIDN's color.
                if denominator[k, x] > MIN_NET_LUMA * absolute[k, x]:
                    q = guide_luma[row, x] / denominator[k, x]
                    for c in range(3):
                        out[row, x, c] = numerator[c, k, x] * q
                    if demodulate and albedo_luma[row, x] > MIN_DEMODULATION_ALBEDO:
                        _demodulated(
                            numerator[:, k, x], albedo[:, k, x], demodulation[:, top + k, x],
                            guide_luma[row, x], out[row, x],
                        )  # fmt: skip
                else:
                    for c in range(3):
                        out[row, x, c] = guide[row, x, c]


@numba.njit(inline="always")
def _demodulated(numerator, albedo_sum, albedo, luma, out):
    """One pixel's demodulated transfer into ``out``: m_c = a_c·Σw·rgb_c / Σw·a_c, scaled
    to OIDN's luminance. Σw·a_c ≥ a_c > 0 (the pixel's own tap, the floor), so m_c is
    bounded by |Σw·rgb_c|."""
    m0 = albedo[0] * numerator[0] / albedo_sum[0]
    m1 = albedo[1] * numerator[1] / albedo_sum[1]
    m2 = albedo[2] * numerator[2] / albedo_sum[2]
    norm = LUMA_WEIGHTS[0] * m0 + LUMA_WEIGHTS[1] * m1 + LUMA_WEIGHTS[2] * m2
    if norm > 0:
        q = luma / norm
        out[0], out[1], out[2] = m0 * q, m1 * q, m2 * q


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
