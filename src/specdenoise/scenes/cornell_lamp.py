"""A Cornell-style room lit by a three-line (436/546/611 nm) lamp, like a tri-phosphor fluorescent,
with two metameric paint panels on the back wall.

The lines are 10 nm wide (triangular). 3 nm lines give ~3× more chroma noise at
every spp, and references that do not converge within the default run's budget:
at 1024 spp two independent 3 nm references differ by half as much as a 64-spp
render differs from them.

Line spectra are the simplest source of spectral color noise: each path carries
a few random wavelengths, and most of them miss the lines, so a pixel's hue
depends on which lines its few samples hit. At 16–64 spp this gives about ten
times the chroma noise of a smooth D65 light.

Metamerism: the two panels have different reflectance spectra with the same
colour under D65 (the second adds a *metameric black* with bumps at the lamp
lines, see :func:`~specdenoise.scenes.materials.metameric_pair`); under the
lamp one looks pink-grey and the other orange. In ``aux`` mode (RGB variant)
both get their D65 sRGB colour, which is the same: albedo cannot tell them apart.
"""

import numpy as np

from specdenoise.scenes import register
from specdenoise.scenes.materials import (
    GRID_NM,
    box,
    diffuse,
    line_spectrum,
    metameric_pair,
    rectangle,
    room,
    spectral_paint,
    transform,
)

LAMP_LINES_NM = (436.0, 546.0, 611.0)
# Relative line powers chosen so the lamp looks close to white.
LAMP_POWERS = (1800.0, 1500.0, 1100.0)
# A smooth, slightly warm grey: the paint both panels share under D65.
PAINT_BASE = 0.35 + 0.15 * np.sin((GRID_NM - 360.0) / 470.0 * np.pi)


def paints() -> tuple[np.ndarray, np.ndarray]:
    """The two panels' reflectance spectra on GRID_NM (a D65 metameric pair for this lamp)."""
    return metameric_pair(PAINT_BASE, line_spectrum(LAMP_LINES_NM, LAMP_POWERS))


@register(
    "cornell_lamp",
    "Cornell room under a three-line fluorescent-like lamp (line-spectrum color noise)",
    camera={
        "target": [0.0, -0.1, 0.0],
        "radius": 3.6,
        "azimuth": [-25.0, 25.0],
        "elevation": [-5.0, 15.0],
        "fov": 42.0,
    },
)
def build(mode: str) -> dict:
    lamp = {"type": "area", "radiance": line_spectrum(LAMP_LINES_NM, LAMP_POWERS)}
    scene = room()
    scene["lamp"] = rectangle(
        transform().translate([0, 0.99, 0]).rotate([1, 0, 0], 90).scale(0.3),
        diffuse((0, 0, 0)),
        lamp,
    )
    scene["tall_box"] = box(
        (-0.35, -0.4, -0.3), (0.55, 1.2, 0.55), diffuse((0.75, 0.75, 0.75)), 18.0
    )
    scene["short_box"] = box((0.35, -0.7, 0.3), (0.55, 0.6, 0.55), diffuse((0.2, 0.3, 0.8)), -17.0)
    scene["ball"] = {
        "type": "sphere",
        "center": [0.35, -0.2, 0.3],
        "radius": 0.2,
        "bsdf": {
            "type": "roughplastic",
            "diffuse_reflectance": {"type": "rgb", "value": [0.9, 0.7, 0.1]},
            "alpha": 0.15,
        },
    }
    for name, reflectance, x in zip(("paint_a", "paint_b"), paints(), (-0.28, 0.28)):
        scene[name] = rectangle(
            transform().translate([x, 0.62, -0.99]).scale([0.2, 0.2, 1]),
            spectral_paint(reflectance, mode),
        )
    return scene
