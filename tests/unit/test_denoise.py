"""``specdenoise denoise`` on EXRs written by hand with OpenEXR, as another renderer would."""

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenEXR
import pytest

from specdenoise import color as colour
from specdenoise import exr
from specdenoise import oidn as oidn_module
from specdenoise.__main__ import main
from specdenoise.oidn import denoise_oidn

H, W = 24, 40


def write_by_hand(path, channels):
    """Write with OpenEXR directly (not our exr.py), PIZ, as a foreign renderer might."""
    header = {"compression": OpenEXR.PIZ_COMPRESSION, "type": OpenEXR.scanlineimage}
    payload = {n: np.ascontiguousarray(a, dtype=np.float32) for n, a in channels.items()}
    OpenEXR.File(header, payload).write(str(path))


def scene_channels(h=H, w=W, seed=0):
    """A noisy two-colour wall with its aux features, named as the OpenEXR convention says."""
    rng = np.random.default_rng(seed)
    base = np.where(np.arange(w)[None, :, None] < w // 2, [0.8, 0.3, 0.1], [0.1, 0.4, 0.9])
    clean = np.broadcast_to(base, (h, w, 3)).astype(np.float32)
    noisy = clean * rng.gamma(2.0, 0.5, (h, w, 1)).astype(np.float32)
    color = {"R": noisy[..., 0], "G": noisy[..., 1], "B": noisy[..., 2]}
    aux = {
        "albedo.R": clean[..., 0],
        "albedo.G": clean[..., 1],
        "albedo.B": clean[..., 2],
        "N.X": np.zeros((h, w)),
        "N.Y": np.zeros((h, w)),
        "N.Z": np.ones((h, w)),
        "Z": np.full((h, w), 3.0),
    }
    return clean, color, aux


def test_hand_written_exr_is_denoised_through_the_cli_subprocess(tmp_path, venv_env):
    clean, color, aux = scene_channels()
    src = tmp_path / "foreign.exr"
    write_by_hand(src, {**color, **aux})
    out, png = tmp_path / "out.exr", tmp_path / "out.png"
    cmd = [sys.executable, "-m", "specdenoise", "denoise", "--color", str(src), "--method", "oidn"]
    cmd += ["--out", str(out), "--preview", str(png), "--exposure", "1.5", "--threads", "1"]
    subprocess.run(cmd, check=True, env=venv_env, capture_output=True, timeout=120)
    denoised = exr.read_rgb(out)
    noisy = np.dstack([color["R"], color["G"], color["B"]])
    assert np.mean((denoised - clean) ** 2) < np.mean((noisy - clean) ** 2) / 4
    assert exr.read_metadata(out)["method"] == "oidn"
    from matplotlib.image import imread

    preview = imread(png)
    assert preview.shape[:2] == (H, W)


def oidn_aux_error_ratio(tmp_path) -> float:
    """OIDN's error with ``--oidn-aux`` (aux from a second file) over its error without."""
    clean, color, aux = scene_channels()
    write_by_hand(tmp_path / "color.exr", color)
    write_by_hand(tmp_path / "aux.exr", aux)
    argv = ["denoise", "--color", str(tmp_path / "color.exr"), "--aux", str(tmp_path / "aux.exr")]
    assert main([*argv, "--method", "oidn", "--oidn-aux", "--out", str(tmp_path / "a.exr")]) == 0
    assert main([*argv, "--method", "oidn", "--out", str(tmp_path / "plain.exr")]) == 0
    noisy = np.dstack([color["R"], color["G"], color["B"]])
    with_aux, plain = exr.read_rgb(tmp_path / "a.exr"), exr.read_rgb(tmp_path / "plain.exr")
    assert np.mean((with_aux - clean) ** 2) < np.mean((noisy - clean) ** 2) / 4
    return float(np.mean((with_aux - clean) ** 2) / np.mean((plain - clean) ** 2))


def test_oidn_aux_from_a_second_file(tmp_path):
    # Measured: the albedo and normal edges halve OIDN's error here (0.0025 vs 0.0056).
    assert oidn_aux_error_ratio(tmp_path) < 0.7


def test_an_ignored_aux_fails_the_aux_check(tmp_path, monkeypatch):
    """Mutation control: OIDN that drops its aux must not pass the test above."""
    from specdenoise import denoise as denoise_module

    real = denoise_module.denoise_oidn

    def without_aux(color, albedo=None, normal=None, **kw):
        return real(color, **kw)

    monkeypatch.setattr(denoise_module, "denoise_oidn", without_aux)
    assert oidn_aux_error_ratio(tmp_path) > 0.9


def test_final_takes_luminance_from_oidn_and_chroma_from_srd(tmp_path, untrained_srd):
    _, color, aux = scene_channels()
    src = tmp_path / "c.exr"
    write_by_hand(src, {**color, **aux})
    outs = {m: tmp_path / f"{m}.exr" for m in ("final", "srd", "oidn")}
    for method, out in outs.items():
        argv = ["denoise", "--color", str(src), "--model", str(untrained_srd), "--method", method]
        argv += ["--timing", str(out.with_suffix(".json"))]
        assert main([*argv, "--domain", "linear", "--threads", "1", "--out", str(out)]) == 0
    final, srd, oidn = (colour.rgb_to_yuv(exr.read_rgb(outs[m])) for m in ("final", "srd", "oidn"))
    np.testing.assert_allclose(final[..., 0], oidn[..., 0], atol=1e-5)
    np.testing.assert_allclose(final[..., 1:], srd[..., 1:], atol=1e-5)
    meta = exr.read_metadata(outs["final"])
    assert meta["method"] == "final" and meta["compose_domain"] == "linear"
    timing = json.loads(outs["final"].with_suffix(".json").read_text())
    parts = timing["parts"]
    assert set(parts) == {"srd_seconds", "oidn_seconds", "compose_seconds"}
    assert timing["compute_seconds"] == pytest.approx(sum(parts.values()))


def test_the_color_file_named_again_as_aux_is_read_once(tmp_path, monkeypatch):
    from specdenoise import denoise as denoise_module

    _, color, aux = scene_channels()
    write_by_hand(tmp_path / "c.exr", {**color, **aux})
    features = ("color", "albedo", "normal", "depth")
    alone = denoise_module.read_inputs(str(tmp_path / "c.exr"), None, features)
    reads = []
    real = denoise_module.exr.read_exr
    monkeypatch.setattr(denoise_module.exr, "read_exr", lambda p: reads.append(p) or real(p))
    # Another spelling of the same file still counts as the same file.
    again = denoise_module.read_inputs(str(tmp_path / "c.exr"), f"{tmp_path}/./c.exr", features)
    assert len(reads) == 1
    assert set(again) == set(alone)
    for feature in features:
        np.testing.assert_array_equal(again[feature], alone[feature])
    # A second file is read.
    write_by_hand(tmp_path / "a.exr", aux)
    denoise_module.read_inputs(str(tmp_path / "c.exr"), str(tmp_path / "a.exr"), features)
    assert len(reads) == 3


def test_srd_method_matches_the_model_and_reads_aux_from_a_second_file(tmp_path, untrained_srd):
    from specdenoise.infer import load_srd

    _, color, aux = scene_channels()
    write_by_hand(tmp_path / "c.exr", color)
    write_by_hand(tmp_path / "a.exr", aux)
    out = tmp_path / "srd.exr"
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--aux", str(tmp_path / "a.exr")]
    assert main([*argv, "--model", str(untrained_srd), "--method", "srd", "--out", str(out)]) == 0
    model = load_srd(untrained_srd, threads=1)
    inputs = exr.read_features(tmp_path / "a.exr", ("albedo", "normal", "depth"))
    inputs["color"] = exr.read_rgb(tmp_path / "c.exr")
    inputs["oidn"] = denoise_oidn(inputs["color"])[0]
    expected = model.denoise(inputs)
    np.testing.assert_allclose(exr.read_rgb(out), expected, rtol=1e-5, atol=1e-6)
    assert np.abs(expected - inputs["oidn"]).max() > 1e-3  # the model does change its guide
    # A precomputed OIDN output (the workflow's oidn.exr) gives the same result.
    exr.write_exr(tmp_path / "o.exr", exr.unstack(inputs["oidn"], exr.COLOR))
    again = tmp_path / "srd_again.exr"
    argv += ["--oidn", str(tmp_path / "o.exr")]
    assert main([*argv, "--model", str(untrained_srd), "--method", "srd", "--out", str(again)]) == 0
    np.testing.assert_allclose(exr.read_rgb(again), expected, rtol=1e-6, atol=1e-7)


def test_oidns_kept_filter_is_freed_for_srd_where_the_budget_cannot_hold_both(untrained_srd):
    """A memory budget that the process, OIDN's kept scratch and SRd's need (its
    memory_mb) would exceed frees the filter before SRd runs, as does a last frame
    (keep_oidn_filter=False); the outputs do not change."""
    from specdenoise.denoise import denoise_image, resident_mb
    from specdenoise.infer import load_srd

    model = load_srd(untrained_srd, threads=1)
    _, color, aux = scene_channels()
    inputs = {"color": exr.stack(color, exr.COLOR, "c")}
    inputs |= {
        f: exr.stack(aux, exr.FEATURE_CHANNELS[f], "a") for f in ("albedo", "normal", "depth")
    }
    room = resident_mb() + model.memory_mb(*inputs["color"].shape[:2]) + 1024
    outputs = []
    for budget, keep, kept in (
        (0, True, True),
        (room, True, True),
        (1, True, False),
        (0, False, False),
    ):
        out, _ = denoise_image(inputs, "final", model, max_memory_mb=budget, keep_oidn_filter=keep)
        outputs.append(out)
        assert ("rt" in oidn_module._retained) is kept, (budget, keep)
    assert all(np.array_equal(outputs[0], out) for out in outputs[1:])


def test_frames_in_one_process_are_the_bytes_of_one_process_each(tmp_path, untrained_srd):
    """Several --color inputs (an animation's frames, of two sizes, aux in their own
    files): each output, preview and timing as if its frame had been denoised alone."""
    frames = []
    for i, (h, w) in enumerate([(H, W), (17, 23), (H, W)]):
        _, color, aux = scene_channels(h, w, seed=i)
        write_by_hand(tmp_path / f"c{i}.exr", color)
        write_by_hand(tmp_path / f"a{i}.exr", aux)
        frames.append(i)
    common = ["denoise", "--model", str(untrained_srd), "--method", "final", "--threads", "1"]

    def paths(kind, i, suffix=".exr"):
        return str(tmp_path / f"{kind}{i}{suffix}")

    batch = [*common, "--color", *(paths("c", i) for i in frames)]
    batch += ["--aux", *(paths("a", i) for i in frames), "--out", *(paths("b", i) for i in frames)]
    batch += ["--preview", *(paths("b", i, ".png") for i in frames)]
    batch += ["--timing", *(paths("b", i, ".json") for i in frames)]
    assert main(batch) == 0
    for i in frames:
        alone = [*common, "--color", paths("c", i), "--aux", paths("a", i), "--out", paths("s", i)]
        assert main([*alone, "--preview", paths("s", i, ".png")]) == 0
        for suffix in (".exr", ".png"):
            assert (
                Path(paths("b", i, suffix)).read_bytes() == Path(paths("s", i, suffix)).read_bytes()
            )
        timing = json.loads(Path(paths("b", i, ".json")).read_text())
        assert timing["stage"] == "denoise_final" and timing["compute_seconds"] > 0


def test_out_dir_names_each_output_as_its_input(tmp_path):
    """``--out-dir``: the outputs of frames from two folders, named as their inputs, are
    the bytes that ``--out`` with those paths gives."""
    for i, folder in enumerate(("shot1", "shot2")):
        (tmp_path / folder).mkdir()
        write_by_hand(tmp_path / folder / f"f{i}.exr", scene_channels(seed=i)[1])
    (tmp_path / "out").mkdir()
    colors = [str(tmp_path / "shot1" / "f0.exr"), str(tmp_path / "shot2" / "f1.exr")]
    common = ["denoise", "--method", "oidn", "--threads", "1", "--color", *colors]
    assert main([*common, "--out-dir", str(tmp_path / "out")]) == 0
    assert main([*common, "--out", str(tmp_path / "a0.exr"), str(tmp_path / "a1.exr")]) == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["f0.exr", "f1.exr"]
    for i in range(2):
        assert (tmp_path / "out" / f"f{i}.exr").read_bytes() == (
            tmp_path / f"a{i}.exr"
        ).read_bytes()


def test_a_frame_that_fails_stops_the_command_after_complete_outputs(tmp_path, capsys):
    """A second frame that exists but is no EXR: one error line naming it; the first
    frame's output is complete, the second has none, no temporary file is left."""
    _, color, aux = scene_channels()
    write_by_hand(tmp_path / "c0.exr", {**color, **aux})
    (tmp_path / "c1.exr").write_bytes(b"not an EXR")
    argv = ["denoise", "--method", "oidn", "--threads", "1"]
    argv += ["--color", str(tmp_path / "c0.exr"), str(tmp_path / "c1.exr")]
    line = run_failing([*argv, "--out", str(tmp_path / "o0.exr"), str(tmp_path / "o1.exr")], capsys)
    assert "c1.exr: not a readable EXR file" in line
    assert np.isfinite(exr.read_rgb(tmp_path / "o0.exr")).all()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c0.exr", "c1.exr", "o0.exr"]


def test_feature_the_model_needs_is_missing(tmp_path, capsys, untrained_srd):
    _, color, aux = scene_channels()
    write_by_hand(tmp_path / "c.exr", color)
    out = tmp_path / "out.exr"
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--model", str(untrained_srd)]
    line = run_failing([*argv, "--out", str(out)], capsys)
    assert "c.exr: missing channel(s) albedo.R, albedo.G, albedo.B" in line
    assert "'albedo' feature" in line and "pass --aux" in line and not out.exists()
    del aux["Z"]
    write_by_hand(tmp_path / "a.exr", aux)
    line = run_failing([*argv, "--aux", str(tmp_path / "a.exr"), "--out", str(out)], capsys)
    assert "a.exr: missing channel(s) Z" in line and "'depth' feature" in line
    assert "--no-depth runs SRd without it" in line
    assert "pass --aux" not in line and not out.exists()


def test_no_depth_gives_srd_a_constant_depth(tmp_path, untrained_srd, caplog):
    _, color, aux = scene_channels()
    without = {k: v for k, v in aux.items() if k != "Z"}
    write_by_hand(tmp_path / "flat.exr", {**color, **without, "Z": np.full((H, W), 7.5)})
    write_by_hand(tmp_path / "none.exr", {**color, **without})
    argv = ["denoise", "--model", str(untrained_srd), "--method", "srd", "--threads", "1"]
    assert (
        main([*argv, "--color", str(tmp_path / "flat.exr"), "--out", str(tmp_path / "a.exr")]) == 0
    )
    with caplog.at_level(logging.WARNING):
        none = ["--color", str(tmp_path / "none.exr"), "--out", str(tmp_path / "b.exr")]
        assert main([*argv, *none, "--no-depth"]) == 0
    assert "--no-depth" in caplog.text and "constant depth" in caplog.text
    # Any constant depth is the same input: the network sees depth over the image's largest.
    np.testing.assert_array_equal(
        exr.read_rgb(tmp_path / "b.exr"), exr.read_rgb(tmp_path / "a.exr")
    )
    # A depth that varies is another input: the equality above is not the model ignoring it.
    ramp = np.broadcast_to(np.linspace(1.0, 9.0, W, dtype=np.float32), (H, W))
    write_by_hand(tmp_path / "ramp.exr", {**color, **without, "Z": ramp})
    assert (
        main([*argv, "--color", str(tmp_path / "ramp.exr"), "--out", str(tmp_path / "c.exr")]) == 0
    )
    assert not np.array_equal(exr.read_rgb(tmp_path / "c.exr"), exr.read_rgb(tmp_path / "a.exr"))


def test_no_depth_and_a_depth_channel_are_one_or_the_other(tmp_path, capsys, untrained_srd):
    _, color, aux = scene_channels()
    write_by_hand(tmp_path / "c.exr", {**color, **aux})
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--model", str(untrained_srd)]
    argv += ["--no-depth", "--channels", "depth=Z", "--out", str(tmp_path / "o.exr")]
    line = run_failing(argv, capsys)
    assert "--no-depth and --channels depth" in line and not (tmp_path / "o.exr").exists()


def run_failing(argv, capsys):
    """Run the CLI expecting exit code 2; return its single stderr line."""
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def renamed_as_mitsuba_writes(aux):
    """The aux channels as Mitsuba's ``aov`` integrator names them for
    ``albedo:albedo,nn:sh_normal,dd:depth``."""
    names = {"N.X": "nn.X", "N.Y": "nn.Y", "N.Z": "nn.Z", "Z": "dd.T"}
    return {names.get(n, n): a for n, a in aux.items()}


def test_channels_named_otherwise_are_read_as_the_usual_ones(tmp_path, untrained_srd):
    _, color, aux = scene_channels()
    write_by_hand(tmp_path / "usual.exr", {**color, **aux})
    # Also the color in a layer, as a renderer with several passes writes it.
    layered = {f"beauty.{n}": a for n, a in color.items()}
    write_by_hand(tmp_path / "other.exr", {**layered, **renamed_as_mitsuba_writes(aux)})
    argv = ["denoise", "--model", str(untrained_srd), "--method", "srd", "--threads", "1"]
    assert (
        main([*argv, "--color", str(tmp_path / "usual.exr"), "--out", str(tmp_path / "a.exr")]) == 0
    )
    assert (
        main(
            [*argv, "--color", str(tmp_path / "other.exr"), "--out", str(tmp_path / "b.exr")]
            + ["--channels", "normal=nn", "--channels", "depth=dd.T"]
            + ["--channels", "color=beauty.R,beauty.G,beauty.B"]
        )
        == 0
    )
    np.testing.assert_array_equal(
        exr.read_rgb(tmp_path / "b.exr"), exr.read_rgb(tmp_path / "a.exr")
    )


def test_a_file_naming_a_feature_otherwise_gets_the_option_that_reads_it(
    tmp_path, capsys, untrained_srd
):
    _, color, aux = scene_channels()
    write_by_hand(tmp_path / "c.exr", {**color, **renamed_as_mitsuba_writes(aux)})
    out = tmp_path / "out.exr"
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--model", str(untrained_srd)]
    line = run_failing([*argv, "--out", str(out)], capsys)
    assert "missing channel(s) N.X, N.Y, N.Z" in line and not out.exists()
    assert "if layer nn holds them: --channels normal=nn" in line
    # Depth has no layer suffixes to tell it by: the file's channel list is the hint.
    line = run_failing([*argv, "--channels", "normal=nn", "--out", str(out)], capsys)
    assert "missing channel(s) Z" in line and "dd.T" in line and "--channels depth" not in line
    assert not out.exists()


def test_a_missing_feature_with_several_candidate_layers_lists_them(
    tmp_path, capsys, untrained_srd
):
    _, color, aux = scene_channels()
    renamed = renamed_as_mitsuba_writes(aux)
    positions = {f"P.{axis}": np.zeros((H, W)) for axis in "XYZ"}
    write_by_hand(tmp_path / "c.exr", {**color, **renamed, **positions})
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--model", str(untrained_srd)]
    line = run_failing([*argv, "--out", str(tmp_path / "o.exr")], capsys)
    assert (
        "name the layer that holds them, --channels normal=LAYER (layers with X/Y/Z: P, nn)" in line
    )


@pytest.mark.parametrize(
    "option, problem",
    [
        ("normal", "expected FEATURE=NAMES"),
        ("normals=nn", "unknown feature 'normals'"),
        ("normal=nn.X,nn.Y", "need 3 distinct channel name(s)"),
        ("normal=nn.X,nn.X,nn.Z", "need 3 distinct channel name(s)"),
        ("depth=dd.T,dd.U", "need 1 distinct channel name(s)"),
        ("albedo=", "need 3 distinct channel name(s)"),
    ],
)
def test_a_bad_channels_option_is_one_error_line(tmp_path, capsys, option, problem):
    _, color, _ = scene_channels()
    write_by_hand(tmp_path / "c.exr", color)
    out = tmp_path / "out.exr"
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--method", "oidn"]
    with pytest.raises(SystemExit) as exit_:  # argparse's own exit
        main([*argv, "--channels", option, "--out", str(out)])
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and problem in lines[0] and "--channels" in lines[0]
    assert not out.exists()


def test_a_feature_named_twice_must_name_the_same_channels(tmp_path, capsys):
    _, color, aux = scene_channels()
    write_by_hand(tmp_path / "c.exr", {**color, **aux})
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--method", "oidn", "--oidn-aux"]
    argv += ["--channels", "normal=N"]
    assert main([*argv, "--channels", "normal=N.X,N.Y,N.Z", "--out", str(tmp_path / "a.exr")]) == 0
    line = run_failing([*argv, "--channels", "normal=nn", "--out", str(tmp_path / "b.exr")], capsys)
    assert "normal named twice (N.X,N.Y,N.Z and nn.X,nn.Y,nn.Z)" in line
    assert not (tmp_path / "b.exr").exists()


@pytest.mark.parametrize("method", ["final", "srd"])
def test_model_is_required_for_srd_and_final(tmp_path, capsys, method):
    _, color, _ = scene_channels()
    write_by_hand(tmp_path / "c.exr", color)
    out = tmp_path / "out.exr"
    line = run_failing(
        ["denoise", "--color", str(tmp_path / "c.exr"), "--method", method, "--out", str(out)],
        capsys,
    )
    assert f"--method {method} needs --model" in line and not out.exists()


def test_missing_oidn_aux_feature_names_file_feature_and_hint(tmp_path, capsys):
    _, color, aux = scene_channels()
    write_by_hand(tmp_path / "c.exr", {**color, "albedo.R": aux["albedo.R"]})
    out = tmp_path / "out.exr"
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--method", "oidn", "--oidn-aux"]
    line = run_failing([*argv, "--out", str(out)], capsys)
    assert "c.exr: missing channel(s) albedo.G, albedo.B" in line
    assert "'albedo' feature" in line and "--aux" in line and not out.exists()


def test_size_mismatch_between_color_and_aux(tmp_path, capsys):
    _, color, _ = scene_channels()
    _, _, aux = scene_channels(h=H + 1)
    write_by_hand(tmp_path / "c.exr", color)
    write_by_hand(tmp_path / "a.exr", aux)
    out = tmp_path / "out.exr"
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--aux", str(tmp_path / "a.exr")]
    line = run_failing([*argv, "--method", "oidn", "--oidn-aux", "--out", str(out)], capsys)
    assert f"c.exr is {W}×{H}" in line and f"a.exr is {W}×{H + 1}" in line and not out.exists()


@pytest.mark.parametrize("failing", ["preview", "timing"])
def test_a_failed_preview_or_timing_write_leaves_no_output(tmp_path, capsys, monkeypatch, failing):
    """A write that fails while the outputs are written (a full disk) leaves none of them:
    the EXR, the PNG and the timing JSON are renamed into place only when all are written."""
    import errno

    import matplotlib.image

    def disk_full(*_args, **_kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    if failing == "preview":
        monkeypatch.setattr(matplotlib.image, "imsave", disk_full)
    else:
        monkeypatch.setattr(Path, "write_text", disk_full)
    _, color, _ = scene_channels()
    write_by_hand(tmp_path / "c.exr", color)
    paths = {"out": tmp_path / "out.exr", "preview": tmp_path / "p.png"}
    paths["timing"] = tmp_path / "t.json"
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--method", "oidn"]
    argv += [arg for key, path in paths.items() for arg in (f"--{key}", str(path))]
    line = run_failing(argv, capsys)
    assert line.endswith(f"{paths[failing]}: cannot write (No space left on device)")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.exr"]


@pytest.mark.parametrize("method", ["oidn", "srd", "final"])
def test_a_black_image_denoises_to_black(tmp_path, method, untrained_srd):
    """No light anywhere (zeros, or NaN made 0): every method returns exact zeros."""
    _, color, aux = scene_channels()
    black = {k: np.zeros_like(v) for k, v in color.items()}
    black["G"][3, 3] = np.nan
    write_by_hand(tmp_path / "c.exr", {**black, **aux})
    out = tmp_path / "out.exr"
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--method", method]
    model = [] if method == "oidn" else ["--model", str(untrained_srd)]
    assert main([*argv, *model, "--out", str(out)]) == 0
    assert not exr.read_rgb(out).any()


def test_an_output_name_that_is_not_utf8_is_refused(tmp_path, capsys):
    """The OpenEXR library takes names as UTF-8 text: a name of other bytes is refused up
    front (it gave the writer's ValueError as a traceback)."""
    _, color, _ = scene_channels()
    write_by_hand(tmp_path / "c.exr", color)
    out = os.fsdecode(os.path.join(os.fsencode(tmp_path), b"bad\xff.exr"))
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--method", "oidn", "--out", out]
    assert "the name is not valid UTF-8" in run_failing(argv, capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.exr"]


def test_nan_in_foreign_input_is_counted_and_output_finite(tmp_path, caplog):
    _, color, _ = scene_channels()
    color["G"] = color["G"].copy()
    color["G"][3, 3] = np.nan
    write_by_hand(tmp_path / "c.exr", color)
    out = tmp_path / "out.exr"
    assert (
        main(["denoise", "--color", str(tmp_path / "c.exr"), "--method", "oidn", "--out", str(out)])
        == 0
    )
    assert "c.exr color: 1 NaN" in caplog.text
    assert np.isfinite(exr.read_rgb(out)).all()


def test_help_lists_every_option(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["denoise", "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    for option in (
        "--color",
        "--aux",
        "--channels",
        "--no-depth",
        "--model",
        "--method",
        "--out",
        "--preview",
        "--exposure",
        "--domain",
        "--quality",
        "--oidn-aux",
        "--threads",
    ):
        assert option in text
    assert "albedo.R" in text and "N.X" in text


def test_broken_model_files_are_one_line(tmp_path, capsys, untrained_srd):
    import onnx

    _, color, aux = scene_channels()
    write_by_hand(tmp_path / "c.exr", {**color, **aux})
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--out", str(tmp_path / "o.exr")]
    (tmp_path / "empty.onnx").write_bytes(b"")
    line = run_failing([*argv, "--model", str(tmp_path / "empty.onnx")], capsys)
    assert "empty.onnx: not a loadable ONNX model" in line
    # metadata that disagrees with the graph: one feature fewer than the input has channels
    proto = onnx.load(str(untrained_srd))
    for entry in proto.metadata_props:
        if entry.key == "specdenoise:features":
            entry.value = '["color", "oidn", "albedo", "normal"]'
    onnx.save(proto, str(tmp_path / "wrong.onnx"))
    line = run_failing([*argv, "--model", str(tmp_path / "wrong.onnx")], capsys)
    assert "wrong.onnx: not a usable SRd model: input shape" in line and "need N×12×H×W" in line
    for entry in proto.metadata_props:
        if entry.key == "specdenoise:features":
            entry.value = '["color", "uv"]'
    onnx.save(proto, str(tmp_path / "unknown.onnx"))
    line = run_failing([*argv, "--model", str(tmp_path / "unknown.onnx")], capsys)
    assert "unknown feature" in line
    assert not (tmp_path / "o.exr").exists()


def test_a_model_that_emits_nan_is_an_error_not_a_nan_image(tmp_path, capsys, untrained_srd):
    from specdenoise.infer import SRd

    _, color, aux = scene_channels()
    write_by_hand(tmp_path / "c.exr", {**color, **aux})
    out = tmp_path / "o.exr"
    broken = SRd.run_network

    def nan_network(self, x):
        return broken(self, x) * np.float32(np.nan)

    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--model", str(untrained_srd)]
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(SRd, "run_network", nan_network)
        for method in ("srd", "final"):
            line = run_failing([*argv, "--method", method, "--out", str(out)], capsys)
            assert "non-finite" in line and "model is broken" in line
    assert not out.exists()


def test_exposure_must_be_finite_and_positive(tmp_path, capsys):
    _, color, _ = scene_channels()
    write_by_hand(tmp_path / "c.exr", color)
    argv = ["denoise", "--color", str(tmp_path / "c.exr"), "--method", "oidn", "--out"]
    for bad in ("inf", "0", "-1", "nan", "bright"):
        with pytest.raises(SystemExit) as exit_info:
            main([*argv, str(tmp_path / "o.exr"), "--exposure", bad])
        assert exit_info.value.code == 2
        assert "--exposure" in capsys.readouterr().err
    assert not (tmp_path / "o.exr").exists()


def test_output_keeps_the_windows_and_standard_attributes_of_the_input(tmp_path):
    """A crop rendered inside a larger frame keeps its placement; camera and colorimetry too."""
    _, color, _ = scene_channels(h=48, w=64)
    header = {
        "compression": OpenEXR.PIZ_COMPRESSION,
        "type": OpenEXR.scanlineimage,
        "dataWindow": ((10, 10), (73, 57)),
        "displayWindow": ((0, 0), (99, 99)),
        "pixelAspectRatio": 1.5,
        "chromaticities": (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290),
        "owner": "a renderer",
        "worldToCamera": np.diag([1.0, 2.0, 3.0, 1.0]).astype(np.float32),
    }
    src, out = tmp_path / "crop.exr", tmp_path / "out.exr"
    OpenEXR.File(header, {n: np.ascontiguousarray(a) for n, a in color.items()}).write(str(src))
    assert main(["denoise", "--color", str(src), "--method", "oidn", "--out", str(out)]) == 0
    with OpenEXR.File(str(out), header_only=True) as f:
        written = dict(f.header())
    for key in ("dataWindow", "displayWindow"):
        assert [list(c) for c in written[key]] == [list(c) for c in header[key]]
    assert written["pixelAspectRatio"] == 1.5 and written["owner"] == "a renderer"
    assert np.allclose(written["chromaticities"], header["chromaticities"])
    assert np.array_equal(written["worldToCamera"], header["worldToCamera"])
    assert written["compression"] == OpenEXR.ZIP_COMPRESSION  # structure is ours
    assert exr.read_rgb(out).shape == (48, 64, 3)


PEAK_RSS = """
import sys
from specdenoise.__main__ import main
from specdenoise.denoise import peak_resident_mb
rc = main(sys.argv[1:])
print("PEAK_MB", peak_resident_mb(), rc)
"""


def peak_memory_mb(argv, env) -> float:
    """Peak resident memory of `specdenoise ARGV` in a fresh process."""
    done = subprocess.run(
        [sys.executable, "-c", PEAK_RSS, *argv],
        check=False,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    words = done.stdout.split()
    assert words[-1] == "0", done.stderr[-2000:]
    return float(words[-2])


def test_memory_budget_bounds_a_large_frame(tmp_path, venv_env):
    """1600×1200 through OIDN: measured 1166 MB peak with no budget, 457 MB with 500."""
    rgb = np.random.default_rng(0).gamma(2.0, 0.5, (1200, 1600, 3)).astype(np.float32)
    src = tmp_path / "large.exr"
    exr.write_exr(src, exr.unstack(rgb, exr.COLOR))
    argv = ["denoise", "--method", "oidn", "--threads", "1", "--color", str(src)]
    bounded = peak_memory_mb(
        [*argv, "--out", str(tmp_path / "a.exr"), "--max-memory-mb", "500"], venv_env
    )
    unbounded = peak_memory_mb(
        [*argv, "--out", str(tmp_path / "b.exr"), "--max-memory-mb", "0"], venv_env
    )
    assert bounded <= 500 < unbounded, (bounded, unbounded)
    assert np.array_equal(exr.read_rgb(tmp_path / "a.exr"), exr.read_rgb(tmp_path / "b.exr"))


def test_a_model_told_the_sample_count_reads_it_from_the_header_or_spp(
    tmp_path, untrained_srd_told_spp, caplog
):
    caplog.set_level(logging.INFO, logger="specdenoise.denoise")
    _, color, aux = scene_channels()
    exr.write_exr(tmp_path / "ours.exr", {**color, **aux}, {"spp": 1024})
    write_by_hand(tmp_path / "foreign.exr", {**color, **aux})
    exr.write_exr(tmp_path / "odd.exr", {**color, **aux}, {"spp": "many"})
    argv = ["denoise", "--model", str(untrained_srd_told_spp), "--method", "srd", "--threads", "1"]

    def srd(name, *options):
        out = tmp_path / f"{name}_{'_'.join(options)}.out.exr"
        assert main([*argv, "--color", str(tmp_path / name), *options, "--out", str(out)]) == 0
        return exr.read_rgb(out)

    assert np.array_equal(srd("ours.exr"), srd("foreign.exr", "--spp", "1024"))
    assert np.array_equal(srd("foreign.exr"), srd("ours.exr", "--spp", "64"))
    assert not np.array_equal(srd("ours.exr"), srd("foreign.exr"))  # the level enters
    assert "no sample count in its header nor --spp; taken as 64" in caplog.text
    caplog.clear()
    assert np.array_equal(srd("odd.exr"), srd("foreign.exr"))
    assert "odd.exr: its header's spp 'many' is not a sample count" in caplog.text


def test_a_mitsuba_aov_render_is_read_with_the_channels_the_docs_give(tmp_path, untrained_srd):
    """Mitsuba 3's own EXR of its ``aov`` integrator (README: "Denoise your own renders"),
    rendered spectrally as this project's renders are."""
    import mitsuba as mi

    from specdenoise.variant import mitsuba

    previous = mi.variant()  # other modules' tests set theirs once, at import
    try:
        render_mitsuba_aov(mitsuba("llvm_ad_spectral"), tmp_path / "mitsuba.exr")
    finally:
        if previous:
            mi.set_variant(previous)

    argv = ["denoise", "--color", str(tmp_path / "mitsuba.exr"), "--model", str(untrained_srd)]
    argv += ["--threads", "1", "--out", str(tmp_path / "out.exr")]
    assert main([*argv, "--channels", "normal=nn", "--channels", "depth=dd.T"]) == 0
    channels = exr.read_exr(tmp_path / "mitsuba.exr")
    assert np.isfinite(exr.read_rgb(tmp_path / "out.exr")).all()
    # What the options named is what Mitsuba wrote (a box filter: each pixel its own
    # samples): unit normals where the ball is hit, its distance (radius 1, at 6) between 5
    # and 6; the outline's pixels average the ball's samples with the background's 0.
    normal = np.dstack([channels[f"nn.{a}"] for a in "XYZ"])
    hit = channels["dd.T"] > 0
    assert 20 < hit.sum() < hit.size / 2
    assert np.median(np.linalg.norm(normal[hit], axis=-1)) > 0.99
    assert 4.9 < np.median(channels["dd.T"][hit]) < 6.0


def render_mitsuba_aov(mi, path):
    """A ball under a constant sky, through Mitsuba's ``aov`` integrator (albedo, shading
    normals, depth beside the path tracer's color), written by Mitsuba's own Bitmap."""
    scene = mi.load_dict(
        {
            "type": "scene",
            "integrator": {
                "type": "aov",
                "aovs": "albedo:albedo,nn:sh_normal,dd:depth",
                "inner": {"type": "path"},
            },
            "sensor": {
                "type": "perspective",
                "film": {"type": "hdrfilm", "width": 32, "height": 24, "rfilter": {"type": "box"}},
            },
            "emitter": {"type": "constant"},
            "ball": {"type": "sphere", "to_world": mi.ScalarTransform4f().translate([0, 0, 6])},
        }
    )
    mi.render(scene, spp=4)
    scene.sensors()[0].film().bitmap().write(str(path))


def denoised_at_scale(tmp_path, k, method, model, *options):
    """``method``'s output of the two-colour wall scaled by ``k``, through the CLI."""
    _, color, aux = scene_channels()
    scaled = {c: np.asarray(v, np.float32) * np.float32(k) for c, v in color.items()}
    path = tmp_path / f"c{k:g}.exr"
    out = tmp_path / f"o{k:g}_{method}{''.join(options)}.exr"
    write_by_hand(path, {**scaled, **aux})
    argv = ["denoise", "--color", str(path), "--method", method, "--out", str(out), *options]
    assert main([*argv, *([] if method == "oidn" else ["--model", str(model)])]) == 0
    return exr.read_rgb(out)


@pytest.mark.parametrize("method", ["oidn", "final"])
@pytest.mark.parametrize("k", [1e-9, 1e-25])
def test_a_render_of_tiny_values_denoises_as_the_same_render_brighter(
    tmp_path, method, k, untrained_srd
):
    """Below the autoexposure's floor (every 16-px block under 1e-8) the denoisers work
    on the image scaled by a power of two: denoise(k·x) = k·denoise(x) in the display
    domain, as between 1e-3 and 1e3 (tests/system/test_workflow.py)."""
    from specdenoise.compose import display_encode

    base = denoised_at_scale(tmp_path, 1.0, method, untrained_srd)
    dark = denoised_at_scale(tmp_path, k, method, untrained_srd)
    np.testing.assert_allclose(display_encode(dark, 1 / k), display_encode(base, 1.0), atol=1e-4)


def test_without_the_brightness_normalization_a_dark_render_fails_that_check(tmp_path, monkeypatch):
    """Mutation control for the test above: OIDN's own floor then ignores every block."""
    from specdenoise import denoise
    from specdenoise.compose import display_encode

    monkeypatch.setattr(denoise, "brightness_normalization", lambda rgb: 1.0)
    base = denoised_at_scale(tmp_path, 1.0, "oidn", None)
    dark = denoised_at_scale(tmp_path, 1e-9, "oidn", None)
    assert np.abs(display_encode(dark, 1e9) - display_encode(base, 1.0)).max() > 1e-2


def test_a_render_of_tiny_values_gets_the_same_preview_and_display_composition(
    tmp_path, untrained_srd
):
    """``--exposure auto`` is taken at the brightness the denoisers work at: the preview
    and ``--domain display`` of a render at 1e-20 are those of the render at 1."""
    from PIL import Image

    from specdenoise.compose import display_encode

    images, previews = {}, {}
    for k in (1.0, 1e-20):
        preview = tmp_path / f"p{k:g}.png"
        images[k] = denoised_at_scale(
            tmp_path, k, "final", untrained_srd, "--domain", "display", "--preview", str(preview)
        )
        previews[k] = np.asarray(Image.open(preview), np.int16)
    assert previews[1.0].mean() > 20  # not black
    assert np.abs(previews[1e-20] - previews[1.0]).max() <= 1
    np.testing.assert_allclose(
        display_encode(images[1e-20], 1e20), display_encode(images[1.0], 1.0), atol=1e-4
    )
