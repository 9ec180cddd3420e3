"""SRd (onnxruntime) against OIDN (pyoidn) on one CPU, same image, same process.

Prints the median seconds per megapixel of each, their ratio, the effect of
onnxruntime's thread count, graph optimization level and tiling, and the peak RSS
of a tiled 3840×2160 SRd denoise (in a fresh child process, so that the figure is
that frame's alone).

    .venv/bin/python benchmarks/bench_srd_vs_oidn.py [--model results/model/srd.onnx]

Each SRd configuration runs alternately with OIDN on the same frame, and its ratio is
the median of the pairs' ratios (:func:`paired_seconds`): this machine's speed drifts
by ± 20 % between minutes, which moved the ratio of two separate medians by ± 0.15.

Without ``--model`` an untrained model (random weights, same architecture) is
exported to a temporary folder: the run time does not depend on the weights.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def synthetic_frame(h: int, w: int, seed: int = 0) -> dict[str, np.ndarray]:
    """A noisy HDR frame with plausible aux features (smooth colours, edges, a highlight)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32) / np.float32(max(h, w))
    clean = np.stack([xx, yy, 1 - xx], axis=-1) * 2.0
    clean[(xx - 0.5) ** 2 + (yy - 0.3) ** 2 < 0.01] = 50.0
    noisy = clean * rng.exponential(1.0, clean.shape).astype(np.float32)
    normal = np.dstack([np.sign(xx - 0.5), np.zeros_like(xx), np.ones_like(xx)])
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return {
        "color": noisy.astype(np.float32),
        "albedo": np.clip(clean, 0, 1).astype(np.float32),
        "normal": normal.astype(np.float32),
        "depth": (1.0 + 3.0 * yy[..., None]).astype(np.float32),
    }


def paired_seconds(reference, fn, runs: int) -> tuple[float, float, float]:
    """Medians of ``reference``'s and ``fn``'s seconds and of their per-pair ratio
    fn/reference, the two run alternately after one warm-up each. On a shared machine
    whose speed drifts by tens of percent within a minute, the paired ratio is what
    stays put: both sides of a pair ran at the same speed."""
    reference()
    fn()
    pairs = []
    for _ in range(runs):
        seconds = []
        for f in (reference, fn):
            start = time.perf_counter()
            f()
            seconds.append(time.perf_counter() - start)
        pairs.append(seconds)
    return (
        statistics.median(a for a, _ in pairs),
        statistics.median(b for _, b in pairs),
        statistics.median(b / a for a, b in pairs),
    )


def median_seconds(fn, runs: int) -> float:
    fn()  # warm-up: first-call allocation and kernel selection
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def untrained_onnx(folder: Path) -> Path:
    import torch

    from specdenoise.export import export
    from specdenoise.model import build_model
    from specdenoise.train import run_config, save_model

    cfg = run_config({}, seed=0, spp=1, realizations=1, views=[])
    torch.manual_seed(0)
    save_model(folder, build_model(cfg["architecture"]), cfg)
    export(folder, folder / "srd.onnx")
    return folder / "srd.onnx"


def nchwc_share(model: str, folder: Path) -> tuple[int, int, int]:
    """(float convolutions in onnxruntime's NCHWc layout, int8 convolutions, all
    convolutions) of the optimized graph.

    On AVX2 NCHWc is onnxruntime's fast float convolution path; it needs channel counts
    that are multiples of 8, and the others fall back to im2col + GEMM with reorders. An
    int8 export's convolutions are QLinearConv (`specdenoise.quantize`)."""
    import onnx
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.optimized_model_filepath = str(folder / "optimized.onnx")
    # Errors only, as specdenoise.infer.load_srd: saving an optimized graph and the
    # native gate's defaulted input each print a warning that is not this figure's.
    options.log_severity_level = 3
    ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])

    def nodes(graph):
        # A model with a glass expert keeps both networks inside an If node's branches.
        for node in graph.node:
            yield node
            for attribute in node.attribute:
                if attribute.type == onnx.AttributeProto.GRAPH:
                    yield from nodes(attribute.g)

    graph = onnx.load(str(folder / "optimized.onnx")).graph
    convs = [n for n in nodes(graph) if n.op_type in ("Conv", "FusedConv", "QLinearConv")]
    nchwc = sum(n.domain == "com.microsoft.nchwc" for n in convs)
    return nchwc, sum(n.op_type == "QLinearConv" for n in convs), len(convs)


