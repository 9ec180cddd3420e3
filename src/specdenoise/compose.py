"""Composition: luminance from OIDN, chroma from SRd, in BT.709 YUV.

Why BT.709 (:mod:`specdenoise.color`): Mitsuba's RGB output uses the sRGB /
Rec. 709 primaries, and under those primaries BT.709's luma weights make Y the
luminance of a linear pixel; U, V then carry only chroma.

Three domains, chosen by ``denoise.compose_domain``:

* ``linear``: YUV of the linear HDR values; ``Y`` is physical luminance. Its U, V
  are absolute and scale with the pixel's luminance, so they carry the luminance of
  the image they come from: a swap "GT.L + X.C" keeps X's luminance error in its
  chroma (``metrics`` reports the chromaticity swap next to it).
* ``chromaticity``: SRd's pixel scaled to OIDN's luminance, ``srd · Y_oidn / Y_srd``:
  Y from OIDN, chromaticity (U/Y, V/Y) from SRd, whatever each one's brightness. Where
  SRd's luminance is not positive, or OIDN's is negative, or SRd's chromaticity is more
  extreme than any in-gamut light's (a channel above Y / K_B, the smallest luma weight:
  out-of-gamut light whose luminance is near 0 and its chroma not), the pixel is
  composed as in ``linear``. So no output channel exceeds OIDN's Y / K_B there; without
  that bound the poster's SRd had ratios up to 1e6 and a relMSE of 18 in Table 1
  (docs/decisions.md). For a SRd whose luminance is OIDN's (the gated design) it equals
  ``linear``.
* ``display``: YUV of display-encoded values, recombined, then decoded back to
  linear, so the output is still a linear EXR. The display encoding is the
  evaluation's tonemap (exposure, then the sRGB OETF) made invertible: the
  usual tonemap clamps at 1 and below 0, and a clamped value cannot be decoded.
  Here a log segment ``1 + (1.055/2.4)·ln(x)`` continues the OETF above 1 with
  the same value and slope, and negative values are encoded as the mirror
  image, ``−f(−x)`` (the OETF is linear near 0, so this is smooth there; a
  plain linear continuation of its toe, slope 12.92, would make a value of
  −10 weigh 64× more than +10). Every finite value, 1e6 included, round-trips;
  on [0, 1] the encoding equals ``color.tonemap``.

Default ``linear``, chosen by measurement (``docs/decisions.md``, "Composition domain"):
with the gated SRd, whose luminance is close to OIDN's, linear YUV is better in display
MSE too, and the display domain's log shoulder turned saturated chroma on bright
pixels into linear outliers (a lamp pixel of OIDN 4.7, SRd 10.5 came out 101).

Negative RGB after recombination is kept, not clamped: the renders themselves
hold out-of-gamut values (lamp scene: 3–5% of the channel values at 64 spp,
0.3% in the 2048-spp reference), and clamping would bias chroma against the
reference. Where OIDN's Y is 0 the output is SRd's chroma at zero luminance, as composed.
Outputs are clipped to ±``sanitize.MAX_ABS`` (only a display-domain decode of
an extreme mix can exceed it).
"""

from __future__ import annotations

import argparse
import logging
import math
import time

import numpy as np

from specdenoise import color, exr
from specdenoise.errors import SpecdenoiseError
from specdenoise.files import check_output_paths
from specdenoise.sanitize import MAX_ABS, sanitize
from specdenoise.timing import add_timing_option, write_timing

log = logging.getLogger(__name__)

DOMAINS = ("linear", "display", "chromaticity")
DEFAULT_DOMAIN = "linear"

# sRGB OETF: linear toe below TOE, power segment up to 1, then our log shoulder.
TOE = 0.0031308
TOE_SLOPE = 12.92
SHOULDER_SLOPE = 1.055 / 2.4  # d/dx (1.055·x^(1/2.4) − 0.055) at x = 1


def display_encode(rgb: np.ndarray, exposure: float = 1.0) -> np.ndarray:
    """Invertible display encoding of linear values (float64); ``color.tonemap`` on [0, 1]."""
    x = np.asarray(rgb, dtype=np.float64) * exposure
    a = np.abs(x)
    shoulder = 1.0 + SHOULDER_SLOPE * np.log(np.maximum(a, 1.0))
    return np.sign(x) * np.where(a > 1.0, shoulder, color.srgb_oetf(np.minimum(a, 1.0)))


def display_decode(encoded: np.ndarray, exposure: float = 1.0) -> np.ndarray:
    """The inverse of :func:`display_encode`, clipped to ±MAX_ABS (float64)."""
    v = np.asarray(encoded, dtype=np.float64)
    a = np.abs(v)
    power = ((np.clip(a, TOE * TOE_SLOPE, 1.0) + 0.055) / 1.055) ** 2.4
    with np.errstate(over="ignore"):  # exp overflow → inf → clipped below
        shoulder = np.exp((np.maximum(a, 1.0) - 1.0) / SHOULDER_SLOPE)
    x = np.where(a > 1.0, shoulder, np.where(a < TOE * TOE_SLOPE, a / TOE_SLOPE, power))
    return np.clip(np.sign(v) * x / exposure, -MAX_ABS, MAX_ABS)


