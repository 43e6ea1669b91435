"""One worker: the objective (one trial of Algorithm 1) and the loop that runs trials until
the study has its target of complete ones."""

from __future__ import annotations

import contextlib
import errno
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import optuna
from optuna.trial import TrialState

from linkadapt.envs import TEST_STREAM, VALIDATION_STREAM, episode_seeds, train_seed
from linkadapt.study.agents import get_algo, hyperparameters
from linkadapt.study.artifacts import artifact_store, seal
from linkadapt.study.core import LinkadaptError, PrunedTraining, every, host_tag
from linkadapt.study.storage import (
    FAIL_REASON_ATTR,
    HEARTBEAT_ATTR,
    SURPLUS_ATTR,
    WORKER_ATTR,
    availability_constraint,
    count_states,
    fail_trial,
    is_journal,
    live_trials,
    record_result,
    recorded_url,
    redact,
    retry_callback,
    set_trial_attr,
    study_replaced,
    study_token,
    trial_attrs,
)

from ._config import StudyConfig
from ._open import open_study
from ._progress import discard_progress
from ._pruning import PRUNED_AT_ATTR, VALIDATION_ATTR, MedianPruner
from ._recovery import fail_stale, reap_dead_workers
from ._trial import TrialOutcome, TrialSpec, run_trial

#: Errors of the machine, not of the trial: the next trial would fail the same way.
_FATAL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)


#: Why a surplus trial is FAIL: never PRUNED, which Optuna users (and TPE) read as a trial a
#: pruner stopped early. FAIL is what no sampler, ``best_trials`` or dashboard takes for a
#: result; ``status`` counts these apart as "surplus".
SURPLUS_REASON = "surplus: never ran, the study already had its trials in flight"


class StudyGone(BaseException):
    """The run's study was deleted under it. A BaseException on purpose: Optuna tells every
    Exception as a FAIL of the trial, and that write could land in a study created since under
    the same name (SQLite reuses ids); this one leaves the storage untouched."""


class SurplusTrial(Exception):
    """Raised by the objective for a trial beyond the study's target (it runs nothing)."""


