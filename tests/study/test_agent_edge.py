"""The ω1 bisection of a conditioned agent's edge (study/evidence/_agent_edge.py), checked on
a real policy whose feasibility is monotone in its parameter: fbl-la with margin 20·ω1."""

from __future__ import annotations

import pytest

from linkadapt.envs import (
    episode_seeds,
    feasibility_edge,
    formulation,
    make_reference,
    simulate,
)
from linkadapt.study.evidence._agent_edge import bisect_w1

CFG = formulation("aligned").replace(episode_slots=100)


def _policy(w1: float):
    return make_reference("fbl-la", CFG, margin_db=20.0 * w1)


def test_bisection_finds_the_edge_fbl_la_finds_and_its_point_replays() -> None:
    seeds = episode_seeds(4, 40)
    ref = feasibility_edge("fbl-la", CFG, seeds, low=0.0, high=20.0, tol=0.02)
    assert ref.value is not None and 1.0 < ref.value < 19.0  # an edge inside the bracket
    got = bisect_w1(_policy, CFG, seeds, lo=0.0, hi=1.0, tol=0.001)
    assert got is not None and got["feasible"] and got["evaluations"] > 5
    assert abs(20.0 * got["w1"] - ref.value) <= 0.04  # the same edge, to both tolerances
    again = simulate(_policy(got["w1"]), CFG.replace(w1=got["w1"]), seeds=seeds).summary
    assert again["energy_fraction"] == got["energy_fraction"]
    assert got["energy_fraction"] <= simulate(_policy(1.0), CFG, seeds=seeds).summary[
        "energy_fraction"]  # never dearer than the feasible end it started from
    # nothing to bisect from when the upper end is infeasible
    assert bisect_w1(_policy, CFG, seeds, lo=0.0, hi=0.5 * ref.value / 20.0) is None


# slow: make test reaches the same code through docs/scenarios.md's CLI test (real agents)
@pytest.mark.slow
def test_judge_reports_a_conditioned_agents_bisected_edge_that_evaluate_replays(
        run_cli, tmp_path) -> None:
    import json

    db = f"sqlite:///{tmp_path / 'j.db'}"
    rc, _, err = run_cli("run", "--algo", "sac", "--agent", "conditioned", "--formulation",
                         "aligned", "--space", "aligned", "--preset", "aligned", "--trials", "4",
                         "--shared-episodes", "2", "--test-episodes", "20", "--storage", db,
                         "--results", "res", "--study", "c", "--no-progress", timeout=600)
    assert rc == 0, err
    rc, out, err = run_cli("judge", "--storage", db, "--no-holdout", "--json", timeout=600)
    assert rc == 0, err
    (j,) = json.loads(out)
    edge, best = j["agent_edge"], j["best"]
    assert best["feasible"] and edge is not None and edge["feasible"]
    assert edge["w1"] < best["w1"] and edge["energy_fraction"] <= best["energy_fraction"]
    rc, out, err = run_cli("evaluate", "--model", "res/c/shared-agent", "--set",
                           f"w1={edge['w1']!r}", "--episodes", "20", "--storage", db, "--json",
                           timeout=300)
    assert rc == 0, err
    s = json.loads(out)
    s = s.get("summary", s)
    assert s["energy_fraction"] == edge["energy_fraction"]  # the same point, replayed
    assert s["feasible_episode_fraction"] == edge["feasible_episode_fraction"]
    rc, out, _ = run_cli("judge", "--storage", db, "--no-holdout", timeout=600)
    assert "Its agent's own edge, ω1 bisected to 0.005" in out
