"""``specdenoise denoise``: denoise an EXR from any renderer with SRd, OIDN, or both.

Input channels (OpenEXR names): color ``R, G, B`` (linear, HDR); aux ``albedo.R,
albedo.G, albedo.B``, ``N.X, N.Y, N.Z`` (unit shading normals), ``Z`` (distance
along the ray), in the color file or in a second file (``--aux``). A renderer that
names them otherwise is told with ``--channels`` (Mitsuba's ``aov`` integrator with
``albedo:albedo,nn:sh_normal,dd:depth``: ``--channels normal=nn --channels depth=dd.T``);
one without depth, with ``--no-depth`` (SRd sees a constant depth, which costs little). The SRd
model's ONNX metadata says which aux features it needs. A model told the sample
count (the ``spp_level`` feature) gets it from ``--spp``, else from the color file's
header (specdenoise's renders record it), else it assumes the count it was trained at.

Methods: ``oidn`` (OIDN alone), ``srd`` (the network alone), ``final`` (Y from
OIDN, U, V from SRd; see :mod:`specdenoise.compose`). A gated or guided SRd model
(the default run's ``gated_spp`` is one) also reads OIDN's output of the same color: it is
computed here, or read from ``--oidn`` when the caller has it already. Before any
denoiser, non-finite values and fireflies are handled (:mod:`specdenoise.sanitize`).
Every problem is one error line naming the file or option; nothing is written unless
everything succeeded; the output keeps the input's windows and standard attributes.
Hostile cases and what each gives: ``docs/robustness.md``.

Several frames in one process (an animation, a scene's views): ``--color`` and ``--out``
take one path per frame (or ``--out-dir``: each output named as its input), and
``--aux``, ``--oidn``, ``--preview``, ``--timing`` one per frame or none. Imports, the
model and its compiled kernel are then loaded once, not per frame. Every path is checked
before the first frame is denoised; a frame that fails later stops the command, and the
frames before it keep their (complete) outputs.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import time
from pathlib import Path

import numpy as np

from specdenoise import color, exr
from specdenoise.compose import DEFAULT_DOMAIN, DOMAINS, compose, require_same_size
from specdenoise.design import DEFAULT_OVERLAP, DEFAULT_TILE
from specdenoise.errors import SpecdenoiseError
from specdenoise.features import (
    brightness_normalization,
    scale_free_autoexposure,
    source_features,
)
from specdenoise.files import (
    atomic_paths,
    check_output_paths,
    json_text,
    write_error_reason,
    writing,
)
from specdenoise.oidn import QUALITIES, denoise_oidn, filter_key, release_filter, set_threads
from specdenoise.sanitize import clamp_fireflies, sanitize
from specdenoise.timing import add_timing_option, timing_record

log = logging.getLogger(__name__)

METHODS = ("final", "srd", "oidn")
OIDN_AUX = ("albedo", "normal")
DEFAULT_MAX_MEMORY_MB = 2048
# OIDN's scratch never gets less than this (below it, OIDN's tiles get tiny and slow:
# 256 MB took 2× the time of 512 MB on a 1500×1500 frame).
MIN_OIDN_MEMORY_MB = 256


def resident_mb(field: str = "VmRSS") -> float:
    """This process's resident memory now (``VmRSS``) or its peak (``VmHWM``), from
    Linux's /proc; 0 where that is not available."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(f"{field}:"):
                return int(line.split()[1]) / 1024  # kB
    except (OSError, IndexError, ValueError):
        pass
    return 0.0


def peak_resident_mb() -> float:
    """Peak since exec. Not ru_maxrss: that keeps the parent's size at fork (a 600 MB
    pytest or Snakemake), which this process never used."""
    return resident_mb("VmHWM")


def oidn_memory_share(max_memory_mb: int, color: np.ndarray) -> int:
    """OIDN's maxMemoryMB: the budget less what this process holds, OIDN's input copy
    and output, and as much again for OIDN's own overshoot of its bound."""
    if max_memory_mb <= 0:
        return 0
    held = resident_mb() + 3 * color.nbytes / 2**20
    share = max(MIN_OIDN_MEMORY_MB, int(max_memory_mb - held))
    log.debug("OIDN gets %d MB of the %d MB budget (%.0f MB held)", share, max_memory_mb, held)
    return share


