"""A smooth dielectric with a wavelength-dependent index of refraction (Cauchy's law).

n(λ) = A + B / λ² with λ in nm and B in nm² (BK7: A = 1.5046, B = 4200 nm²;
dense flint: A = 1.728, B = 13420 nm²). Reflection sends every wavelength the
same way, so its weight is evaluated per lane: R(λⱼ) / R(λ₀), the discrete
choice being made with the hero's Fresnel reflectance R(λ₀). Refraction bends
each wavelength differently, so the sampled direction belongs to the hero
(lane 0) alone: the other lanes get weight 0 and the BSDF reports the
``hero_only`` attribute, telling :class:`~specdenoise.plugins.hero_path.HeroPathIntegrator`
to scale the hero by the lane count, once per path. Doing that scaling here,
at every refraction, is the classic bug (×4 per refraction under the stock
``path``); the tests plant it through the two hooks below
(``tests/conftest.py::planted_bug_dielectric``).

=============  ======  =========================================================
Parameter      Type    Description
=============  ======  =========================================================
``cauchy_a``   float   A of n(λ) = A + B/λ² (default 1.5046, BK7)
``cauchy_b``   float   B in nm² (default 4200, BK7; 0: no dispersion)
``ext_ior``    float   index of the exterior medium (default 1, vacuum)
=============  ======  =========================================================
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from specdenoise.plugins.delta import DeltaBSDF

HERO_ONLY = "hero_only"


class DispersiveDielectric(DeltaBSDF):
    def __init__(self, props: mi.Properties) -> None:
        mi.BSDF.__init__(self, props)
        self.cauchy_a = float(props.get("cauchy_a", 1.5046))
        self.cauchy_b = float(props.get("cauchy_b", 4200.0))
        self.ext_ior = float(props.get("ext_ior", 1.0))
        if self.cauchy_a <= 0 or self.cauchy_b < 0 or self.ext_ior <= 0:
            raise ValueError(
                f"dispersive_dielectric: need cauchy_a > 0, cauchy_b >= 0, ext_ior > 0 "
                f"(got {self.cauchy_a}, {self.cauchy_b}, {self.ext_ior})"
            )
        reflection = mi.BSDFFlags.DeltaReflection | mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
        transmission = (
            mi.BSDFFlags.DeltaTransmission
            | mi.BSDFFlags.FrontSide
            | mi.BSDFFlags.BackSide
            | mi.BSDFFlags.NonSymmetric
        )
        self.m_components = [reflection, transmission]
        self.m_flags = reflection | transmission

    def index(self, wavelengths):
        """Relative index of refraction (interior / exterior) for each wavelength lane."""
        return (self.cauchy_a + self.cauchy_b / dr.square(wavelengths)) / self.ext_ior

    def sample(self, ctx, si, sample1, sample2, active=True):
        lanes = mi.MI_WAVELENGTH_SAMPLES
        cos_theta_i = mi.Frame3f.cos_theta(si.wi)
        eta = self.index(si.wavelengths)
        fresnel = [mi.fresnel(cos_theta_i, eta[j]) for j in range(lanes)]
        r_hero, cos_theta_t, eta_it, eta_ti = fresnel[0]

        has_reflection = ctx.is_enabled(mi.BSDFFlags.DeltaReflection, 0)
        has_transmission = ctx.is_enabled(mi.BSDFFlags.DeltaTransmission, 1)
        if has_reflection and has_transmission:
            prob_reflect = r_hero
        else:
            prob_reflect = mi.Float(1.0 if has_reflection else 0.0)
        reflect = sample1 <= prob_reflect
        if not has_transmission:
            reflect = mi.Bool(True)
        if not has_reflection:
            reflect = mi.Bool(False)
        # Each lobe's probability is the hero's; a lobe's per-lane weight is its
        # energy at that lane divided by that probability.
        prob = dr.select(reflect, prob_reflect, 1.0 - prob_reflect)
        inv_prob = dr.select(prob > 0, dr.rcp(prob), 0.0)

        reflect_weight = mi.Spectrum([fresnel[j][0] for j in range(lanes)]) * inv_prob
        transmit_hero = (1.0 - r_hero) * inv_prob
        if ctx.mode == mi.TransportMode.Radiance:
            transmit_hero *= dr.square(eta_ti)
        gain = self.refraction_gain(lanes)
        if gain != 1:
            transmit_hero *= gain
        transmit_weight = mi.Spectrum([transmit_hero] + [0.0] * (lanes - 1))

        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = dr.select(reflect, mi.reflect(si.wi), mi.refract(si.wi, cos_theta_t, eta_ti))
        bs.pdf = prob
        bs.eta = dr.select(reflect, 1.0, eta_it)
        bs.sampled_component = dr.select(reflect, mi.UInt32(0), mi.UInt32(1))
        bs.sampled_type = dr.select(
            reflect,
            mi.UInt32(+mi.BSDFFlags.DeltaReflection),
            mi.UInt32(+mi.BSDFFlags.DeltaTransmission),
        )
        weight = dr.select(reflect, reflect_weight, transmit_weight)
        valid = active & (prob > 0)
        return bs, dr.select(valid, weight, 0.0)

    # Hooks that a test subclass overrides to plant the classic bug: scale the hero by
    # the lane count at every refraction, and say no collapse is needed.
    def refraction_gain(self, lanes: int) -> float:
        return 1.0

    def collapses_to_hero(self) -> bool:
        return True

    def has_attribute(self, name, active=True):
        return name == HERO_ONLY

    def eval_attribute_1(self, name, si, active=True):
        hero_only = name == HERO_ONLY and self.collapses_to_hero()
        return mi.Float(1.0 if hero_only else 0.0)

    def traverse(self, callback):
        pass

    def to_string(self):
        return f"DispersiveDielectric[cauchy_a={self.cauchy_a}, cauchy_b={self.cauchy_b} nm², ext_ior={self.ext_ior}]"
