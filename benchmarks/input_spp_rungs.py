"""The trained models at two input rungs: OIDN, SRd and Final on the 16-spp and 64-spp
renders of the default run's test views (the convergence ladder's renders).

The poster's claim is color noise "at acceptable sample rates"; OIDN's chroma should be
weakest at low spp. SRd is trained at ``render.input_spp`` only, so the other rung also
shows how far it carries. Test views: run this once, after the design is chosen on
validation views (``validate_designs.py``), never to choose.

    .venv/bin/python benchmarks/input_spp_rungs.py --spp 16 64

Prints, per rung and per scene, PSNR of Final / OIDN and GT.L + SRd.C / GT.L + OIDN.C
with the paired gains (95 % bootstrap intervals over views and 16-px tiles), and
writes the table to ``results/tables/input_spp_rungs.md``. With ``--views`` it scores
those view folders instead (validation views, unseen rooms: any folder with the rungs'
``noisy_<spp>spp.exr`` and the reference halves) and writes a table only with ``--out``:

    .venv/bin/python benchmarks/input_spp_rungs.py --spp 16 64 256 \
        --views results/renders/{cornell_lamp/v003,metals/v002,thin_film/v003}

(the rungs of such views come from the workflow's ``render_noisy`` rule, e.g.
``snakemake … results/renders/metals/v002/noisy_16spp.exr``; docs/decisions.md, "Other
input sample counts", has the views and rooms it was run on).
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import yaml
from validate_designs import (
    compose_domain,
    denoise_view,
    load_validation_view,
    scope_gain,
    scope_mean,
)

from specdenoise.files import write_text_atomic
from specdenoise.infer import load_srd
from specdenoise.metrics import image_metrics, psnr_from_mse
from specdenoise.views import TRAINING_USAGES

log = logging.getLogger("input_spp_rungs")


def test_view_dirs(results: Path, config: dict) -> list[Path]:
    """Test views of the scenes that render the spp ladder (convergence scenes)."""
    split = json.loads((results / "split.json").read_text())["scenes"]
    dirs = []
    for scene, cfg in sorted(config["scenes"].items()):
        if cfg.get("usage") in TRAINING_USAGES or not cfg.get("convergence", True):
            continue
        views = split[scene]["test"] if scene in split else None
        if views is None:  # evaluation scenes: every view
            views = sorted(p.name for p in (results / "renders" / scene).iterdir())
        dirs += [results / "renders" / scene / v for v in views]
    return dirs


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--spp", type=int, nargs="+", default=[16, 64], help="input rungs")
    p.add_argument("--config", default="config/config.yaml")
    p.add_argument("--results", default="results")
    p.add_argument("--model", default="results/models/srd/srd.onnx")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--views", nargs="+", metavar="VIEW_DIR", help="score these views")
    p.add_argument(
        "--out", help="the table's path (default: results/tables/…, or none with --views)"
    )
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    config = yaml.safe_load(Path(args.config).read_text())
    domain = compose_domain(config)
    model = load_srd(args.model, threads=args.threads)
    dirs = (
        [Path(d) for d in args.views] if args.views else test_view_dirs(Path(args.results), config)
    )
    lines = [
        (
            "| input spp | scene | views | PSNR Final / OIDN | Final vs OIDN "
            "| PSNR GT.L+SRd.C / GT.L+OIDN.C | GT.L+SRd.C vs GT.L+OIDN.C | SRd vs OIDN chroma MSE "
            "| SRd vs OIDN chroma MSE, dual |"
        ),
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for spp in args.spp:
        scored = {}
        for view_dir in dirs:
            scene = view_dir.parent.name
            exposure = config["scenes"].get(scene, {}).get("exposure", 1.0)
            view = load_validation_view(view_dir, spp)
            images = denoise_view(model, view, exposure, domain, spp)
            scored[f"{scene}/{view_dir.name}"] = {
                m: image_metrics(im, view["reference"], exposure, view["halves"])
                for m, im in images.items()
            }
        scenes = sorted({k.split("/")[0] for k in scored})
        for scope in [*scenes, "all"]:
            views = [m for k, m in scored.items() if scope in ("all", k.split("/")[0])]
            psnr = {m: psnr_from_mse(scope_mean(views, m, "mse")) for m in views[0]}
            lines.append(
                f"| {spp} | {scope} | {len(views)} "
                f"| {psnr['final']:.2f} / {psnr['oidn']:.2f} "
                f"| {scope_gain(views, 'final', 'oidn')} "
                f"| {psnr['gt_l+srd_c']:.2f} / {psnr['gt_l+oidn_c']:.2f} "
                f"| {scope_gain(views, 'gt_l+srd_c', 'gt_l+oidn_c')} "
                f"| {scope_gain(views, 'srd', 'oidn', 'chroma_mse')} "
                f"| {scope_gain(views, 'srd', 'oidn', 'chroma_mse_dual')} |"
            )
        print("\n".join(lines), flush=True)
    out = args.out or (None if args.views else Path(args.results) / "tables" / "input_spp_rungs.md")
    if out:
        write_text_atomic(Path(out), "\n".join(lines) + "\n")
        log.info("wrote %s", out)


if __name__ == "__main__":
    main()
