"""YUV composition: round trips, identities, Y from OIDN / chroma from SRd, extremes, CLI."""

import json
import logging

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from specdenoise import color, exr
from specdenoise.__main__ import main
from specdenoise.compose import DEFAULT_DOMAIN, DOMAINS, compose, display_decode, display_encode
from specdenoise.errors import SpecdenoiseError
from specdenoise.sanitize import MAX_ABS

# Radiance as renders produce it: mostly positive, some negative (out-of-gamut), up to 1e6.
radiance = st.floats(-1e3, 1e6, allow_nan=False, width=32)
images = st.tuples(st.integers(1, 6), st.integers(1, 6)).flatmap(
    lambda hw: arrays(np.float32, (*hw, 3), elements=radiance)
)
image_pairs = st.tuples(st.integers(1, 6), st.integers(1, 6)).flatmap(
    lambda hw: st.tuples(
        arrays(np.float32, (*hw, 3), elements=radiance),
        arrays(np.float32, (*hw, 3), elements=radiance),
    )
)
exposures = st.sampled_from([0.25, 1.0, 3.0])


def scale_of(*arrays_):
    return 1.0 + max(float(np.abs(a).max()) for a in arrays_)


@settings(max_examples=60, deadline=None)
@given(
    st.tuples(st.integers(1, 5), st.integers(1, 5), st.integers(1, 4)).flatmap(
        lambda shape: arrays(np.float32, shape, elements=st.floats(-2, 2, width=32))
    ),
    st.sampled_from(["maximum", "minimum", "logical_or", "logical_and"]),
)
def test_over_channels_is_the_last_axis_reduction_exactly(image, name):
    ufunc = getattr(np, name)
    # The logical reductions on masks, as the callers use them (a channel below 0).
    operand = image < 0.0 if name.startswith("logical") else image
    got = color.over_channels(ufunc, operand)
    assert got.shape == image.shape[:2] and got.dtype == operand.dtype
    np.testing.assert_array_equal(got, ufunc.reduce(operand, axis=-1))


@settings(max_examples=60, deadline=None)
@given(images)
def test_rgb_yuv_round_trip_within_1e_6(rgb):
    back = color.yuv_to_rgb(color.rgb_to_yuv(rgb))
    np.testing.assert_allclose(back, rgb, rtol=1e-6, atol=1e-6)


@settings(max_examples=60, deadline=None)
@given(images, exposures)
def test_display_encoding_round_trips_every_finite_value(rgb, exposure):
    back = display_decode(display_encode(rgb, exposure), exposure)
    np.testing.assert_allclose(back, rgb, rtol=1e-6, atol=1e-6)


def test_display_encoding_is_the_evaluation_tonemap_on_the_display_range():
    x = np.linspace(0.0, 0.5, 1001).reshape(1, -1, 1).repeat(3, axis=-1)  # [0, 1] after exposure 2
    np.testing.assert_allclose(display_encode(x, 2.0), color.tonemap(x, 2.0), rtol=0, atol=0)
    # The log shoulder joins at 1 with the same value and slope, and is monotone beyond.
    eps = 1e-7
    left = (display_encode(np.array(1.0)) - display_encode(np.array(1.0 - eps))) / eps
    right = (display_encode(np.array(1.0 + eps)) - display_encode(np.array(1.0))) / eps
    assert abs(left - right) < 1e-4
    high = display_encode(np.array([1.0, 10.0, 1e3, 1e6]))
    assert np.all(np.diff(high) > 0) and high[-1] < 10.0


def test_display_encoding_is_odd():
    x = np.array([1e-4, 0.01, 0.5, 3.0, 1e6])
    np.testing.assert_array_equal(display_encode(-x), -display_encode(x))


@settings(max_examples=60, deadline=None)
@given(images, st.sampled_from(DOMAINS), exposures)
def test_composing_an_image_with_itself_returns_it(rgb, domain, exposure):
    out = compose(rgb, rgb, domain, exposure)
    assert out.dtype == np.float32 and out.shape == rgb.shape
    np.testing.assert_allclose(out, rgb, rtol=1e-5, atol=1e-6)


