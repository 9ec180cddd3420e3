# Config validation, input functions and wildcard constraints: all the Python of the
# workflow lives here; stage files only declare rules.
import functools
import json
import math
import os
import sys

from snakemake.utils import validate

from specdenoise.design import (
    DESIGN_KEYS,
    SPP_RANGE,
    TRANSFER_KEYS,
    aux_features,
    has_transfer,
    needs_oidn_guide,
    told_spp,
)
from specdenoise.errors import SpecdenoiseError
from specdenoise.render import check_sample_count
from specdenoise.runtime import DUAL_LINEAR, REFERENCE_HALF
from specdenoise.scenes import get_scene
from specdenoise.seeds import seed_for
from specdenoise.split import split_validation
from specdenoise.views import TRAINING_USAGES, scene_cameras, view_index, view_name


def _validate_config():
    """The schema's check (which also fills in its defaults); a failure is one line naming
    the key, not Snakemake's dump of the whole schema and config (2,500 lines)."""
    import jsonschema
    from snakemake.exceptions import WorkflowError

    try:
        validate(config, schema="../schemas/config.schema.yaml")
    except WorkflowError as exc:
        # Snakemake raises its error while handling jsonschema's.
        cause = exc.__context__
        if not isinstance(cause, jsonschema.ValidationError):
            raise
        where = ".".join(str(p) for p in cause.absolute_path) or "top level"
        raise ValueError(f"config: {where}: {cause.message}") from None


_validate_config()

# Rules call the `specdenoise` CLI installed beside the Python that runs Snakemake, so
# `.venv/bin/snakemake ...` works without activating the environment.
shell.prefix(
    f"set -euo pipefail; export PATH='{os.path.dirname(sys.executable)}':\"$PATH\"; "
)

RESULTS = "results"
LOGS = f"{RESULTS}/logs"
BENCHMARKS = f"{RESULTS}/benchmarks"
# Each job's per-frame compute seconds (specdenoise.timing), beside its benchmark TSV.
TIMINGS = f"{RESULTS}/timings"


# The interchange files, each path named once. Called with values (or **wildcards) they
# give a file; with the defaults, the wildcard pattern that a rule's output declares.
def render_dir(scene="{scene}", view="{view}"):
    return f"{RESULTS}/renders/{scene}/{view}"


def noisy(scene="{scene}", view="{view}", spp="{spp}", realization=0, **_):
    """Realization 0 is noisy_{spp}spp.exr; k ≥ 1 (or "{k}") adds _r{k}."""
    suffix = "" if realization in (0, "0") else f"_r{realization}"
    return f"{render_dir(scene, view)}/noisy_{spp}spp{suffix}.exr"


def reference(scene="{scene}", view="{view}", half="", **_):
    """The reference (half=""), or one of its independent halves ("a", "b", "{half}")."""
    suffix = f"_{half}" if half else ""
    return f"{render_dir(scene, view)}/reference{suffix}.exr"


def aux(scene="{scene}", view="{view}", **_):
    return f"{render_dir(scene, view)}/aux.exr"


def denoised(scene="{scene}", view="{view}", method="{method}", **_):
    return f"{RESULTS}/denoised/{scene}/{view}/{method}.exr"


wildcard_constraints:
    scene="[A-Za-z0-9_]+",
    view=r"v\d{3}",
    spp=r"\d+",
    k=r"\d+",
    half="a|b",
    model="srd|srd_poster",


def scene_config(scene):
    return config["scenes"][scene]


def reference_spp_of(scene, view=None):
    """The reference spp of a test view (view=None: any test view), or of a training
    view: training targets may be noisier than test references (render.train_reference_spp).
    """
    cfg, render = scene_config(scene), config["render"]
    test_spp = cfg.get("reference_spp", render["reference_spp"])
    if view is None or view not in train_views(scene) + expert_views(scene):
        return test_spp
    cleaner = [
        g["reference_spp"]
        for g in extra_input_groups(scene, view)
        if "reference_spp" in g
    ]
    if cleaner:
        return max(cleaner)
    return train_reference_spp_of(scene)


def train_reference_spp_of(scene):
    """The training views' reference spp (render.train_reference_spp, a scene may override it)."""
    cfg, render = scene_config(scene), config["render"]
    test_spp = cfg.get("reference_spp", render["reference_spp"])
    return cfg.get("train_reference_spp", render.get("train_reference_spp", test_spp))


