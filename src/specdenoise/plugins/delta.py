"""Base class of the BSDFs made only of Dirac lobes (perfect reflection and refraction):
``sample`` is their whole story; evaluating or asking the density of any given
direction pair gives zero, as for Mitsuba's built-in ``dielectric``."""

from __future__ import annotations

import mitsuba as mi


class DeltaBSDF(mi.BSDF):
    def eval(self, ctx, si, wo, active=True):
        return mi.Spectrum(0.0)

    def pdf(self, ctx, si, wo, active=True):
        return mi.Float(0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        return mi.Spectrum(0.0), mi.Float(0.0)
