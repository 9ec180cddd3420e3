import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from skimage.metrics import peak_signal_noise_ratio

from specdenoise import compose, exr, metrics
from specdenoise.__main__ import main
from specdenoise.errors import SpecdenoiseError

# The poster's eight (MSE, PSNR) pairs: MSE summed over R,G,B on 0–255 values.
POSTER_PAIRS = {
    "GT.L+Intel.C": (62.454, 34.946),
    "GT.L+SRd.C": (30.204, 38.101),
    "GT.C+Intel.L": (867.81, 23.518),
    "GT.C+SRd.L": (1002.680, 22.890),
    "SRd": (1029.242, 22.776),
    "Intel": (921.562, 23.256),
    "OptiX": (10133.635, 12.844),
    "Final": (900.713, 23.356),
}


def smooth(h=24, w=32):
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
    return np.stack([0.2 + 0.6 * xx, 0.3 + 0.4 * yy, 0.5 - 0.3 * xx * yy], axis=-1).astype(
        np.float32
    )


@pytest.mark.parametrize("mse_sum3,psnr", POSTER_PAIRS.values(), ids=POSTER_PAIRS)
def test_poster_pairs_reproduced_to_three_decimals(mse_sum3, psnr):
    # Within one unit of the third decimal: the poster rounds most PSNRs and truncates two
    # (SRd: 22.7768 printed 22.776; Intel: 23.2568 printed 23.256).
    assert metrics.psnr_sum3(mse_sum3) == pytest.approx(psnr, abs=1e-3)
    # The same number with the standard formula needs the per-channel MSE (a third).
    assert metrics.psnr_from_mse(mse_sum3 / 3.0) == pytest.approx(psnr, abs=1e-3)
    # ...and the standard formula on the summed MSE is not the poster's convention.
    assert metrics.psnr_from_mse(mse_sum3) != pytest.approx(psnr, abs=1.0)


images8 = arrays(np.uint8, st.tuples(st.integers(1, 8), st.integers(1, 8), st.just(3)))


@settings(max_examples=60, deadline=None)
@given(images8, st.data())
def test_poster_psnr_equals_standard_per_channel_psnr(a, data):
    b = data.draw(arrays(np.uint8, a.shape))
    m, m3 = metrics.mse(a, b), metrics.mse_sum3(a, b)
    assert m3 == pytest.approx(3.0 * m, rel=1e-12, abs=1e-12)
    if m == 0.0:
        assert metrics.psnr_sum3(m3) == metrics.psnr_from_mse(m) == math.inf
    else:
        assert metrics.psnr_sum3(m3) == pytest.approx(metrics.psnr_from_mse(m), abs=1e-9)
        assert metrics.psnr_from_mse(m) == pytest.approx(
            peak_signal_noise_ratio(b, a, data_range=255), abs=1e-9
        )


def test_known_noise_gives_known_mse_and_ordering():
    ref = smooth()
    rng = np.random.default_rng(1)
    small = ref + rng.normal(0, 0.01, ref.shape).astype(np.float32)
    large = ref + rng.normal(0, 0.05, ref.shape).astype(np.float32)
    ms, ml = metrics.image_metrics(small, ref), metrics.image_metrics(large, ref)
    for key in ("mse", "mse_sum3", "relmse", "flip", "luma_mse", "chroma_mse"):
        assert ms[key] < ml[key], key
    assert ms["psnr"] > ml["psnr"] and ms["ssim"] > ml["ssim"]
    # relMSE of pure linear noise is σ²·mean(1/(y²+ε)).
    expected = np.mean(0.05**2 / (ref.astype(np.float64) ** 2 + metrics.RELMSE_EPSILON))
    assert ml["relmse"] == pytest.approx(expected, rel=0.1)


def test_identical_images_are_perfect():
    ref = smooth()
    m = metrics.image_metrics(ref, ref)
    assert m["mse"] == m["mse_sum3"] == m["relmse"] == m["flip"] == 0.0
    assert m["psnr"] == math.inf and m["ssim"] == pytest.approx(1.0)


def test_nonfinite_pixels_are_counted_and_cost():
    ref = smooth()
    broken = ref.copy()
    broken[:4, :4, 0] = np.nan
    broken[5, 5, 2] = np.inf
    m = metrics.image_metrics(broken, ref)
    assert m["nonfinite"] == 17
    assert all(math.isfinite(m[k]) for k in ("mse", "relmse", "flip", "chroma_mse"))
    assert m["relmse"] > 0 and m["mse"] > 0


def test_one_pixel_and_odd_sizes():
    ref = smooth(1, 1)
    m = metrics.image_metrics(ref * 0.5, ref)
    assert math.isnan(m["ssim"])  # no SSIM window fits a 1×1 image
    assert m["mse"] > 0 and math.isfinite(m["flip"])
    odd = smooth(5, 3)
    assert math.isfinite(metrics.image_metrics(odd * 0.9, odd)["ssim"])