def reference_sampler_of(scene):
    return scene_config(scene).get(
        "reference_sampler", config["render"]["reference_sampler"]
    )


def reference_spp_settings(scene):
    """(config key, spp) of the scene's test references and of its training views'."""
    settings = {("reference_spp", reference_spp_of(scene))}
    settings |= {
        ("train_reference_spp", reference_spp_of(scene, v))
        for v in train_views(scene) + expert_views(scene)
        if not any("reference_spp" in g for g in extra_input_groups(scene, v))
    }
    settings |= {
        ("extra_input_spp reference_spp", g["reference_spp"])
        for g in extra_input_groups(scene)
        if "reference_spp" in g
    }
    return sorted(settings)


@functools.cache
def srd_told_spp():
    return told_spp(srd_train_config("srd"))


def extra_input_groups(scene, view=None):
    """The scene's extra_input_spp groups (those holding ``view``), when SRd's design is
    told the sample count (else none: their renders stay out of the DAG). A group's
    views are the scene's first training views, validation views left out."""
    if not srd_told_spp():
        return []
    usable = views_outside_validation(scene)
    return [
        group
        for group in scene_config(scene).get("extra_input_spp", [])
        if view is None or view in usable[: group["views"]]
    ]


def views_outside_validation(scene):
    """The scene's training views that no training holds out, in order."""
    return [v for v in train_views(scene) if v not in validation_views(scene)]


def extra_inputs_of(scene, view):
    """(spp, view) training pairs of a view besides its input-spp ones."""
    return [(g["spp"], view) for g in extra_input_groups(scene, view)]


def _check_extra_inputs(scene):
    """Checked whatever the design, so that a config's mistake shows before it matters."""
    groups = scene_config(scene).get("extra_input_spp", [])
    where = f"config: scene {scene}: extra_input_spp"
    if groups and scene_config(scene)["usage"] not in ("train_test", "training"):
        raise ValueError(
            f"{where}: only scenes that SRd trains on can have extra inputs"
        )
    counts = [g["spp"] for g in groups]
    if len(set(counts)) != len(counts):
        raise ValueError(f"{where}: sample counts {counts} repeat one")
    usable = views_outside_validation(scene)
    for group in groups:
        if group["views"] > len(usable):
            raise ValueError(
                f"{where} {group['spp']}: views={group['views']}, but the scene has "
                f"{len(usable)} training views outside validation"
            )
        if group.get("reference_spp", math.inf) <= train_reference_spp_of(scene):
            raise ValueError(
                f"{where} {group['spp']}: reference_spp={group['reference_spp']} is not "
                f"above the training references' {train_reference_spp_of(scene)}"
            )
        if not SPP_RANGE[0] <= group["spp"] <= SPP_RANGE[1]:
            raise ValueError(
                f"{where} {group['spp']} lies outside the "
                f"sample counts the spp_level input covers, {SPP_RANGE[0]} … {SPP_RANGE[1]}"
            )
        if group["spp"] == config["render"]["input_spp"]:
            raise ValueError(f"{where} {group['spp']} is render.input_spp")


def _check_config():
    ladder = config["render"]["spp_ladder"]
    if config["render"]["input_spp"] not in ladder:
        raise ValueError(
            f"config: render.input_spp={config['render']['input_spp']} is not in render.spp_ladder={ladder}"
        )
    for scene in config["scenes"]:
        get_scene(scene)  # unknown names fail here, with the list of known scenes
        scene_ladder = spp_ladder_of(scene)
        if config["render"]["input_spp"] not in scene_ladder:
            raise ValueError(
                f"config: scene {scene}: spp_ladder={scene_ladder} lacks render.input_spp"
            )
        if reference_rung(scene) in scene_ladder:
            raise ValueError(
                f"config: scene {scene}: spp_ladder={scene_ladder} has the reference half's"
                f" {reference_rung(scene)} spp, which is a rung already"
            )
        for key, spp in reference_spp_settings(scene):
            _check_reference_spp(scene, key, spp)
        _check_extra_inputs(scene)
    _check_train_sizes()
    for scene in SCENES:
        validation_views(scene)  # too few views to hold some out: a message here
    _warn_noisy_references()


def _warn(message):
    print(f"config: warning: {message}", file=sys.stderr)


