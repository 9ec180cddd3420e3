"""The native gate: the gate's logits in C (specdenoise._gate) and the blend in numpy, in
place of the graph's own head, which the file still carries for other onnxruntime users."""

from __future__ import annotations

import json
import warnings

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from test_infer import make_model_dir, scene

from specdenoise import _gate
from specdenoise.errors import SpecdenoiseError
from specdenoise.export import export
from specdenoise.infer import NATIVE_GATE, USE_EXPERT, NativeGate, load_srd, native_gate_record


def logits_definition(features, weight, bias, rows, cols):
    """The 3×3 convolution with zero padding, in float64, cropped to rows × cols."""
    h, w = features.shape[1:]
    padded = np.pad(features.astype(np.float64), ((0, 0), (1, 1), (1, 1)))
    out = np.full((h, w), bias, np.float64)
    for dy in range(3):
        for dx in range(3):
            taps = padded[:, dy : dy + h, dx : dx + w]
            out += np.einsum("c,chw->hw", weight[:, dy, dx].astype(np.float64), taps)
    return out[:rows, :cols]


@pytest.mark.parametrize(
    ("channels", "rows", "cols", "out_rows", "out_cols"),
    [(16, 16, 32, 16, 32), (16, 16, 32, 13, 29), (3, 1, 1, 1, 1), (2, 1, 5, 1, 5), (4, 6, 1, 6, 1)],
)
def test_the_compiled_logits_are_the_convolution(channels, rows, cols, out_rows, out_cols):
    """Every border (first and last row and column, a crop that ends inside the grid),
    grids of one row or one column, and a single pixel."""
    rng = np.random.default_rng(channels + rows + cols)
    features = rng.standard_normal((channels, rows, cols)).astype(np.float32)
    weight = rng.standard_normal((channels, 3, 3)).astype(np.float32)
    out = np.full((out_rows, out_cols), np.nan, np.float32)
    _gate.logits(features, weight, 0.25, out, channels, rows, cols, out_rows, out_cols)
    expected = logits_definition(features, weight, 0.25, out_rows, out_cols)
    np.testing.assert_allclose(out, expected, rtol=1e-5, atol=1e-5)


def test_the_compiled_logits_refuse_inconsistent_sizes():
    features, weight = np.zeros((4, 5, 6), np.float32), np.zeros((4, 3, 3), np.float32)
    out = np.zeros((5, 6), np.float32)
    with pytest.raises(ValueError, match="inconsistent sizes"):
        _gate.logits(features, weight, 0.0, out, 4, 5, 6, 6, 6)  # a crop beyond the grid
    with pytest.raises(ValueError, match="features"):
        _gate.logits(features[:2], weight, 0.0, out, 4, 5, 6, 5, 6)
    with pytest.raises(ValueError, match="weight"):
        _gate.logits(features, weight[:3], 0.0, out, 4, 5, 6, 5, 6)


def busy_gate(folder, seed=0, **cfg):
    """A gated model whose logits convolution has random weights (an untrained one's are
    0, which any head computes alike)."""
    folder = make_model_dir(folder, weight_seed=seed, design="gated", **cfg)
    state = torch.load(folder / "model.pt", weights_only=True)
    torch.manual_seed(seed)
    state["model"]["output.weight"] = 30 * torch.randn_like(state["model"]["output.weight"])
    torch.save(state, folder / "model.pt")
    return folder


@pytest.fixture(scope="module")
def gated_pair(tmp_path_factory):
    """A busy gated model with a busy gated glass expert, exported to one file."""
    root = tmp_path_factory.mktemp("gate")
    main, expert = busy_gate(root / "main", seed=1), busy_gate(root / "expert", seed=2)
    export(main, root / "pair.onnx", expert_dir=expert)
    return root / "pair.onnx"


@pytest.mark.parametrize("use_expert", [False, True])
def test_the_native_gate_computes_the_graphs_head(gated_pair, use_expert):
    srd = load_srd(gated_pair, threads=1)
    assert srd.native_gate is not None
    frame = scene(45, 70, seed=3)  # not a multiple of 16: the network pads, the head crops
    frame["oidn"] = np.abs(frame["color"] * 0.5 + 0.1).astype(np.float32)
    rng = np.random.default_rng(4)
    x = rng.uniform(-1.0, 2.0, (45, 70, srd.session.get_inputs()[0].shape[1])).astype(np.float32)
    native = srd.run_network(x, use_expert)
    record, srd.native_gate = srd.native_gate, None
    graph = srd.run_network(x, use_expert)
    np.testing.assert_allclose(native, graph, rtol=1e-5, atol=1e-5)
    # The blend varies per pixel: the two heads agree on something that is not constant.
    guide, candidate = (x[..., o : o + 3] for o in (record.guide, record.candidate))
    share = (graph - guide) / np.where(candidate == guide, 1.0, candidate - guide)
    assert share.std() > 0.05
    srd.native_gate = record  # and a whole frame, through the transforms and tiles
    native_image = srd.denoise(frame, tile=32, overlap=8)
    srd.native_gate = None
    np.testing.assert_allclose(native_image, srd.denoise(frame, 32, 8), rtol=1e-5, atol=1e-6)


