"""A procedural family of rooms for training: every view is a different room.

Four hand-made scenes teach SRd those four scenes; a denoiser used on other renders
needs to have seen more kinds of color noise. Each view of ``random_rooms`` draws its
own room from the view's seed (:func:`build`'s ``variation``): wall paints, one light
and three to five objects, all from the library's phenomena:

========================  ====================================================
light (one of)            a 3–4-line lamp (blue, green and red lines, maybe
                          one more), a blackbody of 2500–9000 K,
                          or D65; its power spans a decade
objects (3–5 of)          diffuse boxes, rough-plastic spheres, measured
                          metals (Au, Cu, Ag, Al, Cr; smooth or GGX),
                          thin-film bubbles (Airy interference), smooth
                          random-spectrum paint panels, and under a line lamp
                          a metameric pair (equal under D65, not under it)
========================  ====================================================

``glass_rooms`` is the same family with dispersive glass added (one or two prisms
or spheres of a random Cauchy glass, from crown to dense flint) and, in half of the
rooms, a small bright light whose caustics the glass splits. It renders with the
``hero_path`` integrator: each path through glass collapses to one wavelength, the
color noise of ``dispersion``. ``random_rooms`` has no glass, so a model trained on
it alone never sees that noise; the hand-made ``dispersion`` scene is a different
arrangement (a flint prism and a crown sphere before a checkered wall) and stays out
of training either way. In ``aux`` mode (RGB variant) the materials become their RGB
counterparts, as in the hand-made scenes (bubbles: ``thindielectric``; spectral
paints: their D65 sRGB color; glass: ``dielectric`` at its sodium-D index).
"""

from __future__ import annotations

import numpy as np

from specdenoise import plugins
from specdenoise.scenes import register
from specdenoise.scenes.dispersion import glass
from specdenoise.scenes.materials import (
    GRID_NM,
    blackbody_spectrum,
    box,
    diffuse,
    line_spectrum,
    metameric_pair,
    rectangle,
    room,
    spectral_paint,
    transform,
    triangular_prism,
)

METALS = ("Au", "Cu", "Ag", "Al", "Cr")
SOAP_IOR = 1.33


def random_light(rng: np.random.Generator, gain: float = 1.0) -> tuple[dict, dict | None]:
    """(area emitter, its line spectrum or None): line lamp, blackbody or D65, its
    radiance spanning a decade, times ``gain``."""
    power = gain * float(np.exp(rng.uniform(np.log(0.5), np.log(5.0))))
    kind = rng.choice(["lines", "blackbody", "d65"], p=[0.45, 0.35, 0.2])
    if kind == "lines":
        # One line in each of the blue, green and red bands (a tri-phosphor-like,
        # roughly white lamp), sometimes a fourth anywhere; 10-nm lines never overlap.
        lines = [rng.uniform(*band) for band in ((430.0, 470.0), (525.0, 565.0), (595.0, 640.0))]
        if rng.random() < 0.5:
            extra = rng.uniform(420.0, 680.0)
            if min(abs(extra - line) for line in lines) > 12.0:
                lines.append(extra)
        # cornell_lamp's near-white powers (1800, 1500, 1100), each varied by ±40 %.
        white = [1800.0, 1500.0, 1100.0, 700.0][: len(lines)]
        powers = power * np.array(white) * rng.uniform(0.6, 1.4, len(lines))
        spectrum = line_spectrum(lines, powers)
        return {"type": "area", "radiance": spectrum}, spectrum
    if kind == "blackbody":
        kelvin = float(rng.uniform(2500.0, 9000.0))
        return {"type": "area", "radiance": blackbody_spectrum(kelvin, 10.0 * power)}, None
    return {"type": "area", "radiance": {"type": "d65", "scale": 5.0 * power}}, None


def random_paint_spectrum(rng: np.random.Generator) -> np.ndarray:
    """A smooth reflectance on GRID_NM: a base plus two Gaussian bumps, in [0.03, 0.9]."""
    spectrum = np.full(GRID_NM.shape, rng.uniform(0.05, 0.4))
    for _ in range(2):
        centre, width = rng.uniform(400.0, 700.0), rng.uniform(20.0, 80.0)
        spectrum += rng.uniform(-0.3, 0.6) * np.exp(-0.5 * ((GRID_NM - centre) / width) ** 2)
    return np.clip(spectrum, 0.03, 0.9)


def random_object(kind: str, rng: np.random.Generator, mode: str) -> dict:
    """One object resting on the floor, at a random place in the room."""
    x, z = float(rng.uniform(-0.65, 0.65)), float(rng.uniform(-0.65, 0.5))
    radius = float(rng.uniform(0.15, 0.35))
    sphere = {"type": "sphere", "center": [x, -1.0 + radius, z], "radius": radius}
    if kind == "box":
        size = rng.uniform(0.25, 0.6, 3) * np.array([1.0, 2.0, 1.0])
        return box(
            (x, -1.0 + size[1] / 2, z),
            tuple(size),
            diffuse(rng.uniform(0.05, 0.9, 3)),
            float(rng.uniform(-40.0, 40.0)),
        )
    if kind == "plastic":
        return sphere | {
            "bsdf": {
                "type": "roughplastic",
                "diffuse_reflectance": {"type": "rgb", "value": list(rng.uniform(0.05, 0.9, 3))},
                "alpha": float(rng.uniform(0.05, 0.4)),
            }
        }
    if kind == "metal":
        material = str(rng.choice(METALS))
        if rng.random() < 0.4:
            return sphere | {"bsdf": {"type": "conductor", "material": material}}
        alpha = float(rng.uniform(0.03, 0.35))
        return sphere | {
            "bsdf": {
                "type": "roughconductor",
                "material": material,
                "distribution": "ggx",
                "alpha": alpha,
            }
        }
    if kind == "bubble":
        thick = sorted(rng.uniform(150.0, 1200.0, 2))[::-1]
        # Sphere v runs along local z: rotate it to world y so thickness varies with height.
        to_world = transform().translate(sphere["center"]).rotate([1, 0, 0], -90).scale(radius)
        if mode == "aux":
            bsdf = {"type": "thindielectric", "int_ior": SOAP_IOR, "ext_ior": 1.0}
        else:
            bsdf = {
                "type": "thin_film",
                "film_ior": SOAP_IOR,
                "thickness_v0": float(thick[0]),
                "thickness_v1": float(thick[1]),
            }
        return {"type": "sphere", "to_world": to_world, "bsdf": bsdf}
    if kind == "paint":
        return sphere | {"bsdf": spectral_paint(random_paint_spectrum(rng), mode)}
    raise ValueError(f"unknown object kind {kind!r}")


