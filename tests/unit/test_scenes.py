"""The scene library: every scene loads and renders in its variant and in aux mode; spectra are right."""

from __future__ import annotations

import numpy as np
import pytest

from specdenoise.errors import SpecdenoiseError
from specdenoise.render import render
from specdenoise.scenes import SCENES, get_scene
from specdenoise.variant import mitsuba
from specdenoise.views import scene_cameras

LIBRARY = (
    "cornell_lamp",
    "dispersion",
    "glass_rooms",
    "metals",
    "random_rooms",
    "textured",
    "thin_film",
)
HERO_PATH = {"dispersion", "glass_rooms"}  # the scenes with dispersive glass


@pytest.mark.parametrize("name", LIBRARY)
def test_scene_is_registered_with_its_own_orbit(name):
    scene = get_scene(name)
    assert scene.variant.endswith("spectral")
    assert {"radius", "azimuth", "elevation", "target", "fov"} <= set(scene.camera)
    assert len(scene_cameras(scene.camera, {"count": 3})) == 3


def test_each_scene_shows_a_different_phenomenon():
    assert len({get_scene(n).description for n in LIBRARY}) == len(LIBRARY)
    # Only the scenes with dispersive glass need the hero collapse.
    for name in LIBRARY:
        assert get_scene(name).integrator["type"] == ("hero_path" if name in HERO_PATH else "path")


@pytest.mark.parametrize("name", LIBRARY)
@pytest.mark.parametrize("role", ["noisy", "aux"])
def test_tiny_render_is_finite(name, role):
    cam = scene_cameras(get_scene(name).camera, {"count": 1})[0]
    channels, _, variant = render(name, cam, 8, 6, 2, seed=3, role=role)
    assert variant == ("llvm_ad_rgb" if role == "aux" else get_scene(name).variant)
    image = np.stack(list(channels.values()), axis=-1)
    assert image.shape[:2] == (6, 8)
    assert np.isfinite(image).all()
    if role == "aux":
        assert image.any()
    else:
        assert image.mean() > 0.005  # lit: the tonemapped preview is not black


def test_one_pixel_render_of_a_plugin_scene():
    cam = scene_cameras(get_scene("dispersion").camera, {"count": 1})[0]
    channels, _, _ = render("dispersion", cam, 1, 1, 4, seed=1, role="reference_a")
    assert sorted(channels) == ["B", "G", "R"]
    assert all(np.isfinite(c).all() and c.shape == (1, 1) for c in channels.values())


def test_plugin_bsdfs_are_swapped_for_builtins_in_aux_mode():
    mitsuba("llvm_ad_rgb")
    for name in ("dispersion", "thin_film"):
        types = set(_summary(get_scene(name).build("aux")).values())
        types = {b for _, b in types}
        assert not types & {"dispersive_dielectric", "thin_film"}, name


@pytest.fixture(scope="module")
def colour():
    mitsuba("llvm_ad_spectral")
    from specdenoise.scenes import cornell_lamp, materials

    lamp = materials.illuminant_on_fine_grid(
        materials.line_spectrum(cornell_lamp.LAMP_LINES_NM, cornell_lamp.LAMP_POWERS)
    )
    return materials, cornell_lamp, lamp


def test_paints_are_metamers_under_d65_but_not_under_the_lamp(colour):
    materials, cornell_lamp, lamp = colour
    a, b = cornell_lamp.paints()
    assert np.all((a >= 0.0) & (a <= 1.0) & (b >= 0.0) & (b <= 1.0))
    assert np.abs(a - b).max() > 0.2  # genuinely different spectra
    np.testing.assert_allclose(
        materials.reflectance_srgb(a), materials.reflectance_srgb(b), atol=1e-6
    )
    under_lamp = materials.reflectance_srgb(a, lamp), materials.reflectance_srgb(b, lamp)
    assert np.abs(under_lamp[0] - under_lamp[1]).max() > 0.2


def test_reflectance_srgb_of_white_is_white(colour):
    materials, _, _ = colour
    np.testing.assert_allclose(
        materials.reflectance_srgb(np.ones_like(materials.GRID_NM)), 1.0, atol=0.01
    )


def test_metameric_pair_needs_room_inside_the_bounds(colour):
    materials, cornell_lamp, _ = colour
    lamp = materials.line_spectrum(cornell_lamp.LAMP_LINES_NM, cornell_lamp.LAMP_POWERS)
    with pytest.raises(ValueError, match="bounds"):
        materials.metameric_pair(np.full(materials.GRID_NM.shape, 0.95), lamp)


def test_regular_spectrum_checks_its_length(colour):
    materials, _, _ = colour
    with pytest.raises(ValueError, match="samples"):
        materials.regular_spectrum([0.5, 0.5])


def test_blackbody_shape_peaks_where_wien_says(colour):
    materials, _, _ = colour
    spectrum = materials.blackbody_spectrum(6000.0, 2.0)
    values = np.array([float(v) for v in spectrum["values"].split(",")])
    assert values.max() == pytest.approx(2.0)
    peak_nm = materials.GRID_NM[values.argmax()]
    assert abs(peak_nm - 2.897771955e6 / 6000.0) <= 10.0


def test_prism_mesh_is_closed_and_outward(colour):
    materials, _, _ = colour
    mi = mitsuba("llvm_ad_spectral")
    mesh = materials.triangular_prism(1.0, 2.0, {"type": "diffuse"})
    assert mesh.face_count() == 8
    # Closed with outward faces: the divergence theorem gives the prism's volume.
    area = np.sqrt(3.0) / 4.0
    v = np.array(mi.traverse(mesh)["vertex_positions"]).reshape(-1, 3)
    f = np.array(mi.traverse(mesh)["faces"]).reshape(-1, 3)
    volume = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0
    assert volume == pytest.approx(area * 2.0, rel=1e-5)


