"""SRd's input and output transforms, in one place (training, export and inference use these).

The network never sees linear HDR values: a pixel can span 1e-8 … 1e6, and an
L1/MS-SSIM loss on linear values would be dominated by the few brightest pixels.

* **color** → ``sign(x) · log1p(|x| · s)`` with ``s = exposure × autoexposure(color)``.
  Spectral renders contain small *negative* RGB values (a single wavelength outside
  the sRGB gamut); clamping them would bias the noisy mean that the network
  averages, so the curve is made odd (signed) instead: it is exactly invertible,
  ≈ linear near 0 and logarithmic (perceptually even) for highlights. The
  autoexposure (:func:`autoexposure`, OIDN's: ``key / geometric mean`` of 16×16
  block luminances) is computed from the noisy color of each image, so the network
  sees the same values whatever the render's absolute brightness:
  ``denoise(k·x) = k·denoise(x)``. ``transform["autoexposure"] = False`` (models
  trained before it) uses the fixed ``exposure`` alone. The inverse clamps to
  ``color_max`` (the project's finite-value bound, :data:`specdenoise.sanitize.MAX_ABS`)
  so that a wild network output cannot overflow to Inf.
* **oidn** (the guide) → OIDN's output of the same noisy color, through the color
  curve with the same ``s``: a model with the ``residual`` head predicts a
  correction to it.
* **chroma_transfer** → :func:`specdenoise.chroma_transfer.chroma_transfer` of the
  noisy color, OIDN's output, albedo and normal (computed here, from those inputs),
  through the color curve with the same ``s``: the candidate that the ``gate`` head
  blends with OIDN's output.
* **chroma_transfer_wide** → :class:`specdenoise.chroma_transfer.WideChromaTransfer`:
  the same transfer over a window twice as wide (computed at half resolution), the
  gate's second candidate in the ``gated_wide`` design.
* **chroma_transfer_narrow** → the same transfer at fixed narrow σ
  (:data:`NARROW_TRANSFER_SIGMAS`, those of the models before ``transfer_sigmas``),
  whatever the model's own, for the chroma detail that the wide window averages away
  (thin-film fringes, metals); the gate's second candidate in the ``gated_narrow`` design.
* **chroma_transfer_luma** → the same transfer with OIDN's log *luminance* as its
  range guide instead of its log color (``range_guide="luminance"``), so that OIDN's
  own chroma noise (blotches behind dispersive glass) stops no window; the gate's
  second candidate in the ``gated_luma`` design.
* **albedo** → clamped to [0, 1] (a spectral albedo AOV is a noisy estimate and
  can leave that range).
* **normal** → ``(n + 1) / 2`` in [0, 1]. Background pixels (n = 0) map to 0.5 in
  every channel, which no unit normal produces (|2·0.5 − 1| = 0 ≠ 1), so the
  network can still tell them apart.
* **depth** → ``z / max z of the image`` in [0, 1], per image, so the network sees the
  same relative depth whatever the scene's units (a log would not be scale-free);
  background (z = 0) is 0.
* **spp_level** → one plane, constant over the image: :func:`spp_level` of the input's
  sample count, ``log2(spp / 64) / 4`` (0 at 64 spp, 1 at 1024), clamped to the sample
  counts the model was trained on (``transform["spp_range"]``). At one brightness a 1024-spp render
  and a 64-spp one look alike to the network; the gate needs to know which it has
  (docs/decisions.md, "The gate told the input's sample count"). Not a file's channel: the
  caller passes the sample count (:class:`NetworkInput`'s ``spp``).

* **the glass mask** (:func:`glass_mask`, not a network input): where a model with a
  glass expert (:mod:`specdenoise.infer`) takes the expert's output instead of its own.

NaN/±Inf in any input are made finite by :func:`specdenoise.sanitize.sanitize`
(the rule every denoiser input follows: 3×3 neighbourhood median, one warning
line that counts them).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from specdenoise.color import RGB_TO_YUV, over_channels
from specdenoise.errors import SpecdenoiseError
from specdenoise.sanitize import MAX_ABS, sanitize

LUMA_WEIGHTS = RGB_TO_YUV[0]

# Channels per feature, in the order they are stacked into the network input.
FEATURE_SIZES = {
    "color": 3,
    "oidn": 3,
    "chroma_transfer": 3,
    "chroma_transfer_wide": 3,
    "chroma_transfer_luma": 3,
    "chroma_transfer_narrow": 3,
    "albedo": 3,
    "normal": 3,
    "depth": 1,
    "spp_level": 1,
}
POSTER_FEATURES = ("color", "albedo", "normal", "depth")
GUIDED_FEATURES = ("color", "oidn", "albedo", "normal", "depth")
GATED_FEATURES = ("color", "oidn", "chroma_transfer", "albedo", "normal", "depth")
GATED_WIDE_FEATURES = (
    "color",
    "oidn",
    "chroma_transfer",
    "chroma_transfer_wide",
    "albedo",
    "normal",
    "depth",
)
GATED_NARROW_FEATURES = (
    "color",
    "oidn",
    "chroma_transfer",
    "chroma_transfer_narrow",
    "albedo",
    "normal",
    "depth",
)
GATED_LUMA_FEATURES = (
    "color",
    "oidn",
    "chroma_transfer",
    "chroma_transfer_luma",
    "albedo",
    "normal",
    "depth",
)
GATED_SPP_FEATURES = (*GATED_FEATURES, "spp_level")
# The gate head's candidates (blended with OIDN's output), in input order.
CANDIDATE_FEATURES = (
    "chroma_transfer",
    "chroma_transfer_wide",
    "chroma_transfer_luma",
    "chroma_transfer_narrow",
)
# Features that are colors: the same curve and scale, and the same R,G,B permutation
# in training augmentation.
COLOR_FEATURES = ("color", "oidn", *CANDIDATE_FEATURES)
# Features computed by network_input from other inputs, and what each needs (spp_level:
# nothing from a file, the sample count alone).
DERIVED_FEATURES = {f: ("color", "oidn", "albedo", "normal") for f in CANDIDATE_FEATURES}
DERIVED_FEATURES["spp_level"] = ()
# Rows of the network input per thread at least (fewer are not worth a thread).
MIN_ROWS_PER_THREAD = 16
# Largest linear magnitude the inverse color curve returns.
COLOR_MAX = MAX_ABS
# What the chroma transfer does with the noisy color's negative channels (spectral
# renders have them): sum them as they are (unbiased), or clamp each pixel at 0 first,
# which biases a window's mean chroma. A model's transform says which; models without
# the key were trained with "clamp".
TRANSFER_NEGATIVES = ("keep", "clamp")


def transfer_negatives(transform: dict) -> str:
    """What a model's chroma transfer does with negative channels (absent: "clamp")."""
    return transform.get("transfer_negatives", "clamp")