ROOM_CAMERA = {
    "target": [0.0, -0.3, 0.0],
    "radius": 3.5,
    "azimuth": [-25.0, 25.0],
    "elevation": [0.0, 25.0],
    "fov": 44.0,
}


def random_room(rng: np.random.Generator, mode: str) -> dict:
    """Walls, one light, 3–5 objects and (under a line lamp) a metameric pair."""
    scene = room(
        left=tuple(rng.uniform(0.05, 0.8, 3)),
        right=tuple(rng.uniform(0.05, 0.8, 3)),
        white=tuple(rng.uniform(0.4, 0.8) * rng.uniform(0.85, 1.0, 3)),
    )
    emitter, lines = random_light(rng)
    half_size = rng.uniform(0.15, 0.45, 2)
    scene["lamp"] = rectangle(
        transform()
        .translate([float(rng.uniform(-0.4, 0.4)), 0.99, float(rng.uniform(-0.4, 0.4))])
        .rotate([1, 0, 0], 90)
        .scale([float(half_size[0]), float(half_size[1]), 1.0]),
        diffuse((0, 0, 0)),
        emitter,
    )
    kinds = rng.choice(["box", "plastic", "metal", "bubble", "paint"], int(rng.integers(3, 6)))
    for i, kind in enumerate(kinds):
        scene[f"object_{i}"] = random_object(str(kind), rng, mode)
    if lines is not None:
        # Two panels on the back wall that look alike under D65 and differ under the lamp.
        for name, reflectance, x in zip(
            ("panel_a", "panel_b"),
            metameric_pair(random_paint_spectrum(rng).clip(0.1, 0.8), lines),
            (-0.3, 0.3),
            strict=True,
        ):
            scene[name] = rectangle(
                transform().translate([x, 0.4, -0.99]).scale([0.22, 0.22, 1]),
                spectral_paint(reflectance, mode),
            )
    return scene


def random_glass(rng: np.random.Generator, mode: str) -> dict:
    """A prism or a sphere of Cauchy glass between crown (BK7) and dense flint."""
    cauchy = {
        "cauchy_a": float(rng.uniform(1.50, 1.73)),
        "cauchy_b": float(rng.uniform(4000.0, 14000.0)),
    }
    x, z = float(rng.uniform(-0.6, 0.6)), float(rng.uniform(-0.6, 0.4))
    if rng.random() < 0.5:
        side, length = float(rng.uniform(0.35, 0.7)), float(rng.uniform(0.5, 1.0))
        to_world = transform().translate([x, -1.0, z]).rotate([0, 1, 0], float(rng.uniform(0, 360)))
        return triangular_prism(side, length, glass(cauchy, mode), to_world)
    radius = float(rng.uniform(0.15, 0.35))
    return {
        "type": "sphere",
        "center": [x, -1.0 + radius, z],
        "radius": radius,
        "bsdf": glass(cauchy, mode),
    }


ROOM_DESCRIPTION = "each view its own lights, paints, metals and thin films"


@register(
    "random_rooms",
    f"Procedural training rooms: {ROOM_DESCRIPTION}",
    integrator={"type": "path", "max_depth": 10},
    camera=ROOM_CAMERA,
    procedural=True,
)
def build(mode: str, variation: int = 0) -> dict:
    if mode != "aux":
        plugins.register()
    return random_room(np.random.default_rng(variation), mode)


@register(
    "glass_rooms",
    f"Procedural training rooms with dispersive glass: {ROOM_DESCRIPTION}, prisms and spheres (hero wavelength)",
    integrator={"type": "hero_path", "max_depth": 10},
    camera=ROOM_CAMERA,
    procedural=True,
)
def build_glass(mode: str, variation: int = 0) -> dict:
    if mode != "aux":
        plugins.register()
    rng = np.random.default_rng(variation)
    scene = random_room(rng, mode)
    for i in range(int(rng.integers(1, 3))):
        scene[f"glass_{i}"] = random_glass(rng, mode)
    if rng.random() < 0.5:
        # A small bright light high on one side: sharp caustics through the glass.
        emitter, _ = random_light(rng, gain=8.0)
        side = float(rng.choice([-1.0, 1.0]))
        scene["spot"] = {
            "type": "sphere",
            "center": [0.75 * side, float(rng.uniform(0.4, 0.8)), float(rng.uniform(-0.5, 0.5))],
            "radius": float(rng.uniform(0.08, 0.15)),
            "bsdf": diffuse((0, 0, 0)),
            "emitter": emitter,
        }
    return scene
