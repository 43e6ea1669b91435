"""A configuration is re-queued once per failed attempt, however many runs recover the study
at the same instant. Real storages of each kind, real racing processes, started together by a
pipe."""

from __future__ import annotations

from collections import Counter

import optuna
from optuna.distributions import FloatDistribution
from optuna.trial import TrialState

from linkadapt.study.storage import open_storage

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
    retries = Counter(t.user_attrs["retry_of"] for t in trials if "retry_of" in t.user_attrs)
    assert retries == {0: 1, 1: 1, 2: 1}, [(t.number, t.state.name, t.user_attrs)
                                           for t in trials]
    waiting = sorted(t.params["w1"] for t in trials if t.state == TrialState.WAITING)
    assert waiting == list(LOST)
