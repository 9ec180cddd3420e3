"""Hostile input to `specdenoise denoise`: the cases of docs/robustness.md, one test each.

Every case runs the CLI in this process and asserts the contract of the table:
the exit code; on failure exactly one stderr line that names the file or option
and contains the expected message; no traceback; input files byte-identical; no
output and no temporary file left behind (on success: only the outputs asked for,
all finite). Cases that need a subprocess, a mounted file system or the workflow
have their own tests, named in the table's last column.
"""

from __future__ import annotations

import json
import logging
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenEXR
import pytest

from specdenoise import exr
from specdenoise.__main__ import main

H, W = 24, 40
DOC = Path(__file__).resolve().parents[2] / "docs" / "robustness.md"


def write_exr(path: Path, channels: dict, header: dict | None = None) -> Path:
    """Written with OpenEXR directly, as a foreign renderer would (PIZ)."""
    head = {"compression": OpenEXR.PIZ_COMPRESSION, "type": OpenEXR.scanlineimage}
    head.update(header or {})
    payload = {
        n: (a if isinstance(a, OpenEXR.Channel) else np.ascontiguousarray(a))
        for n, a in channels.items()
    }
    OpenEXR.File(head, payload).write(str(path))
    return path


def color_channels(h=H, w=W, seed=0, rgb=None) -> dict:
    if rgb is None:
        rng = np.random.default_rng(seed)
        base = np.where(np.arange(w)[None, :, None] < w // 2, [0.8, 0.3, 0.1], [0.1, 0.4, 0.9])
        rgb = base * rng.gamma(2.0, 0.5, (h, w, 1))
    rgb = np.asarray(rgb, np.float32)
    return {c: rgb[..., i] for i, c in enumerate("RGB")}


def aux_channels(h=H, w=W) -> dict:
    return {
        "albedo.R": np.full((h, w), 0.5, np.float32),
        "albedo.G": np.full((h, w), 0.4, np.float32),
        "albedo.B": np.full((h, w), 0.3, np.float32),
        "N.X": np.zeros((h, w), np.float32),
        "N.Y": np.zeros((h, w), np.float32),
        "N.Z": np.ones((h, w), np.float32),
        "Z": np.full((h, w), 2.0, np.float32),
    }


def full(folder: Path, name="c.exr", h=H, w=W, rgb=None) -> Path:
    """A render with color and aux in one file."""
    return write_exr(folder / name, {**color_channels(h, w, rgb=rgb), **aux_channels(h, w)})


def edited_model(folder: Path, model: Path, name: str, edit: Callable) -> Path:
    import onnx

    proto = onnx.load(str(model))
    edit(proto)
    onnx.save(proto, str(folder / name))
    return folder / name


def set_meta(key: str, value: str | None):
    def edit(proto):
        kept = [p for p in proto.metadata_props if p.key != f"specdenoise:{key}"]
        del proto.metadata_props[:]
        proto.metadata_props.extend(kept)
        if value is not None:
            entry = proto.metadata_props.add()
            entry.key, entry.value = f"specdenoise:{key}", value

    return edit


def transform_with(**changes):
    base = {"autoexposure": True, "color": "signed_log1p", "color_max": 1e30, "exposure": 1.0}
    base.update(changes)
    return set_meta("transform", json.dumps({k: v for k, v in base.items() if v is not None}))


def fixed_input_size(proto):
    for dim in proto.graph.input[0].type.tensor_type.shape.dim[2:]:
        dim.ClearField("dim_param")
        dim.dim_value = 64


def one_channel_output(proto):
    dim = proto.graph.output[0].type.tensor_type.shape.dim[1]
    dim.ClearField("dim_param")
    dim.dim_value = 1


@dataclass(frozen=True)
class Case:
    id: str
    area: str
    what: str
    argv: Callable[[Path, Path], list[str]]  # (folder, model) -> arguments after "denoise"
    exit: int
    message: str  # in the error line (exit != 0) or in the log (exit 0; "" for none)


def oidn(color="c.exr", out="out.exr", *extra):
    return ["--method", "oidn", "--color", color, "--out", out, *extra]


def final(color="c.exr", model="m.onnx", out="out.exr", *extra):
    return ["--method", "final", "--color", color, "--model", model, "--out", out, *extra]


def model_case(id, what, edit, message):
    return Case(
        id,
        "model",
        what,
        lambda d, m: (full(d), edited_model(d, m, "bad.onnx", edit), final(model="bad.onnx"))[-1],
        2,
        message,
    )


def file_case(id, area, what, make, argv, exit, message):
    """A case whose files ``make(folder)`` writes; ``argv`` is then fixed."""
    return Case(id, area, what, lambda d, m: (make(d), argv)[-1], exit, message)


def bytes_file(name, data):
    return lambda d: (d / name).write_bytes(data)


def valid_exr_bytes(fraction: float = 1.0) -> bytes:
    """A valid render's bytes, or their first ``fraction``."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        data = full(Path(tmp), "v.exr").read_bytes()
    return data[: int(len(data) * fraction)]


def rgb_with(value_at: Callable[[np.ndarray], None]):
    rgb = np.stack([c for c in color_channels().values()], axis=-1)
    value_at(rgb)
    return rgb


def nan_half(rgb):
    rgb[: H // 2] = np.nan


def inf_pixels(rgb):
    rgb[3, 4] = np.inf
    rgb[5, 6, 1] = -np.inf


def oidn_hostile(rgb):
    rgb[2, 2, 0], rgb[4, 4, 1], rgb[6, 6, 2] = np.nan, np.inf, 3e38


def one_nan(plane):
    plane = np.array(plane, np.float32)
    plane[1, 1] = np.nan
    return plane


def firefly(rgb):
    rgb[10, 10] = 1e20


def huge(rgb):
    rgb[...] = 3e38


def multipart(d, duplicate: bool):
    base = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    second = color_channels() if duplicate else aux_channels()
    parts = [
        OpenEXR.Part(dict(base), color_channels(), name="beauty"),
        OpenEXR.Part(dict(base), second, name="aux"),
    ]
    OpenEXR.File(parts).write(str(d / "parts.exr"))


def tiled(d):
    tiles = OpenEXR.TileDescription()
    tiles.xSize, tiles.ySize = 16, 16
    write_exr(d / "tiled.exr", color_channels(), {"type": OpenEXR.tiledimage, "tiles": tiles})


def typed(dtype):
    return lambda d: write_exr(
        d / "typed.exr", {k: v.astype(dtype) for k, v in color_channels().items()}
    )


def sized(h, w):
    return lambda d: full(d, "sized.exr", h, w)


def other_size_aux(d):
    write_exr(d / "color.exr", color_channels())
    write_exr(d / "aux.exr", aux_channels(H + 1, W))


def mitsuba_named(aux: dict) -> dict:
    """Normals and depth as Mitsuba's ``aov`` integrator names them for
    ``nn:sh_normal,dd:depth`` (its depth channel is ``<name>.T``); Z kept, a stray channel."""
    names = {"N.X": "nn.X", "N.Y": "nn.Y", "N.Z": "nn.Z"}
    renamed = {names.get(k, k): v for k, v in aux.items()}
    renamed["dd.T"] = renamed["Z"]
    return renamed


def color_and_aux(d, aux: dict | None = None):
    write_exr(d / "color.exr", color_channels())
    write_exr(d / "aux.exr", aux if aux is not None else aux_channels())


CASES = [
    # --- the color EXR ---
    Case(
        "color-missing",
        "EXR",
        "--color names no file",
        lambda d, m: oidn("nope.exr"),
        2,
        "nope.exr: no such file",
    ),
    Case(
        "color-directory",
        "EXR",
        "--color is a directory",
        lambda d, m: ((d / "dir.exr").mkdir(), oidn("dir.exr"))[-1],
        2,
        "dir.exr: no such file",
    ),
    file_case(
        "color-empty",
        "EXR",
        "zero-byte file",
        bytes_file("e.exr", b""),
        oidn("e.exr"),
        2,
        "e.exr: not a readable EXR file",
    ),
    file_case(
        "color-random",
        "EXR",
        "random bytes",
        bytes_file("r.exr", bytes(range(256)) * 8),
        oidn("r.exr"),
        2,
        "r.exr: not a readable EXR file",
    ),
    file_case(
        "color-text",
        "EXR",
        "a text file named .exr",
        bytes_file("t.exr", b"R,G,B\n1,2,3\n"),
        oidn("t.exr"),
        2,
        "t.exr: not a readable EXR file",
    ),
    file_case(
        "color-png",
        "EXR",
        "a PNG named .exr",
        bytes_file("p.exr", b"\x89PNG\r\n\x1a\n" + bytes(64)),
        oidn("p.exr"),
        2,
        "p.exr: not a readable EXR file",
    ),
    file_case(
        "color-truncated",
        "EXR",
        "a valid EXR cut in half",
        lambda d: (d / "h.exr").write_bytes(valid_exr_bytes(0.5)),
        oidn("h.exr"),
        2,
        "h.exr: not a readable EXR file",
    ),
    file_case(
        "color-header-only",
        "EXR",
        "a valid EXR's header without pixels",
        lambda d: (d / "h.exr").write_bytes(valid_exr_bytes()[:400]),
        oidn("h.exr"),
        2,
        "h.exr: not a readable EXR file",
    ),
    file_case(
        "color-no-rgb",
        "EXR",
        "only a Y channel",
        lambda d: write_exr(d / "y.exr", {"Y": np.ones((H, W), np.float32)}),
        oidn("y.exr"),
        2,
        "y.exr: missing channel(s) R, G, B (file has: Y)",
    ),
    file_case(
        "color-no-blue",
        "EXR",
        "R and G only",
        lambda d: write_exr(d / "rg.exr", {k: v for k, v in color_channels().items() if k != "B"}),
        oidn("rg.exr"),
        2,
        "rg.exr: missing channel(s) B",
    ),
    file_case(
        "color-lowercase",
        "EXR",
        "channels r, g, b",
        lambda d: write_exr(d / "lc.exr", {k.lower(): v for k, v in color_channels().items()}),
        oidn("lc.exr"),
        2,
        "lc.exr: missing channel(s) R, G, B (file has: b, g, r)",
    ),
    file_case(
        "color-layer",
        "EXR",
        "color only in a layer (beauty.R …)",
        lambda d: write_exr(
            d / "layer.exr", {f"beauty.{k}": v for k, v in color_channels().items()}
        ),
        oidn("layer.exr"),
        2,
        "layer.exr: missing channel(s) R, G, B (file has: beauty.B, beauty.G, beauty.R); "
        "if layer beauty holds them: --channels color=beauty",
    ),
    file_case(
        "color-layer-named",
        "EXR",
        "color only in a layer, named with --channels",
        lambda d: write_exr(
            d / "layer.exr", {f"beauty.{k}": v for k, v in color_channels().items()}
        ),
        oidn("layer.exr", "out.exr", "--channels", "color=beauty"),
        0,
        "",
    ),
    file_case(
        "color-parts-duplicate",
        "EXR",
        "two parts that both hold R, G, B",
        lambda d: multipart(d, True),
        oidn("parts.exr"),
        2,
        "parts.exr: channel B is in more than one of its 2 parts",
    ),
    file_case(
        "color-parts",
        "EXR",
        "beauty and aux in two parts of one file",
        lambda d: multipart(d, False),
        ["--method", "final", "--color", "parts.exr", "--model", "m.onnx", "--out", "out.exr"],
        0,
        "",
    ),
    file_case("color-tiled", "EXR", "a tiled EXR", tiled, oidn("tiled.exr"), 0, ""),
    file_case(
        "color-half", "EXR", "half-float channels", typed(np.float16), oidn("typed.exr"), 0, ""
    ),
    file_case("color-uint", "EXR", "uint channels", typed(np.uint32), oidn("typed.exr"), 0, ""),
    file_case(
        "color-nan",
        "EXR",
        "half the image NaN",
        lambda d: full(d, rgb=rgb_with(nan_half)),
        final(),
        0,
        "NaN",
    ),
    file_case(
        "color-inf",
        "EXR",
        "+Inf and −Inf pixels",
        lambda d: full(d, rgb=rgb_with(inf_pixels)),
        final(),
        0,
        "+Inf",
    ),
    file_case(
        "color-huge",
        "EXR",
        "every value 3e38",
        lambda d: full(d, rgb=rgb_with(huge)),
        final(),
        0,
        "clipped",
    ),
    file_case(
        "color-black",
        "EXR",
        "an all-zero image (zero luminance)",
        lambda d: full(d, rgb=np.zeros((H, W, 3))),
        final(),
        0,
        "",
    ),
    file_case(
        "color-negative",
        "EXR",
        "negative channel values",
        lambda d: full(d, rgb=-np.ones((H, W, 3))),
        final(),
        0,
        "",
    ),
    file_case(
        "color-firefly",
        "EXR",
        "one pixel of 1e20",
        lambda d: full(d, rgb=rgb_with(firefly)),
        final(),
        0,
        "1 firefly pixel(s)",
    ),
    file_case("size-1x1", "EXR", "a 1×1 image", sized(1, 1), final("sized.exr"), 0, ""),
    file_case("size-1xN", "EXR", "a 1×37 image", sized(1, 37), final("sized.exr"), 0, ""),
    file_case("size-odd", "EXR", "a 17×23 image", sized(17, 23), final("sized.exr"), 0, ""),
    file_case(
        "size-tall",
        "EXR",
        "a 600×3 image (more than one SRd tile)",
        sized(600, 3),
        final("sized.exr"),
        0,
        "",
    ),
    # --- aux features ---
    file_case(
        "aux-missing-file",
        "aux",
        "--aux names no file",
        lambda d: write_exr(d / "color.exr", color_channels()),
        final("color.exr", "m.onnx", "out.exr", "--aux", "nope.exr"),
        2,
        "nope.exr: no such file",
    ),
    file_case(
        "aux-empty",
        "aux",
        "zero-byte --aux",
        lambda d: (write_exr(d / "color.exr", color_channels()), (d / "aux.exr").write_bytes(b"")),
        final("color.exr", "m.onnx", "out.exr", "--aux", "aux.exr"),
        2,
        "aux.exr: not a readable EXR file",
    ),
    file_case(
        "aux-not-given",
        "aux",
        "the model needs aux, the color file has none",
        lambda d: write_exr(d / "color.exr", color_channels()),
        final("color.exr"),
        2,
        "pass --aux FILE if the aux features are in another file, or use --method oidn",
    ),
    file_case(
        "aux-no-albedo",
        "aux",
        "--aux without albedo channels",
        lambda d: color_and_aux(
            d, {k: v for k, v in aux_channels().items() if not k.startswith("albedo")}
        ),
        final("color.exr", "m.onnx", "out.exr", "--aux", "aux.exr"),
        2,
        "aux.exr: missing channel(s) albedo.R, albedo.G, albedo.B",
    ),
    file_case(
        "aux-no-depth",
        "aux",
        "--aux without Z",
        lambda d: color_and_aux(d, {k: v for k, v in aux_channels().items() if k != "Z"}),
        final("color.exr", "m.onnx", "out.exr", "--aux", "aux.exr"),
        2,
        "aux.exr: missing channel(s) Z",
    ),
    file_case(
        "aux-no-depth-given",
        "aux",
        "--aux without Z, with --no-depth",
        lambda d: color_and_aux(d, {k: v for k, v in aux_channels().items() if k != "Z"}),
        final("color.exr", "m.onnx", "out.exr", "--aux", "aux.exr", "--no-depth"),
        0,
        "gets a constant depth",
    ),
    file_case(
        "aux-named-otherwise",
        "aux",
        "--aux as Mitsuba's aov integrator names it (nn.X …, dd.T)",
        lambda d: color_and_aux(d, mitsuba_named(aux_channels())),
        final("color.exr", "m.onnx", "out.exr", "--aux", "aux.exr"),
        2,
        "aux.exr: missing channel(s) N.X, N.Y, N.Z (file has: Z, albedo.B, albedo.G, albedo.R, "
        "dd.T, nn.X, nn.Y, nn.Z); needed for the 'normal' feature; "
        "if layer nn holds them: --channels normal=nn",
    ),
    file_case(
        "aux-named-otherwise-given",
        "aux",
        "the same, named with --channels normal=nn --channels depth=dd.T",
        lambda d: color_and_aux(d, mitsuba_named(aux_channels())),
        final("color.exr", "m.onnx", "out.exr", "--aux", "aux.exr")
        + ["--channels", "normal=nn", "--channels", "depth=dd.T"],
        0,
        "",
    ),
    file_case(
        "aux-size",
        "aux",
        "--aux one row taller than --color",
        other_size_aux,
        final("color.exr", "m.onnx", "out.exr", "--aux", "aux.exr"),
        2,
        "aux.exr",
    ),
    file_case(
        "aux-oidn-no-normal",
        "aux",
        "--oidn-aux, aux file without normals",
        lambda d: color_and_aux(
            d, {k: v for k, v in aux_channels().items() if not k.startswith("N.")}
        ),
        oidn("color.exr", "out.exr", "--aux", "aux.exr", "--oidn-aux"),
        2,
        "aux.exr: missing channel(s) N.X, N.Y, N.Z",
    ),
    file_case(
        "aux-nan",
        "aux",
        "NaN normals and Inf depth",
        lambda d: color_and_aux(
            d,
            {
                **aux_channels(),
                "N.X": np.full((H, W), np.nan, np.float32),
                "Z": np.full((H, W), np.inf, np.float32),
            },
        ),
        final("color.exr", "m.onnx", "out.exr", "--aux", "aux.exr"),
        0,
        "NaN",
    ),
    file_case(
        "oidn-size",
        "aux",
        "--oidn of another size",
        lambda d: (full(d), write_exr(d / "o.exr", color_channels(H, W + 2))),
        final("c.exr", "m.onnx", "out.exr", "--oidn", "o.exr"),
        2,
        "o.exr",
    ),
    file_case(
        "oidn-missing",
        "aux",
        "--oidn names no file",
        full,
        final("c.exr", "m.onnx", "out.exr", "--oidn", "nope.exr"),
        2,
        "nope.exr: no such file",
    ),
    # --- the SRd model ---
    Case(
        "model-not-given",
        "model",
        "--method final without --model",
        lambda d, m: (full(d), ["--method", "final", "--color", "c.exr", "--out", "out.exr"])[-1],
        2,
        "--method final needs --model",
    ),
    Case(
        "model-missing",
        "model",
        "--model names no file",
        lambda d, m: (full(d), final(model="nope.onnx"))[-1],
        2,
        "nope.onnx: no such model file",
    ),
    Case(
        "model-directory",
        "model",
        "--model is a directory",
        lambda d, m: (full(d), (d / "dir.onnx").mkdir(), final(model="dir.onnx"))[-1],
        2,
        "dir.onnx: no such model file",
    ),
    Case(
        "model-empty",
        "model",
        "zero-byte .onnx",
        lambda d, m: (full(d), (d / "e.onnx").write_bytes(b""), final(model="e.onnx"))[-1],
        2,
        "e.onnx: not a loadable ONNX model",
    ),
    Case(
        "model-random",
        "model",
        "random bytes as .onnx",
        lambda d, m: (
            full(d),
            (d / "r.onnx").write_bytes(bytes(range(256)) * 4),
            final(model="r.onnx"),
        )[-1],
        2,
        "r.onnx: not a loadable ONNX model",
    ),
    Case(
        "model-truncated",
        "model",
        "a valid model cut in half",
        lambda d, m: (
            full(d),
            (d / "t.onnx").write_bytes(m.read_bytes()[: m.stat().st_size // 2]),
            final(model="t.onnx"),
        )[-1],
        2,
        "t.onnx: not a loadable ONNX model",
    ),
    model_case(
        "model-no-metadata",
        "an ONNX without the features metadata",
        set_meta("features", None),
        "bad.onnx: not an SRd model (metadata",
    ),
    model_case(
        "model-broken-json",
        "features metadata that is not JSON",
        set_meta("features", "[color"),
        "bad.onnx: not an SRd model",
    ),
    model_case(
        "model-channel-count",
        "features one short of the graph's input",
        set_meta("features", '["color", "oidn", "albedo", "normal"]'),
        "bad.onnx: not a usable SRd model: input shape",
    ),
    model_case(
        "model-unknown-feature",
        "a feature this code does not know",
        set_meta("features", '["color", "uv"]'),
        "bad.onnx: not a usable SRd model: unknown feature",
    ),
    model_case(
        "model-no-exposure",
        "a transform without exposure",
        transform_with(exposure=None),
        "bad.onnx: not a usable SRd model: transform exposure=None",
    ),
    model_case(
        "model-zero-exposure",
        "exposure 0 in the transform",
        transform_with(exposure=0),
        "bad.onnx: not a usable SRd model: transform exposure=0",
    ),
    model_case(
        "model-unknown-transform",
        "an unknown color transform",
        transform_with(color="pq"),
        "bad.onnx: not a usable SRd model: unknown color transform",
    ),
    model_case(
        "model-unknown-transfer-albedo",
        "a chroma transfer albedo mode this code does not know",
        transform_with(transfer_albedo="divide"),
        "bad.onnx: not a usable SRd model: transform transfer_albedo='divide'",
    ),
    model_case(
        "model-bad-transfer-sigmas",
        "a chroma transfer σ that is not a positive number",
        transform_with(transfer_sigmas={"sigma_range": -0.5}),
        "bad.onnx: not a usable SRd model: transform transfer_sigmas=",
    ),
    model_case(
        "model-bad-transfer-radius",
        "a chroma transfer radius that is not a small positive integer",
        transform_with(transfer_radius=0),
        "bad.onnx: not a usable SRd model: transform transfer_radius=0",
    ),
    model_case(
        "model-fractional-transfer-radius",
        "a chroma transfer radius of 7.5",
        transform_with(transfer_radius=7.5),
        "bad.onnx: not a usable SRd model: transform transfer_radius=7.5",
    ),
    model_case(
        "model-bad-transfer-cap",
        "a chroma transfer light cap that is not a positive number",
        transform_with(transfer_cap=-1),
        "bad.onnx: not a usable SRd model: transform transfer_cap=-1",
    ),
    model_case(
        "model-broken-native-gate",
        "a native gate record whose logits weight is not C×3×3",
        set_meta(
            "native_gate",
            '{"guide_offset": 3, "candidate_offset": 6, "model": {"weight": [[1.0]], "bias": 0}}',
        ),
        "bad.onnx: broken native gate record: 'model' weight of shape",
    ),
    model_case(
        "model-bad-guide",
        "a guide that is not OIDN's",
        set_meta("guide", '{"method": "optix"}'),
        "bad.onnx: not a usable SRd model: guide",
    ),
    model_case(
        "model-fixed-size",
        "an input fixed at 64×64",
        fixed_input_size,
        "bad.onnx: not a usable SRd model: input shape",
    ),
    model_case(
        "model-one-channel",
        "a 1-channel output",
        one_channel_output,
        "bad.onnx: not a usable SRd model: output shape",
    ),
    # --- output paths ---
    Case(
        "out-is-color",
        "output",
        "--out is the --color input",
        lambda d, m: (full(d), oidn("c.exr", "c.exr"))[-1],
        2,
        "--out c.exr: is the --color input; refusing to overwrite an input",
    ),
    Case(
        "out-is-aux",
        "output",
        "--out is the --aux input",
        lambda d, m: (color_and_aux(d), oidn("color.exr", "aux.exr", "--aux", "aux.exr"))[-1],
        2,
        "--out aux.exr: is the --aux input",
    ),
    Case(
        "out-is-model",
        "output",
        "--out is the --model",
        lambda d, m: (full(d), final(out="m.onnx"))[-1],
        2,
        "--out m.onnx: is the --model input",
    ),
    Case(
        "out-is-oidn",
        "output",
        "--out is the --oidn input",
        lambda d, m: (
            full(d),
            write_exr(d / "o.exr", color_channels()),
            final("c.exr", "m.onnx", "o.exr", "--oidn", "o.exr"),
        )[-1],
        2,
        "--out o.exr: is the --oidn input",
    ),
    Case(
        "out-via-dotdot",
        "output",
        "--out reaches --color through ..",
        lambda d, m: (full(d), oidn("c.exr", "no/such/../../c.exr"))[-1],
        2,
        "is the --color input",
    ),
    Case(
        "preview-is-color",
        "output",
        "--preview is the --color input",
        lambda d, m: (full(d), oidn("c.exr", "out.exr", "--preview", "c.exr"))[-1],
        2,
        "--preview c.exr: is the --color input",
    ),
    Case(
        "preview-is-out",
        "output",
        "--preview is --out",
        lambda d, m: (full(d), oidn("c.exr", "out.exr", "--preview", "out.exr"))[-1],
        2,
        "--preview out.exr: is also --out",
    ),
    Case(
        "out-directory",
        "output",
        "--out is a directory",
        lambda d, m: (full(d), (d / "dir").mkdir(), oidn("c.exr", "dir"))[-1],
        2,
        "--out dir: is a directory",
    ),
    Case(
        "out-empty",
        "output",
        '--out ""',
        lambda d, m: (full(d), oidn("c.exr", ""))[-1],
        2,
        "--out: empty path",
    ),
    Case(
        "out-under-file",
        "output",
        "--out inside a path that is a file",
        lambda d, m: (full(d), (d / "blocker").write_text("x"), oidn("c.exr", "blocker/out.exr"))[
            -1
        ],
        2,
        "blocker/out.exr",
    ),
    Case(
        "preview-under-file",
        "output",
        "--preview inside a path that is a file",
        lambda d, m: (
            full(d),
            (d / "blocker").write_text("x"),
            oidn("c.exr", "out.exr", "--preview", "blocker/p.png"),
        )[-1],
        2,
        "blocker/p.png",
    ),
    # --- parameters ---
    *[
        Case(
            f"exposure-{name}",
            "parameter",
            f"--exposure {value}",
            lambda d, m, v=value: (full(d), oidn("c.exr", "out.exr", "--exposure", v))[-1],
            2,
            "argument --exposure",
        )
        for name, value in [
            ("zero", "0"),
            ("negative", "-1"),
            ("inf", "inf"),
            ("nan", "nan"),
            ("text", "bright"),
        ]
    ],
    Case(
        "tile-zero",
        "parameter",
        "--tile 0",
        lambda d, m: (full(d), final("c.exr", "m.onnx", "out.exr", "--tile", "0"))[-1],
        2,
        "argument --tile: must be ≥ 1",
    ),
    Case(
        "spp-zero",
        "parameter",
        "--spp 0",
        lambda d, m: (full(d), final("c.exr", "m.onnx", "out.exr", "--spp", "0"))[-1],
        2,
        "argument --spp: must be ≥ 1, got 0",
    ),
    Case(
        "overlap-negative",
        "parameter",
        "--overlap -4",
        lambda d, m: (full(d), final("c.exr", "m.onnx", "out.exr", "--overlap", "-4"))[-1],
        2,
        "argument --overlap: must be ≥ 0",
    ),
    Case(
        "overlap-too-big",
        "parameter",
        "--overlap more than half of --tile",
        lambda d, m: (
            full(d),
            final("c.exr", "m.onnx", "out.exr", "--tile", "64", "--overlap", "40"),
        )[-1],
        2,
        "--overlap 40: must be at most half of --tile 64",
    ),
    Case(
        "threads-negative",
        "parameter",
        "--threads -1",
        lambda d, m: (full(d), oidn("c.exr", "out.exr", "--threads", "-1"))[-1],
        2,
        "argument --threads: must be ≥ 0",
    ),
    Case(
        "memory-negative",
        "parameter",
        "--max-memory-mb -5",
        lambda d, m: (full(d), oidn("c.exr", "out.exr", "--max-memory-mb", "-5"))[-1],
        2,
        "argument --max-memory-mb: must be ≥ 0",
    ),
    Case(
        "memory-tiny",
        "parameter",
        "--max-memory-mb 1 (below any need)",
        lambda d, m: (full(d), oidn("c.exr", "out.exr", "--max-memory-mb", "1"))[-1],
        0,
        "went above --max-memory-mb 1",
    ),
    Case(
        "method-unknown",
        "parameter",
        "--method optix",
        lambda d, m: (full(d), ["--method", "optix", "--color", "c.exr", "--out", "out.exr"])[-1],
        2,
        "argument --method: invalid choice",
    ),
    Case(
        "quality-unknown",
        "parameter",
        "--quality best",
        lambda d, m: (full(d), oidn("c.exr", "out.exr", "--quality", "best"))[-1],
        2,
        "argument --quality: invalid choice",
    ),
    Case(
        "domain-unknown",
        "parameter",
        "--domain log",
        lambda d, m: (full(d), final("c.exr", "m.onnx", "out.exr", "--domain", "log"))[-1],
        2,
        "argument --domain: invalid choice",
    ),
    Case(
        "out-not-given",
        "parameter",
        "no --out",
        lambda d, m: (full(d), ["--method", "oidn", "--color", "c.exr"])[-1],
        2,
        "one of the arguments --out --out-dir is required",
    ),
    # Several frames in one command: every path is checked before the first frame.
    Case(
        "frames-out-count",
        "frames",
        "two --color inputs, one --out",
        lambda d, m: (
            full(d),
            full(d, "c2.exr"),
            ["--method", "oidn", "--color", "c.exr", "c2.exr", "--out", "out.exr"],
        )[-1],
        2,
        "--out: 1 path(s) for 2 --color input(s); give one per input",
    ),
    Case(
        "frames-aux-count",
        "frames",
        "two frames, one --aux",
        lambda d, m: (
            full(d),
            full(d, "c2.exr"),
            full(d, "a.exr"),
            ["--color", "c.exr", "c2.exr", "--aux", "a.exr", "--out", "o1.exr", "o2.exr"],
        )[-1],
        2,
        "--aux: 1 path(s) for 2 --color input(s); give one per input, or none",
    ),
    Case(
        "frames-out-twice",
        "frames",
        "two frames, the same --out",
        lambda d, m: (
            full(d),
            full(d, "c2.exr"),
            ["--method", "oidn", "--color", "c.exr", "c2.exr", "--out", "o.exr", "o.exr"],
        )[-1],
        2,
        "--out #2 o.exr: is also --out #1",
    ),
    Case(
        "frames-out-dir-missing",
        "frames",
        "--out-dir names no folder",
        lambda d, m: (full(d), ["--method", "oidn", "--color", "c.exr", "--out-dir", "nodir"])[-1],
        2,
        "--out-dir nodir: no such directory",
    ),
    Case(
        "frames-out-dir-input",
        "frames",
        "--out-dir is the inputs' folder",
        lambda d, m: (full(d), ["--method", "oidn", "--color", "c.exr", "--out-dir", "."])[-1],
        2,
        "is the --color input; refusing to overwrite an input",
    ),
    Case(
        "frames-out-and-out-dir",
        "frames",
        "--out and --out-dir together",
        lambda d, m: (full(d), oidn("c.exr", "o.exr", "--out-dir", "."))[-1],
        2,
        "argument --out-dir: not allowed with argument --out",
    ),
    Case(
        "frames-missing",
        "frames",
        "the second frame's file is missing",
        lambda d, m: (full(d), ["--color", "c.exr", "nope.exr", "--out", "o1.exr", "o2.exr"])[-1],
        2,
        "nope.exr: no such file",
    ),
    # Found by an audit of the command as a user (2026-12-25).
    file_case(
        "oidn-file-nonfinite",
        "EXR",
        "--oidn file with NaN, +Inf and 3e38",
        lambda d: (full(d), write_exr(d / "o.exr", color_channels(rgb=rgb_with(oidn_hostile)))),
        oidn("c.exr", "out.exr", "--oidn", "o.exr"),
        0,
        "o.exr: 1 NaN, 1 +Inf, 0 -Inf value(s) replaced",
    ),
    file_case(
        "aux-nan",
        "EXR",
        "NaN in the --aux file's normal",
        lambda d: (
            write_exr(d / "c.exr", color_channels()),
            write_exr(d / "aux.exr", {**aux_channels(), "N.X": one_nan(np.zeros((H, W)))}),
        ),
        oidn("c.exr", "out.exr", "--aux", "aux.exr", "--oidn-aux"),
        0,
        "aux.exr normal: 1 NaN",
    ),
    file_case(
        "threads-huge",
        "parameter",
        "--threads 100000",
        full,
        oidn("c.exr", "out.exr", "--threads", "100000"),
        2,
        "argument --threads: must be at most 1024",
    ),
    file_case(
        "memory-huge",
        "parameter",
        "--max-memory-mb 2^63",
        full,
        oidn("c.exr", "out.exr", "--max-memory-mb", str(2**63)),
        2,
        "argument --max-memory-mb: must be at most 2147483647",
    ),
    file_case(
        "exposure-huge",
        "parameter",
        "--exposure 1e31",
        full,
        final("c.exr", "m.onnx", "out.exr", "--exposure", "1e31"),
        2,
        "argument --exposure: must be between 1e-30 and 1e+30",
    ),
    file_case(
        "out-png",
        "output",
        "--out named .png",
        full,
        oidn("c.exr", "out.png"),
        2,
        "--out out.png: writes OpenEXR; name it .exr",
    ),
    file_case(
        "preview-exr",
        "output",
        "--preview named .exr",
        full,
        oidn("c.exr", "out.exr", "--preview", "p.exr"),
        2,
        "--preview p.exr: writes a PNG; name it .png",
    ),
    file_case(
        "out-trailing-slash",
        "output",
        "--out ends in a separator",
        full,
        oidn("c.exr", "folder/"),
        2,
        "--out folder/: is a directory, not a file path",
    ),
    file_case(
        "out-name-too-long",
        "output",
        "--out with a 260-byte name",
        full,
        oidn("c.exr", "x" * 256 + ".exr"),
        2,
        "260 bytes long, more than a file system allows (255)",
    ),
    file_case(
        "out-name-255",
        "output",
        "--out with a 255-byte name (its temporary's name shortened)",
        full,
        oidn("c.exr", "n" * 251 + ".exr"),
        0,
        "",
    ),
    file_case(
        "timing-exr",
        "output",
        "--timing named .exr (two options' paths swapped)",
        full,
        oidn("c.exr", "out.exr", "--timing", "t.exr"),
        2,
        "--timing t.exr: writes JSON; name it .json",
    ),
    file_case(
        "out-dot",
        "output",
        "--out ends in /.",
        full,
        oidn("c.exr", "x.exr/."),
        2,
        "--out x.exr/.: is a directory, not a file path",
    ),
    Case(
        "timing-under-file",
        "output",
        "--timing inside a path that is a file",
        lambda d, m: (
            full(d),
            (d / "blocker").write_text("x"),
            oidn("c.exr", "out.exr", "--timing", "blocker/t.json"),
        )[-1],
        2,
        "blocker is a file, not a directory",
    ),
]

# Rows of docs/robustness.md whose test is not a CLI case above: id -> test.
OTHER_TESTS = {
    "signal-term": "tests/unit/test_robustness.py::test_sigterm_mid_run_leaves_nothing",
    "signal-int": "tests/unit/test_robustness.py::test_sigint_mid_run_leaves_nothing",
    "fs-read-only": "tests/unit/test_robustness.py::test_read_only_file_system",
    "fs-full": "tests/unit/test_robustness.py::test_full_file_system",
    "model-nan-output": "tests/unit/test_denoise.py::test_a_model_that_emits_nan_is_an_error_not_a_nan_image",
    "stale-temporary": "tests/unit/test_files.py::test_a_write_removes_what_a_killed_writer_left_and_nothing_else",
    "fuzz-exr": "tests/unit/test_fuzz.py::test_denoise_cli_exits_cleanly_and_writes_all_or_nothing",
    "fuzz-header": "tests/unit/test_fuzz.py::test_header_mutations_never_give_a_traceback",
    "config-invalid": "tests/system/test_workflow.py::test_bad_config_is_one_clear_message",
    "out-not-utf8": "tests/unit/test_denoise.py::test_an_output_name_that_is_not_utf8_is_refused",
    "write-fails-midway": "tests/unit/test_denoise.py::test_a_failed_preview_or_timing_write_leaves_no_output",
    "color-black-output": "tests/unit/test_denoise.py::test_a_black_image_denoises_to_black",
    "workflow-sigkill": "tests/system/test_workflow.py::test_killed_runs_resume_to_identical_outputs",
}


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def run_cli(argv, capsys) -> tuple[int, str]:
    try:
        rc = main(["denoise", "--threads", "1", *argv])
    except SystemExit as exit_:  # argparse
        rc = exit_.code
    return rc, capsys.readouterr().err


def names_a_file_or_option(line: str, argv) -> bool:
    """An error line must name an option or one of the command line's files."""
    files = {Path(a).name for a in argv if not a.startswith("--") and Path(a).name}
    return bool(re.search(r"--[a-z]", line)) or any(name in line for name in files)


@pytest.fixture
def case_folder(tmp_path, monkeypatch, untrained_srd):
    monkeypatch.chdir(tmp_path)
    shutil.copy(untrained_srd, tmp_path / "m.onnx")
    return tmp_path


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_case(case, case_folder, capsys, caplog):
    argv = case.argv(case_folder, case_folder / "m.onnx")
    before = snapshot(case_folder)
    rc, err = run_cli(argv, capsys)
    assert rc == case.exit, err
    assert "Traceback" not in err
    after = snapshot(case_folder)
    assert {k: v for k, v in after.items() if k in before} == before  # inputs untouched
    hidden = [p.name for p in case_folder.rglob(".*")]
    assert hidden == [], f"temporary files left: {hidden}"
    if case.exit:
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert case.message in lines[0]
        assert names_a_file_or_option(lines[0], argv), lines[0]
        assert after == before  # nothing written
    else:
        outputs = {Path(argv[i + 1]) for i, a in enumerate(argv) if a in ("--out", "--preview")}
        assert set(after) - set(before) == outputs
        assert np.isfinite(exr.read_rgb(case_folder / argv[argv.index("--out") + 1])).all()
        warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
        if case.message:
            assert any(case.message in w for w in warnings), warnings
        else:  # docs/robustness.md: a warning only where the message column has one
            assert warnings == []


def doc_rows() -> dict[str, list[str]]:
    rows = {}
    for line in DOC.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| `") and len(cells) == 6:
            rows[cells[0].strip("`")] = cells
    return rows


def test_the_table_in_docs_lists_every_case_and_each_row_has_a_test():
    rows = doc_rows()
    assert len(rows) >= 60
    cases = {c.id: c for c in CASES}
    assert set(rows) == set(cases) | set(OTHER_TESTS)
    for id_, (_, area, what, exit_, message, test) in rows.items():
        if id_ in cases:
            case = cases[id_]
            assert (area, what, exit_) == (case.area, case.what, str(case.exit)), id_
            assert message.strip("`") == case.message or (not case.message and message == "–")
            assert test == f"`test_hostile_case[{id_}]`"
        else:
            path, name = OTHER_TESTS[id_].split("::")
            assert test == f"`{name}`", id_
            assert f"def {name}(" in (DOC.parents[1] / path).read_text(), OTHER_TESTS[id_]


def table() -> str:
    """The CLI rows of docs/robustness.md (``python tests/unit/test_robustness.py``)."""
    lines = []
    for c in CASES:
        message = f"`{c.message}`" if c.message else "–"
        lines.append(
            f"| `{c.id}` | {c.area} | {c.what} | {c.exit} | {message} | `test_hostile_case[{c.id}]` |"
        )
    return "\n".join(lines)


# --- signals and file systems: each its own test (rows in OTHER_TESTS) ---


# The child's entry point: Python's own SIGINT handler back (a shell without job control
# starts background jobs, e.g. `make test &`, with SIGINT ignored, and a child keeps
# that), and the output's writer made to say when its temporary file is written, then
# wait a minute before the rename: the signal lands mid-write however fast or loaded the
# machine is.
INTERRUPTIBLE_DENOISE = """
import contextlib, pathlib, runpy, signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)
import specdenoise.files as files
real, written = files.atomic_paths, pathlib.Path(sys.argv.pop(1))
@contextlib.contextmanager
def written_then_slow(*args, **kwargs):
    with real(*args, **kwargs) as temporaries:
        yield temporaries
        written.touch()
        time.sleep(60)
files.atomic_paths = written_then_slow
runpy.run_module("specdenoise", run_name="__main__", alter_sys=True)
"""


def interrupt_mid_run(folder, venv_env, signum) -> tuple[int, str]:
    src = write_exr(folder / "in.exr", color_channels())
    before = snapshot(folder)
    written = folder.parent / f"{folder.name}.tmp-written"
    cmd = [sys.executable, "-c", INTERRUPTIBLE_DENOISE, str(written), "denoise"]
    proc = subprocess.Popen(
        [*cmd, "--method", "oidn", "--color", str(src), "--out", str(folder / "out.exr")],
        env=venv_env,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not written.exists():
        assert proc.poll() is None, f"the denoise ended before its write: {proc.stderr.read()}"
        assert time.monotonic() < deadline, "no output written within 120 s"
        time.sleep(0.05)
    temporaries = [p.name for p in folder.iterdir() if Path(p.name) not in before]
    assert temporaries and not (folder / "out.exr").exists(), temporaries  # mid-write
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert snapshot(folder) == before, "an output or temporary file was left"
    return proc.returncode, err


def test_sigterm_mid_run_leaves_nothing(tmp_path, venv_env):
    rc, err = interrupt_mid_run(tmp_path, venv_env, signal.SIGTERM)
    assert rc == 128 + signal.SIGTERM and "Traceback" not in err
    assert err.strip().splitlines()[-1] == (
        "specdenoise denoise: terminated (SIGTERM); unfinished outputs removed"
    )


def test_sigint_mid_run_leaves_nothing(tmp_path, venv_env):
    rc, err = interrupt_mid_run(tmp_path, venv_env, signal.SIGINT)
    assert rc == 128 + signal.SIGINT and "Traceback" not in err
    assert err.strip().splitlines()[-1].endswith("interrupted (SIGINT); unfinished outputs removed")


@pytest.fixture
def small_tmpfs(tmp_path):
    """A 1 MB tmpfs (root only: skipped where mounting is not allowed)."""
    mount = tmp_path / "fs"
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mount)],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip() or done.returncode}")
    yield mount
    subprocess.run(["umount", "-l", str(mount)], check=False)


def test_read_only_file_system(small_tmpfs, tmp_path, capsys):
    src = full(tmp_path)
    subprocess.run(["mount", "-o", "remount,ro", str(small_tmpfs)], check=True)
    rc, err = run_cli(oidn(str(src), str(small_tmpfs / "out.exr")), capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "out.exr: cannot" in err and "Read-only file system" in err
    assert list(small_tmpfs.iterdir()) == []


def test_full_file_system(small_tmpfs, tmp_path, capsys):
    """A 1 MB file system and a ≈ 3 MB output: the write fails, the temporary goes."""
    rng = np.random.default_rng(0)
    src = write_exr(tmp_path / "noise.exr", color_channels(rgb=rng.uniform(0, 1, (400, 600, 3))))
    rc, err = run_cli(oidn(str(src), str(small_tmpfs / "out.exr")), capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "out.exr: cannot write" in err and re.search("No space left|space", err)
    assert list(small_tmpfs.iterdir()) == []


if __name__ == "__main__":
    print(table())
