"""Which trial of a learner is judged: one rule for the judge, docs/results.md and REPORT.md."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

#: A learner's action "depends on its observation" when its mean power moves by more than
#: this [dB] across the deciles of what it observes (``envs.obs_dependence_db``).
DEPENDENCE_DB = 1.0


def _num(row: Mapping[str, Any], key: str, default: float) -> float:
    try:
        v = float(row.get(key, default))
    except (TypeError, ValueError):
        return default
    return v if np.isfinite(v) else default


def judged_trial(rows: Sequence[Mapping[str, Any]] | pd.DataFrame) -> dict[str, Any] | None:
    """Of one learner's complete trials: the best feasible one (least energy, then least f1,
    then the smaller number); when none is feasible, the one nearest feasibility (most
    feasible episodes, then least energy); None for no rows.

    Rows are trials-table rows or dicts with ``feasible``, ``energy_fraction``, ``f1``,
    ``feasible_episode_fraction`` and ``number``.
    """
    items = rows.to_dict("records") if isinstance(rows, pd.DataFrame) else list(rows)
    if not items:
        return None
    feas = [r for r in items if bool(r.get("feasible"))]
    if feas:
        return dict(min(feas, key=lambda r: (_num(r, "energy_fraction", np.inf),
                                             _num(r, "f1", np.inf), _num(r, "number", 0))))
    return dict(max(items, key=lambda r: (_num(r, "feasible_episode_fraction", -np.inf),
                                          -_num(r, "energy_fraction", np.inf),
                                          -_num(r, "number", 0))))