def test_black_reference_and_huge_values_do_not_break_flip():
    black = np.zeros((8, 8, 3), np.float32)
    assert metrics.flip_hdr(black, black)[0] == 0.0
    assert metrics.flip_hdr(black + 0.5, black)[0] > 0.0
    huge = np.full((8, 8, 3), 1e6, np.float32)
    m = metrics.image_metrics(huge * 1.1, huge)
    assert m["mse"] == 0.0  # both clamp to white on the display
    assert m["relmse"] == pytest.approx(0.01, rel=1e-3) and m["flip"] > 0.0


def test_negative_values_clamped_for_flip_not_for_relmse():
    ref = smooth()
    neg = ref.copy()
    neg[..., 2] = -0.1
    clamped = ref.copy()
    clamped[..., 2] = 0.0
    assert metrics.flip_hdr(neg, ref)[0] == pytest.approx(metrics.flip_hdr(clamped, ref)[0])
    assert metrics.relmse(neg, ref) > metrics.relmse(clamped, ref)


@pytest.mark.parametrize("domain", ["linear", "display"])
def test_swaps_take_luma_from_one_source_and_chroma_from_the_other(tmp_path, domain):
    ref = smooth()
    other = ref[..., ::-1].copy()
    exr.write_rgb(tmp_path / "ref.exr", ref)
    exr.write_rgb(tmp_path / "other.exr", other)
    swapped = metrics.view_metrics(
        str(tmp_path / "ref.exr"), {"x": str(tmp_path / "other.exr")}, ["x"], 1.0, domain
    )
    # Y of the reference + U,V of x keeps (almost) only x's chroma error, and vice versa.
    # (Exactly only in the composition's own domain; the metrics are display-referred.)
    gt_l, gt_c = metrics.swap_names("x")
    x = swapped["x"]
    assert swapped[gt_l]["luma_mse"] < 0.05 * x["luma_mse"]
    assert swapped[gt_l]["chroma_mse"] == pytest.approx(x["chroma_mse"], rel=0.5)
    assert swapped[gt_c]["chroma_mse"] < 0.05 * x["chroma_mse"]
    assert swapped[gt_c]["luma_mse"] == pytest.approx(x["luma_mse"], rel=0.5)