def _warn_noisy_references():
    """Valid, but probably not what was meant: said once, at parse time."""
    for scene in SCENES:
        if not test_views(scene):
            continue
        top, ref = max(spp_ladder_of(scene)), reference_spp_of(scene)
        if ref <= top:
            _warn(
                f"scene {scene}: its test references ({ref} spp) are no cleaner than its "
                f"spp ladder's top rung ({top} spp): errors against them "
                "measure the references' noise more than the methods'"
            )


def require_views(kind):
    """In the input functions of the jobs that need them (a config that only renders,
    for explicit targets, needs neither): a run that would train on nothing, or score
    nothing, fails as its DAG is built, not at that job."""
    usages = {s: scene_config(s)["usage"] for s in SCENES}
    if kind == "training" and not any(train_views(s) for s in SCENES):
        raise ValueError(
            "config: no scene gives SRd training views (a scene with usage train_test or "
            f"training is needed; the scenes' usages: {usages})"
        )
    if kind == "test" and not any(test_views(s) for s in SCENES):
        raise ValueError(
            "config: no scene has test views to denoise and score (a scene with usage "
            f"train_test or evaluation is needed; the scenes' usages: {usages})"
        )


def _check_train_sizes():
    """Settings of the train section that would fail only in training or inference (a
    crop larger than the image fails at once in training, with its own message)."""
    train = config["train"]
    if 2 * train["tile_overlap"] > train["tile"]:
        raise ValueError(
            f"config: train.tile_overlap={train['tile_overlap']} is more than half of "
            f"train.tile={train['tile']}"
        )
    if train.get("head") == "kpcn" and train["kernel_size"] % 2 == 0:
        raise ValueError(
            f"config: train.kernel_size={train['kernel_size']} must be odd (the kpcn head's "
            "kernels are centred on their pixel)"
        )


def _check_reference_spp(scene, key, spp):
    if spp % 2:
        raise ValueError(
            f"config: scene {scene}: {key}={spp} must be even "
            "(the reference is the mean of two independent halves)"
        )
    half = spp // 2
    check_sample_count(
        reference_sampler_of(scene), half, f"config: scene {scene}: half of {key}"
    )
    if config["render"]["reference_threads"] > 1 and half & (half - 1):
        # Measured: 576 and 600 spp on 2 threads differ between runs in the last
        # bits; 512 and 1024 are bit-identical (work split across threads).
        _warn(
            f"scene {scene}: reference halves of {half} spp on "
            f"{config['render']['reference_threads']} threads are not bit-reproducible; "
            "use a power of two"
        )


SCENES = sorted(config["scenes"])
# Scenes with test views (training scenes have none): tables, plots and figures.
EVALUATED_SCENES = [
    s for s in SCENES if config["scenes"][s]["usage"] not in TRAINING_USAGES
]


def cameras(scene):
    return scene_cameras(
        get_scene(scene).camera,
        scene_config(scene)["views"]
        | {"seed": seed_for(config["seed"], "views", scene)},
    )


def views_of(scene):
    return [view_name(i) for i in range(len(cameras(scene)))]


def camera_json(wildcards):
    return json.dumps(cameras(wildcards.scene)[view_index(wildcards.view)].to_dict())


def has_ladder(scene):
    return (
        scene_config(scene)["convergence"]
        and scene_config(scene)["usage"] not in TRAINING_USAGES
    )


def spp_ladder_of(scene):
    """Convergence scenes get the full ladder; the others only the denoisers' input."""
    if has_ladder(scene):
        return sorted(
            scene_config(scene).get("spp_ladder", config["render"]["spp_ladder"])
        )
    return [config["render"]["input_spp"]]


def reference_rung(scene):
    """The spp at which reference_a is the ladder's top rung, or None: an
    independent-sampler half renders the ladder's own estimator (specdenoise.runtime).
    """
    if (
        has_ladder(scene)
        and reference_sampler_of(scene) == "independent"
        and config["evaluate"]["runtime_metric"] in DUAL_LINEAR
    ):
        return reference_spp_of(scene) // 2
    return None


def noisy_seed(wildcards):
    """Realization k of a noisy render (k=0: noisy_{spp}spp.exr); independent of the references."""
    k = int(getattr(wildcards, "k", 0))
    return seed_for(
        config["seed"],
        "noisy",
        wildcards.scene,
        view_index(wildcards.view),
        int(wildcards.spp),
        k,
    )


