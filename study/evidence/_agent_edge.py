"""The feasibility edge of an ω1-conditioned agent, bisected in ω1 as the references' edges are
bisected in their parameters (``envs.feasibility_edge``).

A conditioned study evaluates its one agent at the study's sampled ω1 points (20 in the
scenario plan). Their least-energy feasible point is a coarse edge where the points are
sparse: with study seed 0 no point lies between ω1 = 0.036 and 0.331, and an agent whose edge
lies in that gap (the learners with memory: measured, docs/scenarios.md) was scored at 0.331,
up to 1.7× its energy at the edge. The agent's edge is found instead by bisection of ω1 between
its cheapest feasible point and the largest infeasible ω1 below it, on the same test slots,
so that learners and references are scored alike: each at its own least feasible parameter.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from linkadapt.envs import ScenarioConfig, simulate

#: ω1 resolution of the bisection (the sweep runs over [1e-3, 1 − 1e-3]).
W1_TOL = 0.005
W1_LOW = 1e-3

_KEYS = ("energy_fraction", "f1", "feasible_episode_fraction", "feasible")


def bisect_w1(policy_at: Callable[[float], Any], cfg: ScenarioConfig, seeds: Sequence[int],
              lo: float, hi: float, tol: float = W1_TOL) -> dict[str, Any] | None:
    """The cheapest feasible point found by bisecting ω1 in (lo, hi]: ``hi`` is feasible,
    ``lo`` not (or the bottom of the range). Returns {"w1", energy_fraction, f1,
    feasible_episode_fraction, feasible, "evaluations"}, or None when ``hi`` itself is not
    feasible on ``seeds`` (nothing to bisect from).

    ``policy_at(w1)`` is the agent's policy at ω1; each point is simulated on ``seeds`` with
    the scenario's ω1 set to it, as a trial of the study evaluates it.
    """
    def run(w1: float) -> dict[str, Any]:
        s = simulate(policy_at(w1), cfg.replace(w1=w1), seeds=list(seeds)).summary
        return {"w1": w1, **{k: s[k] for k in _KEYS}}

    best = run(hi)
    n = 1
    if not best["feasible"]:
        return None
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        r = run(mid)
        n += 1
        if r["feasible"]:
            hi = mid
            if r["energy_fraction"] < best["energy_fraction"]:
                best = r
        else:
            lo = mid
    return {**best, "evaluations": n}


def conditioned_edge(study: Any, rows: list[dict[str, Any]], cfg: ScenarioConfig,
                     seeds: Sequence[int]) -> dict[str, Any] | None:
    """The bisected edge of a conditioned study's agent (None: not conditioned, no feasible
    trial, or its agent is not on this machine).

    ``rows`` are the study's complete trials (``trial_row``); the bracket is the cheapest
    feasible trial's ω1 and the largest infeasible trial ω1 below it (else ``W1_LOW``).
    """
    from linkadapt.study.agents import find_shared_agent

    feasible = [r for r in rows if r["feasible"]]
    # the agent lies beside any of the trials: the first whose folder is on this machine
    placed = [r for r in rows if r.get("artifact_dir") and Path(str(r["artifact_dir"])).is_dir()]
    if not feasible or not rows[0].get("shared_agent_sha256") or not placed:
        return None
    cheapest = min(feasible, key=lambda r: r["energy_fraction"])
    hi = float(cheapest["w1"])
    below = [float(r["w1"]) for r in rows if not r["feasible"] and float(r["w1"]) < hi]
    lo = max(below, default=W1_LOW)
    agent = find_shared_agent(Path(str(placed[0]["artifact_dir"])).parent, study)
    if agent is None:
        return None
    return bisect_w1(agent.policy, cfg, seeds, lo, hi)
