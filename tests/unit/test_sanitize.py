"""Sanitizing denoiser inputs: non-finite values, huge values, and the firefly pre-pass
(one outlier of any magnitude changes only its neighbourhood)."""

import logging

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from specdenoise import exr
from specdenoise.__main__ import main
from specdenoise.sanitize import FIREFLY_RATIO, MAX_ABS, clamp_fireflies, sanitize

H, W = 48, 64
SPOT = (24, 20)


def noisy_wall(seed=1):
    """Two colored halves with heavy-tailed per-pixel noise, mean ≈ 0.4."""
    rng = np.random.default_rng(seed)
    base = np.where(np.arange(W)[None, :, None] < W // 2, [0.8, 0.3, 0.1], [0.1, 0.4, 0.9])
    clean = np.broadcast_to(base, (H, W, 3)).astype(np.float32)
    return (clean * rng.gamma(2.0, 0.5, (H, W, 1))).astype(np.float32)


def test_an_image_without_fireflies_is_returned_untouched():
    image = noisy_wall()
    out, count = clamp_fireflies(image, "x")
    assert out is image and count == 0


def test_a_firefly_is_scaled_to_the_bound_with_its_hue():
    image = noisy_wall()
    image[SPOT] = [3e20, 1e20, -2e20]
    out, count = clamp_fireflies(image, "x")
    assert count == 1
    others = np.ones((H, W), bool)
    others[SPOT] = False
    assert np.array_equal(out[others], image[others])
    magnitude = np.abs(image).max(-1)
    level = max(np.percentile(magnitude[magnitude > 0], 99), np.median(magnitude[22:27, 18:23]))
    assert np.abs(out[SPOT]).max() == pytest.approx(FIREFLY_RATIO * level, rel=1e-5)
    assert out[SPOT] / out[SPOT][0] == pytest.approx([1.0, 1 / 3, -2 / 3], rel=1e-5)


@settings(max_examples=30, deadline=None)
@given(scale=st.floats(1e-3, 1e3), magnitude=st.floats(1e3, 1e30))
def test_the_clamp_is_scale_free(scale, magnitude):
    image = noisy_wall()
    image[SPOT] = magnitude
    out, count = clamp_fireflies(image, "x")
    scaled, scaled_count = clamp_fireflies(image * np.float32(scale), "x")
    assert count == scaled_count == 1
    np.testing.assert_allclose(scaled, out * np.float32(scale), rtol=1e-5, atol=0)


def test_dark_images_keep_their_sparse_light():
    """A mostly black frame (a low-spp render of a dim scene): lit pixels are not fireflies."""
    image = np.zeros((H, W, 3), np.float32)
    rng = np.random.default_rng(0)
    spots = rng.choice(H * W, 40, replace=False)
    image.reshape(-1, 3)[spots] = rng.uniform(0.5, 2.0, (40, 1))
    out, count = clamp_fireflies(image, "x")
    assert count == 0 and out is image


def denoise_with_outlier(tmp_path, magnitude, *extra):
    image = noisy_wall()
    if magnitude:
        image[SPOT] = magnitude
    src, out = tmp_path / f"in_{magnitude:g}.exr", tmp_path / f"out_{magnitude:g}.exr"
    exr.write_exr(src, exr.unstack(image, exr.COLOR))
    argv = ["denoise", "--method", "oidn", "--threads", "1", "--color", str(src), "--out"]
    assert main([*argv, str(out), *extra]) == 0
    return exr.read_rgb(out)


def changed_pixels(out, base, tolerance):
    """Mask of the pixels whose largest channel moved by more than ``tolerance`` of it."""
    return np.abs(out - base).max(-1) > tolerance * base.max(-1)


def outside(radius):
    yy, xx = np.mgrid[:H, :W]
    return np.maximum(abs(yy - SPOT[0]), abs(xx - SPOT[1])) > radius


@pytest.mark.parametrize("magnitude", [1e3, 1e6, 1e10, 1e20, 1e30, 3e38])
def test_a_single_outlier_of_any_magnitude_changes_only_its_neighbourhood(
    tmp_path, magnitude, caplog
):
    """Measured at the bound (ratio 100, the outlier ≈ 700× the image mean): 3 pixels within
    5 px move by > 10 %, none by > 20 %; OIDN's large receptive field moves 204 by > 5 %."""
    base = denoise_with_outlier(tmp_path, 0)
    out = denoise_with_outlier(tmp_path, magnitude)
    assert not changed_pixels(out, base, 0.20).any()
    assert not (changed_pixels(out, base, 0.10) & outside(8)).any()
    assert abs(out.mean() / base.mean() - 1) < 0.03
    if magnitude >= 1e6:
        assert "1 firefly pixel(s)" in caplog.text


def test_without_the_pre_pass_one_outlier_spreads(tmp_path):
    """The control: with --keep-fireflies the area bound above fails (OIDN spreads it)."""
    base = denoise_with_outlier(tmp_path, 0, "--keep-fireflies")
    out = denoise_with_outlier(tmp_path, 1e10, "--keep-fireflies")
    assert changed_pixels(out, base, 0.20).mean() > 0.5


def test_sanitize_fills_non_finite_values_from_their_neighbourhood(caplog):
    image = np.arange(48, dtype=np.float32).reshape(4, 4, 3)
    image[1, 1, 0], image[2, 2, 1], image[3, 0, 2] = np.nan, np.inf, -np.inf
    original = image.copy()
    with caplog.at_level(logging.WARNING):
        clean, replaced = sanitize(image, "x.exr color")
    assert (replaced.nan, replaced.posinf, replaced.neginf, replaced.clipped) == (1, 1, 1, 0)
    assert "x.exr color: 1 NaN, 1 +Inf, 1 -Inf" in caplog.text
    finite = np.where(np.isfinite(original), original, np.nan)
    assert clean[1, 1, 0] == np.nanmedian(finite[0:3, 0:3, 0])
    assert clean[2, 2, 1] == np.nanmedian(finite[1:4, 1:4, 1])
    assert clean[3, 0, 2] == np.nanmedian(finite[2:4, 0:2, 2])  # a corner: 3 neighbours
    assert np.array_equal(np.isnan(image), np.isnan(original))  # input untouched
    ok = np.isfinite(original)
    assert np.array_equal(clean[ok], original[ok])


def test_sanitize_all_nan_becomes_zero_and_huge_values_are_clipped():
    clean, replaced = sanitize(np.full((1, 1, 3), np.nan), "x")
    assert np.array_equal(clean, np.zeros((1, 1, 3))) and replaced.nan == 3
    clean, replaced = sanitize(np.array([[3e38, -3e38, 1e6]], np.float32), "x")  # H×W
    assert replaced.clipped == 2 and replaced.total == 2
    assert np.array_equal(clean, np.array([[MAX_ABS, -MAX_ABS, 1e6]], np.float32))


def test_sanitize_clean_image_is_silent_and_unchanged(caplog):
    image = np.random.default_rng(0).normal(size=(3, 5, 3)).astype(np.float32)
    with caplog.at_level(logging.WARNING):
        clean, replaced = sanitize(image, "x")
    assert replaced.total == 0 and caplog.text == "" and np.array_equal(clean, image)


@settings(max_examples=60, deadline=None)
@given(
    h=st.integers(1, 40),
    w=st.integers(1, 40),
    channels=st.sampled_from([None, 1, 3]),
    where=st.floats(0, 1, exclude_max=True),
    bad=st.sampled_from([np.nan, np.inf, -np.inf, 2e30, -1e38]),
)
def test_one_bad_value_anywhere_is_found(h, w, channels, where, bad):
    """The clean-image check is one pass (the maximum of |x|): it must see a single NaN,
    ±Inf or huge value wherever it sits, in images of any size and channel count."""
    shape = (h, w) if channels is None else (h, w, channels)
    image = np.random.default_rng(h * w).normal(size=shape).astype(np.float32)
    image.flat[int(where * image.size)] = bad
    clean, replaced = sanitize(image, "x")
    assert replaced.total == 1 and clean.shape == shape
    assert np.isfinite(clean).all() and np.abs(clean).max() <= MAX_ABS
