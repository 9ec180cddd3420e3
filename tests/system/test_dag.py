"""The DAG leaves out what a scene does not need (dry runs only: seconds)."""

import json
import re
from collections import Counter

import pytest
import yaml

from specdenoise.split import split_validation, split_views

BASE = {
    "seed": 3,
    "image": {"width": 16, "height": 16},
    "render": {
        "spp_ladder": [4, 16, 64],
        "input_spp": 16,
        "reference_spp": 128,  # two stratified halves of 64 = 8²
        "aux_spp": 2,
        "train_realizations": 3,
    },
    "split": {"test_fraction": 0.34},
}


def dry_run_plan(run_snakemake, tmp_path, config, *args) -> list[tuple[str, dict, int]]:
    """(rule, wildcards, priority) of every job a dry run plans; ``args``: more options
    and targets."""
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(config))
    proc = run_snakemake(
        tmp_path, "-n", "--cores", "2", *args, configfile=path, check=False, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    jobs = []
    for block in re.split(r"\n(?=(?:local)?rule \w+:\n)", proc.stdout)[1:]:
        rule = re.match(r"(?:local)?rule (\w+):", block).group(1)
        wildcards = re.search(r"^\s+wildcards: (.*)$", block, re.MULTILINE)
        priority = re.search(r"^\s+priority: (\d+)$", block, re.MULTILINE)
        wildcards = (
            dict(kv.split("=", 1) for kv in wildcards.group(1).split(", ")) if wildcards else {}
        )
        jobs.append((rule, wildcards, int(priority.group(1)) if priority else 0))
    return jobs


def dry_run_jobs(run_snakemake, tmp_path, config) -> list[tuple[str, dict]]:
    """(rule, wildcards) of every job a dry run plans."""
    return [(rule, w) for rule, w, _ in dry_run_plan(run_snakemake, tmp_path, config)]


def per_scene(jobs, scene) -> Counter:
    return Counter(rule for rule, w in jobs if w.get("scene") == scene)


def test_the_textured_config_adds_test_views_at_the_input_rung_only(run_snakemake, tmp_path, repo):
    textured = yaml.safe_load((repo / "config" / "textured.yaml").read_text())["scenes"]
    config = BASE | {"scenes": {"cornell_lamp": {"views": {"count": 3}}} | textured}
    jobs = dry_run_jobs(run_snakemake, tmp_path, config)
    views = textured["textured"]["views"]["count"]
    counts = per_scene(jobs, "textured")
    # Evaluation only: every view is a test view, none trains, and no convergence ladder.
    assert counts["denoise_oidn"] == counts["compose"] == views
    assert counts["render_noisy_realization"] == 0
    spp = {w["spp"] for rule, w in jobs if rule == "render_noisy" and w.get("scene") == "textured"}
    assert spp == {str(BASE["render"]["input_spp"])}


def test_two_scenes_with_different_needs_get_different_jobs(run_snakemake, tmp_path):
    config = BASE | {
        "scenes": {
            "cornell_lamp": {"views": {"count": 3}},  # train/test, full convergence ladder
            "metals": {"views": {"count": 3}, "usage": "evaluation", "convergence": False},
        }
    }
    jobs = dry_run_jobs(run_snakemake, tmp_path, config)
    lamp, metals = per_scene(jobs, "cornell_lamp"), per_scene(jobs, "metals")

    # metals: evaluation only, so no extra training realizations, and only the input rung
    assert metals["render_noisy_realization"] == 0
    metal_spp = {
        w["spp"] for rule, w in jobs if rule == "render_noisy" and w.get("scene") == "metals"
    }
    assert metal_spp == {"16"}
    assert metals["denoise_oidn"] == 3  # every view is a test view
    # cornell_lamp: 2 train views × 2 extra realizations; its one test view gets the whole ladder
    assert lamp["render_noisy_realization"] == 4
    assert lamp["denoise_oidn"] == 1
    lamp_test_spp = sorted(
        int(w["spp"])
        for rule, w in jobs
        if rule == "render_noisy" and w.get("scene") == "cornell_lamp"
    )
    assert lamp_test_spp.count(4) >= 1 and lamp_test_spp.count(64) == 1
    assert lamp != metals


def test_aux_render_left_out_when_nothing_reads_it(run_snakemake, tmp_path):
    config = BASE | {
        "scenes": {"cornell_lamp": {"views": {"count": 3}}},
        "train": {"design": "guided", "features": ["color", "oidn"], "poster_baseline": False},
        "denoise": {"oidn_aux": False},
    }
    rules = Counter(rule for rule, _ in dry_run_jobs(run_snakemake, tmp_path, config))
    assert rules["render_aux"] == 0
    assert rules["train_srd"] == 1

    config["denoise"]["oidn_aux"] = True
    rules = Counter(rule for rule, _ in dry_run_jobs(run_snakemake, tmp_path, config))
    assert rules["render_aux"] == 3
    # the poster's design reads albedo, normals and depth: its baseline brings aux back too
    config["denoise"]["oidn_aux"] = False
    config["train"]["poster_baseline"] = True
    rules = Counter(rule for rule, _ in dry_run_jobs(run_snakemake, tmp_path, config))
    assert rules["render_aux"] == 3 and rules["train_srd"] == 2


def test_every_view_gets_two_reference_halves_and_their_mean(run_snakemake, tmp_path):
    config = BASE | {
        "render": {**BASE["render"], "train_reference_halves": 2},
        "scenes": {"cornell_lamp": {"views": {"count": 3}}},
    }
    jobs = dry_run_jobs(run_snakemake, tmp_path, config)
    halves = Counter((w["view"], w["half"]) for rule, w in jobs if rule == "render_reference")
    assert halves == {(f"v{i:03d}", h): 1 for i in range(3) for h in "ab"}
    assert sum(rule == "reference_mean" for rule, _ in jobs) == 3
    # and a guided SRd's test-view denoising waits for OIDN's output of the same view
    assert Counter(rule for rule, _ in jobs)["denoise_srd"] == 2  # srd + srd_poster, 1 test view


def test_one_reference_half_for_trained_views_outside_validation(run_snakemake, tmp_path):
    config = BASE | {  # render.train_reference_halves: 1, the default
        "scenes": {
            "cornell_lamp": {"views": {"count": 3}},
            "random_rooms": {"views": {"count": 3}, "usage": "training"},
            "glass_rooms": {"views": {"count": 2}, "usage": "glass_expert"},
        },
    }
    jobs = dry_run_jobs(run_snakemake, tmp_path, config)
    halves = {}
    for rule, w in jobs:
        if rule == "render_reference":
            halves.setdefault((w["scene"], w["view"]), set()).add(w["half"])
    test = split_views({"cornell_lamp": 3}, 0.34, 3)["cornell_lamp"]["test"]
    trained = [f"results/renders/cornell_lamp/v{i:03d}" for i in range(3)]
    trained = [d for d in trained if d.rsplit("/", 1)[1] not in test]
    trained += [f"results/renders/random_rooms/v{i:03d}" for i in range(3)]
    trained += [f"results/renders/glass_rooms/v{i:03d}" for i in range(2)]
    # Held out as the trainings hold them out (their view folders, train.val_views 1).
    _, held_out = split_validation(trained, 1, 3)
    two = {("cornell_lamp", v) for v in test}
    two |= {tuple(d.split("/")[-2:]) for d in held_out}
    assert len(halves) == 8 and len(two) == 4
    assert {k for k, h in halves.items() if h == {"a", "b"}} == two
    assert all(h == {"a"} for k, h in halves.items() if k not in two)
    assert sum(rule == "reference_mean" for rule, _ in jobs) == 8


def test_training_views_get_their_own_reference_spp_and_scenes_their_sampler(
    run_snakemake, tmp_path
):
    config = BASE | {
        "render": {**BASE["render"], "train_reference_spp": 32},  # halves of 16 = 4²
        "scenes": {
            "cornell_lamp": {"views": {"count": 3}},
            "metals": {
                "views": {"count": 3},
                "reference_spp": 256,
                "reference_sampler": "independent",
            },
        },
    }
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(config))
    proc = run_snakemake(tmp_path, "-n", "-p", "--cores", "2", configfile=path, timeout=300)
    halves = {}  # (scene, view) -> {(spp, sampler)}
    pattern = (
        r"--role reference_[ab] --scene (\w+) .*--spp (\d+) --sampler (\w+) .*renders/\w+/(v\d+)/"
    )
    for m in re.finditer(pattern, proc.stdout):
        halves.setdefault((m.group(1), m.group(4)), set()).add((int(m.group(2)), m.group(3)))
    assert len(halves) == 6 and all(len(v) == 1 for v in halves.values())
    split = split_views({"cornell_lamp": 3, "metals": 3}, 0.34, 3)
    test = {scene: set(split[scene]["test"]) for scene in split}
    assert all(len(t) == 1 for t in test.values())
    for (scene, view), (settings,) in halves.items():
        sampler = "independent" if scene == "metals" else "stratified"
        spp = (256 if scene == "metals" else 128) if view in test[scene] else 32
        assert settings == (spp // 2, sampler), (scene, view)


def test_a_training_scene_is_rendered_for_training_and_never_evaluated(run_snakemake, tmp_path):
    config = BASE | {
        "scenes": {
            "cornell_lamp": {"views": {"count": 3}},
            "random_rooms": {"views": {"count": 2}, "usage": "training"},
        }
    }
    jobs = dry_run_jobs(run_snakemake, tmp_path, config)
    rooms = per_scene(jobs, "random_rooms")
    # Both views train: input rung only (no ladder), all realizations, aux; two halves
    # for the one that training holds out for validation, one for the other.
    assert rooms["render_noisy"] == 2 and rooms["render_noisy_realization"] == 4
    assert rooms["render_reference"] == 3 and rooms["render_aux"] == 2
    assert {w["spp"] for r, w in jobs if r == "render_noisy" and w["scene"] == "random_rooms"} == {
        "16"
    }
    for rule in ("denoise_oidn", "denoise_srd", "metrics_denoised", "runtime", "figures"):
        assert rooms[rule] == 0, rule
    assert not [w for r, w in jobs if w.get("scene") == "random_rooms" and r.startswith("plot")]


def test_paper_config_submission_count_is_the_documented_one(repo):
    """docs/cluster.md and the README state the paper config's SLURM submissions."""
    import sys

    sys.path.insert(0, str(repo / "tests" / "system" / "slurm"))
    from submissions import count_submissions, dry_run

    total = sum(
        count_submissions(dry_run(["--configfile", str(repo / "config" / "paper.yaml")])).values()
    )
    assert f"**{total}**" in (repo / "docs" / "cluster.md").read_text()
    assert f"**{total} SLURM submissions**" in (repo / "README.md").read_text()


def test_a_glass_expert_scene_adds_the_fine_tune_and_nothing_else(run_snakemake, tmp_path):
    base = BASE | {"train": {"poster_baseline": False}}
    scenes = {"cornell_lamp": {"views": {"count": 3}}}
    without = dry_run_jobs(run_snakemake, tmp_path, base | {"scenes": scenes})
    assert not [r for r, _ in without if r == "train_glass_expert"]

    scenes = scenes | {"glass_rooms": {"views": {"count": 2}, "usage": "glass_expert"}}
    jobs = dry_run_jobs(run_snakemake, tmp_path, base | {"scenes": scenes})
    glass = per_scene(jobs, "glass_rooms")
    # Rendered as training views (input rung, all realizations, aux, 2 + 1 halves) ...
    assert glass["render_noisy"] == 2 and glass["render_noisy_realization"] == 4
    assert glass["render_reference"] == 3 and glass["render_aux"] == 2
    # ... trained on by the expert alone, never evaluated.
    assert [r for r, _ in jobs].count("train_glass_expert") == 1
    assert [r for r, _ in jobs].count("train_srd") == 1
    for rule in ("denoise_oidn", "denoise_srd", "metrics_denoised", "runtime"):
        assert glass[rule] == 0, rule


# The local profile, as `make run` uses it.
PROFILE = ["--profile", "workflow/profiles/default"]
RENDER_RULES = ("render_noisy", "render_noisy_realization", "render_reference", "render_aux")


GLASS_CONFIG = BASE | {
    "scenes": {
        "cornell_lamp": {"views": {"count": 3}},
        "glass_rooms": {"views": {"count": 2}, "usage": "glass_expert"},
    }
}


def test_the_trainings_inputs_are_rendered_first(run_snakemake, tmp_path):
    jobs = dry_run_plan(run_snakemake, tmp_path, GLASS_CONFIG, *PROFILE)
    test = set(split_views({"cornell_lamp": 3}, 0.34, 3)["cornell_lamp"]["test"])
    renders = [(w, p) for r, w, p in jobs if r in RENDER_RULES + ("reference_mean",)]
    assert {w["scene"] for w, p in renders if p == 1} == {"cornell_lamp", "glass_rooms"}
    for w, p in renders:
        trained = w["scene"] == "glass_rooms" or w["view"] not in test
        assert p == int(trained), w
    assert {(r, p) for r, _, p in jobs if r.startswith("train")} == {
        ("train_srd", 1),
        ("train_glass_expert", 1),
    }
    # Everything downstream of the trainings waits its turn.
    assert {p for r, _, p in jobs if r in ("denoise_srd", "compose", "tables")} == {0}


def test_asking_for_one_file_runs_its_jobs_only(run_snakemake, tmp_path):
    # The profile's scheduling must not add targets (`prioritize: [train_glass_expert]`
    # once made every run, even this one, train both models).
    target = "results/renders/cornell_lamp/v000/aux.exr"
    jobs = dry_run_plan(run_snakemake, tmp_path, GLASS_CONFIG, *PROFILE, target)
    assert [(r, w["view"]) for r, w, _ in jobs] == [("render_aux", "v000")]


def train_commands(run_snakemake, tmp_path, config, stage="train") -> dict[str, str]:
    """Each model's planned `specdenoise {stage}` command line (train or export), by model name."""
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(config))
    proc = run_snakemake(
        tmp_path, "-n", "-p", "--cores", "2", configfile=path, check=False, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    commands = {
        re.search(r"--out results/models/(\w+)", line).group(1): line
        for line in proc.stdout.splitlines()
        if f"specdenoise {stage} " in line
    }
    assert set(commands) == {"srd", "srd_poster"}, proc.stdout[-3000:]
    return commands


def test_int8_precision_re_exports_srd_alone_and_keeps_the_poster_float(run_snakemake, tmp_path):
    scenes = {"scenes": {"cornell_lamp": {"views": {"count": 3}}}}
    int8 = BASE | scenes | {"train": {"precision": "int8"}}
    trains = train_commands(run_snakemake, tmp_path, BASE | scenes)
    assert train_commands(run_snakemake, tmp_path, int8) == trains  # no retraining
    exports = train_commands(run_snakemake, tmp_path, int8, stage="export")
    assert "--precision int8" in exports["srd"]
    assert "--precision fp32" in exports["srd_poster"]
    # The int8 export reads the renders it calibrates on (srd's training views), the
    # float one its model folder alone.
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(int8))
    proc = run_snakemake(tmp_path, "-n", "--cores", "2", configfile=path, timeout=300)
    inputs = {
        re.search(r"wildcards: model=(\w+)", block).group(1): re.search(
            r"input: (.*)", block
        ).group(1)
        for block in re.split(r"\n(?=(?:local)?rule \w+:\n)", proc.stdout)
        if block.startswith("rule export_srd:")
    }
    assert "noisy_16spp.exr" in inputs["srd"] and "noisy" not in inputs["srd_poster"]


