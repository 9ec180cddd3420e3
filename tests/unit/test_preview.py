"""Scene previews: one PNG, noisy beside reference, bad input refused without output."""

from __future__ import annotations

import numpy as np
import pytest

from specdenoise import exr
from specdenoise.__main__ import main
from specdenoise.errors import SpecdenoiseError
from specdenoise.preview import make_preview


def write(path, rgb, spp):
    exr.write_exr(path, exr.unstack(np.asarray(rgb, dtype=np.float32), exr.COLOR), {"spp": spp})
    return path


@pytest.fixture
def pair(tmp_path):
    rng = np.random.default_rng(0)
    reference = np.full((6, 8, 3), 0.4, dtype=np.float32)
    noisy = reference + rng.normal(0, 0.3, reference.shape).astype(np.float32)
    noisy[0, 0] = [np.nan, np.inf, -1.0]  # broken and out-of-gamut pixels must not crash
    noisy[0, 1] = 1e6
    return write(tmp_path / "noisy.exr", noisy, 16), write(
        tmp_path / "reference.exr", reference, 2048
    )


def test_preview_is_a_png_wider_than_tall(tmp_path, pair):
    from PIL import Image

    out = tmp_path / "previews" / "scene.png"
    make_preview("scene", *pair, exposure=1.5, out=out)
    image = np.array(Image.open(out))
    assert image.shape[1] > 1.5 * image.shape[0]
    # Two different panels: the noisy half is not the reference half.
    half = image.shape[1] // 2
    assert not np.array_equal(image[:, :half], image[:, half:])


def test_one_pixel_images(tmp_path):
    noisy = write(tmp_path / "n.exr", np.ones((1, 1, 3)), 4)
    reference = write(tmp_path / "r.exr", np.zeros((1, 1, 3)), 8)
    make_preview("tiny", noisy, reference, 1.0, tmp_path / "tiny.png")
    assert (tmp_path / "tiny.png").stat().st_size > 0


def test_size_mismatch_is_one_clear_error_and_no_output(tmp_path, pair):
    other = write(tmp_path / "small.exr", np.zeros((3, 3, 3)), 8)
    out = tmp_path / "x.png"
    with pytest.raises(SpecdenoiseError, match="small.exr"):
        make_preview("scene", pair[0], other, 1.0, out)
    assert not out.exists() and not list(tmp_path.glob(".x.png*"))


def test_cli_bad_exposure_exits_2(tmp_path, pair, capsys):
    rc = main(
        [
            "preview",
            "--scene",
            "s",
            "--noisy",
            str(pair[0]),
            "--reference",
            str(pair[1]),
            "--exposure",
            "0",
            "--out",
            str(tmp_path / "p.png"),
        ]
    )
    assert rc == 2
    assert "exposure" in capsys.readouterr().err
    assert not (tmp_path / "p.png").exists()
