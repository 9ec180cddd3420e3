"""Training pairs for SRd: (transformed noisy features, transformed reference color) per view.

A view folder holds the render stage's files: ``noisy_{spp}spp.exr`` and its extra
independent realizations ``noisy_{spp}spp_r{k}.exr`` (k = 1 … realizations−1),
``aux.exr`` and ``reference.exr``. Every realization is paired with the one
reference, so one expensive reference yields several training pairs. Each pair's
target goes through the color curve with the scale of *its* noisy input (the
autoexposure of :mod:`specdenoise.features`), exactly as inference will. The
``oidn`` guide feature is OIDN's output of each noisy realization, computed here
with the same call (:func:`specdenoise.oidn.denoise_oidn`) that inference uses. A view
may also be loaded at another sample count (``noisy_1024spp.exr``, the same reference):
a model with the ``spp_level`` feature is told each pair's count.

Augmentation (:func:`sample_batch`): random crops, the 8 flips/90° rotations of the
image grid, and a random permutation of the color channels applied to color,
the OIDN guide, albedo and reference together (chroma must not be learned as
"this scene is orange"). Normals are *not* rotated with the image: they are world-space vectors,
not tied to the image axes, and a flip of the image is not a rotation of world
space; the network uses them as an edge and surface-identity cue, which a grid
transform preserves. Depth is a scalar and needs nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from specdenoise.errors import SpecdenoiseError
from specdenoise.exr import COLOR, read_exr, read_features, stack
from specdenoise.features import (
    COLOR_FEATURES,
    FEATURE_SIZES,
    color_forward,
    network_input,
    source_features,
)
from specdenoise.sanitize import sanitize


@dataclass
class View:
    """One view's network inputs and targets (one pair per noisy realization), transformed, H×W×C."""

    name: str
    inputs: list[np.ndarray]
    targets: list[np.ndarray]


def view_files(view_dir: str | Path, spp: int, realizations: int) -> dict:
    view_dir = Path(view_dir)
    noisy = [view_dir / f"noisy_{spp}spp.exr"]
    noisy += [view_dir / f"noisy_{spp}spp_r{k}.exr" for k in range(1, realizations)]
    return {"noisy": noisy, "aux": view_dir / "aux.exr", "reference": view_dir / "reference.exr"}


def load_view(
    view_dir, spp: int, realizations: int, features, transform: dict, oidn_quality: str = "high"
) -> View:
    files = view_files(view_dir, spp, realizations)
    aux_features = tuple(f for f in source_features(features) if f not in ("color", "oidn"))
    aux = read_features(files["aux"], aux_features) if aux_features else {}
    target_rgb = sanitize(
        stack(read_exr(files["reference"]), COLOR, files["reference"]), str(files["reference"])
    )[0]
    inputs, targets = [], []
    for path in files["noisy"]:
        color = stack(read_exr(path), COLOR, path)
        for name, image in [("aux", next(iter(aux.values()), color)), ("reference", target_rgb)]:
            if image.shape[:2] != color.shape[:2]:
                raise SpecdenoiseError(
                    f"{path}: size {color.shape[:2]} differs from the {name} file's {image.shape[:2]}"
                )
        features_of_view = {"color": color, **aux}
        if "oidn" in source_features(features):
            from specdenoise.oidn import denoise_oidn

            features_of_view["oidn"] = denoise_oidn(color, quality=oidn_quality, source=str(path))[
                0
            ]
        x, scale = network_input(features_of_view, features, transform, spp=spp)
        inputs.append(x)
        targets.append(color_forward(target_rgb, scale))
    return View(Path(view_dir).name, inputs, targets)


def permuted_channels(features, permutation: np.ndarray) -> np.ndarray:
    """Index array over the input channels that permutes the R,G,B of color, guide and albedo."""
    index, offset = [], 0
    for f in features:
        size = FEATURE_SIZES[f]
        if f in COLOR_FEATURES or f == "albedo":
            index += [offset + int(p) for p in permutation]
        else:
            index += list(range(offset, offset + size))
        offset += size
    return np.array(index)


def check_crop(views: list[View], crop: int) -> None:
    for view in views:
        h, w = view.targets[0].shape[:2]
        if h < crop or w < crop:
            raise SpecdenoiseError(
                f"view {view.name} is {w}×{h} px, smaller than train.crop={crop}"
            )


def sample_batch(views: list[View], features, batch_size: int, crop: int, rng: np.random.Generator):
    """A random augmented batch: (input N×C×crop×crop, target N×3×crop×crop) tensors."""
    inputs, targets = [], []
    for _ in range(batch_size):
        view = views[rng.integers(len(views))]
        k = rng.integers(len(view.inputs))
        x = view.inputs[k]
        h, w = x.shape[:2]
        top, left = rng.integers(h - crop + 1), rng.integers(w - crop + 1)
        x = x[top : top + crop, left : left + crop]
        y = view.targets[k][top : top + crop, left : left + crop]
        permutation = rng.permutation(3)
        x, y = x[..., permuted_channels(features, permutation)], y[..., permutation]
        turns, flip = int(rng.integers(4)), bool(rng.integers(2))
        x, y = np.rot90(x, turns), np.rot90(y, turns)
        if flip:
            x, y = x[:, ::-1], y[:, ::-1]
        inputs.append(x)
        targets.append(y)
    return to_tensor(inputs), to_tensor(targets)


def centre_batch(views: list[View], crop: int):
    """Validation batch: the centred crop of each view's first realization, not augmented."""
    inputs, targets = [], []
    for view in views:
        h, w = view.targets[0].shape[:2]
        top, left = (h - crop) // 2, (w - crop) // 2
        inputs.append(view.inputs[0][top : top + crop, left : left + crop])
        targets.append(view.targets[0][top : top + crop, left : left + crop])
    return to_tensor(inputs), to_tensor(targets)


def to_tensor(images: list[np.ndarray]) -> torch.Tensor:
    """List of H×W×C arrays → N×C×H×W float32 tensor."""
    return torch.from_numpy(
        np.ascontiguousarray(np.stack(images).transpose(0, 3, 1, 2), dtype=np.float32)
    )
