"""Which Mitsuba sampler should render the references? Noise floor, equal time and bias.

The references' own noise sets the floor under every metric: two references of one
view rendered with different seeds differ by twice the reference's error variance.
Mitsuba's ``independent`` sampler draws each sample's wavelength at random, while
``stratified``, ``multijitter``, ``orthogonal`` and ``ldsampler`` stratify it per
pixel, which can cut the hue (chroma) noise of a spectral render severalfold. This
script measures, per registered scene and sampler, at the pipeline's resolution,
cameras and exposures (from the config):

1. the ref-vs-ref noise floor: display-referred chroma and luma MSE between two
   renders with different seeds (the seeds of the pipeline's reference halves),
   averaged over the chosen views;
2. the render time relative to ``independent``, sampler by sampler in one process and
   alternating (median of per-round ratios), and from it the floor at equal time
   (floor × time ratio, since noise variance scales as 1/spp);
3. bias: each sampler's mean image (its two renders averaged) against an
   ``independent`` render at a higher sample count (two halves with seeds of their
   own), by a Welch t-test per block of pixels (luminance and R,G,B) whose variances
   come from each side's own pair, Šidák-corrected over the blocks, and a z-test of
   the whole image's mean. ``independent``'s own pair goes through the same test as a
   control of the test's calibration.

It also lists how each sampler rounds a requested sample count (``sample_count()``
of the loaded sampler): a sampler that silently renders more samples than asked
would make an equal-spp comparison unfair.

    .venv/bin/python benchmarks/bench_reference_samplers.py [--scenes ...] [--spp 1024] [--views 0 5]

Prints Markdown tables and writes them to ``--out`` (default /tmp/samplers.md).
With ``--cache DIR`` each render is kept as .npz (with its seconds) and reused, so a
rerun repeats only the analysis; its time ratios are then those of the first run.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy import stats

from specdenoise import color, exr
from specdenoise.render import SAMPLERS, render
from specdenoise.scenes import get_scene
from specdenoise.seeds import seed_for
from specdenoise.variant import mitsuba
from specdenoise.views import Camera, scene_cameras

REPO = Path(__file__).resolve().parents[1]
SCHEMA = REPO / "workflow" / "schemas" / "config.schema.yaml"
BASELINE = "independent"
# The pipeline's reference halves: their render role and the seed roles of the two halves,
# so that the independent pair here is the pipeline's own pair of reference halves.
RENDER_ROLE = "reference_a"
PAIR_SEED_ROLES = ("reference_a", "reference_b")
# Relative difference of two means of one constant value summed in float32 in different orders.
FLOAT_ROUNDING = 1e-5
PROBE_COUNTS = (16, 64, 256, 512, 1000, 1024, 2048, 4096)


# --- configuration: the scene options exactly as the workflow sees them ----------------


def schema_scene_defaults() -> dict:
    """Defaults of a ``scenes.<name>`` entry (and of its ``views``) from the config schema,
    i.e. what Snakemake's ``validate`` fills in before ``common.smk`` reads the config."""
    schema = yaml.safe_load(SCHEMA.read_text())
    scene_props = schema["properties"]["scenes"]["additionalProperties"]["properties"]
    defaults = {k: v["default"] for k, v in scene_props.items() if "default" in v}
    view_props = scene_props["views"]["properties"]
    defaults["views"] = {k: v["default"] for k, v in view_props.items() if "default" in v}
    return defaults


def scene_options(config: dict, name: str) -> dict:
    defaults = schema_scene_defaults()
    options = defaults | config["scenes"].get(name, {})
    options["views"] = defaults["views"] | options.get("views", {})
    return options


def scene_camera_list(config: dict, name: str) -> list[Camera]:
    """Replicates ``cameras()`` of workflow/rules/common.smk."""
    views = scene_options(config, name)["views"]
    return scene_cameras(
        get_scene(name).camera, views | {"seed": seed_for(config["seed"], "views", name)}
    )


# --- sample counts ------------------------------------------------------------------------


