"""The poster's two tables, per scene and over all test views, as CSV and Markdown;
the paired comparisons with 95 % intervals; and ``summary.md`` with the headline numbers.

* Table 1 (swaps): the reference's luma or chroma combined with one method's other
  half ("GT.L + Intel.C" = Y from the reference, U,V from OIDN), in Final's composition
  domain; and "GT.L + X.C (chromaticity)", X scaled to the reference's luminance, the
  swap whose error is X's chroma alone.
* Table 2: Noisy, SRd, Intel (OIDN), OptiX, Final (each SRd design), and the
  reference's halves against each other, so a reader sees how far the numbers can
  be trusted: the reference (their mean) carries about ¼ of that error.
* Comparisons: "A beats B" claims as paired gains in dB with a bootstrap interval
  over views and tiles (:mod:`specdenoise.stats`), per scene and over all views.

Each row averages the per-view metrics (``metrics.py``) over its views, except
``psnr``, which is recomputed from the averaged ``mse`` so that every row keeps the
poster's identity PSNR = 10·log10(3·255²/MSE_sum3). ``nonfinite`` is summed.
"""

from __future__ import annotations

import argparse
import csv
import math

from specdenoise.errors import SpecdenoiseError
from specdenoise.files import write_csv_atomic, write_text_atomic
from specdenoise.metrics import (
    DUAL_METRICS,
    METRICS,
    NOISE_FLOOR,
    chromaticity_swap_name,
    load_metrics,
    merge_views,
    psnr_from_mse,
    swap_names,
)
from specdenoise.stats import paired_gain

ALL = "all"
OPTIX_MISSING = "not run: the workflow has no OptiX stage (Mitsuba's OptiX denoiser needs CUDA)"

TABLE1 = [
    ("GT.L + Intel.C", swap_names("oidn")[0]),
    ("GT.L + SRd.C", swap_names("srd")[0]),
    ("GT.L + SRd (poster).C", swap_names("srd_poster")[0]),
    ("GT.C + Intel.L", swap_names("oidn")[1]),
    ("GT.C + SRd.L", swap_names("srd")[1]),
    ("GT.C + SRd (poster).L", swap_names("srd_poster")[1]),
    ("GT.L + Intel.C (chromaticity)", chromaticity_swap_name("oidn")),
    ("GT.L + SRd.C (chromaticity)", chromaticity_swap_name("srd")),
    ("GT.L + SRd (poster).C (chromaticity)", chromaticity_swap_name("srd_poster")),
]


def table2_rows(input_spp: int) -> list[tuple[str, str]]:
    return [
        (f"Noisy ({input_spp} spp)", f"noisy_{input_spp}spp"),
        ("SRd", "srd"),
        ("SRd (poster)", "srd_poster"),
        ("Intel (OIDN)", "oidn"),
        ("OptiX", "optix"),
        ("Final (OIDN.L + SRd.C)", "final"),
        ("Final (poster: OIDN.L + SRd (poster).C)", "final_poster"),
        ("Reference halves (reference_a vs reference_b; the reference has ≈ ¼ of it)", NOISE_FLOOR),
    ]


# "A beats B" claims: (label, A, B, per-tile error).
COMPARISONS = [
    ("Final vs OIDN (display MSE)", "final", "oidn", "mse"),
    (
        "GT.L + SRd.C vs GT.L + Intel.C (display MSE)",
        swap_names("srd")[0],
        swap_names("oidn")[0],
        "mse",
    ),
    (
        "GT.L + SRd.C vs GT.L + Intel.C, by chromaticity (display MSE)",
        chromaticity_swap_name("srd"),
        chromaticity_swap_name("oidn"),
        "mse",
    ),
    ("SRd vs OIDN (display chroma MSE)", "srd", "oidn", "chroma_mse"),
    ("SRd vs OIDN (dual-reference linear chroma relMSE)", "srd", "oidn", "chroma_relmse_dual"),
    ("Final vs OIDN (dual-reference display MSE)", "final", "oidn", "mse_dual"),
    ("SRd vs OIDN (dual-reference display chroma MSE)", "srd", "oidn", "chroma_mse_dual"),
    ("Final vs Final (poster) (display MSE)", "final", "final_poster", "mse"),
    ("Final (poster) vs OIDN (display MSE)", "final_poster", "oidn", "mse"),
]
COMPARISON_COLUMNS = ("scope", "comparison", "n_views", "gain_db", "low_db", "high_db", "verdict")

COLUMNS = ("scope", "method", "n_views", *METRICS, *DUAL_METRICS, "note")