# What the chroma transfer does with albedo (:data:`specdenoise.chroma_transfer.ALBEDO_MODES`
# is this tuple; here, so that reading a model's transform loads no compiled kernel).
TRANSFER_ALBEDO = ("demodulate", "ignore")


def transfer_albedo(transform: dict) -> str:
    """Whether a model's chroma transfer demodulates by albedo (absent: "ignore", the
    models trained before it)."""
    return transform.get("transfer_albedo", "ignore")


# The chroma transfer's σ (keyword arguments of specdenoise.chroma_transfer.ChromaTransfer:
# spatial px, OIDN's log color, albedo and normal). A model's transform may set any of them;
# those it does not set (all, for the models before the key) are the transfer's defaults.
TRANSFER_SIGMAS = ("sigma_spatial", "sigma_range", "sigma_aux")


# The chroma_transfer_narrow candidate's σ: the transfer's own defaults (5 px, 0.5, 0.3),
# here so that reading a model loads no compiled kernel (test_features checks they agree).
NARROW_TRANSFER_SIGMAS = {"sigma_spatial": 5.0, "sigma_range": 0.5, "sigma_aux": 0.3}


def transfer_sigmas(transform: dict) -> dict[str, float]:
    """The σ a model's chroma transfer was trained with, beyond the transfer's defaults."""
    return {k: float(v) for k, v in transform.get("transfer_sigmas", {}).items()}


