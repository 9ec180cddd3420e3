"""SRd designs: what the network sees, how it predicts, what it is trained for.

Torch-free, so that the workflow can ask a design which inputs it needs (the OIDN
guide, the aux render) while it builds the DAG.
"""

from __future__ import annotations

from specdenoise.errors import SpecdenoiseError
from specdenoise.features import (
    CANDIDATE_FEATURES,
    DEFAULT_TRANSFORM,
    GATED_FEATURES,
    GATED_LUMA_FEATURES,
    GATED_NARROW_FEATURES,
    GATED_SPP_FEATURES,
    GATED_WIDE_FEATURES,
    GUIDED_FEATURES,
    POSTER_FEATURES,
    check_features,
    has_chroma_transfer,
    source_features,
)

# The poster's U-Net encoder widths (Chaitanya et al. 2017: ≈ ×4/3 per level) and what
# its four 2×2 pools need the image size to divide by (specdenoise.model pads to it;
# inference tiles align to it). A design may choose other widths, never other levels.
ENCODER_CHANNELS = (32, 43, 57, 76, 101)
DOWNSAMPLING = 2 ** (len(ENCODER_CHANNELS) - 1)
# Inference tiles (pixels): a tile and its overlap with its neighbours (specdenoise.infer);
# here, torch- and onnxruntime-free, so that the CLI can show them without importing either.
DEFAULT_TILE = 512
DEFAULT_OVERLAP = 32

# A design fixes what the network sees, how it predicts and what it is trained for;
# the config's keys of the same names (``DESIGN_KEYS``) override single parts.
DESIGNS = {
    # The published design: noisy color + aux, full RGB out, 0.8·(1 − MS-SSIM) + 0.2·L1.
    "poster": {
        "features": list(POSTER_FEATURES),
        "head": "direct",
        "loss": {"ms_ssim": 0.8, "l1": 0.2, "chroma_l1": 0.0},
        "lr": 1e-3,
        "widths": list(ENCODER_CHANNELS),
        "space_to_depth": 1,
        "full_resolution_convs": 2,
        "gate_channels": 1,
    },
    # OIDN's output as an extra input, an unbounded correction to it as output, and the
    # loss on the chroma that Final keeps. It learned per-scene color shifts that hurt
    # unseen scenes (docs/decisions.md).
    "guided": {
        "features": list(GUIDED_FEATURES),
        "head": "residual",
        "loss": {"ms_ssim": 0.8, "l1": 0.2, "chroma_l1": 1.0},
        # At 1e-3 it diverged at the one-cycle peak, with or without clipping.
        "lr": 3e-4,
        "widths": list(ENCODER_CHANNELS),
        "space_to_depth": 1,
        "full_resolution_convs": 2,
        "gate_channels": 1,
    },
    # Chosen on validation views and unseen rooms (docs/decisions.md): a per-pixel choice
    # between OIDN's output and the edge-aware chroma transfer of the noisy render
    # (specdenoise.chroma_transfer), bounded by the two estimates.
    "gated": {
        "features": list(GATED_FEATURES),
        "head": "gate",
        "loss": {"ms_ssim": 0.8, "l1": 0.2, "chroma_l1": 4.0},
        "lr": 3e-4,
        "widths": [16, 24, 32, 48, 64],
        "space_to_depth": 1,
        "full_resolution_convs": 2,
        "gate_channels": 1,
    },
}
# The gated design with a second candidate: the transfer over a window twice as wide, at
# half resolution (specdenoise.chroma_transfer.WideChromaTransfer). Measured, not the
# default: it lost on 9 of 12 unseen rooms (docs/decisions.md).
DESIGNS["gated_wide"] = {**DESIGNS["gated"], "features": list(GATED_WIDE_FEATURES)}
# The gated design with a second candidate: the transfer whose windows OIDN's luminance
# stops, not its color (specdenoise.chroma_transfer, range_guide "luminance"). Measured,
# not the default: its oracle gains, the trained gate lost on validation views and unseen
# rooms (docs/decisions.md).
DESIGNS["gated_luma"] = {**DESIGNS["gated"], "features": list(GATED_LUMA_FEATURES)}
# The gated design with a second candidate: the transfer at the narrow σ of the models
# before train.transfer_sigmas (features.NARROW_TRANSFER_SIGMAS), for the chroma detail
# that the default's wide window averages away. Measured, not the default: small losses on
# validation views and unseen glass rooms, no gain (docs/decisions.md).
DESIGNS["gated_narrow"] = {**DESIGNS["gated"], "features": list(GATED_NARROW_FEATURES)}
# The gated design with its U-Net at half resolution (specdenoise.model, space_to_depth):
# the blend weights come per 2×2 block, the network costs ≈ ¼ per pixel.
DESIGNS["gated_half"] = {**DESIGNS["gated"], "space_to_depth": 2}
# The gated design told the input's sample count (features, spp_level), trained on pairs at
# other sample counts too (specdenoise.train's extra inputs; the workflow's scene key
# extra_input_spp). SPP_RANGE: the sample counts such pairs may have (levels −0.5 … 1); a
# model clamps to the counts it trained on (its transform's spp_range).
DESIGNS["gated_spp"] = {**DESIGNS["gated"], "features": list(GATED_SPP_FEATURES)}
SPP_RANGE = (16, 1024)
# The schema's defaults (workflow/schemas/config.schema.yaml, section ``train``);
# tests/unit/test_train.py checks that the two agree.
DEFAULTS = {
    "design": "gated",
    "kernel_size": 5,
    "epochs": 10,
    "steps_per_epoch": 110,
    "batch_size": 16,
    "crop": 64,
    "grad_clip": 1.0,
    "val_views": 1,
    "exposure": 1.0,
    "autoexposure": True,
    "transfer_albedo": DEFAULT_TRANSFORM["transfer_albedo"],
    # Wider than the transfer's own defaults (5 px, 0.5, 0.3), which the models before this
    # key used (docs/decisions.md, "The chroma transfer's σ, re-chosen after the
    # demodulation"); the albedo/normal σ narrowed to 0.45 for the typical unseen room
    # ("The transfer's albedo/normal σ 0.45 instead of 0.7").
    "transfer_sigmas": {"sigma_spatial": 12.0, "sigma_range": 0.7, "sigma_aux": 0.45},
    "transfer_radius": 7,
    "oidn_quality": "high",
    "replicate": 0,
}
TRAINING_KEYS = (
    "epochs",
    "steps_per_epoch",
    "batch_size",
    "crop",
    "lr",
    "grad_clip",
    "val_views",
    "loss",
    "replicate",
)
# The chroma transfer's config keys: they matter only to designs with a transfer feature,
# so the workflow leaves them out of the poster's training parameters (changing one must
# not retrain the poster).
TRANSFER_KEYS = ("transfer_albedo", "transfer_sigmas", "transfer_radius")
# The config keys a design sets; the config may override each.
DESIGN_KEYS = (
    "features",
    "head",
    "loss",
    "lr",
    "widths",
    "space_to_depth",
    "full_resolution_convs",
    "gate_channels",
)


