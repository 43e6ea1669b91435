"""A configuration is re-queued once per failed attempt, however many runs recover the study
at the same instant, and one re-queued as often as allowed is named, never dropped silently.
Real storages of each kind, real racing processes, started together by a pipe."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import optuna
from optuna.distributions import FloatDistribution
from optuna.trial import TrialState

from linkadapt.study.storage import MAX_RETRY, open_storage, trial_attrs

LOST = (0.1, 0.2, 0.3)  # three interrupted trials whose re-queue was lost


def test_racing_recoveries_requeue_each_lost_retry_once(any_storage, study_name, tmp_path,
                                                        race):
    """DUP: every run starts with recover(); three starting together on a study holding
    interrupted trials whose re-queue was lost used to re-queue each of them three times."""
    study = optuna.create_study(study_name=study_name, storage=open_storage(any_storage),
                                directions=["minimize", "minimize"])
    for w1 in LOST:
        study.add_trial(optuna.create_trial(state=TrialState.FAIL, params={"w1": w1},
                                            distributions={"w1": FloatDistribution(0, 1)}))
    race(3, any_storage, study_name, "recover", tmp_path / "res")
    trials = study.get_trials(deepcopy=False)
    retries = Counter(trial_attrs(t)["retry_of"] for t in trials if "retry_of" in trial_attrs(t))
    assert retries == {0: 1, 1: 1, 2: 1}, [(t.number, t.state.name, trial_attrs(t))
                                           for t in trials]
    waiting = sorted(t.params["w1"] for t in trials if t.state == TrialState.WAITING)
    assert waiting == list(LOST)


def test_a_configuration_dropped_after_its_retries_is_named(tmp_path: Path, run_cli):
    """Its fourth attempt failed too: the run that finds it re-queues it no more, and says
    so, naming it; ``status`` names it as well."""
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    args = ["run", "--algo", "ql", "--storage", db, "--study", "d", "--results", str(res),
            "--trials", "1", "--train-episodes", "1", "--test-episodes", "2", "--set",
            "episode_slots=50", "--no-progress"]
    rc, out, err = run_cli(*args)
    assert rc == 0, err
    study = optuna.load_study(study_name="d", storage=open_storage(db))
    (done,) = study.get_trials(deepcopy=False)
    params = {**done.params, "w1": 0.3747}
    history: list[int] = []
    for attempt in range(MAX_RETRY + 1):  # the last one's re-queue is the run's to decide
        study.add_trial(optuna.create_trial(
            state=TrialState.FAIL, params=params, distributions=done.distributions,
            user_attrs={"retry_of": history[-1]} if history else {},  # the old layout's place
            system_attrs={"retry_history": list(history)} if history else {}))
        history.append(attempt + 1)
    rc, out, err = run_cli(*args)
    assert rc == 0, err
    said = "w1=0.3747" in out and "dropped after 4 failed attempts (trials 1, 2, 3, 4)" in out
    assert said, out
    assert not [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.WAITING]
    rc, out, err = run_cli("status", "--storage", db)
    assert rc == 0 and "d: configuration" in out and "w1=0.3747" in out, out
    rc, out, err = run_cli("status", "--storage", db, "--json")
    (row,) = json.loads(out)
    assert [d["trials"] for d in row["dropped"]] == [[1, 2, 3, 4]]
