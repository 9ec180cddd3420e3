"""How far `specdenoise denoise` is from scale invariance on a real render.

For each factor k, the render's color is scaled by k, denoised through the CLI (one
process), and compared with k · (the output at k = 1) in the display domain at
exposure 1/k: the largest and mean absolute difference on a 0–1 scale. Also printed:
the autoexposure's own ratio, autoexposure(k·x)·k / autoexposure(x), which leaves 1
where the 1e-8 floor drops blocks (the denoisers then work on a power-of-two-scaled
image: ``features.brightness_normalization``).

    .venv/bin/python benchmarks/scale_invariance.py results/renders/dispersion/v001 \\
        --model results/models/srd/srd.onnx --k 1e-3 1e-8 1e-20 1e12 --methods oidn final
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from specdenoise import exr
from specdenoise.__main__ import main
from specdenoise.compose import display_encode
from specdenoise.features import autoexposure


def denoised(folder: Path, view: Path, color: np.ndarray, k: float, method: str, model: str):
    source = folder / f"x{k:g}.exr"
    if not source.exists():
        exr.write_exr(source, exr.unstack(color * np.float32(k), exr.COLOR))
    out = folder / f"out{k:g}_{method}.exr"
    argv = ["denoise", "--color", str(source), "--aux", str(view / "aux.exr")]
    argv += ["--method", method, "--threads", "2", "--out", str(out)]
    if method != "oidn":
        argv += ["--model", model]
    if main(argv) != 0:
        raise SystemExit(f"denoise failed at k={k:g}")
    return exr.read_rgb(out)


def run() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("view", type=Path, help="a render folder with noisy_<spp>spp.exr and aux.exr")
    p.add_argument("--model", default="results/models/srd/srd.onnx")
    p.add_argument("--spp", type=int, default=64, help="which noisy render of the view")
    p.add_argument("--k", type=float, nargs="+", default=[1e-3, 1e-8, 1e-20, 1e3, 1e20])
    p.add_argument("--methods", nargs="+", default=["oidn", "final"])
    args = p.parse_args()
    color = exr.read_rgb(args.view / f"noisy_{args.spp}spp.exr")
    base_exposure = autoexposure(color)
    print(f"{args.view}: mean luminance {color.mean():.3g}, autoexposure {base_exposure:.4g}")
    with tempfile.TemporaryDirectory() as tmp:
        for method in args.methods:
            base = display_encode(denoised(Path(tmp), args.view, color, 1.0, method, args.model))
            for k in args.k:
                out = denoised(Path(tmp), args.view, color, k, method, args.model)
                diff = np.abs(display_encode(out, 1.0 / k) - base)
                ratio = autoexposure(color * np.float32(k)) * k / base_exposure
                print(
                    f"{method:6s} k={k:<8g} display difference max {diff.max():.2e}, "
                    f"mean {diff.mean():.2e}; autoexposure ratio {ratio:.4f}"
                )


if __name__ == "__main__":
    run()