def test_the_transfer_cap_re_exports_srd_alone(run_snakemake, tmp_path):
    scenes = {"scenes": {"cornell_lamp": {"views": {"count": 3}}}}
    capped = BASE | scenes | {"train": {"transfer_cap": 3.0}}
    uncapped = BASE | scenes | {"train": {"transfer_cap": None}}
    trains = train_commands(run_snakemake, tmp_path, uncapped)
    assert train_commands(run_snakemake, tmp_path, capped) == trains  # no retraining
    exports = train_commands(run_snakemake, tmp_path, capped, stage="export")
    assert "--transfer-cap 3.0" in exports["srd"]
    assert "--transfer-cap" not in exports["srd_poster"]  # the poster has no transfer
    plain = train_commands(run_snakemake, tmp_path, uncapped, stage="export")
    assert "--transfer-cap" not in plain["srd"]


@pytest.mark.parametrize(
    "inference_only",
    [{"tile": 256}, {"tile_overlap": 16}, {"infer_threads": 2}],
)
def test_inference_settings_retrain_no_model(run_snakemake, tmp_path, inference_only):
    # A params change reruns a job: what only inference reads must not be a training's.
    scenes = {"scenes": {"cornell_lamp": {"views": {"count": 3}}}}
    before = train_commands(run_snakemake, tmp_path, BASE | scenes)
    after = train_commands(run_snakemake, tmp_path, BASE | scenes | {"train": inference_only})
    assert after == before


