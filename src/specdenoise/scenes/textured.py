"""A procedural family that no model trains on: textured surfaces in an open set.

Every scene the denoisers train on has flat albedos; renders from outside this
repository have textures, whose colors change from pixel to pixel under one light.
Each view of ``textured`` draws its own scene from the view's seed:

========================  ====================================================
surfaces                  a floor and a back wall with mosaic textures of random
                          colors (8-px tiles, nearest and bilinear filtering), a
                          rough-plastic ball with a coarser mosaic, a diffuse box
objects                   a rough metal sphere (Cu, Au or Al) and a glass sphere
                          (no dispersion)
light (one of)            a three-line lamp (436, 546, 611 nm, a fluorescent
                          tube's mercury and europium lines) or a 2700–4000 K
                          blackbody spot, plus a dim D65 sky
========================  ====================================================

Under the line lamp the color noise is strong; under the blackbody it is weak and a
texture's chroma detail is most of what a chroma estimate can get wrong. It is an
evaluation family (``usage: evaluation``), kept out of the default config; see
docs/decisions.md, "Chroma transfer: albedo demodulated". In ``aux`` mode (RGB variant)
the lights become their RGB counterparts and the textures are the albedo as they are.
"""

from __future__ import annotations

import numpy as np

from specdenoise.scenes import register
from specdenoise.scenes.materials import blackbody_spectrum, line_spectrum, rectangle, transform

TILE_PX = 8
CAMERA = {
    "target": [0.0, -0.5, 0.0],
    "radius": 4.2,
    "azimuth": [-35.0, 35.0],
    "elevation": [8.0, 30.0],
    "fov": 45.0,
}


def mosaic(rng: np.random.Generator, tiles: int, saturation: float):
    """A Mitsuba bitmap of tiles×tiles random colors (linear, 0.05–0.85, desaturated
    toward their gray by ``saturation``), each tile ``TILE_PX`` px wide."""
    import mitsuba as mi

    colors = rng.uniform(0.05, 0.85, (tiles, tiles, 3))
    gray = colors.mean(axis=-1, keepdims=True)
    colors = gray + saturation * (colors - gray)
    pixels = np.repeat(np.repeat(colors, TILE_PX, axis=0), TILE_PX, axis=1)
    return mi.Bitmap(pixels.astype(np.float32))


def texture(rng, tiles: int, saturation: float, filtering: str, repeat: float = 1.0) -> dict:
    return {
        "type": "bitmap",
        "bitmap": mosaic(rng, tiles, saturation),
        "filter_type": filtering,
        "to_uv": transform().scale([repeat, repeat, 1.0]),
    }


def light(rng: np.random.Generator, line_lamp: bool, mode: str) -> dict:
    """The scene's light and its sky."""
    t = transform
    if mode == "aux":
        sky = {"type": "constant", "radiance": {"type": "rgb", "value": [0.02, 0.02, 0.02]}}
    else:
        sky = {"type": "constant", "radiance": {"type": "d65", "scale": 0.02}}
    if line_lamp:
        powers = [3000.0 * float(rng.uniform(0.7, 1.3)) for _ in range(3)]
        lamp = rectangle(
            t().translate([float(rng.uniform(-1, 1)), 1.8, 0.5]).rotate([1, 0, 0], 90).scale(0.3),
            {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0, 0, 0]}},
            {"type": "area", "radiance": line_spectrum([436, 546, 611], powers)},
        )
        return {"lamp": lamp, "sky": sky}
    spot = {
        "type": "spot",
        "to_world": t().look_at(
            origin=[float(rng.uniform(-2, 2)), 2.5, 1.5], target=[0, -1, 0], up=[0, 1, 0]
        ),
        "cutoff_angle": 35.0,
        "intensity": blackbody_spectrum(float(rng.uniform(2700.0, 4000.0)), 60.0),
    }
    return {"spot": spot, "sky": sky}


@register(
    "textured",
    "textured floor, wall and ball in an open set; a line lamp or a blackbody spot",
    camera=CAMERA,
    procedural=True,
)
def build(mode: str, variation: int = 0) -> dict:
    rng = np.random.default_rng(variation)
    t = transform
    scene = {
        "floor": rectangle(
            t().translate([0, -1, 0]).rotate([1, 0, 0], -90).scale(4),
            {"type": "diffuse", "reflectance": texture(rng, 12, 0.8, "nearest", repeat=3.0)},
        ),
        "wall": rectangle(
            t().translate([0, 1, -2.5]).scale([4, 2, 1]),
            {"type": "diffuse", "reflectance": texture(rng, 6, 0.5, "bilinear")},
        ),
        "ball": {
            "type": "sphere",
            "center": [-0.9, -0.55, 0.0],
            "radius": 0.45,
            "bsdf": {
                "type": "roughplastic",
                "diffuse_reflectance": texture(rng, 4, 1.0, "nearest"),
                "alpha": 0.15,
            },
        },
        "metal": {
            "type": "sphere",
            "center": [0.4, -0.6, -0.5],
            "radius": 0.4,
            "bsdf": {
                "type": "roughconductor",
                "material": str(rng.choice(["Cu", "Au", "Al"])),
                "alpha": float(rng.uniform(0.05, 0.3)),
            },
        },
        "glass": {
            "type": "sphere",
            "center": [1.2, -0.7, 0.6],
            "radius": 0.3,
            "bsdf": {"type": "dielectric", "int_ior": 1.5},
        },
        "box": {
            "type": "cube",
            "to_world": t().translate([0.0, -0.75, 1.0]).rotate([0, 1, 0], 30).scale(0.25),
            "bsdf": {
                "type": "diffuse",
                "reflectance": {"type": "rgb", "value": list(rng.uniform(0.1, 0.8, 3))},
            },
        },
    }
    # Even variations get the line lamp, odd ones the blackbody spot.
    return scene | light(rng, variation % 2 == 0, mode)
