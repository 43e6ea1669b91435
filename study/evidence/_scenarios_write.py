"""Writing the scenario diagnostic: its Markdown (``_scenarios_doc``), its CSV and one figure
per scenario, all from the :class:`ScenarioResult` objects ``scenarios_info`` computes."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._plan import SCENARIO_ORDER, seed_plans
from ._scenarios_doc import plan_section, robustness_section, scenarios_markdown
from ._scenarios_info import Progress, ScenarioResult, judged_models, scenarios_info, seed_rows

if TYPE_CHECKING:
    import pandas as pd


def figure_inputs(r: ScenarioResult, family: dict[str, str]
                  ) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """(points, refs, edges) of a scenario's figure: every trial, the references at their
    edges, each seed's edge with its learner's IQM interval and family (the algorithm it
    trains, ``family``: label -> algorithm), so the front panel draws one seed per family."""
    import pandas as pd

    refs = pd.DataFrame([{"name": n, "f1": x.summary["f1"],
                          "energy_fraction": x.summary["energy_fraction"]}
                         for n, x in r.refs.items()])
    edges = pd.DataFrame([
        {"algo": lr.algo, "family": family.get(lr.algo, lr.algo), "seed": s.agent_seed,
         "edge": s.edge if s.edge is not None else np.nan,
         "iqm": lr.iqm.point if lr.iqm else np.nan, "low": lr.iqm.low if lr.iqm else np.nan,
         "high": lr.iqm.high if lr.iqm else np.nan}
        for lr in r.learners for s in lr.seeds])
    return pd.DataFrame(r.points), refs, edges


def write_scenarios(storage_url: str, out: str = "docs/scenarios.md",
                    img_dir: str | None = None,
                    scenarios: tuple[str, ...] = SCENARIO_ORDER,
                    robustness_episodes: int = 0,
                    progress: Progress | None = None) -> list[ScenarioResult]:
    """docs/scenarios.md, its CSV (same stem) and one Pareto figure per scenario; with
    ``robustness_episodes`` > 0 also the robustness matrix of the judged policies.
    ``progress(step, steps, what)`` is called before each scenario, then before each policy of
    the matrix (a second count, its ``what`` starting with "robustness")."""
    import pandas as pd

    from linkadapt.analysis import write_seed_fronts

    path = Path(out)
    img = Path(img_dir) if img_dir else path.parent / "img"
    results = scenarios_info(storage_url, scenarios, progress)
    family = {p.label.split("/")[0]: p.config.algo for p in seed_plans(storage_url, "results")}
    figures = {}
    for r in results:
        if not r.learners:
            continue
        points, refs, edges = figure_inputs(r, family)
        write_seed_fronts(points, refs, img, f"scenario-{r.name}",
                          f"{r.name}: every training seed's front, and its edge against the bars",
                          edges=edges)
        figures[r.name] = os.path.relpath(img / f"scenario-{r.name}.png", path.parent)
    path.parent.mkdir(parents=True, exist_ok=True)
    csv = path.with_suffix(".csv")
    pd.DataFrame(seed_rows(results)).to_csv(csv.with_suffix(".csv.tmp"), index=False)
    os.replace(csv.with_suffix(".csv.tmp"), csv)
    extra: list[str] = []
    if robustness_episodes > 0:

        from ._robustness import robustness_matrix

        models = judged_models(results)

        def after_scenarios(i: int, n: int, what: str) -> None:
            if progress is not None:
                progress(i, n, f"robustness: {what}")

        # one table per learner, each row its best seed on that row's training scenario
        cells = robustness_matrix(models=models, scenarios=scenarios,
                                  episodes=robustness_episodes, storage=storage_url,
                                  progress=after_scenarios)
        extra = robustness_section(cells, robustness_episodes)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text("\n".join([scenarios_markdown(results, storage_url, figures), *extra,
                             *plan_section(results, storage_url)]) + "\n")
    os.replace(tmp, path)
    return results
