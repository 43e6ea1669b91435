"""``compare_fronts`` against brute force: one scale for both studies, infeasible and
unfinished trials left out, a shared agent's steps counted once."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from test_analysis_pareto import brute_hypervolume

from linkadapt.analysis import compare_fronts, comparison_markdown


def _rows(study: str, pts: np.ndarray, feasible: np.ndarray, steps: int,
          shared: int | None) -> list[dict]:
    return [{"study": study, "state": "COMPLETE", "f1": f, "energy_fraction": e,
             "feasible": bool(ok), "w1": 0.1 * i, "train_steps": steps,
             "shared_agent_steps": shared}
            for i, ((f, e), ok) in enumerate(zip(pts, feasible, strict=True))]


@pytest.mark.parametrize("seed", range(5))
def test_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(0, 1, (12, 2)), rng.uniform(0, 1, (9, 2))
    fa, fb = rng.uniform(size=12) < 0.7, rng.uniform(size=9) < 0.7
    fa[0] = fb[0] = True
    rows = _rows("scratch", a, fa, 1000, None) + _rows("cond", b, fb, 0, 4000)
    rows.append({"study": "cond", "state": "FAIL", "f1": 0.0, "energy_fraction": 0.0,
                 "feasible": False, "w1": 0.5, "train_steps": np.nan,
                 "shared_agent_steps": np.nan})
    c = compare_fronts(pd.DataFrame(rows), ["scratch", "cond"], box=(0.8, 0.9))
    both = np.vstack([a[fa], b[fb]])
    scale = both.max(axis=0)
    assert c.scale == pytest.approx(tuple(scale))
    sa, sb = c.fronts
    assert sa.hv == pytest.approx(brute_hypervolume(a[fa] / scale, (1.0, 1.0)))
    assert sb.hv == pytest.approx(brute_hypervolume(b[fb] / scale, (1.0, 1.0)))
    assert sb.hv_box == pytest.approx(brute_hypervolume(b[fb], (0.8, 0.9)))
    assert (sa.training_steps, sb.training_steps) == (12 * 1000, 4000)  # shared once
    assert (sa.trials, sb.trials, sa.feasible, sb.feasible) == (12, 9, fa.sum(), fb.sum())
    assert sb.best_energy == pytest.approx(b[fb][:, 1].min())
    assert c.ratio("training_steps") == pytest.approx(4000 / 12000)
    text = comparison_markdown(c)
    assert "| scratch | 12 |" in text and "| cond | 9 |" in text
