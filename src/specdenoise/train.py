"""``specdenoise train``: fit SRd on the training views; resumable, deterministic on CPU.

The model folder gets ``config.json`` (features, transform, architecture, training
settings: everything export and inference need), ``model.pt`` (final weights),
``loss.csv`` / ``loss.png`` (per-epoch train and validation loss) and
``checkpoint.pt``, rewritten atomically after every epoch (and when a step budget
stops the run), from which a killed or stopped run resumes (with the same
features and settings, else it refuses); a finished run's checkpoint is not
resumed but trained over.

Randomness: the weights' initialization and every batch derive from the config's
root seed through :func:`specdenoise.seeds.seed_for` (batch ``s`` from
``seed_for(root, "train", "batch", s)``), so a resumed run draws the same batches
as an uninterrupted one and ends with the same weights. ``train.replicate`` r > 0
draws other weights and batches (the same validation split): r independent training
runs of one design measure how much its scores vary from run to run.

``--extra-inputs SPP:DIR …`` adds training pairs at other input sample counts (a view
folder's ``noisy_{SPP}spp.exr`` with its reference, one realization, never a validation
view's) for a design told the sample count (``gated_spp``); the model's transform then
records the sample counts it trained on (``spp_range``, which inference clamps to; a
fine-tune's are its start's) and the count it assumes when told none (``spp_default``,
the ``--spp`` of the run).

``--init DIR`` fine-tunes: the weights start from another trained model folder (same
architecture and features; the glass expert starts from the default model), and the
batches get their own seeds (a ``finetune`` seed part). The run's record names the
folder and its weights' SHA-256, so a checkpoint of a fine-tune from other weights is
not resumed.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from pytorch_msssim.ssim import gaussian_filter
from tqdm import tqdm

from specdenoise.color import RGB_TO_YUV
from specdenoise.dataset import centre_batch, check_crop, load_view, sample_batch
from specdenoise.design import DEFAULTS, DESIGN_KEYS, SPP_RANGE, TRAINING_KEYS, resolve_design
from specdenoise.errors import SpecdenoiseError
from specdenoise.features import (
    CANDIDATE_FEATURES,
    DEFAULT_TRANSFORM,
    channel_offset,
    check_features,
    input_channels,
)
from specdenoise.files import atomic_path, write_csv_atomic, write_json_atomic
from specdenoise.model import UNet, build_model
from specdenoise.seeds import seed_for
from specdenoise.split import split_validation

log = logging.getLogger(__name__)

# Weights and batches in channels-last (NHWC) memory: oneDNN's CPU convolutions run
# faster on it (the gated training ≈ 20 % and the poster's ≈ 10 % in a side-by-side
# A/B: docs/decisions.md, "Training in channels-last memory"); the results are another
# rounding of the same arithmetic.
MEMORY_FORMAT = torch.channels_last

# Standard MS-SSIM scale weights (Wang et al. 2003), finest first.
MS_SSIM_WEIGHTS = (0.0448, 0.2856, 0.3001, 0.2363, 0.1333)
# Transformed colors of ordinary content lie in about [0, 2.5] (log1p of 0…10).
SSIM_DATA_RANGE = 1.0
# chroma_l2's ε, in the network's linear units (autoexposure puts the key at 0.18).
CHROMA_L2_EPSILON = 0.01


def ms_ssim_settings(crop: int) -> tuple[int, list[float]]:
    """(window size, scale weights) of MS-SSIM for square crops of side ``crop``.

    The standard setting (11-px window, 5 scales) needs the coarsest scale, crop/16,
    to hold a window: crop > 160. pytorch-msssim's ``ms_ssim`` asserts crop > (win−1)·16
    whatever the number of scales, which rules out any useful window below 48 px, so
    :func:`ms_ssim` composes the scales itself (:func:`ssim_and_contrast`). For small crops the
    window shrinks to 7 px (σ = 1.5 still fits within ±2σ) and the scales are those
    whose side is at least one window: L = 1 + ⌊log2(crop / win)⌋ (64 px → 4 scales:
    64, 32, 16, 8; 32 px → 3), with the first L standard weights renormalized to 1.
    """
    win = 11 if crop > 160 else 7
    if crop < win:
        raise SpecdenoiseError(f"train.crop={crop} is smaller than the MS-SSIM window ({win} px)")
    levels = min(len(MS_SSIM_WEIGHTS), 1 + math.floor(math.log2(crop / win)))
    weights = np.array(MS_SSIM_WEIGHTS[:levels])
    return win, list(weights / weights.sum())


def gaussian_window(size: int, sigma: float = 1.5) -> torch.Tensor:
    """The normalized 1-D Gaussian of MS-SSIM, 1×1×``size``."""
    coords = torch.arange(size, dtype=torch.float) - size // 2
    g = torch.exp(-(coords**2) / (2 * sigma**2))
    return (g / g.sum())[None, None]


def ssim_and_contrast(x: torch.Tensor, y: torch.Tensor, win: torch.Tensor):
    """Per image and channel: SSIM and its contrast-structure term cs (Wang et al. 2004,
    K = 0.01, 0.03), with pytorch-msssim's separable Gaussian filter."""
    c1, c2 = (0.01 * SSIM_DATA_RANGE) ** 2, (0.03 * SSIM_DATA_RANGE) ** 2
    win = win.to(x.device, dtype=x.dtype)
    mu_x, mu_y = gaussian_filter(x, win), gaussian_filter(y, win)
    mu_xx, mu_yy, mu_xy = mu_x.pow(2), mu_y.pow(2), mu_x * mu_y
    var_x = gaussian_filter(x * x, win) - mu_xx
    var_y = gaussian_filter(y * y, win) - mu_yy
    cov = gaussian_filter(x * y, win) - mu_xy
    cs_map = (2 * cov + c2) / (var_x + var_y + c2)
    ssim_map = ((2 * mu_xy + c1) / (mu_xx + mu_yy + c1)) * cs_map
    return torch.flatten(ssim_map, 2).mean(-1), torch.flatten(cs_map, 2).mean(-1)