def mitsuba_sample_count(sampler: str, requested: int) -> int:
    """What Mitsuba makes of ``requested``: ``sample_count()`` after ``set_sample_count``
    (the call ``mi.render(scene, spp=...)`` makes), with its rounding warnings muted."""
    mi = mitsuba("llvm_ad_spectral")
    previous = mi.log_level()
    mi.set_log_level(mi.LogLevel.Error)
    try:
        loaded = mi.load_dict({"type": sampler, "sample_count": requested})
        loaded.set_sample_count(requested)
        return int(loaded.sample_count())
    finally:
        mi.set_log_level(previous)


def is_prime(n: int) -> bool:
    return n >= 2 and all(n % d for d in range(2, math.isqrt(n) + 1))


def sampler_spp(sampler: str, spp: int) -> int:
    """The largest sample count ≤ ``spp`` that ``sampler`` renders as is.

    ``orthogonal`` needs a prime squared (it rounds 1024 *up* to 37² = 1369), so it
    gets the largest prime square below; the others must accept ``spp`` unchanged.
    """
    count = spp
    if sampler == "orthogonal":
        count = max(p * p for p in range(2, math.isqrt(spp) + 1) if is_prime(p))
    actual = mitsuba_sample_count(sampler, count)
    if actual != count:
        raise SystemExit(f"{sampler}: Mitsuba renders {actual} spp when asked for {count}")
    return count


def sample_count_table(counts=PROBE_COUNTS) -> list[str]:
    lines = ["| sampler | " + " | ".join(f"{n}" for n in counts) + " |"]
    lines.append("|---" * (len(counts) + 1) + "|")
    for sampler in SAMPLERS:
        cells = []
        for n in counts:
            actual = mitsuba_sample_count(sampler, n)
            cells.append(f"{n}" if actual == n else f"**{actual}**")
        lines.append(f"| {sampler} | " + " | ".join(cells) + " |")
    return lines


# --- rendering --------------------------------------------------------------------------------


@dataclass
class Job:
    scene: str
    width: int
    height: int
    threads: int
    root_seed: int
    cache: Path | None = None


@dataclass
class SceneRenders:
    """Two renders per (sampler, view) and the render seconds of each round."""

    pairs: dict[str, list[tuple[np.ndarray, np.ndarray]]] = field(default_factory=dict)
    spp: dict[str, int] = field(default_factory=dict)
    seconds: dict[str, list[float]] = field(default_factory=dict)
    time_ratios: dict[str, list[float]] = field(default_factory=dict)
    # Per bias view, the truth's two independent halves (independent sampler, truth_spp / 2 each).
    truths: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    truth_spp: int = 0


def render_rgb(job: Job, camera: Camera, spp: int, seed: int, sampler: str):
    """RGB and render seconds; with ``job.cache`` set, both are kept in (and reused from) an
    .npz per render, so that the analysis can be rerun without rendering again."""
    key = json.dumps([job.scene, sampler, spp, seed, job.width, job.height, camera.to_dict()])
    path = job.cache / f"{hashlib.sha256(key.encode()).hexdigest()[:20]}.npz" if job.cache else None
    if path is not None and path.is_file():
        with np.load(path) as cached:
            return cached["rgb"], float(cached["seconds"])
    channels, seconds, _ = render(
        job.scene, camera, job.width, job.height, spp, seed, RENDER_ROLE, job.threads, sampler
    )
    rgb = exr.stack(channels, exr.COLOR, f"{job.scene} {sampler} seed {seed}")
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, rgb=rgb, seconds=seconds)
    return rgb, seconds


def log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def render_round(job: Job, camera: Camera, seed: int, order: list[str], spps: dict) -> dict:
    """One render per sampler with the same seed, back to back: {sampler: (rgb, seconds)}."""
    out = {}
    for sampler in order:
        rgb, seconds = render_rgb(job, camera, spps[sampler], seed, sampler)
        log(f"  {job.scene} {sampler:<12} {spps[sampler]:5d} spp seed {seed:10d}: {seconds:6.2f} s")
        out[sampler] = (rgb, seconds)
    return out


