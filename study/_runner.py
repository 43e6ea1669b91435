"""Algorithm 1 as a resumable Optuna study: ``run_study`` (library API of ``linkadapt run``).

Exactly ``trials`` trials complete, whatever the number of workers and hosts: after ``ask`` a
trial proceeds only if fewer than ``trials`` COMPLETE or RUNNING trials were created before it
(trial ids grow monotonically in every Optuna storage); a surplus trial is PRUNED at once, and
its worker waits while the trials in flight finish, then asks again if one of them failed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import errno
import os
import signal
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.trial import TrialState

from envs import TEST_STREAM, TRAIN_STREAM, ScenarioConfig, episode_seeds

from ._algos import SPACES, get_algo, hyperparameters
from ._errors import LinkadaptError, has_control
from ._presets import Preset, get_preset
from ._sampling import SAMPLERS, make_sampler
from ._storage import (
    DEFAULT_STORAGE,
    host_name,
    is_journal,
    open_storage,
    recorded_url,
    redact,
    retry_callback,
    with_retries,
)
from ._trial import (
    PARTIAL_GLOB,
    TrialSpec,
    parse_partial,
    run_trial,
    seal_complete,
    set_aside,
)

optuna.logging.set_verbosity(optuna.logging.ERROR)
# Heartbeats and the retry callback are marked experimental; they are the documented mechanism.
warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)


#: Name of the availability constraint (≤ 0: feasible), as stored by ``set_constraint``.
AVAILABILITY = "availability"


def _opt(default: Any, doc: str, **kw: Any) -> Any:
    return field(default=default, metadata={"doc": doc, **kw})


@dataclass(frozen=True)
class StudyConfig:
    """One ``linkadapt run``: which algorithm, where its trials are stored, and their budget."""

    algo: str = _opt("sac", "algorithm (learner or reference)")
    study: str | None = _opt(None, "study name (default: ALGO-PRESET[-w1=X])")
    storage: str = _opt(DEFAULT_STORAGE, "Optuna storage URL, or a path ending in .log")
    trials: int | None = _opt(None, "total number of complete trials (default: the preset's)")
    preset: str = _opt("quick", "budget preset: quick, paper or aligned")
    train_episodes: int | None = _opt(None, "override the preset's training episodes "
                                      "(default: the preset's)")
    test_episodes: int | None = _opt(None, "override the preset's test episodes "
                                     "(default: the preset's)")
    jobs: int = _opt(1, "worker processes on this machine (joblib)")
    sampler: str = _opt("random", "outer-loop sampler: " + ", ".join(SAMPLERS))
    space: str = _opt(
        "paper", "hyperparameters: paper (Table I), tune (sampled) or aligned (docs/model.md)"
    )
    seed: int = _opt(0, "study seed: ω1 sequence, training and test seeds derive from it")
    w1: float | None = _opt(None, "fix ω1 for every trial (0 < w1 < 1) instead of sampling it "
                                  "(default: sampled)")
    results: str = _opt("results", "artifact root; trials go to RESULTS/STUDY/trial-N/")
    heartbeat_interval: int = _opt(10, "seconds between a worker's heartbeats (RDB storages)")
    grace_period: int = _opt(30, "seconds without heartbeat before a trial is failed")
    max_failures: int = _opt(5, "consecutive failed trials after which a worker gives up")
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig, metadata={"doc": "scenario"})
    progress: bool = field(default=True, metadata={"doc": "show a progress bar"})

    def resolved_preset(self) -> Preset:
        return get_preset(self.preset).with_overrides(
            train_episodes=self.train_episodes, test_episodes=self.test_episodes
        )

    @property
    def target(self) -> int:
        return self.trials if self.trials is not None else self.resolved_preset().trials

    @property
    def study_name(self) -> str:
        if self.study:
            return self.study
        suffix = f"-w1={self.w1:g}" if self.w1 is not None else ""
        return f"{self.algo}-{self.preset}{suffix}"

    def validate(self) -> None:
        spec = get_algo(self.algo)
        self.resolved_preset()
        if self.sampler not in SAMPLERS:
            raise LinkadaptError(
                f"unknown sampler '{self.sampler}' (choose from {', '.join(SAMPLERS)})"
            )
        if self.space not in SPACES:
            raise LinkadaptError(
                f"unknown space '{self.space}' (choose from {', '.join(SPACES)})"
            )
        if self.w1 is not None:
            if not 0.0 < self.w1 < 1.0:
                raise LinkadaptError(f"--w1 must lie in (0, 1), got {self.w1:g}")
            if spec.kind == "reference":
                raise LinkadaptError(f"--w1 applies to learners; '{self.algo}' has no ω1")
        if self.trials is not None and self.trials < 1:
            raise LinkadaptError("--trials must be >= 1")
        if self.jobs < 1:
            raise LinkadaptError("--jobs must be >= 1")
        if self.heartbeat_interval < 1 or self.grace_period <= self.heartbeat_interval:
            raise LinkadaptError(
                "need --heartbeat-interval >= 1 and --grace-period > --heartbeat-interval, got "
                f"{self.heartbeat_interval} and {self.grace_period}"
            )
        check_study_name(self.study_name, self.results)

    def metadata(self) -> dict[str, Any]:
        """What is stored with the study; resuming with a different value is refused."""
        spec = get_algo(self.algo)
        return {
            "algo": self.algo,
            "kind": spec.kind,
            "preset": self.resolved_preset().to_dict(),
            "space": self.space if spec.kind != "reference" else None,
            "scenario": self.scenario.to_dict(),
            "fixed_w1": self.w1,
            "seed": self.seed,
            "sweep_param": spec.sweep.name if spec.sweep else None,
            "sampler": self.sampler,
        }


def check_study_name(name: str, results: str) -> None:
    """A study name maps to the folder RESULTS/NAME, which must stay inside RESULTS.

    ``.``, ``..``, separators and control characters are refused (``--study ..`` would
    otherwise write into, and replace trial folders of, another study).
    """
    if not name or name in (".", "..") or "/" in name or "\\" in name or has_control(name):
        raise LinkadaptError(
            f"invalid study name {name!r}: use letters, digits and -_.=, not '.', '..', "
            "separators or control characters"
        )
    root = Path(results).resolve()
    if (root / name).resolve().parent != root:
        raise LinkadaptError(f"study name {name!r} leaves the results folder {root}")


#: Keys whose change would mix incomparable trials in one study.
#: The sampler is locked too: a resume with another sampler would silently change how the
#: remaining trials are drawn, and ``random`` promises trial n's parameters from (seed, n).
_LOCKED = ("algo", "preset", "space", "scenario", "fixed_w1", "seed", "sampler")


def _check_metadata(stored: dict[str, Any], wanted: dict[str, Any], name: str) -> None:
    diffs = []
    for key in _LOCKED:
        if key == "sampler" and key not in stored:  # a study made before the sampler was locked
            continue
        a, b = stored.get(key), wanted.get(key)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            sub = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
            diffs.append(f"{key} ({', '.join(f'{k}: {a.get(k)} -> {b.get(k)}' for k in sub)})")
        else:
            diffs.append(f"{key} ({a} -> {b})")
    if diffs:
        raise LinkadaptError(
            f"study '{name}' exists with a different {'; '.join(diffs)}; "
            "resume with the original settings or choose another --study"
        )


#: Errors of the machine, not of the trial: the next trial would fail the same way.
_FATAL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)


def _fail_stale(study: optuna.Study) -> None:
    """Fail trials whose heartbeat stopped (Optuna's mechanism; marked experimental there)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)


def _host_tag() -> str:
    return f"{host_name()}:{os.getpid()}"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _live_states(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    return with_retries(
        lambda: study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.RUNNING))
    )


