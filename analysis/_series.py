"""Which series a front panel draws: at most :data:`MAX_SERIES`, the best ones; the rest stay
in the CSVs. Computed here, apart from drawing, so a caption can name what a figure leaves out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

#: A front panel shows at most this many series: more cannot be told apart by colour, marker
#: and dash, and their legend would outgrow the panel.
MAX_SERIES = 6


def least_scores(scores: Mapping[str, float], limit: int = MAX_SERIES
                 ) -> tuple[list[str], list[str]]:
    """(shown, left out) of the keys with a finite score: the ``limit`` of least score, each
    list in the mapping's order. Keys without a finite score are in neither (they have
    nothing to draw)."""
    finite = [k for k, v in scores.items() if v is not None and math.isfinite(float(v))]
    best = set(sorted(finite, key=lambda k: float(scores[k]))[:limit])
    return [k for k in finite if k in best], [k for k in finite if k not in best]


def pareto_series(fronts: pd.DataFrame, algos: Sequence[str]) -> tuple[list[str], list[str]]:
    """(drawn, left out) of a report's Pareto figure: the algorithms with a feasible trial
    (``fronts``: one row per feasible trial), at most :data:`MAX_SERIES`, those of least
    energy first; the others are in fronts.csv."""
    least = fronts.groupby("algo")["energy_fraction"].min() if len(fronts) else pd.Series()
    return least_scores({a: float(least.get(a, np.nan)) for a in algos})


def best_seeds(edges: pd.DataFrame, limit: int = MAX_SERIES) -> pd.DataFrame:
    """Per learner family the one seed of least edge (``edges``: algo, seed, edge, and
    optionally family; without it each learner is its own family), at most ``limit``
    families, least edge first. Columns family, algo, seed, edge; a family whose seeds never
    reached feasibility has no row."""
    cols = ["family", "algo", "seed", "edge"]
    if edges is None or edges.empty:
        return pd.DataFrame(columns=cols)
    e = edges.copy()
    if "family" not in e:
        e["family"] = e["algo"]
    e = e[np.isfinite(e["edge"].to_numpy(float))]
    best = e.sort_values(["edge", "algo", "seed"], kind="stable").drop_duplicates("family")
    return best[cols].head(limit).reset_index(drop=True)
