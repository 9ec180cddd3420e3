"""SRd export and onnxruntime inference: parity, metadata, tiling, robustness."""

import itertools
import json
import time
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from specdenoise.__main__ import main
from specdenoise.errors import SpecdenoiseError
from specdenoise.export import PARITY_TOLERANCE, export
from specdenoise.exr import read_rgb, write_exr
from specdenoise.features import (
    POSTER_FEATURES,
    color_forward,
    glass_mask,
    input_channels,
    network_input,
)
from specdenoise.infer import SRd, blend_weights, load_srd, tile_layout, tiled
from specdenoise.model import build_model
from specdenoise.train import load_trained, run_config, save_model


def make_model_dir(folder, weight_seed=0, **train_cfg):
    cfg = run_config({"design": "poster"} | train_cfg, seed=0, spp=1, realizations=1, views=[])
    torch.manual_seed(weight_seed)
    save_model(folder, build_model(cfg["architecture"]), cfg)
    return folder


@pytest.fixture(scope="module")
def onnx_path(tmp_path_factory):
    folder = make_model_dir(tmp_path_factory.mktemp("model"))
    export(folder, folder / "srd.onnx")
    return folder / "srd.onnx"


def scene(h, w, seed=0):
    """A synthetic render: smooth colours with multiplicative noise, plain aux."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w, 1)
    clean = np.stack([xx, yy, 1 - xx], axis=-1) * 3.0
    return {
        "color": (clean * rng.exponential(1.0, clean.shape)).astype(np.float32),
        "albedo": np.full((h, w, 3), 0.5, np.float32),
        "normal": np.dstack([np.zeros((h, w)), np.zeros((h, w)), np.ones((h, w))]).astype(
            np.float32
        ),
        "depth": (2.0 + yy[..., None]).astype(np.float32),
    }


@pytest.mark.parametrize("head", ["direct", "kpcn"])
def test_export_parity_on_random_input(tmp_path, head):
    diff = export(make_model_dir(tmp_path, head=head), tmp_path / "m.onnx")
    assert diff <= PARITY_TOLERANCE


def test_parity_on_a_synthetic_render(onnx_path):
    model = load_srd(onnx_path, threads=1)
    torch_model, _ = load_trained(onnx_path.parent)
    x, _ = network_input(scene(37, 61), model.features, model.transform)
    with torch.no_grad():
        expected = (
            torch_model(torch.from_numpy(x.transpose(2, 0, 1)[None].copy()))[0]
            .numpy()
            .transpose(1, 2, 0)
        )
    assert np.abs(model.run_network(x) - expected).max() <= PARITY_TOLERANCE


def test_metadata_alone_describes_the_model(onnx_path):
    props = {p.key: p.value for p in onnx.load(str(onnx_path)).metadata_props}
    assert {"specdenoise:features", "specdenoise:transform", "specdenoise:architecture"} <= set(
        props
    )
    assert onnx.load(str(onnx_path)).opset_import[0].version == 17
    model = load_srd(onnx_path)
    assert model.features == POSTER_FEATURES
    assert model.transform["color"] == "signed_log1p"


def test_an_untrained_guided_model_returns_its_guide(tmp_path):
    # The residual head starts at zero: training can only move away from OIDN's output.
    folder = make_model_dir(tmp_path, design="guided")
    export(folder, folder / "srd.onnx")
    model = load_srd(folder / "srd.onnx", threads=1)
    assert model.features == ("color", "oidn", "albedo", "normal", "depth")
    assert model.guide == {"method": "oidn", "quality": "high"}
    inputs = scene(21, 34)
    inputs["oidn"] = np.abs(inputs["color"] * 0.5 + 0.1).astype(np.float32)
    np.testing.assert_allclose(model.denoise(inputs), inputs["oidn"], rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("design", ["gated", "gated_half"])
def test_a_gated_model_stays_between_oidn_and_the_chroma_transfer(tmp_path, design):
    from specdenoise.chroma_transfer import chroma_transfer
    from specdenoise.features import color_forward, input_scale, transfer_window

    folder = make_model_dir(tmp_path, design=design)
    # Random decoder weights, not the zero start: whatever the network says, the output
    # is a per-pixel blend of the two estimates in the network's (log) domain.
    state = torch.load(folder / "model.pt", weights_only=True)
    state["model"]["output.weight"] = 30 * torch.randn_like(state["model"]["output.weight"])
    torch.save(state, folder / "model.pt")
    export(folder, folder / "srd.onnx")
    model = load_srd(folder / "srd.onnx", threads=1)
    assert model.features == ("color", "oidn", "chroma_transfer", "albedo", "normal", "depth")
    inputs = scene(21, 34)
    inputs["oidn"] = np.abs(inputs["color"] * 0.5 + 0.1).astype(np.float32)
    scale = input_scale(inputs["color"])
    out = color_forward(model.denoise(inputs), scale)
    guide = color_forward(inputs["oidn"], scale)
    candidate = color_forward(
        chroma_transfer(
            inputs["color"], inputs["oidn"], inputs["albedo"], inputs["normal"],
            **transfer_window(model.transform),
        ),
        scale,
    )  # fmt: skip
    t = (out - guide) / np.where(candidate == guide, 1.0, candidate - guide)
    assert (t > -1e-3).all() and (t < 1 + 1e-3).all()
    # One weight per pixel, the same for the three channels.
    apart = t[(np.abs(candidate - guide) > 2e-3).all(-1)]
    assert len(apart) > 20 and (apart.max(-1) - apart.min(-1)).max() < 1e-2
    assert t.std() > 0.01  # the random weights do move it


@pytest.mark.parametrize("design", ["gated_wide", "gated_luma", "gated_narrow"])
def test_a_model_with_two_candidates_stays_inside_the_hull_of_oidn_and_both(tmp_path, design):
    from specdenoise.chroma_transfer import ChromaTransfer, WideChromaTransfer, chroma_transfer
    from specdenoise.features import color_forward, input_scale, transfer_window

    folder = make_model_dir(tmp_path, design=design)
    state = torch.load(folder / "model.pt", weights_only=True)
    state["model"]["output.weight"] = 30 * torch.randn_like(state["model"]["output.weight"])
    torch.save(state, folder / "model.pt")
    export(folder, folder / "srd.onnx")  # the exported (ONNX) softmax gate
    model = load_srd(folder / "srd.onnx", threads=1)
    second = {
        "gated_wide": "chroma_transfer_wide",
        "gated_luma": "chroma_transfer_luma",
        "gated_narrow": "chroma_transfer_narrow",
    }[design]
    assert model.features[2:4] == ("chroma_transfer", second)
    inputs = scene(21, 34)
    inputs["oidn"] = np.abs(inputs["color"] * 0.5 + 0.1).astype(np.float32)
    scale = input_scale(inputs["color"])
    out = color_forward(model.denoise(inputs), scale)
    sources = [inputs[f] for f in ("color", "oidn", "albedo", "normal")]
    sigmas = transfer_window(model.transform)  # the model's, as its input has them
    estimates = [
        color_forward(e, scale)
        for e in (
            inputs["oidn"],
            chroma_transfer(*sources, **sigmas),
            {
                "gated_wide": lambda: WideChromaTransfer(*sources, **sigmas),
                "gated_luma": lambda: ChromaTransfer(*sources, range_guide="luminance", **sigmas),
                "gated_narrow": lambda: ChromaTransfer(*sources),  # the transfer's own window
            }[design]().rows(0, 21),
        )
    ]
    lo, hi = np.minimum.reduce(estimates), np.maximum.reduce(estimates)
    assert (out >= lo - 1e-4).all() and (out <= hi + 1e-4).all()
    assert np.abs(out - estimates[0]).max() > 1e-2  # the random weights do move it


@pytest.mark.parametrize("k", [1e-3, 0.37, 1.0, 25.0, 1e3])
def test_srd_output_scales_with_the_input(onnx_path, k):
    model = load_srd(onnx_path, threads=1)
    inputs = scene(24, 40)
    scaled = inputs | {"color": inputs["color"] * np.float32(k)}
    out, out_k = model.denoise(inputs), model.denoise(scaled)
    # Compared in the network's own (log) domain: relative where values are large.
    np.testing.assert_allclose(
        color_forward(out_k / k, 1.0), color_forward(out, 1.0), rtol=1e-3, atol=1e-4
    )


def test_denoise_shapes_and_odd_sizes(onnx_path):
    model = load_srd(onnx_path, threads=1)
    for h, w in [(1, 1), (3, 50), (33, 17)]:
        out = model.denoise(scene(h, w))
        assert out.shape == (h, w, 3) and out.dtype == np.float32
        assert np.all(np.isfinite(out))


def test_missing_features_are_named(onnx_path):
    inputs = scene(8, 8)
    del inputs["albedo"], inputs["depth"]
    with pytest.raises(SpecdenoiseError, match="albedo.*depth"):
        load_srd(onnx_path).denoise(inputs)


def test_nan_inf_and_huge_values_give_finite_output(onnx_path, caplog):
    inputs = scene(20, 20)
    inputs["color"][0, 0] = np.nan
    inputs["color"][1, 1] = np.inf
    inputs["color"][2, 2] = 1e6
    out = load_srd(onnx_path).denoise(inputs)
    assert np.all(np.isfinite(out))
    assert any("3 NaN, 3 +Inf" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize(
    "length,tile,overlap", [(100, 32, 8), (32, 32, 8), (7, 32, 8), (65, 16, 8), (1280, 512, 32)]
)
def test_tiles_cover_the_axis_and_overlap_enough(length, tile, overlap):
    size, starts = tile_layout(length, tile, overlap)
    assert size <= tile
    covered = np.zeros(length, bool)
    for s in starts:
        covered[s : s + size] = True
    assert covered.all() and starts[0] == 0 and starts[-1] + size == length
    assert all(b - a <= size - overlap for a, b in itertools.pairwise(starts))


def test_the_schemas_tile_defaults_are_the_codes():
    import yaml

    from specdenoise.design import DEFAULT_OVERLAP, DEFAULT_TILE

    repo = Path(__file__).resolve().parents[2]
    schema = yaml.safe_load((repo / "workflow" / "schemas" / "config.schema.yaml").read_text())
    train = schema["properties"]["train"]["properties"]
    assert (train["tile"]["default"], train["tile_overlap"]["default"]) == (
        DEFAULT_TILE,
        DEFAULT_OVERLAP,
    )


def test_tile_layout_wastes_little():
    # 1280 px: three 448-px tiles (1344 px processed), not three 512-px ones (1536).
    assert tile_layout(1280, 512, 32) == (448, [0, 416, 832])
    assert tile_layout(720, 512, 32)[0] == 384


def test_blend_weights_ramp_only_toward_neighbours():
    w = blend_weights(32, 8, first=True, last=False)
    assert w[0] == 1.0 and w[-1] < 0.1 and w.min() > 0
    assert np.all(blend_weights(32, 8, first=True, last=True) == 1.0)


@pytest.mark.parametrize("workers", [1, 2])
def test_tiling_is_exact_for_a_pointwise_function(workers):
    image = np.random.default_rng(0).random((45, 70, 4)).astype(np.float32)
    out = tiled(lambda t, top, left: t[..., :3] * 2.0 + 1.0, image, 16, 4, workers=workers)
    np.testing.assert_allclose(out, image[..., :3] * 2.0 + 1.0, rtol=1e-6)


def test_the_transfer_cap_is_set_at_export_and_used_by_the_models_transfer(tmp_path):
    folder = make_model_dir(tmp_path / "gated", design="gated")
    export(folder, tmp_path / "plain.onnx")
    export(folder, tmp_path / "capped.onnx", transfer_cap=2.0)
    plain, capped = load_srd(tmp_path / "plain.onnx"), load_srd(tmp_path / "capped.onnx")
    assert "transfer_cap" not in plain.transform and capped.transform["transfer_cap"] == 2.0
    inputs = scene(40, 48, seed=4)
    inputs["color"][20, 24] = (500.0, 0.0, 0.0)  # one bright red path
    inputs["oidn"] = np.full_like(inputs["color"], 1.5)
    assert not np.allclose(plain.denoise(inputs), capped.denoise(inputs), rtol=1e-3)
    with pytest.raises(SpecdenoiseError, match="no chroma transfer"):
        export(make_model_dir(tmp_path / "poster"), tmp_path / "p.onnx", transfer_cap=2.0)
    with pytest.raises(SpecdenoiseError, match="transfer-cap"):
        export(folder, tmp_path / "bad.onnx", transfer_cap=0.0)


def test_tiny_tiles_match_one_tile(onnx_path):
    model = load_srd(onnx_path, threads=1)
    inputs = scene(64, 80, seed=1)
    whole = model.denoise(inputs, tile=512, overlap=32)
    tiles = model.denoise(inputs, tile=48, overlap=16)
    # Tiles see less context than the whole frame, so they agree closely, not exactly.
    rel = np.abs(tiles - whole).mean() / np.abs(whole).mean()
    assert rel < 0.02


def test_bad_tiling_is_refused(onnx_path):
    with pytest.raises(SpecdenoiseError, match="overlap"):
        load_srd(onnx_path).denoise(scene(8, 8), tile=16, overlap=9)


def test_denoise_cli_srd_method(onnx_path, tmp_path, capsys):
    inputs = scene(12, 18)
    write_exr(tmp_path / "noisy.exr", {c: inputs["color"][..., i] for i, c in enumerate("RGB")})
    aux = {f"albedo.{c}": inputs["albedo"][..., i] for i, c in enumerate("RGB")}
    aux |= {f"N.{c}": inputs["normal"][..., i] for i, c in enumerate("XYZ")} | {
        "Z": inputs["depth"][..., 0]
    }
    write_exr(tmp_path / "aux.exr", aux)
    argv = [
        "denoise",
        "--method",
        "srd",
        "--model",
        str(onnx_path),
        "--color",
        str(tmp_path / "noisy.exr"),
        "--aux",
        str(tmp_path / "aux.exr"),
        "--out",
        str(tmp_path / "out.exr"),
        "--threads",
        "1",
    ]
    assert main(argv) == 0
    np.testing.assert_allclose(
        read_rgb(tmp_path / "out.exr"), load_srd(onnx_path).denoise(inputs), rtol=1e-6
    )
    # An aux file without the normal channels: a one-line error naming file and channels,
    # and nothing written (a fresh output path: the first run's output already exists).
    del aux["N.X"]
    write_exr(tmp_path / "aux.exr", aux)
    argv[argv.index("--out") + 1] = str(tmp_path / "out2.exr")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "aux.exr" in err and "N.X" in err
    assert not (tmp_path / "out2.exr").exists()


def test_not_a_model_file(tmp_path):
    with pytest.raises(SpecdenoiseError, match="no such"):
        load_srd(tmp_path / "missing.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not onnx")
    with pytest.raises(SpecdenoiseError, match="junk.onnx"):
        load_srd(tmp_path / "junk.onnx")


def test_tiles_fed_band_by_band_are_the_whole_frames_input():
    """SRd makes its gated-design input one band of tiles at a time; the network sees
    exactly the patches of the whole-frame input."""
    from specdenoise.features import GATED_FEATURES, NetworkInput, network_input

    inputs = scene(45, 70, seed=2)
    inputs["oidn"] = np.abs(inputs["color"] * 0.5 + 0.1).astype(np.float32)
    whole, scale = network_input(inputs, GATED_FEATURES, threads=2)
    frame = NetworkInput(inputs, GATED_FEATURES, threads=2)
    assert frame.scale == scale
    seen = []

    def network(patch, top, left):
        seen.append(patch.copy())
        return patch[..., :3]

    banded = tiled(network, frame, tile=16, overlap=4)
    assert np.array_equal(banded, tiled(lambda t, *_: t[..., :3], whole, tile=16, overlap=4))
    assert len(seen) == 4 * 6 and all(p.shape[-1] == whole.shape[-1] for p in seen)
    # Each band is written into the band before's memory (tiled hands it on): the same
    # values as a band of its own; memory of another shape is refused.
    memory = np.full((whole.shape[-1], 16, 70), np.nan, np.float32)
    band = frame.rows(8, 24, out=memory)
    assert np.shares_memory(band, memory) and np.array_equal(band, whole[8:24])
    with pytest.raises(ValueError, match="need"):
        frame.rows(0, 16, out=np.empty((3, 16, 70), np.float32))


def test_tiles_run_at_once_blend_to_the_bits_of_one_at_a_time():
    """With workers, the next band is made into the memory of the band before the last
    while tiles still run: a tile that read its band after it was overwritten would
    change the result. The tiles sleep so that the race would show."""
    from specdenoise.features import GATED_FEATURES, NetworkInput

    inputs = scene(45, 70, seed=3)
    inputs["oidn"] = np.abs(inputs["color"] * 0.5 + 0.1).astype(np.float32)
    rng = np.random.default_rng(0)
    delays = iter(rng.uniform(0, 0.01, 1000))
    mix = rng.standard_normal((input_channels(GATED_FEATURES), 3)).astype(np.float32)

    def network(patch, top, left):
        time.sleep(next(delays))
        return np.tanh(patch @ mix) + np.float32(top + 1e-3 * left)

    one = tiled(network, NetworkInput(inputs, GATED_FEATURES, threads=2), tile=16, overlap=4)
    for workers in (2, 3):
        frame = NetworkInput(inputs, GATED_FEATURES, threads=2)
        assert np.array_equal(tiled(network, frame, tile=16, overlap=4, workers=workers), one)


@pytest.mark.parametrize(("threads", "at_once"), [(1, 1), (2, 2), (5, 2)])
def test_tiles_run_at_once_on_the_sessions_threads(onnx_path, threads, at_once):
    model = load_srd(onnx_path, threads=threads)
    assert model.tiles_at_once == at_once
    assert model.session.get_session_options().intra_op_num_threads == threads
    inputs = scene(64, 80, seed=1)
    one_at_a_time = SRd(model.session, model.source, threads, tiles_at_once=1)
    assert np.array_equal(model.denoise(inputs, 32, 8), one_at_a_time.denoise(inputs, 32, 8))


@pytest.fixture(scope="module")
def expert_pair(tmp_path_factory):
    """(model with a glass expert, the model alone, the expert alone): three ONNX files
    of one poster-design model and another one's weights as its expert."""
    root = tmp_path_factory.mktemp("expert")
    main_dir = make_model_dir(root / "main")
    expert_dir = make_model_dir(root / "expert", weight_seed=1)
    export(main_dir, root / "main.onnx")
    export(expert_dir, root / "expert.onnx")
    export(main_dir, root / "pair.onnx", expert_dir=expert_dir)
    return root / "pair.onnx", root / "main.onnx", root / "expert.onnx"


