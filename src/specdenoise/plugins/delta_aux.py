"""Aux features seen through delta surfaces: ``delta_aux`` (RGB variants).

Mitsuba's ``aov`` integrator writes the first hit's albedo and normal. Behind glass or
in a mirror the first hit is the delta surface itself (a dielectric's albedo AOV is 0
and its normal varies smoothly), so the features show none of the edges of what the
pixel actually shows. This integrator follows delta reflections and refractions
and writes the first non-delta hit's albedo times the delta path's throughput (a gold
mirror tints what it reflects) and that hit's shading normal, as Open Image Denoise
recommends for specular surfaces. At a dielectric it always refracts (reflecting only
under total internal reflection) instead of choosing by Fresnel at random: the
features stay noise-free, and the chroma transfer's range weights, which they feed,
are hurt by noisy guides (docs/decisions.md). Depth stays the first
hit's distance along the camera ray, where the geometry is. Outputs, in this order:
albedo R, G, B, normal X, Y, Z, depth (all zero where the ray escapes).

=============  =====  ==========================================================
Parameter      Type   Description
=============  =====  ==========================================================
``max_depth``  int    delta events followed before the features are taken from
                      the surface reached (default 8)
=============  =====  ==========================================================
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

AOV_NAMES = ["albedo.R", "albedo.G", "albedo.B", "nn.X", "nn.Y", "nn.Z", "dd.Y"]


def only_delta(bsdf, active):
    """True where the BSDF has delta lobes and nothing else (glass, smooth mirrors).
    A thin sheet (a null, straight-through transmission: soap bubbles) keeps its own
    features: the interference colours it shows are at its own surface."""
    flags = bsdf.flags()
    delta = mi.has_flag(flags, mi.BSDFFlags.Delta)
    other = mi.has_flag(flags, mi.BSDFFlags.Smooth) | mi.has_flag(flags, mi.BSDFFlags.Null)
    return active & delta & ~other


class DeltaAuxIntegrator(mi.SamplingIntegrator):
    def __init__(self, props: mi.Properties) -> None:
        mi.SamplingIntegrator.__init__(self, props)
        self.max_depth = int(props.get("max_depth", 8))
        if self.max_depth < 0:
            raise ValueError(f"delta_aux: max_depth must be >= 0, got {self.max_depth}")

    def aov_names(self):
        return AOV_NAMES

    @dr.syntax
    def sample(self, scene, sampler, ray, medium=None, active=True):
        # Importance mode: a refraction's weight has no radiance's η² factor.
        ctx = mi.BSDFContext(mi.TransportMode.Importance)
        ray = mi.Ray3f(ray)
        active = mi.Bool(active)
        throughput = mi.Color3f(1.0)
        albedo = mi.Color3f(0.0)
        normal = mi.Vector3f(0.0)
        depth = mi.Float(0.0)
        bounces = mi.UInt32(0)
        first = mi.Bool(True)
        while dr.hint(active, label="delta_aux"):
            si = scene.ray_intersect(ray, active)
            hit = active & si.is_valid()
            depth = dr.select(first & hit, si.t, depth)
            first = mi.Bool(False)
            bsdf = si.bsdf(ray)
            follow = only_delta(bsdf, hit) & (bounces < self.max_depth)
            stop = hit & ~follow
            albedo = dr.select(stop, throughput * bsdf.eval_diffuse_reflectance(si, hit), albedo)
            normal = dr.select(stop, si.sh_frame.n, normal)
            # Lobe choice 1.0: Mitsuba's dielectrics reflect only where the reflectance is 1.
            sample, weight = bsdf.sample(ctx, si, 1.0, sampler.next_2d(follow), follow)
            throughput = dr.select(follow, throughput * mi.Color3f(weight), throughput)
            ray = si.spawn_ray(si.to_world(sample.wo))
            bounces += 1
            active = follow & dr.any(throughput > 0.0)
        aovs = [albedo.x, albedo.y, albedo.z, normal.x, normal.y, normal.z, depth]
        return mi.Spectrum(0.0), mi.Bool(True), aovs