def aggregate(per_view: list[dict[str, float]]) -> dict[str, float]:
    """Mean of each metric over views; summed ``nonfinite``; PSNR of the mean MSE.
    Dual-reference metrics only where every view has them."""
    keys = [*METRICS, *(k for k in DUAL_METRICS if all(k in m for m in per_view))]
    row = {key: float(sum(m[key] for m in per_view) / len(per_view)) for key in keys}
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
                note = {"optix": OPTIX_MISSING, NOISE_FLOOR: "no reference halves"}.get(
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
    if key in ("mse", "mse_sum3", "mse_dual", "psnr"):
        return f"{value:.3f}"  # the poster's precision
    if key in ("ssim", "flip"):
        return f"{value:.4f}"
    return f"{value:.3e}"


MD_HEADERS = {
    "method": "Method",
    "n_views": "views",
    "nonfinite": "non-finite px",
    "mse": "MSE",
    "mse_sum3": "MSE (poster: Σ RGB)",
    "psnr": "PSNR dB",
    "ssim": "SSIM",
    "relmse": "relMSE",
    "flip": "HDR-FLIP",
    "luma_mse": "luma MSE",
    "chroma_mse": "chroma MSE",
    "luma_relmse": "luma relMSE",
    "chroma_relmse": "chroma relMSE",
    "mse_dual": "MSE (dual)",
    "chroma_mse_dual": "chroma MSE (dual)",
    "relmse_dual": "relMSE (dual)",
    "luma_relmse_dual": "luma relMSE (dual)",
    "chroma_relmse_dual": "chroma relMSE (dual)",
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
        "MSE (poster) = the same error summed over R,G,B (3×MSE), the poster's convention;",
        "PSNR = 10·log10(255²/MSE) = 10·log10(3·255²/MSE_poster). relMSE and HDR-FLIP on linear values;",
        "luma/chroma MSE: BT.709 Y and U²+V² of the tonemapped [0,1] images;",
        "luma/chroma relMSE: of the linear values, relative to the reference's Y² + 0.01;",
        "(dual): (x − reference_a)·(x − reference_b) instead of (x − reference)², an unbiased",
        "estimate of the error against the true image (the reference's own noise removed).",
        "",
    ]
    return "\n".join(lines)


def write_table(table: list[dict], csv_path: str, md_path: str, title: str) -> None:
    write_csv_atomic(csv_path, table, COLUMNS)
    write_text_atomic(md_path, to_markdown(table, title))


def comparison_rows(views: list[dict], seed: int = 0) -> list[dict]:
    """Each claim of ``COMPARISONS`` per scope, where both methods have tile errors."""
    rows = []
    for scope in scopes(views):
        in_scope = [v for v in views if scope in (ALL, v["scene"])]
        for label, a, b, metric in COMPARISONS:
            pairs = [
                (v["methods"][a]["tiles"][metric], v["methods"][b]["tiles"][metric])
                for v in in_scope
                if all(metric in v["methods"].get(m, {}).get("tiles", {}) for m in (a, b))
            ]
            if not pairs:
                continue
            c = paired_gain([p[0] for p in pairs], [p[1] for p in pairs], seed=seed)
            verdict = (
                "A better" if c.low_db > 0 else "B better" if c.high_db < 0 else "not significant"
            )
            rows.append(
                {
                    "scope": scope,
                    "comparison": label,
                    "n_views": c.n_views,
                    "gain_db": c.gain_db,
                    "low_db": c.low_db,
                    "high_db": c.high_db,
                    "verdict": verdict,
                }
            )
    return rows


def reference_quality_rows(table2: list[dict]) -> list[dict]:
    """Per scope: the reference's own chroma error (¼ of its halves' mutual error)
    against OIDN's chroma error; the evaluation can rank chroma where the ratio is small.
    OIDN's error is its dual-reference one where there is one (the reference's own
    noise removed: the honest denominator), else the plain one."""
    rows = []
    for scope in dict.fromkeys(r["scope"] for r in table2):
        by = {r["method"]: r for r in table2 if r["scope"] == scope and r.get("n_views")}
        halves = next((r for m, r in by.items() if m.startswith("Reference halves")), None)
        oidn = by.get("Intel (OIDN)")
        if not halves or not oidn:
            continue
        own = halves["chroma_mse"] / 4.0
        dual = oidn.get("chroma_mse_dual")
        against = dual if isinstance(dual, float) and math.isfinite(dual) else oidn["chroma_mse"]
        rows.append(
            {
                "scope": scope,
                "reference_chroma_mse": own,
                "oidn_chroma_mse": oidn["chroma_mse"],
                "oidn_chroma_mse_dual": dual if against is dual else math.nan,
                "ratio": own / against if against > 0 else math.nan,
            }
        )
    return rows


def comparisons_markdown(rows: list[dict], quality: list[dict]) -> str:
    lines = [
        "# Paired comparisons (test views)",
        "",
        "Gain of A over B in dB, 10·log10(error_B / error_A), with its 95 % bootstrap",
        "interval (views, then 16×16-px tiles within each view, resampled in pairs).",
        "Positive: A has the lower error; the claim holds where the interval excludes 0.",
        "",
        "| scope | comparison (A vs B) | views | gain dB | 95 % interval | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scope']} | {r['comparison']} | {r['n_views']} | {r['gain_db']:+.2f} "
            f"| [{r['low_db']:+.2f}, {r['high_db']:+.2f}] | {r['verdict']} |"
        )
    lines += [
        "",
        "## Can the references rank chroma?",
        "",
        "The reference is the mean of two independent halves, so its own display chroma MSE",
        "is about ¼ of the halves' mutual chroma MSE. Target: at most 1/5 of OIDN's",
        "(its dual-reference chroma MSE: OIDN's error without the reference's own noise).",
        "Where it is not met, the dual-reference rows above are the ones that rank chroma.",
        "",
        "| scope | reference's own chroma MSE | OIDN chroma MSE | OIDN chroma MSE (dual) | ratio | ≤ 1/5 |",
        "|---|---|---|---|---|---|",
    ]
    for q in quality:
        dual = q["oidn_chroma_mse_dual"]
        dual_text = f"{dual:.3e}" if math.isfinite(dual) else "–"
        lines.append(
            f"| {q['scope']} | {q['reference_chroma_mse']:.3e} | {q['oidn_chroma_mse']:.3e} "
            f"| {dual_text} | {q['ratio']:.3f} | {'yes' if q['ratio'] <= 0.2 else 'no'} |"
        )
    lines.append("")
    return "\n".join(lines)


def read_csv(path: str) -> list[dict]:
    try:
        with open(path, newline="") as f:
            return list(csv.DictReader(f))
    except OSError as exc:
        raise SpecdenoiseError(f"{path}: cannot read ({exc})") from exc


def summary_markdown(
    table2: list[dict], runtime: list[dict], comparisons: list[dict] | None = None
) -> str:
    """Headline numbers: Final against its parts and the noisy input, the noise floor,
    the paired comparisons, speedups."""
    lines = ["# specdenoise: summary", ""]
    for c in comparisons or []:
        if c["scope"] == ALL:
            lines.append(
                f"- {c['comparison']}: {c['gain_db']:+.2f} dB "
                f"[{c['low_db']:+.2f}, {c['high_db']:+.2f}] ({c['verdict']})"
            )
    lines.append("")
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
            f"- `{row['scene']}`: Final takes {float(row['compute_seconds']):.3f} s of per-frame "
            f"compute ({float(row['seconds']):.2f} s of job wall time); the noisy render needs "
            f"≈{float(row['equal_error_spp']):.0f} spp ({float(row['equal_error_compute_seconds']):.3f} s "
            f"compute, {float(row['equal_error_seconds']):.2f} s wall) to match its "
            f"{row['error_metric']} — equal-error speedup ×{float(row['speedup_compute']):.2f} in "
            f"compute time, ×{float(row['speedup_seconds']):.2f} in wall time, "
            f"×{float(row['speedup_spp']):.2f} in spp{flag}."
        )
    lines.append("")
    return "\n".join(lines)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "tables", help="the poster's Table 1 (swaps) and Table 2 (methods), and summary.md"
    )
    p.add_argument(
        "--metrics", nargs="+", required=True, help="per-view metrics JSON of the test views"
    )
    p.add_argument(
        "--noise-floor", nargs="*", default=[], help="metrics JSON of reference_a vs reference_b"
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
    p.add_argument("--comparisons", nargs=2, required=True, metavar=("CSV", "MD"))
    p.add_argument("--summary", required=True, help="summary Markdown path")
    p.add_argument(
        "--bootstrap-seed",
        type=int,
        default=0,
        help="seed of the paired comparisons' bootstrap (the config's evaluate.bootstrap_seed)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    views = merge_views(load_metrics(args.metrics))
    floor = load_metrics(args.noise_floor)
    table1 = build_table(views, TABLE1)
    *methods, floor_row = table2_rows(args.input_spp)
    order = scopes(views)
    floor_table = build_table(floor, [floor_row], order)
    # A stable sort by scope keeps each scope's rows in table order, the noise floor last.
    table2 = sorted(
        build_table(views, methods) + floor_table, key=lambda r: order.index(r["scope"])
    )
    write_table(table1, *args.table1, "Table 1: luma/chroma swaps with the reference (test views)")
    write_table(table2, *args.table2, "Table 2: denoisers against the reference (test views)")
    comparisons = comparison_rows(views, seed=args.bootstrap_seed)
    quality = reference_quality_rows(table2)
    write_csv_atomic(args.comparisons[0], comparisons, COMPARISON_COLUMNS)
    write_text_atomic(args.comparisons[1], comparisons_markdown(comparisons, quality))
    runtime = [row for path in args.runtime for row in read_csv(path)]
    write_text_atomic(args.summary, summary_markdown(table2, runtime, comparisons))
    for row in table2:
        if row["scope"] == ALL and row.get("n_views"):
            print(f"{row['method']}: PSNR {row['psnr']:.3f} dB, relMSE {row['relmse']:.3e}")
