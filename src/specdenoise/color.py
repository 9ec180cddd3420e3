"""Color spaces shared by composition and metrics: YUV (BT.709) and the display tonemap.

Mitsuba's RGB output uses the sRGB / Rec. 709 primaries, so BT.709's luma
weights are the ones under which ``Y`` is the CIE luminance of a linear pixel.
(BT.601's weights belong to the NTSC primaries and would leak chroma into Y.)
"""

from __future__ import annotations

import argparse
import math

import numpy as np

KR, KB = 0.2126, 0.0722
KG = 1.0 - KR - KB
# U = (B − Y) / (2(1 − KB)),  V = (R − Y) / (2(1 − KR)): the BT.709 analogue scaling.
U_SCALE = 2.0 * (1.0 - KB)
V_SCALE = 2.0 * (1.0 - KR)

RGB_TO_YUV = np.array(
    [
        [KR, KG, KB],
        [-KR / U_SCALE, -KG / U_SCALE, (1.0 - KB) / U_SCALE],
        [(1.0 - KR) / V_SCALE, -KG / V_SCALE, -KB / V_SCALE],
    ]
)
YUV_TO_RGB = np.linalg.inv(RGB_TO_YUV)


def rgb_to_yuv(rgb: np.ndarray) -> np.ndarray:
    """H×W×3 RGB → YUV (BT.709), computed in float64 and returned as float64."""
    return np.asarray(rgb, dtype=np.float64) @ RGB_TO_YUV.T


def yuv_to_rgb(yuv: np.ndarray) -> np.ndarray:
    return np.asarray(yuv, dtype=np.float64) @ YUV_TO_RGB.T


def over_channels(ufunc: np.ufunc, image: np.ndarray) -> np.ndarray:
    """``ufunc`` reduced over an H×W×C image's channels, per pixel: as
    ``ufunc.reduce(image, axis=-1)`` exactly, but ≈ 5–10× faster (numpy reduces a short
    last axis one pixel at a time; here each step is one whole-plane operation)."""
    return ufunc.reduce([image[..., c] for c in range(image.shape[-1])])


def luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb_to_yuv(rgb)[..., 0]


def srgb_oetf(x: np.ndarray) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) on values already clamped to [0, 1]."""
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def tonemap(rgb: np.ndarray, exposure: float = 1.0) -> np.ndarray:
    """Display-referred image in [0, 1]: scale by ``exposure``, clamp, sRGB encode.

    NaN maps to 0 and +Inf to 1, so a broken pixel shows as an error, not a crash.
    """
    x = np.nan_to_num(np.asarray(rgb, dtype=np.float64) * exposure, nan=0.0, posinf=1.0, neginf=0.0)
    return srgb_oetf(np.clip(x, 0.0, 1.0))


def to_uint8(display: np.ndarray) -> np.ndarray:
    return np.round(np.clip(display, 0.0, 1.0) * 255.0).astype(np.uint8)


def chroma_mse(image: np.ndarray, reference: np.ndarray, exposure: float = 1.0) -> float:
    """Mean squared U,V error of the tonemapped images (display-referred chroma noise)."""
    uv = rgb_to_yuv(tonemap(image, exposure))[..., 1:]
    uv_ref = rgb_to_yuv(tonemap(reference, exposure))[..., 1:]
    return float(np.mean((uv - uv_ref) ** 2) * 2.0)


def luma_mse(image: np.ndarray, reference: np.ndarray, exposure: float = 1.0) -> float:
    """Mean squared Y error of the tonemapped images."""
    y = rgb_to_yuv(tonemap(image, exposure))[..., 0]
    y_ref = rgb_to_yuv(tonemap(reference, exposure))[..., 0]
    return float(np.mean((y - y_ref) ** 2))


# A display exposure's range: with pixel values within ±1e30 (specdenoise.sanitize), the
# exposed values stay far inside float64's range, and the display encoding invertible.
MIN_EXPOSURE, MAX_EXPOSURE = 1e-30, 1e30


def exposure_value(text: str) -> float:
    """argparse type of a display exposure: a finite number > 0 (0, a negative, NaN or
    inf would make every display value black, or NaN)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    if not MIN_EXPOSURE <= value <= MAX_EXPOSURE:
        raise argparse.ArgumentTypeError(
            f"must be between {MIN_EXPOSURE:g} and {MAX_EXPOSURE:g}, got {text} (pixel values "
            f"are bounded by ±1e30; an exposure beyond this range overflows their display values)"
        )
    return value
