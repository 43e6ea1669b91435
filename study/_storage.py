"""Optuna storages: the embedded SQLite default, any RDB URL, and journal files (``*.log``).

RDB storages get heartbeats, so a vanished worker's trial is failed within
``grace_period`` seconds and its configuration re-queued (:func:`retry_callback`). Transient
database errors (a locked SQLite file, a dropped PostgreSQL connection, a deadlock) are retried
with back-off by every storage call a worker makes (:class:`RetryingRDBStorage`). Passwords in
URLs are never printed: use :func:`redact`.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import random
import re
import socket
import sqlite3
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import optuna
from optuna.storages import BaseStorage, JournalStorage, RDBStorage
from optuna.storages import RetryHeartbeatStaleTrialCallback as _Retry
from optuna.storages.journal import JournalFileBackend, JournalFileOpenLock
from optuna.trial import FrozenTrial, TrialState

from ._errors import LinkadaptError

# Heartbeats and the retry callback are marked experimental; they are the documented mechanism.
warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)

DEFAULT_STORAGE = "sqlite:///results/studies.db"
T = TypeVar("T")

# The password runs to the *last* "@" of the URL token, so one holding "@" is hidden whole.
_PASSWORD = re.compile(r"(?P<head>[a-zA-Z][\w+.-]*://[^:/@\s]*:)(?P<pw>\S*)(?P<tail>@)")
_QUERY_PASSWORD = re.compile(r"(?P<head>[?&]password=)(?P<pw>[^&\s'\"]*)", re.IGNORECASE)



def redact(text: str) -> str:
    """Replace every password in ``scheme://user:password@host`` URLs inside ``text``."""
    text = _PASSWORD.sub(lambda m: f"{m['head']}***{m['tail']}", str(text))
    return _QUERY_PASSWORD.sub(lambda m: f"{m['head']}***", text)


def host_name() -> str:
    """This machine's name in worker tags; ``LINKADAPT_HOSTNAME`` overrides it.

    Set it when several machines share one host name (containers, cloned VMs): the reaper of
    dead workers trusts a tag ``HOST:PID`` only on the host that wrote it.
    """
    return os.environ.get("LINKADAPT_HOSTNAME", "").strip() or socket.gethostname()


def is_journal(url: str) -> bool:
    return "://" not in url and url.endswith(".log")


class RequeueCallback(_Retry):
    """Re-queue a dead worker's trial configuration (same params) as a WAITING trial.

    Unlike Optuna's callback it does not copy the dead attempt's user attributes (worker tag,
    fail reason, metrics): a worker that later picks the retry must not look dead to the reaper,
    and a completed retry must not carry the failure of the attempt before it.
    """

    def __call__(self, study: optuna.Study, trial: FrozenTrial) -> None:
        system_attrs: dict[str, Any] = {
            "failed_trial": trial.number,
            **{k: v for k, v in trial.system_attrs.items() if k != "constraints"},
        }
        system_attrs["retry_history"] = [*trial.system_attrs.get("retry_history", []),
                                         trial.number]
        if self._max_retry is not None and self._max_retry < len(system_attrs["retry_history"]):
            return
        # A trial failed by two paths (heartbeat and reaper) is still re-queued once.
        if any(t.user_attrs.get("retry_of") == trial.number
               for t in study.get_trials(deepcopy=False)):
            return
        study.add_trial(optuna.create_trial(  # Optuna retries trial creation itself
            state=TrialState.WAITING,
            params=trial.params,
            distributions=trial.distributions,
            user_attrs={"retry_of": trial.number},
            system_attrs=system_attrs,
        ))


