"""Error against run time: the noisy render's convergence along the spp ladder, each
denoised method as a point at its total time, and the equal-error speedup, on two
bases side by side:

* **compute**: the per-frame compute seconds each job measured itself
  (:mod:`specdenoise.timing`): sampling without scene build or JIT, OIDN's filter
  without its set-up, SRd's features and network without the model load, the
  composition. What a renderer with its scene and models loaded pays per frame: the
  headline.
* **wall**: Snakemake's ``benchmark:`` measurement of each job, the wall-clock ``s``
  column of its TSV (its ``cpu_time`` is sampled by Snakemake's polling and reads 0.00
  for sub-second jobs). It includes process start, imports, loading, Mitsuba's JIT and
  file I/O: what this pipeline of processes waits for.

Noisy and aux renders run on one thread, references on ``render.reference_threads``:
their times are what it took, not core-seconds.

A method's time is the sum of the jobs that made it, per view, averaged over views
(the plan below lists them): e.g. Final = noisy input render + aux render + SRd + OIDN
+ composition. Its error is the mean of one metric over the same views (``--metric``:
``relmse`` by default; the workflow passes ``evaluate.runtime_metric``, ``relmse_dual`` by
default).

Equal-error speedup: the spp (and time, on each basis) at which the noisy render would
reach the method's error, interpolated piecewise-linearly in log–log space along the
ladder; outside the ladder, extrapolated from the nearest rung with the least-squares
log–log slope of the whole ladder, and flagged.

A reference half rendered with the ``independent`` sampler is a render of the ladder's
own estimator (same integrator, its own seed) at half the reference's spp, so the plan
may name it as the ladder's top rung (``reference_rung``) at no extra render cost. Its
error on a dual metric's basis comes from its plain error against the reference, the
mean of the halves: ``a − (a + b)/2 = (a − b)/2`` exactly, so twice that plain error is
half the halves' mutual error, normalized by the reference as the dual estimates are.
The reference's own error is then the plain error itself (¼ of the mutual one).
"""

from __future__ import annotations

import argparse
import csv
import json
import math

import numpy as np

from specdenoise.errors import SpecdenoiseError
from specdenoise.files import atomic_path, write_csv_atomic, write_text_atomic
from specdenoise.metrics import NOISE_FLOOR, load_metrics, merge_views
from specdenoise.timing import read_compute_seconds

DENOISED = ("srd", "oidn", "final")
# The metrics files' name of reference_a scored against the reference (the halves' mean).
REFERENCE_HALF = "reference_half"
# Linear dual metrics: their plain form of reference_a against the halves' mean is exactly
# ¼ of the halves' mutual error, on the same normalization.
DUAL_LINEAR = ("relmse_dual", "chroma_relmse_dual")
LABELS = {
    "srd": "SRd",
    "oidn": "Intel (OIDN)",
    "final": "Final",
    "reference": "Reference",
    REFERENCE_HALF: "Reference half (a ladder rung)",
}
COLUMNS = (
    "scene",
    "method",
    "spp",
    "seconds",
    "compute_seconds",
    "error_metric",
    "error",
    "equal_error_spp",
    "equal_error_seconds",
    "equal_error_compute_seconds",
    "speedup_spp",
    "speedup_seconds",
    "speedup_compute",
    "extrapolated",
    "note",
)
# The two time bases: (row key of a method's time, of its equal-error time, of the speedup).
BASES = {
    "compute": ("compute_seconds", "equal_error_compute_seconds", "speedup_compute"),
    "wall": ("seconds", "equal_error_seconds", "speedup_seconds"),
}


def noisy_method(spp: int) -> str:
    return f"noisy_{spp}spp"


def is_rung(row: dict) -> bool:
    """Whether a runtime row is a point of the noisy render's convergence curve."""
    return row["method"].startswith("noisy_") or row["method"] == REFERENCE_HALF


def read_benchmark_seconds(path: str) -> float:
    """Wall-clock seconds (column ``s``) of a Snakemake benchmark TSV (mean of its repeats)."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f, delimiter="\t"))
        values = [float(r["s"]) for r in rows]
    except OSError as exc:
        raise SpecdenoiseError(f"{path}: cannot read benchmark ({exc})") from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise SpecdenoiseError(
            f"{path}: not a Snakemake benchmark TSV (need a numeric 's' column)"
        ) from exc
    if not values:
        raise SpecdenoiseError(f"{path}: benchmark TSV has no measurement rows")
    return float(np.mean(values))


def method_seconds(times: dict[str, list[str]], read=read_benchmark_seconds) -> float:
    """Mean over views of the summed job times of each view (``read``: one job's)."""
    if not times:
        raise SpecdenoiseError("runtime plan: a method lists no views")
    return float(np.mean([sum(read(p) for p in paths) for paths in times.values()]))


def loglog_fit_slope(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0]) if len(x) >= 2 else math.nan


