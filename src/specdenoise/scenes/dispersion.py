"""Dispersion: a flint-glass prism and a crown-glass sphere under a small bright white light.

Glass with a Cauchy index n(λ) = A + B/λ² splits white light: the prism throws
a rainbow caustic on the floor and the sphere shows coloured fringes at the
edges of the checkered wall seen through it. Mitsuba 3 has no dispersion: the
glass is the ``dispersive_dielectric`` plugin, which needs the ``hero_path``
integrator (see :mod:`specdenoise.plugins`). A caustic of a small light seen
through delta refractions is found only by paths that hit the light by chance,
so this scene is much noisier than the others at equal spp, and its hue noise
is mostly the hero collapse: each refracted path carries one wavelength.

In ``aux`` mode (RGB variant, no plugins) the glass is Mitsuba's ``dielectric``
at the glass's index at 589.3 nm (sodium D line), which gives the same albedo,
normals and depth.
"""

from specdenoise import plugins
from specdenoise.scenes import register
from specdenoise.scenes.materials import diffuse, rectangle, transform, triangular_prism

# Dense flint (SF-like) for a wide rainbow; BK7-like crown for the sphere.
FLINT = {"cauchy_a": 1.728, "cauchy_b": 13420.0}
CROWN = {"cauchy_a": 1.5046, "cauchy_b": 4200.0}
SODIUM_D_NM = 589.3


def glass(cauchy: dict, mode: str) -> dict:
    if mode == "aux":
        return {
            "type": "dielectric",
            "int_ior": cauchy["cauchy_a"] + cauchy["cauchy_b"] / SODIUM_D_NM**2,
            "ext_ior": 1.0,
        }
    return {"type": "dispersive_dielectric", **cauchy}


@register(
    "dispersion",
    "Flint prism and crown sphere under a small white light: rainbow caustic, coloured fringes (hero wavelength)",
    integrator={"type": "hero_path", "max_depth": 10},
    camera={
        "target": [0.1, -0.35, 0.0],
        "radius": 3.2,
        "azimuth": [-30.0, 30.0],
        "elevation": [15.0, 35.0],
        "fov": 45.0,
    },
)
def build(mode: str) -> dict:
    if mode != "aux":
        plugins.register()
    t = transform
    checker = {
        "type": "diffuse",
        "reflectance": {
            "type": "checkerboard",
            "color0": {"type": "rgb", "value": [0.05, 0.05, 0.05]},
            "color1": {"type": "rgb", "value": [0.8, 0.8, 0.8]},
            "to_uv": t().scale([6, 6, 1]),
        },
    }
    return {
        "floor": rectangle(
            t().translate([0, -1, 0]).rotate([1, 0, 0], -90).scale(2.5), diffuse((0.8, 0.8, 0.8))
        ),
        "back": rectangle(t().translate([0, 0.5, -1.2]).scale([2.5, 1.5, 1]), checker),
        "prism": triangular_prism(
            0.7, 1.2, glass(FLINT, mode), t().translate([-0.45, -1.0, -0.1]).rotate([0, 1, 0], 30)
        ),
        "sphere": {
            "type": "sphere",
            "center": [0.55, -0.6, 0.1],
            "radius": 0.4,
            "bsdf": glass(CROWN, mode),
        },
        # Small and bright (≈14° radius seen from the prism): caustics, and the main source of noise. A
        # smaller light gives sharper caustics but references that do not converge:
        # at r = 0.12 two 2048-spp references differed more than a 64-spp render did.
        "light": {
            "type": "sphere",
            "center": [-2.4, 0.9, -0.2],
            "radius": 0.6,
            "bsdf": diffuse((0, 0, 0)),
            "emitter": {"type": "area", "radiance": {"type": "d65", "scale": 14.0}},
        },
        "sky": {"type": "constant", "radiance": {"type": "d65", "scale": 0.08}},
    }
