"""Lower hull (supported points) and ω1 intervals against brute force."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from linkadapt.analysis import lower_hull, non_dominated


def brute_hull(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(supported, vertex) per row, by exact rational arithmetic over all triples.

    A distinct non-dominated point p is supported unless it lies strictly above the segment
    of two non-dominated points q, r with q.x < p.x < r.x; it is a vertex when supported and
    on no such segment.
    """
    nd = non_dominated(pts)
    front = {tuple(Fraction(v) for v in p) for p in pts[nd]}
    status = {}
    for p in front:
        above = on = False
        for q in front:
            for r in front:
                if not (q[0] < p[0] < r[0]):
                    continue
                cross = (r[0] - q[0]) * (p[1] - q[1]) - (r[1] - q[1]) * (p[0] - q[0])
                above |= cross > 0
                on |= cross == 0
        status[p] = (not above, not above and not on)
    sup = np.zeros(len(pts), dtype=bool)
    ver = np.zeros(len(pts), dtype=bool)
    for i in np.flatnonzero(nd):
        sup[i], ver[i] = status[tuple(Fraction(v) for v in pts[i])]
    return sup, ver


def check_intervals_by_grid(pts: np.ndarray, scale=(1.0, 1.0), n_grid: int = 4001) -> None:
    """Minimise ω1·f1/s1 + (1 − ω1)·e/s2 directly over a fine ω1 grid (vectorised)."""
    res = lower_hull(pts, scale)
    nd = np.flatnonzero(res.non_dominated)
    a = pts[nd, 0] / scale[0]
    b = pts[nd, 1] / scale[1]
    w = np.linspace(0.0, 1.0, n_grid)[:, None]
    score = w * a + (1.0 - w) * b  # (grid, points)
    best = score.min(axis=1, keepdims=True)
    win = np.isclose(score, best, rtol=1e-12, atol=1e-15)
    lo, hi = res.w1_low[nd], res.w1_high[nd]
    # Every minimiser is supported and its interval contains ω1.
    assert res.supported[nd][win.any(axis=0)].all()
    covers = (lo - 1e-9 <= w) & (w <= hi + 1e-9)
    assert covers[win].all()
    # A point whose interval strictly contains ω1 is a minimiser.
    inside = (lo + 1e-9 < w) & (w < hi - 1e-9)
    assert win[inside].all()
    # Some vertex minimises at every ω1.
    assert (win & res.on_hull[nd]).any(axis=1).all()


def check_partition(pts: np.ndarray) -> None:
    """Vertex intervals tile [0, 1] in order of increasing f1 (decreasing ω1)."""
    res = lower_hull(pts)
    v = res.vertices
    if v.size == 0:
        return
    assert np.all(np.diff(pts[v, 0]) > 0)
    assert res.w1_high[v[0]] == 1.0 and res.w1_low[v[-1]] == 0.0
    np.testing.assert_allclose(res.w1_low[v[:-1]], res.w1_high[v[1:]])
    assert np.all(res.w1_low[v] <= res.w1_high[v])


def test_empty_and_all_nan() -> None:
    for pts in (np.empty((0, 2)), np.array([[np.nan, 0.3]])):
        res = lower_hull(pts)
        assert not res.on_hull.any() and not res.supported.any()
        assert res.vertices.size == 0


def test_single_point_and_duplicates() -> None:
    res = lower_hull([[0.2, 0.4]])
    assert res.on_hull.tolist() == [True]
    assert (res.w1_low[0], res.w1_high[0]) == (0.0, 1.0)
    res = lower_hull([[0.2, 0.4], [0.2, 0.4], [0.3, 0.5]])
    assert res.on_hull.tolist() == [True, True, False]
    assert res.w1_low.tolist()[:2] == [0.0, 0.0] and res.w1_high.tolist()[:2] == [1.0, 1.0]
    assert np.isnan(res.w1_low[2]) and res.vertices.tolist() == [0]


def test_two_points_interval() -> None:
    # Tie at ω·0 + (1−ω)·1 = ω·1 + (1−ω)·0  →  ω = 0.5
    res = lower_hull([[0.0, 1.0], [1.0, 0.0]])
    assert res.on_hull.all()
    assert res.w1_low.tolist() == [0.5, 0.0] and res.w1_high.tolist() == [1.0, 0.5]
    # With scale (0.5, 1): normalised points (0, 1), (2, 0) → tie at ω = 1/3.
    res = lower_hull([[0.0, 1.0], [1.0, 0.0]], scale=(0.5, 1.0))
    assert res.w1_low[0] == pytest.approx(1 / 3) and res.w1_high[1] == pytest.approx(1 / 3)


def test_collinear_points_are_supported_not_vertices() -> None:
    pts = np.array([[0.0, 1.0], [0.25, 0.75], [0.5, 0.5], [0.5, 0.5], [1.0, 0.0], [0.5, 0.8]])
    res = lower_hull(pts)
    assert res.on_hull.tolist() == [True, False, False, False, True, False]
    assert res.supported.tolist() == [True, True, True, True, True, False]
    assert res.w1_low[1] == res.w1_high[1] == pytest.approx(0.5)
    assert res.non_dominated.tolist() == [True, True, True, True, True, False]
    check_intervals_by_grid(pts)


def test_non_supported_point_flagged() -> None:
    pts = np.array([[0.0, 1.0], [0.6, 0.6], [1.0, 0.0]])  # (0.6, 0.6) above the chord
    res = lower_hull(pts)
    assert res.non_dominated.all()
    assert res.supported.tolist() == [True, False, True]
    assert np.isnan(res.w1_low[1])


def test_bad_scale() -> None:
    with pytest.raises(ValueError):
        lower_hull([[0.1, 0.2]], scale=(0.0, 1.0))


@pytest.mark.parametrize("seed", range(40))
def test_hull_random_integer_points(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 40))
    pts = rng.integers(0, 10, size=(n, 2)).astype(float)
    if seed % 4 == 0:  # force collinear runs on a line x + y = 9
        k = int(rng.integers(3, 8))
        xs = rng.integers(0, 10, size=k)
        pts = np.vstack([pts, np.column_stack([xs, 9 - xs]).astype(float)])
    res = lower_hull(pts)
    sup, ver = brute_hull(pts)
    np.testing.assert_array_equal(res.supported, sup)
    np.testing.assert_array_equal(res.on_hull, ver)
    check_partition(pts)


@pytest.mark.parametrize("seed", range(15))
def test_intervals_against_weighted_sum_grid(seed: int) -> None:
    rng = np.random.default_rng(500 + seed)
    n = int(rng.integers(1, 30))
    # f1 spanning decades (with zeros), energy in [0, 1]: like real fronts.
    f1 = np.where(rng.random(n) < 0.2, 0.0, 10.0 ** rng.uniform(-6, -1, n))
    pts = np.column_stack([f1, rng.random(n)])
    scale = (float(pts[:, 0].max()) or 1.0, float(pts[:, 1].max()))
    check_intervals_by_grid(pts, scale)
    check_intervals_by_grid(rng.integers(0, 6, size=(n, 2)).astype(float))
    check_partition(pts)
