"""SRd's input/output transforms: exact inversion, bounded outputs, sanitizing."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from specdenoise import features
from specdenoise.errors import SpecdenoiseError
from specdenoise.features import (
    DEFAULT_TRANSFORM,
    GLASS_MASK_DILATION,
    POSTER_FEATURES,
    autoexposure,
    block_luminances,
    brightness_normalization,
    channel_offset,
    check_features,
    color_forward,
    color_inverse,
    depth_forward,
    glass_mask,
    input_channels,
    network_input,
    normal_forward,
    scale_free_autoexposure,
    spp_level,
    window_count,
)
from specdenoise.sanitize import MAX_ABS

EXTREMES = np.array([0.0, 1e-8, 1e-3, 1.0, 1e3, 1e6, -1e-8, -0.2, -1e6], dtype=np.float32)


def test_color_transform_inverts_extremes_and_stays_bounded():
    y = color_forward(EXTREMES)
    assert np.all(np.isfinite(y))
    assert np.abs(y).max() <= np.log1p(1e6) + 1e-5
    np.testing.assert_allclose(color_inverse(y), EXTREMES, rtol=2e-6, atol=1e-12)


def test_negative_values_keep_their_sign():
    # Out-of-gamut spectral samples: clamping would bias the noisy mean.
    assert color_forward(np.float32(-0.2)) < 0 < color_forward(np.float32(0.2))
    assert color_forward(np.float32(-0.2)) == -color_forward(np.float32(0.2))


@settings(max_examples=50, deadline=None)
@given(arrays(np.float32, (4, 3), elements=st.floats(-1e6, 1e6, width=32)), st.floats(0.01, 100.0))
def test_color_round_trip_any_finite_value(rgb, scale):
    back = color_inverse(color_forward(rgb, scale), scale)
    np.testing.assert_allclose(back, rgb, rtol=1e-5, atol=1e-6)


def test_inverse_clamps_wild_network_outputs():
    out = color_inverse(np.array([1e4, -1e4, 88.0, 13.0], dtype=np.float32))
    assert np.all(np.isfinite(out))
    assert np.abs(out).max() <= 1e30 * (1 + 1e-5)
    assert out[3] == pytest.approx(np.expm1(13.0), rel=1e-6)


def test_normals_map_to_unit_interval_and_background_is_distinct():
    n = np.array([[[1, 0, 0], [0, -1, 0], [0, 0, 0]]], dtype=np.float32)
    m = normal_forward(n)
    assert m.min() >= 0 and m.max() <= 1
    # A unit normal has some component at distance 0.5 from 0.5; background has none.
    assert np.abs(m[0, 2] - 0.5).max() == 0
    assert np.abs(m[0, :2] - 0.5).max(axis=-1).min() == 0.5


def test_depth_is_normalized_per_image_and_handles_all_zero():
    d = np.array([[[0.0], [1.0], [1e6]]], dtype=np.float32)
    out = depth_forward(d)
    assert out.max() == pytest.approx(1.0) and out.min() == 0.0
    assert np.all(depth_forward(np.zeros((2, 2, 1), np.float32)) == 0)
    assert np.all(np.diff(out[0, :, 0]) > 0)  # order kept
    # Scale invariance: a scene in other units (×1000) gives the same normalized depth.
    np.testing.assert_allclose(depth_forward(d * 1e3), out, rtol=1e-6)


def inputs(h=4, w=5, value=0.5):
    return {
        "color": np.full((h, w, 3), value, np.float32),
        "albedo": np.full((h, w, 3), 2.0, np.float32),
        "normal": np.zeros((h, w, 3), np.float32),
        "depth": np.full((h, w, 1), 3.0, np.float32),
    }


def test_network_input_stacks_features_in_order():
    x, scale = network_input(inputs(), POSTER_FEATURES)
    assert x.shape == (4, 5, input_channels(POSTER_FEATURES)) == (4, 5, 10)
    assert scale == pytest.approx(0.18 / 0.5)  # autoexposure of a flat 0.5 image
    assert np.all(x[..., 3:6] == 1.0)  # albedo clamped
    assert np.all(x[..., 6:9] == 0.5)  # background normal
    assert x.dtype == np.float32


@pytest.mark.parametrize(
    ("spp", "level"),
    [(64, 0.0), (1024, 1.0), (256, 0.5), (16, -0.5), (128, 0.25), (4096, 1.0), (1, -0.5)],
)
def test_the_spp_level_is_octaves_from_64_over_4_clamped_to_the_range(spp, level):
    assert spp_level(spp, (16, 1024)) == pytest.approx(level)


@pytest.mark.parametrize("bad", [0, -64, np.nan, np.inf])
def test_a_sample_count_that_is_not_one_is_refused(bad):
    with pytest.raises(SpecdenoiseError, match="sample count"):
        spp_level(bad, (16, 1024))


def test_the_spp_level_plane_is_constant_and_defaults_to_the_trained_count():
    features = ("color", "albedo", "spp_level")
    transform = {**DEFAULT_TRANSFORM, "spp_range": [16, 1024], "spp_default": 256}
    told, _ = network_input(inputs(), features, transform, spp=1024)
    assert told.shape == (4, 5, 7) and np.all(told[..., 6] == 1.0)
    assert np.array_equal(told[..., :6], network_input(inputs(), features[:2])[0])
    untold, _ = network_input(inputs(), features, transform)
    assert np.all(untold[..., 6] == 0.5)  # 256 spp, as trained


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_and_inf_are_replaced_with_a_counting_warning(bad, caplog):
    data = inputs()
    data["color"][0, 0, 1] = bad
    data["depth"][1, 1, 0] = bad
    x, _ = network_input(data, POSTER_FEATURES)
    assert np.all(np.isfinite(x))
    # The neighbours' value, not 0 or a huge number.
    np.testing.assert_allclose(x[0, 0, 1], x[0, 1, 1])
    messages = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("input color" in m and "replaced" in m for m in messages)
    assert any("input depth" in m for m in messages)


def test_clean_input_does_not_warn(caplog):
    network_input(inputs(1, 1), POSTER_FEATURES)
    assert not [r for r in caplog.records if r.levelname == "WARNING"]


def test_missing_feature_and_bad_shapes_are_named():
    data = inputs()
    del data["normal"]
    with pytest.raises(SpecdenoiseError, match="normal"):
        network_input(data, POSTER_FEATURES)
    data = inputs()
    data["albedo"] = data["albedo"][:3]
    with pytest.raises(SpecdenoiseError, match="albedo"):
        network_input(data, POSTER_FEATURES)


def test_feature_list_validation():
    assert check_features(["color", "depth"]) == ("color", "depth")
    for bad in (["albedo", "color"], ["color", "color"], ["color", "uv"], []):
        with pytest.raises(SpecdenoiseError):
            check_features(bad)


def test_guide_feature_takes_the_colors_curve_and_offset():
    data = inputs(value=0.5) | {"oidn": np.full((4, 5, 3), 0.25, np.float32)}
    features = ("color", "oidn", "albedo")
    x, scale = network_input(data, features, DEFAULT_TRANSFORM)
    assert channel_offset(features, "oidn") == 3
    np.testing.assert_allclose(x[..., 3:6], color_forward(np.float32(0.25), scale), rtol=1e-6)


@settings(max_examples=40, deadline=None)
@given(st.floats(-3.0, 3.0), st.integers(0, 2**16))
def test_autoexposure_scales_inversely_with_the_image(log10_k, seed):
    rgb = np.random.default_rng(seed).exponential(0.3, (37, 50, 3)).astype(np.float32)
    k = 10.0**log10_k
    assert autoexposure(rgb * np.float32(k)) * k == pytest.approx(autoexposure(rgb), rel=1e-5)
    # the network input does not change with the brightness of the render
    data = {"color": rgb}
    x, _ = network_input(data, ("color",))
    xk, _ = network_input({"color": rgb * np.float32(k)}, ("color",))
    np.testing.assert_allclose(xk, x, rtol=1e-4, atol=1e-5)


@settings(max_examples=40, deadline=None)
@given(st.floats(-30.0, 30.0), st.integers(0, 2**16))
def test_brightness_normalization_gives_one_exposure_at_any_scale(log10_k, seed):
    """g·k·x gets the exposure x gets (over g·k), whatever k: below 1e-3 or so the floor
    would otherwise drop the image's blocks (all of them below about 1e-9)."""
    rgb = np.random.default_rng(seed).exponential(0.3, (37, 50, 3)).astype(np.float32)
    dim = rgb * np.float32(10.0**log10_k)
    gain = brightness_normalization(dim)
    assert math.log2(gain) == int(math.log2(gain))  # a power of two: exact both ways
    exposure = autoexposure(dim * np.float32(gain)) * gain * 10.0**log10_k
    assert exposure == pytest.approx(autoexposure(rgb), rel=1e-5)
    if 1.0 <= 10.0**log10_k <= 1e3:
        assert gain == 1.0  # nothing to change: the results stay bit for bit


