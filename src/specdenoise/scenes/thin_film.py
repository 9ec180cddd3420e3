"""Thin-film interference: soap bubbles and an oil film on a dark floor tile.

Light reflected by the two faces of a film a few hundred nm thick interferes:
the Airy reflectance R(λ, θ) oscillates with wavelength, film thickness and
angle, which gives the bubbles' swirls of colour (thickness varies from top to
bottom as the film drains). The ``thin_film`` plugin evaluates R per
wavelength lane and sends all lanes the same way, so the stock ``path``
integrator renders it correctly (no hero collapse). In ``aux`` mode the
bubbles are Mitsuba's ``thindielectric`` (incoherent thin film) and the oil
tile a black ``plastic`` of the film's index.
"""

from specdenoise import plugins
from specdenoise.scenes import register
from specdenoise.scenes.materials import diffuse, rectangle, room, transform

SOAP_IOR = 1.33
OIL_IOR = 1.47
BUBBLES = (
    # (centre, radius, thickness at bottom / top, nm)
    ((-0.45, -0.35, 0.0), 0.38, (900.0, 250.0)),
    ((0.4, -0.15, -0.3), 0.45, (1200.0, 400.0)),
    ((0.35, -0.65, 0.45), 0.25, (600.0, 150.0)),
)


def bubble(thickness: tuple[float, float], mode: str) -> dict:
    if mode == "aux":
        return {"type": "thindielectric", "int_ior": SOAP_IOR, "ext_ior": 1.0}
    return {
        "type": "thin_film",
        "film_ior": SOAP_IOR,
        "thickness_v0": thickness[0],
        "thickness_v1": thickness[1],
    }


def oil(mode: str) -> dict:
    if mode == "aux":
        return {
            "type": "plastic",
            "int_ior": OIL_IOR,
            "diffuse_reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]},
        }
    return {
        "type": "thin_film",
        "film_ior": OIL_IOR,
        "substrate_ior": 1.6,
        "thickness_v0": 200.0,
        "thickness_v1": 900.0,
    }


@register(
    "thin_film",
    "Soap bubbles and an oil film: Airy thin-film interference colours (per-wavelength reflectance)",
    integrator={"type": "path", "max_depth": 12},
    camera={
        "target": [0.0, -0.3, 0.0],
        "radius": 3.2,
        "azimuth": [-13.0, 13.0],
        "elevation": [0.0, 22.0],
        "fov": 42.0,
    },
)
def build(mode: str) -> dict:
    if mode != "aux":
        plugins.register()
    t = transform
    scene = room(left=(0.05, 0.05, 0.05), right=(0.05, 0.05, 0.05), white=(0.6, 0.6, 0.6))
    scene["back"]["bsdf"] = diffuse((0.03, 0.03, 0.03))
    scene["lamp"] = rectangle(
        t().translate([0, 0.99, 0.2]).rotate([1, 0, 0], 90).scale([0.8, 0.5, 1]),
        diffuse((0, 0, 0)),
        {"type": "area", "radiance": {"type": "d65", "scale": 6.0}},
    )
    scene["oil"] = rectangle(
        t().translate([0, -0.995, 0.1]).rotate([1, 0, 0], -90).scale([0.9, 0.7, 1]), oil(mode)
    )
    for i, (center, radius, thickness) in enumerate(BUBBLES):
        # Sphere v runs along the local z axis: rotate it to world y so thickness varies with height.
        to_world = t().translate(list(center)).rotate([1, 0, 0], -90).scale(radius)
        scene[f"bubble_{i}"] = {
            "type": "sphere",
            "to_world": to_world,
            "bsdf": bubble(thickness, mode),
        }
    return scene
