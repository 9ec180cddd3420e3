"""Measured metals: smooth and rough spectral conductors under a warm blackbody light.

Mitsuba's named materials (``Au``, ``Cu``, ``Ag``, ``Al``, ``Cr``) carry
measured complex indices η(λ) + iκ(λ); their Fresnel reflectance varies with
wavelength and angle (gold and copper redden towards normal incidence,
whiten at grazing). Under a 3200 K blackbody the spectral product of light and
reflectance decides each metal's hue. Rough metals (GGX) spread the highlight
and average more wavelengths per pixel; smooth ones mirror the room. Built-in
``conductor``/``roughconductor`` work in the RGB aux variant too.
"""

from specdenoise.scenes import register
from specdenoise.scenes.materials import blackbody_spectrum, diffuse, rectangle, room, transform

BLACKBODY_K = 3200.0
METALS = (
    # (material, roughness (None: smooth), centre)
    ("Au", None, (-0.55, -0.65, 0.2)),
    ("Cu", 0.12, (0.0, -0.65, -0.35)),
    ("Ag", 0.04, (0.55, -0.65, 0.2)),
    ("Al", 0.3, (0.0, -0.7, 0.55)),
)


def metal(material: str, alpha: float | None) -> dict:
    if alpha is None:
        return {"type": "conductor", "material": material}
    return {"type": "roughconductor", "material": material, "distribution": "ggx", "alpha": alpha}


@register(
    "metals",
    "Gold, copper, silver and aluminium spheres (smooth and rough) under a 3200 K blackbody light",
    camera={
        "target": [0.0, -0.55, 0.0],
        "radius": 3.0,
        "azimuth": [-18.0, 18.0],
        "elevation": [8.0, 28.0],
        "fov": 40.0,
    },
)
def build(mode: str) -> dict:
    scene = room(left=(0.2, 0.3, 0.7), right=(0.7, 0.7, 0.2))
    scene["lamp"] = rectangle(
        transform().translate([0, 0.99, 0]).rotate([1, 0, 0], 90).scale(0.35),
        diffuse((0, 0, 0)),
        {"type": "area", "radiance": blackbody_spectrum(BLACKBODY_K, 12.0)},
    )
    for material, alpha, center in METALS:
        radius = 0.3 if material != "Al" else 0.25
        scene[f"sphere_{material}"] = {
            "type": "sphere",
            "center": list(center),
            "radius": radius,
            "bsdf": metal(material, alpha),
        }
    return scene
