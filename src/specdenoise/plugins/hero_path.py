"""A path tracer for the hero-wavelength scheme, with a per-path *collapsed* flag.

Mitsuba's spectral variants trace ``MI_WAVELENGTH_SAMPLES`` (4) wavelengths per
path; lane 0 is the hero, and the others are stratified offsets of it, so
every lane has the same marginal distribution. A BSDF whose sampled direction
depends on λ (``hero_only`` attribute, e.g. a dispersive refraction) can follow
only the hero. The first such event zeroes the other lanes and multiplies the
hero by the lane count: the film averages lanes, and one lane then stands for
all of them. Later hero-only events need no scaling (the other lanes are
already zero); scaling at each of them would multiply the estimate by 4 per
refraction. Everything else — emitter sampling with power-heuristic MIS,
Russian roulette, ``max_depth`` semantics — follows the stock ``path``, so with
no hero-only BSDFs in the scene both integrators estimate the same image.

=============  =====  ==========================================================
Parameter      Type   Description
=============  =====  ==========================================================
``max_depth``  int    longest path, in segments (default 8; −1: no limit)
``rr_depth``   int    depth at which Russian roulette starts (default 5)
=============  =====  ==========================================================
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from specdenoise.plugins.dispersive import HERO_ONLY


def mis_weight(pdf_a, pdf_b):
    """Power heuristic, 0 where undefined (both densities 0 or infinite)."""
    a2, b2 = dr.square(pdf_a), dr.square(pdf_b)
    w = a2 / (a2 + b2)
    return dr.select(dr.isfinite(w), w, 0.0)


def collapse_to_hero(weight):
    """Zero every lane but the hero, which then stands for all of them."""
    lanes = mi.MI_WAVELENGTH_SAMPLES
    return mi.Spectrum([weight[0] * lanes] + [0.0] * (lanes - 1))


def max_lane(spectrum):
    m = spectrum[0]
    for j in range(1, mi.MI_WAVELENGTH_SAMPLES):
        m = dr.maximum(m, spectrum[j])
    return m


class HeroPathIntegrator(mi.SamplingIntegrator):
    def __init__(self, props: mi.Properties) -> None:
        mi.SamplingIntegrator.__init__(self, props)
        max_depth = int(props.get("max_depth", 8))
        if max_depth < -1 or max_depth == 0:
            raise ValueError(
                f"hero_path: max_depth must be -1 (unbounded) or >= 1, got {max_depth}"
            )
        self.max_depth = 0xFFFFFFFF if max_depth == -1 else max_depth
        self.rr_depth = int(props.get("rr_depth", 5))
        if self.rr_depth < 1:
            raise ValueError(f"hero_path: rr_depth must be >= 1, got {self.rr_depth}")

    @dr.syntax
    def sample(self, scene, sampler, ray, medium=None, active=True):
        bsdf_ctx = mi.BSDFContext()
        ray = mi.Ray3f(ray)
        L = mi.Spectrum(0.0)
        beta = mi.Spectrum(1.0)
        eta = mi.Float(1.0)
        depth = mi.UInt32(0)
        collapsed = mi.Bool(False)
        active = mi.Bool(active)
        si_prev = dr.zeros(mi.SurfaceInteraction3f)
        bsdf_pdf_prev = mi.Float(1.0)
        bsdf_delta_prev = mi.Bool(True)

        while dr.hint(active, label="hero_path"):
            si = scene.ray_intersect(
                ray, ray_flags=mi.RayFlags.All, coherent=depth == 0, active=active
            )
            bsdf = si.bsdf(ray)

            # Emission hit by the previous BSDF sample, MIS-weighted against emitter sampling.
            ds = mi.DirectionSample3f(scene, si=si, ref=si_prev)
            em_pdf = scene.pdf_emitter_direction(si_prev, ds, active & ~bsdf_delta_prev)
            mis = dr.select(bsdf_delta_prev, 1.0, mis_weight(bsdf_pdf_prev, em_pdf))
            L += dr.select(active, beta * mis * ds.emitter.eval(si, active), 0.0)

            active_next = active & (depth + 1 < self.max_depth) & si.is_valid()

            # Emitter sampling.
            active_em = active_next & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
            ds, em_weight = scene.sample_emitter_direction(
                si, sampler.next_2d(active_next), True, active_em
            )
            active_em &= ds.pdf != 0.0
            wo = si.to_local(ds.d)
            bsdf_val, bsdf_pdf = bsdf.eval_pdf(bsdf_ctx, si, wo, active_em)
            mis_em = dr.select(ds.delta, 1.0, mis_weight(ds.pdf, bsdf_pdf))
            L += dr.select(active_em, beta * mis_em * bsdf_val * em_weight, 0.0)

            # BSDF sampling; the first hero-only event collapses the path.
            bs, bsdf_weight = bsdf.sample(
                bsdf_ctx,
                si,
                sampler.next_1d(active_next),
                sampler.next_2d(active_next),
                active_next,
            )
            hero_only = (
                active_next & ~collapsed & (bsdf.eval_attribute_1(HERO_ONLY, si, active_next) > 0.0)
            )
            hero_only &= mi.has_flag(bs.sampled_type, mi.BSDFFlags.Transmission)
            bsdf_weight = dr.select(hero_only, collapse_to_hero(bsdf_weight), bsdf_weight)
            collapsed |= hero_only
            beta *= bsdf_weight
            eta *= bs.eta

            si_prev = si
            bsdf_pdf_prev = bs.pdf
            bsdf_delta_prev = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
            ray = si.spawn_ray(si.to_world(bs.wo))
            depth[active_next] += 1

            # Russian roulette, as in the stock path tracer.
            beta_max = max_lane(beta * dr.square(eta))
            rr_active = depth >= self.rr_depth
            rr_prob = dr.minimum(beta_max, 0.95)
            rr_continue = sampler.next_1d(active_next) < rr_prob
            beta = dr.select(rr_active, beta * dr.rcp(rr_prob), beta)
            active = active_next & (~rr_active | rr_continue) & (beta_max != 0.0)

        return L, mi.Bool(True), []

    def aov_names(self):
        return []

    def to_string(self):
        return f"HeroPathIntegrator[max_depth={self.max_depth}, rr_depth={self.rr_depth}]"
