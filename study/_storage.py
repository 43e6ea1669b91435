"""Optuna storages: the embedded SQLite default, any RDB URL, and journal files (``*.log``).

RDB storages get heartbeats, so a vanished worker's trial is failed within
``grace_period`` seconds and its configuration re-queued (Optuna's
``RetryHeartbeatStaleTrialCallback``). Passwords in URLs are never printed: use :func:`redact`.
"""

from __future__ import annotations

import re
import sqlite3
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import optuna
from optuna.storages import BaseStorage, JournalStorage, RDBStorage
from optuna.storages import RetryHeartbeatStaleTrialCallback as _Retry
from optuna.storages.journal import JournalFileBackend, JournalFileOpenLock

from ._errors import LinkadaptError

DEFAULT_STORAGE = "sqlite:///results/studies.db"
# Heartbeats and the retry callback are marked experimental; they are the documented mechanism.
warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
T = TypeVar("T")

_PASSWORD = re.compile(r"(?P<head>[a-zA-Z][\w+.-]*://[^:/@\s]*:)(?P<pw>[^@\s]*)(?P<tail>@)")


def redact(text: str) -> str:
    """Replace every password in ``scheme://user:password@host`` URLs inside ``text``."""
    return _PASSWORD.sub(lambda m: f"{m['head']}***{m['tail']}", str(text))


def is_journal(url: str) -> bool:
    return "://" not in url and url.endswith(".log")


def retry_callback() -> _Retry:
    """Re-queue a dead worker's trial configuration, at most 3 times per trial."""
    return _Retry(max_retry=3)


def _first_line(e: BaseException) -> str:
    text = str(getattr(e, "orig", None) or e).strip().splitlines()
    return redact(text[0] if text else type(e).__name__)


def open_storage(
    url: str, heartbeat_interval: int = 10, grace_period: int = 30
) -> BaseStorage:
    """Open (creating where needed) the storage at ``url``; one-line LinkadaptError on failure."""
    if not url or not isinstance(url, str):
        raise LinkadaptError("empty storage URL")
    if is_journal(url):
        path = Path(url)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            lock = JournalFileOpenLock(str(path))
            return JournalStorage(JournalFileBackend(str(path), lock_obj=lock))
        except OSError as e:
            raise LinkadaptError(f"cannot open journal storage {url}: {e.strerror}") from None
    if "://" not in url:
        raise LinkadaptError(
            f"malformed storage URL '{redact(url)}' (expected e.g. sqlite:///results/studies.db, "
            "postgresql://user@host/db or a path ending in .log)"
        )
    engine_kwargs: dict = {"pool_pre_ping": True}
    if url.startswith("sqlite:///"):
        db = Path(url[len("sqlite:///"):])
        try:
            db.parent.mkdir(parents=True, exist_ok=True)
            with sqlite3.connect(db, timeout=60) as con:  # WAL: readers never block the writer
                con.execute("PRAGMA journal_mode=WAL")
        except (OSError, sqlite3.Error) as e:
            raise LinkadaptError(f"cannot open SQLite storage {url}: {e}") from None
        engine_kwargs["connect_args"] = {"timeout": 60}
    elif url.startswith(("postgresql", "mysql")):
        engine_kwargs["connect_args"] = {"connect_timeout": 10}
    try:
        return RDBStorage(
            url,
            engine_kwargs=engine_kwargs,
            heartbeat_interval=heartbeat_interval,
            grace_period=grace_period,
            heartbeat_stale_trial_callback=retry_callback(),
        )
    except Exception as e:  # sqlalchemy raises a zoo of types for bad/unreachable URLs
        raise LinkadaptError(f"cannot open storage {redact(url)}: {_first_line(e)}") from None


_TRANSIENT = (optuna.exceptions.StorageInternalError,)


def with_retries(fn: Callable[[], T], attempts: int = 6, base_delay: float = 0.2) -> T:
    """Call ``fn``, retrying transient storage errors with exponential back-off."""
    import sqlalchemy.exc

    transient = (*_TRANSIENT, sqlalchemy.exc.OperationalError)
    for i in range(attempts):
        try:
            return fn()
        except transient:
            if i == attempts - 1:
                raise
            time.sleep(base_delay * 2**i)
    raise AssertionError("unreachable")
