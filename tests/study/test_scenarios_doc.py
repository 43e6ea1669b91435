"""docs/scenarios.md end to end: real conditioned SAC studies at a tiny budget, named as the
scenario plan names them, then ``linkadapt results --plan scenarios`` through the CLI."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from linkadapt.envs import episode_seeds, formulation, scenario_config
from linkadapt.study.evidence import scenarios_info
from linkadapt.study.evidence._plan import scenario_plan, scenario_study_name
from linkadapt.study.evidence._scenarios_doc import N_RESAMPLES, REFS
from linkadapt.study.run import StudyConfig, run_study


def test_scenario_plan_covers_the_suite_seeds_outermost() -> None:
    from linkadapt.envs import SCENARIOS

    p = scenario_plan("sqlite:///x.db", "r")
    names = [x.config.study_name for x in p]
    assert len(names) == len(set(names)) == 2 * 5 * len(SCENARIOS)
    # the first phase holds every seed of block and ar1-100 before any other scenario
    first = p[:20]
    assert {x.config.scenario.fading for x in first} == {"block", "ar1"}
    assert [x.config.agent_seed for x in first[::4]] == [0, 1, 2, 3, 4]
    for x in p:  # every seed of a scenario shares its test slots
        assert x.config.seed == 0 and x.config.agent == "conditioned"
        x.config.validate()


@pytest.fixture(scope="module")
def seeded(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """Two seeds of conditioned SAC on the paper's block fading, 3 ω1 points, 20 test slots."""
    root = tmp_path_factory.mktemp("scen")
    url = f"sqlite:///{root}/s.db"
    for i in range(2):
        (plan,) = [x for x in scenario_plan(url, str(root / "res"))
                   if x.config.study_name == scenario_study_name("sac", "block", i)]
        run_study(dataclasses.replace(plan.config, trials=3, shared_episodes=1,
                                      test_episodes=20))
    return url, root


def test_intervals_are_scipy_bootstrap_over_the_seeds(seeded: tuple[str, Path]) -> None:
    url, _ = seeded
    (res,) = scenarios_info(url, ("block",))
    (sac,) = res.learners
    assert [s.agent_seed for s in sac.seeds] == [0, 1]
    assert set(res.refs) <= set(REFS) and "genie" in res.refs
    # references are measured on the studies' own test slots
    fbl = res.refs.get("fbl-la")
    if fbl is not None:
        again = fbl.run(episode_seeds(0, 20))
        assert again["energy_fraction"] == fbl.summary["energy_fraction"]
    e = sac.edges
    if sac.iqm is None:  # a seed never feasible at this budget: no interval, said so
        assert not sac.all_feasible
        return
    ci = stats.bootstrap((e,), np.mean, n_resamples=N_RESAMPLES, method="percentile",
                         random_state=np.random.default_rng(0)).confidence_interval
    assert sac.mean.point == pytest.approx(e.mean())
    assert sac.mean.low == pytest.approx(ci.low, rel=0.05)
    assert sac.mean.high == pytest.approx(ci.high, rel=0.05)


def test_results_cli_writes_markdown_csv_and_figure(seeded: tuple[str, Path], cli_in) -> None:
    url, root = seeded
    out = root / "docs" / "scenarios.md"
    rc, so, se = cli_in(root, "results", "--plan", "scenarios", "--storage", url,
                        "--out", str(out), "--robustness-episodes", "5", timeout=900)
    assert rc == 0, se
    assert "1 of 6 scenarios trained" in so
    text = out.read_text()
    assert "## block:" in text and "| scenario | answer |" in text
    assert "ar1-100 | not trained yet" in text
    assert "Do not edit" in text and "95 % stratified bootstrap" in text
    assert (root / "docs" / "img" / "scenario-block.png").stat().st_size > 1000
    assert "](img/scenario-block.png)" in text
    robust = text[text.index("## Robustness"):]
    assert "### fbl-la" in robust and "### causal" in robust
    assert robust.count("| block |") >= 2  # a row trained on block for each reference
    assert "| trained on ↓ / run on → | block | ar1-100 |" in robust
    table = pd.read_csv(out.with_suffix(".csv"))
    sac = table[table["policy"] == "sac"]
    assert list(sac["agent_seed"]) == [0, 1] and set(table["scenario"]) == {"block"}
    assert {"genie"} <= set(table["policy"])


def test_a_study_off_the_plan_is_refused(tmp_path: Path, cli_in) -> None:
    url = f"sqlite:///{tmp_path}/s.db"
    cfg = StudyConfig(algo="sac", agent="conditioned", space="aligned", preset="quick",
                      trials=1, shared_episodes=1, test_episodes=5, storage=url,
                      results=str(tmp_path / "res"), progress=False,
                      scenario=scenario_config("block", formulation("paper")),
                      study=scenario_study_name("sac", "block", 0))
    run_study(cfg)
    rc, _, se = cli_in(tmp_path, "results", "--plan", "scenarios", "--storage", url,
                       "--out", str(tmp_path / "x.md"))
    assert rc == 2 and "not the plan's" in se and len(se.strip().splitlines()) == 1, se
    assert not (tmp_path / "x.md").exists()