def scene_variation(wildcards):
    """--variation of a procedural scene's view (each view its own scene), else nothing."""
    if not get_scene(wildcards.scene).procedural:
        return ""
    seed = seed_for(
        config["seed"], "variation", wildcards.scene, view_index(wildcards.view)
    )
    return f"--variation {seed}"


def aux_seed(wildcards):
    return seed_for(config["seed"], "aux", wildcards.scene, view_index(wildcards.view))


# Core-seconds per pixel-sample of a spectral render, measured at 128×96 (≈ 7 ms/spp on
# 2 threads for cornell_lamp; dispersion and metals up to 2× that), with a ×4 margin:
# cluster schedulers kill a job at its runtime, so it must scale with pixels × spp.
CORE_SECONDS_PER_SAMPLE = 4 * 2.3e-6


def render_runtime(spp, threads):
    """Minutes for a render job of ``spp`` samples per pixel on ``threads`` threads."""
    pixels = config["image"]["width"] * config["image"]["height"]
    return 5 + math.ceil(CORE_SECONDS_PER_SAMPLE * pixels * spp / threads / 60)


def noisy_runtime(wildcards, threads):
    return render_runtime(int(wildcards.spp), threads)


def noisy_spp(wildcards):
    return wildcards.spp


def reference_role(wildcards):
    return f"reference_{wildcards.half}"


def reference_half_spp(wildcards):
    return reference_spp_of(wildcards.scene, wildcards.view) // 2


def reference_sampler(wildcards):
    return reference_sampler_of(wildcards.scene)


def reference_runtime(wildcards, threads):
    return render_runtime(reference_half_spp(wildcards), threads)


def reference_seed(wildcards):
    role = {"a": "reference_a", "b": "reference_b"}[wildcards.half]
    return seed_for(config["seed"], role, wildcards.scene, view_index(wildcards.view))


# --- SRd models: the configured design, and the poster's for comparison --------
def srd_models():
    """Model names: "srd" (train.design) and, with train.poster_baseline, "srd_poster"."""
    poster = (
        config["train"]["poster_baseline"] and config["train"]["design"] != "poster"
    )
    return ["srd"] + (["srd_poster"] if poster else [])


# The train section's keys that no training reads: the expert's own settings
# (glass_expert_config_json), the export's precision and transfer cap (another one
# re-exports), which models the run trains, and inference's threads and tiles. As
# params of train_srd, any of them would retrain every model.
NOT_TRAINING_KEYS = (
    "glass_expert",
    "precision",
    "transfer_cap",
    "poster_baseline",
    "infer_threads",
    "tile",
    "tile_overlap",
)


def srd_train_config(model):
    """The train section a model is trained with (its loss, features, head by design)."""
    cfg = dict(config["train"], oidn_quality=config["denoise"]["oidn_quality"])
    for key in NOT_TRAINING_KEYS:
        cfg.pop(key, None)
    poster_epochs = cfg.pop("poster_epochs", None)
    if model == "srd_poster":
        cfg = {k: v for k, v in cfg.items() if k not in DESIGN_KEYS + TRANSFER_KEYS}
        cfg["design"] = "poster"
        cfg["epochs"] = poster_epochs
    if not needs_oidn_guide(cfg):
        cfg.pop("oidn_quality")  # a model that never sees OIDN's output
    return cfg


def split_view_counts_json():
    """The split's input: the number of views of each train/test scene, as JSON."""
    counts = {
        s: len(views_of(s)) for s in SCENES if scene_config(s)["usage"] == "train_test"
    }
    return json.dumps(counts)


def aux_needed():
    """The aux render feeds SRd when a model uses albedo/normal/depth, and OIDN when asked to."""
    srd_aux = any(aux_features(srd_train_config(m)) for m in srd_models())
    return srd_aux or config["denoise"]["oidn_aux"]


def view_renders(scene, view, ladder):
    files = [noisy(scene, view, spp) for spp in ladder]
    files += [reference(scene, view), *reference_halves_of(scene, view)]
    return files + ([aux(scene, view)] if aux_needed() else [])


def train_view_renders(scene, view, model="srd"):
    """What a model trains on per view: input-spp noisy renders (all realizations), aux,
    reference; for "srd", also its renders at other sample counts (extra_input_spp)."""
    spp = config["render"]["input_spp"]
    extra = [
        noisy(scene, view, spp, k)
        for k in range(1, config["render"]["train_realizations"])
    ]
    if model == "srd":
        extra += [noisy(scene, view, s) for s, _ in extra_inputs_of(scene, view)]
    return view_renders(scene, view, [spp]) + extra


