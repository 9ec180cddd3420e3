"""``specdenoise export``: the trained SRd model as ONNX (opset 17, dynamic N/H/W).

The ``.onnx`` file alone is enough to run the model: its metadata_props carry the
feature list, the transform parameters and the architecture (JSON strings under
``specdenoise:*`` keys). Export checks torch against onnxruntime on a random input
and refuses to write a file whose outputs differ by more than ``PARITY_TOLERANCE``.

``--expert DIR`` adds a glass expert (a model folder with the same features, transform
and architecture, e.g. ``specdenoise train --init``'s fine-tune) and its record under
``specdenoise:expert``. The graph is then one ``If`` node: a boolean input,
``use_expert``, picks the expert's subgraph or the model's, and onnxruntime runs only
the one picked (in a graph with one output per network, it would run both whatever
output is asked for: measured). Inference takes the expert inside the glass mask
(:mod:`specdenoise.infer`).

``--precision int8`` quantizes each network (:mod:`specdenoise.quantize`) and records
``specdenoise:precision``; the float graph is still checked against torch first.

A gate of one candidate and one logit (the default design) also gets a **native gate**:
each network's head (its last, C → 1 convolution, the sigmoid and the blend) sits under
an ``If`` on the boolean input ``native_gate``, which defaults to false (an initializer of
the same name), so the file computes the blended image for any onnxruntime user. With
``native_gate`` true a network stops before the head and returns its last features;
:mod:`specdenoise.infer` then computes the logits in C (:mod:`specdenoise._gate`, from
the head's weights recorded under ``specdenoise:native_gate``) and the blend in numpy.
onnxruntime computes a C → 1 convolution as 16 output channels: SRd takes ≈ 0.94× as long
(docs/decisions.md, "The gate's logits run natively"). Export refuses a file whose two
paths differ by more than ``PARITY_TOLERANCE``.
"""

from __future__ import annotations

import argparse
import io
import json
import logging
import math
import tempfile
import warnings
from pathlib import Path

import numpy as np
import onnx
import onnx.compose
import onnxruntime as ort
import torch

from specdenoise.errors import SpecdenoiseError
from specdenoise.features import has_chroma_transfer
from specdenoise.files import atomic_path
from specdenoise.infer import NATIVE_GATE, OUTPUT, USE_EXPERT, load_srd
from specdenoise.model import candidate_offsets
from specdenoise.quantize import LOGITS_WEIGHT, PRECISIONS, calibration_inputs, quantized_network
from specdenoise.train import load_trained

log = logging.getLogger(__name__)

OPSET = 17
PARITY_TOLERANCE = 1e-4
# Of an int8 graph against the float one on its calibration inputs: the mean absolute
# difference of the output (log color) per frame, at most. The default run's model
# measured 2.6e-4 (its glass expert 4.9e-4); with the head's input quantized too, 1.5e-2 (and
# Final 10 dB worse on validation views).
INT8_TOLERANCE = 2e-3
INT8_CHECK_FRAMES = 8  # calibration frames checked per network, evenly spaced
INPUT = "input"
# The record inference reads; a model and its glass expert must agree on all of it (the
# expert sees the same input tensor).
META_KEYS = ("features", "transform", "architecture", "guide")


def to_onnx_bytes(model: torch.nn.Module, in_channels: int) -> bytes:
    buffer = io.BytesIO()
    example = torch.zeros(1, in_channels, 64, 64)
    dynamic = {0: "batch", 2: "height", 3: "width"}
    with warnings.catch_warnings():
        # The TorchScript exporter (no onnxscript dependency) warns about its own deprecation.
        warnings.simplefilter("ignore")
        torch.onnx.export(
            model,
            (example,),
            buffer,
            dynamo=False,
            opset_version=OPSET,
            input_names=[INPUT],
            output_names=[OUTPUT],
            dynamic_axes={INPUT: dynamic, OUTPUT: dynamic},
        )
    return buffer.getvalue()


def branch(model: onnx.ModelProto, name: str) -> onnx.GraphProto:
    """``model``'s graph as an ``If`` branch: its names prefixed (branches must not
    shadow the outer graph's), reading the outer graph's input, with no inputs of its own."""
    graph = onnx.compose.add_prefix(model, f"{name}/").graph
    for node in graph.node:
        node.input[:] = [INPUT if i == f"{name}/{INPUT}" else i for i in node.input]
    del graph.input[:]
    graph.name = name
    return graph


