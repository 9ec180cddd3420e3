"""Compare SRd designs on validation views only: train each, then denoise and score the
held-out training views (one per scene, ``train.val_views``) exactly as the CLI does.

For every design (a JSON of ``train`` config keys over the config's own), this script
trains a model on the training views of the default run's renders (the validation
views are excluded by :func:`specdenoise.split.split_validation`, the same split
training uses), exports it to ONNX, runs ``denoise_image`` (the code path of
``specdenoise denoise``) on each validation view and prints, per scene and over
all validation views:

* display chroma MSE of SRd and OIDN, and the dual-reference linear chroma error
  when the views have reference halves;
* PSNR of Final, OIDN, GT.L + SRd.C and GT.L + OIDN.C;
* paired gains with 95 % bootstrap intervals (views and 16-px tiles):
  Final vs OIDN, GT.L + SRd.C vs GT.L + OIDN.C;
* the baseline to beat: the best global blend of SRd's and OIDN's U, V (one α,
  least squares on these same views, so optimistic for the blend).

Never run this on test views: designs are chosen here, test views are reported once.

    .venv/bin/python benchmarks/validate_designs.py --steps 600 \\
        poster='{"design": "poster"}' guided='{"design": "guided"}'
"""

from __future__ import annotations

import argparse
import json
import logging
import os
from pathlib import Path

import numpy as np
import yaml

from specdenoise import color, exr
from specdenoise.compose import DEFAULT_DOMAIN, compose, display_decode, display_encode
from specdenoise.denoise import denoise_image
from specdenoise.design import told_spp
from specdenoise.export import export
from specdenoise.infer import load_srd
from specdenoise.metrics import image_metrics, psnr_from_mse
from specdenoise.split import split_validation
from specdenoise.stats import paired_gain
from specdenoise.train import train
from specdenoise.views import view_name

log = logging.getLogger("validate_designs")


def compose_domain(config: dict) -> str:
    """Final's composition domain as the workflow resolves it: the config's
    ``denoise.compose_domain``, else the schema's default (the raw YAML lacks defaults)."""
    return config.get("denoise", {}).get("compose_domain", DEFAULT_DOMAIN)


def load_validation_view(view_dir: Path, spp: int) -> dict:
    noisy = exr.read_rgb(view_dir / f"noisy_{spp}spp.exr")
    aux = exr.read_features(view_dir / "aux.exr", ("albedo", "normal", "depth"))
    halves = None
    if (view_dir / "reference_a.exr").is_file():
        halves = tuple(exr.read_rgb(view_dir / f"reference_{h}.exr") for h in "ab")
    return {
        "inputs": {"color": noisy, **aux},
        "reference": exr.read_rgb(view_dir / "reference.exr"),
        "halves": halves,
    }


def training_views(config: dict, results: Path) -> tuple[dict, list[str], list[str]]:
    """The default run's training views per scene, their folders, and the validation
    folders among them (held out as training holds them out)."""
    split = json.loads((results / "split.json").read_text())["scenes"]
    views = {scene: split[scene]["train"] for scene in split}
    for scene, cfg in config["scenes"].items():
        if cfg.get("usage") == "training":  # train-only (procedural) scenes: all their views
            views[scene] = [view_name(i) for i in range(cfg["views"]["count"])]
    dirs = [str(results / "renders" / s / v) for s in sorted(views) for v in views[s]]
    _, val_dirs = split_validation(
        dirs, config.get("train", {}).get("val_views", 1), config["seed"]
    )
    return views, dirs, val_dirs


def extra_inputs_of_run(results: Path, view_dirs: list[str]) -> list[tuple[int, str]]:
    """The training pairs at other sample counts that the run's own SRd trained on (its
    config.json), for a design told the sample count; those of ``view_dirs`` only."""
    record = json.loads((results / "models" / "srd" / "config.json").read_text())
    # The record's folders are relative to the run's folder, the parent of results/.
    dirs = {os.path.normpath(d): d for d in view_dirs}
    pairs = [
        (s, os.path.normpath(results.parent / v)) for s, v in record["data"].get("extra_inputs", [])
    ]
    return [(s, dirs[v]) for s, v in pairs if v in dirs]