def count_states(study: optuna.Study) -> dict[str, int]:
    trials = with_retries(lambda: study.get_trials(deepcopy=False))
    out = {s.name.lower(): 0 for s in TrialState}
    feasible = 0
    for t in trials:
        out[t.state.name.lower()] += 1
        if t.state == TrialState.COMPLETE and t.constraints and all(
            v <= 0 for v in t.constraints.values()
        ):
            feasible += 1
    out["feasible"] = feasible
    return out


def reap_dead_workers(study: optuna.Study, orphan_after: float | None = None) -> list[int]:
    """Fail RUNNING trials of dead worker processes on this host and re-queue their configs.

    Heartbeats catch dead workers on any host after the grace period; this catches those on
    this host at once (a killed ``linkadapt run`` followed by a resume). With ``orphan_after``
    it also fails trials that carry no worker tag that many seconds after they started: a worker
    killed between ``ask`` and tagging its trial (and before its first heartbeat) leaves such a
    trial, which would otherwise stay RUNNING, and hold a slot of the study, forever.
    """
    host = host_name()
    reaped = []
    retry = retry_callback()
    now = datetime.datetime.now()
    for t in with_retries(lambda: study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))):
        tag = str(t.user_attrs.get("worker", ""))
        h, _, pid = tag.rpartition(":")
        beat = t.user_attrs.get(HEARTBEAT_ATTR)
        if not tag and orphan_after is not None and t.datetime_start is not None \
                and (now - t.datetime_start).total_seconds() > orphan_after:
            reason = "its worker vanished before tagging it"
        elif isinstance(beat, int | float) and orphan_after is not None \
                and time.time() - beat > orphan_after:
            reason = f"worker {tag} stopped its heartbeat"
        elif h != host or not pid.isdigit() or _pid_alive(int(pid)):
            continue
        else:
            reason = f"worker {tag} died"
        storage = study._storage
        try:
            storage.set_trial_user_attr(t._trial_id, "fail_reason", reason)
            if storage.set_trial_state_values(t._trial_id, state=TrialState.FAIL):
                retry(study, storage.get_trial(t._trial_id))
                reaped.append(t.number)
        except optuna.exceptions.UpdateFinishedTrialError:
            pass
    return reaped