def read_inputs(
    color_path: str,
    aux_path: str | None,
    features: tuple[str, ...],
    channels: dict[str, tuple[str, ...]] | None = None,
    constant_depth: bool = False,
) -> dict[str, np.ndarray]:
    """Color from ``color_path``, each other feature from ``aux_path`` (or the color file), all
    one size. ``channels``: the channel names of a feature whose file names it otherwise
    (``--channels``); the others have :data:`specdenoise.exr.FEATURE_CHANNELS`'.
    ``constant_depth``: a depth feature is not read but made constant (``--no-depth``)."""
    names = exr.FEATURE_CHANNELS | (channels or {})
    color_channels = exr.read_exr(color_path)
    inputs = {"color": stack_feature(color_channels, "color", names["color"], color_path)}
    if constant_depth and "depth" in features:
        # Any constant: the network sees depth relative to the image's largest.
        inputs["depth"] = np.ones(inputs["color"].shape[:2] + (1,), np.float32)
        features = tuple(f for f in features if f != "depth")
    aux_features = [f for f in features if f != "color"]
    if aux_features:
        aux_source = aux_path or color_path
        # The color file named again as --aux is not decoded twice (≈ 0.2 s at 1080p).
        same_file = not aux_path or (
            os.path.isfile(aux_path) and os.path.samefile(aux_path, color_path)
        )
        aux_channels = color_channels if same_file else exr.read_exr(aux_path)
        for feature in aux_features:
            try:
                inputs[feature] = stack_feature(aux_channels, feature, names[feature], aux_source)
            except exr.ExrError as exc:
                # Without aux, SRd loses to OIDN on most unseen views (docs/decisions.md,
                # "SRd without aux features"): point to the method that needs none.
                hint = (
                    "" if aux_path else "; pass --aux FILE if the aux features are in another file"
                )
                if feature == "depth":
                    hint += "; --no-depth runs SRd without it (a constant depth)"
                hint += ", or use --method oidn (no aux needed)"
                raise exr.ExrError(f"{exc}{hint}") from None
        require_same_size({color_path: inputs["color"], aux_source: inputs[aux_features[0]]})
    return inputs


def stack_feature(channels: dict, feature: str, names: tuple[str, ...], source: str) -> np.ndarray:
    """``exr.stack`` of one feature; where its channels are missing, the error names the
    feature and, if the file has a layer that may hold them, the ``--channels`` that reads it."""
    try:
        return exr.stack(channels, names, source)
    except exr.ExrError as exc:
        hint = f"; needed for the '{feature}' feature" if feature != "color" else ""
        layers = exr.likely_layers(channels, feature)
        if len(layers) == 1:
            hint += f"; if layer {layers[0]} holds them: --channels {feature}={layers[0]}"
        elif layers:
            suffixes = "/".join(exr.FEATURE_SUFFIXES[feature])
            hint += (
                f"; name the layer that holds them, --channels {feature}=LAYER "
                f"(layers with {suffixes}: {', '.join(layers)})"
            )
        raise exr.ExrError(f"{exc}{hint}") from None