def ms_ssim(x: torch.Tensor, y: torch.Tensor, win_size: int, weights: list[float]) -> torch.Tensor:
    """Mean MS-SSIM of N×C×H×W batches, as pytorch-msssim computes it (non-negative SSIM)."""
    win = gaussian_window(win_size).repeat([x.shape[1], 1, 1, 1])
    w = x.new_tensor(weights)
    values = []
    for level in range(len(weights)):
        ssim_per_channel, cs = ssim_and_contrast(x, y, win)
        if level < len(weights) - 1:
            values.append(torch.relu(cs))
            padding = [s % 2 for s in x.shape[2:]]
            x, y = F.avg_pool2d(x, 2, padding=padding), F.avg_pool2d(y, 2, padding=padding)
    values.append(torch.relu(ssim_per_channel))
    # Clamp: pow's gradient at exactly 0 is infinite.
    stacked = torch.stack(values, dim=0).clamp_min(1e-6)
    return torch.prod(stacked ** w.view(-1, 1, 1), dim=0).mean()


def chroma(x: torch.Tensor) -> torch.Tensor:
    """The BT.709 U,V of N×3×H×W colors (color.py's matrix, applied to transformed values)."""
    uv = torch.as_tensor(RGB_TO_YUV[1:], dtype=x.dtype, device=x.device)
    return torch.einsum("cr,nrhw->nchw", uv, x)


