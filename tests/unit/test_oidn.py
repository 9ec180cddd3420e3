"""OIDN: the luminance-preserving gamut map, denoising, the CLI, the OptiX probe."""

import json
import logging
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from specdenoise import color, exr, oidn
from specdenoise.__main__ import main
from specdenoise.oidn import denoise_oidn, into_nonnegative_gamut

pixels = st.integers(1, 40).flatmap(
    lambda n: arrays(np.float32, (1, n, 3), elements=st.floats(-50, 1e6, width=32))
)


@settings(max_examples=80, deadline=None)
@given(pixels)
def test_gamut_map_keeps_luminance_and_removes_negatives(rgb):
    mapped = into_nonnegative_gamut(rgb)
    y = color.luminance(rgb)
    assert mapped.min() >= 0
    positive = y > 0
    np.testing.assert_allclose(color.luminance(mapped)[positive], y[positive], rtol=1e-5, atol=1e-5)
    assert np.all(mapped[~positive] == 0)
    inside = (rgb >= 0).all(axis=-1)
    np.testing.assert_allclose(mapped[inside], rgb[inside], rtol=1e-6)


def test_gamut_map_only_desaturates_toward_gray():
    rgb = np.array([[[1.0, 0.2, -0.3]]], np.float32)
    mapped = into_nonnegative_gamut(rgb)[0, 0]
    y = color.luminance(rgb)[0, 0]
    assert mapped[2] == pytest.approx(0.0, abs=1e-7)
    # Same direction from gray, shorter: mapped − Y = t·(rgb − Y) with 0 < t < 1.
    t = (mapped - y) / (rgb[0, 0] - y)
    assert np.allclose(t, t[0], atol=1e-6) and 0 < t[0] < 1


def noisy_constant(value=0.5, shape=(48, 64), sigma=0.2, seed=0):
    rng = np.random.default_rng(seed)
    clean = np.full((*shape, 3), value, np.float32)
    return clean, (clean + rng.normal(0, sigma, clean.shape)).astype(np.float32)


def test_oidn_removes_most_of_the_noise_and_keeps_the_level():
    clean, noisy = noisy_constant()
    out, seconds = denoise_oidn(noisy)
    assert out.shape == noisy.shape and out.dtype == np.float32 and seconds > 0
    assert np.mean((out - clean) ** 2) < np.mean((noisy - clean) ** 2) / 4
    assert float(out.mean()) == pytest.approx(0.5, rel=0.05)


def test_oidn_with_albedo_and_normal_runs_and_denoises():
    clean, noisy = noisy_constant()
    albedo = np.full_like(noisy, 0.7)
    normal = np.zeros_like(noisy)
    normal[..., 2] = 1.0
    out, _ = denoise_oidn(noisy, albedo, normal, quality="fast")
    assert np.mean((out - clean) ** 2) < np.mean((noisy - clean) ** 2) / 4


def test_oidn_input_with_nan_inf_gives_finite_output_and_a_warning(caplog):
    clean, noisy = noisy_constant()
    noisy[5, 5, 0], noisy[10, 10, :], noisy[20, 30, 2] = np.nan, np.inf, -np.inf
    with caplog.at_level(logging.WARNING):
        out, _ = denoise_oidn(noisy, source="n.exr")
    assert np.isfinite(out).all()
    assert "n.exr color: 1 NaN, 3 +Inf, 1 -Inf" in caplog.text
    # No blob where the +Inf pixel was (a large finite cap would leave one).
    assert float(out[5:16, 5:16].mean()) == pytest.approx(0.5, abs=0.05)
    assert (
        np.mean((out - clean) ** 2)
        < np.mean((np.nan_to_num(noisy, posinf=0.0, neginf=0.0) - clean) ** 2) / 4
    )


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (5, 1), (3, 2), (17, 9)])
def test_oidn_odd_sizes(shape):
    out, _ = denoise_oidn(np.full((*shape, 3), 0.3, np.float32))
    assert out.shape == (*shape, 3) and np.isfinite(out).all()


def test_oidn_hdr_1e6_and_all_negative_input():
    out, _ = denoise_oidn(np.full((8, 8, 3), 1e6, np.float32))
    assert float(out.mean()) == pytest.approx(1e6, rel=0.01)
    out, _ = denoise_oidn(np.full((8, 8, 3), -1.0, np.float32))  # Y < 0: black, not an error
    assert np.isfinite(out).all() and np.abs(out).max() < 1e-3


def fresh_filter_output(*args, **kwargs):
    """OIDN's output from a filter made for this call alone."""
    oidn.release_filter()
    out, _ = denoise_oidn(*args, **kwargs)
    oidn.release_filter()
    return out


