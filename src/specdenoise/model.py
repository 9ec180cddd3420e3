"""SRd's network: the U-Net of Chaitanya et al. 2017 without its recurrent connections.

Heads:

* ``direct`` (the poster's): the decoder outputs the denoised color in the
  transformed space of :mod:`specdenoise.features`.
* ``kpcn`` (Bako et al. 2017): a k×k kernel per pixel, softmax-normalized, applied
  to the (transformed) noisy color.
* ``residual``: the output is the guide (OIDN's denoised color, input channels
  ``guide_offset … +3``) plus the decoder's correction. The last convolution starts
  at zero, so an untrained model *is* OIDN and training moves away from it only
  where the loss says so.
* ``gate``: the output is a per-pixel blend of the guide and its candidates (input
  channels ``offset … +3`` for each of ``candidate_offsets``: the chroma transfers).
  With one candidate, ``g + σ(w)·(c − g)``; with n, ``g + Σ_i p_i·(c_i − g)`` where
  ``p = softmax(0, w_1 … w_n)`` (the guide's logit is 0; for n = 1 it is the same
  blend). The decoder predicts n weights per pixel and cannot leave the convex hull
  of the estimates. Each candidate starts at a logit of −3 (σ(−3) ≈ 5 % for one).
  ``gate_channels`` 3 (one candidate only): one weight per color channel, so that the
  blend can take a channel of the candidate and keep the guide's of another.

Five encoder levels of the design's widths (the poster's 32, 43, 57, 76, 101: ≈ ×4/3 per
level; the gated design's 16, 24, 32, 48, 64), 3×3 convs with
LeakyReLU, 2×2 max-pool, nearest ×2 upsampling and skip concatenation. Four pools
need H and W divisible by 16: the forward pass pads (replicate) and crops back, so
any size works, 1×1 included. Built from tiny export-friendly helpers, as OIDN's
training code is: every op maps to one ONNX op at opset 17.

``space_to_depth`` f > 1 runs the whole U-Net at 1/f resolution: the input's f×f
blocks become channels (pixel-unshuffle) and the last convolution's f² outputs per
block become the block's pixels (pixel-shuffle). The heads still blend the
full-resolution guide and candidates, so only the blend weights come from the coarse
grid; the network costs ≈ 1/f² per pixel. ``full_resolution_convs`` 1 keeps one
convolution (not two) in the first encoder and the last decoder level, OIDN's
budget at full resolution.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from specdenoise.design import DOWNSAMPLING, ENCODER_CHANNELS
from specdenoise.errors import SpecdenoiseError

HEADS = ("direct", "kpcn", "residual", "gate")
GATE_INITIAL_LOGIT = -3.0


class Conv(nn.Sequential):
    """3×3 convolution (same padding) + LeakyReLU."""

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__(nn.Conv2d(in_channels, out_channels, 3, padding=1), nn.LeakyReLU(0.1))


def pool(x: torch.Tensor) -> torch.Tensor:
    return F.max_pool2d(x, 2, 2)


def upsample(x: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, scale_factor=2.0, mode="nearest")


def concat(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return torch.cat((a, b), dim=1)


def apply_kernels(color: torch.Tensor, weights: torch.Tensor, size: int) -> torch.Tensor:
    """Per-pixel filtering: out(p) = Σ_i weights_i(p) · color(p + offset_i) over a size×size window.

    Written as a sum of shifted slices (not unfold) so that it exports to plain ONNX ops.
    """
    r = size // 2
    h, w = color.shape[-2:]
    padded = F.pad(color, (r, r, r, r), mode="replicate")
    out = torch.zeros_like(color)
    for i in range(size * size):
        dy, dx = divmod(i, size)
        out = out + weights[:, i : i + 1] * padded[:, :, dy : dy + h, dx : dx + w]
    return out


class UNet(nn.Module):
    def __init__(
        self,
        in_channels: int,
        head: str = "direct",
        kernel_size: int = 5,
        guide_offset: int | None = None,
        widths: tuple[int, ...] = ENCODER_CHANNELS,
        candidate_offsets: tuple[int, ...] = (),
        space_to_depth: int = 1,
        full_resolution_convs: int = 2,
        gate_channels: int = 1,
    ):
        super().__init__()
        if head not in HEADS:
            raise SpecdenoiseError(f"unknown head {head!r}; known: {list(HEADS)}")
        if kernel_size < 1 or kernel_size % 2 == 0:
            raise SpecdenoiseError(f"kernel_size must be odd and positive, got {kernel_size}")
        if in_channels < 3:
            raise SpecdenoiseError(
                f"the first 3 input channels must be color, got {in_channels} channels"
            )
        if head in ("residual", "gate") and (
            guide_offset is None or guide_offset + 3 > in_channels
        ):
            raise SpecdenoiseError(
                f"the {head} head needs the guide's 3 channels in the input (guide_offset={guide_offset})"
            )
        candidate_offsets = tuple(int(c) for c in candidate_offsets)
        if head == "gate" and (
            not candidate_offsets or any(c < 0 or c + 3 > in_channels for c in candidate_offsets)
        ):
            raise SpecdenoiseError(
                f"the gate head needs its candidates' 3 channels each (candidate_offsets={list(candidate_offsets)})"
            )
        if int(space_to_depth) != space_to_depth or space_to_depth < 1:
            raise SpecdenoiseError(
                f"space_to_depth must be a positive integer, got {space_to_depth}"
            )
        if gate_channels not in (1, 3) or (gate_channels == 3 and len(candidate_offsets) != 1):
            raise SpecdenoiseError(
                f"gate_channels must be 1, or 3 with one candidate, got {gate_channels}"
            )
        if full_resolution_convs not in (1, 2):
            raise SpecdenoiseError(
                f"full_resolution_convs must be 1 or 2, got {full_resolution_convs}"
            )
        if len(widths) != len(ENCODER_CHANNELS):
            raise SpecdenoiseError(f"widths must list {len(ENCODER_CHANNELS)} levels, got {widths}")
        self.head, self.kernel_size, self.guide_offset = head, kernel_size, guide_offset
        self.candidate_offsets = candidate_offsets
        self.space_to_depth = f = int(space_to_depth)
        c0, c1, c2, c3, c4 = widths
        # The first level's convolutions cost about half of the network per pixel.
        lean = full_resolution_convs == 1
        self.enc0 = nn.Sequential(Conv(in_channels * f * f, c0), *([] if lean else [Conv(c0, c0)]))
        self.enc1 = nn.Sequential(Conv(c0, c1), Conv(c1, c1))
        self.enc2 = nn.Sequential(Conv(c1, c2), Conv(c2, c2))
        self.enc3 = nn.Sequential(Conv(c2, c3), Conv(c3, c3))
        self.bottleneck = nn.Sequential(Conv(c3, c4), Conv(c4, c4))
        self.dec3 = nn.Sequential(Conv(c4 + c3, c3), Conv(c3, c3))
        self.dec2 = nn.Sequential(Conv(c3 + c2, c2), Conv(c2, c2))
        self.dec1 = nn.Sequential(Conv(c2 + c1, c1), Conv(c1, c1))
        self.dec0 = nn.Sequential(Conv(c1 + c0, c0), *([] if lean else [Conv(c0, c0)]))
        gate_logits = len(candidate_offsets) * gate_channels
        out_channels = {"kpcn": kernel_size * kernel_size, "gate": gate_logits}.get(head, 3)
        self.output = nn.Conv2d(c0, out_channels * f * f, 3, padding=1)
        if head in ("residual", "gate"):
            nn.init.zeros_(self.output.weight)
            nn.init.zeros_(self.output.bias)
        if head == "gate":
            nn.init.constant_(self.output.bias, GATE_INITIAL_LOGIT)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        # Pad up to a multiple of 16·f (replicate works even for a 1×1 image), crop at the end.
        f = self.space_to_depth
        multiple = DOWNSAMPLING * f
        x = F.pad(x, (0, (-w) % multiple, 0, (-h) % multiple), mode="replicate")
        s0 = self.enc0(F.pixel_unshuffle(x, f) if f > 1 else x)
        s1 = self.enc1(pool(s0))
        s2 = self.enc2(pool(s1))
        s3 = self.enc3(pool(s2))
        y = self.bottleneck(pool(s3))
        y = self.dec3(concat(upsample(y), s3))
        y = self.dec2(concat(upsample(y), s2))
        y = self.dec1(concat(upsample(y), s1))
        y = self.dec0(concat(upsample(y), s0))
        y = self.output(y)
        if f > 1:
            y = F.pixel_shuffle(y, f)
        if self.head == "kpcn":
            y = apply_kernels(x[:, :3], torch.softmax(y, dim=1), self.kernel_size)
        elif self.head == "residual":
            y = x[:, self.guide_offset : self.guide_offset + 3] + y
        elif self.head == "gate":
            guide = x[:, self.guide_offset : self.guide_offset + 3]
            candidates = [x[:, c : c + 3] for c in self.candidate_offsets]
            if len(candidates) == 1:
                y = guide + torch.sigmoid(y) * (candidates[0] - guide)
            else:
                p = torch.softmax(concat(torch.zeros_like(y[:, :1]), y), dim=1)
                blend = guide
                for i, candidate in enumerate(candidates, start=1):
                    blend = blend + p[:, i : i + 1] * (candidate - guide)
                y = blend
        return y[:, :, :h, :w]


def build_model(architecture: dict) -> UNet:
    """The model described by a model folder's ``architecture`` record."""
    return UNet(
        architecture["in_channels"],
        architecture["head"],
        architecture["kernel_size"],
        architecture.get("guide_offset"),
        tuple(architecture.get("widths", ENCODER_CHANNELS)),
        candidate_offsets(architecture),
        architecture.get("space_to_depth", 1),
        architecture.get("full_resolution_convs", 2),
        architecture.get("gate_channels", 1),
    )


def candidate_offsets(architecture: dict) -> tuple[int, ...]:
    """The gate's candidate channels (models of one candidate record ``candidate_offset``)."""
    if "candidate_offsets" in architecture:
        return tuple(architecture["candidate_offsets"])
    single = architecture.get("candidate_offset")
    return () if single is None else (single,)
