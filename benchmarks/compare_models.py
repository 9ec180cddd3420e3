"""Paired comparison of two SRd models on the same views: model A's gain over model B
in dB with a 95 % bootstrap interval (views and 16-px tiles), per scene and per view.

``validate_designs.py`` compares each design with OIDN; this script answers "is design
A better than design B" directly, on the tiles of the same views, for:

* GT.L + SRd.C (display MSE): SRd's chroma on the reference's luminance;
* Final (display MSE, and its dual-reference form without the reference's noise);
* SRd's dual-reference display chroma MSE.

Pooled gains weigh views by their error; a second table gives the per-view gains'
mean, median and the views won, so that one hard view cannot carry a scope unnoticed.
Run-to-run spread of training (``train.replicate``, docs/decisions.md) is not in the
intervals: compare a design's gain with that of a replicate of the same design.

Views are folders with ``noisy_<spp>spp.exr``, ``aux.exr``, ``reference.exr`` and its
halves; scenes whose name is in ``--unseen-from`` at view index ≥ N are scored as
"<scene> (unseen)" (procedural rooms no model trained on). ``--constant-b FEATURE``
gives model B that aux feature as a constant (depth 1, as ``specdenoise denoise
--no-depth`` does; normals (0, 0, 1); albedo 1): with the same model as A and B, what a
render without it costs. Validation views only:

    .venv/bin/python benchmarks/compare_models.py A/srd.onnx B/srd.onnx \\
        results/renders/cornell_lamp/v003 ... --unseen-from random_rooms=24
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import yaml
from validate_designs import compose_domain, denoise_view, load_validation_view

from specdenoise import exr
from specdenoise.infer import load_srd
from specdenoise.metrics import image_metrics
from specdenoise.stats import paired_gain

CLAIMS = (
    ("GT.L + SRd.C (display MSE)", "gt_l+srd_c", "mse"),
    ("Final (display MSE)", "final", "mse"),
    ("Final (dual-reference display MSE)", "final", "mse_dual"),
    ("SRd (dual-reference display chroma MSE)", "srd", "chroma_mse_dual"),
)


# What --constant-b puts in place of a feature: depth as --no-depth (any constant is the
# same input), normals all facing +Z, a white albedo.
CONSTANT_FEATURES = {"depth": (1.0,), "normal": (0.0, 0.0, 1.0), "albedo": (1.0, 1.0, 1.0)}


def scene_key(view_dir: Path, unseen_from: dict[str, int]) -> str:
    scene = view_dir.parent.name
    first = unseen_from.get(scene)
    unseen = first is not None and int(view_dir.name[1:]) >= first
    return f"{scene} (unseen)" if unseen else scene


def view_gains(metrics: dict) -> list[float]:
    """Model A's gain over model B on one view, in dB, for each claim."""
    return [10 * np.log10(metrics["B"][m][k] / metrics["A"][m][k]) for _, m, k in CLAIMS]


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("model_a")
    p.add_argument("model_b")
    p.add_argument("views", nargs="+", metavar="VIEW_DIR")
    p.add_argument(
        "--config", default="config/config.yaml", help="scene exposures, composition domain"
    )
    p.add_argument("--spp", type=int, default=64, help="the noisy input's spp")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument(
        "--unseen-from",
        nargs="*",
        default=[],
        metavar="SCENE=INDEX",
        help="views of SCENE from INDEX on are unseen (kept out of 'all hand-made')",
    )
    p.add_argument(
        "--aux-b",
        nargs="*",
        default=[],
        metavar="FROM=TO",
        help="model B reads each view's aux.exr from the path with prefix FROM replaced "
        "by TO (the first that matches; for a model trained on other aux features, "
        "render.aux_features)",
    )
    p.add_argument(
        "--constant-b",
        choices=sorted(CONSTANT_FEATURES),
        help="model B gets this aux feature as a constant (see above)",
    )
    args = p.parse_args()
    config = yaml.safe_load(Path(args.config).read_text())
    unseen_from = {k: int(v) for k, v in (s.split("=") for s in args.unseen_from)}
    models = {"A": load_srd(args.model_a, args.threads), "B": load_srd(args.model_b, args.threads)}

    scored: dict[str, list[dict]] = {}
    print("| view | " + " | ".join(label for label, _, _ in CLAIMS) + " |")
    print("|---|" + "---|" * len(CLAIMS))
    for view_dir in map(Path, args.views):
        exposure = config["scenes"].get(view_dir.parent.name, {}).get("exposure", 1.0)
        view = load_validation_view(view_dir, args.spp)
        views_of = {"A": view, "B": view}
        for old, new in (m.split("=", 1) for m in args.aux_b):
            if str(view_dir).startswith(old):
                aux_path = new + str(view_dir / "aux.exr")[len(old) :]
                aux = exr.read_features(aux_path, ("albedo", "normal", "depth"))
                views_of["B"] = {**view, "inputs": {**view["inputs"], **aux}}
                break
        if args.constant_b:
            shape = view["inputs"][args.constant_b].shape
            value = np.broadcast_to(np.float32(CONSTANT_FEATURES[args.constant_b]), shape).copy()
            views_of["B"] = {
                **views_of["B"],
                "inputs": {**views_of["B"]["inputs"], args.constant_b: value},
            }
        metrics = {}
        for name, model in models.items():
            images = denoise_view(model, views_of[name], exposure, compose_domain(config), args.spp)
            metrics[name] = {
                method: image_metrics(images[method], view["reference"], exposure, view["halves"])
                for method in ("srd", "final", "gt_l+srd_c")
            }
        scored.setdefault(scene_key(view_dir, unseen_from), []).append(metrics)
        gains = view_gains(metrics)
        print(f"| {view_dir} | " + " | ".join(f"{g:+.2f}" for g in gains) + " |", flush=True)

    hand_made = [v for key, views in scored.items() if "(unseen)" not in key for v in views]
    # Scopes with views only: a run on unseen rooms alone has no hand-made scope.
    scopes = [(k, v) for k, v in [*sorted(scored.items()), ("all but unseen", hand_made)] if v]
    print("\n| scope | views | " + " | ".join(label for label, _, _ in CLAIMS) + " |")
    print("|---|---|" + "---|" * len(CLAIMS))
    for scope, views in scopes:
        cells = []
        for _, method, metric in CLAIMS:
            tiles_a = [v["A"][method]["tiles"][metric] for v in views]
            tiles_b = [v["B"][method]["tiles"][metric] for v in views]
            cells.append(paired_gain(tiles_a, tiles_b).text())
        print(f"| {scope} | {len(views)} | " + " | ".join(cells) + " |")

    # Pooled gains weigh views by their error, so one hard view can carry a scope: the
    # per-view figures beside them say whether it does.
    print(
        "\n| scope | views | "
        + " | ".join(f"{label}: per-view mean / median, won" for label, _, _ in CLAIMS)
        + " |"
    )
    print("|---|---|" + "---|" * len(CLAIMS))
    for scope, views in scopes:
        per_view = np.array([view_gains(v) for v in views])
        cells = [
            f"{np.mean(g):+.2f} / {np.median(g):+.2f}, {np.sum(g > 0)} of {len(g)}"
            for g in per_view.T
        ]
        print(f"| {scope} | {len(views)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