def retry_callback() -> RequeueCallback:
    """Re-queue a dead worker's trial configuration, at most 3 times per trial."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return RequeueCallback(max_retry=3)


def _first_line(e: BaseException) -> str:
    text = str(getattr(e, "orig", None) or e).strip().splitlines()
    return redact(text[0] if text else type(e).__name__)


def _is_transient(e: BaseException) -> bool:
    """A database error worth retrying: locks, timeouts, dropped connections, deadlocks."""
    import sqlalchemy.exc as sa

    for err in (e, e.__cause__, e.__context__):
        if isinstance(err, (sa.OperationalError, sa.TimeoutError, sqlite3.OperationalError)):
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
            if i == attempts - 1 or not _is_transient(e):
                raise
            time.sleep(base_delay * 2**i * (0.5 + random.random()))
    raise AssertionError("unreachable")


def _retrying(name: str) -> Callable[..., Any]:
    base = getattr(RDBStorage, name)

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
):
    setattr(RetryingRDBStorage, _name, _retrying(_name))
del _name

_SCHEMA_RACE = re.compile(r"already exists|duplicate key|UNIQUE constraint|unique constraint",
                          re.IGNORECASE)


def _serialize_sqlite(engine: Any) -> None:
    """Make every SQLite transaction ``BEGIN IMMEDIATE``.

    Optuna's read-check-write updates (pop a WAITING trial, fail a stale one) rely on
    ``SELECT … FOR UPDATE``, which SQLite ignores, and pysqlite only opens a transaction at the
    first write. Two processes could then both "pop" one WAITING trial and run it twice. Taking
    the write lock when the transaction begins makes each such update atomic (SQLAlchemy's
    recipe for serializable SQLite).
    """
    from sqlalchemy import event

    @event.listens_for(engine, "connect")
    def _no_implicit_begin(dbapi_connection: Any, record: Any) -> None:
        dbapi_connection.isolation_level = None

    @event.listens_for(engine, "begin")
    def _begin_immediate(conn: Any) -> None:
        conn.exec_driver_sql("BEGIN IMMEDIATE")

    engine.dispose()  # connections made before the listeners would keep the old behaviour


def _driver_url(url: str) -> str:
    """Pick an installed PostgreSQL driver for a driver-less ``postgresql://`` URL.

    SQLAlchemy 2.1 maps ``postgresql://`` to psycopg 3; the test extra installs psycopg2.
    """
    scheme, sep, rest = url.partition("://")
    if scheme == "postgres":
        scheme = "postgresql"
    if scheme == "postgresql":
        if importlib.util.find_spec("psycopg") is not None:
            scheme = "postgresql+psycopg"
        elif importlib.util.find_spec("psycopg2") is not None:
            scheme = "postgresql+psycopg2"
        else:
            raise LinkadaptError(
                "PostgreSQL storage needs a driver: pip install psycopg2-binary (or psycopg)"
            )
    return f"{scheme}{sep}{rest}"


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
    scheme = url.partition("://")[0]
    if "://" not in url or not re.fullmatch(r"[a-zA-Z][\w+.-]*", scheme):
        raise LinkadaptError(
            f"malformed storage URL '{redact(url)}' (expected e.g. sqlite:///results/studies.db, "
            "postgresql://user@host/db or a path ending in .log)"
        )
    if heartbeat_interval < 1 or grace_period <= heartbeat_interval:
        raise LinkadaptError(
            f"need heartbeat interval >= 1 s and grace period > interval, got "
            f"{heartbeat_interval} s and {grace_period} s"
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
    elif url.startswith(("postgres", "mysql")):
        engine_kwargs["connect_args"] = {"connect_timeout": 10}
    driver_url = _driver_url(url)
    for attempt in range(5):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                storage = RetryingRDBStorage(
                    driver_url,
                    engine_kwargs=engine_kwargs,
                    heartbeat_interval=heartbeat_interval,
                    grace_period=grace_period,
                    heartbeat_stale_trial_callback=retry_callback(),
                )
            if url.startswith("sqlite:"):
                _serialize_sqlite(storage.engine)
            return storage
        except ImportError:
            raise LinkadaptError(
                f"cannot open storage {redact(url)}: no database driver for '{scheme}' is "
                "installed (PostgreSQL: pip install psycopg2-binary)"
            ) from None
        except Exception as e:  # sqlalchemy raises a zoo of types for bad/unreachable URLs
            # Workers started together race to create the schema: the losers see "table
            # exists" / "duplicate key"; the tables are there now, so opening again succeeds.
            if attempt < 4 and _SCHEMA_RACE.search(str(e)):
                time.sleep(0.2 + random.random())
                continue
            raise LinkadaptError(f"cannot open storage {redact(url)}: {_first_line(e)}") from None
    raise AssertionError("unreachable")