def equal_error(xs, errors, target: float) -> tuple[float, bool]:
    """The ``x`` (spp) at which the ladder reaches ``target``; ``(x, extrapolated)``.

    NaN when the ladder cannot say: fewer than two rungs, or error not falling with x.
    """
    order = np.argsort(xs)
    x, e = np.asarray(xs, float)[order], np.asarray(errors, float)[order]
    if len(x) < 2 or not (np.all(e > 0) and target > 0 and math.isfinite(target)):
        return math.nan, True
    lx, le, lt = np.log(x), np.log(e), math.log(target)
    for i in range(len(x) - 1):
        lo, hi = sorted((le[i], le[i + 1]))
        if lo <= lt <= hi and le[i] != le[i + 1]:
            return float(
                np.exp(lx[i] + (lt - le[i]) * (lx[i + 1] - lx[i]) / (le[i + 1] - le[i]))
            ), False
    slope = loglog_fit_slope(x, e)
    if not slope < 0:
        return math.nan, True
    anchor = int(np.argmin(e)) if lt < le.min() else int(np.argmax(e))
    return float(np.exp(lx[anchor] + (lt - le[anchor]) / slope)), True


def interpolate_loglog(xs, ys, x_new: float) -> float:
    """``y`` at ``x_new`` along the ladder in log–log space (fitted slope outside it)."""
    x, y = np.asarray(xs, float), np.asarray(ys, float)
    if not math.isfinite(x_new) or len(x) < 2:
        return math.nan
    order = np.argsort(x)
    x, y = x[order], y[order]
    if x[0] <= x_new <= x[-1]:
        return float(np.exp(np.interp(math.log(x_new), np.log(x), np.log(y))))
    anchor = 0 if x_new < x[0] else len(x) - 1
    return float(y[anchor] * (x_new / x[anchor]) ** loglog_fit_slope(x, y))


def has_method(views: list[dict], method: str) -> bool:
    return bool(views) and all(method in v["methods"] for v in views)