def glass_block_scene(h, w, block):
    """scene() with a delta-surface block (albedo 0) carrying out-of-gamut light."""
    frame = scene(h, w)
    (y0, y1), (x0, x1) = block
    frame["albedo"][y0:y1, x0:x1] = 0.0
    frame["color"][y0:y1, x0:x1, 1] -= 0.05
    return frame


def test_the_glass_expert_replaces_the_model_inside_the_mask_only(expert_pair):
    pair, main_only, expert_only = (load_srd(p, threads=1) for p in expert_pair)
    assert pair.expert["mask"] == "glass" and main_only.expert is None
    frame = glass_block_scene(96, 128, ((10, 20), (60, 72)))
    mask = glass_mask(frame["color"], frame["albedo"], frame["normal"])
    assert 0 < mask.mean() < 0.5
    # Tiles with overlap: the selection is per pixel, so the blend keeps it exact.
    out = pair.denoise(frame, tile=32, overlap=8)
    inside = mask[..., None]
    expected = np.where(inside, expert_only.denoise(frame, 32, 8), main_only.denoise(frame, 32, 8))
    np.testing.assert_allclose(out, expected, rtol=1e-5, atol=1e-6)
    assert not np.allclose(out[mask], main_only.denoise(frame, 32, 8)[mask], rtol=1e-3)


