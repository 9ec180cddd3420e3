"""The edge-aware chroma transfer: OIDN's luminance, the noisy image's local chromaticity."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from specdenoise.chroma_transfer import (
    ALBEDO_MODES,
    DEMODULATION_FLOOR,
    LUMA_WEIGHTS,
    MIN_DEMODULATION_ALBEDO,
    RANGE_GUIDES,
    capped_light,
    chroma_transfer,
    luma_of,
)
from specdenoise.color import rgb_to_yuv


def flat_scene(h=24, w=32, seed=0):
    """Left half orange, right half blue (albedo edge at w/2); noisy = truth × exponential noise
    per channel (hue noise), OIDN = truth with a gray cast (desaturated chroma)."""
    rng = np.random.default_rng(seed)
    truth = np.zeros((h, w, 3), np.float32)
    truth[:, : w // 2] = (0.8, 0.4, 0.1)
    truth[:, w // 2 :] = (0.1, 0.3, 0.9)
    noisy = (truth * rng.exponential(1.0, truth.shape)).astype(np.float32)
    luma = truth @ LUMA_WEIGHTS
    oidn = (0.5 * truth + 0.5 * luma[..., None]).astype(np.float32)
    albedo = truth.copy()
    normal = np.dstack([np.zeros((h, w)), np.zeros((h, w)), np.ones((h, w))]).astype(np.float32)
    return truth, noisy, oidn, albedo, normal


def chroma_error(image, truth):
    return float(np.mean((rgb_to_yuv(image)[..., 1:] - rgb_to_yuv(truth)[..., 1:]) ** 2))


def test_luminance_is_oidns_and_chroma_is_recovered_from_the_noisy_render():
    truth, noisy, oidn, albedo, normal = flat_scene()
    out = chroma_transfer(noisy, oidn, albedo, normal)
    np.testing.assert_allclose(out @ LUMA_WEIGHTS, oidn @ LUMA_WEIGHTS, rtol=1e-5)
    # Far better chroma than OIDN's (desaturated) and than the noisy pixels'.
    assert chroma_error(out, truth) < 0.15 * chroma_error(oidn, truth)
    assert chroma_error(out, truth) < 0.05 * chroma_error(noisy, truth)


def test_no_chroma_bleeds_across_an_albedo_edge():
    truth, noisy, oidn, albedo, normal = flat_scene()
    out = chroma_transfer(noisy, oidn, albedo, normal)
    w = truth.shape[1]
    # The columns next to the edge keep their side's hue (blue > red on the right).
    assert (out[:, w // 2 - 1, 0] > out[:, w // 2 - 1, 2]).all()
    assert (out[:, w // 2, 2] > out[:, w // 2, 0]).all()


def test_demodulation_keeps_a_textures_colors_apart():
    """A checker of two albedos close enough that the range weights mix them (a texture),
    under one light: the plain ratio blends the two colors, the demodulated one averages
    the light alone and gives each pixel its own albedo's chroma."""
    h, w = 24, 32
    rng = np.random.default_rng(5)
    checker = (np.add.outer(np.arange(h) // 2, np.arange(w) // 2) % 2).astype(bool)
    albedo = np.where(checker[..., None], (0.60, 0.45, 0.35), (0.45, 0.50, 0.60)).astype(np.float32)
    light = np.float32([1.6, 1.2, 0.8])  # a warm light: the surfaces' rgb = albedo · light
    truth = albedo * light
    noisy = (truth * rng.exponential(1.0, truth.shape)).astype(np.float32)
    luma = truth @ LUMA_WEIGHTS
    oidn = (0.5 * truth + 0.5 * luma[..., None]).astype(np.float32)
    normal = np.zeros((h, w, 3), np.float32)
    normal[..., 2] = 1
    plain = chroma_transfer(noisy, oidn, albedo, normal, albedo_mode="ignore")
    demodulated = chroma_transfer(noisy, oidn, albedo, normal)  # the default
    np.testing.assert_allclose(demodulated @ LUMA_WEIGHTS, oidn @ LUMA_WEIGHTS, rtol=1e-5)
    assert chroma_error(demodulated, truth) < 0.4 * chroma_error(plain, truth)
    # Noise-free, it is exact: the window's light is the light.
    exact = chroma_transfer(truth, truth, albedo, normal, albedo_mode="demodulate")
    np.testing.assert_allclose(exact, truth, rtol=2e-5)
    with pytest.raises(ValueError, match="albedo_mode"):
        chroma_transfer(noisy, oidn, albedo, normal, albedo_mode="divide")


def test_the_luminance_guide_lets_windows_cross_oidns_chroma_noise_but_not_its_light_edges():
    """Behind dispersive glass OIDN's output keeps chroma noise: a color guide splits
    the windows at it (few samples each, a noisy ratio), a luminance guide does not."""
    h, w = 24, 32
    rng = np.random.default_rng(3)
    truth = np.full((h, w, 3), 0.5, np.float32)
    truth[:, w // 2 :] = (2.4, 1.8, 0.3)  # brighter and orange: an edge of luminance
    noisy = (truth * rng.exponential(1.0, truth.shape)).astype(np.float32)
    # OIDN: the right luminance, per-pixel chroma noise (log-normal, σ 0.5 per channel).
    tint = np.exp(0.5 * rng.standard_normal(truth.shape)).astype(np.float32)
    oidn = truth * tint * ((truth @ LUMA_WEIGHTS) / ((truth * tint) @ LUMA_WEIGHTS))[..., None]
    albedo = np.full((h, w, 3), 0.5, np.float32)
    normal = np.zeros((h, w, 3), np.float32)
    normal[..., 2] = 1
    by_color = chroma_transfer(noisy, oidn, albedo, normal)
    by_luma = chroma_transfer(noisy, oidn, albedo, normal, range_guide="luminance")
    np.testing.assert_allclose(by_luma @ LUMA_WEIGHTS, oidn @ LUMA_WEIGHTS, rtol=1e-5)
    gray = slice(0, w // 2)
    assert chroma_error(by_luma[:, gray], truth[:, gray]) < 0.5 * chroma_error(
        by_color[:, gray], truth[:, gray]
    )
    # The luminance edge still stops the windows: no orange on the gray side's last column.
    edge = by_luma[:, w // 2 - 1]
    assert (np.abs(edge[:, 0] / edge[:, 2] - 1) < 0.3).all()
    with pytest.raises(ValueError, match="range_guide"):
        chroma_transfer(noisy, oidn, albedo, normal, range_guide="albedo")


@settings(max_examples=20, deadline=None)
@given(
    k=st.floats(1e-3, 1e3),
    range_guide=st.sampled_from(RANGE_GUIDES),
    albedo_mode=st.sampled_from(ALBEDO_MODES),
)
def test_scale_equivariant(k, range_guide, albedo_mode):
    _, noisy, oidn, albedo, normal = flat_scene(12, 12, seed=1)
    settings = {"range_guide": range_guide, "albedo_mode": albedo_mode}
    out = chroma_transfer(noisy, oidn, albedo, normal, **settings)
    scaled = chroma_transfer(
        np.float32(k) * noisy, np.float32(k) * oidn, albedo, normal, **settings
    )
    np.testing.assert_allclose(scaled, np.float32(k) * out, rtol=1e-4, atol=1e-30)


def reference_transfer(
    noisy,
    oidn,
    albedo,
    normal,
    negatives,
    albedo_mode="ignore",
    radius=7,
    sigma_s=5.0,
    sigma_r=0.5,
    sigma_a=0.3,
):
    """The transfer's definition, pixel by pixel, in float64 with libm's exp."""
    h, w = noisy.shape[:2]
    color = noisy.astype(np.float64)
    if negatives == "clamp":
        color = np.maximum(color, 0.0)
    guide = np.maximum(oidn, 0.0).astype(np.float64)
    log = np.log(guide + 1e-3 * guide.mean())
    aux = np.concatenate([albedo, normal], axis=-1).astype(np.float64)
    luma, guide_luma = color @ LUMA_WEIGHTS, guide @ LUMA_WEIGHTS
    positive = np.maximum(albedo.astype(np.float64), 0.0)
    floored = np.maximum(positive, DEMODULATION_FLOOR * positive.max(-1, keepdims=True))
    out = guide.copy()
    for y, x in itertools.product(range(h), range(w)):
        ys = slice(max(0, y - radius), min(h, y + radius + 1))
        xs = slice(max(0, x - radius), min(w, x + radius + 1))
        yy, xx = np.mgrid[ys, xs]
        exponent = ((yy - y) ** 2 + (xx - x) ** 2) / (2 * sigma_s**2)
        exponent = exponent + np.sum((log[ys, xs] - log[y, x]) ** 2, -1) / (2 * sigma_r**2)
        exponent = exponent + np.sum((aux[ys, xs] - aux[y, x]) ** 2, -1) / (2 * sigma_a**2)
        weight = np.exp(-exponent)
        denominator = np.sum(weight * luma[ys, xs])
        if denominator <= 0.25 * np.sum(weight * np.abs(luma[ys, xs])):
            continue
        numerator = np.sum(weight[..., None] * color[ys, xs], (0, 1))
        out[y, x] = numerator / denominator * guide_luma[y, x]
        if albedo_mode == "demodulate" and positive[y, x] @ LUMA_WEIGHTS > MIN_DEMODULATION_ALBEDO:
            # The light on the window's surfaces, Σw·rgb / Σw·albedo, on this albedo.
            light = numerator / np.sum(weight[..., None] * floored[ys, xs], (0, 1))
            m = floored[y, x] * light
            if m @ LUMA_WEIGHTS > 0:
                out[y, x] = m / (m @ LUMA_WEIGHTS) * guide_luma[y, x]
    return out


@pytest.mark.parametrize(
    ("negatives", "albedo_mode"), [("keep", "ignore"), ("clamp", "ignore"), ("keep", "demodulate")]
)
def test_the_kernel_computes_the_definition(negatives, albedo_mode):
    """The compiled kernel (its own exp, float32 sums) against the definition in float64:
    an albedo edge, negative noisy channels, black pixels, a border on every side,
    range exponents from 0 to beyond the kernel's clamp at 87, and windows whose
    negative samples cancel most of their light (they keep OIDN's color)."""
    _, noisy, oidn, albedo, normal = flat_scene(19, 23, seed=4)
    noisy[::5, ::3] *= -0.5
    noisy[7:9, 4:6] = 0.0
    noisy[12:, 18:] *= -0.8  # a corner of mostly negative light
    oidn[2, 2] = 0.0  # log guide far below its neighbours: exponents clamp
    albedo[3:6, 10:13] = 0.0  # a delta surface: no albedo to demodulate by
    albedo[14:17, 2:5, 1] = 0.0  # an albedo without green: demodulated by the floor
    albedo[9, 9] = (0.01, 0.01, 0.01)  # darker than demodulation's threshold
    albedo[10, 15] = (-0.2, 0.5, 0.5)  # a noisy AOV's negative channel counts 0
    expected = reference_transfer(noisy, oidn, albedo, normal, negatives, albedo_mode)
    out = chroma_transfer(
        noisy, oidn, albedo, normal, threads=2, negatives=negatives, albedo_mode=albedo_mode
    )
    np.testing.assert_allclose(out, expected, rtol=2e-5, atol=1e-6 * float(expected.max()))


def test_black_windows_keep_oidns_color_and_tiny_images_work():
    black = np.zeros((5, 3, 3), np.float32)
    oidn = np.full((5, 3, 3), 0.2, np.float32)
    aux = np.zeros((5, 3, 3), np.float32)
    np.testing.assert_array_equal(chroma_transfer(black, oidn, aux, aux), oidn)
    one = chroma_transfer(np.ones((1, 1, 3), np.float32), oidn[:1, :1], aux[:1, :1], aux[:1, :1])
    assert one.shape == (1, 1, 3) and np.isfinite(one).all()


@pytest.mark.parametrize("cap", [None, 2.0])
@pytest.mark.parametrize("albedo_mode", ALBEDO_MODES)
@pytest.mark.parametrize("min_thread_rows", [1, 4, 32])
def test_blocks_of_rows_in_threads_give_the_same_bits(
    monkeypatch, min_thread_rows, albedo_mode, cap
):
    """The symmetric kernel splits rows into blocks, one per thread, each pair of
    pixels weighed by the block that holds one of them, and the planes it reads are made
    in blocks of rows on the same threads: blocks as small as one row (fewer than the
    window's radius) still give every pixel the same sums, also where only some blocks
    hold pixels above the light cap."""
    from specdenoise import chroma_transfer as module

    monkeypatch.setattr(module, "MIN_THREAD_ROWS", min_thread_rows)
    _, noisy, oidn, albedo, normal = flat_scene(71, 17, seed=2)
    noisy[::7, ::5] *= -0.5
    noisy[40:44, 3] *= 50.0  # above the cap, in a few rows only
    albedo[::3, ::4] *= 0.5  # a texture: demodulation's albedo sums vary
    settings = {"albedo_mode": albedo_mode, "cap": cap}
    one = chroma_transfer(noisy, oidn, albedo, normal, **settings)
    for threads in (2, 3, 40):
        np.testing.assert_array_equal(
            chroma_transfer(noisy, oidn, albedo, normal, threads=threads, **settings), one
        )


@pytest.mark.parametrize("albedo_mode", ALBEDO_MODES)
def test_the_kernels_copies_compute_alike(monkeypatch, albedo_mode):
    """Each CPU runs the widest copy it has: the AVX-512 copy (16 lanes) gives the AVX2 +
    FMA copy's bits, and the plain copy (CPUs without AVX2 + FMA) the same sums rounded
    without fused multiply-adds."""
    from specdenoise import _transfer
    from specdenoise import chroma_transfer as module

    _, noisy, oidn, albedo, normal = flat_scene(37, 45, seed=5)
    noisy[::7, ::5] *= -0.5
    albedo[::3, ::4] *= 0.5
    copies = {}
    for isa in (2, 1, 0):
        monkeypatch.setattr(module, "KERNEL_ISA", isa)
        copies[_transfer.isa(isa)] = chroma_transfer(
            noisy, oidn, albedo, normal, threads=2, albedo_mode=albedo_mode
        )
    assert "plain" in copies
    if "avx512" in copies and "avx2" in copies:
        np.testing.assert_array_equal(copies["avx512"], copies["avx2"])
    vector = copies.get("avx2", copies.get("avx512"))
    if vector is None:
        pytest.skip("this CPU has neither AVX2 + FMA nor AVX-512: one copy only")
    np.testing.assert_allclose(copies["plain"], vector, rtol=1e-5, atol=1e-7)


def test_the_compiled_kernel_refuses_buffers_smaller_than_its_sizes_say():
    """_transfer.c reads and writes raw memory: it checks every buffer's length first."""
    from specdenoise import _transfer

    radius, width, rows = 1, 4, 2
    stride = width + 2 * radius + _transfer.MAX_LANES - 1
    plane = (rows + 2) * stride
    guides, values = np.zeros(9 * plane, np.float32), np.zeros(5 * plane, np.float32)
    spatial, image = np.zeros(9, np.float32), np.zeros(rows * width * 3, np.float32)
    luma = np.zeros(rows * width, np.float32)
    args = [guides, values, spatial, image, luma, luma, image.copy(), radius, width, stride, rows]
    tail = [0, rows, (0.2, 0.7, 0.1), 0.25, 0.02]
    _transfer.rows(*args, *tail)  # consistent: runs
    for i, name in ((0, "guides"), (3, "oidn"), (6, "out")):
        short = list(args)
        short[i] = args[i][:-1]
        with pytest.raises(ValueError, match=name):
            _transfer.rows(*short, *tail)
    with pytest.raises(ValueError, match="inconsistent"):
        _transfer.rows(*args[:9], width + 2 * radius, rows, *tail)  # stride too small
    with pytest.raises(ValueError, match="planes"):
        _transfer.pad(image, guides[:10], rows, width, 3, stride, rows + 2, 1, 1, 1.0, False)


def test_any_bands_of_rows_give_the_whole_frames_bits():
    """SRd makes its input one band of tiles at a time (a 4K frame's memory bound)."""
    from specdenoise.chroma_transfer import ChromaTransfer

    _, noisy, oidn, albedo, normal = flat_scene(53, 31, seed=2)
    noisy[::7, ::5] *= -0.5  # negative channels, as spectral renders have
    whole = chroma_transfer(noisy, oidn, albedo, normal)
    transfer = ChromaTransfer(noisy, oidn, albedo, normal)
    for cuts in ([0, 1, 53], [0, 8, 9, 30, 53], [0, 26, 53]):
        bands = [transfer.rows(a, b, threads=2) for a, b in itertools.pairwise(cuts)]
        assert np.array_equal(np.concatenate(bands), whole), cuts


@pytest.mark.parametrize("albedo_mode", ALBEDO_MODES)
@pytest.mark.parametrize("isa", [2, 1, 0])
def test_a_pixels_bits_do_not_depend_on_its_column(monkeypatch, albedo_mode, isa):
    """The kernel finishes a row's pixels LANES at a time and the row's last few one by
    one: appending black columns moves the last pixels of each row from the one-by-one
    path into a vector and changes none of their bits (a black column of zero albedo
    adds w·0 to every sum, like the zero padding beyond the image; the log offset, the
    one whole-frame quantity, is held at the narrow frame's)."""
    from specdenoise import chroma_transfer as module

    monkeypatch.setattr(module, "KERNEL_ISA", isa)
    _, noisy, oidn, albedo, normal = flat_scene(21, 37, seed=6)
    noisy[::5, ::3] *= -0.5
    noisy[4:6, 30:33] = 0.0  # black windows keep OIDN's color, in vectors and alone
    albedo[::3, ::4] *= 0.5
    albedo[8:11, 33:] = 0.0  # no albedo to demodulate by, near the right edge
    narrow = chroma_transfer(noisy, oidn, albedo, normal, albedo_mode=albedo_mode)
    offset = module.log_offset(np.maximum(oidn, 0.0))
    monkeypatch.setattr(module, "log_offset", lambda guide: offset)
    black = ((0, 0), (0, 40), (0, 0))
    wide = chroma_transfer(
        np.pad(noisy, black), np.pad(oidn, black, constant_values=0.3),
        np.pad(albedo, black), np.pad(normal, black, constant_values=0.5),
        albedo_mode=albedo_mode,
    )  # fmt: skip
    assert np.array_equal(wide[:, :37], narrow)


def test_the_cap_scales_only_the_pixels_above_it_and_keeps_their_hue():
    rng = np.random.default_rng(4)
    noisy = rng.exponential(1.0, (20, 30, 3)).astype(np.float32)
    noisy[3, 4] = (40.0, 5.0, 1.0)  # a spike
    noisy[5, 6] = (-2.0, -1.0, -0.5)  # negative light is never capped
    guide_luma = np.full((20, 30), 0.9, np.float32)
    out, out_luma = capped_light(noisy, luma_of(noisy), guide_luma, np.float32(2.0))
    over = luma_of(noisy) > 2.0 * guide_luma
    assert over[3, 4] and 0 < over.mean() < 0.5
    np.testing.assert_array_equal(out[~over], noisy[~over])
    np.testing.assert_allclose(luma_of(out)[over], 1.8, rtol=1e-5)
    np.testing.assert_allclose(out_luma, luma_of(out), rtol=1e-5, atol=1e-6)
    ratios = out[over] / noisy[over]  # one factor per pixel: its hue kept
    np.testing.assert_allclose(ratios, ratios[:, :1].repeat(3, 1), rtol=1e-5)
    luma = luma_of(noisy)
    same = capped_light(noisy, luma, guide_luma * 1e3, np.float32(2.0))  # none above
    assert same[0] is noisy and same[1] is luma


def test_a_capped_spike_does_not_set_its_windows_hue():
    """One bright red path on a flat gray wall: the uncapped ratio turns the window
    red around it; capped at 2× OIDN's luminance, the window stays near gray."""
    rng = np.random.default_rng(5)
    h, w = 31, 31
    noisy = (0.5 * rng.exponential(1.0, (h, w, 1))).repeat(3, 2).astype(np.float32)
    noisy[15, 15] = (400.0, 0.0, 0.0)
    oidn = np.full((h, w, 3), 0.5, np.float32)
    albedo = np.full((h, w, 3), 0.6, np.float32)
    normal = np.zeros((h, w, 3), np.float32)
    normal[..., 2] = 1.0
    settings = {"radius": 7, "sigma_spatial": 12.0}
    plain = chroma_transfer(noisy, oidn, albedo, normal, **settings)
    capped = chroma_transfer(noisy, oidn, albedo, normal, cap=2.0, **settings)
    near = (slice(10, 21), slice(10, 21))
    redness = {k: float(np.mean(x[near][..., 0] / x[near][..., 2])) for k, x in
               (("plain", plain), ("capped", capped))}  # fmt: skip
    assert redness["plain"] > 2.0 and redness["capped"] < 1.1
    # A cap no pixel reaches changes no bit; a bad cap is refused.
    uncapped = chroma_transfer(noisy, oidn, albedo, normal, cap=1e30, **settings)
    assert np.array_equal(uncapped, plain)
    with pytest.raises(ValueError, match="cap"):
        chroma_transfer(noisy, oidn, albedo, normal, cap=0.0)


@settings(max_examples=20, deadline=None)
@given(k=st.floats(1e-3, 1e3))
def test_the_capped_transfer_is_scale_equivariant(k):
    _, noisy, oidn, albedo, normal = flat_scene(12, 12, seed=1)
    out = chroma_transfer(noisy, oidn, albedo, normal, cap=1.5)
    scaled = chroma_transfer(np.float32(k) * noisy, np.float32(k) * oidn, albedo, normal, cap=1.5)
    np.testing.assert_allclose(scaled, np.float32(k) * out, rtol=1e-4, atol=1e-30)


def test_the_wide_transfer_recovers_flat_chroma_on_oidns_luminance_in_any_bands():
    from specdenoise.chroma_transfer import WideChromaTransfer

    truth, noisy, oidn, albedo, normal = flat_scene(53, 31, seed=3)  # odd sizes: edge bins
    noisy[::7, ::5] *= -0.5
    wide = WideChromaTransfer(noisy, oidn, albedo, normal)
    whole = wide.rows(0, 53, threads=2)
    assert whole.shape == truth.shape and whole.dtype == np.float32
    np.testing.assert_allclose(whole @ LUMA_WEIGHTS, oidn @ LUMA_WEIGHTS, rtol=1e-5)
    # Away from the albedo edge (the upsampling blurs it by ≈ 2 px), it averages more
    # samples than the full-resolution transfer: less chroma error there.
    inner = np.r_[0:12, 20:31]
    narrow = chroma_transfer(noisy, oidn, albedo, normal)
    assert chroma_error(whole[:, inner], truth[:, inner]) < chroma_error(
        narrow[:, inner], truth[:, inner]
    )
    assert chroma_error(whole[:, inner], truth[:, inner]) < 0.1 * chroma_error(oidn, truth)
    for cuts in ([0, 1, 53], [0, 8, 9, 30, 53]):
        bands = [wide.rows(a, b) for a, b in itertools.pairwise(cuts)]
        assert np.array_equal(np.concatenate(bands), whole), cuts


def test_the_wide_transfers_upsampling_keeps_chroma_on_its_side_of_an_edge():
    """Binned pixels straddle an edge at an odd column; the joint bilateral upsampling
    must not carry their mixed chroma onto either side (bilinear upsampling does)."""
    from specdenoise.chroma_transfer import WideChromaTransfer

    truth, noisy, oidn, albedo, normal = flat_scene(24, 33, seed=4)
    edge = 16  # flat_scene's edge at w // 2: binned pixel 8 holds columns 16 and 17
    out = WideChromaTransfer(noisy, oidn, albedo, normal).rows(0, 24)
    assert (out[:, :edge, 0] > out[:, :edge, 2]).all()  # orange: red above blue
    assert (out[:, edge:, 2] > out[:, edge:, 0]).all()  # blue
    near = np.r_[edge - 2 : edge + 2]
    assert chroma_error(out[:, near], truth[:, near]) < 0.2 * chroma_error(oidn, truth)


@settings(max_examples=20, deadline=None)
@given(k=st.floats(1e-3, 1e3))
def test_the_wide_transfer_is_scale_equivariant(k):
    from specdenoise.chroma_transfer import WideChromaTransfer

    _, noisy, oidn, albedo, normal = flat_scene(13, 12, seed=1)
    out = WideChromaTransfer(noisy, oidn, albedo, normal).rows(0, 13)
    k = np.float32(k)
    scaled = WideChromaTransfer(k * noisy, k * oidn, albedo, normal).rows(0, 13)
    np.testing.assert_allclose(scaled, k * out, rtol=1e-4, atol=1e-30)


def test_the_wide_transfer_of_black_or_one_pixel_images_is_finite():
    from specdenoise.chroma_transfer import WideChromaTransfer

    aux = np.zeros((5, 3, 3), np.float32)
    black = WideChromaTransfer(aux, aux, aux, aux).rows(0, 5)
    np.testing.assert_array_equal(black, aux)
    one = WideChromaTransfer(*(np.ones((1, 1, 3), np.float32),) * 4).rows(0, 1)
    assert one.shape == (1, 1, 3) and np.isfinite(one).all()