def get_renders(scene):
    """Every render a scene needs, and no other: targets of `rule all`, so that a deleted
    render is rebuilt even when the results downstream of it are up to date."""
    files = [
        f
        for view in train_views(scene) + expert_views(scene)
        for f in train_view_renders(scene, view)
    ]
    files += [
        f
        for view in test_views(scene)
        for f in view_renders(scene, view, spp_ladder_of(scene))
    ]
    return files


def test_views(scene):
    """Views denoised and evaluated: the test split of train_test scenes, all views of
    evaluation scenes, none of training scenes."""
    usage = scene_config(scene)["usage"]
    if usage == "evaluation":
        return views_of(scene)
    if usage in TRAINING_USAGES:
        return []
    return split_of(scene)["test"]


def train_views(scene):
    usage = scene_config(scene)["usage"]
    if usage in ("evaluation", "glass_expert"):
        return []
    if usage == "training":
        return views_of(scene)
    return split_of(scene)["train"]


def expert_views(scene):
    """Views the glass expert trains on: every view of a glass_expert scene (SRd never
    trains on them)."""
    return views_of(scene) if scene_config(scene)["usage"] == "glass_expert" else []


@functools.cache
def trained_views(scene):
    """Every view a training reads (SRd's or the glass expert's)."""
    return frozenset(train_views(scene) + expert_views(scene))


@functools.cache
def validation_views(scene):
    """The trained views that the trainings hold out for validation (train.val_views per
    scene, drawn as specdenoise.train draws them from its view folders)."""
    views = sorted(trained_views(scene))
    if not views:
        return frozenset()
    try:
        _, held_out = split_validation(
            [f"{scene}/{v}" for v in views],
            config["train"]["val_views"],
            config["seed"],
        )
    except SpecdenoiseError as exc:
        split = (
            f" (views.count={len(views_of(scene))}, split.test_fraction="
            f"{config['split']['test_fraction']})"
            if scene_config(scene)["usage"] == "train_test"
            else ""
        )
        raise ValueError(
            f"config: {exc}{split}: give the scene more views or lower train.val_views"
        ) from None
    return frozenset(v.split("/")[1] for v in held_out)


def reference_halves_of(scene, view):
    """The halves whose mean is a view's reference: reference_a alone for the trained
    views outside validation when render.train_reference_halves is 1."""
    one = (
        config["render"]["train_reference_halves"] == 1
        and view in trained_views(scene)
        and view not in validation_views(scene)
        and not any("reference_spp" in g for g in extra_input_groups(scene, view))
    )
    return [reference(scene, view, half) for half in (("a",) if one else ("a", "b"))]


def second_reference_half(wildcards):
    """reference_b where the view has it; none (an empty input) where reference_a alone
    is the reference."""
    return reference_halves_of(wildcards.scene, wildcards.view)[1:]


def trainings_first(wildcards):
    """Priority of a per-view render: the trainings' inputs before the test views', so
    that the trainings, the run's critical path, start while test views still render.
    Set on the rules, not by `prioritize` in a profile, which would also make the
    trainings targets of every run, even of one that asks for a single file."""
    return int(wildcards.view in trained_views(wildcards.scene))


def split_of(scene):
    # Computed here with the same function the split rule runs, so the DAG is known
    # before the split file exists (no checkpoint needed).
    from specdenoise.split import split_views

    views = {scene: len(views_of(scene))}
    return split_views(views, config["split"]["test_fraction"], config["seed"])[scene]


# After the split: a view's reference spp depends on its side of it.
_check_config()


# --- SRd stage (train.smk): input functions below this line -------------------
SRD_MODEL = f"{RESULTS}/models/{{model}}"
# What train_srd leaves in the model folder (its resumable checkpoint.pt is not an
# output: Snakemake would delete it when a killed job fails).
SRD_MODEL_FILES = [
    f"{SRD_MODEL}/{name}"
    for name in ("config.json", "model.pt", "loss.csv", "loss.png")
]
SRD_ONNX = f"{SRD_MODEL}/srd.onnx"
INPUT_SPP = config["render"]["input_spp"]
# The glass expert: SRd ("srd") fine-tuned on the glass_expert scenes' views alone,
# exported into srd.onnx beside the model (specdenoise.infer). Only in the DAG when a
# scene has usage glass_expert.
GLASS_EXPERT = f"{RESULTS}/models/srd_glass_expert"
GLASS_EXPERT_FILES = [f"{GLASS_EXPERT}/{os.path.basename(f)}" for f in SRD_MODEL_FILES]
HAS_GLASS_EXPERT = any(scene_config(s)["usage"] == "glass_expert" for s in SCENES)


