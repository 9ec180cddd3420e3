"""The scene registry: every scene is a function returning a Mitsuba scene dict.

Adding a scene is one decorated function in a module of this package (imported
below) plus one entry under ``scenes:`` in the config. The function gets the
render *mode* — ``"spectral"`` for the noisy and reference renders, ``"aux"``
for the feature render in an RGB variant — and returns shapes, materials and
emitters; the sensor and integrator are added by :mod:`specdenoise.render`.
A *procedural* scene's function also gets a ``variation`` seed: each view is then
a different scene drawn from that seed (the workflow derives it from the config's
seed and the view).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from specdenoise.errors import SpecdenoiseError


@dataclass(frozen=True)
class Scene:
    name: str
    build: Callable[[str], dict]
    description: str
    # What the scene needs to render correctly, and nothing more.
    variant: str = "llvm_ad_spectral"
    integrator: dict = field(default_factory=lambda: {"type": "path", "max_depth": 8})
    # Default camera orbit; the config's ``views`` entry overrides any of these.
    camera: dict = field(default_factory=dict)
    # build(mode, variation): every view draws its own scene from its variation seed.
    procedural: bool = False


class UnknownSceneError(SpecdenoiseError):
    pass


SCENES: dict[str, Scene] = {}


def register(name: str, description: str, **needs) -> Callable:
    """Decorator: register ``build(mode) -> dict`` as scene ``name``."""

    def wrap(build: Callable[[str], dict]) -> Callable[[str], dict]:
        if name in SCENES:
            raise ValueError(f"scene {name!r} registered twice")
        SCENES[name] = Scene(name=name, build=build, description=description, **needs)
        return build

    return wrap


def get_scene(name: str) -> Scene:
    try:
        return SCENES[name]
    except KeyError:
        known = ", ".join(sorted(SCENES)) or "none"
        raise UnknownSceneError(f"unknown scene {name!r}; known scenes: {known}") from None


from specdenoise.scenes import (
    cornell_lamp,  # noqa: F401  (registers its scene)
    dispersion,  # noqa: F401
    metals,  # noqa: F401
    random_rooms,  # noqa: F401
    textured,  # noqa: F401
    thin_film,  # noqa: F401
)