def denoise_image(
    inputs: dict[str, np.ndarray],
    method: str,
    model=None,
    domain: str = DEFAULT_DOMAIN,
    exposure: float = 1.0,
    quality: str = "high",
    oidn_aux: bool = False,
    source: str = "input",
    aux_source: str | None = None,
    tiling: dict | None = None,
    oidn: np.ndarray | None = None,
    keep_fireflies: bool = False,
    max_memory_mb: int = DEFAULT_MAX_MEMORY_MB,
    spp: float | None = None,
    keep_oidn_filter: bool = True,
) -> tuple[np.ndarray, dict[str, float]]:
    """The denoised H×W×3 image and the seconds each step took. ``oidn``: OIDN's
    output of this color, if the caller has it (else it is computed when needed).
    ``spp``: the color's sample count, for a model told it (None: as trained).
    ``max_memory_mb``: the process's memory budget (0: none); OIDN gets what the
    process does not hold yet when it starts. ``keep_oidn_filter``: OIDN's filter and
    its scratch memory stay for the next frame (:class:`specdenoise.oidn.RetainedFilter`);
    False, for a process's last frame, frees them before SRd runs, whose memory then
    comes from what OIDN touched (a single 1080p ``final``: 0.92× the time).
    ``source`` names the color in warnings, ``aux_source`` the other features (default:
    ``source``)."""
    finite = {
        f: sanitize(a, f"{source if f == 'color' else aux_source or source} {f}")[0]
        for f, a in inputs.items()
    }
    if not keep_fireflies:
        finite["color"], _ = clamp_fireflies(finite["color"], f"{source} color")
    if not finite["color"].any():
        # No light anywhere: black is the answer (OIDN alone returned values of ≈ 4e-6).
        log.info("%s: the color is black everywhere; the output is black", source)
        return np.zeros_like(finite["color"], dtype=np.float32), {}
    gain = brightness_normalization(finite["color"])
    if gain != 1.0:
        log.info(
            "%s: at this brightness the autoexposure's 1e-8 floor would drop blocks; "
            "denoised at ×%g (a power of two) and scaled back",
            source,
            gain,
        )
        finite["color"] = finite["color"] * np.float32(gain)
        oidn = None if oidn is None else oidn * np.float32(gain)
        exposure = exposure / gain
    seconds = {}
    guided = model is not None and "oidn" in source_features(model.features)
    if oidn is None and (method in ("oidn", "final") or guided):
        aux = {f: finite[f] for f in OIDN_AUX} if oidn_aux else {}
        # A kept filter of another frame size is not memory this frame can use: freed
        # first, it is not counted as held in OIDN's share below.
        release_filter(unless_for=filter_key(finite["color"], aux, quality))
        oidn, seconds["oidn_seconds"] = denoise_oidn(
            finite["color"],
            **aux,
            quality=quality,
            source=source,
            max_memory_mb=oidn_memory_share(max_memory_mb, finite["color"]),
        )
    if method in ("srd", "final"):
        height, width = finite["color"].shape[:2]
        over_budget = max_memory_mb and (
            resident_mb() + model.memory_mb(height, width) > max_memory_mb
        )
        if over_budget or not keep_oidn_filter:
            release_filter()  # OIDN's kept scratch makes room for SRd's
        start = time.perf_counter()
        features = {f: oidn if f == "oidn" else finite[f] for f in source_features(model.features)}
        srd = model.denoise(features, **(tiling or {}), spp=spp)
        seconds["srd_seconds"] = time.perf_counter() - start
        if model.expert is not None:
            log.info("%s: the glass expert ran on %d tile(s)", source, model.expert_tiles)
    if method == "oidn":
        out = oidn
    elif method == "srd":
        out = srd
    else:
        start = time.perf_counter()
        out = compose(
            srd,
            oidn,
            domain,
            exposure,
            sources=(f"SRd output of {source}", f"OIDN output of {source}"),
        )
        seconds["compose_seconds"] = time.perf_counter() - start
    return (out if gain == 1.0 else out * np.float32(1.0 / gain)), seconds


def write_outputs(
    out_path: str,
    rgb: np.ndarray,
    meta: dict,
    preview_path: str | None,
    exposure: float,
    attributes: dict | None = None,
    timing_path: str | None = None,
    timing: dict | None = None,
) -> None:
    """The EXR (with the input's carried header ``attributes``) and, if asked, a
    tonemapped 8-bit sRGB PNG (the evaluation's tonemap) and the ``timing`` JSON.

    All are written to temporaries and renamed into place together (the EXR last), so
    a failure leaves none of them (:func:`specdenoise.files.atomic_paths`).
    """
    targets = [(p, s) for p, s in ((preview_path, ".png"), (timing_path, ".json")) if p]
    try:
        with atomic_paths(*targets, (out_path, ".exr")) as temporaries:
            *others, exr_temporary = temporaries
            written = dict(zip((p for p, _ in targets), others, strict=True))
            if preview_path:
                from matplotlib.image import imsave

                with writing(preview_path):
                    image = color.to_uint8(color.tonemap(rgb, exposure))
                    imsave(written[preview_path], image, format="png")
            if timing_path:
                with writing(timing_path):
                    written[timing_path].write_text(json_text(timing))
            exr.write_exr_into(
                exr_temporary, exr.unstack(rgb, exr.COLOR), meta, attributes, shown_as=out_path
            )
    except OSError as exc:  # a temporary's creation or a rename: the error names its target
        raise SpecdenoiseError(
            f"{exc.filename or out_path}: cannot write ({write_error_reason(exc)})"
        ) from None


