"""OIDN given albedo and normal too (``denoise.oidn_aux``) against OIDN given the noisy
color only (the poster's), on validation views and on unseen procedural rooms: display
MSE, and each one's chroma and luminance alone with the reference's other part swapped
in (linear YUV, as Final). Never run it on test views.

    .venv/bin/python benchmarks/oidn_aux.py --results /work/rr/results \\
        --unseen /work/rr/results/renders/random_rooms/v0{24..35}
"""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml
from validate_designs import load_validation_view, training_views

from specdenoise.compose import compose
from specdenoise.denoise import denoise_image
from specdenoise.metrics import image_metrics
from specdenoise.stats import paired_gain

CLAIMS = (
    ("image", "aux", "plain"),
    ("GT.L + its chroma", "gt_l+aux_c", "gt_l+plain_c"),
    ("GT.C + its luminance", "gt_c+aux_l", "gt_c+plain_l"),
)


def score_view(view_dir: str, exposure: float) -> dict:
    view = load_validation_view(Path(view_dir), 64)
    ref = view["reference"]
    images = {}
    for name, aux in (("plain", False), ("aux", True)):
        out, _ = denoise_image(view["inputs"], "oidn", exposure=exposure, oidn_aux=aux)
        images[name] = out
        images[f"gt_l+{name}_c"] = compose(out, ref, "linear", exposure)
        images[f"gt_c+{name}_l"] = compose(ref, out, "linear", exposure)
    return {k: image_metrics(im, ref, exposure, view["halves"]) for k, im in images.items()}


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--config", default="config/config.yaml")
    p.add_argument("--results", default="results", help="the default run's results folder")
    p.add_argument("--unseen", nargs="*", default=[], metavar="VIEW_DIR")
    args = p.parse_args()
    config = yaml.safe_load(Path(args.config).read_text())
    scopes = {"validation": training_views(config, Path(args.results))[2], "unseen": args.unseen}
    scopes["all"] = scopes["validation"] + scopes["unseen"]
    scored = {}
    for view_dir in scopes["all"]:
        scene = Path(view_dir).parent.name
        scored[view_dir] = score_view(view_dir, config["scenes"].get(scene, {}).get("exposure", 1))
        m = scored[view_dir]
        print(
            f"{view_dir}: PSNR plain {m['plain']['psnr']:.2f}, aux {m['aux']['psnr']:.2f}; "
            f"chroma MSE {m['plain']['chroma_mse']:.2e}, {m['aux']['chroma_mse']:.2e}",
            flush=True,
        )
    print("\nOIDN with albedo + normal against OIDN on the noisy color alone (display MSE):")
    for scope, dirs in scopes.items():
        if dirs:
            gains = [
                f"{claim} {paired_gain(*([scored[d][m]['tiles']['mse'] for d in dirs] for m in (a, b))).text()}"
                for claim, a, b in CLAIMS
            ]
            print(f"{scope} ({len(dirs)} views): " + "; ".join(gains))


if __name__ == "__main__":
    main()
