"""The seed's two tables, per scene and over all test views, as CSV and Markdown, and
``summary.md`` with the headline numbers.

* Table 1 (swaps): the reference's luma or chroma combined with one method's other
  half ("GT.L + Intel.C" = Y from the reference, U,V from OIDN).
* Table 2: Noisy, SRd, Intel (OIDN), OptiX, Final, and the reference noise floor
  (reference_b against reference) so a reader sees how far the numbers can be trusted.

Each row averages the per-view metrics (``metrics.py``) over its views, except
``psnr``, which is recomputed from the averaged ``mse`` so that every row keeps the
seed's identity PSNR = 10·log10(3·255²/MSE_sum3). ``nonfinite`` is summed.
"""

from __future__ import annotations

import argparse
import csv
import json
import math

from specdenoise.errors import SpecdenoiseError
from specdenoise.files import write_csv_atomic, write_text_atomic
from specdenoise.metrics import METRICS, psnr_from_mse, swap_names

ALL = "all"
OPTIX_MISSING = "not available on this machine (no CUDA OptiX output)"
NOISE_FLOOR = "reference_b"  # name of reference_b's entry in a noise-floor metrics file

TABLE1 = [
    ("GT.L + Intel.C", swap_names("oidn")[0]),
    ("GT.L + SRd.C", swap_names("srd")[0]),
    ("GT.C + Intel.L", swap_names("oidn")[1]),
    ("GT.C + SRd.L", swap_names("srd")[1]),
]


def table2_rows(input_spp: int) -> list[tuple[str, str]]:
    return [
        (f"Noisy ({input_spp} spp)", f"noisy_{input_spp}spp"),
        ("SRd", "srd"),
        ("Intel (OIDN)", "oidn"),
        ("OptiX", "optix"),
        ("Final (OIDN.L + SRd.C)", "final"),
        ("Reference noise floor (reference_b vs reference)", NOISE_FLOOR),
    ]


COLUMNS = ("scope", "method", "n_views", *METRICS, "note")


def load_metrics(paths: list[str]) -> list[dict]:
    """Per-view metrics files as written by ``specdenoise metrics``."""
    views = []
    for path in paths:
        try:
            with open(path) as f:
                data = json.load(f)
            views.append(
                {
                    "scene": data["scene"],
                    "view": data["view"],
                    "methods": data["methods"],
                    "path": path,
                }
            )
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise SpecdenoiseError(f"{path}: not a metrics file ({exc})") from exc
    return views


def aggregate(per_view: list[dict[str, float]]) -> dict[str, float]:
    """Mean of each metric over views; summed ``nonfinite``; PSNR of the mean MSE."""
    row = {key: float(sum(m[key] for m in per_view) / len(per_view)) for key in METRICS}
    row["nonfinite"] = int(sum(m["nonfinite"] for m in per_view))
    row["psnr"] = psnr_from_mse(row["mse"])
    return row


def scopes(views: list[dict]) -> list[str]:
    return sorted({v["scene"] for v in views}) + [ALL]


def build_table(
    views: list[dict], rows: list[tuple[str, str]], scope_list: list[str] | None = None
) -> list[dict]:
    """One row per (scope, method); a method no view of a scope has gets an explanatory note."""
    table = []
    for scope in scope_list or scopes(views):
        in_scope = [v for v in views if scope in (ALL, v["scene"])]
        for label, method in rows:
            per_view = [v["methods"][method] for v in in_scope if method in v["methods"]]
            if not per_view:
                note = {"optix": OPTIX_MISSING, NOISE_FLOOR: "no views with reference_b"}.get(
                    method, "no metrics"
                )
                table.append({"scope": scope, "method": label, "n_views": 0, "note": note})
                continue
            row = {
                "scope": scope,
                "method": label,
                "n_views": len(per_view),
                **aggregate(per_view),
                "note": "",
            }
            if row["nonfinite"]:
                row["note"] = f"{row['nonfinite']} non-finite pixel(s) in the output"
            table.append(row)
    return table


def fmt(key: str, value) -> str:
    if value == "" or value is None:
        return "–"
    if key in ("n_views", "nonfinite"):
        return str(int(value))
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if key in ("mse", "mse_sum3", "psnr"):
        return f"{value:.3f}"  # the seed's precision
    if key in ("ssim", "flip"):
        return f"{value:.4f}"
    return f"{value:.3e}"


MD_HEADERS = {
    "method": "Method",
    "n_views": "views",
    "nonfinite": "non-finite px",
    "mse": "MSE",
    "mse_sum3": "MSE (seed: Σ RGB)",
    "psnr": "PSNR dB",
    "ssim": "SSIM",
    "relmse": "relMSE",
    "flip": "HDR-FLIP",
    "luma_mse": "luma MSE",
    "chroma_mse": "chroma MSE",
    "note": "note",
}


