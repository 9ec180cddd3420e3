"""SRd training: the MS-SSIM settings, the loss, determinism, resume after a stop."""

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import pytorch_msssim
import torch

from specdenoise.dataset import load_view, sample_batch
from specdenoise.design import DEFAULTS, DESIGN_KEYS, DESIGNS
from specdenoise.errors import SpecdenoiseError
from specdenoise.exr import ExrError, write_exr
from specdenoise.features import GATED_FEATURES, color_forward
from specdenoise.model import UNet
from specdenoise.split import split_validation
from specdenoise.train import (
    MS_SSIM_WEIGHTS,
    chroma_l2,
    load_trained,
    ms_ssim,
    ms_ssim_settings,
    run_config,
    srd_loss,
    train,
)

SPP = 4
CONFIG = {"epochs": 2, "steps_per_epoch": 3, "batch_size": 2, "crop": 16, "lr": 2e-3}
POSTER_LOSS = DESIGNS["poster"]["loss"]


def rgb_channels(rgb):
    return {c: rgb[..., i] for i, c in enumerate("RGB")}


def write_view(folder, seed, size=(20, 24), realizations=2):
    """A synthetic view: a coloured gradient reference, noisy copies, flat aux."""
    rng = np.random.default_rng(seed)
    h, w = size
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
    reference = np.stack([xx, yy, 0.5 * np.ones_like(xx)], axis=-1).astype(np.float32) * 2.0
    write_exr(folder / "reference.exr", rgb_channels(reference))
    for k in range(realizations):
        noisy = reference * rng.exponential(1.0, reference.shape).astype(np.float32) - 0.01
        name = f"noisy_{SPP}spp.exr" if k == 0 else f"noisy_{SPP}spp_r{k}.exr"
        write_exr(folder / name, rgb_channels(noisy))
    aux = {f"albedo.{c}": np.full((h, w), 0.6, np.float32) for c in "RGB"}
    aux |= {
        "N.X": np.zeros((h, w), np.float32),
        "N.Y": np.zeros((h, w), np.float32),
        "N.Z": np.ones((h, w), np.float32),
        "Z": (1.0 + xx).astype(np.float32),
    }
    write_exr(folder / "aux.exr", aux)
    return str(folder)


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    root = tmp_path_factory.mktemp("renders")
    dirs = []
    for i in range(3):
        (root / f"v{i:03d}").mkdir()
        dirs.append(write_view(root / f"v{i:03d}", seed=i))
    return dirs


def run(views, out, **overrides):
    kwargs = {"seed": 3, "spp": SPP, "realizations": 2, "threads": 1, "progress": False}
    kwargs |= overrides
    cfg = kwargs.pop("cfg", CONFIG)
    return train(views, out, cfg, **kwargs)


def weights(out):
    return load_trained(out)[0].state_dict()


def test_ms_ssim_settings_arithmetic():
    win, w = ms_ssim_settings(64)
    assert (win, len(w)) == (7, 4)  # 64/8 = 8 ≥ 7 px at the coarsest scale
    assert ms_ssim_settings(32)[0] == 7 and len(ms_ssim_settings(32)[1]) == 3
    assert ms_ssim_settings(16)[0] == 7 and len(ms_ssim_settings(16)[1]) == 2
    win, w = ms_ssim_settings(176)
    assert win == 11 and len(w) == 5
    assert sum(ms_ssim_settings(64)[1]) == pytest.approx(1.0)
    with pytest.raises(SpecdenoiseError):
        ms_ssim_settings(6)


def test_loss_is_zero_for_a_perfect_output_and_finite_on_extremes():
    win, w = ms_ssim_settings(32)
    x = torch.rand(2, 3, 32, 32)
    assert srd_loss(x, x, win, w, POSTER_LOSS).item() == pytest.approx(0.0, abs=1e-5)
    huge = torch.full((1, 3, 32, 32), float(np.log1p(1e6)))
    zero = torch.zeros(1, 3, 32, 32)
    for a, b in [(huge, zero), (zero, zero), (zero, huge), (-huge, huge)]:
        weights = DESIGNS["guided"]["loss"] | {"chroma_l2": 1.0}
        value = srd_loss(a.clone().requires_grad_(), b, win, w, weights)
        value.backward()
        assert torch.isfinite(value)