def test_frames_of_one_size_share_oidns_filter_and_get_its_fresh_output():
    """The kept filter (made once, its scratch memory reused) gives each frame the bits
    a filter of its own gives; a frame's output is its own array, which the next frame
    does not overwrite."""
    frames = [noisy_constant(value=v, seed=s)[1] for v, s in ((0.5, 0), (2.0, 1), (0.1, 2))]
    expected = [fresh_filter_output(f) for f in frames]
    first, _ = denoise_oidn(frames[0])
    kept = oidn._retained["rt"].handle
    later = [denoise_oidn(f)[0] for f in frames[1:]]
    assert oidn._retained["rt"].handle is kept
    for out, want in zip([first, *later], expected, strict=True):
        assert np.array_equal(out, want)
    # With a memory bound (OIDN then tiles), a kept filter gives the same bits too.
    assert np.array_equal(denoise_oidn(frames[1], max_memory_mb=256)[0], expected[1])


def test_threads_sharing_the_kept_filter_each_get_their_frames_output():
    frames = [noisy_constant(value=0.2 + v, shape=(64, 96), seed=v)[1] for v in range(6)]
    expected = [fresh_filter_output(f) for f in frames]
    with ThreadPoolExecutor(3) as pool:
        outputs = list(pool.map(lambda f: denoise_oidn(f)[0], frames))
    for out, want in zip(outputs, expected, strict=True):
        assert np.array_equal(out, want)


def test_another_size_aux_set_or_quality_gets_a_new_filter():
    _, noisy = noisy_constant()
    albedo = np.full_like(noisy, 0.7)
    cases = [((noisy[:20, :33],), {}), ((noisy, albedo), {}), ((noisy,), {"quality": "fast"})]
    for args, kwargs in cases:
        expected = fresh_filter_output(*args, **kwargs)
        denoise_oidn(noisy)  # a kept filter of the default kind
        default = oidn._retained["rt"].handle
        out, _ = denoise_oidn(*args, **kwargs)
        assert oidn._retained["rt"].handle is not default
        assert np.array_equal(out, expected), (args[0].shape, len(args), kwargs)


def test_oidn_argument_errors():
    x = np.zeros((2, 2, 3), np.float32)
    with pytest.raises(ValueError, match="quality"):
        denoise_oidn(x, quality="best")
    with pytest.raises(ValueError, match="albedo"):
        denoise_oidn(x, normal=x)


def test_denoise_cli_oidn_writes_exr_with_its_quality_and_a_timing_json(tmp_path):
    _, noisy = noisy_constant(shape=(12, 20))
    src = tmp_path / "noisy.exr"
    exr.write_exr(src, exr.unstack(noisy, exr.COLOR), {"scene": "box", "spp": 64})
    aux = tmp_path / "aux.exr"
    albedo = exr.unstack(np.full_like(noisy, 0.5), exr.ALBEDO)
    normal = exr.unstack(np.dstack([np.zeros((12, 20, 2)), np.ones((12, 20, 1))]), exr.NORMAL)
    exr.write_exr(aux, {**albedo, **normal, "Z": np.ones((12, 20))})
    out = tmp_path / "oidn.exr"
    argv = ["denoise", "--method", "oidn", "--color", str(src), "--aux", str(aux), "--oidn-aux"]
    timing = tmp_path / "oidn.json"
    argv += ["--threads", "1", "--quality", "fast", "--out", str(out), "--timing", str(timing)]
    assert main(argv) == 0
    meta = exr.read_metadata(out)
    assert meta["method"] == "oidn" and meta["oidn_quality"] == "fast"
    assert not any("seconds" in key for key in meta)  # the EXR stays byte-stable
    assert exr.read_rgb(out).shape == (12, 20, 3)
    recorded = json.loads(timing.read_text())
    assert recorded["stage"] == "denoise_oidn"
    assert recorded["compute_seconds"] == recorded["parts"]["oidn_seconds"] > 0


def test_denoise_cli_imports_no_torch(tmp_path, cli_loads_torch):
    """The inference path (`specdenoise denoise --method oidn`) never loads torch."""
    rgb = np.random.default_rng(0).uniform(0.0, 1.0, (12, 16, 3)).astype(np.float32)
    exr.write_exr(tmp_path / "c.exr", exr.unstack(rgb, exr.COLOR))
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--method", "oidn"]
    argv += ["--out", str(tmp_path / "o.exr"), "--threads", "1"]
    assert cli_loads_torch(argv) == (0, False)
    import torch  # noqa: F401  (and torch still imports normally afterwards, in this process)

    assert np.all(np.isfinite(denoise_oidn(rgb)[0]))
