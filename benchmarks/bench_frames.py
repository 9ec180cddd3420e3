"""Many frames through `specdenoise denoise`: one command per frame against one command for
all of them (imports and the model loaded once), alternating, with the
outputs compared byte for byte.

    .venv/bin/python benchmarks/bench_frames.py --model results/models/srd/srd.onnx \\
        --rounds 2 results/renders/textured/v0{00..11}

Each VIEW_DIR holds ``noisy_<spp>spp.exr`` and ``aux.exr`` (the workflow's renders).
Prints the wall time of both ways per round and whether every output matched.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def denoise_command(args, colors, auxes, outs) -> list[str]:
    return [
        *(sys.executable, "-m", "specdenoise", "denoise", "--model", args.model),
        *("--method", args.method, "--threads", str(args.threads)),
        *("--color", *colors, "--aux", *auxes, "--out", *outs),
    ]


def timed(command: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("views", nargs="+", metavar="VIEW_DIR")
    p.add_argument("--model", required=True)
    p.add_argument("--method", default="final", choices=("final", "srd", "oidn"))
    p.add_argument("--spp", type=int, default=64)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--rounds", type=int, default=2)
    args = p.parse_args()
    views = [Path(v) for v in args.views]
    colors = [str(v / f"noisy_{args.spp}spp.exr") for v in views]
    auxes = [str(v / "aux.exr") for v in views]
    with tempfile.TemporaryDirectory() as tmp:
        singles = [str(Path(tmp) / f"single_{i}.exr") for i in range(len(views))]
        batch = [str(Path(tmp) / f"batch_{i}.exr") for i in range(len(views))]
        for r in range(args.rounds):
            apart = sum(
                timed(denoise_command(args, [c], [a], [o]))
                for c, a, o in zip(colors, auxes, singles, strict=True)
            )
            together = timed(denoise_command(args, colors, auxes, batch))
            same = all(
                Path(a).read_bytes() == Path(b).read_bytes()
                for a, b in zip(singles, batch, strict=True)
            )
            print(
                f"round {r + 1}: {len(views)} frames, --method {args.method}: "
                f"{len(views)} commands {apart:.2f} s, one command {together:.2f} s "
                f"(×{apart / together:.1f}); outputs byte-identical: {same}",
                flush=True,
            )


if __name__ == "__main__":
    main()
