"""End to end: the smoke config through Snakemake, as a user runs it."""

import csv
import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from specdenoise import exr
from specdenoise.__main__ import main

pytestmark = pytest.mark.slow
RENDER_RULES = ["render_noisy", "render_noisy_realization", "render_reference", "render_aux"]


SMOKE = Path(__file__).resolve().parents[2] / "config" / "smoke.yaml"


def snakemake(run_snakemake, workdir, *args, configfile=SMOKE, check=True):
    """The smoke config (or ``configfile``) with 2 cores."""
    return run_snakemake(workdir, "--cores", "2", *args, configfile=configfile, check=check)


def planned_jobs(proc) -> dict[str, int]:
    """Job counts from a dry run's 'Job stats' table."""
    counts, in_table = {}, False
    for line in (proc.stdout + proc.stderr).splitlines():
        if line.startswith("Job stats"):
            in_table = True
            continue
        parts = line.split()
        if in_table and len(parts) == 2 and parts[1].isdigit():
            if parts[0] == "total":
                break
            counts[parts[0]] = int(parts[1])
    return counts


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory, run_snakemake):
    workdir = tmp_path_factory.mktemp("smoke")
    snakemake(run_snakemake, workdir)
    return workdir


def smoke_config(repo):
    return yaml.safe_load((repo / "config" / "smoke.yaml").read_text())


def test_renders_have_the_interchange_channels(smoke_run, repo):
    cfg = smoke_config(repo)
    split = json.loads((smoke_run / "results" / "split.json").read_text())["scenes"]
    input_spp = cfg["render"]["input_spp"]
    one_half = []
    for scene, scene_cfg in cfg["scenes"].items():
        views = sorted(p.name for p in (smoke_run / "results" / "renders" / scene).iterdir())
        assert len(views) == scene_cfg.get("views", {}).get("count", 10)
        if scene_cfg.get("usage", "train_test") == "train_test":
            assert sorted(split[scene]["train"] + split[scene]["test"]) == views
        for view in views:
            base = smoke_run / "results" / "renders" / scene / view
            assert sorted(exr.read_exr(base / "reference.exr")) == ["B", "G", "R"]
            assert (base / f"noisy_{input_spp}spp.exr").is_file()
            # Both smoke models read albedo, normals and depth: every view has its aux.
            assert sorted(exr.read_exr(base / "aux.exr")) == sorted(exr.AUX)
            for path in base.glob("noisy_*.exr"):
                assert sorted(exr.read_exr(path)) == ["B", "G", "R"]
                assert np.isfinite(exr.read_rgb(path)).all()
            # The reference is the mean of its independent halves: two on every tested
            # view, reference_a alone on trained views outside validation.
            halves = [exr.read_rgb(p) for p in sorted(base.glob("reference_[ab].exr"))]
            mean = sum(h.astype(np.float64) for h in halves) / len(halves)
            assert np.array_equal(exr.read_rgb(base / "reference.exr"), mean.astype(np.float32))
            tested = scene_cfg.get("usage") == "evaluation" or view in split.get(scene, {}).get(
                "test", []
            )
            assert len(halves) == 2 if tested else len(halves) in (1, 2)
            if len(halves) == 2:
                assert not np.array_equal(*halves)
            one_half.append(len(halves) == 1)
    assert any(one_half)  # the smoke config has trained views outside validation


def test_only_test_views_get_the_full_spp_ladder(smoke_run, repo):
    cfg = smoke_config(repo)
    split = json.loads((smoke_run / "results" / "split.json").read_text())["scenes"]
    ladder = sorted(cfg["render"]["spp_ladder"])
    for scene in split:
        for view in split[scene]["train"]:
            base = smoke_run / "results" / "renders" / scene / view
            rungs = sorted(int(p.name[6:-7]) for p in base.glob("noisy_*spp.exr"))
            # a training view needs the input rung alone (the preview shows a test view)
            assert rungs == [cfg["render"]["input_spp"]], (view, rungs)
        for view in split[scene]["test"]:
            base = smoke_run / "results" / "renders" / scene / view
            assert sorted(int(p.name[6:-7]) for p in base.glob("noisy_*spp.exr")) == ladder


