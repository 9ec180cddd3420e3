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


def room(
    size: float = 2.0, left=(0.63, 0.065, 0.05), right=(0.14, 0.45, 0.091), white=(0.75, 0.75, 0.75)
):
    """An open-front Cornell-style room spanning [-1, 1]³ (scaled by ``size``/2), open towards +z."""
    h = size / 2
    t = transform
    return {
        "floor": rectangle(
            t().translate([0, -h, 0]).rotate([1, 0, 0], -90).scale(h), diffuse(white)
        ),
        "ceiling": rectangle(
            t().translate([0, h, 0]).rotate([1, 0, 0], 90).scale(h), diffuse(white)
        ),
        "back": rectangle(t().translate([0, 0, -h]).scale(h), diffuse(white)),
        "left": rectangle(t().translate([-h, 0, 0]).rotate([0, 1, 0], 90).scale(h), diffuse(left)),
        "right": rectangle(
            t().translate([h, 0, 0]).rotate([0, 1, 0], -90).scale(h), diffuse(right)
        ),
    }


def triangular_prism(side: float, length: float, bsdf: dict, to_world=None):
    """A closed triangular prism (equilateral cross-section in x–y, extruded along z), outward faces."""
    import mitsuba as mi

    angles = np.radians([90.0, 210.0, 330.0])
    radius = side / np.sqrt(3.0)
    tri = np.stack([radius * np.cos(angles), radius * np.sin(angles) + radius / 2.0], axis=1)
    vertices = np.array([[x, y, z] for z in (-length / 2, length / 2) for x, y in tri])
    faces = [(0, 2, 1), (3, 4, 5)]
    for i in range(3):
        j = (i + 1) % 3
        faces += [(i, j, j + 3), (i, j + 3, i + 3)]
    centroid = vertices.mean(axis=0)
    oriented = []
    for f in faces:
        a, b, c = vertices[list(f)]
        outward = np.dot(np.cross(b - a, c - a), (a + b + c) / 3.0 - centroid) > 0
        oriented.append(f if outward else (f[0], f[2], f[1]))
    if to_world is not None:
        m = np.array(to_world.matrix, dtype=np.float64)
        vertices = (np.c_[vertices, np.ones(len(vertices))] @ m.T)[:, :3]
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    mesh = mi.Mesh("prism", len(vertices), len(oriented), props, False, False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(vertices.astype(np.float32).ravel())
    params["faces"] = mi.UInt32(np.array(oriented, dtype=np.uint32).ravel())
    params.update()
    return mesh


def np_vec(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


# --- Spectral reflectances ----------------------------------------------------

# Reflectance spectra are piecewise linear on this grid (Mitsuba's ``regular`` spectrum).
GRID_NM = np.arange(360.0, 831.0, 10.0)
# Fine grid on which colour integrals of piecewise-linear spectra are evaluated.
FINE_NM = np.arange(360.0, 830.5, 1.0)


def regular_spectrum(values) -> dict:
    """A ``regular`` spectrum dict sampled on :data:`GRID_NM`."""
    values = np_vec(values)
    if values.shape != GRID_NM.shape:
        raise ValueError(f"expected {GRID_NM.size} samples on 360–830 nm, got {values.shape}")
    return {
        "type": "regular",
        "wavelength_min": float(GRID_NM[0]),
        "wavelength_max": float(GRID_NM[-1]),
        "values": ", ".join(f"{v:.6g}" for v in values),
    }


def blackbody_spectrum(temperature_k: float, peak: float) -> dict:
    """Planck's spectral radiance shape at ``temperature_k``, scaled to ``peak`` at its maximum on 360–830 nm.

    Mitsuba's ``blackbody`` spectrum has no scale parameter and physical units
    (≈1e3–1e4 W·m⁻²·sr⁻¹·nm⁻¹ at 3000–6500 K), far from display range.
    """
    h, c, k = 6.62607015e-34, 2.99792458e8, 1.380649e-23
    lam = GRID_NM * 1e-9
    planck = 1.0 / (lam**5 * np.expm1(h * c / (lam * k * temperature_k)))
    return regular_spectrum(peak * planck / planck.max())


def _cie_xyz_bar(wavelengths_nm) -> np.ndarray:
    """CIE 1931 2° colour matching functions, (N, 3), from Mitsuba's tables."""
    import mitsuba as mi

    return np.array(
        mi.cie1931_xyz(mi.Float(np.asarray(wavelengths_nm, dtype=np.float32))), dtype=np.float64
    ).T


def _cie_d65(wavelengths_nm) -> np.ndarray:
    import mitsuba as mi

    return np.array(
        mi.cie_d65(mi.Float(np.asarray(wavelengths_nm, dtype=np.float32))), dtype=np.float64
    )


def illuminant_on_fine_grid(emitter_spectrum: dict | None) -> np.ndarray:
    """D65 (``None``) or an ``irregular`` spectrum dict (e.g. :func:`line_spectrum`) on :data:`FINE_NM`."""
    if emitter_spectrum is None:
        return _cie_d65(FINE_NM)
    w = np.array([float(x) for x in emitter_spectrum["wavelengths"].split(",")])
    v = np.array([float(x) for x in emitter_spectrum["values"].split(",")])
    return np.interp(FINE_NM, w, v, left=0.0, right=0.0)


def color_matrix(illuminant: np.ndarray) -> np.ndarray:
    """3×len(GRID_NM) matrix: grid reflectance samples → XYZ under ``illuminant`` (Y of white = 1)."""
    # Hat basis of the piecewise-linear interpolation, evaluated on the fine grid.
    hats = np.clip(
        1.0 - np.abs(FINE_NM[:, None] - GRID_NM[None, :]) / (GRID_NM[1] - GRID_NM[0]), 0.0, None
    )
    weighted = _cie_xyz_bar(FINE_NM) * illuminant[:, None]
    return (weighted.T @ hats) / weighted[:, 1].sum()


def reflectance_srgb(values, illuminant: np.ndarray | None = None) -> np.ndarray:
    """Linear sRGB (D65 white = 1) of a grid reflectance lit by ``illuminant`` (default D65)."""
    import mitsuba as mi

    illuminant = _cie_d65(FINE_NM) if illuminant is None else illuminant
    xyz = color_matrix(illuminant) @ np_vec(values)
    return np.array(mi.xyz_to_srgb(mi.ScalarColor3f(*xyz)), dtype=np.float64).reshape(3)


def spectral_paint(reflectance, mode: str) -> dict:
    """A diffuse paint of a grid reflectance spectrum; in ``aux`` mode its D65 sRGB color."""
    if mode == "aux":
        return diffuse(np.clip(reflectance_srgb(reflectance), 0.0, 1.0))
    return {"type": "diffuse", "reflectance": regular_spectrum(reflectance)}


def metameric_pair(
    base, lamp: dict, lo: float = 0.03, hi: float = 0.95
) -> tuple[np.ndarray, np.ndarray]:
    """Two reflectances with equal XYZ under D65 that differ under ``lamp``.

    The second adds to ``base`` a *metameric black*: a spectrum orthogonal to
    the three D65-weighted colour matching functions (so invisible under D65),
    made of bumps at the lamp's strongest lines (+ at the longest, − at the
    others), scaled as far as the [lo, hi] reflectance bounds allow.
    """
    base = np_vec(base)
    d65 = color_matrix(_cie_d65(FINE_NM))
    w = np.array([float(x) for x in lamp["wavelengths"].split(",")])
    v = np.array([float(x) for x in lamp["values"].split(",")])
    peaks = w[v > 0.5 * v.max()]
    bump = sum(
        (1.0 if p == peaks.max() else -1.0) * np.exp(-0.5 * ((GRID_NM - p) / 12.0) ** 2)
        for p in peaks
    )
    black = bump - d65.T @ np.linalg.solve(d65 @ d65.T, d65 @ bump)
    with np.errstate(divide="ignore"):
        up = np.where(black > 0, (hi - base) / black, np.inf)
        down = np.where(black < 0, (lo - base) / black, np.inf)
    scale = min(up.min(), down.min())
    if not scale > 0:
        raise ValueError("metameric_pair: base reflectance must lie strictly inside the bounds")
    return base, base + scale * black
