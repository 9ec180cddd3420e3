"""The int8 graph's own rewrites (specdenoise.quantize), on a small untrained network."""

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from onnx import numpy_helper

from specdenoise import quantize
from specdenoise.export import INPUT, to_onnx_bytes
from specdenoise.model import UNet

# A gate over two candidates with one channel beyond them, as gated_spp's 17 (3 × 5 + 2).
CHANNELS = 11


@pytest.fixture(scope="module")
def network():
    torch.manual_seed(0)
    model = UNet(CHANNELS, head="gate", guide_offset=3, candidate_offsets=(6,), widths=(8,) * 5)
    torch.nn.init.normal_(model.output.weight)  # a busy gate: its blend varies per pixel
    model.eval()
    rng = np.random.default_rng(0)
    calibration = [rng.uniform(0, 1, (CHANNELS, 32, 48)).astype(np.float32) for _ in range(2)]
    return to_onnx_bytes(model, CHANNELS), calibration


def first_conv_channels(model: onnx.ModelProto) -> int:
    weight = next(
        i for i in model.graph.initializer if i.name.endswith("enc0.0.0.weight_quantized")
    )
    return numpy_helper.to_array(weight).shape[1]


def outputs(model: onnx.ModelProto, x: np.ndarray) -> np.ndarray:
    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    return session.run(None, {INPUT: x})[0]


def test_the_first_convolution_is_widened_to_aligned_channels_without_changing_a_bit(
    network, monkeypatch
):
    onnx_bytes, calibration = network
    aligned = quantize.quantized_network(onnx_bytes, calibration, INPUT)
    monkeypatch.setattr(quantize, "align_input_channels", lambda model: model)
    plain = quantize.quantized_network(onnx_bytes, calibration, INPUT)
    assert first_conv_channels(plain) == CHANNELS
    assert first_conv_channels(aligned) == 16
    x = np.random.default_rng(1).uniform(0, 1, (1, CHANNELS, 45, 70)).astype(np.float32)
    a, b = outputs(aligned, x), outputs(plain, x)
    assert a.shape == (1, 3, 45, 70) and np.array_equal(a, b)
    # Aligned already: nothing to do.
    assert quantize.align_input_channels(aligned) is aligned
    assert first_conv_channels(aligned) == 16