@settings(max_examples=80, deadline=None)
@given(image_pairs, exposures)
def test_linear_output_has_oidn_luminance_and_srd_chroma(pair, exposure):
    srd, oidn = pair
    out = color.rgb_to_yuv(compose(srd, oidn, "linear", exposure))
    atol = 1e-6 * scale_of(srd, oidn)  # the float32 output's rounding
    np.testing.assert_allclose(out[..., 0], color.rgb_to_yuv(oidn)[..., 0], rtol=0, atol=atol)
    np.testing.assert_allclose(out[..., 1:], color.rgb_to_yuv(srd)[..., 1:], rtol=0, atol=atol)


@settings(max_examples=80, deadline=None)
@given(image_pairs, exposures)
def test_display_output_has_oidn_luminance_and_srd_chroma_in_the_display_domain(pair, exposure):
    srd, oidn = pair
    composed = compose(srd, oidn, "display", exposure)
    # Only where no clipping at ±MAX_ABS occurred (an extreme mix can decode beyond it).
    unclipped = np.all(np.abs(composed) < MAX_ABS, axis=-1)
    encoded_out = display_encode(composed, exposure)
    out = color.rgb_to_yuv(encoded_out)[unclipped]
    expected_y = color.rgb_to_yuv(display_encode(oidn, exposure))[..., 0][unclipped]
    expected_uv = color.rgb_to_yuv(display_encode(srd, exposure))[..., 1:][unclipped]
    # The float32 output's rounding, seen through the encoding.
    atol = 1e-6 * scale_of(encoded_out)
    np.testing.assert_allclose(out[..., 0], expected_y, rtol=1e-6, atol=atol)
    np.testing.assert_allclose(out[..., 1:], expected_uv, rtol=1e-6, atol=atol)


@settings(max_examples=80, deadline=None)
@given(image_pairs)
def test_chromaticity_output_has_oidn_luminance_and_srd_chromaticity(pair):
    srd, oidn = pair
    out = compose(srd, oidn, "chromaticity")
    y_srd, y_oidn = color.luminance(srd), color.luminance(oidn)
    np.testing.assert_allclose(
        color.luminance(out), y_oidn, rtol=1e-5, atol=1e-6 * scale_of(srd, oidn, out)
    )
    # Where both luminances are positive and SRd's chromaticity is one that in-gamut light
    # can have (no channel above Y / K_B), the pixel is SRd's, scaled: the same U/Y, V/Y.
    bounded = np.max(np.abs(srd.astype(np.float64)), axis=-1) <= y_srd / color.KB
    both = (y_srd > 1e-3 * scale_of(srd)) & (y_oidn > 1e-3 * scale_of(oidn)) & bounded
    ratio = (y_oidn / np.where(both, y_srd, 1.0))[..., None]
    np.testing.assert_allclose(out[both], (srd * ratio)[both], rtol=1e-5, atol=1e-30)
    # Elsewhere it is composed in linear YUV.
    rest = ~((y_srd > 0) & (y_oidn >= 0) & bounded)
    np.testing.assert_array_equal(out[rest], compose(srd, oidn, "linear")[rest])
    # So no channel exceeds OIDN's Y / K_B, or what linear YUV gives.
    limit = np.maximum(y_oidn / color.KB, np.max(np.abs(compose(srd, oidn, "linear")), -1))
    assert np.all(np.max(np.abs(out), axis=-1) <= limit * (1 + 1e-5) + 1e-30)


def test_an_out_of_gamut_pixel_near_black_is_not_blown_up_by_its_chromaticity():
    # Luminance ≈ 1e-7 from a red of +0.5 against a green of ≈ −0.15: its ratio to OIDN's
    # luminance would be ≈ 3e6. Composed in linear YUV instead: bounded.
    near_black = [0.5, -0.5 * 0.2126 / 0.7152 + 1e-7 / 0.7152, 0.0]
    # Slightly out of gamut with a healthy luminance: still scaled, its chromaticity kept.
    mild = [0.5, 0.3, -0.01]
    srd = np.array([[near_black, mild]], np.float32)
    oidn = np.full((1, 2, 3), 0.3, np.float32)
    out = compose(srd, oidn, "chromaticity")
    np.testing.assert_array_equal(out[0, 0], compose(srd, oidn, "linear")[0, 0])
    assert np.max(np.abs(out[0, 0])) < 1.0
    y_mild = color.luminance(srd[0, 1].astype(np.float64))
    np.testing.assert_allclose(
        out[0, 1], srd[0, 1] * (color.luminance(oidn[0, 1]) / y_mild), rtol=1e-5
    )