def test_brightness_normalization_lifts_dark_images_only_and_within_the_inputs_bound():
    dark = np.full((32, 32, 3), 0.3, np.float32)
    assert brightness_normalization(dark) == 1.0  # no block near the floor
    assert brightness_normalization(np.zeros_like(dark)) == 1.0
    # A block at 5e-9: dropped by the floor as it is, kept at ×4 (brightest block 1.2).
    dark[16:, 16:] = 5e-9
    assert block_luminances(dark).min() == pytest.approx(5e-9)
    assert brightness_normalization(dark) == 4.0
    # Never down: a bright render's block at 3e-8 would drop out below ×1.
    bright = np.full((32, 32, 3), 5.0, np.float32)
    bright[16:, 16:] = 3e-8
    assert brightness_normalization(bright) == 1.0
    # Channels of ±1e3 whose luminance is negative (0 for the blocks): the gain still
    # keeps every channel within 1e30.
    hostile = np.zeros((16, 16, 3), np.float32)
    hostile[..., 0], hostile[..., 1] = 1e3, -1e3
    hostile[8, 8] = 1e-30
    gain = brightness_normalization(hostile)
    assert gain > 1.0 and np.abs(hostile * np.float32(gain)).max() <= MAX_ABS
    # Subnormal values: the gain stays a float32 number.
    tiny = np.full((16, 16, 3), 1e-42, np.float32)
    assert brightness_normalization(tiny) == 2.0**126
    assert np.isfinite(tiny * np.float32(brightness_normalization(tiny))).all()