def test_the_native_blend_takes_sigmas_limits_for_extreme_logits_without_warnings():
    """Logits of ±1e4 (e^−l overflows float32 on one side) give exactly the guide or the
    candidate; moderate ones the sigmoid's blend. The input is a strided view of
    channel-first planes, as the tiles are."""
    rng = np.random.default_rng(6)
    planes = rng.uniform(-1.0, 3.0, (9, 7, 12)).astype(np.float32)
    x = planes.transpose(1, 2, 0)[:, 2:10]  # 7 × 8 × 9, a tile's columns
    features = np.zeros((1, 2, 16, 16), np.float32)
    guide, candidate = x[..., 0:3], x[..., 6:9]
    for bias, expected in [(1e4, candidate), (-1e4, guide), (0.0, (guide + candidate) / 2)]:
        weight = np.zeros((2, 3, 3), np.float32)
        gate = NativeGate(0, 6, {False: (weight, bias)})
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            out = gate.blend(x, features, use_expert=False)
        assert out.shape == (7, 8, 3) and out.dtype == np.float32
        np.testing.assert_allclose(out, expected, rtol=1e-6, atol=1e-6)
    logit = np.float32(1.5)
    gate = NativeGate(0, 6, {False: (np.zeros((2, 3, 3), np.float32), float(logit))})
    share = 1.0 / (1.0 + np.exp(-np.float64(logit)))
    expected = guide + np.float32(share) * (candidate - guide)
    np.testing.assert_allclose(gate.blend(x, features, False), expected, rtol=1e-6, atol=1e-6)


def test_the_file_computes_its_head_for_onnxruntime_users_who_feed_nothing_more(gated_pair):
    session = ort.InferenceSession(str(gated_pair), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["input", USE_EXPERT]
    channels = session.get_inputs()[0].shape[1]
    x = np.random.default_rng(5).uniform(0, 1, (1, channels, 21, 34)).astype(np.float32)
    feed = {"input": x, USE_EXPERT: np.array(False)}
    assert session.run(None, feed)[0].shape == (1, 3, 21, 34)
    features = session.run(None, feed | {NATIVE_GATE: np.array(True)})[0]
    assert features.shape[:2] == (1, 16) and features.shape[2:] == (32, 48)  # padded to 16


def test_models_without_a_one_logit_gate_keep_the_graphs_head(tmp_path):
    for design in ("poster", "gated_half", "gated_narrow"):
        folder = make_model_dir(tmp_path / design, design=design)
        export(folder, folder / "srd.onnx")
        srd = load_srd(folder / "srd.onnx", threads=1)
        assert srd.native_gate is None, design
        meta = {p.key for p in onnx.load(str(folder / "srd.onnx")).metadata_props}
        assert f"specdenoise:{NATIVE_GATE}" not in meta
        assert srd.denoise(scene(20, 24) | {"oidn": scene(20, 24)["color"]}).shape == (20, 24, 3)


def test_a_broken_native_gate_record_is_an_error_naming_the_file(gated_pair):
    session = ort.InferenceSession(str(gated_pair), providers=["CPUExecutionProvider"])
    meta = session.get_modelmeta().custom_metadata_map
    good = json.loads(meta[f"specdenoise:{NATIVE_GATE}"])
    assert native_gate_record(good, session, 17, expert=True, source="m.onnx") is not None
    broken = [
        (good | {"guide_offset": 16}, "offsets"),
        (good | {"model": {"weight": [[1.0]], "bias": 0.0}}, "weight of shape"),
        (good | {"expert": {"bias": 0.0}}, "expected a weight"),
        (good | {"model": good["model"] | {"bias": float("nan")}}, "bias"),
        ([1, 2], "not a mapping"),
    ]
    for record, problem in broken:
        with pytest.raises(
            SpecdenoiseError, match=f"m.onnx: broken native gate record: .*{problem}"
        ):
            native_gate_record(record, session, 17, expert=True, source="m.onnx")


def test_export_refuses_a_native_gate_that_differs_from_the_graphs_head(tmp_path, monkeypatch):
    from specdenoise import infer

    folder = busy_gate(tmp_path / "m")
    blend = infer.NativeGate.blend
    monkeypatch.setattr(infer.NativeGate, "blend", lambda *a: blend(*a) + np.float32(1e-3))
    with pytest.raises(SpecdenoiseError, match="native gate differs from the graph's head"):
        export(folder, tmp_path / "m.onnx")
    assert not (tmp_path / "m.onnx").exists()


def test_loading_the_file_prints_no_onnxruntime_warning(gated_pair, capfd):
    """onnxruntime warns at load that ``native_gate`` (an input with a default) is no
    constant: true, and nothing a user of the file can act on."""
    capfd.readouterr()
    load_srd(gated_pair, threads=1)
    assert "onnxruntime" not in capfd.readouterr().err
