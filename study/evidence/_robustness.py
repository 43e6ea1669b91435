"""The robustness matrix (issue 18): a policy chosen on scenario A, run unchanged on every
scenario B of the suite, on B's test slots. The references keep the parameter of their edge on
A (and ``causal`` its table fitted on A's training episodes); a saved model keeps its weights.
A cell that goes infeasible is the finding: either can fail, and only this table shows which."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from linkadapt.analysis import REFERENCE_ROLES
from linkadapt.envs import (
    SCENARIOS,
    TEST_STREAM,
    ScenarioConfig,
    episode_seeds,
    feasibility_edge,
    formulation,
    get_scenario,
    make_reference,
    scenario_config,
    scenario_of,
    simulate,
)

from ..core import LinkadaptError
from ._evaluate import scenario_changes


@dataclass(frozen=True)
class Cell:
    """One policy chosen on ``train``, run on ``test``."""

    policy: str
    train: str
    test: str
    energy_fraction: float
    feasible_episode_fraction: float
    feasible: bool


def _run_everywhere(label: str, train: str, policy: Any, base: ScenarioConfig,
                    scenarios: Sequence[str], seeds: list[int]) -> list[Cell]:
    out = []
    for test in scenarios:
        s = simulate(policy, scenario_config(test, base), seeds=seeds).summary
        out.append(Cell(label, train, test, s["energy_fraction"],
                        s["feasible_episode_fraction"], bool(s["feasible"])))
    return out


def reference_cells(name: str, base: ScenarioConfig, scenarios: Sequence[str],
                    seeds: list[int]) -> list[Cell]:
    """Reference ``name`` at its feasibility edge on each training scenario's slots, then run
    on every scenario. A reference feasible nowhere on A has no row for A."""
    out = []
    for train in scenarios:
        cfg = scenario_config(train, base)
        edge = feasibility_edge(name, cfg, seeds)
        if edge.value is None:
            continue
        policy = make_reference(name, cfg, **{edge.param: edge.value})
        out += _run_everywhere(name, train, policy, base, scenarios, seeds)
    return out


def model_cells(path: Path, scenarios: Sequence[str], seeds: list[int],
                storage: str | None = None, name: str | None = None) -> list[Cell]:
    """A saved trial's policy on every scenario, everything else of its trial kept; its cells
    are named ``name``, or the trial's own label (its algorithm and trial) by default."""
    from linkadapt.study.agents import load_trial_policy

    out = []
    train = scenario_of(load_trial_policy(path, None, storage)[1]) or "custom"
    for test in scenarios:
        policy, cfg, label = load_trial_policy(path, scenario_changes(test), storage)
        s = simulate(policy, cfg, seeds=seeds).summary
        out.append(Cell(name or label, train, test, s["energy_fraction"],
                        s["feasible_episode_fraction"], bool(s["feasible"])))
    return out


#: The classical rules every robustness matrix carries: fbl-la, and the best rules of the
#: learners' information without and with one bit of history.
ROBUSTNESS_REFS = REFERENCE_ROLES["classical"]


def robustness_matrix(references: Sequence[str] = ROBUSTNESS_REFS,
                      models: Sequence[str] | Mapping[str, str] = (),
                      formulation_name: str = "aligned",
                      scenarios: Sequence[str] | None = None, episodes: int = 200,
                      seed: int = 0, storage: str | None = None,
                      progress: Callable[[int, int, str], None] | None = None) -> list[Cell]:
    """Every (policy, train scenario) × test scenario cell, on ``episodes`` test episodes of
    study seed ``seed`` (the same slots for every policy within a scenario). ``models``: saved
    trials' paths, each named by its trial's label, or a mapping path -> the name its cells
    carry, so that learners of one algorithm (``sac``, ``sac-sbx-h10f``, ...) keep apart."""
    names_of = models if isinstance(models, Mapping) else {}
    names = list(scenarios or SCENARIOS)
    for name in names:  # every name checked before any work
        get_scenario(name)
    if episodes < 1:
        raise LinkadaptError("--episodes must be >= 1")
    base = formulation(formulation_name)
    seeds = episode_seeds(seed, episodes, TEST_STREAM)
    jobs = [("reference", r) for r in references] + [("model", m) for m in models]
    out: list[Cell] = []
    for i, (kind, what) in enumerate(jobs):
        if progress is not None:
            progress(i, len(jobs), f"{what} on {len(names)} scenarios")
        if kind == "reference":
            out += reference_cells(what, base, names, seeds)
        else:
            out += model_cells(Path(what), names, seeds, storage, names_of.get(what))
    return out


def matrix_markdown(cells: Sequence[Cell]) -> str:
    """One table per policy: rows are the training scenario, columns the test scenario; each
    cell energy / feasible-episode share, **infeasible** cells marked."""
    tests = list(dict.fromkeys(c.test for c in cells))
    out = []
    for policy in dict.fromkeys(c.policy for c in cells):
        mine = [c for c in cells if c.policy == policy]
        out += [f"### {policy}", "", "| trained on ↓ / run on → | " + " | ".join(tests) + " |",
                "|---|" + "---|" * len(tests)]
        for train in dict.fromkeys(c.train for c in mine):
            row = {c.test: c for c in mine if c.train == train}
            cells_txt = []
            for t in tests:
                c = row.get(t)
                if c is None:
                    cells_txt.append("–")
                    continue
                txt = f"{c.energy_fraction:.4f} / {c.feasible_episode_fraction:.3f}"
                cells_txt.append(txt if c.feasible else f"**{txt} infeasible**")
            out.append(f"| {train} | " + " | ".join(cells_txt) + " |")
        out.append("")
    return "\n".join(out)