def chroma_l2(output: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Squared error of linear U,V over the output's own luminance (+ ε), the denominator
    held constant.

    Linear and squared, so its expectation against a noisy training reference is the
    error against the clean one plus the reference's variance: the minimizer does not
    move with the references' noise (the L1 and MS-SSIM terms' does; Lehtinen et al.
    2018). The weight 1/(Y + ε) below the key's white: sRGB's ≈ 1/2.2 power makes a
    squared display error ≈ Δ²·Y^−1.09, as the display-referred tables weigh pixels;
    times 1/(1 + Y)², log1p's slope squared, so that highlights (which the display
    clips) do not dominate it.
    """

    def linear(y):
        return torch.sign(y) * torch.expm1(torch.abs(y))

    out, tgt = linear(output), linear(target)
    luma = torch.einsum("r,nrhw->nhw", torch.as_tensor(RGB_TO_YUV[0], dtype=out.dtype), out)
    y = luma.detach().abs().unsqueeze(1)
    weight = 1.0 / ((y + CHROMA_L2_EPSILON) * (1.0 + y) ** 2)
    return torch.mean(weight * (chroma(out) - chroma(tgt)) ** 2)


def srd_loss(
    output: torch.Tensor,
    target: torch.Tensor,
    win_size: int,
    weights: list[float],
    loss_weights: dict[str, float],
) -> torch.Tensor:
    """``ms_ssim``·(1 − MS-SSIM) + ``l1``·L1 + ``chroma_l1``·L1 of U,V, all in the
    transformed color space, + ``chroma_l2``·:func:`chroma_l2` (linear). The poster's
    loss is 0.8 / 0.2 / 0 / 0; the chroma terms weigh what Final keeps of SRd (its U, V).
    Loss records without ``chroma_l2`` (models trained before it) have 0."""
    loss = output.new_zeros(())
    if loss_weights["ms_ssim"]:
        loss = loss + loss_weights["ms_ssim"] * (1.0 - ms_ssim(output, target, win_size, weights))
    if loss_weights["l1"]:
        loss = loss + loss_weights["l1"] * F.l1_loss(output, target)
    if loss_weights["chroma_l1"]:
        loss = loss + loss_weights["chroma_l1"] * F.l1_loss(chroma(output), chroma(target))
    if loss_weights.get("chroma_l2", 0.0):
        loss = loss + loss_weights["chroma_l2"] * chroma_l2(output, target)
    return loss


def init_record(init) -> dict | None:
    """The ``init`` entry of a run's record: the model folder it starts from and the
    SHA-256 of its weights (None: weights from the seed)."""
    if init is None:
        return None
    weights = Path(init) / "model.pt"
    try:
        digest = hashlib.sha256(weights.read_bytes()).hexdigest()
    except OSError as exc:
        raise SpecdenoiseError(f"{init}: no trained model to start from ({exc})") from None
    return {"model": str(init), "sha256": digest}


def check_extra_inputs(extra_inputs, features, views) -> list[list]:
    """``[spp, view folder]`` pairs, sorted and unique: training pairs at other input
    sample counts of the run's own ``views``, which only a model told the sample count
    (the ``spp_level`` feature) can tell apart."""
    extra = sorted({(int(spp), os.path.normpath(view)) for spp, view in extra_inputs or ()})
    extra = [list(pair) for pair in extra]
    if extra and "spp_level" not in features:
        raise SpecdenoiseError(
            "training inputs at other sample counts need a design with the 'spp_level' "
            f"feature (e.g. gated_spp); features are {list(features)}"
        )
    outside = sorted({spp for spp, _ in extra if not SPP_RANGE[0] <= spp <= SPP_RANGE[1]})
    if outside:
        raise SpecdenoiseError(
            f"training inputs at {outside} spp lie outside the spp_level range "
            f"{SPP_RANGE[0]} … {SPP_RANGE[1]}"
        )
    known = {os.path.normpath(v) for v in views}
    strangers = sorted({view for _, view in extra if view not in known})
    if strangers:
        raise SpecdenoiseError(
            f"training inputs at other sample counts of {strangers}, which are not among "
            "--views (extra inputs are other renders of the training views)"
        )
    return extra


def spp_transform(spp: int, extra: list[list], init) -> dict:
    """The ``spp_range`` a model told the sample count clamps to (the counts it trained
    on, here or, for a fine-tune, in the model it starts from: an expert must see its
    model's input) and its ``spp_default``."""
    if init is not None:
        path = Path(init) / "config.json"
        try:
            start = json.loads(path.read_text())["transform"]
            return {"spp_range": start["spp_range"], "spp_default": start["spp_default"]}
        except (OSError, json.JSONDecodeError, KeyError) as exc:
            raise SpecdenoiseError(f"{path}: no sample-count range to start from ({exc})") from None
    counts = [int(spp), *(s for s, _ in extra)]
    return {"spp_range": [min(counts), max(counts)], "spp_default": int(spp)}


def run_config(
    train_cfg: dict,
    seed: int,
    spp: int,
    realizations: int,
    views: list[str],
    init=None,
    extra_inputs=None,
) -> dict:
    """Everything that determines the result of a training run (resume must match it).
    ``extra_inputs``: (spp, view folder) pairs besides the ``spp``-spp views."""
    cfg = resolve_design(train_cfg)
    features = list(check_features(cfg["features"]))
    extra = check_extra_inputs(extra_inputs, features, views)
    architecture = {
        "in_channels": input_channels(features),
        "head": cfg["head"],
        "kernel_size": cfg["kernel_size"],
        "widths": [int(w) for w in cfg["widths"]],
    }
    # Recorded only where it is not 1, so that full-resolution models keep their record.
    if cfg["space_to_depth"] != 1:
        architecture["space_to_depth"] = int(cfg["space_to_depth"])
    if cfg["full_resolution_convs"] != 2:
        architecture["full_resolution_convs"] = int(cfg["full_resolution_convs"])
    if cfg["gate_channels"] != 1:
        architecture["gate_channels"] = int(cfg["gate_channels"])
    if cfg["head"] in ("residual", "gate"):
        architecture["guide_offset"] = channel_offset(features, "oidn")
    if cfg["head"] == "gate":
        offsets = [channel_offset(features, f) for f in features if f in CANDIDATE_FEATURES]
        # One candidate keeps the key of the models trained before there were two.
        if len(offsets) == 1:
            architecture["candidate_offset"] = offsets[0]
        else:
            architecture["candidate_offsets"] = offsets
    transform = {
        **DEFAULT_TRANSFORM,
        "exposure": float(cfg["exposure"]),
        "autoexposure": bool(cfg["autoexposure"]),
        "transfer_albedo": cfg["transfer_albedo"],
        "transfer_sigmas": {k: float(v) for k, v in cfg["transfer_sigmas"].items()},
        "transfer_radius": int(cfg["transfer_radius"]),
    }
    if "spp_level" in features:
        transform |= spp_transform(spp, extra, init)
    data = {"spp": int(spp), "realizations": int(realizations), "views": sorted(views)}
    # Recorded only where there are some, so that the models before them keep their record.
    if extra:
        data["extra_inputs"] = extra
    return {
        "design": cfg["design"],
        "features": features,
        "transform": transform,
        "guide": {"method": "oidn", "quality": cfg["oidn_quality"]} if "oidn" in features else None,
        "architecture": architecture,
        "training": {k: cfg[k] for k in TRAINING_KEYS},
        "seed": int(seed),
        "data": data,
        "init": init_record(init),
    }


def check_resumable(saved: dict, wanted: dict, path: Path) -> None:
    if saved["features"] != wanted["features"]:
        raise SpecdenoiseError(
            f"{path}: checkpoint was trained on features {saved['features']}, config asks for "
            f"{wanted['features']}; delete the checkpoint to train a new model"
        )
    differing = sorted(k for k in wanted if saved.get(k) != wanted[k])
    if differing:
        raise SpecdenoiseError(
            f"{path}: checkpoint was made with different settings ({', '.join(differing)}); "
            "delete it to train from scratch"
        )


def save_torch(obj, path: Path) -> None:
    """``torch.save`` to ``path`` atomically, through a file object: the zip's archive
    name is then torch's fixed "archive", not the temporary file's (random) name, so the
    same tensors give the same bytes and a model's sha256 is reproducible."""
    with atomic_path(path) as tmp, open(tmp, "wb") as out:
        torch.save(obj, out)


@dataclass
class Run:
    """A training run's mutable state: what a checkpoint holds."""

    cfg: dict
    model: UNet
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    total: int
    step: int = 0
    history: list = field(default_factory=list)
    epoch_sum: float = 0.0

    def state_dict(self) -> dict:
        return {
            "epoch": self.step // self.cfg["training"]["steps_per_epoch"],
            "step": self.step,
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "rng": torch.get_rng_state(),
            "finished": self.step >= self.total,
            "history": self.history,
            "epoch_loss_sum": self.epoch_sum,
            "config": self.cfg,
        }


def training_inputs(cfg: dict, view_dirs: list[str], seed: int):
    """(training inputs, validation folders): the (spp, folder, realizations) that a run
    of ``cfg`` trains on. The extra inputs at other sample counts train only: one
    realization each, and none of a validation view (its folder may hold them)."""
    train_dirs, val_dirs = split_validation(view_dirs, cfg["training"]["val_views"], seed)
    spp, realizations = cfg["data"]["spp"], cfg["data"]["realizations"]
    held_out = {os.path.normpath(v) for v in val_dirs}
    extra = [(s, v, 1) for s, v in cfg["data"].get("extra_inputs", []) if v not in held_out]
    return [(spp, v, realizations) for v in train_dirs] + extra, val_dirs


def load_inputs(cfg: dict, inputs) -> list:
    """The views of (spp, folder, realizations) inputs, as ``cfg``'s model sees them."""
    quality = (cfg["guide"] or {}).get("quality", "high")
    return [
        load_view(v, s, count, cfg["features"], cfg["transform"], quality) for s, v, count in inputs
    ]


def load_views(cfg: dict, view_dirs: list[str], seed: int):
    """(training views, validation views, validation folders) of the run's renders
    (:func:`training_inputs`)."""
    inputs, val_dirs = training_inputs(cfg, view_dirs, seed)
    spp, realizations = cfg["data"]["spp"], cfg["data"]["realizations"]
    train_views = load_inputs(cfg, inputs)
    val_views = load_inputs(cfg, [(spp, v, realizations) for v in val_dirs])
    check_crop(train_views + val_views, cfg["training"]["crop"])
    log.info("training on %s, validating on %s", [v for s, v, _ in inputs if s == spp], val_dirs)
    extra = [f"{v} at {s} spp" for s, v, _ in inputs if s != spp]
    if extra:
        log.info("and on %s", ", ".join(extra))
    return train_views, val_views, val_dirs


def start_or_resume(cfg: dict, seed: int, device: torch.device, checkpoint: Path) -> Run:
    """A new run (weights from the seed), or the one ``checkpoint`` holds if it is
    unfinished and has the same settings."""
    tcfg = cfg["training"]
    torch.manual_seed(seed_for(seed, "train", "init", *replicate_key(tcfg)))
    model = build_model(cfg["architecture"])
    if cfg["init"] is not None:
        start, start_cfg = load_trained(cfg["init"]["model"])
        if (start_cfg["architecture"], start_cfg["features"]) != (
            cfg["architecture"],
            cfg["features"],
        ):
            raise SpecdenoiseError(
                f"{cfg['init']['model']}: its architecture or features differ from this "
                "run's; a fine-tune starts from a model of the same design"
            )
        model.load_state_dict(start.state_dict())
    model = model.to(device, memory_format=MEMORY_FORMAT)
    total = tcfg["epochs"] * tcfg["steps_per_epoch"]
    optimizer = torch.optim.Adam(model.parameters(), lr=tcfg["lr"])
    scheduler = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=tcfg["lr"], total_steps=total)
    run = Run(cfg, model, optimizer, scheduler, total)
    state = (
        torch.load(checkpoint, weights_only=False, map_location="cpu")
        if checkpoint.is_file()
        else None
    )
    if state is not None and state["finished"]:
        # A finished run is not resumed: being asked again means its outputs are
        # stale (Snakemake reruns the job when inputs or settings changed).
        log.info("%s is a finished run; training anew", checkpoint)
        state = None
    if state is not None:
        check_resumable(state["config"], cfg, checkpoint)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        torch.set_rng_state(state["rng"])
        run.step, run.history, run.epoch_sum = (
            state["step"],
            state["history"],
            state["epoch_loss_sum"],
        )
        log.info("resuming %s at step %d of %d", checkpoint, run.step, total)
    return run


