"""Rendering stage: one noisy, reference or aux EXR of one scene from one camera.

* ``noisy`` / ``reference_a`` / ``reference_b``: the scene's own variant and integrator
  (spectral by default), output channels ``R,G,B``. A reference is the mean of two
  independent halves (``specdenoise reference-mean``), so that its own noise can be
  measured on every view and removed from linear error estimates.
* ``aux``: an AOV-only integrator in ``llvm_ad_rgb``: Mitsuba's ``aov`` (features of
  the first hit, ``--aux-features first_hit``) or :mod:`specdenoise.plugins.delta_aux`
  (of the first non-delta hit, seen through glass and mirrors: ``through_delta``). In spectral variants
  Mitsuba's albedo AOV is a noisy estimate without the D65 white normalization
  (a white wall comes out tinted ≈ ×(1.205, 0.948, 0.909)); in RGB mode it is
  the exact reflectance, so features are rendered there. Output channels
  ``albedo.R,G,B, N.X,Y,Z, Z`` (world-space shading normal, distance along the
  ray; all zero where the ray escapes).

A ``box`` pixel filter keeps renders bit-reproducible for a fixed seed (the
default gaussian splats overlap and their float sums depend on thread order).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time

import numpy as np

from specdenoise import exr, plugins
from specdenoise.errors import SpecdenoiseError
from specdenoise.scenes import get_scene
from specdenoise.timing import add_timing_option, write_timing
from specdenoise.variant import mitsuba
from specdenoise.views import Camera

log = logging.getLogger(__name__)

ROLES = ("noisy", "reference_a", "reference_b", "aux")
AUX_VARIANT = "llvm_ad_rgb"
AUX_AOVS = "albedo:albedo,nn:sh_normal,dd:depth"
AUX_FEATURES = ("first_hit", "through_delta")
# Mitsuba's samplers; all but ``independent`` stratify each 1-D dimension (the
# wavelength included) per pixel. Mitsuba silently rounds a sample count the sampler
# cannot take: ``stratified`` up to a square, ``orthogonal`` to a prime squared,
# ``ldsampler`` to a power of 4, ``multijitter`` to ⌊√n⌋·⌈n/⌊√n⌋⌉ (measured:
# docs/decisions.md). ``ldsampler`` is biased here (means 0.4–1.7 % low).
SAMPLERS = ("independent", "stratified", "multijitter", "orthogonal", "ldsampler")


def sampler_sample_count(sampler: str, spp: int) -> int:
    """The sample count Mitsuba's ``sampler`` renders when asked for ``spp``."""
    if sampler == "stratified":
        return math.ceil(math.sqrt(spp)) ** 2
    if sampler == "multijitter":
        root = math.isqrt(spp)
        return root * math.ceil(spp / root)
    if sampler == "ldsampler":
        return 4 ** math.ceil(math.log(spp, 4) - 1e-12)
    if sampler == "orthogonal":
        prime = math.ceil(math.sqrt(spp))
        while prime < 2 or any(prime % d == 0 for d in range(2, math.isqrt(prime) + 1)):
            prime += 1
        return prime**2
    return spp


def check_sample_count(sampler: str, spp: int, what: str = "spp") -> None:
    """Refuse a count the sampler would round: the files would lie about their spp."""
    actual = sampler_sample_count(sampler, spp)
    if actual != spp:
        raise SpecdenoiseError(
            f"{what}={spp}: the {sampler} sampler would render {actual} samples per pixel; "
            f"choose a count it takes exactly"
        )


