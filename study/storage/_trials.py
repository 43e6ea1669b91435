"""Queries and writes on trial states: counting them, the live trials, failing a dead worker's
trial and re-queuing its configuration, and storing a finished trial's result.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import optuna
from optuna.storages import RetryHeartbeatStaleTrialCallback as _Retry
from optuna.trial import FrozenTrial, TrialState

from ..core import host_name, pid_alive
from ._atomic import add_trial_once
from ._attrs import new_trial_system_attrs, read_study_attr, set_trial_attr, trial_attrs
from ._schema import (
    AVAILABILITY,
    FAIL_REASON_ATTR,
    RETRY_OF_ATTR,
    SURPLUS_ATTR,
    WORKER_ATTR,
    is_feasible,
)

#: System attributes a re-queued configuration keeps (the rest is the dead attempt's state).
_RETRY_KEYS = ("retry_history",)


#: Re-queues per configuration at most.
MAX_RETRY = 3


class RequeueCallback(_Retry):
    """Re-queue a dead worker's trial configuration (same params) as a WAITING trial.

    Unlike Optuna's callback it does not copy the dead attempt's user attributes (worker tag,
    fail reason, metrics): a worker that later picks the retry must not look dead to the reaper,
    and a completed retry must not carry the failure of the attempt before it.
    """

    def __call__(self, study: optuna.Study, trial: FrozenTrial) -> None:
        # Only the bookkeeping of retries carries over. Any ``constraints`` key (Optuna 4's
        # ``constraints``, Optuna 5's ``constraints:NAME``) belongs to the dead attempt: copied,
        # it would survive into the retry, whose own ``set_constraint`` Optuna then ignores.
        system_attrs: dict[str, Any] = {
            "failed_trial": trial.number,
            **{k: v for k, v in trial.system_attrs.items() if k in _RETRY_KEYS},
        }
        history = [*trial.system_attrs.get("retry_history", []), trial.number]
        system_attrs["retry_history"] = history
        if len(history) > MAX_RETRY:
            return  # dropped: dropped_configurations names it (the run's output, status)
        # A trial failed by two paths (heartbeat and reaper), or found by two runs recovering
        # the study at the same instant, is still re-queued once: the check for an existing
        # retry and the insert are one storage transaction.
        add_trial_once(study, optuna.create_trial(
            state=TrialState.WAITING,
            params=trial.params,
            distributions=trial.distributions,
            system_attrs={**system_attrs,
                          **new_trial_system_attrs({RETRY_OF_ATTR: trial.number})},
        ), RETRY_OF_ATTR, trial.number)


@dataclass(frozen=True)
class Dropped:
    """A configuration whose attempts all failed, re-queued :data:`MAX_RETRY` times and
    never again: ``trials`` are its attempts, first to last."""

    params: dict[str, Any]
    trials: tuple[int, ...]

    def describe(self) -> str:
        params = ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}"
                           for k, v in sorted(self.params.items())) or "no parameters"
        return (f"{params}: dropped after {len(self.trials)} failed attempts "
                f"(trials {', '.join(map(str, self.trials))})")


def dropped_configurations(trials: Sequence[FrozenTrial]) -> list[Dropped]:
    """The configurations :class:`RequeueCallback` gave up on: a FAIL trial that was itself
    the last allowed retry (its history holds :data:`MAX_RETRY` failed attempts) and that
    nothing re-runs."""
    retried = {trial_attrs(t).get(RETRY_OF_ATTR) for t in trials}
    out = []
    for t in trials:
        history = t.system_attrs.get("retry_history", [])
        if t.state == TrialState.FAIL and not trial_attrs(t).get(SURPLUS_ATTR) \
                and isinstance(history, list) and len(history) >= MAX_RETRY \
                and t.number not in retried:
            out.append(Dropped(dict(t.params), (*map(int, history), t.number)))
    return out


def retry_callback() -> RequeueCallback:
    """Re-queue a dead worker's trial configuration, at most :data:`MAX_RETRY` times."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return RequeueCallback(max_retry=MAX_RETRY)