def replicate_key(training: dict) -> tuple:
    """Extra seed parts of a replicate; none for replicate 0, whose seeds are those of
    the runs made before replicates existed."""
    replicate = int(training.get("replicate", 0))
    return () if replicate == 0 else ("replicate", replicate)


def batch_key(cfg: dict) -> tuple:
    """Extra seed parts of a run's batches: a fine-tune's are not its start's."""
    return ("finetune",) * (cfg.get("init") is not None) + replicate_key(cfg["training"])


def train_step(run: Run, views, seed: int, device, ms_ssim_setting) -> float:
    """One optimizer step on a batch drawn from the step's own seed; returns its loss."""
    tcfg = run.cfg["training"]
    rng = np.random.default_rng(seed_for(seed, "train", "batch", run.step, *batch_key(run.cfg)))
    x, y = sample_batch(views, run.cfg["features"], tcfg["batch_size"], tcfg["crop"], rng)
    x, y = x.to(device, memory_format=MEMORY_FORMAT), y.to(device)
    loss = srd_loss(run.model(x), y, *ms_ssim_setting, tcfg["loss"])
    if not torch.isfinite(loss):
        raise SpecdenoiseError(f"training loss became {loss.item()} at step {run.step}")
    run.optimizer.zero_grad()
    loss.backward()
    if tcfg["grad_clip"]:
        torch.nn.utils.clip_grad_norm_(run.model.parameters(), tcfg["grad_clip"])
    run.optimizer.step()
    run.scheduler.step()
    run.step += 1
    run.epoch_sum += loss.item()
    return loss.item()