def test_chromaticity_composition_ignores_the_brightness_of_srd():
    oidn = np.full((2, 3, 3), [0.2, 0.3, 0.25], np.float32)
    srd = np.full((2, 3, 3), [0.9, 0.1, 0.05], np.float32)
    for k in (1e-3, 1.0, 1e3):
        np.testing.assert_allclose(
            compose(srd * np.float32(k), oidn, "chromaticity"),
            compose(srd, oidn, "chromaticity"),
            rtol=1e-5,
        )
    # Linear YUV takes SRd's absolute U,V: its output depends on SRd's brightness.
    assert not np.allclose(compose(srd * 2, oidn, "linear"), compose(srd, oidn, "linear"))
    black = np.zeros_like(oidn)
    np.testing.assert_array_equal(compose(srd, black, "chromaticity"), black)


def test_the_two_domains_differ_when_the_inputs_do():
    srd = np.full((2, 2, 3), [0.8, 0.2, 0.1], np.float32)
    oidn = np.full((2, 2, 3), 0.05, np.float32)
    assert not np.allclose(compose(srd, oidn, "linear"), compose(srd, oidn, "display"), rtol=1e-3)


@pytest.mark.parametrize("domain", ["linear", "display"])
def test_zero_luminance_keeps_srd_chroma_and_its_negative_channels(domain):
    srd = np.full((3, 4, 3), [0.9, 0.1, 0.05], np.float32)
    oidn = np.zeros((3, 4, 3), np.float32)
    out = compose(srd, oidn, domain)
    assert np.isfinite(out).all()
    # Zero Y with a red chroma needs a negative G/B: kept, as documented, not clamped.
    assert out.min() < 0
    encode = display_encode if domain == "display" else np.asarray
    np.testing.assert_allclose(color.rgb_to_yuv(encode(out))[..., 0], 0.0, atol=1e-6)


@pytest.mark.parametrize("domain", DOMAINS)
def test_1e6_radiance_composes_finite_with_oidn_luminance(domain):
    srd = np.full((1, 1, 3), [1e6, 5e5, 2e5], np.float32)
    oidn = np.full((1, 1, 3), [8e5, 8e5, 8e5], np.float32)
    out = compose(srd, oidn, domain)
    assert np.isfinite(out).all()
    encode = display_encode if domain == "display" else np.asarray
    expected = color.luminance(encode(oidn))[0, 0]
    assert color.luminance(encode(out))[0, 0] == pytest.approx(expected, rel=1e-6)


def test_extreme_mix_is_clipped_not_infinite():
    srd = np.full((1, 1, 3), [1e30, 0.0, 0.0], np.float32)
    oidn = np.full((1, 1, 3), 1e30, np.float32)
    out = compose(srd, oidn, "display")
    assert np.isfinite(out).all()
    assert np.abs(out).max() == np.float32(MAX_ABS)  # clipped, not squashed or wrapped


@pytest.mark.parametrize("domain", DOMAINS)
def test_nan_and_inf_inputs_are_replaced_and_counted(domain, caplog):
    srd = np.full((4, 4, 3), 0.5, np.float32)
    oidn = np.full((4, 4, 3), 0.5, np.float32)
    srd[1, 1, 0], oidn[2, 2, 1], oidn[0, 0, 2] = np.nan, np.inf, -np.inf
    with caplog.at_level(logging.WARNING):
        out = compose(srd, oidn, domain, sources=("s.exr", "o.exr"))
    np.testing.assert_allclose(out, 0.5, atol=1e-6)  # filled from the neighbours
    assert "s.exr: 1 NaN" in caplog.text and "o.exr: 0 NaN, 1 +Inf, 1 -Inf" in caplog.text


def test_size_mismatch_names_both_inputs():
    with pytest.raises(SpecdenoiseError, match=r"a\.exr is 3×2, b\.exr is 2×3"):
        compose(np.zeros((2, 3, 3)), np.zeros((3, 2, 3)), sources=("a.exr", "b.exr"))