def requeue_lost_retries(study: optuna.Study) -> list[int]:
    """Re-queue interrupted trials whose re-queue never happened.

    A second Ctrl-C (or a kill) during the bookkeeping of the first can leave a trial FAIL
    with no ``fail_reason`` (or ``interrupted``) and no retry: its configuration would be
    lost. Trials that failed for a reason of their own are not retried.
    """
    trials = with_retries(lambda: study.get_trials(deepcopy=False))
    retried = {t.user_attrs.get("retry_of") for t in trials}
    retry, out = retry_callback(), []
    for t in trials:
        reason = t.user_attrs.get("fail_reason")
        if t.state == TrialState.FAIL and t.params and t.number not in retried \
                and reason in (None, "interrupted") and not t.user_attrs.get("surplus"):
            retry(study, t)
            out.append(t.number)
    return out


def _clean_partials(folder: Path, study: optuna.Study | None = None) -> None:
    """Remove partial artifact folders nobody will finish.

    Those of dead processes on this host, and (on any host) those of trials that are no longer
    RUNNING in ``study``: a live process on another host keeps its partial folder.
    """
    import shutil

    if not folder.is_dir():
        return
    running = None
    if study is not None:
        running = {t.number for t in with_retries(
            lambda: study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)))}
    for p in folder.glob(PARTIAL_GLOB):
        host, pid = parse_partial(p.name)
        number = p.name[len(".trial-"):].partition(".partial-")[0]
        dead_here = host in (None, host_name()) and pid is not None and not _pid_alive(pid)
        finished = running is not None and number.isdigit() and int(number) not in running
        if dead_here or finished:
            shutil.rmtree(p, ignore_errors=True)


def open_study(cfg: StudyConfig, create: bool = True) -> optuna.Study:
    storage = open_storage(cfg.storage, cfg.heartbeat_interval, cfg.grace_period)
    name = cfg.study_name
    wanted = cfg.metadata()
    sampler = make_sampler(cfg.sampler, cfg.seed)
    existing = {s.study_name for s in with_retries(lambda: optuna.get_all_study_summaries(storage))}
    if name in existing:
        study = optuna.load_study(study_name=name, storage=storage, sampler=sampler)
        stored = study.user_attrs.get("linkadapt")
        deadline = time.monotonic() + 2
        while stored is None and time.monotonic() < deadline:  # its creator may be mid-way
            time.sleep(0.2)
            stored = study.user_attrs.get("linkadapt")
        if stored is None:
            if with_retries(lambda: study.get_trials(deepcopy=False)):
                raise LinkadaptError(
                    f"study '{name}' in {redact(cfg.storage)} is not a linkadapt study; "
                    f"choose another --study or remove it with `linkadapt delete --study {name}`"
                )
            # Half-made: created by a run killed before it wrote the metadata. Complete it.
            _write_metadata(study, wanted)
            stored = study.user_attrs.get("linkadapt")
        _check_metadata(stored, wanted, name)
        return study
    if not create:
        raise LinkadaptError(f"no study '{name}' in {redact(cfg.storage)}")
    study = with_retries(lambda: optuna.create_study(
        study_name=name, storage=storage, sampler=sampler,
        directions=["minimize", "minimize"], load_if_exists=True,
    ))
    if "linkadapt" not in study.user_attrs:
        _write_metadata(study, wanted)
    _check_metadata(study.user_attrs["linkadapt"], wanted, name)
    return study


