"""Every random choice derives from the config's one root seed, through SeedSequence."""

from __future__ import annotations

import zlib

import numpy as np

ROLES = {
    "noisy": 0,
    "reference_a": 1,
    "reference_b": 2,
    "aux": 3,
    "split": 4,
    "views": 5,
    "train": 6,
    "variation": 7,
}


def _name_key(name: str) -> int:
    # A stable hash (Python's hash() is salted per process).
    return zlib.crc32(name.encode("utf-8"))


def seed_for(root: int, role: str, *parts: str | int) -> int:
    """A 32-bit seed, distinct for each (role, parts) and reproducible from ``root``."""
    if role not in ROLES:
        raise ValueError(f"unknown seed role {role!r}")
    key = [ROLES[role]] + [_name_key(p) if isinstance(p, str) else int(p) for p in parts]
    return int(np.random.SeedSequence(entropy=int(root), spawn_key=key).generate_state(1)[0])