def with_expert(model: onnx.ModelProto, expert: onnx.ModelProto) -> onnx.ModelProto:
    """One graph of two exported models: ``If(use_expert)`` runs the expert's or the model's."""
    pick = onnx.helper.make_node(
        "If",
        [USE_EXPERT],
        [OUTPUT],
        then_branch=branch(expert, "expert"),
        else_branch=branch(model, "model"),
    )
    flag = onnx.helper.make_tensor_value_info(USE_EXPERT, onnx.TensorProto.BOOL, [])
    graph = onnx.helper.make_graph(
        [pick], "srd_with_glass_expert", [model.graph.input[0], flag], [model.graph.output[0]]
    )
    return onnx.helper.make_model(graph, opset_imports=model.opset_import)


def parity(models: list[torch.nn.Module], onnx_bytes: bytes, x: np.ndarray) -> float:
    """Max abs difference between torch and onnxruntime outputs on ``x`` (N×C×H×W):
    of the model, and of its expert where ``models`` has two."""
    session = ort.InferenceSession(onnx_bytes, providers=["CPUExecutionProvider"])
    diff = 0.0
    for use_expert, model in enumerate(models):
        with torch.no_grad():
            expected = model(torch.from_numpy(x)).numpy()
        feed = {INPUT: x} | ({USE_EXPERT: np.array(bool(use_expert))} if len(models) > 1 else {})
        diff = max(diff, float(np.abs(session.run(None, feed)[0] - expected).max()))
    return diff


def load_expert(expert_dir: str | Path, cfg: dict, model_dir: str | Path):
    """The expert model, its training record and its ``specdenoise:expert`` record; it
    must share the main model's input and output conventions."""
    expert, expert_cfg = load_trained(expert_dir)
    differing = [k for k in META_KEYS if expert_cfg.get(k) != cfg.get(k)]
    if differing:
        raise SpecdenoiseError(
            f"{expert_dir}: the expert differs from {model_dir} in {', '.join(differing)}; "
            "an expert must see the same input (train it with --init from that model)"
        )
    record = {"mask": "glass", **{k: expert_cfg.get(k) for k in ("training", "data", "init")}}
    return expert, expert_cfg, record


def export(
    model_dir: str | Path,
    out_path: str | Path,
    seed: int = 0,
    expert_dir=None,
    precision: str = "fp32",
    transfer_cap: float | None = None,
) -> float:
    """Write ``out_path`` from the model folder (and the glass expert's, if given);
    returns the parity max abs difference of the float graph. ``precision`` int8:
    the networks quantized (:mod:`specdenoise.quantize`), each calibrated on its own
    training inputs and checked against the float graph on them. ``transfer_cap``: the
    light cap of the model's chroma transfer at inference (its transform's
    ``transfer_cap``; the model was trained on the uncapped transfer, docs/decisions.md,
    "The chroma transfer with each pixel's light capped")."""
    if precision not in PRECISIONS:
        raise SpecdenoiseError(f"precision {precision!r}; expected one of {PRECISIONS}")
    model, cfg = load_trained(model_dir)
    in_channels = cfg["architecture"]["in_channels"]
    meta = {key: cfg.get(key) for key in META_KEYS}
    if transfer_cap is not None:
        if not has_chroma_transfer(cfg["features"]):
            raise SpecdenoiseError(
                f"{model_dir}: --transfer-cap, but the model has no chroma transfer"
            )
        if not 0 < transfer_cap < math.inf:
            raise SpecdenoiseError(f"--transfer-cap {transfer_cap}: expected a number > 0")
        meta["transform"] = {**meta["transform"], "transfer_cap": float(transfer_cap)}
    models, records = [model], [(cfg, model_dir)]
    networks = [to_onnx_bytes(model, in_channels)]
    if expert_dir is not None:
        expert, expert_cfg, meta["expert"] = load_expert(expert_dir, cfg, model_dir)
        models.append(expert)
        records.append((expert_cfg, expert_dir))
        networks.append(to_onnx_bytes(expert, in_channels))
    # An odd size on purpose: it exercises the pad-and-crop path.
    x = np.random.default_rng(seed).uniform(0.0, 1.0, (1, in_channels, 45, 70)).astype(np.float32)
    float_bytes = combined(networks, meta | {"precision": "fp32"})
    diff = parity(models, float_bytes, x)
    if diff > PARITY_TOLERANCE:
        raise SpecdenoiseError(
            f"{out_path}: onnxruntime differs from torch by {diff:.3g} (> {PARITY_TOLERANCE})"
        )
    if precision == "int8":
        calibration = [calibration_inputs(record, folder) for record, folder in records]
        networks = [
            quantized_network(network, inputs, INPUT).SerializeToString()
            for network, inputs in zip(networks, calibration)
        ]
        onnx_bytes = combined(networks, meta | {"precision": "int8"})
        check_int8(float_bytes, onnx_bytes, calibration, out_path)
    else:
        onnx_bytes = float_bytes
    native = native_parity(onnx_bytes, x, len(networks))
    if native > PARITY_TOLERANCE:
        raise SpecdenoiseError(
            f"{out_path}: the native gate differs from the graph's head by {native:.3g} "
            f"(> {PARITY_TOLERANCE})"
        )
    with atomic_path(out_path) as tmp:
        tmp.write_bytes(onnx_bytes)
    log.info(
        "wrote %s (opset %d, %s); torch vs onnxruntime max abs diff %.3g",
        out_path, OPSET, precision, diff,
    )  # fmt: skip
    return diff