def end_epoch(run: Run, val_views, device, ms_ssim_setting) -> None:
    """Validation loss on the centre crops, one history entry, the epoch sum reset."""
    tcfg = run.cfg["training"]
    run.model.eval()
    with torch.no_grad():
        vx, vy = centre_batch(val_views, tcfg["crop"])
        vx, vy = vx.to(device, memory_format=MEMORY_FORMAT), vy.to(device)
        val_loss = srd_loss(run.model(vx), vy, *ms_ssim_setting, tcfg["loss"]).item()
    run.model.train()
    run.history.append(
        {
            "epoch": run.step // tcfg["steps_per_epoch"],
            "step": run.step,
            "train_loss": run.epoch_sum / tcfg["steps_per_epoch"],
            "val_loss": val_loss,
            "lr": run.scheduler.get_last_lr()[0],
        }
    )
    log.info(
        "epoch %d: train %.4f, validation %.4f",
        run.history[-1]["epoch"],
        run.history[-1]["train_loss"],
        val_loss,
    )
    run.epoch_sum = 0.0


def train(
    view_dirs: list[str],
    out_dir: str | Path,
    train_cfg: dict,
    seed: int,
    spp: int,
    realizations: int,
    threads: int = 1,
    max_steps: int | None = None,
    progress: bool = True,
    device: str = "cpu",
    init=None,
    extra_inputs=None,
) -> dict:
    """Train (or resume) into ``out_dir``; returns the run summary. ``max_steps`` stops
    early after that many steps in total (the run is then resumable, not finished).
    ``device``: ``cpu``, ``cuda`` or ``auto`` (:func:`training_device`). ``init``: a
    trained model folder to fine-tune (its weights, not the seed's, start the run).
    ``extra_inputs``: (spp, view folder) training pairs at other input sample counts
    (a design with the ``spp_level`` feature)."""
    torch.set_num_threads(max(1, threads))
    device = training_device(device)
    out_dir = Path(out_dir)
    view_dirs = [str(v) for v in view_dirs]
    cfg = run_config(train_cfg, seed, spp, realizations, view_dirs, init, extra_inputs)
    tcfg = cfg["training"]
    train_views, val_views, val_dirs = load_views(cfg, view_dirs, seed)
    setting = ms_ssim_settings(tcfg["crop"])
    log.info("MS-SSIM window %d, %d scales", setting[0], len(setting[1]))
    checkpoint = out_dir / "checkpoint.pt"
    run = start_or_resume(cfg, seed, device, checkpoint)

    stop = run.total if max_steps is None else min(run.total, max_steps)
    bar = tqdm(
        total=run.total, initial=run.step, desc="train SRd", unit="step", disable=not progress
    )
    run.model.train()
    while run.step < stop:
        loss = train_step(run, train_views, seed, device, setting)
        bar.update(1)
        bar.set_postfix(loss=f"{loss:.4f}")
        if run.step % tcfg["steps_per_epoch"] == 0:
            end_epoch(run, val_views, device, setting)
            save_torch(run.state_dict(), checkpoint)
    bar.close()
    save_torch(run.state_dict(), checkpoint)
    if run.step < run.total:
        log.info("stopped at step %d of %d (step budget); rerun to resume", run.step, run.total)
        return {
            "step": run.step,
            "total_steps": run.total,
            "finished": False,
            "history": run.history,
        }
    summary = {
        **cfg,
        "step": run.step,
        "total_steps": run.total,
        "finished": True,
        "validation_views": [Path(v).name for v in val_dirs],
    }
    save_model(out_dir, run.model.cpu(), summary)
    write_loss_curve(out_dir, run.history)
    return {**summary, "history": run.history}