@pytest.mark.parametrize("k", [1e-30, 1e-12, 1e-7, 1.0, 1e6])
def test_the_clis_automatic_exposure_is_the_same_at_any_scale(k):
    rgb = np.random.default_rng(3).exponential(0.3, (37, 50, 3)).astype(np.float32)
    exposure = scale_free_autoexposure(rgb * np.float32(k)) * k
    assert exposure == pytest.approx(autoexposure(rgb), rel=1e-5)


def whole_image_autoexposure(rgb, key=0.18):
    """autoexposure's definition in one pass over the whole image."""
    y = np.asarray(rgb, dtype=np.float64) @ features.LUMA_WEIGHTS
    y = np.where(np.isfinite(y), np.maximum(y, 0.0), 0.0)
    h, w = y.shape
    rows, cols = np.arange(0, h, 16), np.arange(0, w, 16)
    sums = np.add.reduceat(np.add.reduceat(y, rows, axis=0), cols, axis=1)
    blocks = sums / np.outer(np.diff(np.append(rows, h)), np.diff(np.append(cols, w)))
    lit = blocks[blocks > 1e-8]
    return 1.0 if lit.size == 0 else float(key / np.exp(np.mean(np.log(lit))))


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 70), st.integers(1, 40), st.integers(1, 3000), st.integers(0, 2**16))
def test_autoexposure_in_bands_is_the_whole_images_to_the_bit(h, w, band_pixels, seed):
    rng = np.random.default_rng(seed)
    rgb = rng.gamma(1.5, 0.4, (h, w, 3)).astype(np.float32)
    rgb[rng.random((h, w)) < 0.05] = np.nan
    rgb[rng.random((h, w)) < 0.05] *= np.float32(-1e-9)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(features, "AUTOEXPOSURE_BAND_PIXELS", band_pixels)  # bands of 16·k rows
        assert autoexposure(rgb) == whole_image_autoexposure(rgb)