def to_markdown(table: list[dict], title: str) -> str:
    keys = [k for k in COLUMNS if k != "scope"]
    lines = [f"# {title}", ""]
    for scope in dict.fromkeys(r["scope"] for r in table):
        heading = "All test views" if scope == ALL else f"Scene `{scope}`"
        lines += [
            f"## {heading}",
            "",
            "| " + " | ".join(MD_HEADERS[k] for k in keys) + " |",
            "|" + "---|" * len(keys),
        ]
        for row in (r for r in table if r["scope"] == scope):
            cells = [
                row["method"]
                if k == "method"
                else row["note"]
                if k == "note"
                else fmt(k, row.get(k, ""))
                for k in keys
            ]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    lines += [
        "MSE: per-channel mean squared error of the 8-bit tonemapped images (exposure, clamp, sRGB);",
        "MSE (seed) = the same error summed over R,G,B (3×MSE), the seed poster's convention;",
        "PSNR = 10·log10(255²/MSE) = 10·log10(3·255²/MSE_seed). relMSE and HDR-FLIP on linear values;",
        "luma/chroma MSE: BT.709 Y and U²+V² of the tonemapped [0,1] images.",
        "",
    ]
    return "\n".join(lines)


def write_table(table: list[dict], csv_path: str, md_path: str, title: str) -> None:
    write_csv_atomic(csv_path, table, COLUMNS)
    write_text_atomic(md_path, to_markdown(table, title))


def read_csv(path: str) -> list[dict]:
    try:
        with open(path, newline="") as f:
            return list(csv.DictReader(f))
    except OSError as exc:
        raise SpecdenoiseError(f"{path}: cannot read ({exc})") from exc


def summary_markdown(table2: list[dict], runtime: list[dict]) -> str:
    """Headline numbers: Final against its parts and the noisy input, the noise floor, speedups."""
    lines = ["# specdenoise: summary", ""]
    for scope in dict.fromkeys(r["scope"] for r in table2):
        rows = {r["method"]: r for r in table2 if r["scope"] == scope and r.get("n_views")}
        lines.append(f"## {'All test views' if scope == ALL else scope}")
        lines.append("")
        for label, row in rows.items():
            lines.append(
                f"- **{label}** ({row['n_views']} views): PSNR {fmt('psnr', row['psnr'])} dB, "
                f"SSIM {fmt('ssim', row['ssim'])}, relMSE {fmt('relmse', row['relmse'])}, "
                f"HDR-FLIP {fmt('flip', row['flip'])}, chroma MSE {fmt('chroma_mse', row['chroma_mse'])}"
                + (f" — {row['note']}" if row["note"] else "")
            )
        lines.append("")
    for row in runtime:
        if row["method"] != "final":
            continue
        flag = " (extrapolated beyond the spp ladder)" if row["extrapolated"] == "True" else ""
        lines.append(
            f"- `{row['scene']}`: Final takes {float(row['seconds']):.2f} s; the noisy render needs "
            f"≈{float(row['equal_error_spp']):.0f} spp / {float(row['equal_error_seconds']):.2f} s to match its "
            f"{row['error_metric']} — equal-error speedup ×{float(row['speedup_seconds']):.2f} in time, "
            f"×{float(row['speedup_spp']):.2f} in spp{flag}."
        )
    lines.append("")
    return "\n".join(lines)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "tables", help="the seed's Table 1 (swaps) and Table 2 (methods), and summary.md"
    )
    p.add_argument(
        "--metrics", nargs="+", required=True, help="per-view metrics JSON of the test views"
    )
    p.add_argument(
        "--noise-floor", nargs="*", default=[], help="metrics JSON of reference_b vs reference"
    )
    p.add_argument("--input-spp", type=int, required=True, help="spp of the denoisers' noisy input")
    p.add_argument(
        "--runtime",
        nargs="*",
        default=[],
        help="runtime CSVs (specdenoise runtime), for the summary",
    )
    p.add_argument("--table1", nargs=2, required=True, metavar=("CSV", "MD"))
    p.add_argument("--table2", nargs=2, required=True, metavar=("CSV", "MD"))
    p.add_argument("--summary", required=True, help="summary Markdown path")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    views = merge_views(load_metrics(args.metrics))
    floor = load_metrics(args.noise_floor)
    table1 = build_table(views, TABLE1)
    *methods, floor_row = table2_rows(args.input_spp)
    order = scopes(views)
    # The noise floor comes from the views that have reference_b, which need not be test views.
    floor_table = build_table(floor, [floor_row], order)
    # A stable sort by scope keeps each scope's rows in table order, the noise floor last.
    table2 = sorted(
        build_table(views, methods) + floor_table, key=lambda r: order.index(r["scope"])
    )
    write_table(table1, *args.table1, "Table 1: luma/chroma swaps with the reference (test views)")
    write_table(table2, *args.table2, "Table 2: denoisers against the reference (test views)")
    runtime = [row for path in args.runtime for row in read_csv(path)]
    write_text_atomic(args.summary, summary_markdown(table2, runtime))
    for row in table2:
        if row["scope"] == ALL and row.get("n_views"):
            print(f"{row['method']}: PSNR {row['psnr']:.3f} dB, relMSE {row['relmse']:.3e}")


def merge_views(views: list[dict]) -> list[dict]:
    """Several metrics files of one view (noisy ladder, denoised) become one entry."""
    merged: dict[tuple[str, str], dict] = {}
    for v in views:
        entry = merged.setdefault(
            (v["scene"], v["view"]), {"scene": v["scene"], "view": v["view"], "methods": {}}
        )
        clash = set(entry["methods"]) & set(v["methods"])
        if clash:
            raise SpecdenoiseError(
                f"{v['path']}: methods {sorted(clash)} of {v['scene']}/{v['view']} already given"
            )
        entry["methods"].update(v["methods"])
    return list(merged.values())