class _Objective:
    """The per-trial body of Algorithm 1, bound to one study and worker."""

    def __init__(self, cfg: StudyConfig, study: optuna.Study) -> None:
        self.cfg, self.study = cfg, study
        self.spec = get_algo(cfg.algo)
        self.preset = cfg.resolved_preset()
        self.test_seeds = tuple(episode_seeds(cfg.seed, self.preset.test_episodes, TEST_STREAM))
        self.folder = Path(cfg.results) / cfg.study_name
        self.current: int | None = None  # number of the trial being run
        self.store = artifact_store(cfg.results)
        self.token = study_token(study)
        self.overrides = cfg.hp_overrides()
        self.validation = (cfg.eval_freq, tuple(episode_seeds(
            cfg.seed, cfg.eval_episodes, VALIDATION_STREAM))) if cfg.eval_freq else None
        self.pruner = MedianPruner(
            study, cfg.scenario.feasible_fraction,
            self.preset.train_episodes * cfg.scenario.episode_slots, cfg.pruner_startup,
        ) if cfg.pruner == "median" and cfg.eval_freq else None
        self.shared = None
        if cfg.agent == "conditioned":  # run_study built it before any worker started
            from linkadapt.study.agents import find_shared_agent

            self.shared = find_shared_agent(self.folder, study)
            if self.shared is None:
                raise LinkadaptError(f"study '{cfg.study_name}' has no complete shared agent "
                                     "in its results folder; run the study again to build it")

    def _reserved(self, trial: optuna.Trial) -> bool:
        # Trial numbers grow in creation order within a study, in every Optuna storage.
        ahead = [t for t in live_trials(self.study) if t.number < trial.number]
        return len(ahead) < self.cfg.target

    def __call__(self, trial: optuna.Trial) -> tuple[float, float]:
        t_start = time.perf_counter()
        if not self._reserved(trial):
            set_trial_attr(trial, SURPLUS_ATTR, True)
            set_trial_attr(trial, FAIL_REASON_ATTR, SURPLUS_REASON)
            raise SurplusTrial(SURPLUS_REASON)
        self.current = trial.number
        set_trial_attr(trial, WORKER_ATTR, host_tag())
        cfg, spec, scenario = self.cfg, self.spec, self.cfg.scenario
        w1, params, hp, train_seed = self._sample(trial)
        run = str(Path(cfg.tensorboard) / cfg.study_name / f"trial-{trial.number}") \
            if cfg.tensorboard and spec.kind == "sb3" and self.shared is None else None
        tspec = TrialSpec(spec, scenario.replace(w1=w1), self.preset.train_episodes,
                          self.test_seeds, train_seed, hp, params, run,
                          self.shared, cfg.resolved_device(), self.validation)
        artifact_dir = self.folder / f"trial-{trial.number}"
        meta = {"study": cfg.study_name, "number": trial.number, "algo": spec.name,
                "kind": spec.kind, "scenario": tspec.scenario.to_dict(), "params": params,
                "hyperparameters": hp, "train_seed": train_seed, "w1": w1,
                "storage": recorded_url(cfg.storage), "study_token": self.token,
                "device": tspec.device if spec.kind == "sb3" else None}
        beat = _journal_heartbeat(trial, cfg.heartbeat_interval) \
            if is_journal(cfg.storage) else contextlib.nullcontext()
        try:
            with beat:
                out = run_trial(tspec, artifact_dir, meta, before_place=self._still_there,
                                prune=self.pruner)
                self._record(trial, out, w1, train_seed, artifact_dir)
        except PrunedTraining as e:  # PRUNED: no values, no constraint, never feasible
            set_trial_attr(trial, VALIDATION_ATTR, e.runs)
            set_trial_attr(trial, PRUNED_AT_ATTR, e.step)
            set_trial_attr(trial, "w1", w1)
            set_trial_attr(trial, "wall_seconds", time.perf_counter() - t_start)
            raise optuna.TrialPruned(str(e)) from None
        except KeyboardInterrupt:
            set_trial_attr(trial, FAIL_REASON_ATTR, "interrupted")
            raise
        except Exception as e:
            msg = str(e).strip().splitlines()
            set_trial_attr(trial, FAIL_REASON_ATTR,
                           f"{type(e).__name__}: {msg[0] if msg else ''}")
            if isinstance(e, OSError) and e.errno in _FATAL_ERRNOS:
                set_trial_attr(trial, "fatal", True)  # disk full etc.: stop, re-queue, resume
            raise
        # Last, so that it includes the storage writes above.
        set_trial_attr(trial, "wall_seconds", time.perf_counter() - t_start)
        s = out.result.summary
        return s["f1"], s["energy_fraction"]

    def _still_there(self) -> None:
        if study_replaced(self.study, self.token):
            raise StudyGone(gone_message(self.cfg, self.current))

    def _sample(self, trial: optuna.Trial) -> tuple[float, dict[str, float], dict, int]:
        """The trial's ω1, sweep parameter, hyperparameters and training seed."""
        cfg, spec = self.cfg, self.spec
        params: dict[str, float] = {}
        sw = spec.sweep
        if spec.kind == "reference":
            w1 = cfg.scenario.w1
            if sw:
                params[sw.name] = trial.suggest_float(sw.name, sw.low, sw.high, log=sw.log)
        else:
            # qmc fills the range in the agent's own ω1 scale (older samplers stay linear)
            log = cfg.sampler == "qmc" and cfg.w1_scale == "log"
            w1 = cfg.w1 if cfg.w1 is not None else trial.suggest_float("w1", sw.low, sw.high,
                                                                        log=log)
        hp = hyperparameters(spec, cfg.space, trial, self.overrides)
        if spec.kind == "sb3":
            hp.update(cfg.backend_hp())
        return w1, params, hp, train_seed(cfg.seed, trial.number, cfg.agent_seed)

    def _record(self, trial: optuna.Trial, out: TrialOutcome, w1: float, train_seed: int,
                artifact_dir: Path) -> None:
        """Store the finished trial: artifacts, attributes and its availability constraint."""
        attrs = out.attrs()
        attrs.update(w1=w1, seed=train_seed, artifact_dir=str(artifact_dir.absolute()),
                     artifact_sha256=out.sha256)
        if self.shared is not None:
            attrs.update(shared_agent_steps=self.shared.steps,
                         shared_agent_seconds=self.shared.seconds,
                         shared_agent_sha256=self.shared.model_sha256)
        constraint = availability_constraint(self.cfg.scenario.feasible_fraction,
                                             out.result.summary["feasible_episode_fraction"])
        record_result(trial, attrs, constraint, artifact_dir, self.store)