def resolve_design(train_cfg: dict) -> dict:
    """The ``train`` config with defaults, the design's parts and the config's overrides."""
    cfg = {**DEFAULTS, **train_cfg}
    if cfg["design"] not in DESIGNS:
        raise SpecdenoiseError(f"unknown train.design {cfg['design']!r}; known: {list(DESIGNS)}")
    design = DESIGNS[cfg["design"]]
    cfg = {**design, **cfg, "loss": {**design["loss"], **cfg.get("loss", {})}}
    check_features(cfg["features"])
    widths = cfg["widths"]
    if len(widths) != len(ENCODER_CHANNELS) or any(int(w) != w or w < 1 for w in widths):
        raise SpecdenoiseError(
            f"train.widths must be {len(ENCODER_CHANNELS)} positive integers, got {widths}"
        )
    if cfg["head"] in ("residual", "gate") and "oidn" not in cfg["features"]:
        raise SpecdenoiseError(f"train.head {cfg['head']!r} needs the 'oidn' feature (its guide)")
    if cfg["head"] == "gate" and not set(CANDIDATE_FEATURES) & set(cfg["features"]):
        raise SpecdenoiseError(
            f"train.head 'gate' needs a candidate feature, one of {list(CANDIDATE_FEATURES)}"
        )
    return cfg


def needs_oidn_guide(train_cfg: dict) -> bool:
    return "oidn" in source_features(resolve_design(train_cfg)["features"])


def has_transfer(train_cfg: dict) -> bool:
    """Whether the design has a chroma transfer."""
    return has_chroma_transfer(resolve_design(train_cfg)["features"])


def told_spp(train_cfg: dict) -> bool:
    """Whether the design is told the input's sample count (the spp_level feature)."""
    return "spp_level" in resolve_design(train_cfg)["features"]


def aux_features(train_cfg: dict) -> list[str]:
    """The features read from the aux render."""
    features = source_features(resolve_design(train_cfg)["features"])
    return [f for f in features if f not in ("color", "oidn")]
