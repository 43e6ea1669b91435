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
import json
import os
import random
import re
import shutil
import socket
import sqlite3
import sys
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

DEFAULT_STORAGE = "sqlite:///results/studies.db"
T = TypeVar("T")

# Any ``user:password@host`` shape, with or without a well-formed ``scheme://`` before it
# (``postgresql:/u:pw@h``, ``postgresql//u:pw@h``): the password runs from the colon after the
# user to the last "@" before the host, so one holding "@" or an unencoded space is hidden
# whole. Over-redacting an odd message is harmless; printing a password is not.
_PASSWORD = re.compile(r"(?P<head>[\w.%+~-]+:)(?P<pw>[^/]*?)(?P<tail>@[^@/\s]*(?=[/\s:?]|$))")
_QUERY_PASSWORD = re.compile(r"(?P<head>[?&]password=)(?P<pw>[^&\s'\"]*)", re.IGNORECASE)


def redact(text: str) -> str:
    """Replace every password of a ``user:password@host`` shape inside ``text`` with ***."""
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
    """Re-queue a dead worker's trial configuration, at most :data:`MAX_RETRY` times."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return RequeueCallback(max_retry=MAX_RETRY)


class SafeJournalFileBackend(JournalFileBackend):
    """Optuna's journal file, which never appends after a torn record.

    A crash or a full disk can leave the last record without its newline. Optuna's reader
    skips such a tail, but its writer appends right after it, gluing the next record onto the
    torn bytes: from then on every read fails. Here, under the journal's own lock, a torn tail
    is cut back to the last complete record before each append; the cut bytes are kept in a
    ``FILE.torn-N`` copy of the whole file, and a one-line warning names it.
    """

    def append_logs(self, logs: list[dict[str, Any]]) -> None:
        from optuna.storages.journal._file import get_lock_file

        # The body of Optuna's append_logs (5.1), with the repair inside the same lock: calling
        # super() would take the lock again, and the journal's file lock is not re-entrant.
        with get_lock_file(self._lock):
            repair_torn_tail(Path(self._file_path))
            text = "\n".join(json.dumps(log, separators=(",", ":")) for log in logs) + "\n"
            with open(self._file_path, "ab") as f:
                f.write(text.encode("utf-8"))
                f.flush()
                os.fsync(f.fileno())


def repair_torn_tail(path: Path) -> Path | None:
    """Cut a torn last record off the journal at ``path``; return the backup, or None.

    Call it only under the journal's lock (no writer is mid-append then).
    """
    size = path.stat().st_size if path.exists() else 0
    if size == 0:
        return None
    with open(path, "rb+") as f:
        f.seek(size - 1)
        if f.read(1) == b"\n":
            return None
        keep = 0  # the offset after the last newline
        block = 1 << 16
        pos = size
        while pos > 0:
            start = max(0, pos - block)
            f.seek(start)
            chunk = f.read(pos - start)
            i = chunk.rfind(b"\n")
            if i >= 0:
                keep = start + i + 1
                break
            pos = start
        n = 0
        while Path(f"{path}.torn-{n}").exists():
            n += 1
        backup = Path(f"{path}.torn-{n}")
        f.seek(0)
        with open(backup, "wb") as b:
            shutil.copyfileobj(f, b)
            b.flush()
            os.fsync(b.fileno())
        f.truncate(keep)
        f.flush()
        os.fsync(f.fileno())
    print(f"linkadapt: warning: cut a torn last record ({size - keep} bytes) off journal {path}; "
          f"the file before the cut is kept as {backup}", file=sys.stderr)
    return backup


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
        storage.set_trial_user_attr(trial_id, "fail_reason", reason)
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


def _first_line(e: BaseException) -> str:
    text = str(getattr(e, "orig", None) or e).strip().splitlines()
    return redact(text[0] if text else type(e).__name__)


def _is_transient(e: BaseException) -> bool:
    """A database error worth retrying: locks, timeouts, dropped connections, deadlocks; not
    one that no retry can mend (a mistyped database, role, password or host), which the
    driver also raises as an OperationalError."""
    import sqlalchemy.exc as sa

    if _PERMANENT.search(str(e)):
        return False
    for err in (e, e.__cause__, e.__context__):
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
    # Private methods that Optuna's _CachedStorage calls on its backend (checked against
    # Optuna 5.1): reads, and a parameter write that is idempotent.
    "_get_trials", "_get_best_trial_id", "_set_trial_param",
):
    setattr(RetryingRDBStorage, _name, _retrying(_name))
del _name

_SCHEMA_RACE = re.compile(r"already exists|duplicate key|UNIQUE constraint|unique constraint",
                          re.IGNORECASE)
#: Errors that no retry can mend (a mistyped database, role, password or host): reported at
#: once instead of after seconds of back-off.
_PERMANENT = re.compile(r"does not exist|password authentication failed|no password supplied|"
                        r"could not translate host name|Name or service not known|invalid dsn",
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


def check_heartbeat(interval: int, grace_period: int) -> None:
    """Heartbeats every ``interval`` s, a trial failed after ``grace_period`` s without one."""
    if interval < 1 or grace_period <= interval:
        raise LinkadaptError(
            "need --heartbeat-interval >= 1 and --grace-period > --heartbeat-interval, got "
            f"{interval} and {grace_period}"
        )


def resolve_url(url: str) -> str:
    """``env:VAR`` → the URL in environment variable VAR, so no password need be in argv
    (where ``ps`` shows it); any other value is the URL itself."""
    if not url or not isinstance(url, str):
        raise LinkadaptError("empty storage URL")
    if url.startswith("env:"):
        var = url[len("env:"):]
        value = os.environ.get(var, "").strip()
        if not var or not value:
            raise LinkadaptError(f"--storage {url}: environment variable {var or '?'} is not set")
        return value
    return url


def recorded_url(url: str) -> str:
    """The storage URL as written into a trial's ``trial.json``: file paths made absolute (so
    ``evaluate --model`` finds the storage from any folder), passwords redacted."""
    if url.startswith("env:"):
        return url
    if is_journal(url):
        return str(Path(url).absolute())
    if url.startswith("sqlite:///") and not url.startswith("sqlite:////"):
        path, sep, query = url[len("sqlite:///"):].partition("?")
        return f"sqlite:///{Path(path).absolute()}{sep}{query}"
    return redact(url)


def sqlite_path(url: str) -> Path | None:
    """The database file of a ``sqlite:///PATH[?query]`` URL; None for any other URL.

    The query (``?timeout=5``) is not part of the file name. An in-memory database
    (``sqlite://``, ``sqlite:///:memory:``) is refused: a study must outlive its process.
    """
    if not url.startswith("sqlite:"):
        return None
    rest = url[len("sqlite:"):]
    if not rest.startswith("///"):
        raise LinkadaptError(
            f"in-memory or malformed SQLite URL '{redact(url)}': a study must outlive its "
            "process; use sqlite:///PATH (e.g. sqlite:///results/studies.db)"
        )
    path = rest[3:].split("?", 1)[0]
    if path in ("", ":memory:"):
        raise LinkadaptError(
            f"in-memory SQLite storage '{redact(url)}' would vanish with its process; "
            "use sqlite:///PATH"
        )
    return Path(path)


def open_storage(
    url: str, heartbeat_interval: int = 10, grace_period: int = 30, create: bool = True
) -> BaseStorage:
    """Open the storage at ``url``; one-line LinkadaptError on failure.

    Only ``create=True`` (``linkadapt run``) may create a SQLite or journal file; every other
    command refuses a storage that does not exist, naming the one it tried, so a mistyped path
    never leaves an empty database behind.
    """
    url = resolve_url(url)
    if is_journal(url):
        return _open_journal(url, create)
    scheme = url.partition("://")[0]
    if "://" not in url or not re.fullmatch(r"[a-zA-Z][\w+.-]*", scheme):
        raise LinkadaptError(
            f"malformed storage URL '{redact(url)}' (expected e.g. sqlite:///results/studies.db, "
            "postgresql://user@host/db or a path ending in .log)"
        )
    check_heartbeat(heartbeat_interval, grace_period)
    engine_kwargs: dict = {"pool_pre_ping": True}
    db = sqlite_path(url)
    if db is not None:
        _prepare_sqlite(db, url, create)
        engine_kwargs["connect_args"] = {"timeout": 60}
    elif url.startswith(("postgres", "mysql")):
        engine_kwargs["connect_args"] = {"connect_timeout": 10}
    return _open_rdb(url, engine_kwargs, heartbeat_interval, grace_period)


def _open_journal(url: str, create: bool) -> JournalStorage:
    path = Path(url)
    if not create and not path.is_file():
        raise LinkadaptError(f"no journal storage at {url} (run `linkadapt run` first)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        lock = JournalFileOpenLock(str(path))
        return JournalStorage(SafeJournalFileBackend(str(path), lock_obj=lock))
    except OSError as e:
        raise LinkadaptError(f"cannot open journal storage {url}: {e.strerror}") from None


def _prepare_sqlite(db: Path, url: str, create: bool) -> None:
    if not create and not db.is_file():
        raise LinkadaptError(f"no SQLite storage at {db} (from {redact(url)})")
    try:
        db.parent.mkdir(parents=True, exist_ok=True)
        with sqlite3.connect(db, timeout=60) as con:  # WAL: readers never block the writer
            con.execute("PRAGMA journal_mode=WAL")
    except (OSError, sqlite3.Error) as e:
        raise LinkadaptError(f"cannot open SQLite storage {url}: {e}") from None


def _open_rdb(url: str, engine_kwargs: dict, heartbeat_interval: int,
              grace_period: int) -> RetryingRDBStorage:
    scheme = url.partition("://")[0]
    driver_url = _driver_url(url)
    attempts = 8
    for attempt in range(attempts):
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
            if attempt < attempts - 1 and (_SCHEMA_RACE.search(str(e)) or _is_transient(e)):
                time.sleep(0.2 + random.random())
                continue
            raise LinkadaptError(f"cannot open storage {redact(url)}: {_first_line(e)}") from None
    raise AssertionError("unreachable")