def test_loss_decreases_on_a_tiny_overfit():
    torch.manual_seed(0)
    model = UNet(10)
    x = torch.rand(2, 10, 32, 32)
    target = x[:, :3] * 0.5 + 0.2
    win, w = ms_ssim_settings(32)
    optimizer = torch.optim.Adam(model.parameters(), lr=2e-3)
    losses = []
    for _ in range(25):
        loss = srd_loss(model(x), target, win, w, POSTER_LOSS)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert all(np.isfinite(losses))
    assert losses[-1] < 0.5 * losses[0]


def test_validation_views_are_a_fixed_subset_of_each_scenes_training_views():
    views = [f"{scene}/v{i:03d}" for scene in ("lamp", "metals") for i in range(7)]
    train_a, val_a = split_validation(views, 2, seed=5)
    assert split_validation(list(reversed(views)), 2, seed=5) == (train_a, val_a)
    assert len(val_a) == 4 and not set(val_a) & set(train_a)
    assert sorted(v.split("/")[0] for v in val_a) == ["lamp", "lamp", "metals", "metals"]
    assert sorted(train_a + val_a) == sorted(views)
    with pytest.raises(SpecdenoiseError, match="val_views"):
        split_validation(views[:2] + views[7:], 2, seed=5)


def test_defaults_are_the_schemas(repo):
    import yaml

    schema = yaml.safe_load((repo / "workflow/schemas/config.schema.yaml").read_text())
    train_schema = schema["properties"]["train"]["properties"]
    schema_defaults = {k: v["default"] for k, v in train_schema.items() if "default" in v}
    # oidn_quality comes from the denoise section (the guide is the OIDN that Final uses).
    ours = {k: v for k, v in DEFAULTS.items() if k != "oidn_quality"}
    assert {k: schema_defaults[k] for k in ours} == ours
    # Keys a design sets have no schema default: the design supplies them.
    assert not set(DESIGN_KEYS) & set(schema_defaults)


def test_training_writes_the_model_folder(views, tmp_path):
    summary = run(views, tmp_path)
    assert summary["finished"] and summary["step"] == 6
    for name in ("config.json", "model.pt", "loss.csv", "loss.png", "checkpoint.pt"):
        assert (tmp_path / name).is_file()
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert cfg["design"] == "gated" and cfg["features"] == list(GATED_FEATURES)
    assert cfg["architecture"] == {
        "in_channels": 16,
        "head": "gate",
        "kernel_size": 5,
        "guide_offset": 3,
        "candidate_offset": 6,
        "widths": [16, 24, 32, 48, 64],
    }
    assert cfg["guide"] == {"method": "oidn", "quality": "high"}
    assert cfg["transform"]["autoexposure"] is True
    assert cfg["transform"]["transfer_radius"] == DEFAULTS["transfer_radius"]
    assert "transfer_cap" not in cfg["transform"]  # the gate trains on the uncapped transfer
    rows = list(csv.DictReader((tmp_path / "loss.csv").open()))
    assert [int(r["epoch"]) for r in rows] == [1, 2]
    assert all(np.isfinite(float(r["val_loss"])) for r in rows)


def test_training_is_deterministic_and_resumes_to_the_same_weights(views, tmp_path):
    full = run(views, tmp_path / "full")
    stopped = run(views, tmp_path / "resumed", max_steps=4)  # mid-epoch stop
    assert not stopped["finished"] and stopped["step"] == 4
    assert not (tmp_path / "resumed" / "model.pt").exists()
    resumed = run(views, tmp_path / "resumed")
    assert resumed["step"] == full["step"] == 6
    a, b = weights(tmp_path / "full"), weights(tmp_path / "resumed")
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert [h["val_loss"] for h in resumed["history"]] == [h["val_loss"] for h in full["history"]]


def test_training_runs_in_channels_last_memory(views, tmp_path):
    """The optimizer's weights live in NHWC memory (the faster CPU convolutions), and the
    saved model loads into a plain NCHW network with the same values."""
    cfg = {**CONFIG, "epochs": 1, "steps_per_epoch": 1}
    run(views, tmp_path, cfg=cfg)
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=False)["model"]
    convs = [w for w in state.values() if w.ndim == 4]
    assert convs and all(w.is_contiguous(memory_format=torch.channels_last) for w in convs)
    loaded = weights(tmp_path)
    assert all(torch.equal(loaded[k], state[k]) for k in state)


