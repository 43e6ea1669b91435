"""The validation protocol end to end (study/evidence/_protocol.py, _rejudge.py, the verdicts):
real conditioned SAC studies at a tiny budget, parameters chosen on validation episodes and
replayed on two test sets; the verdict logic on hand-made judged files; the CLI's refusals."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from linkadapt.envs import episode_seeds, formulation, scenario_config, simulate
from linkadapt.envs._batch import VALIDATION_STREAM
from linkadapt.study.evidence import _protocol as proto
from linkadapt.study.evidence._plan import scenario_study_name
from linkadapt.study.evidence._protocol import Judged, load, load_all, save

SMALL = {"VALIDATION": (0, 24), "TESTS": {"test": (0, 30), "test-2": (777, 30)},
         "W1_STEPS": 3}
REFS = {"genie": ("genie", {}), "const": ("const", {}), "fbl-la": ("fbl-la", {}),
        "causal": ("causal", {"episodes": 30}), "causal-h": ("causal-h", {"episodes": 30}),
        "causal-ctx": ("causal-ctx", {"episodes": 30})}


@pytest.fixture
def small(monkeypatch: pytest.MonkeyPatch) -> None:
    """The protocol at a test's size: 24 validation and 2 × 30 test episodes."""
    import linkadapt.study.evidence._rejudge as rj
    import linkadapt.study.evidence._verdicts_info as vi

    for k, v in SMALL.items():
        monkeypatch.setattr(proto, k, v)
    monkeypatch.setattr(proto, "REFERENCES", REFS)
    monkeypatch.setattr(rj, "REFERENCES", REFS)
    monkeypatch.setattr(vi, "REFERENCES", REFS)
    monkeypatch.setattr(vi, "RULES", tuple(r for r in REFS if r != "genie"))


@pytest.fixture(scope="module")
def seeded(sac_block_seeds: tuple[str, Path]) -> tuple[str, Path]:
    """Two seeds of conditioned SAC on block fading, 20 ω1 points, 20 test episodes (built
    once for this module and test_scenarios_doc: conftest's ``sac_block_seeds``)."""
    return sac_block_seeds


def test_a_judged_file_round_trips(tmp_path: Path) -> None:
    j = Judged("block", "causal", "reference", [["pilots", 1]], "price_db", 1.5,
               {"energy_fraction": 0.02, "feasible": True}, {"test": {"energy_fraction": 0.3}},
               {"test": np.arange(4.0)}, {"test": np.ones(4, dtype=np.float32)})
    back = load(save(j, tmp_path))
    assert back.meta() == j.meta()
    assert np.array_equal(back.energy["test"], j.energy["test"])
    other = dataclasses.replace(j, label="old", protocol=1)
    save(other, tmp_path)
    assert [x.label for x in load_all(tmp_path)] == ["causal"]  # another protocol: left out


def test_rejudge_chooses_on_validation_and_replays_on_test(small, seeded, tmp_path) -> None:
    from linkadapt.study.agents import find_shared_agent
    from linkadapt.study.evidence._rejudge import rejudge, write_scenarios_doc
    from linkadapt.study.storage import open_studies

    url, root = seeded
    out = tmp_path / "judged"
    done, skipped = rejudge(url, str(root / "res"), out, scenarios=("block",))
    assert len(done) == len(REFS) + 2 and skipped == []
    assert rejudge(url, str(root / "res"), out, scenarios=("block",))[0] == []  # resumes
    files = {(j.label, j.agent_seed): j for j in load_all(out)}
    cfg = scenario_config("block", formulation("aligned"))
    val = episode_seeds(0, 24, VALIDATION_STREAM)
    for i in range(2):
        j = files[("sac", i)]
        name = scenario_study_name("sac", "block", i)
        ls = open_studies(url, [name])[0]
        agent = find_shared_agent(root / "res" / name, ls.study)
        if j.value is None:  # infeasible on validation even at the top of its range
            assert not simulate(agent.policy(agent.high), cfg.replace(w1=agent.high),
                                seeds=val).summary["feasible"]
            continue
        w = cfg.replace(w1=j.value)
        assert simulate(agent.policy(j.value), w, seeds=val).summary["feasible"]
        for test, (seed, n) in SMALL["TESTS"].items():  # one replay, bit for bit
            r = simulate(agent.policy(j.value), w, seeds=episode_seeds(seed, n))
            assert np.array_equal(r.episodes["energy_fraction"], j.energy[test])
            assert r.summary["energy_fraction"] == j.tests[test]["energy_fraction"]
    causal = files[("causal", None)]
    assert causal.param == "price_db" and causal.validation["feasible"]
    doc = write_scenarios_doc(url, str(root / "res"), out, tmp_path / "scen.md",
                              scenarios=("block",))
    text = doc.read_text()
    assert "## block" in text and "| 2 of 5 |" in text
    assert "no learner settled yet" in text  # 2 of 5 seeds: no verdict
    csv = doc.with_suffix(".csv").read_text().splitlines()
    assert len(csv) == 1 + len(REFS) + 2
    pairs = pd.read_csv(doc.with_name("scen-comparisons.csv"))  # learner x rule x test set
    assert {"learner", "bar", "test", "low", "high", "verdict"} <= set(pairs.columns)
    assert set(pairs["verdict"]) <= {"no verdict yet"}


