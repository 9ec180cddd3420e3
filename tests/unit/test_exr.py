import os

import numpy as np
import OpenEXR
import pytest

from specdenoise import exr


def test_round_trip_named_channels(tmp_path):
    rng = np.random.default_rng(0)
    image = rng.normal(size=(5, 7, 7)).astype(np.float32) * 1e4
    path = tmp_path / "aux.exr"
    exr.write_exr(path, exr.unstack(image, exr.AUX), {"scene": "x", "spp": 4})
    back = exr.read_exr(path)
    assert sorted(back) == sorted(exr.AUX)
    np.testing.assert_array_equal(exr.stack(back, exr.AUX, path), image)
    assert exr.read_metadata(path) == {"scene": "x", "spp": 4}


def test_non_contiguous_views_are_written_correctly(tmp_path):
    # OpenEXR's writer ignores strides: rgb[..., 0] would come out scrambled.
    rgb = np.arange(4 * 6 * 3, dtype=np.float32).reshape(4, 6, 3)
    channels = {"R": rgb[..., 0], "G": rgb[..., 1], "B": rgb[..., 2]}
    exr.write_exr(tmp_path / "c.exr", channels)
    np.testing.assert_array_equal(exr.read_rgb(tmp_path / "c.exr"), rgb)
    # ...and the caller's dict still holds its own arrays.
    assert all(isinstance(v, np.ndarray) for v in channels.values())


def test_missing_channel_names_file_and_channel(tmp_path):
    path = tmp_path / "only_r.exr"
    exr.write_exr(path, {"R": np.zeros((2, 2))})
    with pytest.raises(exr.ExrError, match=r"only_r\.exr.*missing channel\(s\) G, B"):
        exr.read_rgb(path)


def test_unreadable_and_missing_files(tmp_path):
    bad = tmp_path / "bad.exr"
    bad.write_bytes(b"not an exr at all")
    with pytest.raises(exr.ExrError, match="bad.exr: not a readable EXR"):
        exr.read_exr(bad)
    with pytest.raises(exr.ExrError, match="nope.exr: no such file"):
        exr.read_exr(tmp_path / "nope.exr")


def test_failed_write_leaves_nothing_behind(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(OpenEXR, "File", broken)
    with pytest.raises(exr.ExrError, match=r"x.exr: cannot write \(disk full\)"):
        exr.write_exr(tmp_path / "x.exr", {"R": np.zeros((2, 2))})
    assert list(tmp_path.iterdir()) == []


def test_mismatched_channel_sizes_rejected(tmp_path):
    with pytest.raises(exr.ExrError, match="one size"):
        exr.write_exr(tmp_path / "x.exr", {"R": np.zeros((2, 2)), "G": np.zeros((3, 2))})
    assert not (tmp_path / "x.exr").exists()


def test_one_by_one_and_special_values(tmp_path):
    values = np.array([[np.nan]], dtype=np.float32), np.array([[np.inf]]), np.array([[-1e30]])
    exr.write_exr(tmp_path / "s.exr", dict(zip("RGB", values)))
    back = exr.read_rgb(tmp_path / "s.exr")
    assert back.shape == (1, 1, 3)
    assert (
        np.isnan(back[0, 0, 0])
        and np.isposinf(back[0, 0, 1])
        and back[0, 0, 2] == np.float32(-1e30)
    )


def test_outputs_get_ordinary_permissions(tmp_path):
    import os

    umask = os.umask(0o022)
    try:
        exr.write_exr(tmp_path / "p.exr", {"R": np.zeros((2, 2))})
    finally:
        os.umask(umask)
    assert (tmp_path / "p.exr").stat().st_mode & 0o777 == 0o644


def test_threads_change_no_byte_of_a_file(tmp_path):
    """OpenEXR (de)compresses chunks of 16 rows in parallel (``exr.set_threads``, which
    ``specdenoise denoise --threads`` sets): the file and what is read back are the
    same bytes as serially, for a frame of many chunks."""
    image = np.random.default_rng(3).normal(size=(203, 117, 7)).astype(np.float32)
    written = {}
    try:
        for threads in (1, 2, 0):
            exr.set_threads(threads)
            assert OpenEXR.global_thread_count() == (threads or os.cpu_count())
            path = tmp_path / f"t{threads}.exr"
            exr.write_exr(path, exr.unstack(image, exr.AUX))
            np.testing.assert_array_equal(exr.stack(exr.read_exr(path), exr.AUX, path), image)
            written[threads] = path.read_bytes()
    finally:
        OpenEXR.set_global_thread_count(0)  # the library's default, for the other tests
    assert written[2] == written[1] == written[0]


def test_a_missing_channel_error_stays_one_line_whatever_the_files_names():
    """A damaged header's channel name can hold a newline (found by the header fuzz)."""
    from specdenoise.exr import ExrError, stack

    plane = np.zeros((2, 2), np.float32)
    with pytest.raises(ExrError) as info:
        stack({"R": plane, "B": plane, "\n": plane, "x\ty": plane}, ("R", "G", "B"), "in.exr")
    message = str(info.value)
    assert len(message.splitlines()) == 1
    assert "missing channel(s) G" in message and "\\n" in message and "x\\ty" in message


def test_a_feature_named_by_its_layer_gets_the_usual_suffixes():
    assert exr.feature_channels("normal", "nn") == ("nn.X", "nn.Y", "nn.Z")
    assert exr.feature_channels("color", "beauty") == ("beauty.R", "beauty.G", "beauty.B")
    assert exr.feature_channels("albedo", "a.x, a.y, a.z") == ("a.x", "a.y", "a.z")
    assert exr.feature_channels("depth", "dd.T") == ("dd.T",)
    for feature, spec in [("depth", "dd.T,dd.U"), ("normal", "a,b"), ("normal", ""), ("uv", "uv")]:
        with pytest.raises(exr.ExrError):
            exr.feature_channels(feature, spec)


def test_likely_layers_are_the_other_layers_with_the_features_suffixes():
    channels = dict.fromkeys(
        ["R", "G", "B", "albedo.R", "albedo.G", "albedo.B", "beauty.R", "beauty.G", "beauty.B"]
        + ["nn.X", "nn.Y", "nn.Z", "half.X", "half.Y", "N.X", "N.Y", "N.Z", "dd.T"]
    )
    assert exr.likely_layers(channels, "color") == ["beauty"]  # not albedo: another feature's
    assert exr.likely_layers(channels, "normal") == ["nn"]  # not half (no Z), not N (the usual)
    assert exr.likely_layers(channels, "depth") == []