def render_scene(job: Job, cameras: dict[int, Camera], spp: int, truth_spp: int, bias_views):
    """Every sampler's pair per view (rounds alternate the sampler order), then the truths."""
    renders = SceneRenders(spp={s: sampler_spp(s, spp) for s in SAMPLERS}, truth_spp=truth_spp)
    round_index = 0
    for view, camera in cameras.items():
        rounds = []
        for role in PAIR_SEED_ROLES:
            seed = seed_for(job.root_seed, role, job.scene, view)
            shift = round_index % len(SAMPLERS)
            order = list(SAMPLERS[shift:] + SAMPLERS[:shift])
            rounds.append(render_round(job, camera, seed, order, renders.spp))
            round_index += 1
        for sampler in SAMPLERS:
            renders.pairs.setdefault(sampler, []).append(
                (rounds[0][sampler][0], rounds[1][sampler][0])
            )
            for done in rounds:
                seconds = done[sampler][1]
                renders.seconds.setdefault(sampler, []).append(seconds)
                renders.time_ratios.setdefault(sampler, []).append(seconds / done[BASELINE][1])
    for view in bias_views:
        renders.truths.append(render_truth(job, view, cameras[view], truth_spp))
    return renders


def render_truth(job: Job, view: int, camera: Camera, truth_spp: int):
    """The bias test's reference: two independent halves of truth_spp / 2 (seeds of their own),
    so that its variance, rare bright paths included, is measured on itself."""
    halves = []
    for role in PAIR_SEED_ROLES:
        seed = seed_for(job.root_seed, role, job.scene, view, "bias_truth", truth_spp)
        rgb, seconds = render_rgb(job, camera, truth_spp // 2, seed, BASELINE)
        log(
            f"  {job.scene} truth half (independent) {truth_spp // 2} spp view {view}: {seconds:.2f} s"
        )
        halves.append(rgb)
    return tuple(halves)


# --- noise floor and equal time ------------------------------------------------------------


def noise_floor_rows(renders: SceneRenders, exposure: float) -> dict[str, dict]:
    rows = {}
    for sampler, pairs in renders.pairs.items():
        rows[sampler] = {
            "spp": renders.spp[sampler],
            "chroma": statistics.fmean(color.chroma_mse(a, b, exposure) for a, b in pairs),
            "luma": statistics.fmean(color.luma_mse(a, b, exposure) for a, b in pairs),
            "seconds": statistics.median(renders.seconds[sampler]),
            "time_ratio": statistics.median(renders.time_ratios[sampler]),
        }
    base = rows[BASELINE]
    for row in rows.values():
        for metric in ("chroma", "luma"):
            row[f"{metric}_ratio"] = row[metric] / base[metric]
            # Variance ∝ 1/spp: in the baseline's time a sampler's floor scales by its time ratio.
            row[f"{metric}_equal_time"] = row[f"{metric}_ratio"] * row["time_ratio"]
    return rows


# --- bias ----------------------------------------------------------------------------------


@dataclass
class Estimate:
    """A per-pixel Monte Carlo estimate (H×W or H×W×C) and an estimate of its variance."""

    mean: np.ndarray
    var: np.ndarray


def pair_estimate(a: np.ndarray, b: np.ndarray) -> Estimate:
    """The mean of two independent renders of one pixel, a and b, each of variance σ²:
    Var[(a+b)/2] = σ²/2 and E[(a−b)²] = 2σ², so (a−b)²/4 estimates the mean's variance
    without bias, from one degree of freedom per pixel. It is the sampler's real
    variance (stratification included), since the two seeds are independent.

    Each side of the bias test gets its variance from its own pair: a variance taken
    from other renders misses the rare bright paths (probability ~1/spp per pixel)
    that a render happens to catch, and such a pixel would then reject wrongly. With
    its own pair, one such path in one half moves the mean by f/2 and the variance
    estimate to f²/4, i.e. t ≈ 1."""
    return Estimate((a + b) / 2.0, (a - b) ** 2 / 4.0)


def to_blocks(x: np.ndarray, size: int) -> np.ndarray:
    """H×W[×C] → (blocks, size², [C]); edge rows/columns that do not fill a block are dropped."""
    h, w = (x.shape[0] // size) * size, (x.shape[1] // size) * size
    tiles = x[:h, :w].reshape(h // size, size, w // size, size, *x.shape[2:])
    return np.swapaxes(tiles, 1, 2).reshape(-1, size * size, *x.shape[2:])


def block_stats(est: Estimate, size: int):
    """Block means, the variance of each block mean, and its Satterthwaite degrees of freedom.

    Pixels are rendered independently (box filter, per-pixel sample streams), so the
    variance of a block mean is Σ var_i / n². That sum mixes n one-dof terms with unequal
    weights: ν = (Σ w_i)² / Σ w_i², with Σ w_i² estimated by Σ v_i² / 3 (E[d⁴] = 3σ⁴ for a
    normal difference d), capped at n. Heavy-tailed pixels (fireflies) make ν smaller,
    which makes the test more conservative, not less. The ``pixel_correlation_check``
    diagnostic tests the independence assumption.
    """
    means, var = to_blocks(est.mean, size), to_blocks(est.var, size)
    n = means.shape[1]
    var_sum = var.sum(axis=1)
    var_sq = (var**2).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        dof = np.minimum(n, np.where(var_sq > 0, 3.0 * var_sum**2 / var_sq, n))
    return means.mean(axis=1), var_sum / n**2, dof


def welch_pvalues(tested: list[Estimate], truth: list[Estimate], size: int) -> np.ndarray:
    """Two-sided Welch t-test per block (and channel) over all views. A block whose four
    renders are constant pixel by pixel is untested (NaN: black background, a visible
    emitter) if the two sides agree to float32 accumulation rounding, rejected (0) if not."""
    pvalues = []
    for est_t, est_r in zip(tested, truth, strict=True):
        m_t, v_t, dof_t = block_stats(est_t, size)
        m_r, v_r, dof_r = block_stats(est_r, size)
        v = v_t + v_r
        with np.errstate(divide="ignore", invalid="ignore"):
            dof = v**2 / (v_t**2 / dof_t + v_r**2 / dof_r)
            t = np.abs(m_t - m_r) / np.sqrt(v)
            p = 2.0 * stats.t.sf(t, np.maximum(dof, 1.0))
        agree = np.abs(m_t - m_r) <= FLOAT_ROUNDING * np.maximum(np.abs(m_t), np.abs(m_r))
        p = np.where(v > 0, p, np.where(agree, np.nan, 0.0))
        pvalues.append(p.ravel())
    return np.concatenate(pvalues)


def sidak(pvalues: np.ndarray, alpha: float) -> dict:
    """Family-wise (Šidák) view of per-block p-values: the adjusted minimum, and how many
    blocks fall under the per-block level that keeps the family-wise error at α."""
    p = pvalues[np.isfinite(pvalues)]
    m = p.size
    p_min = float(p.min()) if m else 1.0
    per_block_level = -math.expm1(math.log1p(-alpha) / m) if m else 0.0
    return {
        "blocks": m,
        "p_min": p_min,
        "p_family": -math.expm1(m * math.log1p(-p_min)) if m else 1.0,
        "rejected": int((p < per_block_level).sum()),
    }


def image_mean_test(tested: list[Estimate], truth: list[Estimate]) -> dict:
    """z-test of the mean over all pixels and views (per channel if the estimates have one)."""
    axes = (0, 1, 2)
    mean_t = np.stack([e.mean for e in tested]).mean(axis=axes)
    mean_r = np.stack([e.mean for e in truth]).mean(axis=axes)
    pixels = sum(e.mean.shape[0] * e.mean.shape[1] for e in tested)
    var = sum(e.var.sum(axis=(0, 1)) for e in tested + truth) / pixels**2
    z = (mean_t - mean_r) / np.sqrt(var)
    return {"rel_diff": mean_t / mean_r - 1.0, "z": z, "p": 2.0 * stats.norm.sf(np.abs(z))}


def pixel_correlation_check(a: np.ndarray, b: np.ndarray, size: int) -> float:
    """Variance of block means measured directly over that predicted from independent pixels.

    With d = a − b per pixel, E[(Σ d)²] = Σ E[d²] if pixels are uncorrelated. A ratio well
    above 1 means neighbouring pixels share noise and the block test is anti-conservative.
    """
    d = to_blocks(a - b, size)
    return float((d.sum(axis=1) ** 2).sum() / (d**2).sum())


def bias_rows(renders: SceneRenders, block: int, alpha: float) -> dict[str, dict]:
    views = len(renders.truths)
    truth_rgb = [pair_estimate(a, b) for a, b in renders.truths]
    truth_lum = [pair_estimate(color.luminance(a), color.luminance(b)) for a, b in renders.truths]
    rows = {}
    for sampler in SAMPLERS:
        pairs = renders.pairs[sampler][:views]
        rgb = [pair_estimate(a, b) for a, b in pairs]
        lum = [pair_estimate(color.luminance(a), color.luminance(b)) for a, b in pairs]
        luma_test = sidak(welch_pvalues(lum, truth_lum, block), alpha)
        rgb_test = sidak(welch_pvalues(rgb, truth_rgb, block), alpha)
        mean_lum, mean_rgb = image_mean_test(lum, truth_lum), image_mean_test(rgb, truth_rgb)
        rows[sampler] = {
            "luma": luma_test,
            "rgb": rgb_test,
            "mean_lum": mean_lum,
            "mean_rgb": mean_rgb,
            "correlation": statistics.fmean(
                pixel_correlation_check(color.luminance(a), color.luminance(b), block)
                for a, b in pairs
            ),
            # Three tests per sampler (luma blocks, RGB blocks, image mean): Bonferroni over them.
            "biased": min(luma_test["p_family"], rgb_test["p_family"], float(mean_lum["p"]))
            < alpha / 3,
        }
    return rows


# --- report --------------------------------------------------------------------------------


def fmt(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}g}"


def floor_table(rows: dict[str, dict]) -> list[str]:
    lines = [
        (
            "| sampler | spp | chroma floor | ×indep | luma floor | ×indep | render s (median) "
            "| time ×indep | chroma @ equal time ×indep | luma @ equal time ×indep |"
        ),
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for sampler, r in rows.items():
        lines.append(
            f"| {sampler} | {r['spp']} | {r['chroma']:.3e} | {fmt(r['chroma_ratio'])} | {r['luma']:.3e} "
            f"| {fmt(r['luma_ratio'])} | {r['seconds']:.2f} | {fmt(r['time_ratio'])} "
            f"| {fmt(r['chroma_equal_time'])} | {fmt(r['luma_equal_time'])} |"
        )
    return lines


def bias_table(rows: dict[str, dict], alpha: float) -> list[str]:
    lines = [
        (
            "| sampler | Y mean rel. diff | Y mean z (p) | R,G,B mean rel. diff "
            "| Y blocks: min p · Šidák p · rejected/N | RGB blocks: Šidák p · rejected/N "
            f"| pixel corr. check | biased (α={alpha}) |"
        ),
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for sampler, r in rows.items():
        name = f"{sampler} (control)" if sampler == BASELINE else sampler
        y, c, ml, mc = r["luma"], r["rgb"], r["mean_lum"], r["mean_rgb"]
        rgb_diff = " / ".join(f"{100 * d:+.2f} %" for d in mc["rel_diff"])
        lines.append(
            f"| {name} | {100 * float(ml['rel_diff']):+.2f} % | {float(ml['z']):+.1f} ({fmt(float(ml['p']), 2)}) "
            f"| {rgb_diff} | {fmt(y['p_min'], 2)} · {fmt(y['p_family'], 2)} · {y['rejected']}/{y['blocks']} "
            f"| {fmt(c['p_family'], 2)} · {c['rejected']}/{c['blocks']} | {r['correlation']:.2f} "
            f"| {'**yes**' if r['biased'] else 'no'} |"
        )
    return lines


def recommend(floors: dict[str, dict], bias: dict[str, dict]) -> str:
    """The unbiased sampler with the lowest chroma floor at equal time."""
    unbiased = [s for s in SAMPLERS if not bias[s]["biased"]]
    return min(unbiased, key=lambda s: floors[s]["chroma_equal_time"]) if unbiased else BASELINE


def summary_lines(results: dict[str, tuple[dict, dict]]) -> list[str]:
    lines = [
        "## Summary",
        "",
        (
            "| sampler | chroma @ equal time ×indep (geo. mean over scenes) | time ×indep (median) "
            "| scenes flagged biased |"
        ),
        "|---|---:|---:|---|",
    ]
    overall = {}
    for sampler in SAMPLERS:
        gains = [floors[sampler]["chroma_equal_time"] for floors, _ in results.values()]
        times = [floors[sampler]["time_ratio"] for floors, _ in results.values()]
        flagged = [scene for scene, (_, bias) in results.items() if bias[sampler]["biased"]]
        overall[sampler] = (math.exp(statistics.fmean(map(math.log, gains))), flagged)
        lines.append(
            f"| {sampler} | {fmt(overall[sampler][0])} | {fmt(statistics.median(times))} "
            f"| {', '.join(flagged) or '—'} |"
        )
    lines.append("")
    for scene, (floors, bias) in results.items():
        lines.append(
            f"- {scene}: lowest unbiased chroma floor at equal time: **{recommend(floors, bias)}**"
        )
    clean = [s for s in SAMPLERS if not overall[s][1]]
    best = min(clean, key=lambda s: overall[s][0]) if clean else BASELINE
    lines.append(f"- overall (unbiased on every scene, best geometric-mean gain): **{best}**")
    return lines


# --- driver --------------------------------------------------------------------------------


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--config", default=str(REPO / "config" / "config.yaml"))
    p.add_argument("--scenes", nargs="+", help="default: every scene of the config")
    p.add_argument("--spp", type=int, default=1024, help="spp of each sampler's renders")
    p.add_argument("--views", type=int, nargs="+", default=[0, 5], help="view indices")
    p.add_argument(
        "--truth-spp",
        type=int,
        default=4096,
        help="spp of the independent bias reference (two halves)",
    )
    p.add_argument(
        "--bias-views", type=int, help="test bias on the first N views only (default: all)"
    )
    p.add_argument("--block", type=int, default=4, help="side of the bias-test blocks in pixels")
    p.add_argument("--alpha", type=float, default=0.01, help="family-wise level of the bias tests")
    p.add_argument("--threads", type=int, default=0, help="render threads (0: all cores)")
    p.add_argument("--out", default="/tmp/samplers.md", help="Markdown report path")
    p.add_argument(
        "--cache", type=Path, help="keep renders (and their seconds) here and reuse them on rerun"
    )
    return p.parse_args(argv)


def scene_section(args, config: dict, name: str, width: int, height: int):
    options = scene_options(config, name)
    all_cameras = scene_camera_list(config, name)
    cameras = {v: all_cameras[v] for v in args.views}
    job = Job(name, width, height, args.threads, config["seed"], args.cache)
    bias_views = args.views[: args.bias_views or len(args.views)]
    log(f"{name}: views {args.views}, bias views {bias_views}, exposure {options['exposure']}")
    renders = render_scene(job, cameras, args.spp, args.truth_spp, bias_views)
    floors = noise_floor_rows(renders, options["exposure"])
    bias = bias_rows(renders, args.block, args.alpha)
    lines = [
        f"## {name}",
        "",
        (
            f"Exposure {options['exposure']}, views {args.views}, {width}×{height}; ref-vs-ref floors "
            "(display-referred MSE between two seeds) averaged over the views; time ratios: median of "
            f"{len(renders.time_ratios[BASELINE])} alternating rounds."
        ),
        "",
        *floor_table(floors),
        "",
        (
            f"Bias against an independent {args.truth_spp}-spp render per view (two halves of "
            f"{args.truth_spp // 2} spp; views {bias_views}), "
            f"{args.block}×{args.block}-pixel blocks:"
        ),
        "",
        *bias_table(bias, args.alpha),
        "",
    ]
    return lines, floors, bias


def main(argv=None) -> None:
    args = parse_args(argv)
    config = yaml.safe_load(Path(args.config).read_text())
    width, height = config["image"]["width"], config["image"]["height"]
    scenes = args.scenes or sorted(config["scenes"])
    start, load_start = time.perf_counter(), os.getloadavg()[0]
    report = [
        "# Reference samplers: noise floor, equal time, bias",
        "",
        (
            f"Requested sample counts → what `sample_count()` gives (bold: rounded). Renders here: "
            f"{args.spp} spp, orthogonal {sampler_spp('orthogonal', args.spp)} (largest prime² ≤ {args.spp})."
        ),
        "",
        *sample_count_table(),
        "",
    ]
    results = {}
    for name in scenes:
        lines, floors, bias = scene_section(args, config, name, width, height)
        report += lines
        results[name] = (floors, bias)
    report += summary_lines(results)
    wall = time.perf_counter() - start
    report += [
        "",
        (
            f"Wall time {wall / 60:.1f} min; 1-min load average {load_start:.2f} at start, "
            f"{os.getloadavg()[0]:.2f} at end ({os.cpu_count()} CPUs)."
        ),
    ]
    text = "\n".join(report) + "\n"
    print(text)
    Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
