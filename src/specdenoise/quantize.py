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
    return quantized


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