def test_the_posters_epochs_retrain_the_poster_alone(run_snakemake, tmp_path):
    scenes = {"scenes": {"cornell_lamp": {"views": {"count": 3}}}}
    before = train_commands(run_snakemake, tmp_path, BASE | scenes)
    after = train_commands(run_snakemake, tmp_path, BASE | scenes | {"train": {"poster_epochs": 3}})
    assert after["srd"] == before["srd"] and "poster_epochs" not in after["srd"]
    assert after["srd_poster"] != before["srd_poster"] and '"epochs": 3' in after["srd_poster"]
    assert "oidn_quality" not in after["srd_poster"]  # the poster never sees OIDN


def test_a_transfer_setting_retrains_the_gated_model_and_not_the_poster(run_snakemake, tmp_path):
    # Snakemake reruns a job whose params changed: the poster, which has no chroma
    # transfer, must not carry the transfer's keys in its params.
    scenes = {"scenes": {"cornell_lamp": {"views": {"count": 3}}}}
    before = train_commands(run_snakemake, tmp_path, BASE | scenes)
    changed = BASE | scenes | {"train": {"transfer_sigmas": {"sigma_aux": 0.3}}}
    after = train_commands(run_snakemake, tmp_path, changed)
    assert after["srd"] != before["srd"] and '"sigma_aux": 0.3' in after["srd"]
    assert after["srd_poster"] == before["srd_poster"]
    assert "transfer" not in after["srd_poster"]