# The chroma transfer's window radius (px) that a model's transform may set; absent (the
# models before the key) is the transfer's own default, 7. Here, kernel-free.
MAX_TRANSFER_RADIUS = 16


def transfer_window(transform: dict) -> dict[str, float | int]:
    """The keyword arguments of a model's chroma transfer window: its σ, its radius and
    its light cap (:class:`specdenoise.chroma_transfer.ChromaTransfer`), those it sets."""
    window = transfer_sigmas(transform)
    if "transfer_radius" in transform:
        window["radius"] = int(transform["transfer_radius"])
    if transform.get("transfer_cap") is not None:
        window["cap"] = float(transform["transfer_cap"])
    return window


# spp_level: the sample count that is level 0 (the default run's input) and the octaves
# that make level 1 (1024 spp); the range a model clamps to is its transform's spp_range.
SPP_LEVEL_REFERENCE = 64
SPP_LEVEL_OCTAVES = 4


def spp_level(spp: float, spp_range) -> float:
    """``log2(spp / 64) / 4`` with ``spp`` clamped to ``spp_range`` (min, max): inputs
    outside what a model was trained on are given the nearest trained level."""
    low, high = (float(v) for v in spp_range)
    if not (math.isfinite(spp) and spp > 0):
        raise SpecdenoiseError(f"sample count {spp!r}: expected a positive number")
    return math.log2(min(max(float(spp), low), high) / SPP_LEVEL_REFERENCE) / SPP_LEVEL_OCTAVES


DEFAULT_TRANSFORM = {
    "color": "signed_log1p",
    "exposure": 1.0,
    "autoexposure": True,
    "key": 0.18,
    "color_max": COLOR_MAX,
    "transfer_negatives": "keep",
    # Textures keep their colors (docs/decisions.md, "Chroma transfer: albedo demodulated").
    "transfer_albedo": "demodulate",
}
# OIDN's autoexposure: block size and the luminance below which a block is ignored.
AUTOEXPOSURE_BLOCK = 16
AUTOEXPOSURE_EPSILON = 1e-8
# Pixels of one band of autoexposure(): its float64 planes stay within a few MB.
AUTOEXPOSURE_BAND_PIXELS = 2**17


def check_features(features) -> tuple[str, ...]:
    """Validate a feature list: known names, no repeats, color first (the kpcn head filters it)."""
    features = tuple(features)
    unknown = [f for f in features if f not in FEATURE_SIZES]
    if unknown:
        raise SpecdenoiseError(f"unknown feature(s) {unknown}; known: {list(FEATURE_SIZES)}")
    if len(set(features)) != len(features):
        raise SpecdenoiseError(f"feature list {list(features)} repeats a feature")
    if not features or features[0] != "color":
        raise SpecdenoiseError(f"feature list {list(features)} must start with 'color'")
    return features


def source_features(features) -> tuple[str, ...]:
    """The inputs a caller provides for ``features``: derived ones replaced by what they need."""
    needed = []
    for f in features:
        needed += DERIVED_FEATURES.get(f, (f,))
    return tuple(dict.fromkeys(needed))


def has_chroma_transfer(features) -> bool:
    """Whether these features hold a chroma transfer (what ``transfer_cap`` applies to)."""
    return any(f in CANDIDATE_FEATURES for f in features)


def input_channels(features) -> int:
    return sum(FEATURE_SIZES[f] for f in check_features(features))


