"""Report figures of one test view: noisy | SRd | OIDN | Final | reference, tonemapped
(``color.tonemap`` with the scene's exposure), a zoomed crop of the reference's most
chromatic region, and false-color maps of each method's display-referred luma error
|ΔY| and chroma error √(ΔU² + ΔV²) (BT.709, ``color.rgb_to_yuv``), one color scale
per row so methods compare at a glance."""

from __future__ import annotations

import argparse

import numpy as np

from specdenoise import color, exr
from specdenoise.errors import SpecdenoiseError
from specdenoise.files import atomic_path
from specdenoise.metrics import parse_named

REFERENCE = "reference"


def most_chromatic_crop(
    reference: np.ndarray, exposure: float, fraction: float = 1 / 3
) -> tuple[slice, slice]:
    """The square window (side ``fraction`` of the shorter side, at least 1 px) with the
    highest mean display chroma magnitude of the reference."""
    uv = color.rgb_to_yuv(color.tonemap(reference, exposure))[..., 1:]
    chroma = np.hypot(uv[..., 0], uv[..., 1])
    h, w = chroma.shape
    side = max(1, round(min(h, w) * fraction))
    integral = np.pad(chroma.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
    sums = (
        integral[side:, side:]
        - integral[:-side, side:]
        - integral[side:, :-side]
        + integral[:-side, :-side]
    )
    y, x = np.unravel_index(int(np.argmax(sums)), sums.shape)
    return slice(y, y + side), slice(x, x + side)


def error_maps(
    image: np.ndarray, reference: np.ndarray, exposure: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel display-referred luma and chroma error magnitudes."""
    d = color.rgb_to_yuv(color.tonemap(image, exposure)) - color.rgb_to_yuv(
        color.tonemap(reference, exposure)
    )
    return np.abs(d[..., 0]), np.hypot(d[..., 1], d[..., 2])


def robust_max(maps: list[np.ndarray]) -> float:
    """99th percentile of all maps, so one firefly does not flatten the scale."""
    value = float(np.percentile(np.concatenate([m.ravel() for m in maps]), 99)) if maps else 0.0
    return value if value > 0 else 1e-6


def view_figure(
    images: dict[str, np.ndarray], reference: np.ndarray, exposure: float, title: str, png: str
) -> None:
    """Write the figure: images, crops, luma error, chroma error (rows); methods then reference (columns)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = {**images, REFERENCE: reference}
    rows_y, rows_x = most_chromatic_crop(reference, exposure)
    maps = {name: error_maps(img, reference, exposure) for name, img in images.items()}
    vmax_luma = robust_max([m[0] for m in maps.values()])
    vmax_chroma = robust_max([m[1] for m in maps.values()])
    h, w = reference.shape[:2]
    fig, axes = plt.subplots(
        4,
        len(columns),
        figsize=(2.2 * len(columns), 2.2 * 4 * max(h / w, 0.4) + 0.6),
        squeeze=False,
    )
    for col, (name, img) in enumerate(columns.items()):
        display = color.tonemap(img, exposure)
        axes[0, col].imshow(display, interpolation="nearest")
        axes[0, col].add_patch(
            matplotlib.patches.Rectangle(
                (rows_x.start - 0.5, rows_y.start - 0.5),
                rows_x.stop - rows_x.start,
                rows_y.stop - rows_y.start,
                fill=False,
                edgecolor="white",
                linewidth=1,
            )
        )
        axes[0, col].set_title(name, fontsize=9)
        axes[1, col].imshow(display[rows_y, rows_x], interpolation="nearest")
        if name in maps:
            luma, chroma = maps[name]
            im_l = axes[2, col].imshow(
                luma, cmap="magma", vmin=0, vmax=vmax_luma, interpolation="nearest"
            )
            im_c = axes[3, col].imshow(
                chroma, cmap="magma", vmin=0, vmax=vmax_chroma, interpolation="nearest"
            )
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    for row, label in enumerate(
        ("image", "most chromatic crop", "luma error |ΔY|", "chroma error |ΔUV|")
    ):
        axes[row, 0].set_ylabel(label, fontsize=8)
    for row in (2, 3):
        axes[row, -1].axis("off")
    if maps:
        fig.colorbar(im_l, ax=axes[2, -1], fraction=0.8, location="left")
        fig.colorbar(im_c, ax=axes[3, -1], fraction=0.8, location="left")
    fig.suptitle(title, fontsize=10)
    with atomic_path(png) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "figures",
        help="image grid of one view: methods and reference, chroma crop, error maps (PNG)",
    )
    p.add_argument("--reference", required=True, help="reference EXR")
    p.add_argument(
        "--image", nargs="+", required=True, metavar="NAME=PATH", help="columns, in order"
    )
    p.add_argument("--exposure", type=float, default=1.0)
    p.add_argument("--title", default="")
    p.add_argument("--out", required=True, help="PNG path")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    reference = exr.read_rgb(args.reference)
    images = {}
    for name, path in parse_named(args.image, "--image").items():
        images[name] = exr.read_rgb(path)
        if images[name].shape != reference.shape:
            raise SpecdenoiseError(
                f"{path}: size {images[name].shape[:2]} differs from reference {reference.shape[:2]}"
            )
    view_figure(images, reference, args.exposure, args.title, args.out)