def srd_train_view_dirs():
    """Render folders of every training view of the train_test scenes (never a test view)."""
    return [render_dir(s, v) for s in SCENES for v in train_views(s)]


def get_srd_training_inputs(wildcards):
    """Per training view: the input-spp noisy renders (all realizations), aux, reference,
    and for "srd" its renders at other sample counts."""
    require_views("training")
    return [
        f
        for s in SCENES
        for v in train_views(s)
        for f in train_view_renders(s, v, wildcards.model)
    ]


def srd_extra_inputs_option(wildcards):
    """--extra-inputs SPP:DIR … of "srd"'s training (none for the poster's)."""
    if wildcards.model != "srd":
        return ""
    pairs = [
        f"{spp}:{render_dir(s, v)}"
        for s in SCENES
        for view in train_views(s)
        for spp, v in extra_inputs_of(s, view)
    ]
    return f"--extra-inputs {' '.join(pairs)}" if pairs else ""


def get_srd_denoise_inputs(wildcards):
    files = {
        "model": SRD_ONNX.format(model=wildcards.model),
        "noisy": noisy(wildcards.scene, wildcards.view, INPUT_SPP),
    }
    cfg = srd_train_config(wildcards.model)
    if aux_features(cfg):
        files["aux"] = aux(**wildcards)
    if needs_oidn_guide(cfg):
        files["oidn"] = denoised(wildcards.scene, wildcards.view, "oidn")
    return files


def srd_input_options(wildcards, input):
    """--aux and --oidn for the files get_srd_denoise_inputs added."""
    return " ".join(
        f"--{name} {input[name]}" for name in ("aux", "oidn") if name in input.keys()
    )


# The glass expert fine-tunes on the glass_expert scenes alone: it only ever runs near
# glass (docs/decisions.md, "The glass expert trained on glass rooms alone").
def glass_expert_view_dirs():
    return [render_dir(s, v) for s in SCENES for v in expert_views(s)]


def get_glass_expert_renders(wildcards):
    return [
        f for s in SCENES for v in expert_views(s) for f in train_view_renders(s, v)
    ]


def glass_expert_config_json(wildcards):
    """SRd's train section with the fine-tune's epochs and peak learning rate."""
    cfg = {**srd_train_config("srd"), **config["train"]["glass_expert"]}
    return json.dumps(cfg, sort_keys=True)


def get_export_inputs(wildcards):
    """The model folder's files, and the glass expert's for "srd" when there is one; an
    int8 export also reads the renders it calibrates on (each network's training views).
    """
    files = {"model": [f.format(model=wildcards.model) for f in SRD_MODEL_FILES]}
    expert = wildcards.model == "srd" and HAS_GLASS_EXPERT
    if expert:
        files["expert"] = GLASS_EXPERT_FILES
    if export_precision(wildcards) == "int8":
        files["calibration"] = get_srd_training_inputs(wildcards) + (
            get_glass_expert_renders(wildcards) if expert else []
        )
    return files


def export_precision(wildcards):
    """train.precision for "srd"; the poster's model stays float, as published."""
    return config["train"]["precision"] if wildcards.model == "srd" else "fp32"


def export_transfer_cap_option(wildcards):
    """--transfer-cap for "srd" where train.transfer_cap is set and the design has a
    chroma transfer; the poster's model has none."""
    cap = config["train"]["transfer_cap"]
    if wildcards.model != "srd" or cap is None or not has_transfer(config["train"]):
        return ""
    return f"--transfer-cap {cap}"


def folder_of(name):
    """A param: the folder of the rule's input ``name`` (a model folder's files)."""
    return lambda wildcards, input: os.path.dirname(input[name][0])


def export_expert_option(wildcards, input):
    return (
        f"--expert {os.path.dirname(input.expert[0])}"
        if "expert" in input.keys()
        else ""
    )