#: The objectives' names, as Optuna's dashboard and ``optuna.visualization`` show them.
METRIC_NAMES = ["f1", "energy_fraction"]
#: Metadata keys also stored as plain study attributes, for filtering in other tools.
_PLAIN_KEYS = ("algo", "seed", "space", "fixed_w1")


def _write_metadata(study: optuna.Study, wanted: dict[str, Any]) -> None:
    """Metric names and plain filter keys first, the ``linkadapt`` metadata last: a study
    holding that key is complete, one without it and without trials is half-made."""
    with warnings.catch_warnings():  # marked experimental in Optuna 5.1
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        with_retries(lambda: study.set_metric_names(METRIC_NAMES))
    for key in _PLAIN_KEYS:
        with_retries(lambda k=key: study.set_user_attr(k, wanted.get(k)))
    with_retries(lambda: study.set_user_attr("preset", wanted["preset"]["name"]))
    with_retries(lambda: study.set_user_attr("linkadapt", wanted))


def _check_results_writable(root: Path) -> None:
    try:
        root.mkdir(parents=True, exist_ok=True)
        probe = root / f".write-probe-{os.getpid()}"
        probe.write_text("ok")
        probe.unlink()
    except OSError as e:
        raise LinkadaptError(f"results folder {root} is not writable ({e.strerror})") from None


class _Objective:
    """The per-trial body of Algorithm 1, bound to one study and worker."""

    def __init__(self, cfg: StudyConfig, study: optuna.Study) -> None:
        self.cfg, self.study = cfg, study
        self.spec = get_algo(cfg.algo)
        self.preset = cfg.resolved_preset()
        self.test_seeds = tuple(episode_seeds(cfg.seed, self.preset.test_episodes, TEST_STREAM))
        self.folder = Path(cfg.results) / cfg.study_name
        self.current: int | None = None  # storage id of the trial being run

    def _reserved(self, trial: optuna.Trial) -> bool:
        ahead = [t for t in _live_states(self.study) if t._trial_id < trial._trial_id]
        return len(ahead) < self.cfg.target

    def __call__(self, trial: optuna.Trial) -> tuple[float, float]:
        t_start = time.perf_counter()
        if not self._reserved(trial):
            trial.set_user_attr("surplus", True)
            raise optuna.TrialPruned("surplus: the study already has its trials in flight")
        self.current = trial._trial_id
        trial.set_user_attr("worker", _host_tag())
        cfg, spec = self.cfg, self.spec
        scenario = cfg.scenario
        params: dict[str, float] = {}
        steps = self.preset.train_episodes * scenario.episode_slots
        if spec.kind == "reference":
            w1 = scenario.w1
            sw = spec.sweep
            if sw:
                params[sw.name] = trial.suggest_float(sw.name, sw.low, sw.high, log=sw.log)
        else:
            sw = spec.sweep
            w1 = cfg.w1 if cfg.w1 is not None else trial.suggest_float("w1", sw.low, sw.high)
        hp = hyperparameters(spec, cfg.space, trial, steps)
        train_seed = int(np.random.SeedSequence(cfg.seed, spawn_key=(TRAIN_STREAM, trial.number))
                         .generate_state(1)[0])
        tspec = TrialSpec(spec, scenario.replace(w1=w1), self.preset.train_episodes,
                          self.test_seeds, train_seed, hp, params)
        artifact_dir = self.folder / f"trial-{trial.number}"
        meta = {"study": cfg.study_name, "number": trial.number, "algo": spec.name,
                "kind": spec.kind, "scenario": tspec.scenario.to_dict(), "params": params,
                "hyperparameters": hp, "train_seed": train_seed, "w1": w1,
                "storage": recorded_url(cfg.storage)}
        beat = _JournalHeartbeat(self.study, trial._trial_id, cfg.heartbeat_interval) \
            if is_journal(cfg.storage) else None
        try:
            out = run_trial(tspec, artifact_dir, meta)
        except KeyboardInterrupt:
            trial.set_user_attr("fail_reason", "interrupted")
            raise
        except Exception as e:
            msg = str(e).strip().splitlines()
            trial.set_user_attr("fail_reason", f"{type(e).__name__}: {msg[0] if msg else ''}")
            if isinstance(e, OSError) and e.errno in _FATAL_ERRNOS:
                trial.set_user_attr("fatal", True)  # disk full etc.: stop, re-queue, resume
            raise
        finally:
            if beat is not None:
                beat.stop()
        attrs = out.user_attrs()
        attrs.update(w1=w1, seed=train_seed, artifact_dir=str(artifact_dir.absolute()),
                     artifact_sha256=out.sha256)
        for k, v in attrs.items():
            trial.set_user_attr(k, v)
        s = out.result.summary
        trial.set_constraint(
            AVAILABILITY, scenario.feasible_fraction - s["feasible_episode_fraction"]
        )
        # Last, so that it includes the storage writes above.
        trial.set_user_attr("wall_seconds", time.perf_counter() - t_start)
        return s["f1"], s["energy_fraction"]


