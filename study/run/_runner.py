"""Algorithm 1 as a resumable Optuna study: ``run_study`` (library API of ``linkadapt run``).

Exactly ``trials`` trials complete, whatever the number of workers and hosts: after ``ask`` a
trial proceeds only if fewer than ``trials`` COMPLETE or RUNNING trials were created before it
(trial ids grow monotonically in every Optuna storage); a surplus trial is FAIL at once
(marked ``surplus``, never run), and its worker waits while the trials in flight finish, then
asks again if one of them failed.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import optuna
from optuna.trial import TrialState

from linkadapt.study.artifacts import claim_folder
from linkadapt.study.core import LinkadaptError, remove_if_empty
from linkadapt.study.storage import (
    AVAILABILITY,
    SURPLUS_ATTR,
    Dropped,
    count_states,
    dropped_configurations,
    redact,
    storage_file,
    storage_identity,
    study_token,
    trial_attrs,
)

from ._config import StudyConfig, check_study_name
from ._open import existing_study, open_study, version_note
from ._parallel import run_parallel
from ._progress import PROGRESS_DIR, ProgressBar
from ._recovery import joblib_folder, recover
from ._worker import WorkerReport, run_worker

__all__ = ["AVAILABILITY", "StudyConfig", "StudyResult", "check_study_name", "count_states",
           "open_study", "run_study"]


def _check_results_writable(root: Path) -> None:
    """Refuse a results folder that cannot be written, creating nothing: the probe goes into
    the deepest folder that exists already (the folders below it are made once the storage
    has opened, by the claim)."""
    base = root
    while not base.exists() and base != base.parent:
        base = base.parent
    try:
        if not base.is_dir():
            raise NotADirectoryError(20, "Not a directory")
        probe = base / f".write-probe-{os.getpid()}"
        probe.write_text("ok")
        probe.unlink()
    except OSError as e:
        raise LinkadaptError(f"results folder {root} is not writable ({e.strerror})") from None


@dataclass
class StudyResult:
    name: str
    counts: dict[str, int]
    interrupted: bool = False
    reports: list[WorkerReport] = field(default_factory=list)
    #: configurations of the study that were re-queued as often as allowed and never ran
    dropped: list[Dropped] = field(default_factory=list)

    @property
    def timed_out(self) -> bool:
        """A worker stopped starting trials at ``timeout`` (resume with the same command)."""
        return any(r.timed_out for r in self.reports)


def _shared_agent(cfg: StudyConfig, study: object) -> None:
    """Build (or find, or wait for) the conditioned agent before any trial runs."""
    import sys

    import torch

    from linkadapt.study.agents import ensure_shared_agent

    bar = None

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            from tqdm import tqdm

            bar = tqdm(total=total, desc=f"{cfg.study_name} shared agent", unit="step",
                       unit_scale=True, dynamic_ncols=True)
        bar.update(done - bar.n)

    def waiting(owner: str) -> None:
        print(f"waiting for the shared agent that {owner} is training", file=sys.stderr)

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one torch thread per worker process, as the trials use
    try:
        ensure_shared_agent(cfg, study, progress if cfg.progress else None, waiting)
    finally:
        torch.set_num_threads(threads)
        if bar is not None:
            bar.close()


class _Finished:
    """Calls ``callbacks(study, trial)`` once for each trial that finishes (COMPLETE or FAIL)
    after the run started, in this (the calling) process, whichever worker ran it."""

    def __init__(self, study: optuna.Study, callbacks: Sequence[Callback]) -> None:
        self.study, self.callbacks = study, list(callbacks)
        # no callbacks (the CLI): no storage query at all, at start or after each trial
        self.seen = {t.number for t in self._done()} if self.callbacks else set()

    def _done(self) -> list[optuna.trial.FrozenTrial]:
        return self.study.get_trials(deepcopy=False,
                                     states=(TrialState.COMPLETE, TrialState.FAIL))

    def __call__(self, *_: object) -> None:
        if not self.callbacks:
            return
        for t in sorted(self._done(), key=lambda x: x.number):
            if trial_attrs(t).get(SURPLUS_ATTR):  # a placeholder that never ran: not a trial
                self.seen.add(t.number)
                continue
            if t.number not in self.seen:
                self.seen.add(t.number)
                for cb in self.callbacks:
                    cb(self.study, t)


#: ``callback(study, trial)``, Optuna's form (``Study.optimize(callbacks=...)``).
Callback = Callable[[optuna.Study, optuna.trial.FrozenTrial], None]


def _tell(message: str) -> None:
    print(f"linkadapt: {message}", file=sys.stderr, flush=True)


def _open_and_claim(cfg: StudyConfig, folder: Path, notify: Callable[[str], None]
                    ) -> optuna.Study:
    """The run's study, opened (or created) once its results folder is known to be free for
    it, and the folder then claimed; what the user should know is told on the way."""
    # Before the study is opened (or created): a folder of another storage's study is refused
    # with nothing written, in either storage; the claim itself waits for the storage to open.
    identity = storage_identity(cfg.storage)
    before = existing_study(cfg)
    claim_folder(folder, cfg.study_name, identity, before.token, before.trials, write=False)
    if before.new_storage:
        notify(f"creating new storage {storage_file(cfg.storage) or redact(cfg.storage)}")
    study = open_study(cfg)
    note = version_note(study)
    if note:
        notify(note)
    claim_folder(folder, cfg.study_name, identity, study_token(study), before.trials)
    return study


def run_study(cfg: StudyConfig, callbacks: Sequence[Callback] = (),
              notify: Callable[[str], None] = _tell) -> StudyResult:
    """Run (or resume) the study until ``cfg.target`` trials are complete.

    ``callbacks``: called as Optuna's ``optimize(callbacks=...)`` are, ``cb(study, trial)``,
    once per trial that finishes during this run, in this process (with ``jobs`` > 1 too,
    within a few seconds of the trial's end). ``notify(line)`` is told what the user should
    know before the run goes on: a storage it creates (a typo in a path would otherwise make
    one silently), a study created by another linkadapt version (default: stderr).
    """
    cfg.validate()
    _check_results_writable(Path(cfg.results))
    folder = Path(cfg.results) / cfg.study_name
    study = _open_and_claim(cfg, folder, notify)
    recover(study, folder, cfg.grace_period)
    left = cfg.target - count_states(study)["complete"]
    if cfg.agent == "conditioned" and left > 0:
        _shared_agent(cfg, study)
    bar = ProgressBar(cfg, study) if cfg.progress else None
    finished = _Finished(study, callbacks)

    def on_trial(t: object = None) -> None:
        if bar:
            bar.update()
        finished()

    reports: list[WorkerReport] = []
    interrupted = False
    # No more workers than trials left: an idle extra worker would only make surplus trials.
    if left > 0 and cfg.jobs > left:
        cfg = dataclasses.replace(cfg, jobs=left)
    try:
        if cfg.jobs == 1:
            ticker = bar.start_ticker() if bar else None
            try:
                reports.append(run_worker(cfg, on_trial=on_trial))
            finally:
                if ticker is not None:
                    ticker.set()
            interrupted = reports[-1].interrupted
        else:
            reports, interrupted = run_parallel(cfg, bar, on_poll=finished)
    finally:
        if bar:
            bar.close()
    finished()  # the last trials of the parallel workers
    # Trials reaped while this run went on (by heartbeat, or another host's) may have left
    # partial folders, or a complete-looking folder of a trial that is FAIL in the storage.
    recover(study, folder, cfg.grace_period)
    for scratch in (folder / PROGRESS_DIR, joblib_folder(folder)):  # no empty folder left
        remove_if_empty(scratch)
    return StudyResult(cfg.study_name, count_states(study), interrupted, reports,
                       dropped_configurations(study.get_trials(deepcopy=False)))
