"""``specdenoise export``: the trained SRd model as ONNX (opset 17, dynamic N/H/W).

The ``.onnx`` file alone is enough to run the model: its metadata_props carry the
feature list, the transform parameters and the architecture (JSON strings under
``specdenoise:*`` keys). Export checks torch against onnxruntime on a random input
and refuses to write a file whose outputs differ by more than ``PARITY_TOLERANCE``.
"""

from __future__ import annotations

import argparse
import io
import json
import logging
import warnings
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch

from specdenoise.errors import SpecdenoiseError
from specdenoise.files import atomic_path
from specdenoise.train import load_trained

log = logging.getLogger(__name__)

OPSET = 17
PARITY_TOLERANCE = 1e-4
INPUT, OUTPUT = "input", "output"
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


def parity(model: torch.nn.Module, onnx_bytes: bytes, x: np.ndarray) -> float:
    """Max abs difference between torch and onnxruntime outputs on ``x`` (N×C×H×W)."""
    session = ort.InferenceSession(onnx_bytes, providers=["CPUExecutionProvider"])
    with torch.no_grad():
        expected = model(torch.from_numpy(x)).numpy()
    return float(np.abs(session.run(None, {INPUT: x})[0] - expected).max())


def export(model_dir: str | Path, out_path: str | Path, seed: int = 0) -> float:
    """Write ``out_path`` from the model folder; returns the parity max abs difference."""
    model, cfg = load_trained(model_dir)
    in_channels = cfg["architecture"]["in_channels"]
    proto = onnx.load_from_string(to_onnx_bytes(model, in_channels))
    for key in META_KEYS:
        entry = proto.metadata_props.add()
        entry.key, entry.value = f"specdenoise:{key}", json.dumps(cfg.get(key))
    onnx_bytes = proto.SerializeToString()
    # An odd size on purpose: it exercises the pad-and-crop path.
    x = np.random.default_rng(seed).uniform(0.0, 1.0, (1, in_channels, 45, 70)).astype(np.float32)
    diff = parity(model, onnx_bytes, x)
    if diff > PARITY_TOLERANCE:
        raise SpecdenoiseError(
            f"{out_path}: onnxruntime differs from torch by {diff:.3g} (> {PARITY_TOLERANCE})"
        )
    with atomic_path(out_path) as tmp:
        tmp.write_bytes(onnx_bytes)
    log.info("wrote %s (opset %d); torch vs onnxruntime max abs diff %.3g", out_path, OPSET, diff)
    return diff


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="export a trained SRd model folder to ONNX")
    p.add_argument("--model-dir", required=True, help="folder written by specdenoise train")
    p.add_argument("--out", required=True, help="the .onnx file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    export(args.model_dir, args.out)
