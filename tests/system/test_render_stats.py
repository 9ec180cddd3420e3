"""Statistical render tests of the custom plugins (dispersive glass, hero_path, thin film).

Like Mitsuba's own render tests: images are compared through their means and
variances, never byte by byte. Each configuration is rendered with K
independent seeds; pixels are averaged over 4×4 blocks, and every block and
channel gets a Welch t-test (scipy) of "same expected value". The family of
tests is corrected with Šidák: the hypothesis "the images agree" is rejected
when the smallest p-value is below 1 − (1 − α)^(1/N). On a rejection the test
writes the two mean images and the |t| map to the pytest tmp dir.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from specdenoise import color, exr
from specdenoise.variant import mitsuba

SIZE = 32
BLOCK = 4
SEEDS = 8
SPP = 64
ALPHA = 0.01


@pytest.fixture(scope="module")
def mi():
    mi = mitsuba("llvm_ad_spectral")
    from specdenoise import plugins

    plugins.register()
    return mi


def scene_dict(mi, objects: dict, integrator: dict, lights: dict) -> dict:
    return {
        "type": "scene",
        "integrator": integrator,
        "sensor": {
            "type": "perspective",
            "fov": 30.0,
            "to_world": mi.ScalarTransform4f().look_at(
                origin=[0, 0.6, 4], target=[0, -0.1, 0], up=[0, 1, 0]
            ),
            "film": {
                "type": "hdrfilm",
                "width": SIZE,
                "height": SIZE,
                "rfilter": {"type": "box"},
                "pixel_format": "rgb",
            },
            "sampler": {"type": "independent", "sample_count": SPP},
        },
        **objects,
        **lights,
    }


def lit_floor(mi) -> dict:
    """A diffuse floor, a small bright light (caustics) and a dim sky."""
    return {
        "floor": {
            "type": "rectangle",
            "to_world": mi.ScalarTransform4f()
            .translate([0, -0.8, 0])
            .rotate([1, 0, 0], -90)
            .scale(3),
            "bsdf": {"type": "diffuse"},
        },
        "light": {
            "type": "sphere",
            "center": [1, 2.5, 1],
            "radius": 0.3,
            "emitter": {"type": "area", "radiance": {"type": "d65", "scale": 20.0}},
        },
        "sky": {"type": "constant", "radiance": {"type": "d65", "scale": 0.2}},
    }


def white_furnace() -> dict:
    return {"sky": {"type": "constant", "radiance": {"type": "d65", "scale": 1.0}}}


def sphere(bsdf: dict) -> dict:
    return {"ball": {"type": "sphere", "radius": 0.8, "bsdf": bsdf}}


def renders(mi, scene: dict, first_seed: int) -> np.ndarray:
    """K independent renders, block-averaged: (K, SIZE/BLOCK, SIZE/BLOCK, 3)."""
    loaded = mi.load_dict(scene)
    images = []
    for k in range(SEEDS):
        img = np.array(mi.render(loaded, seed=first_seed + k), dtype=np.float64)[..., :3]
        images.append(img.reshape(SIZE // BLOCK, BLOCK, SIZE // BLOCK, BLOCK, 3).mean(axis=(1, 3)))
    out = np.stack(images)
    assert np.isfinite(out).all()
    return out


def welch_min_p(a: np.ndarray, b: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Smallest per-block p-value, the Šidák threshold, and the t map."""
    a, b = a.reshape(len(a), -1), b.reshape(len(b), -1)
    # Blocks identical in both (e.g. exact background) carry no test: drop them.
    varying = (a.std(axis=0) > 0) | (b.std(axis=0) > 0)
    t, p = stats.ttest_ind(a[:, varying], b[:, varying], axis=0, equal_var=False)
    threshold = 1.0 - (1.0 - ALPHA) ** (1.0 / varying.sum())
    return float(p.min()), threshold, t


def dump(tmp_path, name: str, a: np.ndarray, b: np.ndarray, t: np.ndarray) -> str:
    mean_a, mean_b = a.mean(axis=0), b.mean(axis=0)
    exr.write_rgb(tmp_path / f"{name}_candidate.exr", mean_a.astype(np.float32))
    exr.write_rgb(tmp_path / f"{name}_reference.exr", mean_b.astype(np.float32))
    np.save(tmp_path / f"{name}_t.npy", t)
    return f"images in {tmp_path}"


BUILTIN_GLASS = {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0}
NO_DISPERSION = {"type": "dispersive_dielectric", "cauchy_a": 1.5, "cauchy_b": 0.0}


@pytest.fixture(scope="module")
def builtin_reference(mi):
    """Built-in dielectric under the stock path tracer, K seeds."""
    return renders(
        mi,
        scene_dict(mi, sphere(BUILTIN_GLASS), {"type": "path", "max_depth": 8}, lit_floor(mi)),
        1000,
    )


