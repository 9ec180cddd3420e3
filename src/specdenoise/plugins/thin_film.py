"""A thin dielectric film with Airy (two-beam-and-all-echoes) interference reflectance.

Free-standing (``substrate_ior`` = ``ext_ior``, a soap bubble): light is
reflected with R(λ, θ) or passes straight through with T = 1 − R (the film is
non-absorbing and infinitesimally thin, so the ray keeps its direction).
On a substrate (``substrate_ior`` > ``ext_ior``, an oil film on a dark
surface): R(λ, θ) is reflected and the transmitted part is absorbed.

R(λ) = |r|², r = (r₀₁ + r₁₂ e^{iδ}) / (1 + r₀₁ r₁₂ e^{iδ}), δ = 4π n₁ d cos θ₁ / λ,
averaged over s and p polarization. The thickness d varies linearly with the
surface's v coordinate from ``thickness_v0`` to ``thickness_v1`` nm (a bubble
drains: thin at the top).

No hero-wavelength collapse: both outgoing directions are the same for every
wavelength, so each lane's weight R(λⱼ)/P or T(λⱼ)/(1−P) is exact. The lobe is
chosen with P = the lane-average reflectance, so no lane is divided by a
probability much smaller than its own energy.

==================  ======  ====================================================
Parameter           Type    Description
==================  ======  ====================================================
``ext_ior``         float   index of the incident medium (default 1)
``film_ior``        float   index of the film (default 1.33, soapy water)
``substrate_ior``   float   index behind the film (default ``ext_ior``: free-standing)
``thickness_v0``    float   film thickness in nm at v = 0 (default 400)
``thickness_v1``    float   film thickness in nm at v = 1 (default ``thickness_v0``)
==================  ======  ====================================================
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from specdenoise.plugins.delta import DeltaBSDF


def airy_reflectance(cos_theta_0, wavelength_nm, thickness_nm, n0: float, n1: float, n2: float):
    """Unpolarized reflectance of a film (index n1, thickness d) between media n0 and n2 ≥ n0.

    Needs n1 ≥ n0 and n2 ≥ n0 (no total internal reflection from the incident side).
    """
    cos0 = dr.clip(dr.abs(cos_theta_0), 0.0, 1.0)
    sin0_sq = 1.0 - dr.square(cos0)
    cos1 = dr.safe_sqrt(1.0 - dr.square(n0 / n1) * sin0_sq)
    cos2 = dr.safe_sqrt(1.0 - dr.square(n0 / n2) * sin0_sq)
    cos_delta = dr.cos(4.0 * dr.pi * n1 * thickness_nm * cos1 / wavelength_nm)

    def ratio(num, den):
        return dr.select(dr.abs(den) > 1e-30, num / den, 0.0)

    rs01 = ratio(n0 * cos0 - n1 * cos1, n0 * cos0 + n1 * cos1)
    rp01 = ratio(n1 * cos0 - n0 * cos1, n1 * cos0 + n0 * cos1)
    rs12 = ratio(n1 * cos1 - n2 * cos2, n1 * cos1 + n2 * cos2)
    rp12 = ratio(n2 * cos1 - n1 * cos2, n2 * cos1 + n1 * cos2)

    def airy(a, b):
        ab = a * b
        num = dr.square(a) + dr.square(b) + 2.0 * ab * cos_delta
        # den = (1 − ab)² + 2ab(1 + cos δ) ≥ 0; it vanishes only at exact grazing with
        # d = 0, where the film is absent and R = 0.
        den = 1.0 + dr.square(ab) + 2.0 * ab * cos_delta
        return dr.clip(ratio(num, den), 0.0, 1.0)

    return 0.5 * (airy(rs01, rs12) + airy(rp01, rp12))


class ThinFilm(DeltaBSDF):
    def __init__(self, props: mi.Properties) -> None:
        mi.BSDF.__init__(self, props)
        self.ext_ior = float(props.get("ext_ior", 1.0))
        self.film_ior = float(props.get("film_ior", 1.33))
        self.substrate_ior = float(props.get("substrate_ior", self.ext_ior))
        self.thickness_v0 = float(props.get("thickness_v0", 400.0))
        self.thickness_v1 = float(props.get("thickness_v1", self.thickness_v0))
        if self.ext_ior <= 0 or self.film_ior < self.ext_ior or self.substrate_ior < self.ext_ior:
            raise ValueError(
                f"thin_film: need film_ior >= ext_ior > 0 and substrate_ior >= ext_ior "
                f"(got ext {self.ext_ior}, film {self.film_ior}, substrate {self.substrate_ior})"
            )
        if min(self.thickness_v0, self.thickness_v1) < 0:
            raise ValueError(
                f"thin_film: thicknesses must be >= 0 nm (got {self.thickness_v0}, {self.thickness_v1})"
            )
        self.free_standing = self.substrate_ior == self.ext_ior
        sides = mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
        components = [mi.BSDFFlags.DeltaReflection | sides]
        if self.free_standing:
            components.append(mi.BSDFFlags.DeltaTransmission | sides)
        self.m_components = components
        self.m_flags = components[0] if len(components) == 1 else components[0] | components[1]

    def reflectance(self, si):
        thickness = dr.lerp(self.thickness_v0, self.thickness_v1, si.uv.y)
        cos_theta = mi.Frame3f.cos_theta(si.wi)
        return mi.Spectrum(
            [
                airy_reflectance(
                    cos_theta,
                    si.wavelengths[j],
                    thickness,
                    self.ext_ior,
                    self.film_ior,
                    self.substrate_ior,
                )
                for j in range(mi.MI_WAVELENGTH_SAMPLES)
            ]
        )

    def sample(self, ctx, si, sample1, sample2, active=True):
        r = self.reflectance(si)
        has_reflection = ctx.is_enabled(mi.BSDFFlags.DeltaReflection, 0)
        has_transmission = self.free_standing and ctx.is_enabled(mi.BSDFFlags.DeltaTransmission, 1)
        if has_reflection and has_transmission:
            prob_reflect = (
                sum(r[j] for j in range(mi.MI_WAVELENGTH_SAMPLES)) / mi.MI_WAVELENGTH_SAMPLES
            )
        else:
            prob_reflect = mi.Float(1.0 if has_reflection else 0.0)
        reflect = sample1 < prob_reflect
        prob = dr.select(reflect, prob_reflect, 1.0 - prob_reflect)
        inv_prob = dr.select(prob > 0, dr.rcp(prob), 0.0)

        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = dr.select(reflect, mi.reflect(si.wi), -si.wi)
        bs.pdf = prob
        bs.eta = 1.0
        bs.sampled_component = dr.select(reflect, mi.UInt32(0), mi.UInt32(1))
        bs.sampled_type = dr.select(
            reflect,
            mi.UInt32(+mi.BSDFFlags.DeltaReflection),
            mi.UInt32(+mi.BSDFFlags.DeltaTransmission),
        )
        weight = dr.select(reflect, r, 1.0 - r) * inv_prob
        valid = active & (prob > 0) & (mi.Frame3f.cos_theta(si.wi) != 0)
        return bs, dr.select(valid, weight, 0.0)

    def traverse(self, callback):
        pass

    def to_string(self):
        return (
            f"ThinFilm[film_ior={self.film_ior}, substrate_ior={self.substrate_ior}, "
            f"thickness {self.thickness_v0}–{self.thickness_v1} nm]"
        )