def denoise_view(model, view: dict, exposure: float, domain: str, spp: int | None = None) -> dict:
    """SRd, OIDN, Final and the two GT.L swaps of one view; ``spp``: its noisy input's
    sample count, for a model told it."""
    oidn, _ = denoise_image(view["inputs"], "oidn", exposure=exposure)
    srd, _ = denoise_image(view["inputs"], "srd", model, oidn=oidn, spp=spp)
    ref = view["reference"]
    return {
        "srd": srd,
        "oidn": oidn,
        "final": compose(srd, oidn, domain, exposure),
        "gt_l+srd_c": compose(srd, ref, domain, exposure),
        "gt_l+oidn_c": compose(oidn, ref, domain, exposure),
    }


def display_uv(rgb: np.ndarray, exposure: float) -> np.ndarray:
    return color.rgb_to_yuv(display_encode(rgb, exposure))[..., 1:]


def fit_global_blend(denoised: dict, views: dict, exposures: dict) -> float:
    """The α of U,V = α·SRd + (1 − α)·OIDN (display domain) with the least squared error
    against the references of the given views: the "best global blend" baseline."""
    num = den = 0.0
    for key, images in denoised.items():
        e = exposures[key.split("/")[0]]
        uv_s, uv_o = display_uv(images["srd"], e), display_uv(images["oidn"], e)
        d, r = uv_s - uv_o, display_uv(views[key]["reference"], e) - uv_o
        num, den = num + float(np.sum(d * r)), den + float(np.sum(d * d))
    return num / den if den > 0 else 0.0


def blend(images: dict, alpha: float, exposure: float) -> np.ndarray:
    yuv_o = color.rgb_to_yuv(display_encode(images["oidn"], exposure))
    uv = (1 - alpha) * yuv_o[..., 1:] + alpha * display_uv(images["srd"], exposure)
    yuv = np.concatenate([yuv_o[..., :1], uv], axis=-1)
    return display_decode(color.yuv_to_rgb(yuv), exposure).astype(np.float32)


def scope_mean(views: list[dict], method: str, metric: str) -> float:
    return float(np.mean([v[method][metric] for v in views]))


def scope_gain(views: list[dict], a: str, b: str, metric: str = "mse") -> str:
    """A's gain over B with its 95 % interval, from the views' tile errors."""
    tiles_a = [v[a]["tiles"][metric] for v in views]
    tiles_b = [v[b]["tiles"][metric] for v in views]
    return paired_gain(tiles_a, tiles_b).text()


def views_won(views: list[dict], a: str, b: str) -> str:
    """'won / lost (worst dB)': views where A's MSE is below B's, and A's worst loss."""
    gains = [10 * np.log10(v[b]["mse"] / v[a]["mse"]) for v in views]
    return f"{sum(g > 0 for g in gains)} / {sum(g < 0 for g in gains)} ({min(gains):+.2f})"


def summarize(name: str, scored: dict[str, dict], training_scenes: set[str]) -> list[str]:
    """Markdown lines: one row per scope (each scene, then all views of the scenes that
    are also tested; a training-only scene's view has its own row only)."""
    scenes = sorted({key.split("/")[0] for key in scored})
    lines = []
    for scope in [*scenes, "all"]:
        views = [
            m
            for key, m in scored.items()
            if scope == key.split("/")[0]
            or (scope == "all" and key.split("/")[0] not in training_scenes)
        ]
        chroma_dual = "–"
        if "chroma_relmse_dual" in views[0]["srd"]:
            chroma_dual = (
                f"{scope_mean(views, 'srd', 'chroma_relmse_dual'):.3e} / "
                f"{scope_mean(views, 'oidn', 'chroma_relmse_dual'):.3e}"
            )
        psnr = {m: psnr_from_mse(scope_mean(views, m, "mse")) for m in views[0]}
        lines.append(
            f"| {name} | {scope} | {len(views)} "
            f"| {scope_mean(views, 'srd', 'chroma_mse'):.3e} / "
            f"{scope_mean(views, 'oidn', 'chroma_mse'):.3e} "
            f"| {chroma_dual} "
            f"| {psnr['final']:.2f} / {psnr['oidn']:.2f} "
            f"| {scope_gain(views, 'final', 'oidn')} "
            f"| {psnr['gt_l+srd_c']:.2f} / {psnr['gt_l+oidn_c']:.2f} "
            f"| {scope_gain(views, 'gt_l+srd_c', 'gt_l+oidn_c')} "
            f"| {scope_gain(views, 'srd', 'oidn', 'chroma_mse')} "
            f"| {psnr['blend']:.2f} | {scope_gain(views, 'final', 'blend')} "
            f"| {views_won(views, 'gt_l+srd_c', 'gt_l+oidn_c')} |"
        )
    return lines