def test_autoexposure_of_black_or_broken_images_is_one():
    assert autoexposure(np.zeros((5, 5, 3), np.float32)) == 1.0
    assert autoexposure(np.full((5, 5, 3), np.nan, np.float32)) == 1.0
    assert autoexposure(-np.ones((5, 5, 3), np.float32)) == 1.0


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.bool_, st.tuples(st.integers(1, 9), st.integers(1, 9))),
    st.integers(0, 3),
)
def test_window_count_counts_each_windows_set_pixels(mask, radius):
    h, w = mask.shape
    brute = np.array(
        [
            [
                mask[max(0, y - radius) : y + radius + 1, max(0, x - radius) : x + radius + 1].sum()
                for x in range(w)
            ]
            for y in range(h)
        ]
    )
    assert np.array_equal(window_count(mask, radius), brute)


def glass_scene(h=96, w=128):
    """Diffuse walls (albedo 0.5) around a 6×6 delta block (albedo 0, a normal) at rows
    and columns 9–14; the background (no hit: albedo 0, normal 0) in the last two columns.
    Large enough that the dilated mask leaves walls outside it."""
    color = np.full((h, w, 3), 0.4, np.float32)
    albedo = np.full((h, w, 3), 0.5, np.float32)
    normal = np.zeros((h, w, 3), np.float32)
    normal[..., 2] = 1.0
    albedo[9:15, 9:15] = 0.0
    albedo[:, -2:], normal[:, -2:] = 0.0, 0.0
    return color, albedo, normal


def test_the_glass_mask_is_delta_surfaces_with_out_of_gamut_light_dilated():
    color, albedo, normal = glass_scene()
    # A smooth metal or mirror: albedo 0 but full-spectrum light, so not glass.
    assert not glass_mask(color, albedo, normal).any()
    # One single-wavelength sample (negative green) inside the block.
    color[11, 11] = (0.9, -0.05, 0.1)
    mask = glass_mask(color, albedo, normal)
    # Delta pixels within the 5×5 window of it (rows and columns 9–13), then dilated:
    # every pixel within GLASS_MASK_DILATION px of that square (Chebyshev distance).
    rows, cols = np.indices(mask.shape)
    distance = np.maximum(
        np.maximum(9 - rows, rows - 13).clip(0), np.maximum(9 - cols, cols - 13).clip(0)
    )
    assert np.array_equal(mask, distance <= GLASS_MASK_DILATION)
    assert not mask.all()


def test_out_of_gamut_light_on_diffuse_or_empty_pixels_is_not_glass():
    color, albedo, normal = glass_scene()
    color[3, 3] = (0.9, -0.05, 0.1)  # a line lamp's light on a painted wall
    color[5, -1] = (0.9, -0.05, 0.1)  # the background
    assert not glass_mask(color, albedo, normal).any()


@settings(max_examples=30, deadline=None)
@given(st.floats(1e-3, 1e3), st.integers(0, 2**16))
def test_the_glass_mask_does_not_depend_on_brightness(k, seed):
    color, albedo, normal = glass_scene()
    rng = np.random.default_rng(seed)
    color = (color + rng.normal(0.0, 0.3, color.shape)).astype(np.float32)
    assert np.array_equal(
        glass_mask(np.float32(k) * color, albedo, normal), glass_mask(color, albedo, normal)
    )


