"""``--jobs N``: N worker processes (joblib/loky) on this machine, with clean Ctrl-C and a
watch on the parent, so no worker outlives a killed ``linkadapt run``."""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import optuna

from linkadapt.study.core import LinkadaptError, pid_alive, remove_if_empty
from linkadapt.study.storage import open_storage, redact

from ._config import StudyConfig
from ._progress import ProgressBar
from ._recovery import joblib_folder, reap_dead_workers
from ._worker import WorkerReport, quiet_worker_process, run_worker

_INTERRUPTED = threading.Event()


def _first_interrupt_only(signum: int, frame: Any) -> None:
    """SIGINT in a worker: raise once, ignore the repeats (terminal + parent both send one).

    A flag, not ``signal.signal(SIGINT, SIG_IGN)`` here: re-installing a handler while the
    second SIGINT is pending makes CPython raise "Signal 2 ignored due to race condition"
    (an OSError with a traceback) from inside the handler (seen under load).
    """
    if _INTERRUPTED.is_set():
        return
    _INTERRUPTED.set()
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
            if os.getppid() != parent and not pid_alive(parent):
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
    _INTERRUPTED.clear()  # loky reuses a worker process for later calls
    signal.signal(signal.SIGINT, _first_interrupt_only)
    quiet_worker_process()
    if parent is not None:
        _WORKER_DONE.clear()
        _watch_parent(parent)
    try:
        return run_worker(dataclasses.replace(cfg, progress=False))
    except KeyboardInterrupt:  # between trials: nothing in flight to record
        return WorkerReport(interrupted=True)
    finally:
        _WORKER_DONE.set()


def run_parallel(cfg: StudyConfig, bar: ProgressBar | None,
                 on_poll: Any = None) -> tuple[list[WorkerReport], bool]:
    """``cfg.jobs`` workers; ``on_poll()`` runs in this process every poll (the callbacks)."""
    from joblib import Parallel, delayed

    parent = os.getpid()
    box: dict[str, Any] = {}
    # joblib's temporary folder in the study's own folder, not /dev/shm: a killed run (SIGKILL
    # reaches no cleanup) leaves it where the next run on this host removes it (recover()).
    scratch = joblib_folder(Path(cfg.results) / cfg.study_name)
    scratch.mkdir(parents=True, exist_ok=True)

    # Set when the workers have all returned. Not Thread.join: a join that a Ctrl-C interrupts
    # leaves the thread marked stopped on CPython 3.11 while it still runs, so the run's last
    # line counted the workers' trials before they had recorded them as failed.
    done = threading.Event()

    def target() -> None:
        try:
            box["reports"] = Parallel(n_jobs=cfg.jobs, backend="loky", temp_folder=str(scratch),
                                      max_nbytes=None)(
                delayed(_worker_entry)(cfg, parent) for _ in range(cfg.jobs)
            )
        except BaseException as e:  # re-raised in the main thread
            box["error"] = e
        finally:
            done.set()

    threading.Thread(target=target, daemon=True).start()
    try:
        while True:
            over = done.wait(timeout=2.0)
            if bar:
                bar.update()
            if on_poll is not None:
                try:
                    on_poll()
                except BaseException:  # a user's callback failed: stop the workers cleanly
                    _interrupt_children()
                    done.wait(timeout=60)
                    raise
            if over:
                break
    except KeyboardInterrupt:
        _interrupt_children()
        done.wait(timeout=60)  # workers record their trials as FAIL, re-queue them and return
        reap_dead_workers(optuna.load_study(study_name=cfg.study_name, storage=open_storage(
            cfg.storage, cfg.heartbeat_interval, cfg.grace_period)))
        return box.get("reports", []), True
    finally:
        remove_if_empty(scratch)
    if "error" in box:
        err = box["error"]
        if isinstance(err, LinkadaptError):
            raise err
        msg = redact(str(err).strip().splitlines()[0] if str(err).strip() else "")
        raise LinkadaptError(f"a worker failed: {type(err).__name__}: {msg}") from None
    return box["reports"], any(r.interrupted for r in box["reports"])


def _interrupt_children() -> None:
    """Send SIGINT to this process's worker processes so they fail and re-queue cleanly.

    loky's workers are multiprocessing children of this process (its resource tracker is not
    one), so the portable ``active_children`` finds them.
    """
    for child in multiprocessing.active_children():
        if child.pid is not None and child.pid != os.getpid():
            try:
                os.kill(child.pid, signal.SIGINT)
            except ProcessLookupError:
                continue
