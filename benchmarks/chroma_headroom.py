"""How much chroma a gate between estimates can win: each estimate's display chroma
error, and that of an oracle that picks, per 5×5 neighbourhood, the estimate closest
to the reference.

Estimates: OIDN's output, the chroma transfer (``specdenoise.chroma_transfer``) at the
default window, at narrower ones and iterated (each pass's output the next one's range
guide), and the SRd models given as NAME=ONNX. "… of half a" is a transfer computed
from reference half ``a`` instead of the noisy render (a nearly noise-free
input, the same guides), scored against half ``b`` minus ``b``'s own variance: what is
left of the transfer's error without input noise, its bias. Errors are
dual-reference (``mean((x − a)·(x − b))`` of display U,V against the two reference
halves). The oracle chooses with half ``a`` and is scored against half ``b`` minus
``b``'s own variance (half the halves' mutual error), so its choice does not fit the
noise it is scored on. Printed: per view, each one's gain over OIDN in dB; pooled over
all views, the gain of the mean errors. Validation views and unseen rooms only:

    .venv/bin/python benchmarks/chroma_headroom.py --model gated=results/models/srd/srd.onnx \\
        results/renders/{cornell_lamp/v003,metals/v002,thin_film/v003,random_rooms/v019} \\
        /work/rr/results/renders/random_rooms/v0{24..35}
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import yaml
from scipy.ndimage import uniform_filter
from validate_designs import display_uv, load_validation_view

from specdenoise.chroma_transfer import chroma_transfer
from specdenoise.denoise import denoise_image
from specdenoise.infer import load_srd

# Narrower transfers than the default (radius 7, spatial σ 5): (radius, σ).
NARROW_TRANSFERS = {"transfer 7×7": (3, 2.0), "transfer 9×9": (4, 3.0)}
ORACLES = (
    ("oidn", "transfer"),
    ("oidn", "transfer", "transfer 7×7"),
    ("oidn", "transfer", "transfer 9×9"),
)
NEIGHBOURHOOD = 5


def squared(x: np.ndarray, r: np.ndarray) -> np.ndarray:
    return np.sum((x - r) ** 2, axis=-1)


def estimates(view: dict, exposure: float, models: dict) -> dict[str, np.ndarray]:
    inputs = view["inputs"]
    oidn, _ = denoise_image(inputs, "oidn", exposure=exposure)
    args = (inputs["color"], oidn, inputs["albedo"], inputs["normal"])
    out = {"oidn": oidn, "transfer": chroma_transfer(*args, threads=2)}
    for name, (radius, sigma) in NARROW_TRANSFERS.items():
        out[name] = chroma_transfer(*args, threads=2, radius=radius, sigma_spatial=sigma)
    guide = out["transfer"]
    for passes in (2, 3):
        guide = chroma_transfer(inputs["color"], guide, *args[2:], threads=2)
        out[f"transfer, {passes} passes"] = guide
    for name, model in models.items():
        out[name], _ = denoise_image(inputs, "srd", model, oidn=oidn)
    return out


def view_errors(view: dict, exposure: float, models: dict) -> dict[str, float]:
    a, b = (display_uv(h, exposure) for h in view["halves"])
    images = estimates(view, exposure, models)
    uv = {k: display_uv(v, exposure) for k, v in images.items()}
    errors = {k: float(np.mean(np.sum((x - a) * (x - b), axis=-1))) for k, x in uv.items()}
    floor = 0.5 * float(np.mean(squared(a, b)))
    inputs = view["inputs"]
    args = (view["halves"][0], images["oidn"], inputs["albedo"], inputs["normal"])
    windows = {"transfer": {}} | {
        name: {"radius": radius, "sigma_spatial": sigma}
        for name, (radius, sigma) in NARROW_TRANSFERS.items()
    }
    for name, settings in windows.items():
        of_half_a = display_uv(chroma_transfer(*args, threads=2, **settings), exposure)
        errors[f"{name} of half a"] = float(np.mean(squared(of_half_a, b))) - floor
    for names in ORACLES:
        local = np.stack([uniform_filter(squared(uv[n], a), NEIGHBOURHOOD) for n in names])
        pick = np.argmin(local, axis=0)[..., None]
        chosen = np.take_along_axis(np.stack([uv[n] for n in names]), pick[None], axis=0)[0]
        errors["oracle " + " | ".join(names)] = float(np.mean(squared(chosen, b))) - floor
    return errors


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("views", nargs="+", metavar="VIEW_DIR")
    p.add_argument("--model", action="append", default=[], metavar="NAME=ONNX")
    p.add_argument("--config", default="config/config.yaml")
    args = p.parse_args()
    config = yaml.safe_load(Path(args.config).read_text())
    models = {}
    for spec in args.model:
        name, _, path = spec.partition("=")
        models[name] = load_srd(path, threads=2)
    rows = []
    for view_dir in args.views:
        scene = Path(view_dir).parent.name
        exposure = config["scenes"].get(scene, {}).get("exposure", 1.0)
        errors = view_errors(load_validation_view(Path(view_dir), 64), exposure, models)
        rows.append(errors)
        gains = ", ".join(
            f"{k} {10 * np.log10(errors['oidn'] / v):+.2f}" for k, v in errors.items()
        )
        print(f"{view_dir} (OIDN {errors['oidn']:.2e}): {gains}", flush=True)
    print(f"\npooled over {len(rows)} views: dB over OIDN (mean error):")
    oidn = np.mean([r["oidn"] for r in rows])
    for key in rows[0]:
        mean = np.mean([r[key] for r in rows])
        print(f"  {key:40s} {10 * np.log10(oidn / mean):+.2f} ({mean:.3e})")


if __name__ == "__main__":
    main()