def runtime_rows(
    scene: str, plan: dict, views: list[dict], floor: list[dict], metric: str
) -> list[dict]:
    """Rows of the runtime table: the ladder, the reference, and each denoised method."""

    def mean_error(entries, method, key=metric):
        scored = [v["methods"][method] for v in entries if method in v["methods"]]
        values = [m[key] for m in scored if key in m]
        if not values or len(values) < len(scored):
            raise SpecdenoiseError(
                f"runtime: no {key} of {method} for scene {scene} in the metrics files"
            )
        return float(np.mean(values))

    base = {"scene": scene, "error_metric": metric}
    times, compute = plan["times"], plan["compute"]

    def both_times(method):
        return {
            "seconds": method_seconds(times[method]),
            "compute_seconds": method_seconds(compute[method], read_compute_seconds),
        }

    ladder = sorted(plan["ladder"])
    rows = []
    for spp in ladder:
        rows.append(
            {
                **base,
                "method": noisy_method(spp),
                "spp": spp,
                **both_times(noisy_method(spp)),
                "error": mean_error(views, noisy_method(spp)),
                "note": "",
            }
        )
    plain = metric.removesuffix("_dual")  # a dual metric's form against one reference
    half_spp = plan.get("reference_rung")
    if half_spp:
        if metric not in DUAL_LINEAR:
            raise SpecdenoiseError(
                f"runtime: a reference half is a ladder rung for the linear dual metrics "
                f"{DUAL_LINEAR} only, not {metric}"
            )
        if half_spp in ladder:
            raise SpecdenoiseError(
                f"runtime: the reference half's {half_spp} spp is a rung already"
            )
        if not has_method(views, REFERENCE_HALF):
            raise SpecdenoiseError(
                f"runtime: scene {scene}: the plan takes reference_a as a ladder rung, but the "
                f"metrics files do not score {REFERENCE_HALF!r} (made before it?): rerun them, "
                "e.g. snakemake --forcerun metrics_noisy"
            )
        rows.append(
            {
                **base,
                "method": REFERENCE_HALF,
                "spp": half_spp,
                **both_times(REFERENCE_HALF),
                "error": 2.0 * mean_error(views, REFERENCE_HALF, plain),
                "note": "reference_a: an independent-sampler render like the ladder's; "
                "½ of its mutual error with reference_b",
            }
        )
    rungs = sorted(rows, key=lambda r: r["spp"])
    ladder_spp = [r["spp"] for r in rungs]
    ladder_err = [r["error"] for r in rungs]
    # The mean of two independent halves has ¼ of their mutual squared error: exactly
    # reference_a's plain error against it (a linear dual metric), else ¼ of the noise
    # floor's, which is normalized by reference_b.
    exact = metric in DUAL_LINEAR and has_method(views, REFERENCE_HALF)
    if "reference" in times and (exact or floor):
        if exact:
            error = mean_error(views, REFERENCE_HALF, plain)
        else:
            error = mean_error(floor, NOISE_FLOOR, plain) / 4.0
        rows.append(
            {
                **base,
                "method": "reference",
                "spp": plan["reference_spp"],
                **both_times("reference"),
                "error": error,
                "note": "¼ of reference_a against reference_b: the reference's own error",
            }
        )
    for method in DENOISED:
        if method not in times:
            continue
        error = mean_error(views, method)
        spent = both_times(method)
        spp_needed, extrapolated = equal_error(ladder_spp, ladder_err, error)
        equal = {}
        for key, needed_key, speedup_key in BASES.values():
            ladder_seconds = [r[key] for r in rungs]
            needed = interpolate_loglog(ladder_spp, ladder_seconds, spp_needed)
            equal[needed_key] = needed
            equal[speedup_key] = needed / spent[key] if spent[key] > 0 else math.nan
        note = ""
        if len(rungs) < 2:
            note = "one-rung ladder: no convergence curve"
        elif math.isnan(spp_needed):
            note = "error does not fall along the ladder"
        elif extrapolated:
            note = "extrapolated beyond the spp ladder"
        rows.append(
            {
                **base,
                "method": method,
                "spp": plan["input_spp"],
                **spent,
                "error": error,
                "equal_error_spp": spp_needed,
                **equal,
                "speedup_spp": spp_needed / plan["input_spp"],
                "extrapolated": extrapolated,
                "note": note,
            }
        )
    return rows


