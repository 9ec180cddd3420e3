"""The custom BSDFs and the hero collapse, evaluated directly at chosen configurations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from specdenoise.variant import mitsuba

mi = mitsuba("llvm_ad_spectral")
import drjit as dr

from specdenoise import plugins
from specdenoise.plugins.dispersive import HERO_ONLY
from specdenoise.plugins.hero_path import collapse_to_hero
from specdenoise.plugins.thin_film import airy_reflectance

plugins.register()
VARIANT = mi.variant()
WAVELENGTHS = (450.0, 520.0, 600.0, 680.0)


@pytest.fixture(autouse=True)
def registered_variant():
    """The variant the plugins were registered in at import: a test of another module run
    since then may have switched Mitsuba's global variant."""
    if mi.variant() != VARIANT:
        mi.set_variant(VARIANT)


def interaction(cos_theta: float, wavelengths=WAVELENGTHS, v: float = 0.5):
    si = dr.zeros(mi.SurfaceInteraction3f)
    sin_theta = float(np.sqrt(max(0.0, 1.0 - cos_theta**2)))
    si.wi = mi.Vector3f(sin_theta, 0.0, float(cos_theta))
    si.wavelengths = mi.Spectrum(*wavelengths)
    si.uv = mi.Point2f(0.5, v)
    return si


def sample(bsdf_dict: dict, cos_theta: float, u: float, **kw):
    bsdf = mi.load_dict(bsdf_dict)
    bs, weight = bsdf.sample(
        mi.BSDFContext(), interaction(cos_theta, **kw), mi.Float(u), mi.Point2f(0.5, 0.5)
    )
    return bs, np.array(weight, dtype=np.float64).ravel(), bsdf


def np1(x) -> float:
    return float(np.array(x).ravel()[0])


def test_register_is_idempotent():
    plugins.register()
    plugins.register()
    assert mi.load_dict({"type": "dispersive_dielectric"}) is not None


def test_cauchy_index_falls_with_wavelength():
    bsdf = mi.load_dict({"type": "dispersive_dielectric", "cauchy_a": 1.728, "cauchy_b": 13420.0})
    n = np.array(bsdf.index(mi.Spectrum(*WAVELENGTHS))).ravel()
    np.testing.assert_allclose(n, 1.728 + 13420.0 / np.square(WAVELENGTHS), rtol=1e-6)
    assert np.all(np.diff(n) < 0)


def test_transmission_keeps_only_the_hero_and_is_unscaled():
    bs, weight, bsdf = sample(
        {"type": "dispersive_dielectric", "cauchy_a": 1.5, "cauchy_b": 0.0}, 0.8, 0.99
    )
    assert mi.has_flag(int(np1(bs.sampled_type)), mi.BSDFFlags.DeltaTransmission)
    # Radiance transport: (1 − R)/(1 − R) · η_ti² on the hero; nothing on the other lanes.
    np.testing.assert_allclose(weight, [1 / 1.5**2, 0, 0, 0], rtol=1e-5)
    assert np1(bsdf.eval_attribute_1(HERO_ONLY, interaction(0.8))) == 1.0


def test_planted_bug_scales_inside_the_bsdf_and_hides_itself(planted_bug_dielectric):
    d = {"type": planted_bug_dielectric, "cauchy_a": 1.5, "cauchy_b": 0.0}
    _, weight, bsdf = sample(d, 0.8, 0.99)
    np.testing.assert_allclose(weight[0], 4 / 1.5**2, rtol=1e-5)
    assert np1(bsdf.eval_attribute_1(HERO_ONLY, interaction(0.8))) == 0.0


def test_reflection_weights_are_per_lane_fresnel_over_hero_fresnel():
    d = {"type": "dispersive_dielectric", "cauchy_a": 1.6, "cauchy_b": 30000.0}
    bs, weight, bsdf = sample(d, 0.5, 0.0)
    assert mi.has_flag(int(np1(bs.sampled_type)), mi.BSDFFlags.DeltaReflection)
    n = np.array(bsdf.index(mi.Spectrum(*WAVELENGTHS))).ravel()
    fresnel = np.array([np1(mi.fresnel(mi.Float(0.5), mi.Float(float(e)))[0]) for e in n])
    np.testing.assert_allclose(weight, fresnel / fresnel[0], rtol=1e-5)
    assert weight[0] == pytest.approx(1.0)


def test_total_internal_reflection_reflects_every_lane_fully():
    # From inside (cos < 0) at 80° off the normal: sin = 0.98 > 1/n for n ≈ 1.5.
    bs, weight, _ = sample({"type": "dispersive_dielectric"}, -0.17, 0.999)
    assert mi.has_flag(int(np1(bs.sampled_type)), mi.BSDFFlags.DeltaReflection)
    np.testing.assert_allclose(weight, 1.0, rtol=1e-5)


