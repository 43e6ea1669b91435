"""The judging protocol: every parameter chosen on validation episodes, then one evaluation on
two disjoint test sets (docs/scenarios.md, "How a row is judged").

For each scenario and each policy — a reference, or one training seed of a learner:

1. **Select on validation.** A reference's sweep parameter (fbl-la's margin, olla's step,
   const's power, the price λ of causal, causal-h and causal-ctx) is bisected to its
   feasibility edge on ``VALIDATION`` episodes (a stream no training and no test uses), to
   ``REF_TOL_DB``. A conditioned agent's ω1 is bisected the same way, in its own ω1 scale,
   between the ends of the range it trained over (``W1_STEPS`` halvings). Nothing else is
   tuned afterwards.
2. **Evaluate once on test.** The chosen policy runs on each of ``TESTS``: the study seed 0
   test slots that every study of the evidence shares, and a second, disjoint set (seed 777).
   Per test episode its mean energy and availability are kept, so that intervals can cover the
   episodes as well as the seeds, paired on the same episodes for a learner and its bar.

A policy infeasible on a test set at its validation edge is reported as such (its feasible
share is in the row), never re-tuned. Each judged policy is one ``.npz`` file under the
judged root (``<scenario>/<label>.npz``), written once and skipped by a rerun, so the command
resumes and a clone reads the verdicts without retraining or re-simulating.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from linkadapt.envs import (
    SWEEP_PARAMS,
    VALIDATION_STREAM,
    ScenarioConfig,
    episode_seeds,
    feasibility_edge,
    formulation,
    make_reference,
    scenario_config,
    simulate,
)
from linkadapt.envs._context import FIT_EPISODES
from linkadapt.envs._information import config_information, reference_information

#: Version of this protocol, stored in every judged file: a file of another version is never
#: mixed into a table (it is judged again).
PROTOCOL = 2
#: (seed, episodes) of the validation episodes, on ``VALIDATION_STREAM``.
VALIDATION = (0, 500)
#: The test sets: name -> (study seed, episodes) on the test stream.
TESTS: dict[str, tuple[int, int]] = {"test": (0, 1000), "test-2": (777, 1000)}
#: Bisection tolerance of a reference's parameter on validation [dB].
REF_TOL_DB = 0.05
#: Halvings of a conditioned agent's ω1 range (in its own scale) on validation.
W1_STEPS = 7

#: The references judged on every scenario: label -> (policy, fixed parameters). The causal
#: family is fitted on ``FIT_EPISODES`` training episodes (doubling moves no edge by 2 %).
REFERENCES: dict[str, tuple[str, dict[str, Any]]] = {
    "genie": ("genie", {}),
    "const": ("const", {}),
    "fbl-la": ("fbl-la", {}),
    "olla": ("olla", {}),
    "causal": ("causal", {"episodes": FIT_EPISODES}),
    "causal-h": ("causal-h", {"episodes": FIT_EPISODES}),
    "causal-ctx-h10f": ("causal-ctx", {"setting": "h10f"}),
    "causal-ctx": ("causal-ctx", {"setting": "past"}),
}


@dataclass
class Judged:
    """One judged policy on one scenario: what it saw, what was chosen on validation, and
    its per-episode results on each test set."""

    scenario: str
    label: str  # the reference's label, or the learner's label
    kind: str  # "reference" or "learner"
    information: list[list[Any]]  # the information set's atoms (``envs._information``)
    param: str | None  # the parameter chosen on validation (None: parameterless)
    value: float | None  # its value (None: infeasible on validation at the top of its range)
    validation: dict[str, Any]
    tests: dict[str, dict[str, Any]] = field(default_factory=dict)  # test -> summary
    energy: dict[str, np.ndarray] = field(default_factory=dict)  # test -> (E,) per episode
    availability: dict[str, np.ndarray] = field(default_factory=dict)
    study: str | None = None
    agent_seed: int | None = None
    protocol: int = PROTOCOL

    @property
    def selected(self) -> bool:
        """A parameter was found feasible on validation (else nothing was tested)."""
        return self.param is None or self.value is not None

    def meta(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("scenario", "label", "kind", "information",
                                              "param", "value", "validation", "tests",
                                              "study", "agent_seed", "protocol")}


_SUMMARY = ("energy_fraction", "f1", "feasible_episode_fraction", "feasible",
            "mean_availability")


def _summary(res: Any) -> dict[str, Any]:
    return {k: res.summary[k] for k in _SUMMARY}


def validation_seeds() -> list[int]:
    seed, n = VALIDATION
    return episode_seeds(seed, n, VALIDATION_STREAM)


def test_seeds(name: str) -> list[int]:
    seed, n = TESTS[name]
    return episode_seeds(seed, n)


def _tested(j: Judged, make: Callable[[], Any], cfg: ScenarioConfig) -> Judged:
    for name in TESTS:
        res = simulate(make(), cfg, seeds=test_seeds(name))
        j.tests[name] = _summary(res)
        j.energy[name] = np.asarray(res.episodes["energy_fraction"], dtype=float)
        j.availability[name] = np.asarray(res.episodes["availability"], dtype=np.float32)
    return j


def judge_reference(scenario: str, label: str) -> Judged:
    """Reference ``label`` of ``REFERENCES`` on ``scenario``: its edge on validation, then
    each test set at that edge."""
    policy, fixed = REFERENCES[label]
    cfg = scenario_config(scenario, formulation("aligned"))
    info = sorted(list(a) for a in reference_information(policy, fixed))
    sweep = SWEEP_PARAMS.get(policy)
    if sweep is None:
        res = simulate(make_reference(policy, cfg, **fixed), cfg, seeds=validation_seeds())
        j = Judged(scenario, label, "reference", info, None, None, _summary(res))
        return _tested(j, lambda: make_reference(policy, cfg, **fixed), cfg)
    edge = feasibility_edge(policy, cfg, validation_seeds(), tol=REF_TOL_DB, params=fixed)
    val = {"evaluations": edge.evaluations,
           **(_summary(edge.result) if edge.result is not None else {})}
    j = Judged(scenario, label, "reference", info, sweep.name, edge.value, val)
    if edge.value is None:
        return j
    params = {**fixed, sweep.name: edge.value}
    return _tested(j, lambda: make_reference(policy, cfg, **params), cfg)


def _to_scale(w1: float, scale: str) -> float:
    return float(np.log(w1)) if scale == "log" else w1


def _from_scale(u: float, scale: str) -> float:
    return float(np.exp(u)) if scale == "log" else u


def select_w1(policy_at: Callable[[float], Any], cfg: ScenarioConfig, low: float, high: float,
              scale: str, seeds: Sequence[int], steps: int = W1_STEPS
              ) -> tuple[float | None, dict[str, Any]]:
    """The cheapest ω1 found feasible on ``seeds`` by bisecting [low, high] in ``scale``
    (feasibility rises with ω1, the outage term's weight); (None, ...) when even ``high``
    is infeasible. Returns (ω1, its validation summary with the evaluations count)."""
    def run(w1: float) -> dict[str, Any]:
        return _summary(simulate(policy_at(w1), cfg.replace(w1=w1), seeds=list(seeds)))

    top = run(high)
    if not top["feasible"]:
        return None, {"evaluations": 1, **top}
    lo, hi = _to_scale(low, scale), _to_scale(high, scale)
    best_w1, best = high, top
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        w1 = _from_scale(mid, scale)
        r = run(w1)
        if r["feasible"]:
            hi = mid
            if r["energy_fraction"] < best["energy_fraction"]:
                best_w1, best = w1, r
        else:
            lo = mid
    return best_w1, {"evaluations": steps + 1, **best}


def judge_agent(scenario: str, label: str, study: str, agent_seed: int, agent: Any,
                cfg: ScenarioConfig, recurrent: bool = False) -> Judged:
    """One training seed of a learner: its shared ω1-conditioned ``agent`` (``SharedAgent``)
    with its ω1 chosen on validation, then each test set at that ω1."""
    info = sorted(list(a) for a in config_information(cfg, recurrent))
    w1, val = select_w1(agent.policy, cfg, agent.low, agent.high, agent.scale,
                        validation_seeds())
    j = Judged(scenario, label, "learner", info, "w1", w1, val, study=study,
               agent_seed=agent_seed)
    if w1 is None:
        return j
    return _tested(j, lambda: agent.policy(w1), cfg.replace(w1=w1))


def judge_trials(scenario: str, label: str, study: str, agent_seed: int,
                 trials: Sequence[tuple[int, Any, ScenarioConfig]]) -> Judged:
    """One training seed of a per-trial learner (QL): each complete trial's own policy at its
    own ω1 (``trials``: number, policy, its scenario) on the validation episodes; the
    feasible one of least validation energy is chosen, then run on each test set. Choosing
    among the trials is the per-trial study's counterpart of bisecting a conditioned agent's
    ω1: both pick the policy on validation, never on test."""
    best: tuple[int, Any, ScenarioConfig, dict[str, Any]] | None = None
    tried: dict[str, Any] | None = None
    for number, policy, cfg in trials:
        val = _summary(simulate(policy, cfg, seeds=validation_seeds()))
        tried = tried or val
        if val["feasible"] and (best is None or val["energy_fraction"]
                                < best[3]["energy_fraction"]):
            best = (number, policy, cfg, val)
    if not trials:
        raise ValueError(f"study '{study}' has no complete trial to judge")
    info = sorted(list(a) for a in config_information(trials[0][2], False))
    if best is None:
        return Judged(scenario, label, "learner", info, "trial", None,
                      {"evaluations": len(trials), **(tried or {})}, study=study,
                      agent_seed=agent_seed)
    number, policy, cfg, val = best
    j = Judged(scenario, label, "learner", info, "trial", float(number),
               {"evaluations": len(trials), **val}, study=study, agent_seed=agent_seed)
    return _tested(j, lambda: policy, cfg)


# ---- the judged files ------------------------------------------------------------------------

def entry_path(root: Path, scenario: str, label: str, agent_seed: int | None = None) -> Path:
    name = label if agent_seed is None else f"{label}-s{agent_seed}"
    return Path(root) / scenario / f"{name}.npz"


def save(j: Judged, root: Path) -> Path:
    """Write ``j`` under ``root`` atomically (a temporary file renamed into place)."""
    path = entry_path(root, j.scenario, j.label, j.agent_seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {"meta": np.array(json.dumps(j.meta()))}
    for name in j.energy:
        arrays[f"energy:{name}"] = j.energy[name]
        arrays[f"availability:{name}"] = j.availability[name]
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)
    return path


def load(path: Path) -> Judged:
    with np.load(path) as z:
        meta = json.loads(str(z["meta"]))
        energy = {k.split(":", 1)[1]: z[k] for k in z.files if k.startswith("energy:")}
        avail = {k.split(":", 1)[1]: z[k] for k in z.files if k.startswith("availability:")}
    return Judged(**meta, energy=energy, availability=avail)


def load_all(root: Path) -> list[Judged]:
    """Every judged file under ``root`` of this protocol's version (others are left out)."""
    out = []
    for path in sorted(Path(root).glob("*/*.npz")):
        if path.name.endswith(".tmp.npz"):
            continue
        j = load(path)
        if j.protocol == PROTOCOL:
            out.append(j)
    return out


def is_judged(root: Path, scenario: str, label: str, agent_seed: int | None = None) -> bool:
    path = entry_path(root, scenario, label, agent_seed)
    if not path.is_file():
        return False
    try:
        return load(path).protocol == PROTOCOL
    except (OSError, ValueError, KeyError):
        return False