def _journal_heartbeat(trial: optuna.Trial, interval: float) -> contextlib.AbstractContextManager:
    """Heartbeats for journal storages, which have none of their own (RDB storages do).

    While a trial runs, a thread stores the time every ``interval`` seconds as a trial
    attribute; any worker on any host fails a RUNNING trial whose last beat is older than the
    grace period (``reap_dead_workers``), so a trial killed on another host is re-queued instead
    of holding the study's last slot for ever. It relies on the hosts' clocks agreeing (NTP).
    """

    def beat() -> None:
        with contextlib.suppress(optuna.exceptions.UpdateFinishedTrialError):
            set_trial_attr(trial, HEARTBEAT_ATTR, time.time())

    beat()
    return every(interval, beat, "linkadapt-heartbeat")


@dataclass
class WorkerReport:
    completed: int = 0
    failed: int = 0
    pruned: int = 0
    interrupted: bool = False
    timed_out: bool = False  # stopped starting trials at --timeout


def _prepare_sb3() -> None:
    """One torch thread per worker; import SB3 here so no trial pays for it."""
    import torch

    torch.set_num_threads(1)
    from linkadapt.study.agents import SB3Policy  # noqa: F401  (loads SB3 and torch)


def quiet_worker_process() -> None:
    """In a worker process of ours (never at import): Optuna's per-trial INFO lines and its
    experimental-feature warnings (heartbeats, the retry callback) would flood the terminal."""
    import warnings

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)


def run_worker(cfg: StudyConfig, on_trial: Any = None) -> WorkerReport:
    """One worker: run trials until the study has ``cfg.target`` complete ones."""
    if get_algo(cfg.algo).kind == "sb3":
        _prepare_sb3()
    study = open_study(cfg)
    report = WorkerReport()
    if count_states(study)["complete"] >= cfg.target:  # nothing to do: build nothing either
        return report
    objective = _Objective(cfg, study)
    consecutive_failures = 0
    deadline = time.monotonic() + cfg.timeout if cfg.timeout is not None else None
    while True:
        if deadline is not None and time.monotonic() >= deadline:
            report.timed_out = True  # Optuna's timeout: no new trial, the ones done are kept
            return report
        _check_study_still_there(cfg, study, objective.token, None)
        counts = [t.state for t in live_trials(study)]
        complete = counts.count(TrialState.COMPLETE)
        if complete >= cfg.target:
            return report
        if len(counts) >= cfg.target:  # all remaining slots are in flight elsewhere
            fail_stale(study)
            reap_dead_workers(study, orphan_after=cfg.grace_period)
            time.sleep(0.2)
            continue
        finished: list[optuna.trial.FrozenTrial] = []
        objective.current = None  # set by the objective once its trial runs
        try:
            study.optimize(objective, n_trials=1, catch=(Exception,), gc_after_trial=False,
                           callbacks=[_Collect(finished)])
        except KeyboardInterrupt:
            _requeue_interrupted(study, objective.current)
            report.interrupted = True
            return report
        except StudyGone as e:
            raise LinkadaptError(str(e)) from None
        except Exception as e:  # from Optuna's bookkeeping, after (or instead of) the objective
            _check_study_still_there(cfg, study, objective.token, objective.current)
            disk = _machine_error(e)
            if disk is not None:  # Optuna masks it ("Should not reach."): name the real cause
                which = (f"; trial {objective.current} is re-queued then"
                         if objective.current is not None else "")
                raise LinkadaptError(
                    f"the storage could not be written ({disk.strerror or disk}): free space "
                    f"(or make it writable) and run the same command{which}") from None
            if objective.current is None or not _finished_elsewhere(study, objective.current):
                raise
            print(f"linkadapt: trial {objective.current} of study '{cfg.study_name}' was "
                  "failed by another process (its heartbeat looked stale); going on",
                  file=sys.stderr, flush=True)
            continue
        if not finished:
            continue
        last = finished[-1]
        if last.state in (TrialState.COMPLETE, TrialState.FAIL):
            seal(objective.folder / f"trial-{last.number}", last.state == TrialState.COMPLETE)
        if last.state.is_finished():
            discard_progress(objective.folder, last.number)
        if last.state == TrialState.PRUNED:
            report.pruned += 1  # not a failure: the loop runs another in its place
        elif last.state == TrialState.COMPLETE:
            report.completed += 1
            consecutive_failures = 0
        elif last.state == TrialState.FAIL and trial_attrs(last).get(SURPLUS_ATTR):
            pass  # never ran: the loop waits for the trials in flight
        elif last.state == TrialState.FAIL:
            report.failed += 1
            consecutive_failures += 1
            if trial_attrs(last).get("fatal"):
                retry_callback()(study, last)
                raise LinkadaptError(
                    f"trial {last.number} failed: {trial_attrs(last).get(FAIL_REASON_ATTR)}; "
                    "its configuration is re-queued: fix the cause and run the same command"
                )
            if consecutive_failures >= cfg.max_failures:
                reason = trial_attrs(last).get(FAIL_REASON_ATTR, "unknown")
                raise LinkadaptError(
                    f"{consecutive_failures} trials failed in a row, giving up (last: {reason})"
                )
        if on_trial is not None:
            on_trial(last)