#: User attribute of a journal trial's heartbeat (seconds since the epoch, by its host's clock).
HEARTBEAT_ATTR = "heartbeat"


class _JournalHeartbeat:
    """Heartbeats for journal storages, which have none of their own (RDB storages do).

    While a trial runs, a thread stores the time every ``interval`` seconds as a user
    attribute; any worker on any host fails a RUNNING trial whose last beat is older than the
    grace period (``reap_dead_workers``), so a trial killed on another host is re-queued instead
    of holding the study's last slot for ever. It relies on the hosts' clocks agreeing (NTP).
    """

    def __init__(self, study: optuna.Study, trial_id: int, interval: float) -> None:
        self.study, self.trial_id, self.interval = study, trial_id, interval
        self._stop = threading.Event()
        self._beat()
        self._thread = threading.Thread(target=self._run, name="linkadapt-heartbeat",
                                        daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        with contextlib.suppress(optuna.exceptions.UpdateFinishedTrialError):
            self.study._storage.set_trial_user_attr(self.trial_id, HEARTBEAT_ATTR, time.time())

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self._beat()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


@dataclass
class WorkerReport:
    completed: int = 0
    failed: int = 0
    interrupted: bool = False


def _prepare_sb3() -> None:
    """One torch thread per worker; import SB3 here so no trial pays for it."""
    import torch

    torch.set_num_threads(1)
    from . import _sb3  # noqa: F401


def run_worker(cfg: StudyConfig, on_trial: Any = None) -> WorkerReport:
    """One worker: run trials until the study has ``cfg.target`` complete ones."""
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    if get_algo(cfg.algo).kind == "sb3":
        _prepare_sb3()
    study = open_study(cfg)
    objective = _Objective(cfg, study)
    report = WorkerReport()
    consecutive_failures = 0
    while True:
        counts = [t.state for t in _live_states(study)]
        complete = counts.count(TrialState.COMPLETE)
        if complete >= cfg.target:
            return report
        if len(counts) >= cfg.target:  # all remaining slots are in flight elsewhere
            _fail_stale(study)
            reap_dead_workers(study, orphan_after=cfg.grace_period)
            time.sleep(0.2)
            continue
        finished: list[optuna.trial.FrozenTrial] = []
        try:
            study.optimize(objective, n_trials=1, catch=(Exception,), gc_after_trial=False,
                           callbacks=[_Collect(finished)])
        except KeyboardInterrupt:
            _requeue_interrupted(study, objective.current)
            report.interrupted = True
            return report
        if not finished:
            continue
        last = finished[-1]
        _seal(objective.folder, last)
        if last.state == TrialState.COMPLETE:
            report.completed += 1
            consecutive_failures = 0
        elif last.state == TrialState.FAIL:
            report.failed += 1
            consecutive_failures += 1
            if last.user_attrs.get("fatal"):
                retry_callback()(study, last)
                raise LinkadaptError(
                    f"trial {last.number} failed: {last.user_attrs.get('fail_reason')}; "
                    "its configuration is re-queued: fix the cause and run the same command"
                )
            if consecutive_failures >= cfg.max_failures:
                reason = last.user_attrs.get("fail_reason", "unknown")
                raise LinkadaptError(
                    f"{consecutive_failures} trials failed in a row, giving up (last: {reason})"
                )
        if on_trial is not None:
            on_trial(last)


def _seal(folder: Path, trial: optuna.trial.FrozenTrial) -> None:
    """Mark a COMPLETE trial's folder as such; set a failed trial's folder aside."""
    path = folder / f"trial-{trial.number}"
    if trial.state == TrialState.COMPLETE:
        seal_complete(path)
    elif trial.state == TrialState.FAIL:
        set_aside(path)


def seal_folders(study: optuna.Study, folder: Path) -> None:
    """Bring every ``trial-N/`` in line with the storage (a worker may have died in between):
    COMPLETE trials get their marker, folders of FAIL or unknown trials are set aside."""
    if not folder.is_dir():
        return
    states = {t.number: t.state for t in with_retries(lambda: study.get_trials(deepcopy=False))}
    for p in folder.glob("trial-*"):
        number = p.name[len("trial-"):]
        if not p.is_dir() or not number.isdigit():
            continue
        state = states.get(int(number))
        if state == TrialState.COMPLETE:
            seal_complete(p)
        elif state != TrialState.RUNNING and state != TrialState.WAITING:
            set_aside(p)


class _Collect:
    """Optuna callback keeping the trials a worker finished."""

    def __init__(self, into: list[optuna.trial.FrozenTrial]) -> None:
        self.into = into

    def __call__(self, study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
        self.into.append(trial)


def _requeue_interrupted(study: optuna.Study, trial_id: int | None) -> None:
    """Re-queue the configuration of the trial an interrupt cut short (once it is FAIL)."""
    if trial_id is None:
        return
    storage = study._storage
    t = with_retries(lambda: storage.get_trial(trial_id))
    if t.state == TrialState.RUNNING:  # interrupted outside Optuna's bookkeeping
        storage.set_trial_user_attr(trial_id, "fail_reason", "interrupted")
        storage.set_trial_state_values(trial_id, state=TrialState.FAIL)
        t = storage.get_trial(trial_id)
    if t.state == TrialState.FAIL:
        retry_callback()(study, t)


def _first_interrupt_only(signum: int, frame: Any) -> None:
    """SIGINT in a worker: raise once, ignore the repeats (terminal + parent both send one)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def _watch_parent(parent: int, period: float = 1.0) -> None:
    """Interrupt this worker when ``parent`` (the ``linkadapt run`` process) is gone.

    A SIGKILLed parent cannot tell its loky workers to stop; reparented to PID 1 they would
    finish the study on their own and stay alive. Polling the parent PID is portable (no
    ``prctl``) and costs nothing; the worker's trial then fails and is re-queued as on Ctrl-C.
    """

    def watch() -> None:
        while True:
            time.sleep(period)
            if os.getppid() != parent and not _pid_alive(parent):
                break
        os.kill(os.getpid(), signal.SIGINT)  # fail and re-queue the running trial
        _WORKER_DONE.wait(60)  # its bookkeeping, then leave: nobody will send more work
        os._exit(1)

    if not _WATCHING.is_set():  # loky reuses a worker for later calls: one watcher is enough
        _WATCHING.set()
        threading.Thread(target=watch, name="linkadapt-parent-watch", daemon=True).start()


_WATCHING = threading.Event()
_WORKER_DONE = threading.Event()


def _worker_entry(cfg: StudyConfig, parent: int | None = None) -> WorkerReport:
    signal.signal(signal.SIGINT, _first_interrupt_only)
    if parent is not None:
        _WORKER_DONE.clear()
        _watch_parent(parent)
    try:
        return run_worker(dataclasses.replace(cfg, progress=False))
    except KeyboardInterrupt:  # between trials: nothing in flight to record
        return WorkerReport(interrupted=True)
    finally:
        _WORKER_DONE.set()


@dataclass
class StudyResult:
    name: str
    counts: dict[str, int]
    interrupted: bool = False
    reports: list[WorkerReport] = field(default_factory=list)


def run_study(cfg: StudyConfig) -> StudyResult:
    """Run (or resume) the study until ``cfg.target`` trials are complete."""
    cfg.validate()
    _check_results_writable(Path(cfg.results))
    study = open_study(cfg)
    _fail_stale(study)
    reap_dead_workers(study, orphan_after=cfg.grace_period)
    _clean_partials(Path(cfg.results) / cfg.study_name, study)
    requeue_lost_retries(study)
    seal_folders(study, Path(cfg.results) / cfg.study_name)
    bar = _Progress(cfg, study) if cfg.progress else None
    reports: list[WorkerReport] = []
    interrupted = False
    # No more workers than trials left: an idle extra worker would only prune surplus trials.
    left = cfg.target - count_states(study)["complete"]
    if left > 0 and cfg.jobs > left:
        cfg = dataclasses.replace(cfg, jobs=left)
    try:
        if cfg.jobs == 1:
            reports.append(run_worker(cfg, on_trial=bar.update if bar else None))
            interrupted = reports[-1].interrupted
        else:
            reports, interrupted = _run_parallel(cfg, bar)
    finally:
        if bar:
            bar.update()
            bar.close()
    # Trials reaped while this run went on (another host's) may have left partial folders.
    _clean_partials(Path(cfg.results) / cfg.study_name, study)
    return StudyResult(cfg.study_name, count_states(study), interrupted, reports)


def _run_parallel(cfg: StudyConfig, bar: _Progress | None) -> tuple[list[WorkerReport], bool]:
    from joblib import Parallel, delayed

    parent = os.getpid()
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["reports"] = Parallel(n_jobs=cfg.jobs, backend="loky")(
                delayed(_worker_entry)(cfg, parent) for _ in range(cfg.jobs)
            )
        except BaseException as e:  # re-raised in the main thread
            box["error"] = e

    th = threading.Thread(target=target, daemon=True)
    th.start()
    try:
        while th.is_alive():
            th.join(timeout=2.0)
            if bar:
                bar.update()
    except KeyboardInterrupt:
        _interrupt_children()
        th.join(timeout=60)  # workers record their trials as FAIL, re-queue them and return
        reap_dead_workers(optuna.load_study(study_name=cfg.study_name, storage=open_storage(
            cfg.storage, cfg.heartbeat_interval, cfg.grace_period)))
        return box.get("reports", []), True
    if "error" in box:
        err = box["error"]
        if isinstance(err, LinkadaptError):
            raise err
        msg = redact(str(err).strip().splitlines()[0] if str(err).strip() else "")
        raise LinkadaptError(f"a worker failed: {type(err).__name__}: {msg}") from None
    return box["reports"], any(r.interrupted for r in box["reports"])


def _interrupt_children() -> None:
    """Send SIGINT to this process's worker processes so they fail and re-queue cleanly."""
    me = os.getpid()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmdline = (stat.parent / "cmdline").read_bytes()
            if int(fields[1]) == me and b"LokyProcess" in cmdline:  # not loky's tracker
                os.kill(int(stat.parent.name), signal.SIGINT)
        except (OSError, ValueError, IndexError):
            continue


class _Progress:
    """tqdm bar: complete/target, feasible so far, failures, ETA."""

    def __init__(self, cfg: StudyConfig, study: optuna.Study) -> None:
        from tqdm import tqdm

        self.study, self.target = study, cfg.target
        c = count_states(study)
        self.bar = tqdm(total=self.target, initial=min(c["complete"], self.target),
                        desc=cfg.study_name, unit="trial", dynamic_ncols=True)
        self._show(c)

    def _show(self, c: dict[str, int]) -> None:
        self.bar.set_postfix(feasible=c["feasible"], running=c["running"], failed=c["fail"])

    def update(self, *_: Any) -> None:
        c = count_states(self.study)
        n = min(c["complete"], self.target)
        if n > self.bar.n:
            self.bar.update(n - self.bar.n)
        self._show(c)

    def close(self) -> None:
        self.bar.close()