def test_tiles_without_glass_do_not_run_the_expert(expert_pair):
    pair = load_srd(expert_pair[0], threads=1)
    frame = glass_block_scene(192, 192, ((2, 8), (2, 8)))
    # Tiles of 64 px start at 0, 42, 85, 128 on each axis: the mask is in the first only.
    mask = glass_mask(frame["color"], frame["albedo"], frame["normal"])
    assert mask.any() and not mask[42:].any() and not mask[:, 42:].any()
    pair.denoise(frame, tile=64, overlap=8)
    assert pair.expert_tiles == 1  # of 4 × 4
    plain = scene(64, 64)
    out = pair.denoise(plain, tile=32, overlap=8)
    assert pair.expert_tiles == 0
    assert np.array_equal(out, load_srd(expert_pair[1], threads=1).denoise(plain, 32, 8))


def test_an_expert_of_another_design_is_refused(tmp_path):
    main_dir = make_model_dir(tmp_path / "main")
    other = make_model_dir(tmp_path / "other", design="poster", widths=[8, 8, 8, 8, 8])
    with pytest.raises(SpecdenoiseError, match="same input"):
        export(main_dir, tmp_path / "pair.onnx", expert_dir=other)
    assert not (tmp_path / "pair.onnx").exists()


def test_expert_metadata_without_the_experts_switch_is_refused(onnx_path, tmp_path):
    proto = onnx.load(str(onnx_path))
    entry = proto.metadata_props.add()
    entry.key, entry.value = "specdenoise:expert", '{"mask": "glass"}'
    broken = tmp_path / "broken.onnx"
    onnx.save(proto, str(broken))
    with pytest.raises(SpecdenoiseError, match="expected 2 input"):
        load_srd(broken)


@pytest.mark.parametrize(
    ("key", "value", "problem"),
    [
        ("spp_range", [1024, 16], "spp_range"),
        ("spp_range", None, "spp_range"),
        ("spp_default", 0, "spp_default"),
    ],
)
def test_a_model_told_the_sample_count_needs_its_range(
    untrained_srd_told_spp, tmp_path, key, value, problem
):
    proto = onnx.load(str(untrained_srd_told_spp))
    (entry,) = [p for p in proto.metadata_props if p.key == "specdenoise:transform"]
    entry.value = json.dumps({**json.loads(entry.value), key: value})
    broken = tmp_path / "broken.onnx"
    onnx.save(proto, str(broken))
    assert load_srd(untrained_srd_told_spp).transform["spp_range"] == [16, 1024]
    with pytest.raises(SpecdenoiseError, match=f"broken.onnx: not a usable SRd model: .*{problem}"):
        load_srd(broken)