def test_rerun_is_a_no_op(smoke_run, run_snakemake):
    proc = snakemake(run_snakemake, smoke_run, "-n")
    assert "Nothing to be done" in proc.stdout + proc.stderr, proc.stdout[-2000:]


def test_deleting_one_render_reruns_only_that_render(smoke_run, repo, run_snakemake):
    cfg = smoke_config(repo)
    scene = min(cfg["scenes"])
    test_view = json.loads((smoke_run / "results" / "split.json").read_text())["scenes"][scene][
        "test"
    ][0]
    lowest = min(cfg["render"]["spp_ladder"])
    victim = smoke_run / "results" / "renders" / scene / test_view / f"noisy_{lowest}spp.exr"
    saved = victim.read_bytes()
    victim.unlink()
    try:
        jobs = planned_jobs(snakemake(run_snakemake, smoke_run, "-n"))
        assert jobs.get("render_noisy") == 1, jobs
        assert not any(jobs.get(rule) for rule in RENDER_RULES if rule != "render_noisy"), jobs
    finally:
        victim.write_bytes(saved)  # same bytes back: the rest of the module sees an intact run


def test_same_config_gives_byte_identical_renders(smoke_run, tmp_path, run_snakemake):
    """Every render of a second, separate run is byte-identical to the smoke run's (the
    reference means, made from these halves, are checked in test_renders_have_...)."""
    snakemake(run_snakemake, tmp_path, "--until", *RENDER_RULES)
    renders = smoke_run / "results" / "renders"
    first = sorted(p for p in renders.rglob("*.exr") if p.name != "reference.exr")
    second = sorted((tmp_path / "results" / "renders").rglob("*.exr"))
    assert [p.relative_to(smoke_run) for p in first] == [p.relative_to(tmp_path) for p in second]
    for a, b in zip(first, second, strict=True):
        assert a.read_bytes() == b.read_bytes(), a


def test_lint_and_format_are_clean(repo, venv_env):
    lint = subprocess.run(
        ["snakemake", "--lint", "--cores", "1"],
        cwd=repo,
        capture_output=True,
        text=True,
        env=venv_env,
        check=False,
    )
    assert "Congratulations, your workflow is in a good condition!" in lint.stdout + lint.stderr, (
        lint.stdout + lint.stderr
    )
    fmt = subprocess.run(
        ["snakefmt", "--check", "Snakefile", "workflow"],
        cwd=repo,
        capture_output=True,
        text=True,
        env=venv_env,
        check=False,
    )
    assert fmt.returncode == 0, fmt.stderr


@pytest.mark.parametrize(
    "change, message",
    [
        ({"scenes": {"no_such_scene": {}}}, "unknown scene 'no_such_scene'; known scenes:"),
        (
            {"image": {"width": -3, "height": 8}},
            "config: image.width: -3 is less than the minimum of 1",
        ),
        (
            {"sed": 3},
            "config: top level: Additional properties are not allowed ('sed' was unexpected)",
        ),
        (
            {"render": {"spp_ladder": [4, 16], "input_spp": 8}},
            "render.input_spp=8 is not in render.spp_ladder",
        ),
        (
            {"render": {"spp_ladder": [4, 16], "input_spp": 16, "reference_spp": 100}},
            "half of reference_spp=50: the stratified sampler would render 64 samples",
        ),
        (
            {"render": {"spp_ladder": [4, 16], "input_spp": 16, "reference_spp": 129}},
            "reference_spp=129 must be even",
        ),
        (
            {"scenes": {"dispersion": {"views": {"count": 3}, "usage": "evaluation"}}},
            "config: no scene gives SRd training views",
        ),
        (
            {"scenes": {"random_rooms": {"views": {"count": 3}, "usage": "training"}}},
            "config: no scene has test views to denoise and score",
        ),
        ({"train": {"tile": 64, "tile_overlap": 40}}, "train.tile_overlap=40 is more than half"),
        (
            {"scenes": {"cornell_lamp": {"views": {"count": 2}}}},
            "training views, got 1 (views.count=2, split.test_fraction=",
        ),
        (  # the glass expert's scenes too, whatever else asks for the validation views
            {
                "render": {"spp_ladder": [4, 16], "input_spp": 16, "train_reference_halves": 2},
                "scenes": {
                    "cornell_lamp": {"views": {"count": 3}},
                    "glass_rooms": {"views": {"count": 1}, "usage": "glass_expert"},
                },
            },
            "config: scene glass_rooms: need more than train.val_views=1 training views, got 1:",
        ),
        (  # the training views' own count is checked too (smoke: 128 = two halves of 8²)
            {"render": {"spp_ladder": [4, 16], "input_spp": 16, "train_reference_spp": 100}},
            "half of train_reference_spp=50: the stratified sampler would render 64 samples",
        ),
    ],
)
def test_bad_config_is_one_clear_message(repo, tmp_path, change, message, run_snakemake):
    cfg = smoke_config(repo) | change
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg))
    proc = snakemake(run_snakemake, tmp_path, "-n", configfile=path, check=False)
    assert proc.returncode != 0
    assert message in proc.stdout + proc.stderr, (proc.stdout + proc.stderr)[-3000:]
    # The message and Snakemake's few lines of where, not a dump of the schema and config.
    assert len((proc.stdout + proc.stderr).splitlines()) < 40, proc.stderr[-3000:]


