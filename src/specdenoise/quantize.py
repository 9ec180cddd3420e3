"""int8 SRd networks: onnxruntime's static quantization, calibrated on the model's own
training inputs (``specdenoise export --precision int8``).

What is quantized: the U-Net's convolutions, activations, pools, upsamplings and skip
concatenations (QDQ format: onnxruntime fuses them into int8 kernels). Weights are int8
per output channel with 7 bits of range (``reduce_range``): on x86 CPUs without VNNI,
onnxruntime multiplies uint8 by int8 in pairs summed into int16, which full 8-bit
weights can overflow; with 7 bits no sum can, so every CPU computes the same integers.
Activations are uint8, their ranges the min/max over the calibration inputs.

What stays float: the last convolution (the gate's logits) and the head, which blends
the guide and the chroma transfers read from the input at full precision. The quantizer
makes every reader of a quantized tensor read its dequantized copy; the head's slices of
the input are given the float tensor back, so that a pixel whose gate is shut is OIDN's
output to the bit and a gate's error moves a blend weight, never the colors it blends.

Validation views and unseen rooms scored the same as the float model to ±0.01 dB, and the
network ran ≈ 1.6× faster on AVX-512 VNNI (docs/decisions.md, "SRd in int8").
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path

import numpy as np
import onnx
from onnx import numpy_helper

from specdenoise.errors import SpecdenoiseError

PRECISIONS = ("fp32", "int8")
# The U-Net's op types that run in int8; the head's Sigmoid, Sub, Mul, Add and Slice do not.
QUANTIZED_OPS = ("Conv", "LeakyRelu", "MaxPool", "Resize", "Concat")
# The last convolution, found by its weight's name (the torch module ``output``).
LOGITS_WEIGHT = "output.weight"
DEQUANTIZED = "_DequantizeLinear_Output"  # the quantizer's suffix for a tensor's float copy
# Frames whose activations the calibrator holds at once before folding them into its
# ranges (a 128×96 frame's are ≈ 15 MB).
CALIBRATION_BATCH = 8
# Pixels of the calibration frames, at most (their inputs take 68 bytes a pixel): the
# default run's model calibrates on all of its 2 million, a 1024×768 run on a few views.
MAX_CALIBRATION_PIXELS = 16_000_000
# onnxruntime's int8 convolution is ≈ 3× slower on an input whose channel count is not a
# multiple of 8 (gated_spp's 17-channel first convolution: 10.5 ms of a 49-ms 384×448
# tile, 3.4 ms at 24 channels; docs/decisions.md, "The int8 network's first convolution").
CHANNEL_ALIGNMENT = 8


def quantized_network(
    onnx_bytes: bytes, inputs: list[np.ndarray], input_name: str
) -> onnx.ModelProto:
    """The exported network ``onnx_bytes`` in int8, calibrated on ``inputs`` (C×H×W
    float32 network inputs, each run alone)."""
    from onnxruntime.quantization import (
        CalibrationDataReader,
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quantize_static,
    )

    if not inputs:
        raise SpecdenoiseError("int8 export: no calibration inputs")

    class Frames(CalibrationDataReader):
        def __init__(self):
            self.frames = iter(inputs)

        def get_next(self):
            x = next(self.frames, None)
            return None if x is None else {input_name: np.ascontiguousarray(x[None], np.float32)}

    model = onnx.load_from_string(onnx_bytes)
    logits = [n.name for n in model.graph.node if n.op_type == "Conv" and LOGITS_WEIGHT in n.input]
    root = logging.getLogger()
    level = root.level
    # The quantizer advises shape pre-processing on the root logger: the fusions it is
    # for need static shapes, which this graph (any H×W) does not have.
    root.setLevel(logging.ERROR)
    with tempfile.TemporaryDirectory() as tmp:
        source, target = Path(tmp) / "float.onnx", Path(tmp) / "int8.onnx"
        source.write_bytes(onnx_bytes)
        try:
            quantize_static(
                str(source),
                str(target),
                Frames(),
                quant_format=QuantFormat.QDQ,
                op_types_to_quantize=list(QUANTIZED_OPS),
                nodes_to_exclude=logits,
                per_channel=True,
                reduce_range=True,
                activation_type=QuantType.QUInt8,
                weight_type=QuantType.QInt8,
                calibrate_method=CalibrationMethod.MinMax,
                extra_options={"CalibMaxIntermediateOutputs": CALIBRATION_BATCH},
            )
        finally:
            root.setLevel(level)
        quantized = onnx.load(str(target))
    produced = {input_name} | {
        out
        for node in quantized.graph.node
        if node.op_type not in ("QuantizeLinear", "DequantizeLinear")
        for out in node.output
    }
    for node in quantized.graph.node:
        if node.op_type == "Slice":  # the head's reads of the input, and the final crop
            node.input[:] = [
                name[: -len(DEQUANTIZED)]
                if name.endswith(DEQUANTIZED) and name[: -len(DEQUANTIZED)] in produced
                else name
                for name in node.input
            ]
    return align_input_channels(quantized)


def align_input_channels(model: onnx.ModelProto, multiple: int = CHANNEL_ALIGNMENT):
    """``model`` with its first convolution widened to a multiple of ``multiple`` input
    channels, its outputs unchanged to the bit: the network's edge padding of the input
    (to a multiple of 16 px) also repeats the last channel into the new ones, whose
    weights are zero. A graph without that padding, or already aligned, is returned as is."""
    graph = model.graph
    consumers, producers = {}, {}
    for node in graph.node:
        for name in node.input:
            consumers.setdefault(name, []).append(node)
        producers.update((name, node) for name in node.output)

    def one_consumer(name, op_type):
        found = [n for n in consumers.get(name, []) if n.op_type == op_type]
        return found[0] if len(found) == 1 else None

    # input → Pad → QuantizeLinear → DequantizeLinear → Conv; the head's Slices also read
    # the padded input, channels of the first ones only.
    pad = one_consumer(graph.input[0].name, "Pad")
    quantize = pad and one_consumer(pad.output[0], "QuantizeLinear")
    dequantize = quantize and one_consumer(quantize.output[0], "DequantizeLinear")
    conv = dequantize and one_consumer(dequantize.output[0], "Conv")
    modes = {a.name: a.s for a in pad.attribute} if pad else {}
    weight_dq = conv and producers.get(conv.input[1])
    if (
        weight_dq is None
        or weight_dq.op_type != "DequantizeLinear"
        or modes.get("mode") != b"edge"
        or len(pad.input) != 2
    ):
        return model
    initializers = {i.name: i for i in graph.initializer}
    weight = numpy_helper.to_array(initializers[weight_dq.input[0]])
    extra = -weight.shape[1] % multiple
    if not extra:
        return model
    widened = np.zeros((weight.shape[0], weight.shape[1] + extra, *weight.shape[2:]), weight.dtype)
    widened[:, : weight.shape[1]] = weight
    initializers[weight_dq.input[0]].CopyFrom(numpy_helper.from_array(widened, weight_dq.input[0]))
    # The pads are [N, C, H, W begins, N, C, H, W ends], computed in the graph from its size.
    channel_pads = f"{pad.name}_channel_pads"
    graph.initializer.append(
        numpy_helper.from_array(np.array([0, 0, 0, 0, 0, extra, 0, 0], np.int64), channel_pads)
    )
    add = onnx.helper.make_node(
        "Add", [pad.input[1], channel_pads], [f"{channel_pads}_sum"], name=f"{pad.name}_widen"
    )
    pad.input[1] = add.output[0]
    graph.node.insert(list(graph.node).index(pad), add)
    return model


def calibration_inputs(cfg: dict, model_dir: str | Path) -> list[np.ndarray]:
    """Network inputs (C×H×W) that the model of training record ``cfg`` (its folder
    ``model_dir``) trained on: its training inputs (the extra ones at other sample counts
    among them; never a validation view) with their noisy realizations, as its training
    loaded them, evenly spaced within ``MAX_CALIBRATION_PIXELS``. The view folders are
    those recorded in the model, relative to the working directory."""
    from specdenoise.dataset import view_files
    from specdenoise.exr import read_exr
    from specdenoise.train import load_inputs, training_inputs

    views = cfg["data"]["views"]
    missing = [v for v in views if not Path(v).is_dir()]
    if missing:
        raise SpecdenoiseError(
            f"{model_dir}: int8 export calibrates on the model's training views; "
            f"{missing[0]} is not a folder here (run export where training ran)"
        )
    inputs, _ = training_inputs(cfg, views, cfg["seed"])
    # Renders of one run share a size: the first one's sets how many inputs fit.
    spp, first, realizations = inputs[0]
    noisy = view_files(first, spp, 1)["noisy"][0]
    pixels = next(iter(read_exr(noisy).values())).size
    fitting = max(1, MAX_CALIBRATION_PIXELS // (pixels * realizations))
    chosen = inputs[:: -(-len(inputs) // fitting)]
    return [x.transpose(2, 0, 1) for view in load_inputs(cfg, chosen) for x in view.inputs]