def test_cli_writes_json_with_swaps(tmp_path):
    ref = smooth()
    exr.write_rgb(tmp_path / "ref.exr", ref)
    exr.write_rgb(tmp_path / "x.exr", ref * 0.8)
    out = tmp_path / "m.json"
    rc = main(
        [
            "metrics",
            "--reference",
            str(tmp_path / "ref.exr"),
            "--image",
            f"x={tmp_path / 'x.exr'}",
            "--swap",
            "x",
            "--scene",
            "s",
            "--view",
            "v000",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    data = json.loads(out.read_text())
    assert set(data["methods"]) == {"x", "gt_l+x_c", "gt_c+x_l", "gt_l+x_chromaticity"}
    assert set(data["methods"]["x"]) == set(metrics.METRICS) | {"tiles"}
    # x is the reference darkened: its chroma (a ratio-free U,V scaled by 0.8) differs less than its luma.
    assert data["methods"]["gt_c+x_l"]["luma_mse"] > data["methods"]["gt_l+x_c"]["luma_mse"]
    # Its chromaticity is the reference's: that swap is the reference, the linear one is not.
    assert data["methods"]["gt_l+x_chromaticity"]["mse"] == pytest.approx(0.0, abs=1e-9)
    assert data["methods"]["gt_l+x_c"]["mse"] > 0
    assert data["compose_domain"] == compose.DEFAULT_DOMAIN


def test_size_mismatch_names_the_file(tmp_path, capsys):
    exr.write_rgb(tmp_path / "ref.exr", smooth())
    exr.write_rgb(tmp_path / "small.exr", smooth(4, 4))
    with pytest.raises(SpecdenoiseError, match="small.exr"):
        metrics.view_metrics(str(tmp_path / "ref.exr"), {"x": str(tmp_path / "small.exr")}, [], 1.0)
    rc = main(
        [
            "metrics",
            "--reference",
            str(tmp_path / "ref.exr"),
            "--image",
            f"x={tmp_path / 'small.exr'}",
            "--scene",
            "s",
            "--view",
            "v",
            "--out",
            str(tmp_path / "m.json"),
        ]
    )
    assert rc == 2 and not (tmp_path / "m.json").exists()


def test_dual_reference_estimate_removes_the_references_own_noise():
    rng = np.random.default_rng(3)
    truth = rng.uniform(1.0, 2.0, (96, 128, 3))
    # Two independent noisy halves (5-10 % relative noise, like a converged reference; the
    # estimator's denominator comes from their mean), and a test image with less error.
    a = truth + rng.normal(0.0, 0.1, truth.shape)
    b = truth + rng.normal(0.0, 0.1, truth.shape)
    x = truth + rng.normal(0.0, 0.05, truth.shape)
    ref = (a + b) / 2
    against_ref = metrics.image_metrics(x, ref, halves=(a, b))
    # what the metric should be: the error against the truth, denominators as the estimator's
    eps = metrics.RELMSE_EPSILON
    true_relmse = float(np.mean((x - truth) ** 2 / (ref**2 + eps)))
    # the plain estimate carries the reference's own variance (0.1² / 2 = 2 × 0.05²) ...
    assert against_ref["relmse"] > 2.5 * true_relmse
    # ... the dual one does not (within its sampling error: a few percent here)
    assert against_ref["relmse_dual"] == pytest.approx(true_relmse, rel=0.1)
    yuv = metrics.color.rgb_to_yuv
    denominator = yuv(ref)[..., 0] ** 2 + eps
    true_chroma = float(np.mean(np.sum((yuv(x) - yuv(truth))[..., 1:] ** 2, -1) / denominator))
    assert against_ref["chroma_relmse"] > 2.5 * true_chroma
    assert against_ref["chroma_relmse_dual"] == pytest.approx(true_chroma, rel=0.1)
    assert len(against_ref["tiles"]["chroma_relmse_dual"]) == 6 * 8  # 16-px tiles of 96×128


def test_dual_reference_display_estimates_remove_the_references_own_noise():
    rng = np.random.default_rng(5)
    # Linear values inside the display range (no clamping), noise of several 8-bit levels.
    truth = rng.uniform(0.2, 0.6, (96, 128, 3))
    a, b = (truth * (1 + rng.normal(0.0, 0.04, truth.shape)) for _ in range(2))
    x = truth * (1 + rng.normal(0.0, 0.03, truth.shape))
    ref = (a + b) / 2
    m = metrics.image_metrics(x, ref, halves=(a, b))
    display = metrics.color.tonemap
    true_mse = float(np.mean((display(x) * 255 - display(truth) * 255) ** 2))
    uv = lambda im: metrics.color.rgb_to_yuv(display(im))[..., 1:]
    true_chroma = float(np.mean(np.sum((uv(x) - uv(truth)) ** 2, -1)))
    # the plain estimates carry the reference's own variance (0.04² / 2 = 0.9 × 0.03²) ...
    assert m["mse"] > 1.6 * true_mse and m["chroma_mse"] > 1.6 * true_chroma
    # ... the dual ones do not (sampling error and 8-bit rounding: a few percent)
    assert m["mse_dual"] == pytest.approx(true_mse, rel=0.1)
    assert m["chroma_mse_dual"] == pytest.approx(true_chroma, rel=0.1)
    assert len(m["tiles"]["chroma_mse_dual"]) == len(m["tiles"]["mse_dual"]) == 6 * 8
    # without halves there are no dual figures
    assert "mse_dual" not in metrics.image_metrics(x, ref)


def test_tiles_average_to_the_image_metric():
    rng = np.random.default_rng(4)
    ref = rng.uniform(0.0, 1.0, (40, 56, 3)).astype(np.float32)  # partial edge tiles
    x = (ref + rng.normal(0.0, 0.05, ref.shape)).astype(np.float32)
    m = metrics.image_metrics(x, ref)
    from specdenoise.stats import tile_means

    assert len(m["tiles"]["mse"]) == tile_means(np.ones((40, 56))).size == 3 * 4
    # a pixel-weighted mean of the tile means is the image's mean
    sizes = np.outer([16, 16, 8], [16, 16, 16, 8]).ravel()
    assert np.average(m["tiles"]["mse"], weights=sizes) == pytest.approx(m["mse"], rel=1e-9)
    assert np.average(m["tiles"]["chroma_mse"], weights=sizes) == pytest.approx(
        m["chroma_mse"], rel=1e-9
    )


@pytest.mark.parametrize(
    ("out", "extra", "message"),
    [
        ("{ref}", [], "is the --reference input; refusing to overwrite an input"),
        ("{x}", [], "is the --image x input"),
        ("{file}/m.json", [], "file is a file, not a directory"),
        ("m.json", ["--exposure", "nan"], "--exposure: must be a finite number > 0, got nan"),
        ("m.json", ["--exposure", "-2"], "--exposure: must be a finite number > 0, got -2"),
    ],
)
def test_cli_refuses_bad_exposure_and_outputs_it_cannot_or_must_not_write(
    tmp_path, capsys, cli_exit, out, extra, message
):
    exr.write_rgb(tmp_path / "ref.exr", smooth())
    exr.write_rgb(tmp_path / "x.exr", smooth() * 0.8)
    (tmp_path / "file").write_text("not a folder")
    paths = {"ref": tmp_path / "ref.exr", "x": tmp_path / "x.exr", "file": tmp_path / "file"}
    before = {p: p.read_bytes() for p in tmp_path.iterdir()}
    argv = ["metrics", "--reference", str(paths["ref"]), "--image", f"x={paths['x']}"]
    argv += ["--scene", "s", "--view", "v", "--out", str(tmp_path / out.format(**paths)), *extra]
    rc, by_argparse = cli_exit(argv)
    assert rc == 2 and by_argparse == ("exposure" in message)  # exposure: before any read
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err and "Traceback" not in err, err
    assert {p: p.read_bytes() for p in tmp_path.iterdir()} == before  # nothing written
