"""docs/scenarios.md end to end: real conditioned SAC studies at a tiny budget, named as the
scenario plan names them, then ``linkadapt results --plan scenarios`` through the CLI."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from linkadapt.envs import formulation, scenario_config
from linkadapt.study.evidence._plan import scenario_study_name, studies_of
from linkadapt.study.evidence._scenarios_info import N_RESAMPLES
from linkadapt.study.run import StudyConfig, run_study


def test_scenario_plan_covers_the_suite_seeds_outermost() -> None:
    from linkadapt.envs import SCENARIOS

    p = studies_of("scenarios", "sqlite:///x.db", "r")
    names = [x.config.study_name for x in p]
    # SAC and DDPG: 5 seeds on block and ar1-100; TD3, PPO, A2C, QL: 3 seeds there; DDPG 5
    # seeds on the other four (SAC trains there as sac-sbx-100k, in the slots plan)
    assert len(names) == len(set(names)) == 2 * 5 * 2 + 4 * 3 * 2 + 5 * (len(SCENARIOS) - 2)
    assert {x.config.algo for x in p[44:]} == {"ddpg"}
    # the first phase holds every seed of block and ar1-100 before any other scenario
    first = p[:20]
    assert {x.config.scenario.fading for x in first} == {"block", "ar1"}
    assert {x.config.algo for x in first} == {"sac", "ddpg"}
    assert [x.config.agent_seed for x in first[::4]] == [0, 1, 2, 3, 4]
    second = p[20:44]
    assert {x.config.algo for x in second} == {"td3", "ppo", "a2c", "ql"}
    for x in p:  # every seed of a scenario shares its test slots
        assert x.config.seed == 0
        assert x.config.agent == ("per-trial" if x.config.algo == "ql" else "conditioned")
        # QL per trial at 100,000 slots (issue 19's budget); the others at the preset's
        slots = x.config.resolved_preset().train_episodes * x.config.scenario.episode_slots
        assert slots == (100_000 if x.config.algo == "ql" else 50_000)
        x.config.validate()


def test_backend_and_history_plans_twin_the_scenario_plan() -> None:
    from linkadapt.study.evidence._plan import (
        seed_plans,
    )

    base = {x.config.study_name: x.config
            for x in studies_of("scenarios", "sqlite:///x.db", "r")}
    twins = studies_of("backends", "sqlite:///x.db", "r")
    assert len(twins) == 2 * 2 * 5
    for x in twins:  # the SBX twin differs from its phase-1 study in the backend alone
        c = x.config
        orig = base[c.study_name.replace("-sbx", "")]
        assert c.backend == "sbx" and orig.backend == "sb3"
        assert dataclasses.replace(c, backend="sb3", study=orig.study) == orig
        assert x.label == f"{c.algo}-sbx/{c.study_name.split('-cond-')[1].rsplit('-s', 1)[0]}"
    hist = studies_of("history", "sqlite:///x.db", "r")
    assert {x.label.split("/")[0] for x in hist} == {"sac-h11", "ppo-lstm", "sac-sbx-h10f",
                                                      "sac-sbx-flag", "sac-sbx-log-h10f",
                                                      "sac-sbx-ctx"}
    assert {x.label.split("/")[1] for x in hist[:50]} == {"block", "ar1-500"}
    ctx = hist[70:90]  # causal-ctx's information on the four block-fading scenarios
    assert {x.label for x in ctx} == {f"sac-sbx-ctx/{s}" for s in
                                      ("block", "block-5", "half-busy", "strong-inr")}
    assert [x.config.agent_seed for x in ctx[::4]] == [0, 1, 2, 3, 4]
    assert all(x.config.scenario.obs_change_periods == 3 and x.config.scenario.obs_level
               and x.config.shared_episodes == 200 for x in ctx)
    lstm = hist[90:]  # RecurrentPPO on the three block-fading scenarios beyond block
    assert {x.label for x in lstm} == {f"ppo-lstm/{s}" for s in
                                       ("block-5", "half-busy", "strong-inr")}
    assert len(lstm) == 3 * 5
    suite = hist[50:70]  # the log-ω1 learner on the suite's other four, seeds outermost
    assert {x.label.split("/")[0] for x in suite} == {"sac-sbx-log-h10f"}
    assert [x.label.split("/")[1] for x in suite[:4]] == ["ar1-100", "block-5", "half-busy",
                                                          "strong-inr"]
    assert len(suite) == 4 * 5 and [x.config.agent_seed for x in suite[::4]] == [0, 1, 2, 3, 4]
    for x in hist:
        c = x.config
        flag = x.label.startswith(("sac-sbx-h10f", "sac-sbx-flag", "sac-sbx-log-h10f",
                                   "sac-sbx-ctx"))
        k = (10 if "h10f" in x.label or "ctx" in x.label else 0 if flag
             else 11 if c.algo == "sac" else 0)
        assert c.scenario.obs_history == k
        assert c.scenario.obs_change_flag == flag and c.backend == ("sbx" if flag else "sb3")
        assert c.agent == "conditioned" and c.seed == 0 and c.trials == 20
        assert c.w1_scale == ("log" if x.label.startswith(("sac-sbx-log-h10f/", "sac-sbx-ctx/"))
                              else "linear")
        c.validate()
    sac_sbx = {x.config.study_name: x.config for x in twins}
    slots = studies_of("slots", "sqlite:///x.db", "r")
    assert len(slots) == 6 * 5 + 2 * 2 * 5
    more = slots[30:]  # a quarter of the slots, at one and at two updates a slot
    for x in more:
        c, label = x.config, x.label.split("/")[0]
        twin = sac_sbx[c.study_name.replace(label, "sac-sbx")]
        assert c.shared_train_episodes == 100 and c.scenario == twin.scenario
        assert c.hyperparams == (("gradient_steps=2",) if label.endswith("-utd2") else ())
        assert dataclasses.replace(c, shared_episodes=None, hyperparams=(),
                                   study=twin.study) == twin
    assert {x.label.split("/")[0] for x in more} == {"sac-sbx-50k", "sac-sbx-50k-utd2"}
    for x in slots:  # a hyperparameter the learner lacks would fail here, not after training
        x.config.validate()
    slots = slots[:30]
    later = {x.config.scenario for x in slots[10:]}  # SAC's phase 3, after the budget check
    assert later == {c.scenario for c in base.values() if c.algo == "ddpg"} - {
        x.config.scenario for x in twins}
    assert [x.config.agent_seed for x in slots[10::4]] == [0, 1, 2, 3, 4]
    for x in slots[:10]:  # sac-sbx on half its slots: the budget differs, nothing else
        c = x.config
        twin = sac_sbx[c.study_name.replace("-100k", "")]
        assert c.shared_train_episodes == 200 and twin.shared_train_episodes == 400
        assert dataclasses.replace(c, shared_episodes=None, study=twin.study) == twin
    names = [x.config.study_name for x in seed_plans("sqlite:///x.db", "r")]
    assert len(names) == len(set(names))  # one plan of distinct studies for the doc


@pytest.fixture(scope="module")
def seeded(sac_block_seeds: tuple[str, Path]) -> tuple[str, Path]:
    """Two seeds of conditioned SAC on the paper's block fading, 20 ω1 points, 20 test
    episodes (built once for this module and test_rejudge: conftest's ``sac_block_seeds``)."""
    return sac_block_seeds


def _scores(edges: list[float | None]) -> list:
    from linkadapt.study.evidence._scenarios_info import SeedScore

    return [SeedScore(f"s{i}", i, 20, 0 if e is None else 5,
                      {"number": 0, "feasible": e is not None,
                       "energy_fraction": 0.5 if e is None else e, "f1": 1e-3,
                       "feasible_episode_fraction": 0.95 if e is not None else 0.5,
                       "obs_dependence_db": 5.0})
            for i, e in enumerate(edges)]


def _refs(**energies: float) -> dict:
    from linkadapt.study.evidence._judge import RefRow

    cfg = scenario_config("block", formulation("aligned"))
    return {k.replace("_", "-"): RefRow(k, k, cfg, {}, {"energy_fraction": v, "f1": 1e-3})
            for k, v in energies.items()}


def test_intervals_are_scipy_bootstrap_over_fixed_seed_scores() -> None:
    from linkadapt.study.evidence._scenarios_info import _learner

    e = [0.031, 0.036, 0.029, 0.040, 0.033]
    lr = _learner("sac", _scores(e), _refs(fbl_la=0.072, causal=0.0313, const=0.24))
    # analysis._seedstats resamples each task's seeds in sorted order (its module docstring)
    ci = stats.bootstrap((np.sort(e),), np.mean, n_resamples=N_RESAMPLES, method="percentile",
                         random_state=np.random.default_rng(0)).confidence_interval
    assert lr.mean.point == pytest.approx(np.mean(e))
    assert (lr.mean.low, lr.mean.high) == pytest.approx((ci.low, ci.high), rel=1e-12)
    assert lr.iqm.point == pytest.approx(stats.trim_mean(e, 0.25))
    assert lr.verdicts == {"fbl-la": "better", "causal": "tie"}  # causal lies inside
    assert lr.poi["fbl-la"].point == 1.0 and not lr.preliminary


def test_the_history_bar_gets_its_own_verdict_and_column() -> None:
    from linkadapt.study.evidence._scenarios_doc import scenario_section
    from linkadapt.study.evidence._scenarios_info import ScenarioResult, _learner

    refs = _refs(fbl_la=0.072, causal=0.0313, causal_h=0.0233, const=0.24)
    lr = _learner("sac", _scores([0.031, 0.036, 0.029, 0.040, 0.033]), refs)
    assert lr.verdicts["causal-h"] == "worse" and lr.poi["causal-h"].point == 0.0
    lines = scenario_section(ScenarioResult("block", "", 1000, 500, refs, [lr]))
    head = next(x for x in lines if x.startswith("| policy |"))
    row = next(x for x in lines if x.startswith("| sac |"))
    cols = [c.strip() for c in head.strip("|").split("|")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert len(cells) == len(cols)  # every row as wide as the header
    assert cells[cols.index("P(better than causal-h)")] == "0.00 [0.00, 0.00]"
    assert "loses to causal-h" in cells[cols.index("verdict")]
    for name in ("genie", "fbl-la", "causal", "causal-h", "const"):
        ref = next(x for x in lines if x.startswith(f"| {name}"))
        assert ref.count("|") == head.count("|"), name


def test_fewer_seeds_than_planned_give_no_verdict_and_a_failed_seed_counts() -> None:
    from linkadapt.study.evidence._scenarios_info import ScenarioResult, _learner

    refs = _refs(fbl_la=0.072, causal=0.0313, const=0.24)
    two = _learner("sac", _scores([0.020, 0.021]), refs)  # both far below both bars
    assert two.preliminary and two.verdicts["causal"] == "better"
    res = ScenarioResult("block", "", 1000, 500, refs, [two])
    assert res.winners == []  # withheld: 2 of 5 seeds
    five = _learner("sac", _scores([0.020, 0.021, 0.019, 0.022, 0.020]), refs)
    assert ScenarioResult("block", "", 1000, 500, refs, [five]).winners == ["sac"]
    failed = _learner("sac", _scores([0.020, 0.021, None, 0.022, 0.020]), refs)
    assert failed.iqm is None and not failed.all_feasible  # no flattering interval


def test_a_scenario_is_answered_by_its_settled_learners_and_names_the_rest() -> None:
    from linkadapt.study.evidence._scenarios_doc import answer
    from linkadapt.study.evidence._scenarios_info import ScenarioResult, _learner

    refs = _refs(fbl_la=0.072, causal=0.0313, const=0.24)
    ties = _learner("sac", _scores([0.030, 0.033, 0.029, 0.034, 0.031]), refs)  # around causal
    worse = _learner("td3", _scores([0.040, 0.041, 0.042, 0.043, 0.044]), refs)
    landing = _learner("ddpg", _scores([0.020, 0.021]), refs)
    assert answer(ScenarioResult("block", "", 1000, 500, refs, [])) == "not trained yet"
    only = ScenarioResult("block", "", 1000, 500, refs, [landing])
    assert answer(only) == "not answered yet (preliminary: ddpg 2/5)"
    both = ScenarioResult("block", "", 1000, 500, refs, [worse, ties, landing])
    text = answer(both)
    # the best settled learner, never the better-looking preliminary one
    assert text.startswith("no, so far (best of 2 settled learners: sac, edge energy IQM ")
    assert f"{ties.iqm.point / 0.072:.2f}× fbl-la" in text and "beats fbl-la; ties causal" in text
    assert text.endswith("; still landing: ddpg 2/5")
    assert answer(ScenarioResult("block", "", 1000, 500, refs, [worse, ties])).startswith(
        "no (best of 2")
    wins = _learner("ddpg", _scores([0.020, 0.021, 0.019, 0.022, 0.020]), refs)
    assert answer(ScenarioResult("block", "", 1000, 500, refs, [ties, wins])).startswith(
        "yes: ddpg (best of 2 settled learners: ddpg")
    # a planned learner none of whose seeds has landed still keeps the answer open
    ahead = ScenarioResult("block", "", 1000, 500, refs, [worse, ties], unstarted={"ppo": 3})
    assert answer(ahead).startswith("no, so far (") and answer(ahead).endswith(
        "; still landing: ppo 0/3")
    # every seed landed, one never feasible: a settled "no", not an eternal "not yet"
    lost = _learner("sac", _scores([0.030, None, 0.029, 0.034, 0.031]), refs)
    assert answer(ScenarioResult("block", "", 1000, 500, refs, [lost])) == (
        "no (no settled learner has every seed feasible: sac)")
    assert answer(ScenarioResult("block", "", 1000, 500, refs, [lost, landing])) == (
        "no, so far (no settled learner has every seed feasible: sac); still landing: ddpg 2/5")
    from linkadapt.study.evidence._scenarios_doc import scenario_section

    text = "\n".join(scenario_section(ScenarioResult("block", "", 1000, 500, refs, [lost])))
    assert "Not answered yet" not in text and "Answer: no (no settled learner" in text


def test_the_scenario_figure_of_real_seeds_is_legible(seeded: tuple[str, Path]) -> None:
    """The figure ``write_scenarios`` draws, from real seed studies: nothing overlaps, no
    legend covers data, the front panel shows one seed per learner family."""
    from linkadapt.analysis._legibility import legibility_faults
    from linkadapt.analysis._seed_fronts import plot_seed_fronts
    from linkadapt.study.evidence._plan import seed_plans
    from linkadapt.study.evidence._scenarios_info import scenarios_info
    from linkadapt.study.evidence._scenarios_write import figure_inputs

    url, _ = seeded
    (r,) = scenarios_info(url, ("block",))
    family = {p.label.split("/")[0]: p.config.algo for p in seed_plans(url, "results")}
    points, refs, edges = figure_inputs(r, family)
    assert set(edges["family"]) == {"sac"}
    fig = plot_seed_fronts(points, refs, "block", edges)
    assert [str(f) for f in legibility_faults(fig)] == []
    assert len(fig.axes[0].get_lines()) <= 1  # sac's best seed, if one was feasible


def test_results_cli_writes_markdown_csv_and_figure(seeded: tuple[str, Path], cli_in) -> None:
    url, root = seeded
    out = root / "docs" / "scenarios.md"
    rc, so, se = cli_in(root, "results", "--plan", "scenarios", "--storage", url,
                        "--out", str(out), timeout=900)
    assert rc == 0, se
    assert "1 of 6 scenarios trained" in so
    # progress on stderr, one line a scenario, with an ETA once a step has been timed
    steps = [ln for ln in se.splitlines() if ln.startswith("[")]
    assert [ln.split(",")[0] for ln in steps] == [f"[{i}/6" for i in range(1, 7)], se
    assert "scenario block: references and seeds" in steps[0] and "ETA" in steps[1]
    text = out.read_text()
    assert "## block:" in text and "| scenario | answer |" in text
    assert "ar1-100 | not trained yet" in text
    assert "Do not edit" in text and "95 % stratified bootstrap" in text
    assert (root / "docs" / "img" / "scenario-block.png").stat().st_size > 1000
    assert "](img/scenario-block.png)" in text
    if "| const (power_db" in text:  # the HV box is const's edge: there whenever it is
        assert "Hypervolume of each seed's feasible front in the box bounded by const" in text
    assert "## Robustness" not in text  # asked for with --robustness-episodes only
    cost = text[text.index("## The plan's cost"):]
    assert "| sac | 2 | 10 |" in cost and "| td3 | 0 | 6 | – | not measured yet |" in cost
    table = pd.read_csv(out.with_suffix(".csv"))
    sac = table[table["policy"] == "sac"]
    assert list(sac["agent_seed"]) == [0, 1] and set(table["scenario"]) == {"block"}
    assert {"genie"} <= set(table["policy"])


# The matrix itself is tested in test_robustness; this only repeats it through the doc, at the
# cost of 3 references' edges on all 6 scenarios (the make-test suite's slowest call).
@pytest.mark.slow
def test_results_cli_carries_the_robustness_matrix(seeded: tuple[str, Path], cli_in) -> None:
    url, root = seeded
    out = root / "docs-r" / "scenarios.md"
    rc, _, se = cli_in(root, "results", "--plan", "scenarios", "--storage", url,
                       "--out", str(out), "--robustness-episodes", "5", timeout=900)
    assert rc == 0, se
    robust = out.read_text()[out.read_text().index("## Robustness"):]
    assert "### fbl-la" in robust and "### causal" in robust
    assert robust.count("| block |") >= 2  # a row trained on block for each reference
    assert "| trained on ↓ / run on → | block | ar1-100 |" in robust
    assert "### sac (best seed of each training scenario)" in robust


def test_learners_of_one_algorithm_keep_their_own_robustness_rows(seeded) -> None:
    """Two SAC learners trained on one scenario (``sac`` and, say, ``sac-sbx-h10f``): each
    keeps its own table and row, named by the doc, rather than one overwriting the other."""
    from linkadapt.study.evidence._robustness import robustness_matrix
    from linkadapt.study.evidence._scenarios_info import judged_models, scenario_result

    url, root = seeded
    r = scenario_result(url, "block", str(root / "res"))
    (sac,) = judged_models([r]).values()
    assert sac == "sac (best seed of each training scenario)"
    dirs = [str(x.judged["artifact_dir"]) for x in r.learners[0].seeds]
    assert len(set(dirs)) == 2
    names = dict(zip(dirs, ("sac", "sac-twin"), strict=True))
    cells = robustness_matrix((), models=names, scenarios=("block", "ar1-100"), episodes=2,
                              storage=url)
    assert [(c.policy, c.train, c.test) for c in cells] == [
        ("sac", "block", "block"), ("sac", "block", "ar1-100"),
        ("sac-twin", "block", "block"), ("sac-twin", "block", "ar1-100")]
    unnamed = robustness_matrix((), models=dirs[:1], scenarios=("block",), episodes=2,
                                storage=url)
    assert unnamed[0].policy.startswith("sac")  # the trial's own label by default
    assert (unnamed[0].energy_fraction, unnamed[0].feasible) == (
        cells[0].energy_fraction, cells[0].feasible)


def test_robustness_section_names_every_policy_and_marks_infeasible_cells() -> None:
    from linkadapt.study.evidence._robustness import Cell
    from linkadapt.study.evidence._scenarios_doc import robustness_section

    assert robustness_section([], 5) == []
    cells = [Cell("fbl-la", "block", t, e, f, f >= 0.9)
             for t, e, f in (("block", 0.07, 0.91), ("ar1-100", 0.05, 0.62))]
    text = "\n".join(robustness_section(cells, 5))
    assert text.startswith("## Robustness: chosen on one scenario, run unchanged on every other")
    assert "first 5 test episodes" in text and "### fbl-la" in text
    assert "| trained on ↓ / run on → | block | ar1-100 |" in text
    assert "| block | 0.0700 / 0.910 | **0.0500 / 0.620 infeasible** |" in text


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
    errors = [ln for ln in se.strip().splitlines() if not ln.startswith("[")]  # not progress
    assert rc == 2 and "not the plan's" in se and len(errors) == 1, se
    assert "Traceback" not in se
    assert not (tmp_path / "x.md").exists()


def test_budget_plan_is_per_trial_at_200k_slots_on_the_formulation_points() -> None:
    from linkadapt.study.evidence._plan import studies_of

    p = studies_of("budget", "sqlite:///x.db", "r")
    assert [(x.config.algo, x.config.w1) for x in p] == [
        (a, w) for a in ("a2c", "ppo") for w in (0.35, 0.45, 0.6)]
    for x in p:
        c = x.config
        assert c.agent == "per-trial" and c.trials == 1 and c.seed == 0
        assert c.resolved_preset().train_episodes * c.scenario.episode_slots == 200_000
        assert c.study_name == f"{c.algo}-aligned-w1={c.w1:g}-200k"
        c.validate()


def test_evidence_only_selects_and_list_reads_progress_without_training(
        seeded: tuple[str, Path], cli_in, tmp_path: Path) -> None:
    from linkadapt.study.evidence._plan import select, studies_of

    hist = studies_of("history", "sqlite:///x.db", "r")
    picked = select(hist, ("sac-sbx-h10f-*", "*/ar1-500"))
    assert {p.label for p in picked} == {"sac-sbx-h10f/block", "sac-sbx-h10f/ar1-500",
                                         "sac-h11/ar1-500", "ppo-lstm/ar1-500",
                                         "sac-sbx-flag/ar1-500", "sac-sbx-log-h10f/ar1-500"}
    assert len(picked) == 6 * 5  # 6 labels, 5 seeds each
    # the seeded storage holds the plan's sac block seeds 0 and 1: --list counts them, and
    # --part splits the selection as the run would
    url, root = seeded
    import optuna

    def held() -> list[tuple[str, int]]:
        return sorted((x.study_name, x.n_trials)
                      for x in optuna.get_all_study_summaries(url, include_best_trial=False))

    before = held()
    rc, so, se = cli_in(root, "evidence", "--plan", "scenarios", "--list", "--storage", url,
                        "--only", "sac-cond-block-s*")
    assert rc == 0, se
    lines = so.strip().splitlines()
    assert [ln.split()[0] for ln in lines[:-1]] == [f"sac-cond-block-s{i}" for i in range(5)]
    assert "20/20 complete" in lines[0] and lines[0].endswith("[done]")
    assert lines[2].endswith("[to run]") and lines[-1] == "2 of 5 studies done"
    rc, so, _ = cli_in(root, "evidence", "--plan", "scenarios", "--list", "--storage", url,
                       "--only", "sac-cond-block-s*", "--part", "2/2")
    assert [ln.split()[0] for ln in so.strip().splitlines()[:-1]] == [
        "sac-cond-block-s1", "sac-cond-block-s3"]
    assert held() == before  # nothing trained, no trial added
    # a study of a planned name but another setup is not counted as the plan's
    db = f"sqlite:///{tmp_path / 'ev.db'}"
    name = "sac-sbx-h10f-cond-block-s0"
    rc, _, se = cli_in(tmp_path, "run", "--algo", "const", "--trials", "2", "--test-episodes",
                       "4", "--study", name, "--storage", db, "--no-progress")
    assert rc == 0, se
    rc, so, se = cli_in(tmp_path, "evidence", "--plan", "history", "--list", "--storage", db,
                        "--only", "sac-sbx-h10f/block")
    assert rc == 0, se
    assert "2/20 complete" in so and "[not the plan's setup: rename it]" in so
    assert so.strip().splitlines()[-1] == "0 of 5 studies done"
    # a missing SQLite file lists nothing done and is not created
    rc, so, se = cli_in(tmp_path, "evidence", "--plan", "history", "--list", "--storage",
                        f"sqlite:///{tmp_path / 'none.db'}?timeout=5")
    assert rc == 0 and so.strip().splitlines()[-1] == f"0 of {len(hist)} studies done", se
    assert not (tmp_path / "none.db").exists()
    # a pattern matching nothing: one line naming it, exit 2
    rc, so, se = cli_in(tmp_path, "evidence", "--plan", "history", "--only", "sac-hist*",
                        "--storage", db)
    assert rc == 2 and "--only 'sac-hist*' matches no study" in se, se
    assert len(se.strip().splitlines()) == 1


def test_backend_check_places_the_sbx_iqm_against_the_torch_interval() -> None:
    from linkadapt.analysis import seed_interval
    from linkadapt.study.evidence._scenarios_doc import backend_checks
    from linkadapt.study.evidence._scenarios_info import LearnerResult, ScenarioResult

    def learner(algo: str, edges: list[float]) -> LearnerResult:
        scores = _scores(edges)
        iv = seed_interval({"block": np.array(edges)}, "iqm", rng=0, n_resamples=200)
        return LearnerResult(algo, scores, iqm=iv)

    torch = learner("sac", [0.030, 0.034, 0.036, 0.040, 0.033])
    lo, hi = torch.iqm.low, torch.iqm.high
    cases = {"inside": [0.034] * 5, "below": [lo * 0.5] * 5, "above": [hi * 2] * 5}
    for where, edges in cases.items():
        r = ScenarioResult("block", "", 20, 500, {}, [torch, learner("sac-sbx", edges)])
        (line,) = backend_checks(r)
        assert f"lies {where} sac's 95 % interval [{lo:.4f}, {hi:.4f}] (5 seeds)" in line
        assert "preliminary" not in line
    # a learner without its twin, or a twin of one seed, gets no line
    one = learner("ddpg-sbx", [0.03, 0.031])
    assert backend_checks(ScenarioResult("block", "", 20, 500, {}, [one])) == []
    short = learner("sac-sbx", [0.03, 0.031])
    (line,) = backend_checks(ScenarioResult("block", "", 20, 500, {}, [torch, short]))
    assert line.endswith("(preliminary: not every planned seed has landed).")
    # fewer training slots are checked against the same learner on all of them
    full = learner("sac-sbx", [0.030, 0.034, 0.036, 0.040, 0.033])
    half = learner("sac-sbx-100k", [hi * 2] * 5)
    (line,) = backend_checks(ScenarioResult("block", "", 20, 500, {}, [torch, full, half])
                             )[1:]
    assert line.startswith("Budget check: sac-sbx-100k IQM") and "lies above sac-sbx's" in line
    assert ": 100,000 slots learn worse here." in line


def test_plan_cost_projects_each_learner_on_its_cheapest_measured_twin() -> None:
    """sac's studies left are projected at sac-sbx-100k's cost (a twin of its twin), ddpg's at
    ddpg-sbx's, and a learner with no twin measured keeps its own."""
    import dataclasses

    from linkadapt.study.evidence._plan import seed_plans, studies_of
    from linkadapt.study.evidence._scenarios_doc import plan_section
    from linkadapt.study.evidence._scenarios_info import LearnerResult, ScenarioResult

    hours = {"sac": 0.7, "ddpg": 0.6, "sac-sbx": 0.3, "sac-sbx-100k": 0.15, "ddpg-sbx": 0.2}
    learners = []
    for algo, h in hours.items():
        (seed,) = _scores([0.03])
        name = f"{algo}-cond-block-s0" if algo != "ql" else ""
        learners.append(LearnerResult(algo, [dataclasses.replace(seed, study=name,
                                                                 cpu_seconds=h * 3600)]))
    text = "\n".join(plan_section([ScenarioResult("block", "", 20, 500, {}, learners)],
                                  "sqlite:///x.db"))
    plan = seed_plans("sqlite:///x.db", "r")
    left = {a: sum(p.label.startswith(f"{a}/") for p in plan) - 1 for a in hours}
    sac = [p for p in studies_of("scenarios", "x", "r") if p.config.algo == "sac"]
    assert left["sac"] == len(sac) - 1
    row = {ln.split("|")[1].strip(): [c.strip() for c in ln.strip("|").split("|")]
           for ln in text.splitlines() if ln.startswith("| ")}
    assert row["sac"][4:] == [f"{0.7 * left['sac']:.1f}", "sac-sbx-100k (0.15)",
                              f"{0.15 * left['sac']:.1f}"]
    assert row["ddpg"][5:] == ["ddpg-sbx (0.20)", f"{0.2 * left['ddpg']:.1f}"]
    assert row["sac-sbx"][5:] == ["sac-sbx-100k (0.15)", f"{0.15 * left['sac-sbx']:.1f}"]
    assert row["sac-sbx-100k"][5] == "–" and row["td3"][4:] == ["not measured yet", "–",
                                                                "not measured yet"]
    before = sum(h * left[a] for a, h in hours.items())
    after = (0.15 * (left["sac"] + left["sac-sbx"] + left["sac-sbx-100k"])
             + 0.2 * (left["ddpg"] + left["ddpg-sbx"]))
    rest = ("(td3, ppo, a2c, ql, sac-h11, ppo-lstm, sac-sbx-h10f, sac-sbx-flag, "
            "sac-sbx-log-h10f, sac-sbx-ctx, sac-sbx-50k, sac-sbx-50k-utd2, td3-sbx: "
            "not measured yet, not counted)")
    assert f"measured {rest}: {before:.1f} core-hours, about {before / 2:.1f} h on 2 cores, " \
           f"as planned. With each learner on its cheapest measured twin {rest}: " \
           f"{after:.1f} core-hours, about {after / 2:.1f} h on 2 cores." in text
    # a learner measured only through its twin is projected on it, and named where it is
    # left out; a twin dearer than its learner is no saving
    only_twin = [lr for lr in learners if lr.algo in ("sac-sbx", "ddpg", "ddpg-sbx")]
    only_twin = [dataclasses.replace(lr, seeds=[dataclasses.replace(
        lr.seeds[0], cpu_seconds=3600 * {"sac-sbx": 0.3, "ddpg": 0.2, "ddpg-sbx": 0.6}[lr.algo])])
        for lr in only_twin]
    text = "\n".join(plan_section([ScenarioResult("block", "", 20, 500, {}, only_twin)],
                                  "sqlite:///x.db"))
    row = {ln.split("|")[1].strip(): [c.strip() for c in ln.strip("|").split("|")]
           for ln in text.splitlines() if ln.startswith("| ")}
    assert row["sac"][4:] == ["not measured yet", "sac-sbx (0.30)",
                              f"{0.3 * (left['sac'] + 1):.1f}"]
    assert row["ddpg"][5:] == ["–", f"{0.2 * left['ddpg']:.1f}"]
    assert "measured (sac, td3," in text and "twin (td3, ppo," in text


def test_memory_check_sets_each_history_learner_against_its_memoryless_version() -> None:
    """Issue 19's no-loss check: the first memoryless version *planned* on a scenario
    (sac-sbx, else its stand-in sac-sbx-100k), a loss only when the intervals lie apart, a
    seed never feasible named as such, and "no loss on any scenario" only when every scenario
    the learner trains on is settled as a tie or a gain."""
    from linkadapt.study.evidence._scenarios_doc import memory_section
    from linkadapt.study.evidence._scenarios_info import (
        ScenarioResult,
        _learner,
        memory_checks,
        memory_status,
    )

    refs = _refs(fbl_la=0.072, causal=0.0313, const=0.24)
    base = [0.030, 0.033, 0.029, 0.034, 0.031]
    tie = [0.031, 0.030, 0.029, 0.033, 0.032]

    def scen(name: str, hist: list[float | None] | None, memoryless: str,
             mem: list[float | None] = base, **unstarted: int) -> ScenarioResult:
        learners = [_learner(memoryless, _scores(mem), refs)]
        if hist is not None:
            learners.append(_learner("sac-sbx-log-h10f", _scores(hist), refs))
        return ScenarioResult(name, "", 1000, 500, refs, learners, unstarted=unstarted)

    def summary(*rs: ScenarioResult) -> str:
        return next(x for x in memory_section(list(rs)) if x.startswith("- **sac-sbx-log"))

    block = scen("block", tie, "sac-sbx")
    later = scen("half-busy", [0.050, 0.052, 0.051, 0.049, 0.053], "sac-sbx-100k")  # above
    gain = scen("block-5", [0.020, 0.021, 0.019, 0.022, 0.020], "sac-sbx-100k")
    short = scen("strong-inr", [0.020, 0.021], "sac-sbx-100k")  # 2 of 5 seeds
    # with both planned, the one alike in budget (sac-sbx) is the baseline
    both = ScenarioResult("ar1-100", "", 1000, 500, refs, [
        _learner("sac-sbx-100k", _scores([0.09] * 5), refs), *block.learners])
    checks = memory_checks([block, both, later, gain, short])
    assert [(c.scenario, c.memoryless.algo, c.stand_in, c.status) for c in checks] == [
        ("block", "sac-sbx", False, "tie"), ("ar1-100", "sac-sbx", False, "tie"),
        ("half-busy", "sac-sbx-100k", True, "loss"), ("block-5", "sac-sbx-100k", True, "gain"),
        ("strong-inr", "sac-sbx-100k", True, "waiting")]
    text = "\n".join(memory_section([block, both, later, gain, short]))
    assert ("- **sac-sbx-log-h10f:** a loss on half-busy; a tie on block, ar1-100; a gain on "
            "block-5; not settled yet on strong-inr.") in text
    assert "| sac-sbx-100k (stand-in) |" in text and "| gain so far (preliminary) |" in text
    assert "no loss on any" not in text
    # everything settled as a tie or a gain: the whole claim, and only then
    assert summary(block, gain).endswith("— no loss on any scenario it trains on.")
    for spoiler in (later,  # a settled loss
                    scen("half-busy", tie, "sac-sbx-100k", mem=base[:2]),  # memoryless short
                    scen("half-busy", [*tie[:4], None], "sac-sbx-100k"),  # never feasible
                    scen("half-busy", None, "sac-sbx-100k", **{"sac-sbx-log-h10f": 5})):
        assert "no loss on any" not in summary(block, spoiler), spoiler.learners
    assert "a seed never feasible on half-busy" in summary(
        block, scen("half-busy", [*tie[:4], None], "sac-sbx-100k"))
    assert "1 of 5 seeds never feasible" in "\n".join(memory_section(
        [scen("half-busy", [*tie[:4], None], "sac-sbx-100k")]))
    # sac-sbx planned but unlanded: the check waits for it, never settles on the stand-in
    early = ScenarioResult("ar1-100", "", 1000, 500, refs, [
        _learner("sac-sbx-100k", _scores(base), refs),
        _learner("sac-sbx-log-h10f", _scores(tie), refs)], unstarted={"sac-sbx": 5})
    assert [c.scenario for c in memory_checks([block, early])] == ["block"]
    (st,) = memory_status([block, early], memory_checks([block, early]))
    assert st.scenarios == {"tie": ["block"], "waiting": ["ar1-100"]} and not st.no_loss_anywhere
    assert memory_section([ScenarioResult("block", "", 1000, 500, refs, [])]) == []
    # a learner with history where no memoryless version is planned is said so, not passed
    lstm = ScenarioResult("ar1-500", "", 1000, 500, refs, [
        _learner("ppo-lstm", _scores(base), refs)])
    text = "\n".join(memory_section([block, lstm]))
    assert "- **ppo-lstm:** no memoryless version planned on ar1-500." in text
    ppo = ScenarioResult("block", "", 1000, 500, refs, [_learner("ppo", _scores(base), refs),
                                                         _learner("ppo-lstm", _scores(tie), refs)])
    text = "\n".join(memory_section([ppo, lstm]))
    assert ("- **ppo-lstm:** a tie on block; no memoryless version planned on ar1-500.") in text


def test_each_history_learner_has_planned_memoryless_versions_on_its_backend() -> None:
    from linkadapt.study.evidence._plan import MEMORYLESS_VERSIONS, seed_plans, studies_of
    from linkadapt.study.evidence._scenarios_info import _stands_for

    history = studies_of("history", "sqlite:///x.db", "r")
    assert set(MEMORYLESS_VERSIONS) == {p.learner for p in history}
    plans = seed_plans("sqlite:///x.db", "r")
    by = {x.label: x.config for x in plans}
    for label, versions in MEMORYLESS_VERSIONS.items():
        mine = [c for lab, c in by.items() if lab.split("/")[0] == label]
        assert mine, f"{label} is not planned"
        for v in versions:
            theirs = [c for lab, c in by.items() if lab.split("/")[0] == v]
            assert theirs, v  # planned, so the check can land
            for c in theirs:
                assert c.scenario.obs_history == 0 and not c.scenario.obs_change_flag
                assert c.agent == mine[0].agent
                if v == versions[0]:  # the same learner, on the plain observation
                    assert c.backend == mine[0].backend
            if v != versions[0]:  # the others stand in as its adopted twins
                assert _stands_for(v, versions[0]), v
        # on every scenario the history learner trains, some memoryless version trains too
        # (ppo-lstm's PPO trains only on the scenario plan's first two scenarios)
        scen = {lab.split("/")[1] for lab in by if lab.split("/")[0] == label}
        have = {lab.split("/")[1] for lab in by if lab.split("/")[0] in versions}
        assert scen <= have or label == "ppo-lstm", (label, scen - have)
