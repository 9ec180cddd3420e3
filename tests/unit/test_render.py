import json
import subprocess
import sys

import numpy as np
import pytest

from specdenoise import color, exr
from specdenoise.errors import SpecdenoiseError
from specdenoise.render import render
from specdenoise.scenes import SCENES, UnknownSceneError, get_scene, register
from specdenoise.scenes.materials import diffuse
from specdenoise.views import Camera

FRONT = Camera(origin=(0.0, 0.0, 3.6), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=42.0)
PLANE_RGB = (0.3, 0.5, 0.7)

if "test_plane" not in SCENES:

    @register("test_plane", "a known-reflectance plane under a constant white sky (tests only)")
    def _plane(mode):
        return {
            "plane": {"type": "rectangle", "bsdf": diffuse(PLANE_RGB)},
            "sky": {
                "type": "constant",
                "radiance": {"type": "d65", "scale": 1.0} if mode == "spectral" else 1.0,
            },
        }


def test_aux_is_exact_reflectance_and_unit_normals():
    cam = Camera(origin=(0.0, 0.0, 2.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=30.0)
    ch, _, variant = render("test_plane", cam, 16, 12, 4, seed=1, role="aux")
    assert variant == "llvm_ad_rgb"
    assert sorted(ch) == sorted(exr.AUX)
    albedo = exr.stack(ch, exr.ALBEDO, "aux")
    # The spectral variants' albedo AOV would be noisy and tinted ≈ ×(1.205, 0.948, 0.909).
    np.testing.assert_allclose(albedo, np.broadcast_to(PLANE_RGB, albedo.shape), atol=1e-6)
    normal = exr.stack(ch, exr.NORMAL, "aux")
    np.testing.assert_allclose(normal, np.broadcast_to((0.0, 0.0, 1.0), normal.shape), atol=1e-6)
    np.testing.assert_allclose(ch["Z"], 2.0, rtol=0.05)


def test_unknown_scene_is_one_clear_error(tmp_path):
    out = tmp_path / "x.exr"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "specdenoise",
            "render",
            "--scene",
            "nope",
            "--camera",
            json.dumps(FRONT.to_dict()),
            "--width",
            "8",
            "--height",
            "8",
            "--spp",
            "1",
            "--seed",
            "0",
            "--role",
            "noisy",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert "unknown scene 'nope'; known scenes: " in proc.stderr and "cornell_lamp" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def _render_cli(out, seed):
    cmd = [
        sys.executable,
        "-m",
        "specdenoise",
        "render",
        "--scene",
        "cornell_lamp",
        "--camera",
        json.dumps(FRONT.to_dict()),
        "--width",
        "24",
        "--height",
        "16",
        "--spp",
        "8",
        "--seed",
        str(seed),
        "--role",
        "noisy",
        "--out",
        str(out),
        "--timing",
        str(out.with_suffix(".json")),
    ]
    subprocess.run(cmd, check=True, capture_output=True)
    return out.read_bytes()


def test_same_seed_is_byte_identical_across_processes(tmp_path):
    a = _render_cli(tmp_path / "a.exr", 11)
    b = _render_cli(tmp_path / "b.exr", 11)
    _render_cli(tmp_path / "c.exr", 12)
    assert a == b
    assert exr.read_rgb(tmp_path / "a.exr").tolist() != exr.read_rgb(tmp_path / "c.exr").tolist()
    # Timings go beside the render, split into the scene build, JIT and sampling.
    timing = json.loads((tmp_path / "a.json").read_text())
    parts = timing["parts"]
    assert timing["stage"] == "render" and set(parts) == {"scene_load", "render", "jit"}
    assert 0 <= parts["jit"] <= parts["render"]
    assert timing["compute_seconds"] == pytest.approx(parts["render"] - parts["jit"])
    assert parts["scene_load"] > 0 and timing["compute_seconds"] > 0


def test_line_lamp_gives_real_color_noise():
    """Noisy-vs-reference chroma error must stand far above the reference noise floor."""
    w, h = 32, 24
    noisy = exr.stack(render("cornell_lamp", FRONT, w, h, 16, 1, "noisy")[0], exr.COLOR, "noisy")
    ref = exr.stack(
        render("cornell_lamp", FRONT, w, h, 1024, 2, "reference_a")[0], exr.COLOR, "ref"
    )
    ref_b = exr.stack(
        render("cornell_lamp", FRONT, w, h, 1024, 3, "reference_b")[0], exr.COLOR, "ref_b"
    )
    noisy_chroma = color.chroma_mse(noisy, ref)
    floor = color.chroma_mse(ref_b, ref)
    assert noisy_chroma > 20 * floor, (noisy_chroma, floor)
    # and it is color noise, not only luminance noise: chroma error is comparable to luma error
    assert noisy_chroma > 0.3 * color.luma_mse(noisy, ref)


def test_scene_registry_names_known_scenes():
    with pytest.raises(UnknownSceneError, match="known scenes: .*cornell_lamp"):
        get_scene("no_such_scene")


@pytest.mark.parametrize("sampler", ["stratified", "multijitter", "orthogonal", "ldsampler"])
def test_predicted_sample_counts_are_mitsubas(sampler):
    """What Mitsuba renders for a requested count; the render stage refuses any rounding."""
    from specdenoise.render import build_scene_dict, check_sample_count, sampler_sample_count
    from specdenoise.variant import mitsuba

    mi = mitsuba("llvm_ad_rgb")
    for spp in (16, 64, 512, 576, 1000, 1024, 2048):
        scene = build_scene_dict("cornell_lamp", FRONT, 4, 4, spp, 1, "aux", sampler)
        actual = mi.load_dict(scene["sensor"]).sampler().sample_count()
        assert sampler_sample_count(sampler, spp) == actual, (sampler, spp)
    with pytest.raises(SpecdenoiseError, match="would render"):
        check_sample_count("stratified", 512)
    check_sample_count("stratified", 576)  # 24²: exact, no error


def test_reference_mean_is_the_mean_of_its_halves(tmp_path):
    from specdenoise.__main__ import main

    rng = np.random.default_rng(0)
    halves = [rng.uniform(0, 2, (5, 7, 3)).astype(np.float32) for _ in range(2)]
    for name, image in zip("ab", halves, strict=True):
        exr.write_exr(tmp_path / f"{name}.exr", exr.unstack(image, exr.COLOR), {"spp": 576})
    argv = ["reference-mean", "--halves", str(tmp_path / "a.exr"), str(tmp_path / "b.exr")]
    assert main([*argv, "--out", str(tmp_path / "ref.exr")]) == 0
    np.testing.assert_allclose(exr.read_rgb(tmp_path / "ref.exr"), (halves[0] + halves[1]) / 2)
    assert int(exr.read_metadata(tmp_path / "ref.exr")["spp"]) == 1152
    exr.write_exr(tmp_path / "small.exr", exr.unstack(halves[0][:3], exr.COLOR))
    argv = ["reference-mean", "--halves", str(tmp_path / "a.exr"), str(tmp_path / "small.exr")]
    assert main([*argv, "--out", str(tmp_path / "bad.exr")]) == 2
    assert not (tmp_path / "bad.exr").exists()
    # One half (render.train_reference_halves 1): the reference is that half, exactly.
    argv = [
        "reference-mean",
        "--halves",
        str(tmp_path / "a.exr"),
        "--out",
        str(tmp_path / "one.exr"),
    ]
    assert main(argv) == 0
    np.testing.assert_array_equal(exr.read_rgb(tmp_path / "one.exr"), halves[0])
    assert int(exr.read_metadata(tmp_path / "one.exr")["spp"]) == 576
    argv = [
        "reference-mean",
        "--halves",
        *[str(tmp_path / "a.exr")] * 3,
        "--out",
        str(tmp_path / "three.exr"),
    ]
    assert main(argv) == 2
    assert not (tmp_path / "three.exr").exists()


# --- Aux features seen through delta surfaces (plugins.delta_aux) -------------------

SHEETS = {"glass": {"type": "dielectric"}, "bubble": {"type": "thindielectric"}}
for _name, _bsdf in SHEETS.items():
    if f"test_{_name}_before_plane" not in SCENES:

        @register(f"test_{_name}_before_plane", "a sheet before a known plane (tests only)")
        def _sheet(mode, bsdf=_bsdf):
            return {
                "plane": {"type": "rectangle", "bsdf": diffuse(PLANE_RGB)},
                # A slab 0.1 thick at z = 1 (its faces at 1 ± 0.05): rays through it stay parallel.
                "sheet": {
                    "type": "cube",
                    "to_world": mi_transform().translate([0, 0, 1]).scale([2, 2, 0.05]),
                    "bsdf": bsdf,
                },
            }


def mi_transform():
    from specdenoise.scenes.materials import transform

    return transform()


@pytest.mark.parametrize("sheet", sorted(SHEETS))
def test_aux_through_delta_sees_the_plane_behind_glass_but_not_behind_a_bubble(sheet):
    cam = Camera(origin=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=20.0)
    scene = f"test_{sheet}_before_plane"
    first = render(scene, cam, 8, 8, 4, seed=1, role="aux")[0]
    through = render(scene, cam, 8, 8, 4, seed=1, role="aux", aux_features="through_delta")[0]
    albedo = {
        k: exr.stack(c, exr.ALBEDO, "aux") for k, c in (("first", first), ("through", through))
    }
    # Depth is the first hit's either way: the slab's front face at z = 1.05 (the
    # central pixels' rays are nearly along z).
    for channels in (first, through):
        np.testing.assert_allclose(channels["Z"][3:5, 3:5], 3.0 - 1.05, rtol=0.005)
    if sheet == "glass":
        # Through the slab: the plane's albedo (times the slab's transmission, which the
        # importance-mode weights leave at 1) and its normal.
        np.testing.assert_allclose(
            albedo["through"], np.broadcast_to(PLANE_RGB, (8, 8, 3)), atol=1e-4
        )
        assert not np.allclose(albedo["first"], albedo["through"], atol=0.05)
    else:
        # A thin sheet keeps its own features.
        np.testing.assert_array_equal(albedo["through"], albedo["first"])
    normal = exr.stack(through, exr.NORMAL, "aux")
    np.testing.assert_allclose(normal, np.broadcast_to((0.0, 0.0, 1.0), normal.shape), atol=1e-5)


def test_unknown_aux_features_are_refused():
    with pytest.raises(SpecdenoiseError, match="aux features"):
        render("test_plane", FRONT, 4, 4, 1, seed=1, role="aux", aux_features="second_hit")
