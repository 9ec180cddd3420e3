"""Image metrics: every number in the tables is computed here, and only here.

Two families, both against the high-spp reference:

* **Display-referred** (what a viewer sees): ``color.tonemap(rgb, exposure)`` (scale by
  the scene's exposure, clamp to [0, 1], sRGB encode; NaN→0, +Inf→1), then
  ``color.to_uint8`` (round to 0–255). On those 8-bit images:

  - ``mse``: the standard per-channel mean squared error (0–255 scale);
  - ``mse_sum3``: the poster's MSE, the squared error *summed over the three
    channels* per pixel, i.e. ``3 · mse``;
  - ``psnr``: ``10·log10(255² / mse)``, which equals the poster's
    ``10·log10(3·255² / mse_sum3)`` (:func:`psnr_sum3`), so one column serves both;
  - ``ssim``: scikit-image's SSIM over the three channels (7-px window, smaller on
    images under 7 px; undefined, NaN, when a side is under 3 px);
  - ``luma_mse`` / ``chroma_mse``: ``color.luma_mse`` / ``color.chroma_mse`` on the
    tonemapped [0, 1] values (BT.709 Y, and U²+V²).

* **Linear HDR** (what the renderer computed):

  - ``relmse``: ``mean((x − y)² / (y² + ε))`` per channel, then the mean over
    channels, with ``ε = RELMSE_EPSILON`` (1e-2) keeping dark pixels from dominating;
  - ``luma_relmse`` / ``chroma_relmse``: the same for BT.709 Y and for U² + V² of the
    linear values, both relative to the reference's ``Y² + ε``;
  - ``flip``: mean HDR-FLIP (NVIDIA ``flip-evaluator``, its HDR mode, default 67 ppd).

* **Dual-reference** (when the reference is the mean of two independent halves
  ``reference_a``, ``reference_b``): ``relmse_dual``, ``luma_relmse_dual`` and
  ``chroma_relmse_dual`` replace ``(x − y)²`` by ``(x − a)·(x − b)``. Its
  expectation is the squared error against the *true* image, because the halves'
  errors are independent of each other and of x: the reference's own noise drops
  out exactly (up to the denominator, taken from the mean reference). Single
  values can be negative; means over many pixels are not, in practice.
  ``mse_dual`` and ``chroma_mse_dual`` do the same on the display values (8-bit, and
  tonemapped U, V): their expectation is the squared error against the halves'
  *expected display value*, which differs from the true image's display value only
  by the curvature of the tonemap over a half's noise (second order), so at halves
  of 1024 spp they rank denoisers without the reference's own noise.

Per-tile errors (16×16 px, :func:`specdenoise.stats.tile_means`) of ``mse``,
``chroma_mse`` and, with halves, ``mse_dual``, ``chroma_mse_dual`` and ``chroma_relmse_dual``
are kept under ``tiles``,
for the tables' paired confidence intervals.

A method that emits NaN/Inf must lose visibly without crashing the tables:
``nonfinite`` counts its pixels with any non-finite channel; display metrics see them
through the tonemap (NaN→black, +Inf→white), linear metrics as black (0).
"""

from __future__ import annotations

import argparse
import json
import logging
import math

import flip_evaluator
import numpy as np
from skimage.metrics import structural_similarity

from specdenoise import color, exr
from specdenoise.compose import DEFAULT_DOMAIN, DOMAINS, compose
from specdenoise.errors import SpecdenoiseError
from specdenoise.files import check_output_paths, write_json_atomic
from specdenoise.stats import tile_means

log = logging.getLogger(__name__)

RELMSE_EPSILON = 1e-2
NOISE_FLOOR = "reference_halves"  # reference_a against reference_b, in a noise-floor file
PEAK = 255.0
METRICS = (
    "nonfinite",
    "mse",
    "mse_sum3",
    "psnr",
    "ssim",
    "relmse",
    "flip",
    "luma_mse",
    "chroma_mse",
    "luma_relmse",
    "chroma_relmse",
)
DUAL_METRICS = (
    "mse_dual",
    "chroma_mse_dual",
    "relmse_dual",
    "luma_relmse_dual",
    "chroma_relmse_dual",
)
TILED = ("mse", "chroma_mse", "mse_dual", "chroma_mse_dual", "chroma_relmse_dual")
SSIM_WINDOW = 7  # scikit-image's default (Gaussian-free 7×7 uniform window)


def display_uint8(rgb: np.ndarray, exposure: float = 1.0) -> np.ndarray:
    """The documented display transform: exposure, clamp, sRGB, 8-bit."""
    return color.to_uint8(color.tonemap(rgb, exposure))