def test_network_input_is_the_same_in_any_number_of_threads():
    """The transforms run on chunks of rows in threads: every channel's values must not
    depend on the chunks (the gated design's input: colors, transfer, aux, depth)."""
    from specdenoise.features import GATED_FEATURES

    rng = np.random.default_rng(5)
    h, w = 71, 23
    data = {
        "color": rng.normal(0.5, 0.6, (h, w, 3)).astype(np.float32),  # negatives too
        "oidn": rng.uniform(0.0, 2.0, (h, w, 3)).astype(np.float32),
        "albedo": rng.uniform(-0.1, 1.1, (h, w, 3)).astype(np.float32),
        "normal": rng.uniform(-1.0, 1.0, (h, w, 3)).astype(np.float32),
        "depth": rng.uniform(0.0, 9.0, (h, w, 1)).astype(np.float32),
    }
    one, scale = network_input(data, GATED_FEATURES, threads=1)
    assert one.shape == (h, w, input_channels(GATED_FEATURES))
    for threads in (2, 5):
        many, many_scale = network_input(data, GATED_FEATURES, threads=threads)
        assert many_scale == scale
        assert np.array_equal(many, one), threads


def textured_inputs(seed: int, h: int, w: int) -> dict[str, np.ndarray]:
    """A textured albedo under noisy light, OIDN's output near the albedo, flat normals and
    depth: the inputs of a gated model's chroma transfers."""
    rng = np.random.default_rng(seed)
    albedo = rng.uniform(0.3, 0.7, (h, w, 3)).astype(np.float32)
    return {
        "color": (albedo * rng.exponential(1.0, (h, w, 3))).astype(np.float32),
        "oidn": np.clip(albedo + rng.normal(0, 0.05, (h, w, 3)), 0, None).astype(np.float32),
        "albedo": albedo,
        "normal": np.dstack([np.zeros((h, w, 2)), np.ones((h, w, 1))]).astype(np.float32),
        "depth": np.ones((h, w, 1), np.float32),
    }


def test_the_models_transform_sets_the_transfers_sigmas():
    """A model's ``transfer_sigmas`` reach its chroma transfer; the σ it does not set (all,
    for models before the key) are the transfer's defaults."""
    from specdenoise.chroma_transfer import chroma_transfer
    from specdenoise.features import GATED_FEATURES, color_forward, transfer_sigmas

    data = textured_inputs(7, 18, 21)
    first = channel_offset(GATED_FEATURES, "chroma_transfer")
    assert transfer_sigmas(DEFAULT_TRANSFORM) == {}
    inputs = [data[f] for f in ("color", "oidn", "albedo", "normal")]
    for sigmas in ({}, {"sigma_range": 0.7}, {"sigma_spatial": 12, "sigma_aux": 0.7}):
        x, scale = network_input(
            data, GATED_FEATURES, {**DEFAULT_TRANSFORM, "transfer_sigmas": sigmas}
        )
        expected = chroma_transfer(*inputs, **sigmas)
        np.testing.assert_allclose(
            x[..., first : first + 3], color_forward(expected, scale), rtol=1e-6, atol=1e-7
        )
    wide, _ = network_input(
        data, GATED_FEATURES, {**DEFAULT_TRANSFORM, "transfer_sigmas": {"sigma_range": 0.7}}
    )
    assert not np.array_equal(wide, network_input(data, GATED_FEATURES, DEFAULT_TRANSFORM)[0])