def training_device(name: str) -> torch.device:
    """``cpu``; ``cuda`` (an error where torch sees no CUDA device); ``auto``: CUDA if any."""
    if name not in ("cpu", "cuda", "auto"):
        raise SpecdenoiseError(f"train.device must be cpu, cuda or auto, got {name!r}")
    if name == "cuda" and not torch.cuda.is_available():
        raise SpecdenoiseError(
            "train.device=cuda, but torch sees no CUDA device here (torch "
            f"{torch.__version__}, CUDA build: {torch.version.cuda or 'none'})"
        )
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(name)


def save_model(out_dir: Path, model: UNet, record: dict) -> None:
    """``model.pt`` (weights) and ``config.json`` (``record``: features, transform,
    architecture, …), the pair that :func:`load_trained` and export read."""
    save_torch({"model": model.state_dict()}, Path(out_dir) / "model.pt")
    write_json_atomic(Path(out_dir) / "config.json", record)


def write_loss_curve(out_dir: Path, history: list[dict]) -> None:

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = ["epoch", "step", "train_loss", "val_loss", "lr"]
    write_csv_atomic(out_dir / "loss.csv", history, columns)
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    epochs = [h["epoch"] for h in history]
    ax.plot(epochs, [h["train_loss"] for h in history], marker="o", label="train")
    ax.plot(epochs, [h["val_loss"] for h in history], marker="s", label="validation (train views)")
    ax.set_xlabel("epoch")
    ax.set_ylabel("training loss")
    ax.legend()
    fig.tight_layout()
    with atomic_path(out_dir / "loss.png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def load_trained(model_dir: str | Path) -> tuple[UNet, dict]:
    """The trained model (eval mode) and its config.json record."""
    model_dir = Path(model_dir)
    try:
        cfg = json.loads((model_dir / "config.json").read_text())
        state = torch.load(model_dir / "model.pt", weights_only=False, map_location="cpu")
    except (OSError, json.JSONDecodeError) as exc:
        raise SpecdenoiseError(f"{model_dir}: not a trained SRd model folder ({exc})") from None
    model = build_model(cfg["architecture"])
    model.load_state_dict(state["model"])
    return model.eval(), cfg


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train SRd on training views (resumes from OUT/checkpoint.pt)")
    p.add_argument(
        "--views", nargs="+", required=True, help="training view folders (render outputs)"
    )
    p.add_argument("--spp", type=int, required=True, help="input spp of the noisy renders")
    p.add_argument(
        "--realizations",
        type=int,
        required=True,
        help="noisy realizations per view (incl. the main one)",
    )
    p.add_argument(
        "--extra-inputs",
        nargs="*",
        type=extra_input,
        default=[],
        metavar="SPP:DIR",
        help="training pairs at other input sample counts: DIR's noisy_{SPP}spp.exr with "
        "its reference (a design with the spp_level feature)",
    )
    p.add_argument(
        "--config", default="{}", help="JSON of the config's train section (defaults filled in)"
    )
    p.add_argument("--seed", type=int, required=True, help="the config's root seed")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument(
        "--device", choices=("cpu", "cuda", "auto"), default="cpu", help="training device"
    )
    p.add_argument(
        "--max-steps",
        type=int,
        default=None,
        help="stop after this many steps in total (resumable)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--init", default=None, help="fine-tune: start from this trained model folder's weights"
    )
    p.add_argument("--out", required=True, help="model folder")
    p.set_defaults(func=run)


def extra_input(text: str) -> tuple[int, str]:
    """``SPP:DIR`` → (spp, folder), for argparse."""
    spp, sep, folder = text.partition(":")
    if not (sep and spp.isdigit() and int(spp) > 0 and folder):
        raise argparse.ArgumentTypeError(f"{text!r}: expected SPP:DIR, e.g. 1024:renders/v000")
    return int(spp), folder


def run(args: argparse.Namespace) -> None:
    cfg = json.loads(args.config)
    cfg = {k: v for k, v in cfg.items() if k in DEFAULTS or k in DESIGN_KEYS}
    train(
        args.views,
        args.out,
        cfg,
        args.seed,
        args.spp,
        args.realizations,
        threads=args.threads,
        max_steps=args.max_steps,
        progress=not args.no_progress,
        device=args.device,
        init=args.init,
        extra_inputs=args.extra_inputs,
    )
