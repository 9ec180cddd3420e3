import numpy as np
import pytest

from specdenoise.views import orbit, scene_cameras, view_index, view_name


def test_orbit_distance_and_determinism():
    cams = orbit(12, 3.0, (-30, 30), (0, 20), target=(0, 1, 0), jitter_deg=2.0, seed=5)
    assert len(cams) == 12
    for cam in cams:
        assert np.linalg.norm(np.subtract(cam.origin, cam.target)) == pytest.approx(3.0)
    assert cams == orbit(12, 3.0, (-30, 30), (0, 20), target=(0, 1, 0), jitter_deg=2.0, seed=5)
    assert cams != orbit(12, 3.0, (-30, 30), (0, 20), target=(0, 1, 0), jitter_deg=2.0, seed=6)
    assert len({c.origin for c in cams}) == 12


def test_config_overrides_defaults_and_rejects_unknown_keys():
    cams = scene_cameras(
        {"count": 3, "radius": 2.0, "azimuth": [0, 0], "elevation": [0, 0]}, {"count": 5}
    )
    assert len(cams) == 5
    with pytest.raises(ValueError, match="unknown view option"):
        scene_cameras(
            {"count": 3, "radius": 2.0, "azimuth": [0, 0], "elevation": [0, 0]}, {"radus": 1}
        )


def test_view_names_round_trip():
    assert view_index(view_name(42)) == 42
    with pytest.raises(ValueError):
        view_index("view1")