def gone_message(cfg: StudyConfig, trial: int | None) -> str:
    lost = f" (its trial {trial} is lost)" if trial is not None else ""
    return (f"study '{cfg.study_name}' was deleted from {redact(cfg.storage)} while this run "
            f"went on{lost}: stopping")


def _check_study_still_there(cfg: StudyConfig, study: optuna.Study, token: str | None,
                             trial: int | None) -> None:
    """Stop, in one line, a run whose study was deleted (or deleted and made again) under it:
    another trial written there would land in a study that is not this run's."""
    if study_replaced(study, token):
        raise LinkadaptError(gone_message(cfg, trial))


def _machine_error(e: BaseException) -> OSError | None:
    """A full or read-only disk anywhere in ``e``'s chain of causes, or None."""
    seen: set[int] = set()
    x: BaseException | None = e
    while x is not None and id(x) not in seen:
        seen.add(id(x))
        if isinstance(x, OSError) and x.errno in _FATAL_ERRNOS:
            return x
        # SQLite reports a full disk as sqlite3.OperationalError, which is no OSError
        text = str(x).lower()
        if type(x).__name__ == "OperationalError" and (
                "disk is full" in text or "readonly database" in text):
            return OSError(errno.ENOSPC if "full" in text else errno.EROFS,
                           "database or disk is full" if "full" in text
                           else "read-only database")
        x = x.__cause__ or x.__context__
    return None


def _finished_elsewhere(study: optuna.Study, number: int | None) -> bool:
    """Whether the trial this worker ran was finished (failed) by another process meanwhile."""
    if number is None:
        return False
    t = next((x for x in study.get_trials(deepcopy=False) if x.number == number), None)
    return t is not None and t.state.is_finished()


class _Collect:
    """Optuna callback keeping the trials a worker finished."""

    def __init__(self, into: list[optuna.trial.FrozenTrial]) -> None:
        self.into = into

    def __call__(self, study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
        self.into.append(trial)


def _requeue_interrupted(study: optuna.Study, number: int | None) -> None:
    """Re-queue the configuration of the trial an interrupt cut short (once it is FAIL)."""
    if number is None:
        return
    t = (next(x for x in study.get_trials(deepcopy=False)
                                  if x.number == number))
    if t.state == TrialState.RUNNING:  # interrupted outside Optuna's bookkeeping
        t = fail_trial(study, t, "interrupted") or t
    if t.state == TrialState.FAIL:
        retry_callback()(study, t)
