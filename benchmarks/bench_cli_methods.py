"""Whole-process wall time of `specdenoise denoise --method final` against `--method oidn`
on one frame, as a user runs them: each a fresh process (imports, model load, EXR read
and write included), alternating, after one warm-up of each.

    .venv/bin/python benchmarks/bench_cli_methods.py --model results/models/srd/srd.onnx \\
        --size 1920x1080 --pairs 5

The frame is `bench_srd_vs_oidn.synthetic_frame` written as one EXR with its aux channels
(or ``--color`` and ``--aux`` EXRs of your own). Prints each method's median and the median
of the per-pair ratios final/oidn (this machine's speed drifts; a pair runs at one speed).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

from bench_frames import denoise_command, timed
from bench_srd_vs_oidn import synthetic_frame

from specdenoise import exr


def write_frame(path: Path, width: int, height: int) -> None:
    frame = synthetic_frame(height, width)
    channels = {}
    for feature, names in exr.FEATURE_CHANNELS.items():
        channels.update(exr.unstack(frame[feature], names))
    exr.write_exr(path, channels)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", required=True, help="SRd ONNX model")
    parser.add_argument("--size", default="1920x1080", help="WxH of the synthetic frame")
    parser.add_argument("--color", help="noisy EXR instead of the synthetic frame")
    parser.add_argument("--aux", help="aux EXR of --color")
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--threads", type=int, default=0, help="as denoise's (0: all cores)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.color:
            color, aux = args.color, args.aux or args.color
        else:
            width, height = (int(v) for v in args.size.lower().split("x"))
            color = aux = str(tmp / "frame.exr")
            write_frame(Path(color), width, height)
        commands = {
            m: denoise_command(
                argparse.Namespace(model=args.model, method=m, threads=args.threads),
                [color],
                [aux],
                [str(tmp / f"{m}.exr")],
            )
            for m in ("oidn", "final")
        }
        timed(commands["oidn"]), timed(commands["final"])  # warm-up: file cache, first runs
        pairs = [(timed(commands["oidn"]), timed(commands["final"])) for _ in range(args.pairs)]
    oidn, final = zip(*pairs, strict=True)
    ratios = [f / o for o, f in pairs]
    print(
        f"--method oidn : median {statistics.median(oidn):.2f} s ({min(oidn):.2f}–{max(oidn):.2f})"
    )
    print(
        f"--method final: median {statistics.median(final):.2f} s ({min(final):.2f}–{max(final):.2f})"
    )
    print(
        f"final/oidn per pair: median {statistics.median(ratios):.3f} "
        f"({min(ratios):.3f}–{max(ratios):.3f}), {len(pairs)} pairs"
    )


if __name__ == "__main__":
    main()
