import numpy as np
import pytest

from specdenoise import exr, figures
from specdenoise.__main__ import main


def test_most_chromatic_crop_finds_the_coloured_patch():
    ref = np.full((30, 40, 3), 0.5, np.float32)
    ref[18:28, 25:35] = (0.9, 0.1, 0.1)
    ys, xs = figures.most_chromatic_crop(ref, 1.0)
    assert ys.stop - ys.start == 10 and xs.stop - xs.start == 10
    assert (ys.start, xs.start) == (18, 25)


def test_crop_of_a_one_pixel_image():
    ys, xs = figures.most_chromatic_crop(np.ones((1, 1, 3), np.float32), 1.0)
    assert (ys, xs) == (slice(0, 1), slice(0, 1))


def test_error_maps_split_luma_and_chroma():
    ref = np.full((4, 4, 3), 0.5, np.float32)
    brighter = ref * 1.5  # grey stays grey: luma error only
    luma, chroma = figures.error_maps(brighter, ref, 1.0)
    assert luma.min() > 0.05 and chroma.max() < 1e-9
    tinted = ref.copy()
    tinted[..., 0] += 0.1
    tinted[..., 1] -= 0.1 * 0.2126 / 0.7152  # same luminance, shifted hue
    assert figures.error_maps(tinted, ref, 1.0)[1].min() > 0.01


@pytest.mark.parametrize("shape", [(32, 48), (1, 1), (5, 3)])
def test_figure_cli_writes_png_including_nan_and_tiny_images(tmp_path, shape):
    ref = np.random.default_rng(0).random((*shape, 3)).astype(np.float32)
    bad = ref.copy()
    bad[0, 0] = np.nan
    exr.write_rgb(tmp_path / "ref.exr", ref)
    exr.write_rgb(tmp_path / "a.exr", ref * 0.7)
    exr.write_rgb(tmp_path / "b.exr", bad)
    out = tmp_path / "fig.png"
    rc = main(
        [
            "figures",
            "--reference",
            str(tmp_path / "ref.exr"),
            "--image",
            f"a={tmp_path / 'a.exr'}",
            f"b={tmp_path / 'b.exr'}",
            "--title",
            "s/v000",
            "--out",
            str(out),
        ]
    )
    assert rc == 0 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_figure_size_mismatch_is_an_error(tmp_path, capsys):
    exr.write_rgb(tmp_path / "ref.exr", np.ones((4, 4, 3), np.float32))
    exr.write_rgb(tmp_path / "a.exr", np.ones((2, 4, 3), np.float32))
    rc = main(
        [
            "figures",
            "--reference",
            str(tmp_path / "ref.exr"),
            "--image",
            f"a={tmp_path / 'a.exr'}",
            "--out",
            str(tmp_path / "f.png"),
        ]
    )
    assert rc == 2 and "a.exr" in capsys.readouterr().err and not (tmp_path / "f.png").exists()


def test_figure_has_one_column_per_method_plus_the_reference_and_shows_the_images(tmp_path):
    from PIL import Image

    rng = np.random.default_rng(1)
    ref = rng.random((24, 32, 3)).astype(np.float32)
    widths = {}
    for count in (1, 3):
        images = {f"m{i}": ref * (0.5 + 0.1 * i) for i in range(count)}
        out = tmp_path / f"fig{count}.png"
        figures.view_figure(images, ref, 1.0, "s/v000", str(out))
        figure = np.array(Image.open(out).convert("RGB"))
        widths[count] = figure.shape[1]
        # Not a blank canvas: the images and error maps put many colors on it.
        assert len(np.unique(figure.reshape(-1, 3), axis=0)) > 500
    # 2.2 inches at 120 dpi per column: methods + the reference.
    assert widths[1] == 2 * 264 and widths[3] == 4 * 264