def test_different_seed_gives_different_weights(views, tmp_path):
    cfg = {**CONFIG, "epochs": 1, "steps_per_epoch": 1}
    run(views, tmp_path / "a", cfg=cfg, seed=1)
    run(views, tmp_path / "b", cfg=cfg, seed=2)
    a, b = weights(tmp_path / "a"), weights(tmp_path / "b")
    assert not all(torch.equal(a[k], b[k]) for k in a)


def test_a_replicate_draws_other_weights_and_replicate_0_is_the_default_run(views, tmp_path):
    cfg = {**CONFIG, "epochs": 1, "steps_per_epoch": 2}
    run(views, tmp_path / "default", cfg=cfg)
    run(views, tmp_path / "r0", cfg={**cfg, "replicate": 0})
    run(views, tmp_path / "r1", cfg={**cfg, "replicate": 1})
    default, r0, r1 = (weights(tmp_path / n) for n in ("default", "r0", "r1"))
    assert all(torch.equal(default[k], r0[k]) for k in default)
    assert not all(torch.equal(default[k], r1[k]) for k in default)
    recorded = json.loads((tmp_path / "r1" / "config.json").read_text())["training"]
    assert recorded["replicate"] == 1


def test_resume_with_another_feature_set_is_refused(views, tmp_path):
    run(views, tmp_path, max_steps=1)
    with pytest.raises(SpecdenoiseError, match="features"):
        features = ["color", "oidn", "chroma_transfer", "albedo", "normal"]  # no depth
        run(views, tmp_path, cfg={**CONFIG, "features": features})
    with pytest.raises(SpecdenoiseError, match="training"):
        run(views, tmp_path, cfg={**CONFIG, "lr": 1e-4})


def test_a_finished_run_is_trained_anew_not_resumed(views, tmp_path):
    cfg = {**CONFIG, "epochs": 1, "steps_per_epoch": 2}
    run(views, tmp_path / "a", cfg=cfg)
    again = run(views, tmp_path / "a", cfg={**cfg, "lr": 1e-4})  # no refusal: nothing to resume
    fresh = run(views, tmp_path / "b", cfg={**cfg, "lr": 1e-4})
    assert again["step"] == fresh["step"] == 2
    a, b = weights(tmp_path / "a"), weights(tmp_path / "b")
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_kpcn_head_and_reduced_features_train(views, tmp_path):
    cfg = {
        **CONFIG,
        "epochs": 1,
        "steps_per_epoch": 1,
        "head": "kpcn",
        "features": ["color", "depth"],
    }
    summary = run(views, tmp_path, cfg=cfg)
    assert summary["architecture"]["in_channels"] == 4 and summary["architecture"]["head"] == "kpcn"


def test_the_half_resolution_design_trains_and_records_its_factor(views, tmp_path):
    summary = run(views, tmp_path, cfg={**CONFIG, "design": "gated_half", "epochs": 1})
    assert summary["architecture"]["space_to_depth"] == 2
    model, _ = load_trained(tmp_path)
    assert model.space_to_depth == 2 and model.enc0[0][0].in_channels == 4 * 16


def test_a_lean_full_resolution_is_recorded_and_reloaded(views, tmp_path):
    summary = run(views, tmp_path, cfg={**CONFIG, "full_resolution_convs": 1, "epochs": 1})
    assert summary["architecture"]["full_resolution_convs"] == 1
    model, _ = load_trained(tmp_path)
    assert len(model.enc0) == len(model.dec0) == 1
    # the default keeps the record of the models trained before the option existed
    assert "full_resolution_convs" not in run(views, tmp_path / "d", cfg=CONFIG)["architecture"]


def test_a_gate_per_channel_is_recorded_and_reloaded(views, tmp_path):
    summary = run(views, tmp_path, cfg={**CONFIG, "gate_channels": 3, "epochs": 1})
    assert summary["architecture"]["gate_channels"] == 3
    model, _ = load_trained(tmp_path)
    assert model.output.out_channels == 3
    assert "gate_channels" not in run(views, tmp_path / "d", cfg=CONFIG)["architecture"]