def require_same_size(images: dict[str, np.ndarray]) -> None:
    """Images combined pixel by pixel must be the same size; the error names each file."""
    sizes = {source: np.shape(image)[:2] for source, image in images.items()}
    if len(set(sizes.values())) > 1:
        described = ", ".join(f"{source} is {w}×{h}" for source, (h, w) in sizes.items())
        raise SpecdenoiseError(f"image sizes differ: {described} (width×height)")


def compose(
    srd: np.ndarray,
    oidn: np.ndarray,
    domain: str = DEFAULT_DOMAIN,
    exposure: float = 1.0,
    sources: tuple[str, str] = ("SRd output", "OIDN output"),
) -> np.ndarray:
    """H×W×3 float32 linear RGB with Y from ``oidn`` and U, V from ``srd``, in ``domain``.

    ``sources`` name the two inputs in warnings and errors.
    """
    if domain not in DOMAINS:
        raise SpecdenoiseError(f"composition domain {domain!r} is not one of {DOMAINS}")
    if not (exposure > 0 and math.isfinite(exposure)):
        raise SpecdenoiseError(f"exposure must be a finite number > 0, got {exposure}")
    require_same_size(dict(zip(sources, (srd, oidn), strict=True)))
    srd, _ = sanitize(srd, sources[0])
    oidn, _ = sanitize(oidn, sources[1])
    out = np.empty(srd.shape, np.float32)
    # Bands of rows: the float64 steps of a 4K frame whole took 1.9 GB of temporaries.
    for top in range(0, srd.shape[0], BAND_ROWS):
        rows = slice(top, top + BAND_ROWS)
        out[rows] = compose_pixels(srd[rows], oidn[rows], domain, exposure)
    return out


BAND_ROWS = 256


def compose_pixels(srd: np.ndarray, oidn: np.ndarray, domain: str, exposure: float):
    """:func:`compose` of finite arrays, pixel by pixel (so bands give the same bits)."""
    if domain == "chromaticity":
        return compose_chromaticity(srd, oidn)
    if domain == "display":
        srd, oidn = display_encode(srd, exposure), display_encode(oidn, exposure)
    yuv = np.concatenate([color.rgb_to_yuv(oidn)[..., :1], color.rgb_to_yuv(srd)[..., 1:]], axis=-1)
    rgb = color.yuv_to_rgb(yuv)
    if domain == "display":
        rgb = display_decode(rgb, exposure)
    return np.clip(rgb, -MAX_ABS, MAX_ABS).astype(np.float32)


def compose_chromaticity(srd: np.ndarray, oidn: np.ndarray) -> np.ndarray:
    """``srd · Y_oidn / Y_srd`` where SRd's luminance is positive, OIDN's not negative
    and SRd's chromaticity within what in-gamut light can have; else linear YUV."""
    y_srd = color.luminance(srd.astype(np.float64))
    y_oidn = color.luminance(oidn.astype(np.float64))
    # In-gamut light (every channel ≥ 0) has max(r, g, b) ≤ Y / K_B.
    bounded = np.max(np.abs(srd), axis=-1) <= y_srd / color.KB
    scalable = (y_srd > 0) & (y_oidn >= 0) & bounded
    ratio = np.divide(y_oidn, y_srd, out=np.zeros_like(y_srd), where=scalable)
    rgb = np.where(
        scalable[..., None], srd * ratio[..., None], compose_pixels(srd, oidn, "linear", 1.0)
    )
    return np.clip(rgb, -MAX_ABS, MAX_ABS).astype(np.float32)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "compose",
        help="combine SRd (chroma) and OIDN (luminance) outputs in BT.709 YUV",
        description="Write R,G,B whose Y comes from --oidn and whose U,V come from --srd, "
        "composed in the linear or the (invertible) display domain, or by chromaticity "
        "(--srd's chromaticity on --oidn's luminance).",
    )
    p.add_argument("--srd", required=True, help="SRd output EXR (R,G,B): supplies chroma U,V")
    p.add_argument("--oidn", required=True, help="OIDN output EXR (R,G,B): supplies luminance Y")
    p.add_argument(
        "--domain",
        choices=DOMAINS,
        default=DEFAULT_DOMAIN,
        help=f"YUV of linear or display-encoded values, or chromaticity (default: {DEFAULT_DOMAIN})",
    )
    p.add_argument(
        "--exposure",
        type=color.exposure_value,
        default=1.0,
        help="exposure of the display encoding (display domain only; default 1)",
    )
    p.add_argument("--out", required=True, help="output EXR path (R,G,B, linear)")
    add_timing_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    check_output_paths(
        {"--out": args.out, "--timing": args.timing}, {"--srd": args.srd, "--oidn": args.oidn}
    )
    srd, oidn = exr.read_rgb(args.srd), exr.read_rgb(args.oidn)
    start = time.perf_counter()
    final = compose(srd, oidn, args.domain, args.exposure, sources=(args.srd, args.oidn))
    seconds = time.perf_counter() - start
    oidn_meta = exr.read_metadata(args.oidn)
    meta = {
        **{k: v for k, v in oidn_meta.items() if k in ("scene", "spp")},
        "method": "final",
        "compose_domain": args.domain,
        "compose_exposure": args.exposure,
    }
    exr.write_exr(args.out, exr.unstack(final, exr.COLOR), meta)
    write_timing(args.timing, "compose", seconds, compose_seconds=seconds)
    log.info(
        "composed %s (Y) + %s (UV) in the %s domain in %.3f s -> %s",
        args.oidn,
        args.srd,
        args.domain,
        seconds,
        args.out,
    )
