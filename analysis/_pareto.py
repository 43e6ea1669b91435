"""Non-dominated sets and the exact 2-D hypervolume (both objectives minimised)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Default hypervolume reference point (f1, energy_fraction). Both objectives are probabilities
#: or fractions in [0, 1], so (1, 1) is the worst possible point of the objective space. It does
#: not depend on the data, hence every algorithm and every report uses the same one.
DEFAULT_REF: tuple[float, float] = (1.0, 1.0)


def as_points(points: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    """Return ``points`` as a float ``(n, 2)`` array; an empty input gives shape ``(0, 2)``."""
    arr = np.asarray(points, dtype=float)
    if arr.size == 0:
        return np.empty((0, 2), dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {arr.shape}")
    return arr


def non_dominated(points: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    """Boolean mask of the non-dominated rows of ``points`` (both columns minimised).

    Definition: ``q`` dominates ``p`` when ``q <= p`` in both objectives and ``q != p``
    (strictly better in at least one). Equal points do not dominate each other, so every copy
    of a non-dominated point is non-dominated. Rows holding a NaN are never non-dominated and
    never dominate anything.

    Exact (no tolerance) and O(n log n): sort by (f1, energy) and sweep.
    """
    pts = as_points(points)
    n = len(pts)
    mask = np.zeros(n, dtype=bool)
    finite = np.flatnonzero(np.isfinite(pts).all(axis=1))
    if finite.size == 0:
        return mask
    x, y = pts[finite, 0], pts[finite, 1]
    order = np.lexsort((y, x))  # by x, then y
    best_y = np.inf  # least y among points with strictly smaller x
    i = 0
    while i < order.size:
        j = i
        xi = x[order[i]]
        while j < order.size and x[order[j]] == xi:
            j += 1
        group = order[i:j]
        group_min = y[group[0]]  # sorted by y within equal x
        if group_min < best_y:
            mask[finite[group[y[group] == group_min]]] = True
            best_y = group_min
        i = j
    return mask


def hypervolume_2d(
    points: np.ndarray | Sequence[Sequence[float]],
    ref: Sequence[float] = DEFAULT_REF,
) -> float:
    """Exact area dominated by ``points`` and bounded by ``ref`` (both objectives minimised).

    Only points strictly better than ``ref`` in both objectives contribute; NaN rows are
    ignored. An empty set (or one with no point inside the reference box) has volume 0.
    """
    pts = as_points(points)
    r = np.asarray(ref, dtype=float)
    if r.shape != (2,) or not np.isfinite(r).all():
        raise ValueError(f"ref must be two finite numbers, got {ref!r}")
    pts = pts[np.isfinite(pts).all(axis=1)]
    pts = pts[(pts[:, 0] < r[0]) & (pts[:, 1] < r[1])]
    if len(pts) == 0:
        return 0.0
    front = pts[non_dominated(pts)]
    front = np.unique(front, axis=0)  # sorted by x ascending, hence y descending
    widths = np.diff(np.append(front[:, 0], r[0]))
    heights = r[1] - front[:, 1]
    return float(np.sum(widths * heights))