def test_bad_inputs_are_named(views, tmp_path):
    with pytest.raises(SpecdenoiseError, match="smaller than train.crop"):
        run(views, tmp_path / "a", cfg={**CONFIG, "crop": 48})
    with pytest.raises(ExrError, match="noisy_4spp_r2.exr"):
        run(views, tmp_path / "b", realizations=3)


def test_chroma_term_penalizes_a_hue_shift_more_than_the_posters_loss():
    win, weights = ms_ssim_settings(32)
    target = torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(0)) + 0.2
    shifted = target + torch.tensor([0.05, -0.05, 0.0]).view(1, 3, 1, 1)
    with_chroma = {**POSTER_LOSS, "chroma_l1": 1.0}
    poster = srd_loss(shifted, target, win, weights, POSTER_LOSS)
    assert srd_loss(shifted, target, win, weights, with_chroma) > poster
    # a pure luminance offset (equal in R, G, B) has no U,V: the extra term is zero
    gray = target + 0.05
    assert torch.isclose(
        srd_loss(gray, target, win, weights, with_chroma),
        srd_loss(gray, target, win, weights, POSTER_LOSS),
    )


def test_chroma_l2_is_minimized_by_a_noisy_targets_mean_the_l1_by_its_median():
    # A reference whose red channel carries skewed, mean-preserving noise (exponential
    # factors: mean 1, median ln 2), as a line lamp's chroma noise is skewed.
    rng = np.random.default_rng(0)
    clean = (
        np.full((1, 3, 64, 64), 0.3, dtype=np.float32)
        * np.float32([[1.2], [1.0], [0.8]])[..., None]
    )
    noisy = clean.copy()
    noisy[:, 0] *= rng.exponential(1.0, noisy[:, 0].shape).astype(np.float32)
    median = clean.copy()
    median[:, 0] *= np.float32(np.log(2.0))
    target, at_mean, at_median = (
        torch.from_numpy(color_forward(a)) for a in (noisy, clean, median)
    )
    assert chroma_l2(at_mean, target) < chroma_l2(at_median, target)
    l1 = {k: 0.0 for k in POSTER_LOSS} | {"chroma_l1": 1.0}
    win, weights = ms_ssim_settings(64)
    assert srd_loss(at_median, target, win, weights, l1) < srd_loss(
        at_mean, target, win, weights, l1
    )
    assert chroma_l2(target, target) == 0.0
    # a luminance offset has no U,V; a hue shift costs more on a darker pixel
    assert chroma_l2(torch.from_numpy(color_forward(clean + 0.1)), at_mean) == pytest.approx(
        0.0, abs=1e-9
    )
    hue = np.float32([[0.02], [-0.02], [0.0]])[..., None]
    dark, bright = clean * 0.25, clean
    assert chroma_l2(
        *(torch.from_numpy(color_forward(a)) for a in (dark + hue * 0.25, dark))
    ) > chroma_l2(*(torch.from_numpy(color_forward(a)) for a in (bright + hue * 0.25, bright)))


def test_the_poster_design_is_reproducible_by_name(views, tmp_path):
    summary = run(
        views, tmp_path, cfg={**CONFIG, "epochs": 1, "steps_per_epoch": 1, "design": "poster"}
    )
    assert summary["features"] == ["color", "albedo", "normal", "depth"]
    assert summary["architecture"] == {
        "in_channels": 10,
        "head": "direct",
        "kernel_size": 5,
        "widths": [32, 43, 57, 76, 101],  # Chaitanya et al.'s, the poster's
    }
    assert summary["training"]["loss"] == {"ms_ssim": 0.8, "l1": 0.2, "chroma_l1": 0.0}
    assert summary["guide"] is None


def test_training_device_choice_is_explicit():
    from specdenoise.train import training_device

    assert training_device("cpu").type == "cpu"
    assert training_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    if not torch.cuda.is_available():
        with pytest.raises(SpecdenoiseError, match="no CUDA device"):
            training_device("cuda")
    with pytest.raises(SpecdenoiseError, match="cpu, cuda or auto"):
        training_device("tpu")