@pytest.mark.parametrize(
    "cauchy_a, cauchy_b, cos_theta",
    [
        (1.0, 0.0, 0.7),
        (1.0 + 1e-7, 0.0, 0.7),
        (1.5, 1e7, 0.7),
        (1.5, 4200.0, 1e-7),
        (1.5, 4200.0, -1e-7),
        (1.5, 4200.0, 0.0),
        (1.5, 4200.0, 1.0),
        (1.5, 4200.0, -1.0),
    ],
)
@pytest.mark.parametrize("u", [0.0, 0.5, 0.999999])
def test_dispersive_extremes_are_finite_and_non_negative(cauchy_a, cauchy_b, cos_theta, u):
    bs, weight, _ = sample(
        {"type": "dispersive_dielectric", "cauchy_a": cauchy_a, "cauchy_b": cauchy_b}, cos_theta, u
    )
    assert np.isfinite(weight).all() and (weight >= 0).all()
    assert np.isfinite(np.array(bs.wo)).all() and np.isfinite(np1(bs.pdf))


def test_index_one_never_reflects():
    _, weight, _ = sample(
        {"type": "dispersive_dielectric", "cauchy_a": 1.0, "cauchy_b": 0.0}, 0.7, 1e-6
    )
    np.testing.assert_allclose(weight, [1.0, 0, 0, 0], rtol=1e-6)


def test_collapse_to_hero_multiplies_by_lane_count():
    w = collapse_to_hero(mi.Spectrum(0.5, 0.7, 0.9, 0.1))
    np.testing.assert_allclose(np.array(w).ravel(), [0.5 * mi.MI_WAVELENGTH_SAMPLES, 0, 0, 0])


def airy(cos0, lam, d, n0, n1, n2) -> float:
    return np1(
        airy_reflectance(
            mi.Float(float(cos0)),
            mi.Float(float(lam)),
            mi.Float(float(d)),
            float(n0),
            float(n1),
            float(n2),
        )
    )


def test_airy_zero_thickness_is_bare_interface():
    assert airy(1.0, 550.0, 0.0, 1.0, 1.33, 1.0) == pytest.approx(0.0, abs=1e-7)
    assert airy(1.0, 550.0, 0.0, 1.0, 1.47, 1.6) == pytest.approx(
        ((1 - 1.6) / (1 + 1.6)) ** 2, rel=1e-5
    )


def test_airy_quarter_wave_coating_cancels_reflection():
    n2 = 1.52
    n1 = np.sqrt(n2)
    assert airy(1.0, 550.0, 550.0 / (4 * n1), 1.0, n1, n2) == pytest.approx(0.0, abs=1e-6)
    # Half a wave: the film is "absent" again at that wavelength.
    assert airy(1.0, 550.0, 550.0 / (2 * n1), 1.0, n1, n2) == pytest.approx(
        ((1 - n2) / (1 + n2)) ** 2, rel=1e-4
    )


def test_airy_soap_film_peak_matches_two_beam_formula():
    # Normal incidence, n = 1.33: maxima where 2 n d = (m + 1/2) λ, with
    # R = 4r²/(1 + r²)², r = 0.33/2.33 (Airy sum of all echoes).
    r = 0.33 / 2.33
    d = 0.5 * 550.0 / (2 * 1.33)
    assert airy(1.0, 550.0, d, 1.0, 1.33, 1.0) == pytest.approx(
        4 * r**2 / (1 + r**2) ** 2, rel=1e-4
    )


@settings(max_examples=200, deadline=None)
@given(
    cos0=st.floats(0.0, 1.0),
    lam=st.floats(360.0, 830.0),
    d=st.floats(0.0, 5000.0),
    n1=st.floats(1.0, 3.0),
    n2=st.floats(1.0, 3.0),
)
def test_airy_is_a_reflectance(cos0, lam, d, n1, n2):
    r = airy(cos0, lam, d, 1.0, n1, n2)
    assert np.isfinite(r) and -1e-6 <= r <= 1.0 + 1e-6


@pytest.mark.parametrize("cos_theta", [1.0, 0.3, 1e-7, 0.0, -0.5])
@pytest.mark.parametrize("thickness", [0.0, 1e-3, 350.0, 5000.0])
def test_thin_film_sample_conserves_energy(cos_theta, thickness):
    d = {"type": "thin_film", "film_ior": 1.33, "thickness_v0": thickness}
    bsdf = mi.load_dict(d)
    si = interaction(cos_theta)
    r = np.array(bsdf.reflectance(si)).ravel()
    expected = np.zeros(4)
    for u in np.linspace(0.0, 0.999, 64):
        _, weight = bsdf.sample(mi.BSDFContext(), si, mi.Float(u), mi.Point2f(0.5, 0.5))
        w = np.array(weight).ravel()
        assert np.isfinite(w).all() and (w >= 0).all()
        expected += w / 64
    if cos_theta != 0.0:
        # E[weight] over the lobe choice = R + T = 1 per lane (stratified over u).
        np.testing.assert_allclose(expected, 1.0, atol=0.05)
    assert np.all((r >= 0) & (r <= 1))


