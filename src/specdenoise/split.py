"""Train/test split by viewpoint: no view is in both sets, and every scene with
at least two views has at least one of each."""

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