def to_markdown(rows: list[dict]) -> str:
    def num(v, f):
        return "–" if v == "" or v is None else format(v, f)

    metric = rows[0]["error_metric"] if rows else ""
    lines = [
        f"# Error ({metric}) against run time",
        "",
        (
            "| method | spp | error | compute s | equal-error compute s | speedup (compute) "
            "| wall s | equal-error wall s | speedup (wall) | equal-error spp | speedup (spp) | note |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {LABELS.get(r['method'], r['method'])} | {r['spp']} | {r['error']:.3e} | "
            f"{r['compute_seconds']:.3f} | {num(r.get('equal_error_compute_seconds'), '.3f')} | "
            f"{num(r.get('speedup_compute'), '.2f')} | "
            f"{r['seconds']:.2f} | {num(r.get('equal_error_seconds'), '.2f')} | "
            f"{num(r.get('speedup_seconds'), '.2f')} | "
            f"{num(r.get('equal_error_spp'), '.0f')} | {num(r.get('speedup_spp'), '.2f')} | "
            f"{r['note']} |"
        )
    lines += [
        "",
        "Compute s: the per-frame compute the jobs measured (sampling, OIDN's filter, SRd's",
        "features and network, the composition; no process start, imports, loading, JIT or",
        "file I/O). Wall s: wall-clock `s` of the Snakemake benchmark TSVs. Both summed over",
        "the jobs that make a method (Final = noisy input + aux + SRd + OIDN + composition)",
        "and averaged over test views; the noisy ladder is on the same basis.",
        "",
    ]
    return "\n".join(lines)


def plot(rows: list[dict], scene: str, png: str, svg: str) -> None:
    """Two panels, per-frame compute and job wall time, each with the ladder's curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, (basis, keys) in zip(axes, BASES.items(), strict=True):
        plot_basis(ax, rows, *keys)
        ax.set_xlabel(
            "per-frame compute seconds (render + denoise)"
            if basis == "compute"
            else "job wall-clock seconds (render + denoise)"
        )
        ax.set_title(f"{scene}: error against {basis} time")
    axes[0].set_ylabel(f"{rows[0]['error_metric']} vs reference")
    fig.tight_layout()
    for path in (png, svg):
        with atomic_path(path) as tmp:
            fig.savefig(
                tmp,
                format=path.rsplit(".", 1)[-1],
                dpi=150,
                metadata={"Date": None} if path.endswith(".svg") else None,
            )
    plt.close(fig)


def plot_basis(ax, rows: list[dict], key: str, needed_key: str, speedup_key: str) -> None:
    import matplotlib.ticker

    ladder = sorted((r for r in rows if is_rung(r)), key=lambda r: r["spp"])
    ax.plot(
        [r[key] for r in ladder],
        [r["error"] for r in ladder],
        "o-",
        color="0.3",
        label="noisy (spp ladder)",
    )
    for r in ladder:
        half = r["method"] == REFERENCE_HALF
        ax.annotate(
            f"{r['spp']} spp" + (" (a reference half)" if half else ""),
            (r[key], r["error"]),
            textcoords="offset points",
            xytext=(-6, -12) if half else (4, 4),  # the top rung: inside the axes
            ha="right" if half else "left",
            fontsize=8,
        )
    markers = {
        "reference": ("k", "*"),
        "srd": ("tab:blue", "s"),
        "oidn": ("tab:orange", "^"),
        "final": ("tab:red", "D"),
    }
    for r in rows:
        if r["method"] not in markers:
            continue
        c, m = markers[r["method"]]
        ax.plot(
            r[key],
            r["error"],
            m,
            color=c,
            markersize=8,
            linestyle="none",
            label=LABELS[r["method"]],
        )
        if r["method"] == "final" and math.isfinite(r[needed_key]):
            ax.plot([r[key], r[needed_key]], [r["error"]] * 2, ":", color=c)
            if r["extrapolated"]:  # the fitted-slope continuation of the ladder
                end = min(ladder, key=lambda p: abs(math.log(p["error"] / r["error"])))
                ax.plot([end[key], r[needed_key]], [end["error"], r["error"]], "--", color="0.3")
            extrapolated = ", extrapolated" if r["extrapolated"] else ""
            ax.plot(
                r[needed_key],
                r["error"],
                "o",
                mfc="none",
                color=c,
                label=f"noisy at equal error (×{r[speedup_key]:.1f}{extrapolated})",
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.xaxis.set_minor_locator(matplotlib.ticker.LogLocator(subs=(2.0, 5.0)))
    ax.xaxis.set_minor_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "runtime", help="error against run time for one scene: table (CSV, MD) and plot (PNG, SVG)"
    )
    p.add_argument("--scene", required=True)
    p.add_argument(
        "--plan",
        required=True,
        help='JSON {"input_spp", "reference_spp", "ladder": [...], "times": {method: {view:'
        ' [benchmark TSV, ...]}}, "compute": {method: {view: [timing JSON, ...]}}}; optional'
        ' "reference_rung": the spp of reference_a, a ladder rung (times and compute then list'
        f" {REFERENCE_HALF!r}, and the metrics files score it)",
    )
    p.add_argument(
        "--metrics", nargs="+", required=True, help="metrics JSON of the scene's test views"
    )
    p.add_argument(
        "--noise-floor", nargs="*", default=[], help="metrics JSON of reference_a vs reference_b"
    )
    p.add_argument("--metric", default="relmse", help="error metric (a key of the metrics files)")
    p.add_argument("--csv", required=True)
    p.add_argument("--md", required=True)
    p.add_argument("--png", required=True)
    p.add_argument("--svg", required=True)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    try:
        plan = json.loads(args.plan)
        plan["times"], plan["compute"], plan["ladder"], plan["input_spp"]
    except (ValueError, KeyError, TypeError) as exc:
        raise SpecdenoiseError(f"--plan: not a runtime plan ({exc})") from exc
    views = merge_views(load_metrics(args.metrics))
    rows = runtime_rows(args.scene, plan, views, load_metrics(args.noise_floor), args.metric)
    write_csv_atomic(args.csv, rows, COLUMNS)
    write_text_atomic(args.md, to_markdown(rows))
    plot(rows, args.scene, args.png, args.svg)
    for r in rows:
        if r["method"] == "final":
            print(
                f"{args.scene}: Final {r['compute_seconds']:.3f} s compute, {r['seconds']:.2f} s"
                f" wall; equal-error speedup ×{r['speedup_compute']:.2f} (compute),"
                f" ×{r['speedup_seconds']:.2f} (wall), ×{r['speedup_spp']:.2f} (spp)"
            )
