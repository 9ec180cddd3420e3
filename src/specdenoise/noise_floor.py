"""Reference noise floor: how far two independent references differ, next to how far
the denoisers' noisy input is from the reference. If the first is not far below the
second, the references are too noisy to judge denoisers against."""

from __future__ import annotations

import argparse
import json

from specdenoise import color, exr
from specdenoise.files import write_csv_atomic

COLUMNS = (
    "scene",
    "view",
    "chroma_mse_ref_vs_ref_b",
    "chroma_mse_noisy_vs_ref",
    "luma_mse_ref_vs_ref_b",
    "luma_mse_noisy_vs_ref",
)


def noise_floor_rows(references, references_b, noisy, exposure: dict[str, float]) -> list[dict]:
    rows = []
    for ref_path, ref_b_path, noisy_path in zip(references, references_b, noisy, strict=True):
        meta = exr.read_metadata(ref_path)
        scene = meta.get("scene", "?")
        ev = exposure.get(scene, 1.0)
        ref, ref_b, n = exr.read_rgb(ref_path), exr.read_rgb(ref_b_path), exr.read_rgb(noisy_path)
        rows.append(
            {
                "scene": scene,
                "view": str(ref_path).split("/")[-2],
                "chroma_mse_ref_vs_ref_b": color.chroma_mse(ref_b, ref, ev),
                "chroma_mse_noisy_vs_ref": color.chroma_mse(n, ref, ev),
                "luma_mse_ref_vs_ref_b": color.luma_mse(ref_b, ref, ev),
                "luma_mse_noisy_vs_ref": color.luma_mse(n, ref, ev),
            }
        )
    return rows


def add_parser(sub) -> None:
    p = sub.add_parser(
        "noise-floor", help="MSE between two independent references vs noisy-vs-reference, as CSV"
    )
    p.add_argument("--reference", nargs="+", required=True)
    p.add_argument("--reference-b", nargs="+", required=True)
    p.add_argument("--noisy", nargs="+", required=True)
    p.add_argument("--exposure", default="{}", help='JSON {"scene": exposure}')
    p.add_argument("--out", required=True, help="CSV path")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    rows = noise_floor_rows(args.reference, args.reference_b, args.noisy, json.loads(args.exposure))
    write_csv_atomic(args.out, rows, COLUMNS)
    for r in rows:
        print(
            f"{r['scene']}/{r['view']}: chroma MSE ref/ref_b {r['chroma_mse_ref_vs_ref_b']:.3g} vs noisy/ref {r['chroma_mse_noisy_vs_ref']:.3g}"
        )