def fail_trial(
    study: optuna.Study, trial: optuna.trial.FrozenTrial, reason: str
) -> optuna.trial.FrozenTrial | None:
    """Fail a RUNNING trial that another (dead) process owns, with its reason; return the
    trial if this call failed it, None if it had already finished.

    Optuna has no public API to record a reason on, or atomically fail, a trial one does not
    hold (``study.tell`` cannot tell us whether it was this call that finished it). The
    storage calls are kept to this one function; checked against Optuna 5.1.
    """
    storage, trial_id = study._storage, trial._trial_id
    try:
        set_trial_attr(trial, FAIL_REASON_ATTR, reason, storage)
        if storage.set_trial_state_values(trial_id, state=TrialState.FAIL):
            return storage.get_trial(trial_id)
    except optuna.exceptions.UpdateFinishedTrialError:
        pass
    return None


#: Optuna's legacy system attribute for constraints (a list), which optuna-dashboard 0.21 reads.
LEGACY_CONSTRAINTS_KEY = "constraints"


def store_legacy_constraints(trial: optuna.Trial, values: list[float]) -> None:
    """Store ``values`` also under the legacy list attribute ``constraints``.

    ``Trial.set_constraint(name, v)`` (Optuna 5) stores ``constraints:NAME``; optuna-dashboard
    0.21 reads only the list, so without it the dashboard shows no constraint and colours
    infeasible trials as feasible. Optuna reads both forms (``FrozenTrial.constraints`` then
    holds ``{"0": v, "availability": v}``: the same feasibility). Public storage calls only:
    the trial's id comes from its study's name and its number.
    """
    st = trial.storage
    study_id = st.get_study_id_from_name(trial.study.study_name)
    trial_id = st.get_trial_id_from_study_id_trial_number(study_id, trial.number)
    st.set_trial_system_attr(trial_id, LEGACY_CONSTRAINTS_KEY, [float(v) for v in values])


def study_replaced(study: optuna.Study, token: str | None) -> bool:
    """Whether ``study`` is no longer in its storage: deleted, or deleted and created again
    under its name (another id, or the same id with another token)."""
    # Study has no public handle on its storage and id; these two attributes are stable
    # across Optuna 3-5 and are what Study itself uses.
    storage, sid = study._storage, study._study_id  # noqa: SLF001
    try:
        now = storage.get_study_id_from_name(study.study_name)
    except KeyError:
        return True
    if now != sid:
        return True
    return token is not None and read_study_attr(storage, sid, "token") != token


def running_workers(study: optuna.Study) -> list[str]:
    """Worker tags (HOST:PID) of the study's RUNNING trials that may still be running: all
    but those of processes known dead on this host."""
    out = []
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        tag = str(trial_attrs(t).get(WORKER_ATTR, ""))
        host, _, pid = tag.rpartition(":")
        if host == host_name() and pid.isdigit() and not pid_alive(int(pid)):
            continue
        out.append(tag or f"untagged trial {t.number}")
    return out


def live_trials(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.RUNNING))


def count_states(study: optuna.Study) -> dict[str, int]:
    trials = study.get_trials(deepcopy=False)
    out = {s.name.lower(): 0 for s in TrialState}
    feasible = 0
    surplus = 0
    for t in trials:
        if t.state == TrialState.FAIL and trial_attrs(t).get(SURPLUS_ATTR):
            surplus += 1  # never ran: not a failure of anything
            continue
        out[t.state.name.lower()] += 1
        if t.state == TrialState.COMPLETE and is_feasible(t.constraints):
            feasible += 1
    out["feasible"] = feasible
    out["surplus"] = surplus
    return out


def _register_artifacts(trial: optuna.Trial, folder: Path, store: Any) -> None:
    """Register a trial's artifact files with Optuna's artifact API (the dashboard's Artifacts
    tab; ``optuna.artifacts.get_all_artifact_meta``). The store holds copies; the report and
    ``evaluate --model`` keep reading ``trial-N/``."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        for path in sorted(folder.iterdir()):
            if path.is_file() and not path.name.startswith("."):
                optuna.artifacts.upload_artifact(artifact_store=store, file_path=str(path),
                                                 study_or_trial=trial)


def record_result(trial: optuna.Trial, attrs: dict[str, Any], constraint: float,
                  folder: Path, store: Any) -> None:
    """Every storage write of a finished trial, in one place and in this order: its artifact
    files (Optuna's artifact API), its attributes, its availability constraint (Optuna 5's
    ``set_constraint``), and the legacy constraint list optuna-dashboard reads. Optuna then
    marks it COMPLETE when the objective returns."""
    _register_artifacts(trial, folder, store)
    for k, v in attrs.items():
        set_trial_attr(trial, k, v)
    trial.set_constraint(AVAILABILITY, constraint)
    store_legacy_constraints(trial, [constraint])