def test_bad_domain_and_exposure_are_refused():
    x = np.zeros((1, 1, 3), np.float32)
    with pytest.raises(SpecdenoiseError, match="domain"):
        compose(x, x, "log")
    for exposure in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(SpecdenoiseError, match="exposure"):
            compose(x, x, "display", exposure)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--exposure", "inf"], "--exposure: must be a finite number > 0, got inf"),
        (["--exposure", "0"], "--exposure: must be a finite number > 0, got 0"),
        (["--out", "{srd}"], "is the --srd input; refusing to overwrite an input"),
        (["--out", "{dir}"], "is a directory, not a file path"),
        (["--timing", "{oidn}"], "is the --oidn input"),
    ],
)
def test_compose_cli_refuses_bad_exposure_and_outputs_that_destroy_inputs(
    tmp_path, capsys, cli_exit, extra, message
):
    exr.write_rgb(tmp_path / "srd.exr", np.ones((4, 4, 3)))
    exr.write_rgb(tmp_path / "oidn.exr", np.ones((4, 4, 3)))
    (tmp_path / "d").mkdir()
    paths = {"srd": tmp_path / "srd.exr", "oidn": tmp_path / "oidn.exr", "dir": tmp_path / "d"}
    before = {p: p.read_bytes() for p in tmp_path.glob("*.exr")}
    argv = ["compose", "--srd", str(paths["srd"]), "--oidn", str(paths["oidn"])]
    argv += ["--out", str(tmp_path / "final.exr")]
    argv += [e.format(**paths) for e in extra]
    rc, by_argparse = cli_exit(argv)
    assert rc == 2 and by_argparse == ("exposure" in message)  # exposure: before any read
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert {p: p.read_bytes() for p in tmp_path.glob("*.exr")} == before  # nothing written


def test_compose_cli_writes_composed_exr_with_metadata_and_a_timing_json(tmp_path):
    rng = np.random.default_rng(3)
    srd, oidn = rng.uniform(0, 2, (5, 7, 3)), rng.uniform(0, 2, (5, 7, 3))
    exr.write_exr(tmp_path / "srd.exr", exr.unstack(srd, exr.COLOR), {})
    exr.write_exr(tmp_path / "oidn.exr", exr.unstack(oidn, exr.COLOR), {"scene": "s"})
    out, timing = tmp_path / "final.exr", tmp_path / "t" / "compose.json"
    argv = ["compose", "--srd", str(tmp_path / "srd.exr"), "--oidn", str(tmp_path / "oidn.exr")]
    argv += ["--domain", "display", "--exposure", "2", "--out", str(out), "--timing", str(timing)]
    assert main(argv) == 0
    np.testing.assert_allclose(exr.read_rgb(out), compose(srd, oidn, "display", 2.0), atol=1e-6)
    meta = exr.read_metadata(out)
    assert meta["compose_domain"] == "display" and meta["scene"] == "s"
    assert not any("seconds" in key for key in meta)
    recorded = json.loads(timing.read_text())
    assert recorded["stage"] == "compose" and recorded["compute_seconds"] > 0


def test_compose_cli_size_mismatch_exits_2_without_output(tmp_path, capsys):
    exr.write_rgb(tmp_path / "srd.exr", np.zeros((4, 4, 3)))
    exr.write_rgb(tmp_path / "oidn.exr", np.zeros((4, 5, 3)))
    out = tmp_path / "final.exr"
    argv = ["compose", "--srd", str(tmp_path / "srd.exr"), "--oidn", str(tmp_path / "oidn.exr")]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "srd.exr is 4×4" in err and "oidn.exr is 5×4" in err
    assert not out.exists()


@pytest.mark.parametrize("domain", DOMAINS)
def test_bands_of_rows_give_the_whole_frames_bits(domain):
    """compose works in bands (a 4K frame's float64 temporaries); the bits are the same."""
    from specdenoise.compose import BAND_ROWS, compose_pixels

    rng = np.random.default_rng(3)
    shape = (2 * BAND_ROWS + 7, 5, 3)
    srd = (rng.gamma(1.0, 1.0, shape) * rng.choice([1e-3, 1.0, 1e3], shape[:2] + (1,))).astype(
        np.float32
    )
    oidn = (srd * rng.uniform(0.5, 1.5, shape)).astype(np.float32)
    assert np.array_equal(compose(srd, oidn, domain, 0.7), compose_pixels(srd, oidn, domain, 0.7))


def test_the_default_domain_is_the_schemas(repo):
    """Code that reads the raw config YAML (the benchmarks) falls back to DEFAULT_DOMAIN
    where the config leaves ``denoise.compose_domain`` out, as the workflow falls back to
    the schema's default: the two must be one value."""
    schema = yaml.safe_load((repo / "workflow/schemas/config.schema.yaml").read_text())
    denoise = schema["properties"]["denoise"]["properties"]
    assert denoise["compose_domain"]["default"] == DEFAULT_DOMAIN
