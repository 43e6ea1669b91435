"""Lower-left convex hull of a 2-D front: the supported solutions and their ω1 intervals.

Weighted sum. A point ``(f1, e)`` is scored ``ω1·f1/s1 + (1 − ω1)·e/s2`` for ω1 ∈ [0, 1],
where ``(s1, s2)`` is a positive normalisation ``scale`` (default ``(1, 1)``: raw values). The
report passes the scale shared by all algorithms (see ``analysis._report``), the same one used
to pick the representative trial, so "the hull vertex whose interval contains the study's ω1"
and "the representative trial" agree.

Definitions (all on the non-dominated points, see :func:`analysis.non_dominated`):

* **vertex** (``on_hull``): an extreme point of the lower-left hull; it is the unique minimiser
  of the weighted sum for every ω1 strictly inside ``[w1_low, w1_high]``. Duplicates of a
  vertex are all vertices with the same interval. A lone point has the interval ``[0, 1]``.
* **collinear interior point**: lies on a hull edge between two vertices. It is *supported*
  (``supported`` True: it ties for the minimum at exactly one ω1) but not a vertex
  (``on_hull`` False); its interval is the degenerate ``[ω, ω]`` of its edge.
* **non-supported** Pareto point: non-dominated but strictly above the hull; ``supported``
  False, interval NaN.
* dominated points and NaN rows: every flag False, interval NaN.

Collinearity is decided on the raw values with a relative tolerance of 1e-12 on the cross
product, so integer or exactly representable inputs are handled exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._pareto import as_points, non_dominated

_REL_TOL = 1e-12


@dataclass(frozen=True)
class HullResult:
    """Per-row flags and ω1 intervals, aligned with the input points.

    Attributes:
        non_dominated: row is Pareto-optimal.
        supported: row minimises the weighted sum for some ω1 (vertices and collinear points).
        on_hull: row is a hull vertex.
        w1_low, w1_high: ω1 interval for supported rows, NaN otherwise.
        vertices: one row index per distinct vertex, ordered by increasing f1 (for drawing).
    """

    non_dominated: np.ndarray
    supported: np.ndarray
    on_hull: np.ndarray
    w1_low: np.ndarray
    w1_high: np.ndarray
    vertices: np.ndarray


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Cross product (a − o) × (b − o) and the magnitude scale of its two terms."""
    t1 = (a[0] - o[0]) * (b[1] - o[1])
    t2 = (a[1] - o[1]) * (b[0] - o[0])
    return float(t1 - t2), float(abs(t1) + abs(t2))


def _is_left_turn(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """True when o → a → b turns strictly counter-clockwise (beyond the tolerance)."""
    c, mag = _cross(o, a, b)
    return c > _REL_TOL * mag


def _hull_chain(front: np.ndarray) -> list[int]:
    """Indices (into ``front``, sorted by x ascending) of the strict lower-hull vertices."""
    chain: list[int] = []
    for k in range(len(front)):
        while len(chain) >= 2 and not _is_left_turn(front[chain[-2]], front[chain[-1]], front[k]):
            chain.pop()
        chain.append(k)
    return chain


def _edge_weight(p: np.ndarray, q: np.ndarray, scale: np.ndarray) -> float:
    """ω1 at which vertices ``p`` (smaller f1) and ``q`` tie in the normalised weighted sum."""
    da = (q[0] - p[0]) / scale[0]
    db = (p[1] - q[1]) / scale[1]
    return float(db / (da + db))


def lower_hull(
    points: np.ndarray | Sequence[Sequence[float]],
    scale: Sequence[float] = (1.0, 1.0),
) -> HullResult:
    """Lower-left convex hull of the non-dominated rows of ``points`` (see module docstring).

    Args:
        points: ``(n, 2)`` array of (f1, energy_fraction); any n ≥ 0, duplicates allowed.
        scale: positive divisors (s1, s2) of the two objectives used for the ω1 intervals.
    """
    pts = as_points(points)
    s = np.asarray(scale, dtype=float)
    if s.shape != (2,) or not (np.isfinite(s).all() and (s > 0).all()):
        raise ValueError(f"scale must be two positive numbers, got {scale!r}")
    n = len(pts)
    nd = non_dominated(pts)
    supported = np.zeros(n, dtype=bool)
    on_hull = np.zeros(n, dtype=bool)
    w_lo = np.full(n, np.nan)
    w_hi = np.full(n, np.nan)
    if not nd.any():
        return HullResult(nd, supported, on_hull, w_lo, w_hi, np.empty(0, dtype=int))

    # Distinct non-dominated points sorted by f1 ascending (energy strictly descending).
    front, inverse = np.unique(pts[nd], axis=0, return_inverse=True)
    rows = np.flatnonzero(nd)
    chain = _hull_chain(front)
    k = len(chain)
    weights = [_edge_weight(front[chain[i]], front[chain[i + 1]], s) for i in range(k - 1)]
    lo = np.full(len(front), np.nan)
    hi = np.full(len(front), np.nan)
    vertex = np.zeros(len(front), dtype=bool)
    for pos, idx in enumerate(chain):
        vertex[idx] = True
        hi[idx] = 1.0 if pos == 0 else weights[pos - 1]
        lo[idx] = 0.0 if pos == k - 1 else weights[pos]
    # Points strictly between two consecutive vertices: collinear (supported) or above.
    for pos in range(k - 1):
        a, b = chain[pos], chain[pos + 1]
        for idx in range(a + 1, b):
            c, mag = _cross(front[a], front[b], front[idx])
            if abs(c) <= _REL_TOL * mag:
                lo[idx] = hi[idx] = weights[pos]
    inv = np.ravel(inverse)
    on_hull[rows] = vertex[inv]
    w_lo[rows] = lo[inv]
    w_hi[rows] = hi[inv]
    supported[rows] = np.isfinite(lo[inv])
    first_row = np.full(len(front), -1)
    for r, u in zip(rows[::-1], inv[::-1], strict=True):
        first_row[u] = r  # the first input row holding each distinct point
    vertices = first_row[np.asarray(chain, dtype=int)]
    return HullResult(nd, supported, on_hull, w_lo, w_hi, vertices)