def test_the_models_transform_sets_the_transfers_radius():
    """A model's ``transfer_radius`` is its chroma transfer's window; absent (the models
    before the key), the transfer's own radius."""
    from specdenoise import chroma_transfer as ct
    from specdenoise.features import GATED_FEATURES, color_forward, transfer_window

    data = textured_inputs(9, 19, 22)
    inputs = [data[f] for f in ("color", "oidn", "albedo", "normal")]
    first = channel_offset(GATED_FEATURES, "chroma_transfer")
    assert transfer_window(DEFAULT_TRANSFORM) == {}
    channels = {}
    for radius in (None, 3, 10):
        transform = {**DEFAULT_TRANSFORM, "transfer_sigmas": {"sigma_spatial": 12.0}}
        if radius is not None:
            transform["transfer_radius"] = radius
        assert transfer_window(transform).get("radius") == radius
        x, scale = network_input(data, GATED_FEATURES, transform)
        expected = ct.chroma_transfer(
            *inputs, sigma_spatial=12.0, radius=ct.RADIUS if radius is None else radius
        )
        channels[radius] = x[..., first : first + 3]
        np.testing.assert_allclose(
            channels[radius], color_forward(expected, scale), rtol=1e-6, atol=1e-7
        )
    assert not np.allclose(channels[3], channels[None])
    assert not np.allclose(channels[10], channels[None])


def test_the_narrow_candidate_keeps_its_sigmas_whatever_the_models():
    """``chroma_transfer_narrow`` is the transfer at the σ and radius of the models before
    ``transfer_sigmas`` (the transfer's own defaults), while ``chroma_transfer`` beside
    it follows the model's σ and radius."""
    from specdenoise import chroma_transfer as ct
    from specdenoise.features import (
        GATED_NARROW_FEATURES,
        NARROW_TRANSFER_SIGMAS,
        color_forward,
    )

    assert NARROW_TRANSFER_SIGMAS == {
        "sigma_spatial": ct.SIGMA_SPATIAL,
        "sigma_range": ct.SIGMA_RANGE,
        "sigma_aux": ct.SIGMA_AUX,
    }
    data = textured_inputs(8, 17, 23)
    inputs = [data[f] for f in ("color", "oidn", "albedo", "normal")]
    wide = {"sigma_spatial": 12.0, "sigma_range": 0.7, "sigma_aux": 0.7}
    x, scale = network_input(
        data,
        GATED_NARROW_FEATURES,
        {**DEFAULT_TRANSFORM, "transfer_sigmas": wide, "transfer_radius": 9},
    )
    for feature, expected in (
        ("chroma_transfer", ct.chroma_transfer(*inputs, **wide, radius=9)),
        ("chroma_transfer_narrow", ct.chroma_transfer(*inputs)),
    ):
        first = channel_offset(GATED_NARROW_FEATURES, feature)
        np.testing.assert_allclose(
            x[..., first : first + 3], color_forward(expected, scale), rtol=1e-6, atol=1e-7
        )
    narrow = channel_offset(GATED_NARROW_FEATURES, "chroma_transfer_narrow")
    default = channel_offset(GATED_NARROW_FEATURES, "chroma_transfer")
    assert not np.allclose(x[..., narrow : narrow + 3], x[..., default : default + 3])


def test_the_models_transform_says_whether_the_transfer_demodulates_by_albedo():
    """A model trained with ``transfer_albedo: demodulate`` gets the demodulated transfer
    as its input, models without the key (trained before it) the plain one."""
    from specdenoise.chroma_transfer import chroma_transfer
    from specdenoise.features import GATED_FEATURES, color_forward, transfer_albedo

    data = textured_inputs(6, 20, 24)
    data["oidn"] = data["albedo"].copy()  # OIDN exact: only the transfer's albedo handling differs
    first = channel_offset(GATED_FEATURES, "chroma_transfer")
    old = {k: v for k, v in DEFAULT_TRANSFORM.items() if k != "transfer_albedo"}
    assert transfer_albedo(old) == "ignore"
    for mode in ("ignore", "demodulate"):
        x, scale = network_input(data, GATED_FEATURES, {**old, "transfer_albedo": mode})
        expected = chroma_transfer(
            data["color"], data["oidn"], data["albedo"], data["normal"], albedo_mode=mode
        )
        np.testing.assert_allclose(
            x[..., first : first + 3], color_forward(expected, scale), rtol=1e-6, atol=1e-7
        )
    plain, _ = network_input(data, GATED_FEATURES, old)
    demodulated, _ = network_input(data, GATED_FEATURES, {**old, "transfer_albedo": "demodulate"})
    assert not np.array_equal(plain, demodulated)