def native_gate(graph: onnx.GraphProto) -> dict:
    """Put ``graph``'s gate head under ``If(native_gate)`` (in place): the else branch is
    the head as exported (the logits convolution and every node after it that the output
    needs and the features do not), the then branch returns the convolution's input, the
    network's last features (N×C×H×W of the input's padded size). Returns the head's
    record: its weight (C×3×3, nested lists) and bias."""
    found = [n for n in graph.node if n.op_type == "Conv" and n.input[1].endswith(LOGITS_WEIGHT)]
    if len(found) != 1:
        raise SpecdenoiseError(f"native gate: {len(found)} logits convolutions in {graph.name!r}")
    conv = found[0]
    initializers = {i.name: onnx.numpy_helper.to_array(i) for i in graph.initializer}
    if not all(name in initializers for name in conv.input[1:3]):
        raise SpecdenoiseError(f"native gate: {conv.name!r} has no float weight and bias")
    weight, bias = initializers[conv.input[1]], initializers[conv.input[2]]
    attributes = {a.name: onnx.helper.get_attribute_value(a) for a in conv.attribute}
    expected = {"kernel_shape": [3, 3], "pads": [1, 1, 1, 1], "group": 1}
    if (
        weight.shape[0] != 1
        or any(attributes.get(k, v) != v for k, v in expected.items())
        or any(set(attributes.get(k, [1])) != {1} for k in ("strides", "dilations"))
    ):
        raise SpecdenoiseError(f"native gate: {conv.name!r} is not a 3×3 convolution to 1 logit")
    producers = {out: node for node in graph.node for out in node.output}

    def ancestors(names) -> set[int]:
        seen, stack = set(), list(names)
        while stack:
            node = producers.get(stack.pop())
            if node is not None and id(node) not in seen:
                seen.add(id(node))
                stack.extend(node.input)
        return seen

    features = conv.input[0]
    head_ids = ancestors(o.name for o in graph.output) - ancestors([features])
    head = [n for n in graph.node if id(n) in head_ids]
    rest = [n for n in graph.node if id(n) not in head_ids]
    output = graph.output[0]
    # Branch outputs may not shadow the If's own output: each branch ends in a name of its own.
    blended = f"{output.name}_blended"
    for node in head:
        node.output[:] = [blended if o == output.name else o for o in node.output]
    untyped = onnx.helper.make_tensor_value_info
    head_branch = onnx.helper.make_graph(
        head, f"{graph.name}_head", [], [untyped(blended, onnx.TensorProto.FLOAT, None)]
    )
    features_out = f"{output.name}_features"
    features_branch = onnx.helper.make_graph(
        [onnx.helper.make_node("Identity", [features], [features_out])],
        f"{graph.name}_features",
        [],
        [untyped(features_out, onnx.TensorProto.FLOAT, None)],
    )
    pick = onnx.helper.make_node(
        "If", [NATIVE_GATE], [output.name], then_branch=features_branch, else_branch=head_branch
    )
    del graph.node[:]
    graph.node.extend([*rest, pick])
    return {"weight": weight[0].tolist(), "bias": float(bias[0])}