def test_final_has_oidn_luminance_and_srd_chroma_on_real_renders(smoke_run, repo):
    """Provenance on the workflow's own renders, in the configured composition domain."""
    from specdenoise import color
    from specdenoise.compose import DEFAULT_DOMAIN, display_encode

    cfg = smoke_config(repo)
    domain = cfg.get("denoise", {}).get("compose_domain", DEFAULT_DOMAIN)
    finals = sorted((smoke_run / "results" / "denoised").rglob("final.exr"))
    assert finals
    for final in finals:
        scene = final.parent.parent.name
        exposure = cfg["scenes"][scene].get("exposure", 1.0)
        names = ("final", "final_poster", "oidn", "srd", "srd_poster")
        images = {m: exr.read_rgb(final.parent / f"{m}.exr") for m in names}
        if domain == "display":
            images = {m: display_encode(im, exposure) for m, im in images.items()}
        yuv = {m: color.rgb_to_yuv(im) for m, im in images.items()}
        for composed, srd in (("final", "srd"), ("final_poster", "srd_poster")):
            np.testing.assert_allclose(yuv[composed][..., 0], yuv["oidn"][..., 0], atol=1e-4)
            np.testing.assert_allclose(yuv[composed][..., 1:], yuv[srd][..., 1:], atol=1e-4)
            # and it is not trivially OIDN's image
            assert not np.allclose(images[composed], images["oidn"], atol=1e-3)
        # The poster's SRd predicts its own luminance, so its Final is not its SRd either.
        # (The gated SRd's output has OIDN's luminance by construction: there Final is
        # its SRd up to rounding in the linear domain.)
        assert not np.allclose(images["final_poster"], images["srd_poster"], atol=1e-3)


def test_the_smoke_model_carries_its_glass_expert_and_uses_it_on_glass(smoke_run):
    from specdenoise.infer import load_srd

    models = smoke_run / "results" / "models"
    model = load_srd(models / "srd" / "srd.onnx", threads=1)
    assert model.expert["mask"] == "glass"
    assert model.expert["init"]["model"] == "results/models/srd"
    # Fine-tuned on the glass_expert scene's views alone.
    assert model.expert["data"]["views"]
    assert all("/glass_rooms/" in v for v in model.expert["data"]["views"])
    assert load_srd(models / "srd_poster" / "srd.onnx", threads=1).expert is None
    # dispersion's prism and sphere are glass: its SRd jobs ran the expert somewhere.
    logs = (smoke_run / "results" / "logs" / "denoise_srd").glob("dispersion/*/srd.log")
    ran = [int(m) for log in logs for m in re.findall(r"expert ran on (\d+) tile", log.read_text())]
    assert ran and max(ran) >= 1, ran