def test_an_independent_reference_half_replaces_the_top_rung_where_configured(
    run_snakemake, tmp_path
):
    # dispersion's halves (64 spp, independent sampler) are its ladder's top rung, so its
    # own ladder leaves out 64; cornell_lamp's stratified halves are not ladder renders.
    dispersion = {
        "views": {"count": 2},
        "usage": "evaluation",
        "reference_sampler": "independent",
        "spp_ladder": [4, 16],
    }
    config = BASE | {"scenes": {"cornell_lamp": {"views": {"count": 3}}, "dispersion": dispersion}}
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(config))
    proc = run_snakemake(tmp_path, "-n", "-p", "--cores", "2", configfile=path, timeout=300)
    noisy = re.findall(r"renders/(\w+)/v\d+/noisy_(\d+)spp\.exr --timing", proc.stdout)
    assert {int(spp) for scene, spp in noisy if scene == "dispersion"} == {4, 16}
    assert 64 in {int(spp) for scene, spp in noisy if scene == "cornell_lamp"}
    plans = dict(re.findall(r"runtime --scene (\w+) --plan '(\{.*?\})'", proc.stdout))
    assert json.loads(plans["dispersion"])["reference_rung"] == 64
    assert json.loads(plans["cornell_lamp"])["reference_rung"] is None
    assert "reference_half=" in proc.stdout  # the ladder's metrics score reference_a

    # A scene ladder that already has the half's spp, or lacks the input rung, is refused.
    for ladder, message in (([4, 16, 64], "is a rung already"), ([4], "lacks render.input_spp")):
        bad = BASE | {"scenes": {"dispersion": dispersion | {"spp_ladder": ladder}}}
        path.write_text(yaml.safe_dump(bad))
        proc = run_snakemake(tmp_path, "-n", "--cores", "2", configfile=path, check=False)
        assert proc.returncode != 0 and message in proc.stderr + proc.stdout