def test_thin_film_rejects_unphysical_parameters():
    with pytest.raises(RuntimeError, match="film_ior"):
        mi.load_dict({"type": "thin_film", "film_ior": 0.9})
    with pytest.raises(RuntimeError, match="thickness"):
        mi.load_dict({"type": "thin_film", "thickness_v0": -1.0})


def test_hero_path_rejects_bad_depth():
    with pytest.raises(RuntimeError, match="max_depth"):
        mi.load_dict({"type": "hero_path", "max_depth": 0})


def _trace_through_prism(wavelength_nm: float, theta1: float, cauchy: dict) -> np.ndarray:
    """Exit direction of a ray through the 60° prism of the dispersion scene, traced by
    Mitsuba with the plugin choosing transmission at both faces (hero = wavelength_nm)."""
    from specdenoise.scenes.materials import triangular_prism

    prism = triangular_prism(1.0, 2.0, {"type": "dispersive_dielectric", **cauchy})
    scene = mi.load_dict({"type": "scene", "prism": prism})
    r = 1.0 / np.sqrt(3.0)
    # The left face runs from (−0.866 r, 0) to the apex (0, 1.5 r): outward normal n,
    # tangent u toward the apex; the ray meets the face's midpoint at incidence theta1.
    n, u = np.array([-np.sqrt(3) / 2, 0.5, 0.0]), np.array([0.5, np.sqrt(3) / 2, 0.0])
    d = np.cos(theta1) * -n + np.sin(theta1) * u
    hit = np.array([-np.sqrt(3) / 4 * r, 0.75 * r, 0.0])
    lanes = mi.Spectrum(wavelength_nm, 500.0, 550.0, 650.0)
    origin = [float(c) for c in hit - 2.0 * d]
    ray = mi.Ray3f(mi.Point3f(*origin), mi.Vector3f(*[float(c) for c in d]), 0.0, lanes)
    for _ in range(2):  # enter, then leave
        si = scene.ray_intersect(ray)
        assert bool(np.array(si.is_valid())[0])
        bs, _ = si.bsdf().sample(mi.BSDFContext(), si, mi.Float(0.99), mi.Point2f(0.5, 0.5))
        assert mi.has_flag(int(np1(bs.sampled_type)), mi.BSDFFlags.DeltaTransmission)
        ray = si.spawn_ray(si.to_world(bs.wo))
        ray.wavelengths = lanes
    return np.array(ray.d).ravel()


@pytest.mark.parametrize("wavelength", [450.0, 520.0, 600.0, 680.0])
def test_each_wavelength_leaves_the_prism_where_snell_and_cauchy_say(wavelength):
    flint = {"cauchy_a": 1.728, "cauchy_b": 13420.0}  # the dispersion scene's prism
    theta1, apex = np.radians(60.0), np.radians(60.0)
    n = flint["cauchy_a"] + flint["cauchy_b"] / wavelength**2
    theta4 = np.arcsin(n * np.sin(apex - np.arcsin(np.sin(theta1) / n)))
    expected = theta1 + theta4 - apex  # the prism's deviation angle
    d_in = np.cos(theta1) * np.array([np.sqrt(3) / 2, -0.5, 0]) + np.sin(theta1) * np.array(
        [0.5, np.sqrt(3) / 2, 0]
    )
    d_out = _trace_through_prism(wavelength, theta1, flint)
    deviation = np.arccos(np.clip(np.dot(d_in, d_out), -1, 1))
    assert deviation == pytest.approx(expected, abs=1e-4)
    assert abs(d_out[2]) < 1e-6  # stays in the prism's cross-section plane


def test_blue_is_bent_more_than_red_by_the_dispersion_of_the_glass():
    flint = {"cauchy_a": 1.728, "cauchy_b": 13420.0}
    blue, red = (_trace_through_prism(w, np.radians(60.0), flint) for w in (450.0, 680.0))
    spread = np.degrees(np.arccos(np.clip(np.dot(blue, red), -1, 1)))
    # The flint prism fans 450–680 nm over ≈ 5.1° at 60° incidence (deviations of
    # 68.1° and 63.0° from Snell's law with n = 1.794 and 1.757); blue bends more.
    assert 4.9 < spread < 5.3
    assert blue[1] < red[1]  # the ray rises toward the apex; blue turns back down further
    # Without dispersion (B = 0) every wavelength leaves the same way.
    plain = {"cauchy_a": 1.728, "cauchy_b": 0.0}
    a, b = (_trace_through_prism(w, np.radians(60.0), plain) for w in (450.0, 680.0))
    np.testing.assert_allclose(a, b, atol=1e-6)
