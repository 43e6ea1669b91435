"""``--pruner median``: the rule against brute force, and end to end through the CLI with real
SB3 training — a pruned trial is PRUNED, never feasible, not counted toward --trials, and
counted by status, run and the report."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest

from linkadapt.study.run._pruning import dominates, median_prune, runs_at
from linkadapt.study.storage import trial_attrs

# 100 training steps, one validation run at step 100: past the warmup (a third, 33) and the
# step every trial reaches, the least that exercises pruning.
ARGS = ["--train-episodes", "2", "--test-episodes", "3", "--set", "episode_slots=50",
        "--no-progress", "--eval-freq", "100", "--eval-episodes", "2"]


def _brute_dominates(a, b, th):
    """Deb's constrained domination, spelled out case by case."""
    feas_a, feas_b = a[2] >= th, b[2] >= th
    if feas_a and not feas_b:
        return True
    if feas_b and not feas_a:
        return False
    if not feas_a:  # both infeasible: the smaller violation th − fraction wins
        return (th - a[2]) < (th - b[2])
    no_worse = all(x <= y for x, y in zip(a[:2], b[:2], strict=True))
    return no_worse and any(x < y for x, y in zip(a[:2], b[:2], strict=True))


def test_domination_and_the_median_rule_equal_brute_force() -> None:
    rng = np.random.default_rng(0)
    grid = [0.0, 1e-3, 2e-3]
    points = [[f, e, ff] for f, e, ff in itertools.product(grid, [0.1, 0.2, 0.3],
                                                           [0.85, 0.9, 0.95])]
    for a, b in itertools.product(points, points):
        assert dominates(a, b, 0.9) == _brute_dominates(a, b, 0.9), (a, b)
        assert not (dominates(a, b, 0.9) and dominates(b, a, 0.9))
    for _ in range(300):
        others = [points[i] for i in rng.integers(0, len(points), rng.integers(0, 8))]
        p = points[rng.integers(0, len(points))]
        beaten = sum(_brute_dominates(o, p, 0.9) for o in others)
        want = len(others) >= 3 and beaten > len(others) / 2
        assert median_prune(p, others, 0.9, startup=3) == want
    # one objective (equal f1, all feasible): exactly "worse than the median" of the others
    others = [[0.0, e, 1.0] for e in (0.1, 0.2, 0.3, 0.4, 0.5)]
    assert median_prune([0.0, 0.35, 1.0], others, 0.9, 1)  # 3 of 5 are cheaper
    assert not median_prune([0.0, 0.25, 1.0], others, 0.9, 1)  # 2 of 5


def test_only_runs_at_the_same_step_are_compared() -> None:
    class T:
        def __init__(self, runs):
            self.user_attrs, self.system_attrs = {"validation": runs}, {}

    trials = [T([[100, 0.0, 0.1, 1.0], [200, 0.0, 0.05, 1.0]]), T([[150, 0.0, 0.2, 1.0]]),
              T(None)]
    assert runs_at(trials, 200) == [[0.0, 0.05, 1.0]]
    assert runs_at(trials, 150) == [[0.0, 0.2, 1.0]] and runs_at(trials, 300) == []


def test_refusals_name_the_problem(run_cli, tmp_path: Path) -> None:
    db = f"sqlite:///{tmp_path / 's.db'}"
    rc, _, err = run_cli("run", "--algo", "sac", "--storage", db, "--pruner", "median",
                         "--no-progress")
    assert rc == 2 and "--pruner median prunes at validation runs: give --eval-freq" in err
    assert "Traceback" not in err
    rc, _, err = run_cli("run", "--algo", "sac", "--storage", db, "--pruner", "hyperband",
                         *ARGS)
    assert rc == 2 and "unknown pruner 'hyperband' (choose from none, median)" in err
    assert not (tmp_path / "s.db").exists() or "Traceback" not in err


@pytest.mark.timeout(600)
def test_a_dominated_trial_is_pruned_and_never_counted(run_cli, tmp_path: Path) -> None:
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    base = ["run", "--algo", "sac", "--storage", db, "--study", "p", "--results", str(res),
            *ARGS]
    rc, _, err = run_cli(*base, "--trials", "1", timeout=300)
    assert rc == 0, err
    study = optuna.load_study(study_name="p", storage=db)
    (t0,) = study.trials
    ev = pd.read_csv(res / "p" / "trial-0" / "evaluations.csv")
    # a complete trial keeps its validation runs in the storage: what later trials face
    assert trial_attrs(t0)["validation"] == [
        [int(r.timesteps), r.f1, r.energy_fraction, r.feasible_episode_fraction]
        for r in ev.itertuples()]
    # two completed trials validated as no trained policy can be (no outage, ~no energy):
    # with trial 0 they make 3, and any new trial is dominated by 2 of them at step 100
    for _ in range(2):
        study.add_trial(optuna.trial.create_trial(
            state=optuna.trial.TrialState.COMPLETE, values=[0.0, 1e-9],
            user_attrs={"validation": [[100, 0.0, 1e-9, 1.0], [200, 0.0, 1e-9, 1.0]]}))
    # --timeout ends the run whatever the timing: no trial can complete, each is pruned
    rc, out, err = run_cli(*base, "--trials", "4", "--pruner", "median",
                           "--pruner-startup", "3", "--timeout", "1", timeout=300)
    assert rc == 0, err
    study = optuna.load_study(study_name="p", storage=db)
    pruned = [t for t in study.trials if t.state == optuna.trial.TrialState.PRUNED]
    assert pruned and len(study.trials) == 3 + len(pruned)
    for t in pruned:
        assert t.values is None and not t.system_attrs.get("constraints")
        assert trial_attrs(t)["pruned_at_step"] == 100  # the first run after the warmup (33)
        assert [r[0] for r in trial_attrs(t)["validation"]] == [100]
        assert not (res / "p" / f"trial-{t.number}").exists()  # nothing placed
    assert "3/4 complete" in out and f"{len(pruned)} pruned" in out
    rc, out, _ = run_cli("status", "--storage", db, "--json")
    (row,) = json.loads(out)
    assert row["pruned"] == len(pruned) and row["complete"] == 3
    # the pruned trials did not count toward --trials: without the pruner the same command
    # completes the study to 4 with a trial that really ran
    rc, out, err = run_cli(*base, "--trials", "4", timeout=300)
    assert rc == 0, err
    study = optuna.load_study(study_name="p", storage=db)
    states = [t.state.name for t in study.trials]
    assert states.count("COMPLETE") == 4 and states.count("PRUNED") == len(pruned)
    rc, _, err = run_cli("report", "--storage", db, "--out", str(tmp_path / "rep"),
                         timeout=300)
    assert rc == 0, err
    summary = pd.read_csv(tmp_path / "rep" / "summary.csv")
    assert int(summary.loc[summary["algo"] == "sac", "pruned"].iloc[0]) == len(pruned)
    assert f"{len(pruned)} pruned by --pruner: never feasible" in (
        tmp_path / "rep" / "REPORT.md").read_text()