def _judged(label: str, kind: str, energy: np.ndarray, info: list, val: float,
            seed: int | None = None) -> Judged:
    tests = {t: {"energy_fraction": float(energy.mean()), "feasible": True,
                 "feasible_episode_fraction": 0.91} for t in ("test", "test-2")}
    return Judged("block", label, kind, info, "x", 1.0,
                  {"energy_fraction": val, "feasible": True}, tests,
                  {"test": energy, "test-2": energy}, {}, agent_seed=seed)


def test_the_bar_of_a_learner_is_the_cheapest_on_validation_of_its_information() -> None:
    from linkadapt.study.evidence._verdicts_info import scenario_verdicts

    g = np.random.default_rng(0)
    w = np.exp(g.normal(0, 0.5, 400))
    pilot, flag = [["pilots", 1]], [["phase", 1], ["pilots", 1]]
    files = [
        _judged("causal", "reference", 1.0 * w, pilot, 0.030),
        _judged("fbl-la", "reference", 2.0 * w, pilot, 0.070),
        _judged("causal-h", "reference", 0.8 * w, flag, 0.020),  # sees the flag
        _judged("const", "reference", 9.0 * w, [], 0.200),
    ]
    files += [_judged("sac", "learner", 0.9 * w * (1 + 0.01 * s), [["pilots", 1], ["run"]],
                      0.0, seed=s) for s in range(5)]
    files += [_judged("sac-h", "learner", 0.81 * w * (1 + 0.05 * (s - 2)), [["pilots", 11]],
                      0.0, seed=s) for s in range(5)]
    r = scenario_verdicts(files, {("block", "sac"): 5, ("block", "sac-h"): 5}, "block")
    sac = next(x for x in r.learners if x.label == "sac")
    hist = next(x for x in r.learners if x.label == "sac-h")
    assert sac.same_info_bar == "causal" and sac.settled
    assert sac.comparisons["causal"].verdict() == "better"
    assert sac.comparisons["causal-h"].sees_more and sac.comparisons["causal-h"].verdict() \
        == "worse"
    assert hist.same_info_bar == "causal-h"  # 11 pilots hold the flag
    assert hist.comparisons["causal-h"].verdict() == "tie"  # 0.81 vs 0.80: inside noise
    assert r.best is hist
    four = scenario_verdicts(files[:-1], {("block", "sac-h"): 5}, "block")
    assert not next(x for x in four.learners if x.label == "sac-h").settled
    # the doc's learner table: one row each, against its own bar; every pair in the CSV
    from linkadapt.study.evidence._verdicts_doc import _learner_table
    from linkadapt.study.evidence._verdicts_info import comparison_rows

    rows = {ln.split(" | ")[0].strip("| "): ln.split(" | ") for ln in _learner_table(r)
            if ln.startswith("| sac")}
    assert rows["sac"][6:9] == ["causal", rows["sac"][7], "**beats**"]
    assert rows["sac-h"][6] == "causal-h" and rows["sac-h"][8] == "ties"
    pairs = comparison_rows([r])
    assert len(pairs) == sum(len(lr.comparisons) for lr in r.learners) * 2  # two test sets
    assert {(p["learner"], p["bar"]) for p in pairs if p["its_bar"]} == {
        ("sac", "causal"), ("sac-h", "causal-h")}