def with_native_gate(proto: onnx.ModelProto, architecture: dict) -> dict | None:
    """``proto`` with each network's head under ``If(native_gate)`` (:func:`native_gate`)
    and the graph input ``native_gate`` defaulting to false; the ``specdenoise:native_gate``
    record, or None (and ``proto`` unchanged) for heads other than a one-logit gate."""
    offsets = candidate_offsets(architecture)
    one_logit = architecture.get("gate_channels", 1) == 1 and len(offsets) == 1
    # At 1/f resolution the last convolution has f² logits a pixel (pixel-shuffled).
    if (
        architecture.get("head") != "gate"
        or not one_logit
        or architecture.get("space_to_depth", 1) != 1
    ):
        return None
    record = {"guide_offset": architecture["guide_offset"], "candidate_offset": offsets[0]}
    top = proto.graph
    if top.node[-1].op_type == "If" and len(top.node) == 1:  # the model's and the expert's
        for attribute in top.node[0].attribute:
            key = "expert" if attribute.name == "then_branch" else "model"
            record[key] = native_gate(attribute.g)
    else:
        record["model"] = native_gate(top)
    top.input.append(onnx.helper.make_tensor_value_info(NATIVE_GATE, onnx.TensorProto.BOOL, []))
    # An initializer of an input's name is its default: onnxruntime users need not feed it.
    top.initializer.append(onnx.numpy_helper.from_array(np.array(False), NATIVE_GATE))
    return record


def native_parity(onnx_bytes: bytes, x: np.ndarray, networks: int) -> float:
    """Max abs difference, on ``x`` (1×C×H×W), between the file's blended output and the
    native gate's (:meth:`specdenoise.infer.SRd.run_network`), over its networks."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "srd.onnx"
        path.write_bytes(onnx_bytes)
        srd = load_srd(path, threads=1)
    record, image, diff = srd.native_gate, x[0].transpose(1, 2, 0), 0.0
    if record is None:
        return 0.0
    for use_expert in map(bool, range(networks)):
        srd.native_gate = record
        native = srd.run_network(image, use_expert)
        srd.native_gate = None
        diff = max(diff, float(np.abs(native - srd.run_network(image, use_expert)).max()))
    return diff


def combined(networks: list[bytes], meta: dict) -> bytes:
    """The model file: one network, or the model's and the expert's under ``If``, with
    the records inference reads (and the native gate's, :func:`with_native_gate`)."""
    proto = onnx.load_from_string(networks[0])
    if len(networks) > 1:
        proto = with_expert(proto, onnx.load_from_string(networks[1]))
    native = with_native_gate(proto, meta["architecture"])
    if native is not None:
        meta = meta | {"native_gate": native}
    for key, value in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = f"specdenoise:{key}", json.dumps(value)
    return proto.SerializeToString()


def check_int8(float_bytes: bytes, int8_bytes: bytes, calibration, out_path) -> None:
    """Refuse an int8 graph whose outputs on its calibration inputs stray from the float
    graph's by more than ``INT8_TOLERANCE`` (mean absolute difference in the network's
    log color space, per network)."""
    sessions = [
        ort.InferenceSession(b, providers=["CPUExecutionProvider"])
        for b in (float_bytes, int8_bytes)
    ]
    for use_expert, inputs in enumerate(calibration):
        flag = {USE_EXPERT: np.array(bool(use_expert))} if len(calibration) > 1 else {}
        errors = []
        for x in inputs[:: max(1, len(inputs) // INT8_CHECK_FRAMES)]:
            feed = {INPUT: np.ascontiguousarray(x[None], np.float32)} | flag
            a, b = (s.run(None, feed)[0] for s in sessions)
            errors.append(float(np.abs(a - b).mean()))
        error = max(errors)
        log.info(
            "int8 vs float graph (%s): mean abs diff ≤ %.3g",
            "expert" if use_expert else "model",
            error,
        )
        if not error <= INT8_TOLERANCE:
            raise SpecdenoiseError(
                f"{out_path}: the int8 graph differs from the float one by {error:.3g} "
                f"(mean abs, > {INT8_TOLERANCE}) on its calibration inputs"
            )


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="export a trained SRd model folder to ONNX")
    p.add_argument("--model-dir", required=True, help="folder written by specdenoise train")
    p.add_argument(
        "--expert", default=None, help="a glass expert's model folder (same input as the model)"
    )
    p.add_argument("--out", required=True, help="the .onnx file")
    p.add_argument(
        "--precision",
        choices=PRECISIONS,
        default="fp32",
        help="int8: the networks quantized, calibrated on each model's training views "
        "(the folders recorded in it, relative to the working directory)",
    )
    p.add_argument(
        "--transfer-cap",
        type=float,
        default=None,
        metavar="K",
        help="cap each noisy pixel's light at K × OIDN's luminance in the chroma transfer "
        "(stored with the model; default: none, as trained)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    export(
        args.model_dir,
        args.out,
        expert_dir=args.expert,
        precision=args.precision,
        transfer_cap=args.transfer_cap,
    )
