"""SRd's U-Net: any image size, both heads, the kernel filter."""

import pytest
import torch

from specdenoise.errors import SpecdenoiseError
from specdenoise.model import UNet, apply_kernels


@pytest.mark.parametrize("head", ["direct", "kpcn"])
@pytest.mark.parametrize("size", [(1, 1), (17, 33), (16, 16), (5, 40)])
@pytest.mark.parametrize("space_to_depth", [1, 2])
def test_output_has_input_size(head, size, space_to_depth):
    torch.manual_seed(0)
    model = UNet(10, head, space_to_depth=space_to_depth).eval()
    with torch.no_grad():
        y = model(torch.rand(2, 10, *size))
    assert y.shape == (2, 3, *size)
    assert torch.isfinite(y).all()


def test_parameter_count_matches_the_architecture():
    # 32/43/57/76/101 channels, two 3×3 convs per level: ≈ 0.7 M parameters.
    n = sum(p.numel() for p in UNet(10).parameters())
    assert 650_000 < n < 750_000


def test_padding_does_not_leak_between_batch_items():
    torch.manual_seed(0)
    model = UNet(4).eval()
    a, b = torch.rand(1, 4, 9, 13), torch.rand(1, 4, 9, 13)
    with torch.no_grad():
        both = model(torch.cat([a, b]))
        alone = model(a)
    torch.testing.assert_close(both[:1], alone, rtol=1e-5, atol=1e-6)


def test_one_hot_kernels_shift_or_keep_the_image():
    color = torch.rand(1, 3, 6, 7)
    centre = torch.zeros(1, 9, 6, 7)
    centre[:, 4] = 1.0
    torch.testing.assert_close(apply_kernels(color, centre, 3), color)
    right = torch.zeros(1, 9, 6, 7)
    right[:, 5] = 1.0  # offset (0, +1): each pixel takes its right neighbour
    out = apply_kernels(color, right, 3)
    torch.testing.assert_close(out[..., :-1], color[..., 1:])


def test_kpcn_output_is_a_convex_combination_of_noisy_color():
    torch.manual_seed(1)
    model = UNet(10, "kpcn", kernel_size=5).eval()
    x = torch.rand(1, 10, 20, 20)
    with torch.no_grad():
        y = model(x)
    assert y.min() >= x[:, :3].min() - 1e-6 and y.max() <= x[:, :3].max() + 1e-6
    flat = torch.rand(1, 10, 20, 20)
    flat[:, :3] = 0.7
    with torch.no_grad():
        torch.testing.assert_close(model(flat), torch.full((1, 3, 20, 20), 0.7))


def test_bad_architecture_is_refused():
    with pytest.raises(SpecdenoiseError):
        UNet(10, "recurrent")
    with pytest.raises(SpecdenoiseError):
        UNet(10, "kpcn", kernel_size=4)
    with pytest.raises(SpecdenoiseError):
        UNet(2)
    with pytest.raises(SpecdenoiseError):
        UNet(10, space_to_depth=0)


def test_a_gate_over_two_candidates_stays_in_their_convex_hull():
    model = UNet(12, "gate", guide_offset=3, candidate_offsets=(6, 9), widths=(8, 8, 8, 8, 8))
    x = torch.rand(2, 12, 20, 28)
    with torch.no_grad():
        # untrained: each candidate at the initial logit, the guide at 0
        p = torch.softmax(torch.tensor([0.0, -3.0, -3.0]), 0)
        start = p[0] * x[:, 3:6] + p[1] * x[:, 6:9] + p[2] * x[:, 9:12]
        torch.testing.assert_close(model(x), start)
        torch.nn.init.normal_(model.output.weight, std=3.0)  # any logits
        y = model(x)
    lo = torch.minimum(torch.minimum(x[:, 3:6], x[:, 6:9]), x[:, 9:12])
    hi = torch.maximum(torch.maximum(x[:, 3:6], x[:, 6:9]), x[:, 9:12])
    assert (y >= lo - 1e-6).all() and (y <= hi + 1e-6).all()
    assert not torch.allclose(y, start)
    with pytest.raises(SpecdenoiseError):
        UNet(12, "gate", guide_offset=3, candidate_offsets=(6, 10))  # beyond the input