def test_zero_dispersion_matches_builtin_dielectric(mi, builtin_reference, tmp_path):
    # With B = 0 every refraction still collapses to the hero, so this checks the
    # collapse weighting, not only the Fresnel terms.
    candidate = renders(
        mi,
        scene_dict(mi, sphere(NO_DISPERSION), {"type": "hero_path", "max_depth": 8}, lit_floor(mi)),
        2000,
    )
    min_p, threshold, t = welch_min_p(candidate, builtin_reference)
    print(
        f"B=0 vs built-in: min p = {min_p:.3g} (Šidák threshold {threshold:.3g}), max |t| = {np.abs(t).max():.2f}"
    )
    assert min_p > threshold, dump(tmp_path, "zero_dispersion", candidate, builtin_reference, t)
    np.testing.assert_allclose(candidate.mean(), builtin_reference.mean(), rtol=0.02)


def test_planted_per_refraction_gain_is_rejected(mi, builtin_reference, planted_bug_dielectric):
    """The same test rejects the classic bug: ×4 inside the BSDF at every refraction."""
    planted = {**NO_DISPERSION, "type": planted_bug_dielectric}
    buggy = renders(
        mi,
        scene_dict(mi, sphere(planted), {"type": "hero_path", "max_depth": 8}, lit_floor(mi)),
        3000,
    )
    min_p, threshold, t = welch_min_p(buggy, builtin_reference)
    ratio = buggy.mean() / builtin_reference.mean()
    print(
        f"planted bug: min p = {min_p:.3g} (threshold {threshold:.3g}), max |t| = {np.abs(t).max():.1f}, mean ratio {ratio:.2f}"
    )
    assert min_p < threshold
    assert ratio > 1.5


@pytest.fixture(scope="module")
def empty_furnace(mi):
    return renders(mi, scene_dict(mi, {}, {"type": "path", "max_depth": 8}, white_furnace()), 4000)


@pytest.mark.parametrize(
    "name, bsdf, integrator",
    [
        (
            "dispersive_glass",
            {"type": "dispersive_dielectric", "cauchy_a": 1.728, "cauchy_b": 13420.0},
            "hero_path",
        ),
        (
            "soap_film",
            {"type": "thin_film", "film_ior": 1.33, "thickness_v0": 100.0, "thickness_v1": 900.0},
            "path",
        ),
        (
            "soap_film_hero",
            {"type": "thin_film", "film_ior": 1.33, "thickness_v0": 100.0, "thickness_v1": 900.0},
            "hero_path",
        ),
    ],
)
def test_white_furnace_is_uniform(mi, empty_furnace, tmp_path, name, bsdf, integrator):
    """A non-absorbing object in a uniform white sky is invisible: every block ≈ the empty sky."""
    # Paths inside glass can bounce many times (total internal reflection): depth
    # must not truncate energy, Russian roulette keeps it unbiased.
    scene = scene_dict(
        mi, sphere(bsdf), {"type": integrator, "max_depth": 64, "rr_depth": 16}, white_furnace()
    )
    candidate = renders(mi, scene, 5000)
    min_p, threshold, t = welch_min_p(candidate, empty_furnace)
    level = candidate.mean() / empty_furnace.mean()
    print(
        f"furnace {name}/{integrator}: mean / sky = {level:.4f}, min p = {min_p:.3g} (threshold {threshold:.3g})"
    )
    assert min_p > threshold, dump(tmp_path, f"furnace_{name}", candidate, empty_furnace, t)
    assert abs(level - 1.0) < 0.01


def test_white_furnace_rejects_planted_bug(mi, empty_furnace, planted_bug_dielectric):
    scene = scene_dict(
        mi,
        sphere({**NO_DISPERSION, "type": planted_bug_dielectric}),
        {"type": "hero_path", "max_depth": 64, "rr_depth": 16},
        white_furnace(),
    )
    buggy = renders(mi, scene, 6000)
    min_p, threshold, _ = welch_min_p(buggy, empty_furnace)
    print(
        f"furnace planted bug: mean / sky = {buggy.mean() / empty_furnace.mean():.2f}, min p = {min_p:.3g}"
    )
    assert min_p < threshold


@pytest.mark.parametrize(
    "bsdf",
    [
        {"type": "dispersive_dielectric", "cauchy_a": 1.0, "cauchy_b": 0.0},  # index → 1
        {"type": "dispersive_dielectric", "cauchy_a": 1.5, "cauchy_b": 1e7},  # n(λ) up to ~80
        {"type": "dispersive_dielectric", "cauchy_a": 3.5, "cauchy_b": 4200.0},  # TIR-heavy
        {"type": "thin_film", "film_ior": 1.33, "thickness_v0": 0.0},  # film → 0
        {"type": "thin_film", "film_ior": 3.0, "substrate_ior": 3.0, "thickness_v0": 1e5},
    ],
)
def test_stiff_parameters_render_finite_non_negative_energy(mi, bsdf):
    # The sphere's silhouette gives grazing incidence in every image.
    scene = scene_dict(mi, sphere(bsdf), {"type": "hero_path", "max_depth": 16}, lit_floor(mi))
    image = np.array(mi.render(mi.load_dict(scene), spp=16, seed=7), dtype=np.float64)
    assert np.isfinite(image).all()
    # Single wavelengths may leave the sRGB gamut (negative channels), but BT.709
    # luminance is CIE Y (sRGB has BT.709 primaries), which no spectrum makes negative.
    luminance = color.luminance(image[..., :3])
    assert luminance.min() > -1e-4
    assert 0.0 < luminance.mean() < 10.0