def channel_offset(features, feature: str) -> int:
    """Index of ``feature``'s first channel in the stacked network input."""
    features = check_features(features)
    if feature not in features:
        raise SpecdenoiseError(f"feature list {list(features)} has no {feature!r}")
    return sum(FEATURE_SIZES[f] for f in features[: features.index(feature)])


def block_luminances(rgb: np.ndarray) -> np.ndarray:
    """The mean luminance of each 16×16-pixel block (edge blocks partial), float64;
    non-finite pixels count as black.

    Computed in bands of whole blocks of rows: the float64 luminance of a whole 1080p
    frame (16 MB, and 50 MB of float64 color) was memory touched for the first time on
    every call, 0.07–0.13 s of a 0.02-s computation; each block's sums are the same."""
    rgb = np.asarray(rgb)
    h, w = rgb.shape[:2]
    cols = np.arange(0, w, AUTOEXPOSURE_BLOCK)
    band = AUTOEXPOSURE_BLOCK * max(1, AUTOEXPOSURE_BAND_PIXELS // (AUTOEXPOSURE_BLOCK * w))
    sums = []
    for top in range(0, h, band):
        # A pixel of +inf and −inf gives NaN here, counted as black on the next line.
        with np.errstate(invalid="ignore", over="ignore"):
            y = np.asarray(rgb[top : top + band], dtype=np.float64) @ LUMA_WEIGHTS
        y = np.where(np.isfinite(y), np.maximum(y, 0.0), 0.0)
        rows = np.arange(0, y.shape[0], AUTOEXPOSURE_BLOCK)
        sums.append(np.add.reduceat(np.add.reduceat(y, rows, axis=0), cols, axis=1))
    rows = np.arange(0, h, AUTOEXPOSURE_BLOCK)
    counts = np.outer(np.diff(np.append(rows, h)), np.diff(np.append(cols, w)))
    return np.concatenate(sums) / counts


def autoexposure(rgb: np.ndarray, key: float = 0.18) -> float:
    """OIDN's automatic exposure: ``key`` over the geometric mean of the mean
    luminances of 16×16-pixel blocks (:func:`block_luminances`), ignoring blocks darker
    than 1e-8; 1 for an image with no such block. Scaling the image by k scales
    the result by 1/k (exactly, up to rounding) while no block crosses 1e-8
    (:func:`brightness_normalization` keeps it so for any brightness)."""
    blocks = block_luminances(rgb)
    lit = blocks[blocks > AUTOEXPOSURE_EPSILON]
    if lit.size == 0:
        return 1.0
    return float(key / np.exp(np.mean(np.log(lit))))


def brightness_normalization(rgb: np.ndarray) -> float:
    """A power of two g ≥ 1 for the denoisers to work on g·rgb and scale back by 1/g
    (both exact), or 1. The autoexposure's floor is absolute (blocks darker than 1e-8
    are ignored, by OIDN's too), so a render of small values lost its dark blocks, or
    all of them (at mean luminance 2e-9 `oidn` and `final` were wrong by up to 3.4 on a
    0–1 display scale). g lifts the brightest block into [1, 2), where the floor sits
    at 1e-8 of it; never down (the floor would then drop dark blocks it keeps now: a
    bright render's shadows at 1e-7 came out 5× too bright), and never so far that a
    channel passes the inputs' bound, 1e30. g = 1 where the floor would keep the same
    blocks (every render of the default run), so those results stay bit for bit."""
    blocks = block_luminances(rgb)
    brightest = float(blocks.max()) if blocks.size else 0.0
    if not 0.0 < brightest < 1.0:
        return 1.0
    exponent = -math.floor(math.log2(brightest))  # ≥ 1
    if not np.any(
        (blocks > AUTOEXPOSURE_EPSILON * 2.0**-exponent) & (blocks <= AUTOEXPOSURE_EPSILON)
    ):
        return 1.0
    # A channel's magnitude can exceed the brightest block's luminance (luminance is
    # clamped at 0, and a block averages): it bounds g too.
    finite = np.isfinite(rgb)
    largest = float(np.max(np.abs(rgb), initial=0.0, where=finite))
    if largest > 0.0:
        exponent = min(exponent, math.floor(math.log2(MAX_ABS / largest)))
    # At most 2¹²⁶, which float32 holds.
    return 2.0 ** min(exponent, 126) if exponent >= 1 else 1.0


def scale_free_autoexposure(rgb: np.ndarray, key: float = 0.18) -> float:
    """:func:`autoexposure` of ``rgb`` as the denoisers see it: at the brightness
    :func:`brightness_normalization` gives it, scaled back."""
    gain = brightness_normalization(rgb)
    if gain == 1.0:
        return autoexposure(rgb, key)
    return autoexposure(np.asarray(rgb, np.float32) * np.float32(gain), key) * gain


def input_scale(rgb: np.ndarray, transform: dict = DEFAULT_TRANSFORM) -> float:
    """The multiplier ``s`` of the color curve for this noisy color image."""
    scale = float(transform["exposure"])
    if transform.get("autoexposure", False):
        scale *= autoexposure(rgb, transform.get("key", DEFAULT_TRANSFORM["key"]))
    return scale


# float32 throughout (log1p/expm1 are accurate to about one ulp): a 4K frame's
# transforms then cost no more memory than the frame itself.
def color_forward(rgb: np.ndarray, scale: float = 1.0) -> np.ndarray:
    x = np.asarray(rgb, dtype=np.float32) * np.float32(scale)
    return np.copysign(np.log1p(np.abs(x)), x)


def color_inverse(y: np.ndarray, scale: float = 1.0, color_max: float = COLOR_MAX) -> np.ndarray:
    limit = np.float32(np.log1p(np.float64(color_max) * scale))
    y = np.clip(np.asarray(y, dtype=np.float32), -limit, limit)
    return np.copysign(np.expm1(np.abs(y)), y) / np.float32(scale)


def albedo_forward(albedo: np.ndarray) -> np.ndarray:
    return np.clip(albedo, 0.0, 1.0).astype(np.float32)


def normal_forward(normal: np.ndarray) -> np.ndarray:
    return ((np.clip(normal, -1.0, 1.0) + 1.0) * 0.5).astype(np.float32)


def depth_forward(depth: np.ndarray, top: float | None = None) -> np.ndarray:
    """``top``: the image's largest depth, when ``depth`` holds only some of its rows."""
    z = np.maximum(np.asarray(depth, dtype=np.float64), 0.0)
    top = z.max(initial=0.0) if top is None else top
    return (z / top if top > 0 else z).astype(np.float32)


def check_shapes(inputs: dict[str, np.ndarray], features) -> tuple[int, int]:
    """(H, W) shared by all features; a missing feature or a wrong shape is a clear error."""
    missing = [f for f in features if f not in inputs]
    if missing:
        raise SpecdenoiseError(
            f"missing input feature(s) {missing}; this model needs {list(features)}"
        )
    shape = None
    for f in features:
        a = np.asarray(inputs[f])
        expected_c = FEATURE_SIZES[f]
        if a.ndim == 2 and expected_c == 1:
            a = a[..., None]
        if a.ndim != 3 or a.shape[-1] != expected_c or a.shape[0] < 1 or a.shape[1] < 1:
            raise SpecdenoiseError(
                f"feature {f!r}: expected an H×W×{expected_c} image, got shape {np.shape(inputs[f])}"
            )
        if shape is not None and a.shape[:2] != shape:
            raise SpecdenoiseError(
                f"feature {f!r} is {a.shape[:2]}, but {features[0]!r} is {shape}"
            )
        shape = a.shape[:2]
    return shape


def network_input(
    inputs: dict[str, np.ndarray],
    features,
    transform: dict = DEFAULT_TRANSFORM,
    threads: int = 1,
    spp: float | None = None,
) -> tuple[np.ndarray, float]:
    """Sanitize, transform and stack the features into one H×W×C float32 array;
    also returns the color curve's scale, which the output's inverse needs.
    ``threads``: of the derived features' numpy code (bit-identical for any count);
    ``spp``: the input's sample count (:class:`NetworkInput`)."""
    frame = NetworkInput(inputs, features, transform, threads, spp)
    return np.ascontiguousarray(frame.rows(0, frame.height)), frame.scale


class NetworkInput:
    """One frame's network input, made for any band of rows (:meth:`rows`): a 4K
    frame then never holds its whole C-channel input. The image-wide quantities (the
    color curve's scale, the largest depth, the chroma transfer's planes) come from
    the whole frame first, and every pixel's arithmetic is the same whatever the
    bands, so the rows are bit-identical to one whole-frame pass.

    ``spp``: the noisy color's sample count, for a model with the ``spp_level`` feature;
    None is the sample count the model was trained at (``transform["spp_default"]``)."""

    def __init__(
        self,
        inputs,
        features,
        transform: dict = DEFAULT_TRANSFORM,
        threads: int = 1,
        spp: float | None = None,
    ):
        sources = source_features(features)
        self.height, self.width = check_shapes(inputs, sources)
        self.features, self.threads = tuple(features), threads
        self.finite = {}
        for f in sources:
            a = sanitize(inputs[f], f"SRd input {f}")[0]
            self.finite[f] = a[..., None] if a.ndim == 2 else a
        self.scale = input_scale(self.finite["color"], transform)
        self.spp_level = None
        if "spp_level" in self.features:
            spp = transform["spp_default"] if spp is None else spp
            self.spp_level = spp_level(spp, transform["spp_range"])
        self.depth_top = None
        if "depth" in self.features:
            self.depth_top = float(np.maximum(self.finite["depth"], 0.0).max(initial=0.0))
        self.transfers = {}
        if has_chroma_transfer(self.features):
            from specdenoise import chroma_transfer
            from specdenoise.chroma_transfer import ChromaTransfer, WideChromaTransfer

            kinds = {
                "chroma_transfer": (ChromaTransfer, {}),
                "chroma_transfer_wide": (WideChromaTransfer, {}),
                "chroma_transfer_luma": (ChromaTransfer, {"range_guide": "luminance"}),
                "chroma_transfer_narrow": (
                    ChromaTransfer,
                    {**NARROW_TRANSFER_SIGMAS, "radius": chroma_transfer.RADIUS},
                ),
            }
            for f in CANDIDATE_FEATURES:
                if f in self.features:
                    kind, settings = kinds[f]
                    sources = (self.finite[s] for s in DERIVED_FEATURES[f])
                    self.transfers[f] = kind(
                        *sources,
                        negatives=transfer_negatives(transform),
                        albedo_mode=transfer_albedo(transform),
                        **(transfer_window(transform) | settings),
                    )

    def rows(self, top: int, bottom: int, out: np.ndarray | None = None) -> np.ndarray:
        """Rows top … bottom−1, (bottom−top)×W×C float32: an H×W×C view of channel-first
        memory, so that a tile of it becomes onnxruntime's N×C×H×W input by copying rows
        (a channel-last concatenation and its transpose cost ≈ 5× as much). The
        transforms run on ``threads`` chunks of rows at once (numpy's ufuncs release
        the GIL; each value is computed alike in any chunk). ``out``: C×(≥ rows)×W
        float32 memory to write them into (and return a view of), for a caller that
        consumes one band before it asks for the next."""
        bottom = min(bottom, self.height)
        shape = (input_channels(self.features), bottom - top, self.width)
        if out is None:
            planes = np.empty(shape, np.float32)
        else:
            planes = out[:, : bottom - top]
            if planes.shape != shape or planes.dtype != np.float32:
                raise ValueError(f"rows: out holds {out.shape} {out.dtype}, need {shape} float32")
        sources = {
            f: self.transfers[f].rows(top, bottom, self.threads)
            if f in self.transfers
            else self.finite[f][top:bottom]
            for f in self.features
            if f != "spp_level"
        }

        def transform_rows(first_row: int, last_row: int) -> None:
            first = 0
            for f in self.features:
                if f == "spp_level":
                    planes[first, first_row:last_row] = np.float32(self.spp_level)
                    first += 1
                    continue
                a = sources[f][first_row:last_row]
                if f in COLOR_FEATURES:
                    part = color_forward(a, self.scale)
                elif f == "depth":
                    part = depth_forward(a, self.depth_top)
                elif f == "albedo":
                    part = albedo_forward(a)
                else:
                    part = normal_forward(a)
                planes[first : first + part.shape[-1], first_row:last_row] = np.moveaxis(
                    part, -1, 0
                )
                first += part.shape[-1]

        chunks = min(max(1, int(self.threads)), max(1, (bottom - top) // MIN_ROWS_PER_THREAD))
        cuts = [(bottom - top) * i // chunks for i in range(chunks + 1)]
        if chunks == 1:
            transform_rows(0, bottom - top)
        else:
            with ThreadPoolExecutor(chunks, "srd-input") as pool:
                list(pool.map(transform_rows, cuts[:-1], cuts[1:]))
        return planes.transpose(1, 2, 0)


# The glass mask (docs/decisions.md, "A glass expert confined to glass pixels" and "The
# glass mask's width"): the neighbourhood in which out-of-gamut light is looked for, and
# the dilation of the mask (32 px: the light that glass disperses onto its surroundings
# is the expert's too; measured better than 2 px on unseen glass rooms, equal elsewhere).
GLASS_MASK_RADIUS = 2  # a 5×5 window
GLASS_MASK_DILATION = 32


def window_count(mask: np.ndarray, radius: int) -> np.ndarray:
    """How many pixels of a 2-D bool array are set in each pixel's (2·radius + 1)²
    window (outside the image: none). A summed-area table in int32: exact, and 4 bytes
    a pixel, so a 4K frame's mask stays small (no scipy import on the inference path)."""
    padded = np.pad(np.asarray(mask, dtype=np.int32), radius + 1)[:-1, :-1]
    table = padded.cumsum(0, dtype=np.int32).cumsum(1, dtype=np.int32)
    d = 2 * radius + 1
    return table[d:, d:] - table[:-d, d:] - table[d:, :-d] + table[:-d, :-d]


def glass_mask(color: np.ndarray, albedo: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """H×W bool: pixels seen through or near dispersive glass, from inputs every SRd
    model has.

    A pixel is in it when its first hit is a delta surface (albedo 0 with a normal:
    glass, mirrors, smooth metals, soap films) and its 5×5 neighbourhood in the noisy
    render holds out-of-gamut (negative) light, the signature of single-wavelength
    samples that dispersion leaves (smooth metals reflect full spectra; a line lamp's
    negative light falls on surfaces with an albedo); then dilated by
    ``GLASS_MASK_DILATION`` px, so that the glass's edges (mixed albedo) and the colored
    light it throws around it belong to it. Scale-free: ``color`` only enters through
    the sign of its channels. Inputs must be finite (sanitized)."""
    delta = over_channels(np.logical_and, albedo <= 0.0) & over_channels(
        np.logical_or, normal != 0.0
    )
    if not delta.any():  # most frames: their window counts cost ≈ 5 % of SRd
        return delta
    negative = over_channels(np.logical_or, color < 0.0)
    seen = delta & (window_count(negative, GLASS_MASK_RADIUS) > 0)
    if not seen.any():
        return seen
    return window_count(seen, GLASS_MASK_DILATION) > 0
