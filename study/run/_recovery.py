"""Bringing a study back in line after crashes: dead workers, lost retries, stray folders.

Run at the start of every ``linkadapt run`` (and while a worker waits for the study's last
trials), so a resume never depends on how the previous run ended.
"""

from __future__ import annotations

import datetime
import os
import shutil
import time
import warnings
from pathlib import Path

import optuna
from optuna.trial import TrialState

from linkadapt.study.artifacts import PARTIAL_GLOB, parse_partial, seal
from linkadapt.study.core import LinkadaptError, host_name, pid_alive
from linkadapt.study.storage import (
    FAIL_REASON_ATTR,
    HEARTBEAT_ATTR,
    RETRY_OF_ATTR,
    SURPLUS_ATTR,
    WORKER_ATTR,
    fail_trial,
    retry_callback,
    trial_attrs,
)


def fail_stale(study: optuna.Study) -> None:
    """Fail trials whose heartbeat stopped (Optuna's mechanism; marked experimental there)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)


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
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        tag = str(trial_attrs(t).get(WORKER_ATTR, ""))
        h, _, pid = tag.rpartition(":")
        beat = trial_attrs(t).get(HEARTBEAT_ATTR)
        if not tag and orphan_after is not None and t.datetime_start is not None \
                and (now - t.datetime_start).total_seconds() > orphan_after:
            reason = "its worker vanished before tagging it"
        elif isinstance(beat, int | float) and orphan_after is not None \
                and time.time() - beat > orphan_after:
            reason = f"worker {tag} stopped its heartbeat"
        elif h != host or not pid.isdigit() or pid_alive(int(pid)):
            continue
        else:
            reason = f"worker {tag} died"
        failed = fail_trial(study, t, reason)
        if failed is not None:
            retry(study, failed)
            reaped.append(t.number)
    return reaped


def requeue_lost_retries(study: optuna.Study) -> list[int]:
    """Re-queue interrupted trials whose re-queue never happened.

    A second Ctrl-C (or a kill) during the bookkeeping of the first can leave a trial FAIL
    with no ``fail_reason`` (or ``interrupted``) and no retry: its configuration would be
    lost. Trials that failed for a reason of their own are not retried.
    """
    trials = study.get_trials(deepcopy=False)
    retried = {trial_attrs(t).get(RETRY_OF_ATTR) for t in trials}
    retry, out = retry_callback(), []
    for t in trials:
        reason = trial_attrs(t).get(FAIL_REASON_ATTR)
        if t.state == TrialState.FAIL and t.params and t.number not in retried \
                and reason in (None, "interrupted") and not trial_attrs(t).get(SURPLUS_ATTR):
            retry(study, t)
            out.append(t.number)
    return out


def clean_partials(folder: Path, study: optuna.Study | None = None) -> None:
    """Remove partial artifact folders nobody will finish.

    Those of dead processes on this host, and (on any host) those of trials that are no longer
    RUNNING in ``study``: a live process on another host keeps its partial folder.

    The folder is listed *before* the storage is read. A trial is RUNNING in the storage
    before its partial folder exists, so a state read afterwards covers every partial seen;
    read first, it would miss a trial another host started in between, and its folder would be
    removed while that host writes into it (leaving a placed trial without some of its files).
    """
    if not folder.is_dir():
        return
    partials = list(folder.glob(PARTIAL_GLOB))
    if not partials:
        return
    running = None
    if study is not None:
        running = _running(study)
    for p in partials:
        host, pid = parse_partial(p.name)
        number = p.name[len(".trial-"):].partition(".partial-")[0]
        dead_here = host in (None, host_name()) and pid is not None and not pid_alive(pid)
        finished = running is not None and number.isdigit() and int(number) not in running
        if dead_here or finished:
            shutil.rmtree(p, ignore_errors=True)


def _running(study: optuna.Study) -> set[int]:
    return {t.number for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))}


def clean_progress(folder: Path, study: optuna.Study) -> None:
    """Remove the progress files of trials that are no longer RUNNING (a killed worker's)."""
    from ._progress import PROGRESS_DIR

    files = list((folder / PROGRESS_DIR).glob("trial-*.json"))  # listed first: clean_partials
    if not files:
        return
    running = _running(study)
    for p in files:
        number = p.stem[len("trial-"):]
        if number.isdigit() and int(number) not in running:
            p.unlink(missing_ok=True)


def joblib_folder(folder: Path) -> Path:
    """Where ``--jobs N`` runs of this host keep joblib's temporary folders (PIDs are per host,
    and a results folder may be shared between hosts).

    loky's resource tracker sends the folder's path to its tracker process encoded as ASCII,
    so a path that is not ASCII (a study ``ét``, a results folder ``/x/ré``, a host name with
    an accent) fails every worker; such a run keeps the folder under the system's temporary
    directory instead, named by a hash of the path it stands for (ASCII, the same for every
    run of this study on this host, so recovery finds it)."""
    path = folder / f".joblib-{host_name()}"
    if str(path.absolute()).isascii():
        return path
    import hashlib
    import tempfile

    digest = hashlib.sha256(os.fsencode(path.absolute())).hexdigest()[:16]
    safe = Path(tempfile.gettempdir()) / f"linkadapt-joblib-{digest}"
    if not str(safe).isascii():  # a TMPDIR that is not ASCII itself
        raise LinkadaptError(f"--jobs needs an ASCII temporary folder (loky's limit), and "
                             f"both {path} and {safe} have other characters; set TMPDIR")
    return safe


def clean_joblib_folders(folder: Path) -> None:
    """Remove joblib temporary folders whose run is dead (``joblib_memmapping_folder_PID_…``)."""
    scratch = joblib_folder(folder)
    if not scratch.is_dir():
        return
    for p in scratch.iterdir():
        pid = p.name.removeprefix("joblib_memmapping_folder_").split("_")[0]
        if pid.isdigit() and not pid_alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)


def seal_folders(study: optuna.Study, folder: Path) -> None:
    """Bring every ``trial-N/`` in line with the storage (a worker may have died in between):
    COMPLETE trials get their marker, folders of FAIL or unknown trials are set aside.

    Listed before the storage is read, as in :func:`clean_partials`: a trial exists in the
    storage before its folder is placed, so it is never taken for an unknown one."""
    if not folder.is_dir():
        return
    folders = [p for p in folder.glob("trial-*")
               if p.is_dir() and p.name[len("trial-"):].isdigit()]
    if not folders:
        return
    states = {t.number: t.state for t in study.get_trials(deepcopy=False)}
    for p in folders:
        state = states.get(int(p.name[len("trial-"):]))
        if state not in (TrialState.RUNNING, TrialState.WAITING):
            seal(p, state == TrialState.COMPLETE)


def recover(study: optuna.Study, folder: Path, grace_period: float) -> None:
    """Bring ``study`` and its results ``folder`` back in line, whatever the last run's end:
    fail trials whose heartbeat stopped, fail and re-queue those of dead workers on this host,
    re-queue interrupted trials whose re-queue was lost, remove partial folders nobody will
    finish, and seal or set aside every ``trial-N/`` by its stored state. Idempotent: run
    before a study's workers start and again after they stop."""
    fail_stale(study)
    reap_dead_workers(study, orphan_after=grace_period)
    requeue_lost_retries(study)
    clean_partials(folder, study)
    clean_joblib_folders(folder)
    clean_progress(folder, study)
    seal_folders(study, folder)
