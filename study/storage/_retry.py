"""The one retry mechanism of every storage call: :func:`with_retries`.

It is applied inside the storages :func:`open_storage` returns (:class:`RetryingRDBStorage`,
:class:`RetryingJournalStorage`), so callers never wrap a storage call themselves; only a whole
operation the storage cannot retry by itself (``optuna.create_study(load_if_exists=True)``,
a study's deletion) is wrapped where it is made.
"""

from __future__ import annotations

import errno
import functools
import random
import re
import sqlite3
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

from optuna.storages import JournalStorage, RDBStorage

from ._url import redact

T = TypeVar("T")


def _first_line(e: BaseException) -> str:
    text = str(getattr(e, "orig", None) or e).strip().splitlines()
    return redact(text[0] if text else type(e).__name__)


#: File errors a shared results folder can raise for a moment (an NFS server failing over).
_TRANSIENT_ERRNOS = (errno.EAGAIN, errno.EINTR, errno.EBUSY, errno.ESTALE)


def is_transient(e: BaseException) -> bool:
    """A storage error worth retrying: locks, timeouts, dropped connections, deadlocks, a
    journal file that is busy or stale for a moment; not one that no retry can mend (a
    mistyped database, role, password or host), which the driver also raises as an
    OperationalError."""
    import sqlalchemy.exc as sa

    if _PERMANENT.search(str(e)):
        return False
    for err in (e, e.__cause__, e.__context__):
        if isinstance(err, OSError) and err.errno in _TRANSIENT_ERRNOS:
            return True
        if isinstance(err, (sa.OperationalError, sa.TimeoutError, sqlite3.OperationalError)):
            return True
        # A connection dropped mid-transaction (pg_terminate_backend, a restarted server)
        # leaves the session needing a rollback; Optuna's next call opens a fresh session.
        if isinstance(err, sa.PendingRollbackError):
            return True
        if isinstance(err, sa.DBAPIError) and err.connection_invalidated:
            return True
    return False


def with_retries(fn: Callable[[], T], attempts: int = 6, base_delay: float = 0.2) -> T:
    """Call ``fn``, retrying transient storage errors with jittered exponential back-off.

    ``attempts`` = 6 and ``base_delay`` = 0.2 s give up after about 6 s of back-off
    (on top of SQLite's own 60 s lock timeout per attempt).
    """
    for i in range(attempts):
        try:
            return fn()
        except Exception as e:
            if i == attempts - 1 or not is_transient(e):
                raise
            time.sleep(base_delay * 2**i * (0.5 + random.random()))
    raise AssertionError("unreachable")


def _retrying(cls: type, name: str) -> Callable[..., Any]:
    base = getattr(cls, name)

    @functools.wraps(base)
    def method(self: RDBStorage, *args: Any, **kwargs: Any) -> Any:
        return with_retries(lambda: base(self, *args, **kwargs))

    return method


class RetryingRDBStorage(RDBStorage):
    """RDBStorage whose reads and idempotent writes retry transient errors.

    Trial creation is left to Optuna, which retries it itself under a row lock (a blind retry
    of a committed insert would add a phantom RUNNING trial). A heartbeat that failed once would
    otherwise kill the heartbeat thread, and a live trial would be failed as stale.
    """


for _name in (
    "get_all_studies", "get_study_id_from_name", "get_study_name_from_id",
    "get_study_directions", "get_study_user_attrs", "get_study_system_attrs",
    "set_study_user_attr", "set_study_system_attr", "get_trial", "get_all_trials",
    "get_trial_user_attrs", "get_trial_system_attrs", "get_trial_param",
    "get_trial_id_from_study_id_trial_number", "set_trial_param", "set_trial_user_attr",
    "set_trial_system_attr", "set_trial_intermediate_value", "set_trial_state_values",
    "record_heartbeat", "_get_stale_trial_ids",
    # Private methods that Optuna's _CachedStorage calls on its backend (checked against
    # Optuna 5.1): reads, and a parameter write that is idempotent.
    "_get_trials", "_get_best_trial_id", "_set_trial_param",
):
    setattr(RetryingRDBStorage, _name, _retrying(RDBStorage, _name))
del _name


class RetryingJournalStorage(JournalStorage):
    """JournalStorage whose reads retry transient file errors. Writes append a log record and
    are not retried: one that failed half-way may already be in the file.

    Its thread lock is re-entrant, so a check-and-write transaction (``_atomic``) can hold it
    around the storage's own reads and writes."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._thread_lock = threading.RLock()  # type: ignore[assignment]

    def __setstate__(self, state: dict[Any, Any]) -> None:  # a joblib worker's copy
        super().__setstate__(state)
        self._thread_lock = threading.RLock()  # type: ignore[assignment]


for _name in (
    "get_all_studies", "get_study_id_from_name", "get_study_name_from_id",
    "get_study_directions", "get_study_user_attrs", "get_study_system_attrs", "get_trial",
    "get_all_trials", "get_trial_id_from_study_id_trial_number",
):
    setattr(RetryingJournalStorage, _name, _retrying(JournalStorage, _name))
del _name


#: Errors that no retry can mend (a mistyped database, role, password or host): reported at
#: once instead of after seconds of back-off.
_PERMANENT = re.compile(r"does not exist|password authentication failed|no password supplied|"
                        r"could not translate host name|Name or service not known|invalid dsn",
                        re.IGNORECASE)