HEADER = [
    (
        "| design | scope | views | chroma MSE SRd / OIDN | dual chroma relMSE SRd / OIDN "
        "| PSNR Final / OIDN | Final vs OIDN | PSNR GT.L+SRd.C / GT.L+OIDN.C "
        "| GT.L+SRd.C vs GT.L+OIDN.C | SRd vs OIDN chroma | PSNR global blend "
        "| Final vs blend | GT.L+SRd.C views won / lost (worst) |"
    ),
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
]


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "designs", nargs="+", metavar="NAME=JSON", help="train config overrides per design"
    )
    p.add_argument("--config", default="config/config.yaml")
    p.add_argument("--results", default="results", help="the default run's results folder")
    p.add_argument("--steps", type=int, default=600, help="training steps per design")
    p.add_argument("--out", default="results/validation", help="model folders and the table")
    p.add_argument("--threads", type=int, default=1, help="torch/onnxruntime threads")
    p.add_argument("--reuse", action="store_true", help="score existing models, do not retrain")
    p.add_argument(
        "--unseen",
        nargs="*",
        default=[],
        metavar="VIEW_DIR",
        help="view folders of scenes the models never train on (e.g. procedural rooms that "
        "the config leaves out), scored as '<scene> (unseen)' and kept out of 'all'",
    )
    p.add_argument(
        "--extra-training",
        nargs="*",
        default=[],
        metavar="VIEW_DIR",
        help="more training views (e.g. more procedural rooms); a folder's parent names its "
        "group, so put them under a new name to keep each scene's validation view",
    )
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")

    config = yaml.safe_load(Path(args.config).read_text())
    train_cfg = config.get("train", {})
    seed, render = config["seed"], config["render"]
    spp, realizations = render["input_spp"], render["train_realizations"]
    train_views, view_dirs, val_dirs = training_views(config, Path(args.results))
    training_scenes = {s for s, c in config["scenes"].items() if c.get("usage") == "training"}
    log.info("validation views: %s", val_dirs)
    views = {
        f"{Path(v).parent.name}/{Path(v).name}": load_validation_view(Path(v), spp)
        for v in val_dirs
    }
    for v in args.unseen:
        key = f"{Path(v).parent.name} (unseen)/{Path(v).name}"
        views[key] = load_validation_view(Path(v), spp)
        training_scenes.add(key.split("/")[0])
    exposures = {s: config["scenes"][s].get("exposure", 1.0) for s in train_views}
    for v in args.unseen:
        scene = Path(v).parent.name
        exposures[f"{scene} (unseen)"] = config["scenes"].get(scene, {}).get("exposure", 1.0)
    domain = compose_domain(config)

    lines = list(HEADER)
    for spec in args.designs:
        name, _, overrides = spec.partition("=")
        cfg = {**train_cfg, **json.loads(overrides)}
        steps_per_epoch = cfg.get("steps_per_epoch", 110)
        cfg["epochs"] = max(1, args.steps // steps_per_epoch)
        model_dir = Path(args.out) / name
        if not (args.reuse and (model_dir / "srd.onnx").is_file()):
            dirs = view_dirs + list(args.extra_training)
            extra = extra_inputs_of_run(Path(args.results), dirs) if told_spp(cfg) else None
            train(
                dirs,
                model_dir,
                cfg,
                seed,
                spp,
                realizations,
                args.threads,
                progress=False,
                extra_inputs=extra,
            )
            export(model_dir, model_dir / "srd.onnx")
        model = load_srd(model_dir / "srd.onnx", threads=args.threads)
        denoised = {
            key: denoise_view(model, view, exposures[key.split("/")[0]], domain)
            for key, view in views.items()
        }
        tested = {k: v for k, v in denoised.items() if k.split("/")[0] not in training_scenes}
        alpha = fit_global_blend(tested, views, exposures)
        for key, images in denoised.items():
            images["blend"] = blend(images, alpha, exposures[key.split("/")[0]])
        scored = {
            key: {
                m: image_metrics(
                    im, views[key]["reference"], exposures[key.split("/")[0]], views[key]["halves"]
                )
                for m, im in images.items()
            }
            for key, images in denoised.items()
        }
        lines += summarize(f"{name} (blend α = {alpha:.2f})", scored, training_scenes)
        print("\n".join(lines), flush=True)
    out = Path(args.out) / "designs.md"
    out.write_text("\n".join(lines) + "\n")
    log.info("wrote %s", out)


if __name__ == "__main__":
    main()