def blend_of_random_logits(model, x):
    """An untrained one-candidate gate (guide in channels 3…5, candidate in 6…8) starts
    at σ(−3) of the way to the candidate; given random logits, its blend weights per
    pixel and channel, each within [0, 1]."""
    with torch.no_grad():
        start = x[:, 3:6] + torch.sigmoid(torch.tensor(-3.0)) * (x[:, 6:9] - x[:, 3:6])
        torch.testing.assert_close(model(x), start)
        torch.nn.init.normal_(model.output.weight, std=3.0)
        y = model(x)
    t = (y - x[:, 3:6]) / (x[:, 6:9] - x[:, 3:6])
    assert (t > -1e-4).all() and (t < 1 + 1e-4).all()
    return t


def test_a_gate_per_channel_weighs_each_color_channel_on_its_own():
    kwargs = {"guide_offset": 3, "candidate_offsets": (6,), "widths": (8, 8, 8, 8, 8)}
    model = UNet(9, "gate", gate_channels=3, **kwargs)
    assert model.output.out_channels == 3
    t = blend_of_random_logits(model, torch.rand(1, 9, 20, 28))
    # one weight per channel: a pixel's R, G, B are blended by different amounts
    assert (t.max(dim=1).values - t.min(dim=1).values).max() > 1e-2
    for bad in ({"gate_channels": 2}, {"gate_channels": 3, "candidate_offsets": (6, 3)}):
        with pytest.raises(SpecdenoiseError, match="gate_channels"):
            UNet(9, "gate", **{**kwargs, **bad})


def test_a_half_resolution_gate_weighs_each_pixel_and_costs_a_quarter():
    torch.manual_seed(0)
    kwargs = {"guide_offset": 3, "candidate_offsets": (6,), "widths": (16, 24, 32, 48, 64)}
    full, half = UNet(9, "gate", **kwargs), UNet(9, "gate", space_to_depth=2, **kwargs)
    t = blend_of_random_logits(half, torch.rand(1, 9, 18, 30))  # not a multiple of 32
    # pixel-shuffle: the four pixels of a 2×2 block get weights of their own
    block = t[0, 0, :2, :2]
    assert block.max() - block.min() > 1e-3

    # the convolutions after the first see a quarter of the pixels
    assert macs(half, 9, 64) < 0.4 * macs(full, 9, 64)


def macs(model, channels: int, size: int, full_resolution_only: bool = False) -> int:
    """Multiply-adds of the model's convolutions on one size×size input (of those at the
    input's resolution only, if asked)."""
    total = 0

    def hook(module, inputs, output):
        nonlocal total
        if not full_resolution_only or output.shape[-1] == size:
            total += output.numel() * module.in_channels * module.kernel_size[0] ** 2

    handles = [
        m.register_forward_hook(hook) for m in model.modules() if isinstance(m, torch.nn.Conv2d)
    ]
    with torch.no_grad():
        model(torch.rand(1, channels, size, size))
    for h in handles:
        h.remove()
    return total


@pytest.mark.parametrize("size", [(1, 1), (18, 30)])
def test_a_lean_full_resolution_keeps_the_gate_and_one_conv_per_end(size):
    kwargs = {"guide_offset": 3, "candidate_offsets": (6,), "widths": (16, 16, 24, 32, 48)}
    full, lean = UNet(9, "gate", **kwargs), UNet(9, "gate", full_resolution_convs=1, **kwargs)
    assert len(full.enc0) == len(full.dec0) == 2 and len(lean.enc0) == len(lean.dec0) == 1
    x = torch.rand(1, 9, *size)
    with torch.no_grad():
        start = x[:, 3:6] + torch.sigmoid(torch.tensor(-3.0)) * (x[:, 6:9] - x[:, 3:6])
        torch.testing.assert_close(lean(x), start)
    # enc0's and dec0's second 16→16 convolutions: 2·9·16·16 multiply-adds per pixel
    saved = macs(full, 9, 64, True) - macs(lean, 9, 64, True)
    assert saved == 2 * 9 * 16 * 16 * 64 * 64
    with pytest.raises(SpecdenoiseError):
        UNet(9, "gate", full_resolution_convs=3, **kwargs)