def add_parser(sub) -> None:
    p = sub.add_parser(
        "denoise",
        help="denoise an EXR from any renderer (SRd chroma + OIDN luminance, or either alone)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--color",
        required=True,
        nargs="+",
        metavar="EXR",
        help="noisy render with channels R,G,B (linear HDR); several: one frame each",
    )
    p.add_argument(
        "--aux",
        nargs="+",
        metavar="EXR",
        help="aux features (albedo.R/G/B, N.X/Y/Z, Z) if they are not in --color's file",
    )
    p.add_argument(
        "--channels",
        action="append",
        type=channels_option,
        default=[],
        metavar="FEATURE=NAMES",
        help="channel names of a feature (color, albedo, normal, depth) that the files name "
        "otherwise: comma-separated (normal=nn.X,nn.Y,nn.Z; depth=dd.T), or the layer that "
        "holds them (normal=nn); repeat for each feature",
    )
    p.add_argument(
        "--oidn",
        nargs="+",
        metavar="EXR",
        help="OIDN's output of --color (R,G,B), if already computed: used instead of running OIDN",
    )
    p.add_argument(
        "--model",
        metavar="ONNX",
        help="SRd model (srd.onnx from specdenoise export); required for srd and final",
    )
    p.add_argument(
        "--method",
        choices=METHODS,
        default="final",
        help="final: Y from OIDN + U,V from SRd (default); srd or oidn alone",
    )
    outputs = p.add_mutually_exclusive_group(required=True)
    outputs.add_argument(
        "--out",
        nargs="+",
        metavar="EXR",
        help="output EXR (R,G,B, linear); one per --color input",
    )
    outputs.add_argument(
        "--out-dir",
        metavar="DIR",
        help="instead of --out: each output into this existing folder, named as its input",
    )
    p.add_argument(
        "--preview",
        nargs="+",
        metavar="PNG",
        help="also write a tonemapped sRGB PNG of the output",
    )
    p.add_argument(
        "--exposure",
        type=exposure_option,
        default="auto",
        help="exposure of the preview and of the display composition domain: a number > 0, "
        "or auto (default): OIDN's autoexposure of --color, so that a brighter render gives "
        "the same result scaled",
    )
    p.add_argument(
        "--spp",
        type=positive_int,
        default=None,
        help="samples per pixel of --color (every frame), for an SRd model told the sample "
        "count; default: the count in the file's header (specdenoise's renders record it), "
        "else the count the model was trained at",
    )
    p.add_argument(
        "--domain",
        choices=DOMAINS,
        default=DEFAULT_DOMAIN,
        help=f"composition domain of final (default: {DEFAULT_DOMAIN}); display mixes Y and "
        "U, V of the tonemapped values at --exposure, so it depends on the exposure (an "
        "exposure far above the image's own makes its colors unstable)",
    )
    p.add_argument(
        "--quality", choices=QUALITIES, default="high", help="OIDN filter quality (default: high)"
    )
    p.add_argument(
        "--oidn-aux",
        action="store_true",
        help="give OIDN albedo and normal too (default: noisy color only)",
    )
    p.add_argument(
        "--no-depth",
        action="store_true",
        help="the renders have no depth: SRd gets a constant depth instead (on validation "
        "data Final within 0.03 dB of the real depth's; albedo and normals are still needed)",
    )
    p.add_argument(
        "--threads",
        type=thread_count,
        default=0,
        help="CPU threads for OIDN, onnxruntime and EXR (de)compression (0: all cores)",
    )
    p.add_argument(
        "--max-memory-mb",
        type=memory_mb,
        default=DEFAULT_MAX_MEMORY_MB,
        metavar="MB",
        help=f"memory budget of the process (default {DEFAULT_MAX_MEMORY_MB}; 0: none): OIDN "
        f"denoises in tiles within what is left of it (at least {MIN_OIDN_MEMORY_MB} MB), "
        "SRd works in tiles of --tile; a warning says if the peak went above it",
    )
    p.add_argument(
        "--keep-fireflies",
        action="store_true",
        help="do not scale down pixels far brighter than their neighbourhood "
        "(default: each pixel above 100x its level is clamped to it, with a warning)",
    )
    p.add_argument(
        "--tile",
        type=positive_int,
        default=DEFAULT_TILE,
        help=f"SRd tile size in pixels (default {DEFAULT_TILE})",
    )
    p.add_argument(
        "--overlap",
        type=nonnegative_int,
        default=DEFAULT_OVERLAP,
        help=f"overlap of SRd tiles in pixels (default {DEFAULT_OVERLAP})",
    )
    add_timing_option(p, per_frame=True)
    p.set_defaults(func=run)


def nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be ≥ 0, got {value}")
    return value


def positive_int(text: str) -> int:
    value = nonnegative_int(text)
    if value == 0:
        raise argparse.ArgumentTypeError("must be ≥ 1, got 0")
    return value