def test_the_smoke_model_trains_on_its_other_sample_count_and_is_told_each(smoke_run, repo):
    from specdenoise.infer import load_srd

    results = smoke_run / "results"
    record = json.loads((results / "models" / "srd" / "config.json").read_text())
    ((spp, view),) = record["data"]["extra_inputs"]  # one room outside validation, at 64
    assert spp == 64 and "/random_rooms/" in view
    assert exr.read_metadata(smoke_run / view / "noisy_64spp.exr")["spp"] == 64
    assert exr.read_metadata(smoke_run / view / "reference_b.exr")["spp"] == 256
    model = load_srd(results / "models" / "srd" / "srd.onnx", threads=1)
    assert "spp_level" in model.features and model.transform["spp_default"] == 16
    assert "spp_level" not in load_srd(results / "models" / "srd_poster" / "srd.onnx").features
    assert model.transform["spp_range"] == [16, 64]  # the counts it trained on
    # A render reaches SRd with the sample count of its header: the 4-spp rung is told 4
    # (clamped to 16, as --spp 16); the same pixels whose header says 64 are told 64.
    split = json.loads((results / "split.json").read_text())["scenes"]
    noisy = (
        results / "renders" / "cornell_lamp" / split["cornell_lamp"]["test"][0] / "noisy_4spp.exr"
    )
    relabelled = smoke_run / "noisy_said_64.exr"
    exr.write_exr(relabelled, exr.read_exr(noisy), {**exr.read_metadata(noisy), "spp": 64})
    outs = {}
    for color, option in [
        (noisy, []),
        (noisy, ["--spp", "16"]),
        (noisy, ["--spp", "64"]),
        (relabelled, []),
    ]:
        out = smoke_run / f"told_{color.stem}{'_'.join(option)}.exr"
        argv = ["denoise", "--color", str(color), "--aux", str(noisy.with_name("aux.exr"))]
        argv += ["--model", str(results / "models" / "srd" / "srd.onnx"), "--method", "srd"]
        assert main([*argv, "--threads", "1", *option, "--out", str(out)]) == 0
        outs[(color.stem, *option)] = exr.read_rgb(out)
    assert np.array_equal(outs[("noisy_4spp",)], outs[("noisy_4spp", "--spp", "16")])
    assert np.array_equal(outs[("noisy_said_64",)], outs[("noisy_4spp", "--spp", "64")])
    assert not np.array_equal(outs[("noisy_said_64",)], outs[("noisy_4spp",)])