def srd_model_dir(wildcards, output):
    """The model folder: the one holding the rule's first output."""
    return os.path.dirname(output[0])


def srd_train_config_json(wildcards):
    return json.dumps(srd_train_config(wildcards.model), sort_keys=True)


def srd_outputs():
    files = []
    for model in srd_models():
        files += [f.format(model=model) for f in SRD_MODEL_FILES + [SRD_ONNX]]
        files += [denoised(s, v, model) for s in SCENES for v in test_views(s)]
    return files + (GLASS_EXPERT_FILES if HAS_GLASS_EXPERT else [])


# --- OIDN + composition stage (denoise.smk): input functions below this line --


def get_oidn_inputs(wildcards):
    """The input-spp noisy render, and the aux render when OIDN also gets albedo + normal."""
    files = {"noisy": noisy(wildcards.scene, wildcards.view, INPUT_SPP)}
    if config["denoise"]["oidn_aux"]:
        files["aux"] = aux(**wildcards)
    return files


def oidn_aux_option(wildcards, input):
    return f"--aux {input.aux} --oidn-aux" if config["denoise"]["oidn_aux"] else ""


def scene_exposure(wildcards):
    return scene_config(wildcards.scene)["exposure"]


def final_methods():
    """Final per SRd model: "final" from srd.exr, "final_poster" from srd_poster.exr."""
    return [m.replace("srd", "final") for m in srd_models()]


def denoise_outputs():
    return [
        denoised(s, v, method)
        for s in SCENES
        for v in test_views(s)
        for method in ("oidn", *final_methods())
    ]


# --- Evaluation stage (evaluate.smk): input functions below this line ---------
# Also used here: DENOISED and scene_exposure (denoise section), SRD_MODEL (SRd section).
EVAL_METRICS = f"{RESULTS}/metrics/{{scene}}/{{view}}"
TABLES = f"{RESULTS}/tables"


def denoised_methods():
    return ["oidn", *srd_models(), *final_methods()]


def get_ladder_renders(wildcards):
    return [
        noisy(wildcards.scene, wildcards.view, spp)
        for spp in spp_ladder_of(wildcards.scene)
    ]


def ladder_images(wildcards, input):
    """NAME=PATH arguments of the noisy ladder, e.g. noisy_64spp=…/noisy_64spp.exr, and
    reference_a, whose error against the halves' mean is ¼ of theirs (runtime's rung).
    """
    return " ".join(
        [
            f"noisy_{spp}spp={path}"
            for spp, path in zip(
                spp_ladder_of(wildcards.scene), input.noisy, strict=True
            )
        ]
        + [f"{REFERENCE_HALF}={input.halves[0]}"]
    )


def get_denoised(wildcards):
    return {m: denoised(wildcards.scene, wildcards.view, m) for m in denoised_methods()}


def denoised_images(wildcards, input):
    """NAME=PATH arguments of every denoised image of a view."""
    return " ".join(f"{m}={input[m]}" for m in denoised_methods())


def view_metrics_files(scene):
    files = []
    for view in test_views(scene):
        base = EVAL_METRICS.format(scene=scene, view=view)
        files += [f"{base}/noisy.json", f"{base}/denoised.json"]
    return files


def noise_floor_metrics_files(scene):
    return [
        f"{EVAL_METRICS.format(scene=scene, view=view)}/noise_floor.json"
        for view in test_views(scene)
    ]


def get_scene_metrics(wildcards):
    return {
        "metrics": view_metrics_files(wildcards.scene),
        "noise_floor": noise_floor_metrics_files(wildcards.scene),
    }


def get_all_metrics(wildcards):
    require_views("test")
    return {
        "metrics": [f for s in SCENES for f in view_metrics_files(s)],
        "noise_floor": [f for s in SCENES for f in noise_floor_metrics_files(s)],
        "runtime": [f"{TABLES}/runtime_{s}.csv" for s in EVALUATED_SCENES],
    }


def timing_of(benchmark):
    """The timing JSON of the job whose benchmark TSV this is (same relative path)."""
    return TIMINGS + benchmark.removeprefix(BENCHMARKS).removesuffix(".tsv") + ".json"