def rss_4k(model: str, tile: int, overlap: int, threads: int) -> None:
    """Child-process mode: denoise one 3840×2160 frame, print seconds and peak RSS."""
    from specdenoise.denoise import peak_resident_mb
    from specdenoise.infer import load_srd

    frame = synthetic_frame(2160, 3840)
    srd = load_srd(model, threads=threads)
    if "oidn" in srd.features:  # a stand-in guide: the memory figure is SRd's own
        frame["oidn"] = frame["color"] * np.float32(0.5)
    start = time.perf_counter()
    out = srd.denoise(frame, tile=tile, overlap=overlap)
    seconds = time.perf_counter() - start
    peak_mib = peak_resident_mb()  # not ru_maxrss: that keeps this parent's size at fork
    print(f"{seconds:.2f} {peak_mib:.0f} {int(np.isfinite(out).all())}")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--model", help="srd.onnx (default: an untrained export)")
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="SRd thread counts")
    parser.add_argument(
        "--oidn-threads", type=int, default=2, help="OIDN threads (once per process)"
    )
    parser.add_argument("--tile", type=int, default=512)
    parser.add_argument("--overlap", type=int, default=32)
    parser.add_argument("--skip-4k", action="store_true")
    parser.add_argument("--rss-4k-child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.rss_4k_child:
        rss_4k(args.model, args.tile, args.overlap, args.threads[-1])
        return

    from specdenoise.oidn import set_threads

    set_threads(args.oidn_threads)  # before pyoidn creates its device
    import pyoidn

    from specdenoise.infer import load_srd

    tmp = tempfile.TemporaryDirectory()
    model = args.model or str(untrained_onnx(Path(tmp.name)))
    frame = synthetic_frame(args.height, args.width)
    mp = args.width * args.height / 1e6
    print(
        f"image {args.width}×{args.height} ({mp:.2f} MP), median of {args.runs} runs after one warm-up"
    )
    print(f"model {model if args.model else '(untrained export)'}")
    nchwc, int8, convs = nchwc_share(model, Path(tmp.name))
    print(f"convolutions: {convs}, in onnxruntime's NCHWc layout {nchwc}, int8 {int8}")

    def denoise_with_oidn():
        return pyoidn.denoise(frame["color"], hdr=True)

    oidn = median_seconds(denoise_with_oidn, args.runs)
    print(
        f"OIDN (pyoidn, color only, hdr, quality=high, {args.oidn_threads} threads): {oidn / mp:.3f} s/MP"
    )
    # A guided or gated model takes OIDN's output as input (computed once, as the CLI does).
    frame["oidn"] = np.asarray(pyoidn.denoise(frame["color"], hdr=True), dtype=np.float32)
    srd = load_srd(model, threads=1)
    print(f"model precision: {srd.precision}")
    if "chroma_transfer" in srd.features:
        from specdenoise import _transfer
        from specdenoise.chroma_transfer import ALBEDO_MODES, chroma_transfer
        from specdenoise.features import transfer_albedo

        def transfer(mode):
            return chroma_transfer(
                frame["color"], frame["oidn"], frame["albedo"], frame["normal"], albedo_mode=mode
            )

        # Both albedo modes, one warm-up each, then alternating in one process: what
        # demodulation costs. The model's own mode is part of every SRd time below.
        for mode in ALBEDO_MODES:
            transfer(mode)
        times = {mode: [] for mode in ALBEDO_MODES}
        for _ in range(args.runs):
            for mode in ALBEDO_MODES:
                start = time.perf_counter()
                transfer(mode)
                times[mode].append(time.perf_counter() - start)
        for mode in ALBEDO_MODES:
            ct = statistics.median(times[mode])
            used = " (this model's)" if mode == transfer_albedo(srd.transform) else ""
            print(
                f"chroma transfer, albedo {mode}{used} (C kernel, {_transfer.isa()}, 1 thread, set-up "
                f"included): {ct / mp:.3f} s/MP  (transfer/OIDN = {ct / oidn:.2f})"
            )

    rows = []
    whole = max(args.width, args.height)
    for threads in args.threads:
        for level in ("disable", "basic", "all"):
            for tile in (args.tile, whole):
                srd = load_srd(model, threads=threads, optimization=level)
                o, s, ratio = paired_seconds(
                    denoise_with_oidn,
                    lambda srd=srd, tile=tile: srd.denoise(frame, tile=tile, overlap=args.overlap),
                    args.runs,
                )
                rows.append((threads, level, tile, s, ratio))
                tile_name = "whole frame" if tile == whole else f"tile {tile}/{args.overlap}"
                print(
                    f"SRd onnxruntime threads={threads} opt={level:<7} {tile_name:<14}: "
                    f"{s / mp:.3f} s/MP, OIDN beside it {o / mp:.3f}  (SRd/OIDN = {ratio:.2f}, "
                    "median of paired runs)"
                )
    best = min(rows, key=lambda r: r[4])
    print(
        f"best SRd: threads={best[0]} opt={best[1]} tile={best[2]}: {best[3] / mp:.3f} s/MP, "
        f"SRd/OIDN ratio {best[4]:.2f}"
    )

    if not args.skip_4k:
        cmd = [
            sys.executable,
            __file__,
            "--rss-4k-child",
            "--model",
            model,
            "--tile",
            str(args.tile),
            "--overlap",
            str(args.overlap),
            "--threads",
            str(best[0]),
        ]
        seconds, peak, finite = subprocess.run(
            cmd, check=True, capture_output=True, text=True
        ).stdout.split()
        print(
            f"4K (3840×2160) tiled SRd, tile {args.tile}/{args.overlap}, threads={best[0]}: "
            f"{float(seconds):.1f} s, peak RSS {peak} MiB, finite output: {bool(int(finite))}"
        )
    tmp.cleanup()


if __name__ == "__main__":
    main()