# Of --threads: far above any machine's cores (onnxruntime cannot start 100,000 threads).
MAX_THREADS = 1024
# Of --max-memory-mb: OIDN takes its share as a 32-bit integer of MB.
MAX_MEMORY_MB = 2**31 - 1


def thread_count(text: str) -> int:
    value = nonnegative_int(text)
    if value > MAX_THREADS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_THREADS}, got {value}")
    return value


def memory_mb(text: str) -> int:
    value = nonnegative_int(text)
    if value > MAX_MEMORY_MB:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_MEMORY_MB} (MB), got {value}")
    return value


def channels_option(text: str) -> tuple[str, tuple[str, ...]]:
    """``FEATURE=NAMES`` → (feature, its channel names); see :func:`exr.feature_channels`."""
    feature, sep, spec = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected FEATURE=NAMES, got {text!r}")
    try:
        return feature.strip(), exr.feature_channels(feature.strip(), spec)
    except exr.ExrError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def channel_names(given: list[tuple[str, tuple[str, ...]]]) -> dict[str, tuple[str, ...]]:
    """``--channels``' pairs as one dict; a feature named twice is an error."""
    names = {}
    for feature, channels in given:
        if feature in names and names[feature] != channels:
            raise SpecdenoiseError(
                f"--channels: {feature} named twice ({','.join(names[feature])} and "
                f"{','.join(channels)})"
            )
        names[feature] = channels
    return names


def exposure_option(text: str) -> str | float:
    if text == "auto":
        return text
    try:
        float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'auto', got {text!r}") from None
    return color.exposure_value(text)


# The command's per-frame paths: --color and --out name the frames, the others are given
# for every frame or for none.
FRAME_PATHS = ("color", "aux", "oidn", "out", "preview", "timing")


def frames_of(args: argparse.Namespace) -> list[dict[str, str | None]]:
    """One dict of paths per frame (option name without dashes → path or None)."""
    count = len(args.color)
    given = {option: getattr(args, option) for option in FRAME_PATHS}
    if args.out_dir is not None:
        if not Path(args.out_dir).is_dir():
            raise SpecdenoiseError(f"--out-dir {args.out_dir}: no such directory")
        given["out"] = [str(Path(args.out_dir) / Path(color).name) for color in args.color]
    for option, paths in given.items():
        if paths is not None and len(paths) != count:
            rule = "one per input" if option == "out" else "one per input, or none"
            raise SpecdenoiseError(
                f"--{option}: {len(paths)} path(s) for {count} --color input(s); give {rule}"
            )
    return [
        {option: (paths or [None] * count)[i] for option, paths in given.items()}
        for i in range(count)
    ]


# What each output writes; a name with another known format's suffix is refused (two
# options' paths swapped, or a PNG asked of --out).
OUTPUT_FORMATS = {
    "--out": ("OpenEXR", ".exr"),
    "--preview": ("a PNG", ".png"),
    "--timing": ("JSON", ".json"),
}
KNOWN_SUFFIXES = (".exr", ".png", ".json", ".jpg", ".jpeg", ".tif", ".tiff", ".hdr", ".webp")


def check_paths(frames: list[dict], model: str | None) -> None:
    """Before any frame: no output destroys an input or another output, and every input
    file exists (a batch then does not stop at a typo after hours of frames)."""

    def label(option: str, i: int) -> str:
        return f"--{option}" if len(frames) == 1 else f"--{option} #{i + 1}"

    outputs, inputs = {}, {"--model": model}
    for i, frame in enumerate(frames):
        outputs |= {label(o, i): frame[o] for o in ("out", "preview", "timing")}
        inputs |= {label(o, i): frame[o] for o in ("color", "aux", "oidn")}
    check_output_paths(outputs, inputs)
    for option, path in outputs.items():
        kind, expected = OUTPUT_FORMATS[option.split()[0]]
        suffix = Path(path or "").suffix.lower()
        if suffix in KNOWN_SUFFIXES and suffix != expected:
            raise SpecdenoiseError(f"{option} {path}: writes {kind}; name it {expected}")
    for option, path in inputs.items():
        if path and option != "--model" and not Path(path).is_file():
            raise exr.ExrError(f"{path}: no such file")


