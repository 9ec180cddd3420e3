"""Training batches: input and target crops come from the same pixels, every augmentation
is applied alike to color, guide, albedo and target (normals and depth: only moved), and
sampling is deterministic from the seed. Each property has a misaligned control."""

import numpy as np
import pytest

from specdenoise.dataset import View, sample_batch

FEATURES = ("color", "oidn", "albedo", "normal", "depth")
H, W = 20, 28
# float32 holds these codes (up to 9190) to about 1e-3; a one-pixel move changes them by ≥ 0.01
TOL = 2e-3


def coded_view() -> View:
    """Every channel encodes its pixel (u = 10·y + x / 100) and its role, so any crop,
    turn, flip or permutation mismatch between channels shows as a wrong offset."""
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    u = 10.0 * yy + xx / 100.0
    color = np.stack([u + 0.1 * c for c in range(3)], axis=-1)  # channel c: u + 0.1·c
    x = np.concatenate(
        [
            color,
            color + 1000.0,  # the OIDN guide: a color, permuted like color
            color + 2000.0,  # albedo: a color too
            np.stack([u + 5000.0 + c for c in range(3)], axis=-1),  # normals: never permuted
            (u + 9000.0)[..., None],  # depth
        ],
        axis=-1,
    )
    return View("coded", inputs=[x], targets=[color.copy()])


def alignment_problems(x: np.ndarray, y: np.ndarray) -> list[str]:
    """C×h×w input and 3×h×w target of one batch item → what is misaligned."""
    u = x[12] - 9000.0
    problems = []
    if not np.allclose(y, x[0:3], atol=TOL):
        problems.append("target differs from the input's color crop")
    for name, start, offset in (("guide", 3, 1000.0), ("albedo", 6, 2000.0)):
        if not np.allclose(x[start : start + 3] - offset, x[0:3], atol=TOL):
            problems.append(f"{name} permuted or moved unlike color")
    if not np.allclose(x[9:12] - u[None], 5000.0 + np.arange(3)[:, None, None], atol=TOL):
        problems.append("normals moved unlike depth, or permuted")
    # float32 keeps u + 0.1·c to about 2e-5 here: compare in tenths
    offsets = [np.unique(np.round((x[c] - u) * 10)) for c in range(3)]
    if any(o.size != 1 for o in offsets) or sorted(float(o[0]) for o in offsets) != [0, 1, 2]:
        problems.append("color channels moved unlike depth, or not a permutation")
    return problems


def test_batches_are_aligned_under_every_augmentation():
    view = coded_view()
    rng = np.random.default_rng(0)
    x, y = sample_batch([view], FEATURES, 64, 12, rng)
    seen_permutations = set()
    for xi, yi in zip(x.numpy(), y.numpy(), strict=True):
        assert alignment_problems(xi, yi) == []
        u = xi[12, 0, 0] - 9000.0
        seen_permutations.add(tuple(np.round((xi[0:3, 0, 0] - u) * 10).astype(int)))
    assert len(seen_permutations) > 1  # the permutation augmentation is active


@pytest.mark.parametrize(
    "mutation",
    ["shift target", "flip target only", "permute target only", "permute normals"],
)
def test_misaligned_controls_are_caught(mutation):
    """The same check on deliberately misaligned batches must report a problem."""
    x, y = sample_batch([coded_view()], FEATURES, 8, 12, np.random.default_rng(1))
    x, y = x.numpy().copy(), y.numpy().copy()
    if mutation == "shift target":
        y = np.roll(y, 1, axis=-1)
    elif mutation == "flip target only":
        y = y[..., ::-1]
    elif mutation == "permute target only":
        y = y[:, [1, 2, 0]]
    else:
        x[:, 9:12] = x[:, [10, 11, 9]]
    assert all(alignment_problems(xi, yi) for xi, yi in zip(x, y, strict=True))


def test_sampling_is_deterministic_from_the_seed():
    view = coded_view()
    a = sample_batch([view], FEATURES, 8, 12, np.random.default_rng(5))
    b = sample_batch([view], FEATURES, 8, 12, np.random.default_rng(5))
    c = sample_batch([view], FEATURES, 8, 12, np.random.default_rng(6))
    assert all(np.array_equal(p.numpy(), q.numpy()) for p, q in zip(a, b, strict=True))
    assert not np.array_equal(a[0].numpy(), c[0].numpy())


def test_each_realization_is_paired_with_its_own_target():
    """Targets are scaled per realization (autoexposure of its noisy input): realization k
    must come with target k."""
    base = coded_view()
    second = View(
        "two", [base.inputs[0], base.inputs[0] + 0.5], [base.targets[0], base.targets[0] + 0.5]
    )
    x, y = sample_batch([second], FEATURES, 32, 12, np.random.default_rng(2))
    assert np.allclose(y.numpy(), x.numpy()[:, 0:3], atol=TOL)