def build_scene_dict(
    scene_name: str,
    camera: Camera,
    width: int,
    height: int,
    spp: int,
    seed: int,
    role: str,
    sampler: str = "independent",
    variation: int = 0,
    aux_features: str = "first_hit",
) -> dict:
    """The full Mitsuba scene dict (scene content + sensor + integrator) for one render;
    ``variation`` picks the scene of a procedural family (0 for the others)."""
    scene = get_scene(scene_name)
    if variation and not scene.procedural:
        raise SpecdenoiseError(f"scene {scene_name} is not procedural: variation must be 0")
    mi = mitsuba(AUX_VARIANT if role == "aux" else scene.variant)
    mode = "aux" if role == "aux" else "spectral"
    content = scene.build(mode, variation) if scene.procedural else scene.build(mode)
    sensor = {
        "type": "perspective",
        "fov": camera.fov,
        "to_world": mi.ScalarTransform4f().look_at(
            origin=list(camera.origin), target=list(camera.target), up=list(camera.up)
        ),
        "film": {
            "type": "hdrfilm",
            "width": width,
            "height": height,
            "rfilter": {"type": "box"},
            "pixel_format": "rgb",
        },
        "sampler": {"type": sampler, "sample_count": spp, "seed": seed},
    }
    if role != "aux":
        integrator = dict(scene.integrator)
    elif aux_features == "through_delta":
        plugins.register_aux()
        integrator = {"type": "delta_aux"}
    else:
        integrator = {"type": "aov", "aovs": AUX_AOVS}
    return {"type": "scene", "integrator": integrator, "sensor": sensor, **content}


def render(
    scene_name: str,
    camera: Camera,
    width: int,
    height: int,
    spp: int,
    seed: int,
    role: str,
    threads: int = 0,
    sampler: str = "independent",
    variation: int = 0,
    aux_features: str = "first_hit",
):
    """Render and return ``(channels, seconds, variant)``. ``seconds``: ``scene_load``
    (building the scene), ``render`` (``mi.render`` and the read-back) and ``jit``, the
    part of ``render`` that Dr.Jit spent compiling kernels (its kernel history's code
    generation and backend times; near 0 when its kernel cache has them)."""
    if role not in ROLES:
        raise SpecdenoiseError(f"unknown render role {role!r}; expected one of {ROLES}")
    if sampler not in SAMPLERS:
        raise SpecdenoiseError(f"unknown sampler {sampler!r}; expected one of {SAMPLERS}")
    if aux_features not in AUX_FEATURES:
        raise SpecdenoiseError(
            f"unknown aux features {aux_features!r}; expected one of {AUX_FEATURES}"
        )
    check_sample_count(sampler, spp)
    if spp < 1 or width < 1 or height < 1:
        raise SpecdenoiseError(f"spp, width and height must be >= 1 (got {spp}, {width}, {height})")
    scene_dict = build_scene_dict(
        scene_name, camera, width, height, spp, seed, role, sampler, variation, aux_features
    )
    import drjit as dr
    import mitsuba as mi

    if threads > 0:
        dr.set_thread_count(threads)
    start = time.perf_counter()
    scene = mi.load_dict(scene_dict)
    seconds = {"scene_load": time.perf_counter() - start}
    dr.kernel_history()  # empties the history: only this render's kernels below
    history_was_on = dr.flag(dr.JitFlag.KernelHistory)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    start = time.perf_counter()
    try:
        image = np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float32)
        seconds["render"] = time.perf_counter() - start
        kernels = dr.kernel_history()
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, history_was_on)
    # Milliseconds, per kernel launch.
    compiling = sum(k.get("codegen_time", 0.0) + k.get("backend_time", 0.0) for k in kernels)
    seconds["jit"] = min(compiling / 1e3, seconds["render"])
    if role == "aux":
        # delta_aux is a sampling integrator: its (zero) R, G, B come first.
        channels = exr.unstack(image[..., -len(exr.AUX) :], exr.AUX)
    else:
        channels = exr.unstack(image[..., :3], exr.COLOR)
    return channels, seconds, mi.variant()