def count_nonfinite(rgb: np.ndarray) -> int:
    """Pixels with at least one NaN or ±Inf channel."""
    return int(np.count_nonzero(~np.isfinite(rgb).all(axis=-1)))


def linear(rgb: np.ndarray) -> np.ndarray:
    """float64 copy with non-finite values as 0 (black), for the linear metrics."""
    return np.nan_to_num(np.asarray(rgb, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)


def mse(test8: np.ndarray, ref8: np.ndarray) -> float:
    """Standard MSE: mean over pixels *and* channels of the squared 8-bit error."""
    return float(np.mean((test8.astype(np.float64) - ref8.astype(np.float64)) ** 2))


def mse_sum3(test8: np.ndarray, ref8: np.ndarray) -> float:
    """The poster's MSE: per-pixel squared error summed over the three channels, averaged over pixels."""
    err = (test8.astype(np.float64) - ref8.astype(np.float64)) ** 2
    return float(np.mean(np.sum(err, axis=-1)))


def psnr_from_mse(value: float) -> float:
    """Standard PSNR in dB for a per-channel MSE on the 0–255 scale (inf when equal)."""
    return math.inf if value == 0.0 else 10.0 * math.log10(PEAK**2 / value)


def psnr_sum3(value: float) -> float:
    """The poster's PSNR in dB, ``10·log10(3·255² / mse_sum3)``."""
    return math.inf if value == 0.0 else 10.0 * math.log10(3.0 * PEAK**2 / value)


def ssim(test8: np.ndarray, ref8: np.ndarray) -> float:
    """SSIM over the three channels; NaN when the image is too small for any window."""
    side = min(ref8.shape[:2])
    win = min(SSIM_WINDOW, side if side % 2 else side - 1)
    if win < 3:  # scikit-image's sample covariance divides by (window pixels − 1)
        return math.nan
    return float(structural_similarity(ref8, test8, channel_axis=-1, data_range=PEAK, win_size=win))


def relmse(test: np.ndarray, ref: np.ndarray, epsilon: float = RELMSE_EPSILON) -> float:
    """``mean((x − y)² / (y² + ε))`` per channel, then the mean over channels (linear values)."""
    x, y = linear(test), linear(ref)
    per_channel = np.mean((x - y) ** 2 / (y**2 + epsilon), axis=(0, 1))
    return float(np.mean(per_channel))


def flip_hdr(test: np.ndarray, ref: np.ndarray) -> tuple[float, np.ndarray]:
    """Mean HDR-FLIP and its H×W error map.

    FLIP takes nonnegative linear sRGB: out-of-gamut negatives are clamped to 0. Its
    automatic exposure range comes from the reference's luminance and is undefined
    for a black reference (the library then exits the process), so such a reference
    is compared at the single exposure 0.
    """
    x = np.ascontiguousarray(np.clip(linear(test), 0.0, None), dtype=np.float32)
    y = np.ascontiguousarray(np.clip(linear(ref), 0.0, None), dtype=np.float32)
    parameters = {}
    if not np.any(color.luminance(y) > 0.0):
        parameters = {"startExposure": 0.0, "stopExposure": 0.0}
    error_map, mean, _ = flip_evaluator.evaluate(
        y, x, "HDR", applyMagma=False, parameters=parameters
    )
    return float(mean), np.asarray(error_map)[..., 0]


def display_error_maps(
    test: np.ndarray,
    ref: np.ndarray,
    exposure: float,
    halves: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """Per-pixel display-referred errors whose means are ``mse`` and ``chroma_mse``,
    and their dual-reference forms when ``halves`` are given."""
    test8 = display_uint8(test, exposure).astype(np.float64)
    ref8 = display_uint8(ref, exposure)
    uv = color.rgb_to_yuv(color.tonemap(test, exposure))[..., 1:]
    uv_ref = color.rgb_to_yuv(color.tonemap(ref, exposure))[..., 1:]
    maps = {
        "mse": np.mean((test8 - ref8) ** 2, axis=-1),
        "chroma_mse": np.sum((uv - uv_ref) ** 2, axis=-1),
    }
    if halves is not None:
        a8, b8 = (test8 - display_uint8(h, exposure) for h in halves)
        uv_a, uv_b = (uv - color.rgb_to_yuv(color.tonemap(h, exposure))[..., 1:] for h in halves)
        maps["mse_dual"] = np.mean(a8 * b8, axis=-1)
        maps["chroma_mse_dual"] = np.sum(uv_a * uv_b, axis=-1)
    return maps


def linear_yuv_error_maps(
    test: np.ndarray,
    ref: np.ndarray,
    halves: tuple[np.ndarray, np.ndarray] | None = None,
    epsilon: float = RELMSE_EPSILON,
) -> dict[str, np.ndarray]:
    """Per-pixel relative linear errors of Y and of U² + V², and their dual-reference
    forms when ``halves`` (reference_a, reference_b) are given."""
    yuv = color.rgb_to_yuv(linear(test))
    yuv_ref = color.rgb_to_yuv(linear(ref))
    denominator = yuv_ref[..., 0] ** 2 + epsilon
    diff = yuv - yuv_ref
    maps = {
        "luma_relmse": diff[..., 0] ** 2 / denominator,
        "chroma_relmse": np.sum(diff[..., 1:] ** 2, axis=-1) / denominator,
    }
    if halves is not None:
        a, b = (yuv - color.rgb_to_yuv(linear(h)) for h in halves)
        x, ha, hb = linear(test), linear(halves[0]), linear(halves[1])
        per_channel = (x - ha) * (x - hb) / (linear(ref) ** 2 + epsilon)
        maps["relmse_dual"] = np.mean(per_channel, axis=-1)
        maps["luma_relmse_dual"] = a[..., 0] * b[..., 0] / denominator
        maps["chroma_relmse_dual"] = np.sum(a[..., 1:] * b[..., 1:], axis=-1) / denominator
    return maps


def image_metrics(
    test: np.ndarray,
    ref: np.ndarray,
    exposure: float = 1.0,
    halves: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict:
    """All metrics of one H×W×3 linear image against the reference, keyed as in
    ``METRICS`` (and ``DUAL_METRICS`` with ``halves``), plus per-tile errors under ``tiles``."""
    if test.shape != ref.shape or test.ndim != 3 or test.shape[-1] != 3:
        raise SpecdenoiseError(
            f"image shape {test.shape} does not match reference shape {ref.shape} (H×W×3)"
        )
    test8, ref8 = display_uint8(test, exposure), display_uint8(ref, exposure)
    per_channel = mse(test8, ref8)
    maps = {
        **display_error_maps(test, ref, exposure, halves),
        **linear_yuv_error_maps(test, ref, halves),
    }
    result = {
        "nonfinite": count_nonfinite(test),
        "mse": per_channel,
        "mse_sum3": mse_sum3(test8, ref8),
        "psnr": psnr_from_mse(per_channel),
        "ssim": ssim(test8, ref8),
        "relmse": relmse(test, ref),
        "flip": flip_hdr(test, ref)[0],
        "luma_mse": color.luma_mse(test, ref, exposure),
        "chroma_mse": color.chroma_mse(test, ref, exposure),
    }
    result.update({k: float(np.mean(maps[k])) for k in ("luma_relmse", "chroma_relmse")})
    result.update({k: float(np.mean(maps[k])) for k in DUAL_METRICS if k in maps})
    result["tiles"] = {k: tile_means(maps[k]).tolist() for k in TILED if k in maps}
    return result


def swap_names(method: str) -> tuple[str, str]:
    """Names of the two swaps of a method: reference luma + its chroma, its luma + reference chroma."""
    return f"gt_l+{method}_c", f"gt_c+{method}_l"


def chromaticity_swap_name(method: str) -> str:
    """Name of the reference's luminance with the method's chromaticity (``compose``'s
    ``chromaticity`` domain): the swap that keeps none of the method's luminance error."""
    return f"gt_l+{method}_chromaticity"


def view_metrics(
    reference: str,
    images: dict[str, str],
    swaps: list[str],
    exposure: float,
    domain: str = DEFAULT_DOMAIN,
    halves: tuple[str, str] | None = None,
) -> dict:
    """Metrics of each named image file against ``reference``, plus the swap images of ``swaps``:
    the poster's "GT.L + X.C" (Y from the reference, U,V from X) and "GT.C + X.L", built by the
    composition stage's own ``compose`` in its ``domain``, as Final is; and "GT.L + X.C" in the
    ``chromaticity`` domain (X scaled to the reference's luminance), whose error is X's
    chroma alone: in linear YUV, U,V scale with luminance and carry X's luminance error."""
    ref = exr.read_rgb(reference)
    half_images = None
    if halves:
        half_images = tuple(exr.read_rgb(h) for h in halves)
        for path, image in zip(halves, half_images, strict=True):
            if image.shape != ref.shape:
                raise SpecdenoiseError(
                    f"{path}: size {image.shape[:2]} differs from reference {reference} {ref.shape[:2]}"
                )
    loaded = {}
    for name, path in images.items():
        loaded[name] = exr.read_rgb(path)
        if loaded[name].shape != ref.shape:
            raise SpecdenoiseError(
                f"{path}: size {loaded[name].shape[:2]} differs from reference {reference} {ref.shape[:2]}"
            )
    for method in swaps:
        if method not in loaded:
            raise SpecdenoiseError(f"--swap {method}: no --image {method}=PATH given")
        gt_luma, gt_chroma = swap_names(method)
        loaded[gt_luma] = compose(
            loaded[method], ref, domain, exposure, sources=(images[method], reference)
        )
        loaded[gt_chroma] = compose(
            ref, loaded[method], domain, exposure, sources=(reference, images[method])
        )
        loaded[chromaticity_swap_name(method)] = compose(
            loaded[method], ref, "chromaticity", sources=(images[method], reference)
        )
    results = {}
    for name, image in loaded.items():
        results[name] = image_metrics(image, ref, exposure, half_images)
        if results[name]["nonfinite"]:
            log.warning(
                "%s: %d non-finite pixel(s)", images.get(name, name), results[name]["nonfinite"]
            )
    return results


def parse_named(pairs: list[str], option: str) -> dict[str, str]:
    named = {}
    for pair in pairs:
        name, sep, path = pair.partition("=")
        if not sep or not name or not path:
            raise SpecdenoiseError(f"{option} {pair!r}: expected NAME=PATH")
        if name in named:
            raise SpecdenoiseError(f"{option}: name {name!r} given twice")
        named[name] = path
    return named


def add_parser(sub) -> None:
    p = sub.add_parser(
        "metrics", help="metrics of named images of one view against its reference, as JSON"
    )
    p.add_argument("--reference", required=True, help="reference EXR (R,G,B)")
    p.add_argument(
        "--image", nargs="+", required=True, metavar="NAME=PATH", help="images to evaluate"
    )
    p.add_argument(
        "--swap",
        nargs="*",
        default=[],
        metavar="NAME",
        help="also evaluate GT.L + NAME.C and GT.C + NAME.L, and GT.L + NAME.C by chromaticity",
    )
    p.add_argument(
        "--halves",
        nargs=2,
        metavar=("A", "B"),
        help="the reference's two independent halves (reference = their mean): dual-reference metrics",
    )
    p.add_argument(
        "--exposure", type=color.exposure_value, default=1.0, help="display tonemap exposure"
    )
    p.add_argument(
        "--compose-domain", choices=DOMAINS, default=DEFAULT_DOMAIN, help="YUV domain of the swaps"
    )
    p.add_argument("--scene", required=True)
    p.add_argument("--view", required=True)
    p.add_argument("--out", required=True, help="JSON path")
    p.set_defaults(func=run)


# The reader of what run() writes, for tables and runtime.
def load_metrics(paths: list[str]) -> list[dict]:
    """Per-view metrics files as written by ``specdenoise metrics``."""
    views = []
    for path in paths:
        try:
            with open(path) as f:
                data = json.load(f)
            views.append(
                {
                    "scene": data["scene"],
                    "view": data["view"],
                    "methods": data["methods"],
                    "path": path,
                }
            )
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise SpecdenoiseError(f"{path}: not a metrics file ({exc})") from exc
    return views


def merge_views(views: list[dict]) -> list[dict]:
    """Several metrics files of one view (noisy ladder, denoised) become one entry."""
    merged: dict[tuple[str, str], dict] = {}
    for v in views:
        entry = merged.setdefault(
            (v["scene"], v["view"]), {"scene": v["scene"], "view": v["view"], "methods": {}}
        )
        clash = set(entry["methods"]) & set(v["methods"])
        if clash:
            raise SpecdenoiseError(
                f"{v['path']}: methods {sorted(clash)} of {v['scene']}/{v['view']} already given"
            )
        entry["methods"].update(v["methods"])
    return list(merged.values())


def run(args: argparse.Namespace) -> None:
    images = parse_named(args.image, "--image")
    inputs = {"--reference": args.reference, **{f"--image {n}": p for n, p in images.items()}}
    inputs |= dict(zip(("--halves A", "--halves B"), args.halves or (), strict=False))
    check_output_paths({"--out": args.out}, inputs)
    results = view_metrics(
        args.reference, images, args.swap, args.exposure, args.compose_domain, args.halves
    )
    write_json_atomic(
        args.out,
        {
            "scene": args.scene,
            "view": args.view,
            "exposure": args.exposure,
            "relmse_epsilon": RELMSE_EPSILON,
            "compose_domain": args.compose_domain,
            "methods": results,
        },
    )
    for name, m in results.items():
        print(
            f"{args.scene}/{args.view} {name}: PSNR {m['psnr']:.3f} dB, relMSE {m['relmse']:.4g}, FLIP {m['flip']:.4f}"
        )
