"""SRd inference with onnxruntime, from the ``.onnx`` file alone.

::

    model = load_srd("srd.onnx", threads=0)   # features/transform from the ONNX metadata
    model.features     # ("color", "oidn", "chroma_transfer", "albedo", "normal", "depth")
    rgb = model.denoise({"color": …, "oidn": …, "albedo": …, "normal": …, "depth": …})

Inputs are H×W×3 (depth H×W×1 or H×W) float32 linear HDR; the output is H×W×3
float32 linear HDR. A model with the ``spp_level`` feature is also told the noisy
color's sample count (``model.denoise(…, spp=1024)``; without it, the count it was
trained at). A model with the ``oidn`` feature (the gated and guided designs) also
needs OIDN's output of the same noisy color under ``"oidn"``; ``model.guide``
says with which OIDN quality it was trained. Large frames go through the network in overlapping tiles whose
outputs are blended with weights that ramp linearly across the overlap (never at
the image border), so a 4K frame needs only one tile's activations at a time.
The transforms (incl. depth's per-image normalization) run on the whole frame
first, so tiling changes nothing but the network's view of its context.

A model may carry a **glass expert** (``specdenoise export --expert``): a second
network in the same file (picked by the graph's boolean input ``use_expert``) whose
output replaces the model's own inside :func:`specdenoise.features.glass_mask`; it runs
only on the tiles that hold mask pixels, so its cost scales with the glass on screen.
``model.expert`` is its metadata (None without one).

A one-logit gate's file also carries a **native gate** (``specdenoise export``): the
graph's input ``native_gate`` (false by default) stops each network before its head, and
:class:`NativeGate` computes the logits in C and the blend in numpy, ≈ 0.93–0.96× of SRd's
time for the same output to float rounding (onnxruntime computes a convolution to one
channel as sixteen).

Files in, files out: ``specdenoise denoise --method srd`` (:mod:`specdenoise.denoise`).
"""

from __future__ import annotations

import collections
import json
import math
import os
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import onnxruntime as ort
from onnxruntime.capi import onnxruntime_pybind11_state as ort_state

from specdenoise import _gate
from specdenoise.design import DEFAULT_OVERLAP, DEFAULT_TILE, DOWNSAMPLING
from specdenoise.errors import SpecdenoiseError
from specdenoise.features import (
    MAX_TRANSFER_RADIUS,
    TRANSFER_ALBEDO,
    TRANSFER_NEGATIVES,
    TRANSFER_SIGMAS,
    NetworkInput,
    color_inverse,
    glass_mask,
    input_channels,
    transfer_albedo,
    transfer_negatives,
)
from specdenoise.oidn import QUALITIES
from specdenoise.sanitize import sanitize

OPTIMIZATION_LEVELS = {
    "disable": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
    "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
    "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
    "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
}


