"""SRd's input and output transforms, in one place (training, export and inference use these).

The network never sees linear HDR values: a pixel can span 1e-8 … 1e6, and an
L1/MS-SSIM loss on linear values would be dominated by the few brightest pixels.

* **color** → ``sign(x) · log1p(|x| · exposure)``. Spectral renders contain small
  *negative* RGB values (a single wavelength outside the sRGB gamut); clamping them
  would bias the noisy mean that the network averages, so the curve is made odd
  (signed) instead: it is exactly invertible, ≈ linear near 0 and logarithmic
  (perceptually even) for highlights. ``exposure`` is a fixed parameter stored
  with the model, not an autoexposure, so training and inference agree by design.
  |x| ≤ 1e6 maps to |y| ≤ 13.8; the inverse clamps |y| to ``log1p(COLOR_MAX)``
  (the project's finite-value bound, :data:`specdenoise.sanitize.MAX_ABS`) so that
  a wild network output cannot overflow to Inf.
* **albedo** → clamped to [0, 1] (a spectral albedo AOV is a noisy estimate and
  can leave that range).
* **normal** → ``(n + 1) / 2`` in [0, 1]. Background pixels (n = 0) map to 0.5 in
  every channel, which no unit normal produces (|2·0.5 − 1| = 0 ≠ 1), so the
  network can still tell them apart.
* **depth** → ``log1p(z) / log1p(max z of the image)`` in [0, 1], per image, so the
  network sees relative depth whatever the scene's scale; background (z = 0) is 0.

NaN/±Inf in any input are made finite by :func:`specdenoise.sanitize.sanitize`
(the rule every denoiser input follows: 3×3 neighbourhood median, one warning
line that counts them).
"""

from __future__ import annotations

import numpy as np

from specdenoise.errors import SpecdenoiseError
from specdenoise.sanitize import MAX_ABS, sanitize

# Channels per feature, in the order they are stacked into the network input.
FEATURE_SIZES = {"color": 3, "albedo": 3, "normal": 3, "depth": 1}
DEFAULT_FEATURES = ("color", "albedo", "normal", "depth")
# Largest linear magnitude the inverse color curve returns.
COLOR_MAX = MAX_ABS
DEFAULT_TRANSFORM = {"color": "signed_log1p", "exposure": 1.0, "color_max": COLOR_MAX}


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


def input_channels(features) -> int:
    return sum(FEATURE_SIZES[f] for f in check_features(features))


# float32 throughout (log1p/expm1 are accurate to about one ulp): a 4K frame's
# transforms then cost no more memory than the frame itself.
def color_forward(rgb: np.ndarray, transform: dict = DEFAULT_TRANSFORM) -> np.ndarray:
    x = np.asarray(rgb, dtype=np.float32) * np.float32(transform["exposure"])
    return np.copysign(np.log1p(np.abs(x)), x)


def color_inverse(y: np.ndarray, transform: dict = DEFAULT_TRANSFORM) -> np.ndarray:
    limit = np.float32(np.log1p(transform["color_max"] * transform["exposure"]))
    y = np.clip(np.asarray(y, dtype=np.float32), -limit, limit)
    return np.copysign(np.expm1(np.abs(y)), y) / np.float32(transform["exposure"])


def albedo_forward(albedo: np.ndarray) -> np.ndarray:
    return np.clip(albedo, 0.0, 1.0).astype(np.float32)


def normal_forward(normal: np.ndarray) -> np.ndarray:
    return ((np.clip(normal, -1.0, 1.0) + 1.0) * 0.5).astype(np.float32)


def depth_forward(depth: np.ndarray) -> np.ndarray:
    logz = np.log1p(np.maximum(np.asarray(depth, dtype=np.float64), 0.0))
    top = logz.max(initial=0.0)
    return (logz / top if top > 0 else logz).astype(np.float32)


FORWARD = {"albedo": albedo_forward, "normal": normal_forward, "depth": depth_forward}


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
    inputs: dict[str, np.ndarray], features, transform: dict = DEFAULT_TRANSFORM
) -> np.ndarray:
    """Sanitize, transform and stack the features into one H×W×C float32 array."""
    check_shapes(inputs, features)
    parts = []
    for f in features:
        a = sanitize(inputs[f], f"SRd input {f}")[0]
        if a.ndim == 2:
            a = a[..., None]
        parts.append(color_forward(a, transform) if f == "color" else FORWARD[f](a))
    return np.concatenate(parts, axis=-1)
