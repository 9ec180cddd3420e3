"""Small helpers for building scene dicts: shapes, materials, spectra."""

from __future__ import annotations

import numpy as np


def transform():
    """Mitsuba's scalar 4×4 transform type (the variant must already be set)."""
    import mitsuba as mi

    return mi.ScalarTransform4f()


def diffuse(rgb) -> dict:
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": list(rgb)}}


def line_spectrum(lines_nm, powers, width_nm: float = 10.0) -> dict:
    """An ``irregular`` spectrum of narrow triangular emission lines (W·m⁻²·sr⁻¹·nm⁻¹)."""
    wavelengths, values = [360.0], [0.0]
    for center, power in sorted(zip(lines_nm, powers)):
        # Peak height so that the triangle integrates to ``power``.
        peak = 2.0 * power / width_nm
        wavelengths += [center - width_nm / 2, center, center + width_nm / 2]
        values += [0.0, peak, 0.0]
    wavelengths.append(830.0)
    values.append(0.0)
    return {
        "type": "irregular",
        "wavelengths": ", ".join(f"{w:g}" for w in wavelengths),
        "values": ", ".join(f"{v:g}" for v in values),
    }


def rectangle(to_world, bsdf: dict, emitter: dict | None = None) -> dict:
    shape = {"type": "rectangle", "to_world": to_world, "bsdf": bsdf}
    if emitter is not None:
        shape["emitter"] = emitter
    return shape


def box(center, size, bsdf: dict, rotate_y_deg: float = 0.0) -> dict:
    t = transform().translate(list(center)).rotate([0, 1, 0], rotate_y_deg)
    return {"type": "cube", "to_world": t.scale([s / 2 for s in size]), "bsdf": bsdf}


def room(size: float = 2.0, left=(0.63, 0.065, 0.05), right=(0.14, 0.45, 0.091), white=(0.75, 0.75, 0.75)):
    """An open-front Cornell-style room spanning [-1, 1]³ (scaled by ``size``/2), open towards +z."""
    h = size / 2
    t = transform
    return {
        "floor": rectangle(t().translate([0, -h, 0]).rotate([1, 0, 0], -90).scale(h), diffuse(white)),
        "ceiling": rectangle(t().translate([0, h, 0]).rotate([1, 0, 0], 90).scale(h), diffuse(white)),
        "back": rectangle(t().translate([0, 0, -h]).scale(h), diffuse(white)),
        "left": rectangle(t().translate([-h, 0, 0]).rotate([0, 1, 0], 90).scale(h), diffuse(left)),
        "right": rectangle(t().translate([h, 0, 0]).rotate([0, 1, 0], -90).scale(h), diffuse(right)),
    }


def np_vec(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)