def run(args: argparse.Namespace) -> None:
    if 2 * args.overlap > args.tile:
        raise SpecdenoiseError(
            f"--overlap {args.overlap}: must be at most half of --tile {args.tile}"
        )
    frames = frames_of(args)
    check_paths(frames, args.model)
    channels = channel_names(args.channels)
    if args.no_depth and "depth" in channels:
        raise SpecdenoiseError("--no-depth and --channels depth=…: give one of them")
    features = ("color",) + (OIDN_AUX if args.oidn_aux and args.method != "srd" else ())
    model = None
    if args.model and args.method == "oidn":
        log.warning("--model %s: not used by --method oidn", args.model)
    if args.method in ("srd", "final"):
        if not args.model:
            raise SpecdenoiseError(
                f"--method {args.method} needs --model (the SRd network, srd.onnx)"
            )
        if not Path(args.model).is_file():
            raise SpecdenoiseError(f"{args.model}: no such model file")
        from specdenoise.infer import load_srd

        model = load_srd(args.model, threads=args.threads)
        needed = tuple(f for f in source_features(model.features) if f != "oidn")
        features = tuple(dict.fromkeys(features + needed))
        if args.no_depth and "depth" in needed:
            log.warning(
                '--no-depth: %s gets a constant depth (docs/decisions.md, "SRd without depth")',
                args.model,
            )
        trained_quality = (model.guide or {}).get("quality")
        if trained_quality and trained_quality != args.quality and not args.oidn:
            log.warning(
                "%s was trained on OIDN quality %r; guiding it with --quality %r",
                args.model,
                trained_quality,
                args.quality,
            )
    set_threads(args.threads)
    exr.set_threads(args.threads)
    for i, frame in enumerate(frames):
        denoise_frame(args, frame, model, features, channels, last=i == len(frames) - 1)
    peak = peak_resident_mb()
    if args.max_memory_mb and peak > args.max_memory_mb:
        log.warning(
            "%s: peak memory %.0f MB went above --max-memory-mb %d",
            frames[-1]["color"],
            peak,
            args.max_memory_mb,
        )


def denoise_frame(
    args: argparse.Namespace, frame: dict, model, features, channels: dict, last: bool
) -> None:
    """One frame of :func:`run`: read, denoise, write its outputs (``channels``: the
    features' channel names, see :func:`read_inputs`; ``last``: no frame follows that
    could reuse OIDN's filter)."""
    inputs = read_inputs(frame["color"], frame["aux"], features, channels, args.no_depth)
    exposure = args.exposure
    if exposure == "auto":
        exposure = scale_free_autoexposure(inputs["color"])
    oidn = None
    if frame["oidn"]:
        oidn = exr.read_rgb(frame["oidn"])
        require_same_size({frame["color"]: inputs["color"], frame["oidn"]: oidn})
        oidn, _ = sanitize(oidn, frame["oidn"])
    spp = None
    if model is not None and "spp_level" in model.features:
        spp = sample_count(args.spp, frame["color"], model)
    out, seconds = denoise_image(
        inputs,
        args.method,
        model,
        args.domain,
        exposure,
        args.quality,
        args.oidn_aux,
        source=frame["color"],
        aux_source=frame["aux"],
        tiling={"tile": args.tile, "overlap": args.overlap},
        oidn=oidn,
        keep_fireflies=args.keep_fireflies,
        max_memory_mb=args.max_memory_mb,
        spp=spp,
        keep_oidn_filter=not last,
    )
    meta = {"method": args.method, "source": Path(frame["color"]).name}
    if "oidn_seconds" in seconds:
        meta["oidn_quality"] = args.quality
    if args.method == "final":
        meta["compose_domain"] = args.domain
    attributes = exr.read_carried_attributes(frame["color"])
    compute = sum(seconds.values())
    timing = timing_record(f"denoise_{args.method}", compute, **seconds)
    write_outputs(
        frame["out"], out, meta, frame["preview"], exposure, attributes, frame["timing"], timing
    )
    log.info("%s: %s in %.3f s -> %s", frame["color"], args.method, compute, frame["out"])


def sample_count(option: int | None, color_path: str, model) -> float:
    """The sample count a model told it gets: ``--spp``, else the color file's header
    ``specdenoise:spp``, else the count the model was trained at (said in the log)."""
    if option is not None:
        return option
    recorded = exr.read_metadata(color_path).get("spp")
    try:
        spp = float(recorded)
    except (TypeError, ValueError):
        spp = math.nan
    if math.isfinite(spp) and spp > 0:
        return spp
    trained = model.transform["spp_default"]
    if recorded is not None:
        log.warning(
            "%s: its header's spp %r is not a sample count; taken as %s (as trained)",
            color_path,
            recorded,
            trained,
        )
    else:
        log.info(
            "%s: no sample count in its header nor --spp; taken as %s (as trained)",
            color_path,
            trained,
        )
    return trained
