"""Feasibility edge of a reference: the least value of its sweep parameter that is feasible.

A reference trial costs about a second, so a reference study need not find its best point by
chance: bisection over the sweep parameter (feasibility rises with it: a larger margin, step or
power is more reliable and dearer) locates the edge to ``tol`` in about log2(range/tol) tests,
on the very test seeds the study uses.
"""

from __future__ import annotations

from typing import NamedTuple

from ._batch import SimResult, simulate
from ._config import ScenarioConfig
from ._references import SWEEP_PARAMS, make_reference


class Edge(NamedTuple):
    """The edge found: parameter value, its result, and the simulations it took."""

    param: str
    value: float | None  # None when even the top of the range is infeasible
    result: SimResult | None
    evaluations: int


#: The bisection's tolerance [dB] above the true edge: the edges every table and comparison use.
EDGE_TOL_DB = 0.25


def feasibility_edge(
    name: str,
    cfg: ScenarioConfig,
    seeds: list[int],
    tol: float = EDGE_TOL_DB,
    low: float | None = None,
    high: float | None = None,
    params: dict[str, float] | None = None,
) -> Edge:
    """Bisect the sweep parameter of reference ``name`` for its least feasible value.

    The bracket is the parameter's search range (or ``low``/``high``); the answer is within
    ``tol`` (in the parameter's own units, dB for all three swept references) above the true
    edge, and it is feasible on ``seeds`` by construction. ``params`` fixes the reference's
    other parameters (``{"jump_db": 2.0}`` for causal-h, say).
    """
    sweep = SWEEP_PARAMS.get(name)
    if sweep is None:
        raise ValueError(f"reference '{name}' has no sweep parameter")
    lo = sweep.low if low is None else low
    hi = sweep.high if high is None else high
    if not tol > 0:
        raise ValueError("tol must be > 0")

    def run(v: float) -> SimResult:
        return simulate(make_reference(name, cfg, **(params or {}), **{sweep.name: v}), cfg,
                        seeds=seeds)

    n = 1
    top = run(hi)
    if not top.summary["feasible"]:
        return Edge(sweep.name, None, None, n)
    best_v, best = hi, top
    n += 1
    bottom = run(lo)
    if bottom.summary["feasible"]:
        return Edge(sweep.name, lo, bottom, n)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        r = run(mid)
        n += 1
        if r.summary["feasible"]:
            hi, best_v, best = mid, mid, r
        else:
            lo = mid
    return Edge(sweep.name, best_v, best, n)
