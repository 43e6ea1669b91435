"""Non-dominated set and hypervolume against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from linkadapt.analysis import hypervolume_2d, non_dominated


def brute_non_dominated(pts: np.ndarray) -> np.ndarray:
    """O(n²) straight from the definition (NaN rows are never non-dominated)."""
    n = len(pts)
    mask = np.zeros(n, dtype=bool)
    for i in range(n):
        if not np.isfinite(pts[i]).all():
            continue
        dominated = False
        for j in range(n):
            if j == i or not np.isfinite(pts[j]).all():
                continue
            if (pts[j] <= pts[i]).all() and (pts[j] < pts[i]).any():
                dominated = True
                break
        mask[i] = not dominated
    return mask


def brute_hypervolume(pts: np.ndarray, ref: tuple[float, float]) -> float:
    """Exact union of the dominated rectangles by coordinate compression."""
    pts = pts[np.isfinite(pts).all(axis=1)]
    pts = pts[(pts[:, 0] < ref[0]) & (pts[:, 1] < ref[1])]
    if len(pts) == 0:
        return 0.0
    xs = np.unique(np.append(pts[:, 0], ref[0]))
    ys = np.unique(np.append(pts[:, 1], ref[1]))
    area = 0.0
    for i in range(len(xs) - 1):
        for j in range(len(ys) - 1):
            if ((pts[:, 0] <= xs[i]) & (pts[:, 1] <= ys[j])).any():
                area += (xs[i + 1] - xs[i]) * (ys[j + 1] - ys[j])
    return area


ADVERSARIAL = {
    "empty": np.empty((0, 2)),
    "single": np.array([[0.2, 0.3]]),
    "duplicates_of_single": np.array([[0.2, 0.3]] * 4),
    "duplicate_front_point": np.array([[0.1, 0.9], [0.1, 0.9], [0.5, 0.5], [0.6, 0.6]]),
    "same_x": np.array([[0.1, 0.5], [0.1, 0.3], [0.1, 0.3], [0.1, 0.7]]),
    "same_y": np.array([[0.4, 0.5], [0.2, 0.5], [0.2, 0.5], [0.9, 0.5]]),
    "collinear": np.array([[0.0, 1.0], [0.25, 0.75], [0.5, 0.5], [0.75, 0.25], [1.0, 0.0]]),
    "staircase_with_zero_f1": np.array([[0.0, 0.8], [0.0, 0.9], [1e-5, 0.4], [1e-3, 0.4]]),
    "with_nan": np.array([[np.nan, 0.1], [0.5, 0.5], [0.4, np.nan], [0.6, 0.4]]),
    "all_nan": np.array([[np.nan, np.nan]]),
}


@pytest.mark.parametrize("name", sorted(ADVERSARIAL))
def test_non_dominated_adversarial(name: str) -> None:
    pts = ADVERSARIAL[name]
    np.testing.assert_array_equal(non_dominated(pts), brute_non_dominated(pts))


def test_non_dominated_known_answers() -> None:
    pts = ADVERSARIAL["duplicate_front_point"]
    assert non_dominated(pts).tolist() == [True, True, True, False]
    assert non_dominated(ADVERSARIAL["same_x"]).tolist() == [False, True, True, False]
    assert non_dominated(ADVERSARIAL["same_y"]).tolist() == [False, True, True, False]
    assert non_dominated(ADVERSARIAL["collinear"]).all()
    assert non_dominated(np.empty((0, 2))).shape == (0,)


@pytest.mark.parametrize("seed", range(40))
def test_non_dominated_random(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 60))
    # Small integer grid: many ties and duplicates.
    pts = rng.integers(0, 8, size=(n, 2)).astype(float)
    np.testing.assert_array_equal(non_dominated(pts), brute_non_dominated(pts))
    cont = rng.random((n, 2)) ** 3
    np.testing.assert_array_equal(non_dominated(cont), brute_non_dominated(cont))


def test_non_dominated_rejects_bad_shape() -> None:
    with pytest.raises(ValueError):
        non_dominated(np.zeros((3, 3)))


@pytest.mark.parametrize("name", sorted(ADVERSARIAL))
def test_hypervolume_adversarial(name: str) -> None:
    pts = ADVERSARIAL[name]
    assert hypervolume_2d(pts, (1.0, 1.0)) == pytest.approx(brute_hypervolume(pts, (1.0, 1.0)))


@pytest.mark.parametrize("seed", range(25))
def test_hypervolume_random(seed: int) -> None:
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.integers(0, 40))
    pts = rng.random((n, 2)) * 1.2  # some points beyond the reference
    ref = (1.0, 1.0)
    assert hypervolume_2d(pts, ref) == pytest.approx(brute_hypervolume(pts, ref), abs=1e-12)
    grid = rng.integers(0, 6, size=(n, 2)).astype(float)
    assert hypervolume_2d(grid, (5.0, 6.0)) == brute_hypervolume(grid, (5.0, 6.0))


def test_hypervolume_hand_values() -> None:
    assert hypervolume_2d(np.empty((0, 2))) == 0.0
    assert hypervolume_2d([[0.0, 0.0]]) == 1.0
    assert hypervolume_2d([[0.5, 0.5]]) == 0.25
    # Two 0.75×0.5 rectangles overlapping in [0.5, 1]²: union = 2·0.375 − 0.25.
    assert hypervolume_2d([[0.25, 0.5], [0.5, 0.25]]) == pytest.approx(0.5)
    assert hypervolume_2d([[1.0, 0.0], [0.0, 1.0]]) == 0.0  # on the reference boundary
    with pytest.raises(ValueError):
        hypervolume_2d([[0.1, 0.1]], ref=(np.nan, 1.0))