def test_extra_input_spp_renders_only_for_a_design_told_the_sample_count(run_snakemake, tmp_path):
    rooms = {
        "views": {"count": 4},
        "usage": "training",
        "extra_input_spp": [{"spp": 32, "views": 2}, {"spp": 64, "views": 2, "reference_spp": 512}],
    }
    config = BASE | {"scenes": {"cornell_lamp": {"views": {"count": 3}}, "random_rooms": rooms}}
    _, held_out = split_validation(
        [f"results/renders/random_rooms/v{i:03d}" for i in range(4)], 1, 3
    )
    held_out = {d.rsplit("/", 1)[1] for d in held_out}
    first_two = [v for v in ("v000", "v001", "v002", "v003") if v not in held_out][:2]

    def room_renders(jobs):
        noisy = {(w["view"], w["spp"]) for r, w in jobs if r == "render_noisy"}
        halves = {(w["view"], w["half"]) for r, w in jobs if r == "render_reference"}
        noisy = {(v, s) for v, s in noisy if v.startswith("v") and s != "16"}
        return noisy, halves

    plain = [
        (r, w)
        for r, w in dry_run_jobs(run_snakemake, tmp_path, config)
        if w.get("scene") == "random_rooms"
    ]
    assert room_renders(plain)[0] == set()
    told = config | {"train": {"design": "gated_spp"}}
    jobs = [
        (r, w)
        for r, w in dry_run_jobs(run_snakemake, tmp_path, told)
        if w.get("scene") == "random_rooms"
    ]
    noisy, halves = room_renders(jobs)
    assert noisy == {(v, s) for v in first_two for s in ("32", "64")}
    # The 64-spp group's cleaner references: both halves on its views.
    assert {(v, "b") for v in first_two} <= halves
    commands = train_commands(run_snakemake, tmp_path, told)
    pairs = re.search(r"--extra-inputs ((?:\d+:\S+ )+)", commands["srd"]).group(1).split()
    assert sorted(pairs) == sorted(
        f"{s}:results/renders/random_rooms/{v}" for v in first_two for s in (32, 64)
    )
    assert "--extra-inputs" not in commands["srd_poster"]


