"""GT.L + X.C in linear YUV against GT.L + X.C by chromaticity, on validation views.

In linear YUV, U and V scale with a pixel's luminance: "GT.L + X.C" composed there
keeps the reference's Y but X's absolute U,V, which carry X's luminance error. The
chromaticity swap (``compose``'s ``chromaticity`` domain) scales X to the reference's
luminance instead, so its error is X's chroma alone. Prints, for OIDN and a SRd model:
SRd's gain over OIDN under each swap, and each swap's gain over the linear one (display
MSE, dB, 95 % bootstrap intervals over views and 16-px tiles). Never on test views:

    .venv/bin/python benchmarks/swap_domains.py results/models/srd/srd.onnx \\
        results/renders/{cornell_lamp/v003,metals/v002,thin_film/v003,random_rooms/v019}
"""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml
from validate_designs import load_validation_view

from specdenoise.compose import compose
from specdenoise.denoise import denoise_image
from specdenoise.infer import load_srd
from specdenoise.metrics import image_metrics
from specdenoise.stats import paired_gain

SWAPS = ("linear", "chromaticity")


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("model", help="srd.onnx")
    p.add_argument("views", nargs="+", metavar="VIEW_DIR")
    p.add_argument("--config", default="config/config.yaml")
    args = p.parse_args()
    config = yaml.safe_load(Path(args.config).read_text())
    model = load_srd(args.model, threads=2)
    tiles = {(method, swap): [] for method in ("oidn", "srd") for swap in SWAPS}
    for view_dir in args.views:
        exposure = config["scenes"].get(Path(view_dir).parent.name, {}).get("exposure", 1.0)
        view = load_validation_view(Path(view_dir), 64)
        ref = view["reference"]
        oidn, _ = denoise_image(view["inputs"], "oidn", exposure=exposure)
        srd, _ = denoise_image(view["inputs"], "srd", model, oidn=oidn)
        for (method, swap), per_view in tiles.items():
            swapped = compose({"oidn": oidn, "srd": srd}[method], ref, swap, exposure)
            per_view.append(image_metrics(swapped, ref, exposure)["tiles"]["mse"])
    for swap in SWAPS:
        gain = paired_gain(tiles["srd", swap], tiles["oidn", swap]).text()
        print(f"GT.L + SRd.C vs GT.L + OIDN.C, {swap} swap: {gain}")
    for method in ("oidn", "srd"):
        gain = paired_gain(tiles[method, "chromaticity"], tiles[method, "linear"]).text()
        print(f"{method}: chromaticity swap vs linear swap: {gain}")


if __name__ == "__main__":
    main()
