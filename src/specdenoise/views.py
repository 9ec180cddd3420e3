"""Camera viewpoints: an orbit around a target, deterministic for a given seed.

Views are named ``v000``, ``v001``, …; the train/test split is by view.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
# Scene usages whose views are only trained on, never tested: by SRd ("training") or by
# its glass expert.
TRAINING_USAGES = ("training", "glass_expert")


@dataclass(frozen=True)
class Camera:
    origin: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float]
    fov: float

    def to_dict(self) -> dict:
        return asdict(self)


def view_name(index: int) -> str:
    return f"v{index:03d}"


def view_index(name: str) -> int:
    if len(name) != 4 or name[0] != "v" or not name[1:].isdigit():
        raise ValueError(f"bad view name {name!r}: expected v000, v001, …")
    return int(name[1:])


def orbit(
    count: int,
    radius: float,
    azimuth: tuple[float, float],
    elevation: tuple[float, float],
    target=(0.0, 0.0, 0.0),
    up=(0.0, 1.0, 0.0),
    fov: float = 40.0,
    jitter_deg: float = 0.0,
    seed: int = 0,
) -> list[Camera]:
    """``count`` cameras on a sphere of ``radius`` around ``target`` (+y up, +z front).

    Azimuths are spread evenly over ``azimuth`` (degrees, 0 = front), elevations
    follow a golden-ratio sequence over ``elevation`` so that views differ in
    both angles; each angle then gets a uniform ±``jitter_deg`` perturbation.
    """
    if count < 1:
        raise ValueError(f"view count must be >= 1, got {count}")
    if radius <= 0:
        raise ValueError(f"orbit radius must be > 0, got {radius}")
    rng = np.random.default_rng(seed)
    cams = []
    for i in range(count):
        a = azimuth[0] + (azimuth[1] - azimuth[0]) * ((i + 0.5) / count)
        e = elevation[0] + (elevation[1] - elevation[0]) * ((i * GOLDEN) % 1.0)
        a += rng.uniform(-jitter_deg, jitter_deg)
        e += rng.uniform(-jitter_deg, jitter_deg)
        a_r, e_r = math.radians(a), math.radians(e)
        offset = np.array(
            [math.sin(a_r) * math.cos(e_r), math.sin(e_r), math.cos(a_r) * math.cos(e_r)]
        )
        origin = np.asarray(target, dtype=float) + radius * offset
        cams.append(
            Camera(
                tuple(map(float, origin)),
                tuple(map(float, target)),
                tuple(map(float, up)),
                float(fov),
            )
        )
    return cams


def scene_cameras(default_camera: dict, views_config: dict) -> list[Camera]:
    """The cameras of a scene: its registered default orbit overridden by the config's ``views``."""
    params = {**default_camera, **views_config}
    unknown = set(params) - {
        "count",
        "radius",
        "azimuth",
        "elevation",
        "target",
        "up",
        "fov",
        "jitter_deg",
        "seed",
    }
    if unknown:
        raise ValueError(f"unknown view option(s) {sorted(unknown)}")
    return orbit(**params)