@pytest.mark.parametrize(
    ("usage", "groups", "message"),
    [
        ("training", [{"spp": 4096, "views": 1}], "extra_input_spp 4096 lies outside"),
        ("training", [{"spp": 64, "views": 4}], "views=4, but the scene has 3 training views"),
        ("training", [{"spp": 32, "views": 1}, {"spp": 32, "views": 2}], "[32, 32] repeat one"),
        ("training", [{"spp": 64, "views": 1, "reference_spp": 64}], "reference_spp=64 is not"),
        ("evaluation", [{"spp": 64, "views": 1}], "only scenes that SRd trains on"),
    ],
)
def test_a_bad_extra_input_spp_is_one_message_whatever_the_design(
    run_snakemake, tmp_path, usage, groups, message
):
    rooms = {"views": {"count": 4}, "usage": usage, "extra_input_spp": groups}
    config = BASE | {"scenes": {"cornell_lamp": {"views": {"count": 3}}, "random_rooms": rooms}}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(config))  # the default design: the pairs would not render
    proc = run_snakemake(tmp_path, "-n", "--cores", "2", configfile=path, check=False, timeout=300)
    assert proc.returncode != 0 and message in proc.stdout + proc.stderr


def test_a_config_that_only_renders_runs_for_its_targets(run_snakemake, tmp_path):
    """A render-only config (evaluation scenes, explicit targets: how validation renders
    are made) builds its DAG; the checks for training and test views belong to the jobs
    that need them."""
    scenes = {"scenes": {"random_rooms": {"views": {"count": 3}, "usage": "evaluation"}}}
    target = "results/renders/random_rooms/v001/noisy_16spp.exr"
    jobs = dry_run_plan(run_snakemake, tmp_path, BASE | scenes, target)
    assert [rule for rule, _, _ in jobs] == ["render_noisy"]
