"""The robustness matrix against a brute-force recomputation of every cell."""

from __future__ import annotations

from linkadapt.envs import (
    episode_seeds,
    feasibility_edge,
    formulation,
    make_reference,
    scenario_config,
    simulate,
)
from linkadapt.study.evidence import matrix_markdown, robustness_matrix

SCENARIOS = ("block", "ar1-500")


def test_every_cell_is_the_policy_of_its_training_edge_run_on_the_test_slots() -> None:
    cells = robustness_matrix(("fbl-la", "causal"), scenarios=SCENARIOS, episodes=12, seed=3)
    base, seeds = formulation("aligned"), episode_seeds(3, 12)
    assert len(cells) == 2 * len(SCENARIOS) ** 2
    for c in cells:
        train = scenario_config(c.train, base)
        edge = feasibility_edge(c.policy, train, seeds)
        policy = make_reference(c.policy, train, **{edge.param: edge.value})
        s = simulate(policy, scenario_config(c.test, base), seeds=seeds).summary
        assert (c.energy_fraction, c.feasible_episode_fraction, c.feasible) == (
            s["energy_fraction"], s["feasible_episode_fraction"], bool(s["feasible"]))
        if c.train == c.test:  # on its own slots a reference sits at its edge: feasible
            assert c.feasible and c.energy_fraction == edge.result.summary["energy_fraction"]
    text = matrix_markdown(cells)
    assert "### fbl-la" in text and "### causal" in text
    assert text.count("infeasible") == sum(not c.feasible for c in cells)


def test_cli_refuses_an_unknown_scenario_in_one_line(run_cli) -> None:
    rc, _, err = run_cli("robustness", "--scenario", "blok", timeout=120)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "unknown scenario 'blok'" in err and "did you mean 'block'" in err