def test_rejudge_refuses_a_missing_storage_in_one_line(run_cli, tmp_path) -> None:
    rc, _, err = run_cli("rejudge", "--storage", f"sqlite:///{tmp_path}/nope.db", "--out",
                         str(tmp_path / "x.md"))
    assert rc != 0 and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "nope.db").exists() and not (tmp_path / "x.md").exists()


@pytest.mark.parametrize(("params", "said"), [
    (["setting=h11"], "unknown setting 'h11' (choose from past, h10f)"),
    (["phase_periods=-2"], "phase_periods must be an integer >= 0"),
    (["episodes=0"], "need episodes >= 1"),
])
def test_evaluate_refuses_a_context_that_does_not_exist(run_cli, tmp_path, params, said):
    args = [x for p in params for x in ("--param", p)]
    rc, out, err = run_cli("evaluate", "--policy", "causal-ctx", *args, "--episodes", "3")
    assert rc != 0 and said in err and len(err.strip().splitlines()) == 1, err


def test_evaluate_runs_causal_ctx_in_a_named_setting(run_cli):
    rc, out, err = run_cli("evaluate", "--policy", "causal-ctx", "--param", "setting=h10f",
                           "--param", "episodes=20", "--param", "price_db=20", "--episodes",
                           "3", "--json")
    assert rc == 0, err
    assert '"setting": "h10f"' in out


@pytest.mark.parametrize("algo", ["ql", "fbl-la"])
def test_a_per_trial_study_is_judged_by_its_trial_chosen_on_validation(small, tmp_path,
                                                                      algo) -> None:
    """QL trains per trial: the feasible trial of least validation energy is chosen (brute
    force over every trial on the validation episodes), then replayed on both test sets.
    fbl-la's per-trial study (margins sampled over its range) has feasible trials, so the
    choice itself is exercised; QL at this budget may have none."""
    from linkadapt.study.agents import load_trial_policy
    from linkadapt.study.evidence._rejudge import Task, run_task
    from linkadapt.study.run import StudyConfig, run_study

    url = f"sqlite:///{tmp_path / 'q.db'}"
    cfg = scenario_config("block", formulation("aligned")).replace(ql_bins=5)
    name = f"{algo}-trial-block-s0"
    run_study(StudyConfig(algo=algo, study=name, storage=url,
                          results=str(tmp_path / "res"), trials=12, preset="quick",
                          train_episodes=2, test_episodes=20, space="aligned", scenario=cfg,
                          progress=False))
    path = run_task(Task("block", algo, name, 0, algo, True), url,
                    str(tmp_path / "res"), tmp_path / "judged")
    j = load(path)
    val = episode_seeds(proto.VALIDATION[0], proto.VALIDATION[1], VALIDATION_STREAM)
    runs = {}
    for n in range(12):
        policy, tcfg, _ = load_trial_policy(tmp_path / "res" / name / f"trial-{n}",
                                            storage=url)
        runs[n] = (simulate(policy, tcfg, seeds=val).summary, policy, tcfg)
    feasible = {n: r[0]["energy_fraction"] for n, r in runs.items() if r[0]["feasible"]}
    assert j.kind == "learner" and j.param == "trial" and j.validation["evaluations"] == 12
    if not feasible:
        assert algo == "ql" and j.value is None and not j.tests
        return
    best = min(feasible, key=feasible.get)
    assert j.value == best and j.validation["energy_fraction"] == feasible[best]
    _, policy, tcfg = runs[best]
    for test, (seed, n) in proto.TESTS.items():
        r = simulate(policy, tcfg, seeds=episode_seeds(seed, n))
        assert np.array_equal(r.episodes["energy_fraction"], j.energy[test])