def runtime_plan(scene):
    """The jobs whose times add up to each method's time, per view: their benchmark
    TSVs (wall time) under ``times``, their timing JSONs (per-frame compute) under
    ``compute``, each {method: {view: [file, ...]}}. Final = noisy input + aux + SRd +
    OIDN + composition.
    """

    def bench(rule, view, **more):
        return rule.benchmark.format(scene=scene, view=view, **more)

    spp_in = config["render"]["input_spp"]
    times = {}
    for spp in spp_ladder_of(scene):
        times[f"noisy_{spp}spp"] = {
            v: [bench(rules.render_noisy, v, spp=spp)] for v in test_views(scene)
        }
    for v in test_views(scene):
        noisy_time = bench(rules.render_noisy, v, spp=spp_in)
        aux_times = [bench(rules.render_aux, v)] if aux_needed() else []
        srd = bench(rules.denoise_srd, v, model="srd")
        oidn = bench(rules.denoise_oidn, v)
        # OIDN reads the aux render only when denoise.oidn_aux is set.
        oidn_aux = aux_times if config["denoise"]["oidn_aux"] else []
        # A guided SRd reads OIDN's output, so its time includes OIDN's.
        guide = [oidn] if needs_oidn_guide(srd_train_config("srd")) else []
        times.setdefault("srd", {})[v] = [noisy_time, *aux_times, *guide, srd]
        times.setdefault("oidn", {})[v] = [noisy_time, *oidn_aux, oidn]
        times.setdefault("final", {})[v] = [
            noisy_time,
            *aux_times,
            srd,
            oidn,
            bench(rules.compose, v),
        ]
    times["reference"] = {
        v: [bench(rules.render_reference, v, half=h) for h in "ab"]
        for v in test_views(scene)
    }
    if reference_rung(scene):
        times[REFERENCE_HALF] = {
            v: [bench(rules.render_reference, v, half="a")] for v in test_views(scene)
        }
    compute = {
        method: {v: [timing_of(p) for p in paths] for v, paths in views.items()}
        for method, views in times.items()
    }
    return {
        "input_spp": spp_in,
        "reference_spp": reference_spp_of(scene),
        "ladder": spp_ladder_of(scene),
        "reference_rung": reference_rung(scene),
        "times": times,
        "compute": compute,
    }


def get_runtime_benchmarks(wildcards):
    """The benchmark TSVs and timing JSONs that the scene's runtime table reads."""
    plan = runtime_plan(wildcards.scene)
    return sorted(
        {
            p
            for key in ("times", "compute")
            for views in plan[key].values()
            for ps in views.values()
            for p in ps
        }
    )


def runtime_plan_json(wildcards):
    return json.dumps(runtime_plan(wildcards.scene), sort_keys=True)


def evaluate_outputs():
    files = [
        f"{TABLES}/{name}.{ext}"
        for name in ("table1", "table2")
        for ext in ("csv", "md")
    ]
    files += [f"{TABLES}/comparisons.{ext}" for ext in ("csv", "md")]
    files += [f"{RESULTS}/summary.md"]
    files += [f"{RESULTS}/report/loss_{model}.png" for model in srd_models()]
    for scene in EVALUATED_SCENES:
        files += [f"{TABLES}/runtime_{scene}.{ext}" for ext in ("csv", "md")]
        files += [
            f"{RESULTS}/plots/error_vs_time_{scene}.{ext}" for ext in ("png", "svg")
        ]
        files += [f"{RESULTS}/figures/{scene}/{view}.png" for view in test_views(scene)]
    return files


# --- Scene previews (preview.smk): input functions below this line ------------


def get_preview_inputs(wildcards):
    """The first test view's noisy render at the scene's lowest spp, and its reference;
    for a scene without test views, its first view at the input spp. Renders the run
    makes anyway (a training view's lowest rung would be rendered for the preview alone).
    """
    scene = wildcards.scene
    tested = test_views(scene)
    view = (tested or views_of(scene))[0]
    spp = spp_ladder_of(scene)[0] if tested else INPUT_SPP
    return {"noisy": noisy(scene, view, spp), "reference": reference(scene, view)}


def preview_outputs():
    return [f"{RESULTS}/previews/{scene}.png" for scene in SCENES]


# --- All targets ----------------------------------------------------------------


def get_final_output():
    files = [f"{RESULTS}/split.json"]
    for scene in SCENES:
        files += get_renders(scene)
    return (
        files
        + srd_outputs()
        + denoise_outputs()
        + evaluate_outputs()
        + preview_outputs()
    )
