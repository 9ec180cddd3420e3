"""Train/test split by viewpoint: no view is in both sets, and every scene with
at least two views has at least one of each. Also the validation views that training
holds out of its training views (:func:`split_validation`; torch-free, so that the
Snakefile draws the same ones)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from specdenoise.errors import SpecdenoiseError
from specdenoise.files import write_json_atomic
from specdenoise.seeds import seed_for
from specdenoise.views import view_name


def split_views(view_counts: dict[str, int], test_fraction: float, root_seed: int) -> dict:
    """``{scene: {"train": [...], "test": [...]}}``, deterministic in ``root_seed``."""
    if not 0.0 < test_fraction < 1.0:
        raise SpecdenoiseError(f"test_fraction must be in (0, 1), got {test_fraction}")
    out = {}
    for scene, count in sorted(view_counts.items()):
        views = [view_name(i) for i in range(count)]
        if count < 2:
            out[scene] = {"train": views, "test": []}
            continue
        rng = np.random.default_rng(seed_for(root_seed, "split", scene))
        order = rng.permutation(count)
        n_test = min(max(1, round(test_fraction * count)), count - 1)
        test = sorted(views[i] for i in order[:n_test])
        out[scene] = {"train": sorted(set(views) - set(test)), "test": test}
    return out


def split_validation(
    view_dirs: list[str], val_views: int, seed: int
) -> tuple[list[str], list[str]]:
    """(training, validation) view folders: ``val_views`` seeded views of each scene
    (a view folder's parent is its scene), so every scene is validated."""
    by_scene: dict[str, list[str]] = {}
    for v in sorted(view_dirs):
        by_scene.setdefault(Path(v).parent.name, []).append(v)
    val = []
    for scene, views in sorted(by_scene.items()):
        if len(views) < val_views + 1:
            raise SpecdenoiseError(
                f"scene {scene}: need more than train.val_views={val_views} training views, "
                f"got {len(views)}"
            )
        rng = np.random.default_rng(seed_for(seed, "train", "validation", scene))
        val += [views[i] for i in rng.permutation(len(views))[:val_views]]
    val = sorted(val)
    return [v for v in sorted(view_dirs) if v not in val], val


def read_split(path: str | os.PathLike) -> dict:
    try:
        return json.loads(Path(path).read_text())["scenes"]
    except (OSError, json.JSONDecodeError, KeyError) as exc:
        raise SpecdenoiseError(f"{path}: not a split file ({exc})") from None


def add_parser(sub) -> None:
    p = sub.add_parser("split", help="write the train/test split by viewpoint as JSON")
    p.add_argument("--views", required=True, help='JSON {"scene": view_count, …}')
    p.add_argument("--test-fraction", type=float, required=True)
    p.add_argument("--seed", type=int, required=True, help="the config's root seed")
    p.add_argument("--out", required=True)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    scenes = split_views(json.loads(args.views), args.test_fraction, args.seed)
    write_json_atomic(
        args.out, {"seed": args.seed, "test_fraction": args.test_fraction, "scenes": scenes}
    )