def test_library_scenes_are_all_imported():
    assert set(LIBRARY) <= set(SCENES)


# --- The procedural training family ---------------------------------------------


def _summary(content: dict) -> dict:
    """Shape name → (shape type, BSDF type): what a room is made of, comparable across builds."""
    return {
        k: (v["type"], v.get("bsdf", {}).get("type"))
        for k, v in content.items()
        if isinstance(v, dict) and "type" in v
    }


def test_random_rooms_is_one_room_per_variation_and_the_same_room_again():
    mitsuba("llvm_ad_spectral")
    build = get_scene("random_rooms").build
    rooms = [build("spectral", v) for v in range(12)]
    assert repr(build("spectral", 5)) == repr(rooms[5])  # deterministic in its seed
    assert len({repr(r) for r in rooms}) == 12
    # Every light kind and several object kinds occur over a dozen rooms.
    lights = {next(iter(r["lamp"]["emitter"]["radiance"].values())) for r in rooms}
    assert lights == {"irregular", "regular", "d65"}
    kinds = {b for r in rooms for (_, b) in _summary(r).values()}
    assert {"roughconductor", "thin_film", "roughplastic", "diffuse"} <= kinds


def test_random_rooms_aux_mode_has_the_same_shapes_without_spectral_plugins():
    build = get_scene("random_rooms").build
    for variation in range(6):
        mitsuba("llvm_ad_spectral")
        spectral = _summary(build("spectral", variation))
        mitsuba("llvm_ad_rgb")
        aux = _summary(build("aux", variation))
        assert spectral.keys() == aux.keys()
        assert [s for s, _ in spectral.values()] == [s for s, _ in aux.values()]
        assert "thin_film" not in {b for _, b in aux.values()}


def test_random_rooms_views_render_different_rooms():
    scene = get_scene("random_rooms")
    assert scene.procedural and not get_scene("cornell_lamp").procedural
    cam = scene_cameras(scene.camera, {"count": 1})[0]
    a = render("random_rooms", cam, 16, 12, 4, seed=3, role="aux", variation=1)[0]
    b = render("random_rooms", cam, 16, 12, 4, seed=3, role="aux", variation=2)[0]
    assert not np.array_equal(a["albedo.R"], b["albedo.R"])


def test_a_variation_of_a_hand_made_scene_is_refused():
    cam = scene_cameras(get_scene("metals").camera, {"count": 1})[0]
    with pytest.raises(SpecdenoiseError, match="not procedural"):
        render("metals", cam, 4, 4, 1, seed=1, role="aux", variation=3)


# A prism is a Mesh object already loaded (its BSDF class printed), a sphere a dict.
_LOADED_BSDF = {"DispersiveDielectric": "dispersive_dielectric", "SmoothDielectric": "dielectric"}


def _glass_bsdfs(content: dict) -> list[str]:
    return [
        v["bsdf"]["type"] if isinstance(v, dict) else _LOADED_BSDF[str(v.bsdf()).split("[")[0]]
        for k, v in content.items()
        if k.startswith("glass_")
    ]


def test_glass_rooms_are_random_rooms_with_glass_added():
    mitsuba("llvm_ad_spectral")
    rooms, glass = get_scene("random_rooms").build, get_scene("glass_rooms").build
    spots = 0
    for variation in range(8):
        content = glass("spectral", variation)
        added = {k for k in content if k.startswith("glass_") or k == "spot"}
        # The room itself is drawn first, from the same seed: its random_rooms twin.
        without = {k: v for k, v in content.items() if k not in added}
        assert repr(without) == repr(rooms("spectral", variation))
        assert 1 <= len(_glass_bsdfs(content)) <= 2
        spots += "spot" in content
    assert 0 < spots < 8  # about half of the rooms have a small light for caustics


def test_glass_rooms_glass_is_dispersive_and_a_plain_dielectric_in_aux_mode():
    build = get_scene("glass_rooms").build
    mitsuba("llvm_ad_spectral")
    assert {b for v in range(8) for b in _glass_bsdfs(build("spectral", v))} == {
        "dispersive_dielectric"
    }
    mitsuba("llvm_ad_rgb")
    assert {b for v in range(8) for b in _glass_bsdfs(build("aux", v))} == {"dielectric"}


# --- The textured evaluation family ----------------------------------------------


def test_textured_views_alternate_their_light_and_show_texture_in_the_albedo():
    """Even variations under the line lamp, odd ones under the blackbody spot; the aux
    render's albedo changes from tile to tile (what the demodulated transfer is for)."""
    mitsuba("llvm_ad_spectral")
    textured = get_scene("textured")
    assert textured.procedural
    assert "lamp" in textured.build("spectral", 0) and "spot" not in textured.build("spectral", 0)
    assert "spot" in textured.build("spectral", 1) and "lamp" not in textured.build("spectral", 1)
    assert _summary(textured.build("aux", 2)) == _summary(textured.build("spectral", 2))
    cam = scene_cameras(textured.camera, {"count": 1})[0]
    channels, _, _ = render("textured", cam, 32, 24, 4, seed=1, role="aux", variation=2)
    albedo = np.stack([channels[f"albedo.{c}"] for c in "RGB"], axis=-1).reshape(-1, 3)
    assert len(np.unique(np.round(albedo, 3), axis=0)) > 20
