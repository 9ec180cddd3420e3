"""Scene previews: one PNG per scene, the noisy render at the lowest spp beside the reference.

Both are tonemapped with the scene's exposure (``color.tonemap``), so a person
can check at a glance that the scene is lit, framed and exposed as intended
and see what kind of noise the denoisers face.
"""

from __future__ import annotations

import argparse
import logging

import numpy as np

from specdenoise import color, exr
from specdenoise.errors import SpecdenoiseError
from specdenoise.files import atomic_path

log = logging.getLogger(__name__)


def preview_figure(
    noisy: np.ndarray, reference: np.ndarray, exposure: float, titles: tuple[str, str], title: str
):
    """A matplotlib figure: noisy | reference at 1 image pixel per 2×2 screen pixels or more."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, w = reference.shape[:2]
    scale = max(2.0, 256.0 / max(h, w))
    fig, axes = plt.subplots(
        1, 2, figsize=(2 * w * scale / 100 + 0.2, h * scale / 100 + 0.5), dpi=100
    )
    for ax, image, label in zip(axes, (noisy, reference), titles):
        ax.imshow(color.to_uint8(color.tonemap(image, exposure)), interpolation="nearest")
        ax.set_title(label, fontsize=9)
        ax.set_axis_off()
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def make_preview(scene: str, noisy_path, reference_path, exposure: float, out) -> None:
    if not exposure > 0:
        raise SpecdenoiseError(f"scene {scene}: exposure must be > 0, got {exposure}")
    noisy = exr.read_rgb(noisy_path)
    reference = exr.read_rgb(reference_path)
    if noisy.shape != reference.shape:
        raise SpecdenoiseError(
            f"{noisy_path}: size {noisy.shape[:2]} differs from {reference_path} {reference.shape[:2]}"
        )
    spp = [exr.read_metadata(p).get("spp", "?") for p in (noisy_path, reference_path)]
    titles = (f"noisy, {spp[0]} spp", f"reference, {spp[1]} spp")
    fig = preview_figure(noisy, reference, exposure, titles, f"{scene} (exposure {exposure:g})")
    import matplotlib.pyplot as plt

    try:
        with atomic_path(out, suffix=".png") as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "preview", help="tonemapped PNG of a scene: noisy (lowest spp) beside the reference"
    )
    p.add_argument("--scene", required=True, help="scene name (figure title)")
    p.add_argument("--noisy", required=True, help="noisy EXR (R,G,B)")
    p.add_argument("--reference", required=True, help="reference EXR (R,G,B)")
    p.add_argument("--exposure", type=float, default=1.0, help="display exposure of the scene")
    p.add_argument("--out", required=True, help="output PNG path")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    make_preview(args.scene, args.noisy, args.reference, args.exposure, args.out)
    log.info("%s preview -> %s", args.scene, args.out)