def mean_of_halves(paths: list[str], out_path: str) -> None:
    """Write the reference: the per-pixel mean of independent half-spp renders (two; or
    one, whose values it then keeps exactly: render.train_reference_halves 1)."""
    if len(paths) not in (1, 2):
        raise SpecdenoiseError(f"a reference is the mean of 1 or 2 halves, got {len(paths)}")
    images = [exr.read_rgb(p) for p in paths]
    for path, image in zip(paths[1:], images[1:]):
        if image.shape != images[0].shape:
            raise SpecdenoiseError(
                f"{path}: size {image.shape[:2]} differs from {paths[0]}'s {images[0].shape[:2]}"
            )
    metas = [exr.read_metadata(p) for p in paths]
    meta = {k: v for k, v in metas[0].items() if k in ("scene", "sampler", "variant")}
    if all("spp" in m for m in metas):
        meta["spp"] = sum(int(m["spp"]) for m in metas)
    mean = sum(image.astype(np.float64) for image in images) / len(images)
    exr.write_exr(
        out_path, exr.unstack(mean.astype(np.float32), exr.COLOR), {**meta, "role": "reference"}
    )


def add_parser(sub) -> None:
    m = sub.add_parser(
        "reference-mean", help="the reference: mean of its independent half-spp renders"
    )
    m.add_argument(
        "--halves", nargs="+", required=True, metavar="HALF", help="one or two R,G,B EXRs"
    )
    m.add_argument("--out", required=True, help="output EXR path")
    m.set_defaults(func=lambda args: mean_of_halves(args.halves, args.out))
    p = sub.add_parser(
        "render", help="render one noisy / reference half / aux EXR of a registered scene"
    )
    p.add_argument("--scene", required=True, help="registered scene name")
    p.add_argument(
        "--camera",
        required=True,
        help='JSON: {"origin": [x,y,z], "target": [x,y,z], "up": [x,y,z], "fov": deg}',
    )
    p.add_argument("--width", type=int, required=True)
    p.add_argument("--height", type=int, required=True)
    p.add_argument("--spp", type=int, required=True, help="samples per pixel")
    p.add_argument("--seed", type=int, required=True, help="sampler seed (32-bit)")
    p.add_argument("--role", choices=ROLES, required=True)
    p.add_argument(
        "--sampler",
        choices=SAMPLERS,
        default="independent",
        help="Mitsuba sampler (default: independent)",
    )
    p.add_argument(
        "--variation",
        type=int,
        default=0,
        help="seed of a procedural scene's variation (each view its own scene; default 0)",
    )
    p.add_argument(
        "--aux-features",
        choices=AUX_FEATURES,
        default="first_hit",
        help="aux role: features of the first hit, or of the first non-delta hit seen "
        "through glass and mirrors (default: first_hit)",
    )
    p.add_argument("--threads", type=int, default=0, help="render threads (0: all cores)")
    p.add_argument("--out", required=True, help="output EXR path")
    add_timing_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    try:
        camera = Camera(**json.loads(args.camera))
    except (json.JSONDecodeError, TypeError) as exc:
        raise SpecdenoiseError(f"--camera: not a camera JSON object ({exc})") from None
    channels, seconds, variant = render(
        args.scene,
        camera,
        args.width,
        args.height,
        args.spp,
        args.seed,
        args.role,
        args.threads,
        args.sampler,
        args.variation,
        args.aux_features,
    )
    # No timings in the header: the same config must give byte-identical files
    # (run times are in the log, the --timing JSON and Snakemake's benchmark TSVs).
    meta = {
        "scene": args.scene,
        "role": args.role,
        "spp": args.spp,
        "seed": args.seed,
        "sampler": args.sampler,
        "variant": variant,
    }
    if args.variation:
        meta["variation"] = args.variation
    if args.role == "aux":
        meta["aux_features"] = args.aux_features
    exr.write_exr(args.out, channels, meta)
    write_timing(args.timing, "render", seconds["render"] - seconds["jit"], **seconds)
    log.info(
        "%s %s %d spp in %.3f s, of which JIT %.3f s; scene built in %.3f s (%s) -> %s",
        args.scene,
        args.role,
        args.spp,
        seconds["render"],
        seconds["jit"],
        seconds["scene_load"],
        variant,
        args.out,
    )