@settings(
    max_examples=8,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(log10_k=st.one_of(st.floats(-3.0, 3.0), st.floats(-30.0, 25.0)))
@pytest.mark.parametrize("method", ["srd", "final"])
def test_denoising_a_brighter_render_gives_the_same_image_brighter(
    smoke_run, tmp_path, method, log10_k
):
    """Scale invariance on a real render with the smoke run's model, through the CLI:
    denoise(k·x) = k·denoise(x) in the display domain (exposure 1/k), for the issue's
    1e-3 … 1e3 and beyond: down to 1e-30 (below 1e-8 or so every block is under the
    autoexposure's floor; ``features.brightness_normalization``) and up to 1e25 (the
    render's largest values then near the inputs' bound, 1e30). Tolerance: mean 1e-5,
    any pixel 2e-3 (half a level of 8 bits): the int8 network rounds its input, so a
    pixel whose input lands on the other side of a rounding step moves (up to 9e-4
    with the default model on `dispersion`, mean ≈ 3e-6; docs/decisions.md)."""
    from specdenoise.compose import display_encode

    k = np.float32(10.0**log10_k)
    base = smoke_run / "results" / "renders" / "dispersion" / "v001"
    color = exr.read_rgb(base / "noisy_16spp.exr")
    exr.write_exr(tmp_path / "x.exr", exr.unstack(color, exr.COLOR))
    exr.write_exr(tmp_path / "kx.exr", exr.unstack(color * k, exr.COLOR))
    model = smoke_run / "results" / "models" / "srd" / "srd.onnx"
    outputs = {}
    for name in ("x", "kx"):
        out = tmp_path / f"{name}_{method}.exr"
        argv = ["denoise", "--color", str(tmp_path / f"{name}.exr"), "--aux", str(base / "aux.exr")]
        argv += ["--model", str(model), "--method", method, "--threads", "1", "--out", str(out)]
        assert main(argv) == 0
        outputs[name] = exr.read_rgb(out)
    difference = np.abs(display_encode(outputs["kx"], 1.0 / k) - display_encode(outputs["x"], 1.0))
    assert difference.mean() <= 1e-5 and difference.max() <= 2e-3, (
        difference.mean(),
        difference.max(),
    )


def test_evaluation_outputs_and_report(smoke_run, repo, run_snakemake):
    results = smoke_run / "results"
    for name in ("table1", "table2", "comparisons"):
        assert (results / "tables" / f"{name}.csv").stat().st_size > 0
        assert (results / "tables" / f"{name}.md").read_text().count("|") > 10
    for scene, scene_cfg in smoke_config(repo)["scenes"].items():
        # Training-only scenes have no test views: nothing of theirs is evaluated.
        evaluated = scene_cfg.get("usage") not in ("training", "glass_expert")
        assert (results / "tables" / f"runtime_{scene}.csv").is_file() == evaluated
        assert (results / "plots" / f"error_vs_time_{scene}.png").is_file() == evaluated
        if evaluated:
            # Per-frame compute (the jobs' timing JSONs) is part of each job's wall time.
            with open(results / "tables" / f"runtime_{scene}.csv", newline="") as f:
                rows = {r["method"]: r for r in csv.DictReader(f)}
            for method in ("noisy_4spp", "noisy_16spp", "oidn", "final"):
                assert 0 < float(rows[method]["compute_seconds"]) < float(rows[method]["seconds"])
    assert (results / "summary.md").is_file()
    snakemake(run_snakemake, smoke_run, "--report", str(results / "report.html"))
    assert (results / "report.html").stat().st_size > 10_000


# Denoising must happen: SRd's and Final's chroma error (dual-reference, so the smoke
# run's noisy 128-spp references do not mask it) at most 1/8 of the noisy input's.
# Measured on the smoke run: 16-86x lower. The identity control below gets 1x.
CHROMA_GAIN = 8.0


def chroma_gains(smoke_run, repo, denoised_path) -> dict[str, float]:
    """Noisy-input chroma error over the denoised image's, per test view."""
    from specdenoise.metrics import image_metrics

    cfg = smoke_config(repo)
    spp = cfg["render"]["input_spp"]
    gains = {}
    for denoised in sorted((smoke_run / "results" / "denoised").glob("*/*/final.exr")):
        scene, view = denoised.parent.parent.name, denoised.parent.name
        base = smoke_run / "results" / "renders" / scene / view
        ref = exr.read_rgb(base / "reference.exr")
        halves = tuple(exr.read_rgb(base / f"reference_{h}.exr") for h in "ab")
        noisy = exr.read_rgb(base / f"noisy_{spp}spp.exr")
        image = exr.read_rgb(denoised_path(scene, view))
        errors = [
            image_metrics(x, ref, halves=halves)["chroma_relmse_dual"] for x in (noisy, image)
        ]
        gains[f"{scene}/{view}"] = errors[0] / errors[1]
    return gains


@pytest.mark.parametrize("method", ["srd", "final"])
def test_srd_and_final_remove_most_of_the_color_noise(smoke_run, repo, method):
    denoised = smoke_run / "results" / "denoised"
    gains = chroma_gains(smoke_run, repo, lambda s, v: denoised / s / v / f"{method}.exr")
    assert min(gains.values()) >= CHROMA_GAIN, gains


def test_an_identity_srd_fails_the_color_noise_check(smoke_run, repo, tmp_path, monkeypatch):
    """Mutation control: SRd replaced by 'return the noisy color' through the real CLI."""
    from specdenoise.infer import SRd

    monkeypatch.setattr(SRd, "denoise", lambda self, inputs, **kw: inputs["color"])
    model = smoke_run / "results" / "models" / "srd" / "srd.onnx"
    spp = smoke_config(repo)["render"]["input_spp"]

    def identity_final(scene, view):
        base = smoke_run / "results" / "renders" / scene / view
        out = tmp_path / f"{scene}_{view}.exr"
        argv = ["denoise", "--color", str(base / f"noisy_{spp}spp.exr"), "--aux"]
        argv += [str(base / "aux.exr"), "--model", str(model), "--method", "srd"]
        assert main([*argv, "--threads", "1", "--out", str(out)]) == 0
        return out

    gains = chroma_gains(smoke_run, repo, identity_final)
    assert max(gains.values()) < CHROMA_GAIN, gains


def test_denoise_final_imports_no_torch(smoke_run, tmp_path, cli_loads_torch):
    """The user's inference path (OIDN + SRd in onnxruntime + composition) never loads torch."""
    base = smoke_run / "results" / "renders" / "dispersion" / "v001"
    model = smoke_run / "results" / "models" / "srd" / "srd.onnx"
    argv = ["denoise", "--color", str(base / "noisy_16spp.exr"), "--aux", str(base / "aux.exr")]
    argv += ["--model", str(model), "--method", "final", "--out", str(tmp_path / "f.exr")]
    assert cli_loads_torch(argv) == (0, False)


QUALITY_TABLES = ("table1", "table2", "comparisons")  # the runtime tables hold timings


def kill_when_started(cmd, env, workdir, log_folder: str, delay: float) -> None:
    """Start ``cmd`` in its own process group; SIGKILL the whole group (make, Snakemake,
    its jobs) ``delay`` s after the first log of ``log_folder`` appears."""
    output = workdir.parent / f"killed_in_{log_folder}.txt"  # a file: a full pipe would block
    with output.open("w") as sink:
        proc = subprocess.Popen(
            cmd, env=env, start_new_session=True, stdout=sink, stderr=subprocess.STDOUT
        )
    logs = workdir / "results" / "logs" / log_folder
    deadline = time.monotonic() + 600
    try:
        while not (logs.is_dir() and any(logs.rglob("*.log"))):
            if proc.poll() is not None:
                tail = output.read_text()[-3000:]
                raise AssertionError(f"the run ended before {log_folder} began:\n{tail}")
            assert time.monotonic() < deadline, f"{log_folder} never began"
            time.sleep(0.05)
        time.sleep(delay)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert any((workdir / ".snakemake" / "locks").iterdir()), "the kill left no lock to test"


def test_killed_runs_resume_to_identical_outputs(smoke_run, repo, venv_env, tmp_path):
    """SIGKILL of the README's `make smoke` while rendering, while training and while
    denoising, each time followed by the same command: it resumes, and ends with the
    renders, denoised pixels and quality tables of the uninterrupted run, and no
    temporary file of any killed write."""
    workdir = tmp_path / "killed"
    workdir.mkdir()
    cmd = ["make", "-s", "-C", str(repo), "smoke", f"WORKDIR={workdir}"]
    kill_when_started(cmd, venv_env, workdir, "render_reference", 1.0)
    kill_when_started(cmd, venv_env, workdir, "train_srd", 1.5)
    kill_when_started(cmd, venv_env, workdir, "denoise_srd", 0.2)
    done = subprocess.run(
        cmd, env=venv_env, capture_output=True, text=True, timeout=900, check=False
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "removing the lock of a run that was killed" in done.stdout
    ours, theirs = workdir / "results", smoke_run / "results"
    leftovers = [p for p in ours.rglob(".*") if ".tmp-" in p.name]
    assert leftovers == []
    renders = sorted(p.relative_to(theirs) for p in (theirs / "renders").rglob("*.exr"))
    assert renders == sorted(p.relative_to(ours) for p in (ours / "renders").rglob("*.exr"))
    for path in renders:
        assert (ours / path).read_bytes() == (theirs / path).read_bytes(), path
    denoised = sorted(p.relative_to(theirs) for p in (theirs / "denoised").rglob("*.exr"))
    assert denoised
    for path in denoised:  # headers hold each job's timing
        a, b = exr.read_exr(ours / path), exr.read_exr(theirs / path)
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a), path
    for name in QUALITY_TABLES:
        for ext in ("md", "csv"):
            table = f"tables/{name}.{ext}"
            assert (ours / table).read_bytes() == (theirs / table).read_bytes(), table