def test_training_is_deterministic_across_processes(views, tmp_path, venv_env):
    """Two `specdenoise train` processes on the same data and seed: identical weights,
    byte-identical model files (a fine-tune records its start's sha256)."""
    import subprocess
    import sys

    for name in ("a", "b"):
        cmd = [sys.executable, "-m", "specdenoise", "train", "--views", *views, "--spp", "4"]
        cmd += ["--realizations", "2", "--config", json.dumps(CONFIG), "--seed", "3"]
        cmd += ["--threads", "1", "--no-progress", "--out", str(tmp_path / name)]
        subprocess.run(cmd, check=True, env=venv_env, capture_output=True, timeout=300)
    a, b = weights(tmp_path / "a"), weights(tmp_path / "b")
    assert all(torch.equal(a[k], b[k]) for k in a)
    for name in ("config.json", "model.pt"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_our_ms_ssim_is_pytorch_msssims_where_that_one_applies():
    """Above 160 px the standard setting holds and pytorch-msssim's public ms_ssim runs:
    our composition of the scales gives its value."""
    from specdenoise.train import SSIM_DATA_RANGE

    torch.manual_seed(0)
    x = torch.rand(2, 3, 176, 176)
    y = (x + 0.1 * torch.randn_like(x)).clamp(0, 1)
    win, weights = ms_ssim_settings(176)
    assert (win, len(weights)) == (11, len(MS_SSIM_WEIGHTS))
    theirs = pytorch_msssim.ms_ssim(x, y, data_range=SSIM_DATA_RANGE, win_size=11, weights=weights)
    assert float(ms_ssim(x, y, win, weights)) == pytest.approx(float(theirs), rel=1e-5)


def test_a_fine_tune_starts_from_its_init_and_records_it(views, tmp_path):
    cfg = {**CONFIG, "epochs": 1, "steps_per_epoch": 2}
    run(views, tmp_path / "start", cfg=cfg)
    # A learning rate too small to move a weight: the fine-tune ends where it started.
    run(views, tmp_path / "still", cfg={**cfg, "lr": 1e-30}, init=tmp_path / "start")
    start, still = weights(tmp_path / "start"), weights(tmp_path / "still")
    assert all(torch.allclose(start[k], still[k], atol=1e-12) for k in start)
    # From scratch at that rate, the weights are the seed's, not the start's.
    run(views, tmp_path / "scratch", cfg={**cfg, "lr": 1e-30})
    scratch = weights(tmp_path / "scratch")
    assert not all(torch.allclose(start[k], scratch[k]) for k in start)
    record = json.loads((tmp_path / "still" / "config.json").read_text())["init"]
    assert record["model"] == str(tmp_path / "start") and len(record["sha256"]) == 64
    assert json.loads((tmp_path / "start" / "config.json").read_text())["init"] is None


def test_a_fine_tune_draws_its_own_batches_and_refuses_other_starts(views, tmp_path, monkeypatch):
    cfg = {**CONFIG, "epochs": 1, "steps_per_epoch": 2}
    batches = []

    def recording(*args, **kwargs):
        x, y = sample_batch(*args, **kwargs)
        batches.append(x.clone())
        return x, y

    monkeypatch.setattr("specdenoise.train.sample_batch", recording)
    run(views, tmp_path / "a", cfg=cfg)
    first_of_a = batches[0]
    run(views, tmp_path / "b", cfg={**cfg, "replicate": 1})
    batches.clear()
    run(views, tmp_path / "ft", cfg=cfg, init=tmp_path / "a", max_steps=1)
    # Step 0 of the fine-tune is not step 0 of the run it starts from.
    assert len(batches) == 1 and not torch.equal(batches[0], first_of_a)
    # Resuming the fine-tune from other weights would mix two runs: refused.
    with pytest.raises(SpecdenoiseError, match="init"):
        run(views, tmp_path / "ft", cfg=cfg, init=tmp_path / "b")
    with pytest.raises(SpecdenoiseError, match="no trained model to start from"):
        run(views, tmp_path / "c", cfg=cfg, init=tmp_path / "missing")
    poster = {**cfg, "design": "poster"}
    with pytest.raises(SpecdenoiseError, match="same design"):
        run(views, tmp_path / "d", cfg=poster, init=tmp_path / "a")


def test_extra_inputs_train_a_model_told_the_sample_count(tmp_path, monkeypatch):
    dirs = []
    for i in range(3):
        (tmp_path / f"v{i:03d}").mkdir()
        dirs.append(write_view(tmp_path / f"v{i:03d}", seed=i))
        shutil.copy(Path(dirs[-1]) / f"noisy_{SPP}spp.exr", Path(dirs[-1]) / "noisy_1024spp.exr")
    loaded = []

    def recording(view_dir, spp, realizations, *args, **kwargs):
        loaded.append((Path(view_dir).name, spp, realizations))
        return load_view(view_dir, spp, realizations, *args, **kwargs)

    monkeypatch.setattr("specdenoise.train.load_view", recording)
    cfg = {**CONFIG, "epochs": 1, "design": "gated_spp"}
    extra = [(1024, d) for d in reversed(dirs)]
    run(dirs, tmp_path / "model", cfg=cfg, extra_inputs=extra)
    record = json.loads((tmp_path / "model" / "config.json").read_text())
    assert record["data"]["extra_inputs"] == [[1024, d] for d in dirs]
    assert record["transform"]["spp_range"] == [SPP, 1024]  # the counts it trained on
    assert record["transform"]["spp_default"] == SPP
    assert record["architecture"]["in_channels"] == 17
    # The validation view trains on nothing and validates at the input spp alone.
    (held_out,) = record["validation_views"]
    assert (held_out, SPP, 2) in loaded and (held_out, 1024, 1) not in loaded
    trained = sorted(Path(d).name for d in dirs if Path(d).name != held_out)
    assert sorted(v for v, spp, _ in loaded if spp == 1024) == trained


def test_extra_inputs_need_a_design_told_the_sample_count_and_its_range(views, tmp_path):
    with pytest.raises(SpecdenoiseError, match="spp_level"):
        run(views, tmp_path / "a", extra_inputs=[(1024, views[0])])
    spp_cfg = {**CONFIG, "design": "gated_spp"}
    with pytest.raises(SpecdenoiseError, match=r"\[4096\] spp lie outside"):
        run(views, tmp_path / "b", cfg=spp_cfg, extra_inputs=[(4096, views[0])])
    with pytest.raises(SpecdenoiseError, match="not among --views"):
        run(views[:2], tmp_path / "c", cfg=spp_cfg, extra_inputs=[(16, views[2])])
    assert not any((tmp_path / d).exists() for d in "abc")


def test_extra_inputs_are_recorded_once_and_a_fine_tune_keeps_its_starts_range(views, tmp_path):
    cfg = {**CONFIG, "epochs": 1, "steps_per_epoch": 2, "design": "gated_spp"}
    spelled_twice = [
        (16, views[0]),
        (16, views[0] + "/"),
        (16, f"{views[0]}/../{Path(views[0]).name}"),
    ]
    record = run_config(cfg, 3, SPP, 2, views, extra_inputs=spelled_twice)
    assert record["data"]["extra_inputs"] == [[16, views[0]]]
    assert record["transform"]["spp_range"] == [SPP, 16]
    start = tmp_path / "start"
    (start).mkdir()
    (start / "config.json").write_text(json.dumps(record))
    tuned = run_config(cfg, 3, 64, 2, views, init=None)
    assert tuned["transform"]["spp_range"] == [64, 64]  # what this run alone trains on
    (start / "model.pt").write_bytes(b"weights")
    tuned = run_config(cfg, 3, 64, 2, views, init=start)
    assert tuned["transform"]["spp_range"] == [SPP, 16]  # the start's: an expert's input
    assert tuned["transform"]["spp_default"] == SPP


@pytest.fixture(scope="module")
def exported_twice(views, tmp_path_factory):
    """A trained gated model with a busy gate (random logit weights, so that its blend
    varies per pixel), exported in fp32 and in int8 (calibrated on ``views``)."""
    from specdenoise.export import export

    folder = tmp_path_factory.mktemp("int8")
    run(views, folder)
    state = torch.load(folder / "model.pt", weights_only=True)
    state["model"]["output.weight"] = 3 * torch.randn_like(state["model"]["output.weight"])
    torch.save(state, folder / "model.pt")
    export(folder, folder / "fp32.onnx")
    export(folder, folder / "int8.onnx", precision="int8")
    return folder


def view_inputs(view_dir):
    from specdenoise.exr import read_features, read_rgb
    from specdenoise.oidn import denoise_oidn

    inputs = read_features(Path(view_dir) / "aux.exr", ("albedo", "normal", "depth"))
    inputs["color"] = read_rgb(Path(view_dir) / f"noisy_{SPP}spp.exr")
    inputs["oidn"] = denoise_oidn(inputs["color"])[0]
    return inputs


def test_an_int8_export_quantizes_the_gate_and_stays_close_to_fp32(exported_twice, views):
    import onnx

    from specdenoise.infer import load_srd

    fp32, int8 = (load_srd(exported_twice / f"{p}.onnx", threads=1) for p in ("fp32", "int8"))
    graph = onnx.load(str(exported_twice / "int8.onnx")).graph
    assert sum(n.op_type == "QuantizeLinear" for n in graph.node) > 10
    meta = {p.key: p.value for p in onnx.load(str(exported_twice / "int8.onnx")).metadata_props}
    assert json.loads(meta["specdenoise:precision"]) == "int8"
    inputs = view_inputs(views[0])
    a, b = fp32.denoise(inputs), int8.denoise(inputs)
    relative = np.abs(b - a) / (np.abs(a) + 1e-3)
    assert 0 < relative.max() and relative.mean() < 1e-2


def test_an_int8_gate_blends_float_colors(exported_twice, views):
    # The head reads OIDN's output and the transfer at full precision: with the gate
    # shut, the int8 model returns the float model's output, not an 8-bit copy of it.
    from specdenoise.export import export
    from specdenoise.infer import load_srd

    state = torch.load(exported_twice / "model.pt", weights_only=True)
    state["model"]["output.bias"].fill_(-40.0)
    shut = exported_twice / "shut"
    shutil.copytree(exported_twice, shut, ignore=shutil.ignore_patterns("*.onnx", "shut"))
    torch.save(state, shut / "model.pt")
    export(shut, shut / "fp32.onnx")
    export(shut, shut / "int8.onnx", precision="int8")
    inputs = view_inputs(views[1])
    fp32, int8 = (load_srd(shut / f"{p}.onnx", threads=1).denoise(inputs) for p in ("fp32", "int8"))
    np.testing.assert_allclose(int8, fp32, rtol=1e-6, atol=1e-9)


def test_an_int8_export_refuses_a_broken_quantization_and_missing_views(
    exported_twice, views, tmp_path, monkeypatch
):
    from specdenoise import export as export_module
    from specdenoise import quantize
    from specdenoise.export import export

    # This tiny model's int8 graph strays by ≈ 1e-6, one with its head's input
    # quantized too by ≈ 1e-3 (the default run's: 3e-4 and 1.5e-2).
    monkeypatch.setattr(export_module, "INT8_TOLERANCE", 1e-4)
    export(exported_twice, tmp_path / "good" / "int8.onnx", precision="int8")
    monkeypatch.setattr(quantize, "DEQUANTIZED", "_not_the_quantizers_suffix")
    with pytest.raises(SpecdenoiseError, match="differs from the float one"):
        export(exported_twice, tmp_path / "broken.onnx", precision="int8")
    monkeypatch.undo()
    shutil.rmtree(tmp_path / "good")
    moved = tmp_path / "moved"
    shutil.copytree(exported_twice, moved, ignore=shutil.ignore_patterns("*.onnx", "shut"))
    record = json.loads((moved / "config.json").read_text())
    record["data"]["views"] = [str(tmp_path / "gone")]
    (moved / "config.json").write_text(json.dumps(record))
    with pytest.raises(SpecdenoiseError, match="gone is not a folder"):
        export(moved, tmp_path / "int8.onnx", precision="int8")
    assert not list(tmp_path.glob("*.onnx"))


def test_int8_calibration_reads_the_training_inputs_within_its_pixel_budget(
    exported_twice, monkeypatch
):
    from specdenoise import quantize

    record = load_trained(exported_twice)[1]
    every = quantize.calibration_inputs(record, exported_twice)
    assert len(every) == 2 * 2  # two training views (not the validation one), two realizations
    assert all(x.shape == (16, 20, 24) for x in every)
    # A budget of one view's realizations: the first training view alone.
    monkeypatch.setattr(quantize, "MAX_CALIBRATION_PIXELS", 2 * 20 * 24)
    first = quantize.calibration_inputs(record, exported_twice)
    assert len(first) == 2 and all(np.array_equal(a, b) for a, b in zip(first, every[:2]))