def tile_layout(length: int, tile: int, overlap: int) -> tuple[int, list[int]]:
    """(tile size, tile origins) along one axis.

    The fewest tiles of at most ``tile`` px that overlap by at least ``overlap``,
    all of one size (rounded up to a multiple of 16, the network's own padding
    unit, where that still fits), spread evenly: a 1280-px axis with tile 512 and
    overlap 32 gets three 448-px tiles, not 512-px ones that overlap by 224.
    """
    if length <= tile:
        return length, [0]
    n = math.ceil((length - overlap) / (tile - overlap))
    size = -(-(length + (n - 1) * overlap) // n)
    size = min(tile, size + (-size) % DOWNSAMPLING)
    return size, [i * (length - size) // (n - 1) for i in range(n)]


def blend_weights(length: int, overlap: int, first: bool, last: bool) -> np.ndarray:
    """1-D tile weights: 1 inside, a linear ramp over ``overlap`` px toward each neighbour."""
    w = np.ones(length, dtype=np.float32)
    n = min(overlap, length)
    if n:
        ramp = ((np.arange(n) + 0.5) / n).astype(np.float32)
        if not first:
            w[:n] = np.minimum(w[:n], ramp)
        if not last:
            w[-n:] = np.minimum(w[-n:], ramp[::-1])
    return w


def tiled(fn, image, tile: int, overlap: int, workers: int = 1) -> np.ndarray:
    """Apply ``fn`` to overlapping tiles of ``image`` and blend the results.

    ``fn(patch, top, left)``: an h×w×C tile whose first pixel is the image's
    (``top``, ``left``) → h×w×K.

    ``image``: an H×W×C array, or a :class:`specdenoise.features.NetworkInput` (anything
    with ``height``, ``width`` and ``rows(top, bottom, out)``), whose rows are then made
    one band of tiles at a time, each into the memory of the band before the last (a
    1080p band's input is ≈ 50 MB, which the allocator would otherwise map afresh for
    each: above glibc's 32 MB ceiling for reusing freed memory).

    ``workers`` > 1: that many tiles run at once, and the next band is made while the
    tiles of this one run. Outputs are blended in tile order, so the result is the same
    to the bit for any count.
    """
    if tile < 1 or overlap < 0 or 2 * overlap > tile:
        raise SpecdenoiseError(
            f"tile={tile}, overlap={overlap}: need tile ≥ 1 and 0 ≤ 2·overlap ≤ tile"
        )
    h, w = image.shape[:2] if isinstance(image, np.ndarray) else (image.height, image.width)
    (tile_h, ys), (tile_w, xs) = tile_layout(h, tile, overlap), tile_layout(w, tile, overlap)
    at_once = min(workers, len(ys) * len(xs))
    pool = ThreadPoolExecutor(at_once, "srd-tile") if at_once > 1 else None
    # Band memories in use at once: the band whose tiles run, and the next one.
    memories = [None] * (2 if pool else 1)
    total, weight = None, np.zeros((h, w, 1), dtype=np.float32)
    pending = collections.deque()  # (band index, tile index, future of fn's output)

    def blend_oldest() -> None:
        nonlocal total
        i, j, future = pending.popleft()
        out = future.result()
        y0, x0 = ys[i], xs[j]
        th, tw = out.shape[:2]
        wy = blend_weights(th, overlap, i == 0, i == len(ys) - 1)
        wx = blend_weights(tw, overlap, j == 0, j == len(xs) - 1)
        wt = (wy[:, None] * wx[None, :])[..., None]
        if total is None:
            total = np.zeros((h, w, out.shape[-1]), dtype=np.float32)
        total[y0 : y0 + th, x0 : x0 + tw] += wt * out
        weight[y0 : y0 + th, x0 : x0 + tw] += wt

    try:
        for i, y0 in enumerate(ys):
            while pending and pending[0][0] <= i - len(memories):
                blend_oldest()  # the band that last used this band's memory
            if isinstance(image, np.ndarray):
                band = image[y0 : y0 + tile_h]
            else:
                slot = i % len(memories)
                band = image.rows(y0, y0 + tile_h, out=memories[slot])
                memories[slot] = band.transpose(2, 0, 1)  # its channel-first planes
            for j, x0 in enumerate(xs):
                patch = band[:, x0 : x0 + tile_w]
                if pool is None:
                    future = Future()
                    future.set_result(fn(patch, y0, x0))
                else:
                    future = pool.submit(fn, patch, y0, x0)
                pending.append((i, j, future))
            del band
        while pending:
            blend_oldest()
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    total /= weight
    return total


# What onnxruntime raises for a file it cannot load (zero bytes, not ONNX, bad graph).
ORT_LOAD_ERRORS = (
    ort_state.Fail,
    ort_state.InvalidArgument,
    ort_state.InvalidGraph,
    ort_state.InvalidProtobuf,
    ort_state.NoModel,
    ort_state.NoSuchFile,
    ort_state.NotImplemented,
    ort_state.RuntimeException,
)
# Outputs with more non-finite values than this fraction are an error, not a warning.
MAX_NONFINITE_OUTPUT = 1e-3
# Network runs at once over a frame's tiles, on the session's threads: onnxruntime's two
# threads on one tile are only ≈ 1.4× one thread, and two runs at once fill the gaps
# (SRd at 1080p 0.82×, at 720p 0.94×). Each running 512-px tile holds ≈ 70–110 MB of
# activations, hence no more (docs/decisions.md, "SRd's tiles two at a time").
TILES_AT_ONCE = 2
# SRd.memory_mb's bound: a frame's planes, transfer passes and outputs (with a margin
# over the measured 71–80 MB a megapixel), the running tiles' activations and the two
# bands of network input in use at once (fixed: 200 MB measured at 1080p).
SRD_BYTES_PER_PIXEL = 100
SRD_FIXED_MB = 224
# The graph's output, and the boolean input that picks the glass expert where it has one.
OUTPUT, USE_EXPERT = "output", "use_expert"
# The graph's boolean input, false by default, that stops each network before its gate
# head (specdenoise.export, "native gate"): SRd then computes the logits in C.
NATIVE_GATE = "native_gate"
# What an expert's metadata may name as the pixels it replaces, and the features that
# mask needs (specdenoise.features.glass_mask).
EXPERT_MASKS = {"glass": ("color", "albedo", "normal")}


def check_contract(session: ort.InferenceSession, meta: dict, source: str) -> None:
    """The model's graph and metadata agree with what inference will feed and expect:
    one N×C×H×W input with C the features' channels and free H, W (and the boolean
    ``use_expert`` with a glass expert); one 3-channel output; a color transform this
    code implements. Each problem is one error naming the file."""

    def fail(problem: str):
        raise SpecdenoiseError(f"{source}: not a usable SRd model: {problem}")

    try:
        channels = input_channels(meta["features"])
    except SpecdenoiseError as exc:
        fail(str(exc))
    inputs, outputs = session.get_inputs(), session.get_outputs()
    expert = meta["expert"]
    wanted = 1 if expert is None else 2
    if len(inputs) != wanted or len(outputs) != 1:
        fail(f"expected {wanted} input(s) and 1 output, graph has {len(inputs)} and {len(outputs)}")
    if expert is not None and (inputs[1].name, inputs[1].shape) != (USE_EXPERT, []):
        fail(f"a model with an expert needs a scalar input {USE_EXPERT!r}, not {inputs[1].name!r}")
    if expert is not None:
        mask = expert.get("mask") if isinstance(expert, dict) else None
        if mask not in EXPERT_MASKS:
            fail(f"expert {expert!r}; expected a mask in {list(EXPERT_MASKS)}")
        missing = [f for f in EXPERT_MASKS[mask] if f not in meta["features"]]
        if missing:
            fail(f"the {mask} expert's mask needs the feature(s) {missing}")
    shape = inputs[0].shape
    if len(shape) != 4 or shape[1] != channels:
        fail(f"input shape {shape}; its features {meta['features']} need N×{channels}×H×W")
    if any(isinstance(d, int) for d in shape[2:]):
        fail(f"input shape {shape} has a fixed height/width; export it with dynamic axes")
    out_shape = outputs[0].shape  # the exporter may leave its channel count symbolic
    if len(out_shape) != 4 or (isinstance(out_shape[1], int) and out_shape[1] != 3):
        fail(f"output shape {out_shape}; expected N×3×H×W (R,G,B)")
    transform = meta["transform"]
    if not isinstance(transform, dict) or transform.get("color") != "signed_log1p":
        fail(f"unknown color transform {transform!r}")
    for key in ("exposure", "color_max"):
        value = transform.get(key)
        if not isinstance(value, int | float) or not (0 < value < float("inf")):
            fail(f"transform {key}={value!r}; expected a finite number > 0")
    negatives = transfer_negatives(transform)
    if negatives not in TRANSFER_NEGATIVES:
        fail(f"transform transfer_negatives={negatives!r}; expected one of {TRANSFER_NEGATIVES}")
    sigmas = transform.get("transfer_sigmas", {})
    if not isinstance(sigmas, dict) or any(
        k not in TRANSFER_SIGMAS or not isinstance(v, (int, float)) or not 0 < v < math.inf
        for k, v in sigmas.items()
    ):
        fail(
            f"transform transfer_sigmas={sigmas!r}; expected positive numbers for {TRANSFER_SIGMAS}"
        )
    radius = transform.get("transfer_radius")  # absent: the transfer's default
    if radius is not None and (type(radius) is not int or not 1 <= radius <= MAX_TRANSFER_RADIUS):
        fail(
            f"transform transfer_radius={radius!r}; expected an integer in 1 … {MAX_TRANSFER_RADIUS}"
        )
    cap = transform.get("transfer_cap")  # absent or None: no cap
    if cap is not None and (not isinstance(cap, int | float) or not 0 < cap < math.inf):
        fail(f"transform transfer_cap={cap!r}; expected a number > 0 or null")
    albedo = transfer_albedo(transform)
    if albedo not in TRANSFER_ALBEDO:
        fail(f"transform transfer_albedo={albedo!r}; expected one of {TRANSFER_ALBEDO}")
    if "spp_level" in meta["features"]:
        spp_range, spp_default = transform.get("spp_range"), transform.get("spp_default")
        if not (
            isinstance(spp_range, list)
            and len(spp_range) == 2
            and all(isinstance(v, int | float) and 0 < v < math.inf for v in spp_range)
            and spp_range[0] <= spp_range[1]
        ):
            fail(f"transform spp_range={spp_range!r}; expected [min, max] sample counts")
        if not isinstance(spp_default, int | float) or not 0 < spp_default < math.inf:
            fail(f"transform spp_default={spp_default!r}; expected a positive sample count")
    guide = meta["guide"]
    if guide is not None and (
        not isinstance(guide, dict)
        or guide.get("method") != "oidn"
        or guide.get("quality") not in QUALITIES
    ):
        fail(f"guide {guide!r}; expected null or an OIDN guide with a quality in {QUALITIES}")


class NativeGate:
    """The gate head of a one-candidate gate, outside onnxruntime: the logits of the
    network's last features (a 3×3 convolution, :func:`specdenoise._gate.logits`), their
    sigmoid, and the blend ``guide + σ(logit)·(candidate − guide)`` of the two estimates
    read from the network's input, as the graph's own head computes them (to float
    rounding: export checks)."""

    def __init__(self, guide_offset: int, candidate_offset: int, heads: dict):
        self.guide, self.candidate = guide_offset, candidate_offset
        self.heads = heads  # use_expert → (weight C×3×3 float32, bias)

    def blend(self, x: np.ndarray, features: np.ndarray, use_expert: bool) -> np.ndarray:
        """The transformed h×w×3 output for the input ``x`` (h×w×C) from the network's
        1×C×H×W ``features`` (H, W ≥ h, w: the network's padded size)."""
        weight, bias = self.heads[bool(use_expert)]
        h, w = x.shape[:2]
        if (
            features.ndim != 4
            or features.shape[1] != len(weight)
            or not (features.shape[2] >= h and features.shape[3] >= w)
        ):
            raise SpecdenoiseError(
                f"the network returned features of shape {features.shape}, expected "
                f"1×{len(weight)}×H×W with H ≥ {h}, W ≥ {w}"
            )
        features = np.ascontiguousarray(features[0], np.float32)
        gate = np.empty((h, w), np.float32)
        _gate.logits(features, weight, bias, gate, *features.shape, h, w)
        # σ(l) = 1 / (1 + e^−l) in place: where l < −88, e^−l overflows to inf and its
        # reciprocal is σ's limit, 0. In-place passes: ≈ 1/8 of the time of a two-branch
        # σ and a blend through temporaries (docs/decisions.md, "The native gate's blend").
        np.negative(gate, out=gate)
        with np.errstate(over="ignore"):
            np.exp(gate, out=gate)
        gate += np.float32(1.0)
        np.reciprocal(gate, out=gate)
        guide = x[..., self.guide : self.guide + 3]
        out = np.subtract(x[..., self.candidate : self.candidate + 3], guide)
        out *= gate[..., None]
        out += guide
        return out


def native_gate_record(record, session, channels: int, expert: bool, source: str):
    """The :class:`NativeGate` of a ``specdenoise:native_gate`` record (None without one,
    or where the graph lacks the ``native_gate`` input); a broken record is an error
    naming the file."""
    if record is None:
        return None
    if NATIVE_GATE not in {i.name for i in session.get_overridable_initializers()}:
        return None

    def fail(problem: str):
        raise SpecdenoiseError(f"{source}: broken native gate record: {problem}")

    if not isinstance(record, dict):
        fail(f"{record!r} is not a mapping")
    offsets = [record.get(k) for k in ("guide_offset", "candidate_offset")]
    if any(type(o) is not int or not 0 <= o <= channels - 3 for o in offsets):
        fail(f"offsets {offsets}; expected channels 0 … {channels - 3} of the input")
    heads = {}
    for use_expert, key in [(False, "model")] + ([(True, "expert")] if expert else []):
        head = record.get(key)
        try:
            weight = np.asarray(head["weight"], np.float32)
            bias = float(head["bias"])
        except (TypeError, KeyError, ValueError):
            fail(f"{key!r}: expected a weight (C×3×3) and a bias")
        if weight.ndim != 3 or weight.shape[1:] != (3, 3) or not np.isfinite(weight).all():
            fail(f"{key!r} weight of shape {weight.shape}; expected finite C×3×3")
        if not math.isfinite(bias):
            fail(f"{key!r} bias {bias}; expected a finite number")
        heads[use_expert] = (np.ascontiguousarray(weight), bias)
    return NativeGate(*offsets, heads)


class SRd:
    """A loaded SRd ONNX model (see the module docstring)."""

    def __init__(
        self, session: ort.InferenceSession, source: str, threads: int = 1, tiles_at_once: int = 1
    ):
        self.session, self.source = session, source
        # Threads of the numpy feature code (the chroma transfer); 0: all cores.
        self.threads = threads or os.cpu_count() or 1
        # Network runs at once, over tiles (:func:`tiled`), sharing the session's threads.
        self.tiles_at_once = tiles_at_once
        meta = session.get_modelmeta().custom_metadata_map
        try:
            parsed = {
                key: json.loads(meta[f"specdenoise:{key}"])
                for key in ("features", "transform", "architecture")
            }
            parsed["guide"] = json.loads(meta.get("specdenoise:guide", "null"))
            parsed["expert"] = json.loads(meta.get("specdenoise:expert", "null"))
            # int8 or fp32 (the models before int8 export have no record: fp32).
            self.precision = json.loads(meta.get("specdenoise:precision", '"fp32"'))
        except (KeyError, json.JSONDecodeError) as exc:
            raise SpecdenoiseError(
                f"{source}: not an SRd model (metadata {exc} missing or broken)"
            ) from None
        check_contract(session, parsed, source)
        self.guide, self.expert = parsed["guide"], parsed["expert"]
        self.features = tuple(parsed["features"])
        self.transform, self.architecture = parsed["transform"], parsed["architecture"]
        self.input_name = session.get_inputs()[0].name
        self.expert_tiles = 0  # tiles of the last frame that ran the glass expert
        # The gate head's record (None: the graph computes its head, as older files do).
        self.native_gate = native_gate_record(
            json.loads(meta.get(f"specdenoise:{NATIVE_GATE}", "null")),
            session,
            channels=input_channels(self.features),
            expert=self.expert is not None,
            source=source,
        )

    def memory_mb(self, height: int, width: int) -> float:
        """What :meth:`denoise` adds to the process's resident memory for a frame of this
        size, at most: measured 358 MB at 1920×1080 and 833 MB at 3840×2160 (first
        frame, 512-px tiles, two at a time)."""
        return SRD_FIXED_MB + SRD_BYTES_PER_PIXEL * height * width / 2**20

    def run_network(self, x: np.ndarray, use_expert: bool = False) -> np.ndarray:
        """Transformed h×w×C input → transformed h×w×3 output (the glass expert's with
        ``use_expert``)."""
        batch = np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32)
        feed = {self.input_name: batch}
        if self.expert is not None:
            feed[USE_EXPERT] = np.array(use_expert)
        if self.native_gate is not None:
            feed[NATIVE_GATE] = np.array(True)
            return self.native_gate.blend(x, self.session.run(None, feed)[0], use_expert)
        out = self.session.run(None, feed)[0]
        if out.ndim != 4 or out.shape[1] != 3:
            raise SpecdenoiseError(
                f"{self.source}: the network returned shape {out.shape}, expected 1×3×H×W"
            )
        return out[0].transpose(1, 2, 0)

    def denoise(
        self,
        inputs: dict[str, np.ndarray],
        tile: int = DEFAULT_TILE,
        overlap: int = DEFAULT_OVERLAP,
        spp: float | None = None,
    ) -> np.ndarray:
        """``spp``: the noisy color's sample count, for a model told it (the
        ``spp_level`` feature; None: the sample count it was trained at); others ignore it."""
        frame = NetworkInput(inputs, self.features, self.transform, self.threads, spp)
        mask = None
        if self.expert is not None:
            mask = glass_mask(*(frame.finite[f] for f in EXPERT_MASKS[self.expert["mask"]]))
        expert_runs = []  # appended to from the tile threads (list.append is atomic)

        def network(patch, top, left):
            y = self.run_network(patch)
            inside = None if mask is None else mask[top : top + len(y), left : left + y.shape[1]]
            if inside is not None and inside.any():
                expert_runs.append((top, left))
                y = np.where(inside[..., None], self.run_network(patch, use_expert=True), y)
            return y

        y = tiled(network, frame, tile, overlap, workers=self.tiles_at_once)
        self.expert_tiles = len(expert_runs)
        scale = frame.scale
        del frame
        bad = np.count_nonzero(~np.isfinite(y))
        if bad > MAX_NONFINITE_OUTPUT * y.size:
            raise SpecdenoiseError(
                f"{self.source}: the network's output is {100 * bad / y.size:.2g} % non-finite "
                f"(more than {100 * MAX_NONFINITE_OUTPUT:g} %); the model is broken"
            )
        if bad:
            y = sanitize(y, f"{self.source} output")[0]
        return color_inverse(y, scale, self.transform["color_max"])


def load_srd(onnx_path: str | Path, threads: int = 0, optimization: str = "all") -> SRd:
    """Load ``onnx_path`` for CPU inference; ``threads=0`` lets onnxruntime choose.
    Up to :data:`TILES_AT_ONCE` tiles of a frame run at once on those threads."""
    path = Path(onnx_path)
    if not path.is_file():
        raise SpecdenoiseError(f"{path}: no such model file")
    tiles_at_once = min(TILES_AT_ONCE, threads or os.cpu_count() or 1)
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    # Idle intra-op threads sleep instead of spinning: between a frame's network runs
    # the chroma transfer and the input transforms need those cores (docs/decisions.md,
    # "onnxruntime's threads do not spin").
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.graph_optimization_level = OPTIMIZATION_LEVELS[optimization]
    # Errors only: onnxruntime warns about the graph itself (e.g. that ``native_gate``, an
    # input with a default, is not a constant), which a user of the file cannot act on.
    options.log_severity_level = 3
    try:
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except ORT_LOAD_ERRORS as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SpecdenoiseError(f"{path}: not a loadable ONNX model ({reason})") from None
    return SRd(session, str(path), threads, tiles_at_once)
