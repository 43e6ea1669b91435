"""Opening a storage (the embedded SQLite default, any RDB URL, a journal file ``*.log``) and
its linkadapt studies.

RDB storages get heartbeats, so a vanished worker's trial is failed within ``grace_period``
seconds and its configuration re-queued (``retry_callback``). Only ``linkadapt run`` may create
a storage; every other command opens an existing one through :func:`open_studies`, which also
refuses unknown and non-linkadapt studies in one line.
"""

from __future__ import annotations

import random
import re
import sqlite3
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import optuna
from optuna.storages import BaseStorage, JournalStorage
from optuna.storages.journal import JournalFileOpenLock

from ..core import LinkadaptError
from ._attrs import study_meta
from ._journal import SafeJournalFileBackend
from ._retry import RetryingJournalStorage, RetryingRDBStorage, _first_line, is_transient
from ._trials import retry_callback
from ._url import _driver_url, check_url, is_journal, redact, resolve_url, sqlite_path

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


class NoStorage(LinkadaptError):
    """A command that only reads (or a run that looks before it writes) found no storage at
    the URL: no file, or a database without Optuna's tables."""


def check_heartbeat(interval: int, grace_period: int) -> None:
    """Heartbeats every ``interval`` s, a trial failed after ``grace_period`` s without one."""
    if interval < 1 or grace_period <= interval:
        raise LinkadaptError(
            "need --heartbeat-interval >= 1 and --grace-period > --heartbeat-interval, got "
            f"{interval} and {grace_period}"
        )


def open_storage(
    url: str, heartbeat_interval: int = 10, grace_period: int = 30, create: bool = True
) -> BaseStorage:
    """Open the storage at ``url``; one-line LinkadaptError on failure.

    Only ``create=True`` (``linkadapt run``) may create a SQLite or journal file, or Optuna's
    tables in an empty database; otherwise a storage that does not exist is refused
    (:class:`NoStorage`), naming the one tried, so a mistyped path never leaves an empty
    database behind and a read never writes a schema.
    """
    url = resolve_url(url)
    if is_journal(url):
        return _open_journal(url, create)
    check_url(url)
    check_heartbeat(heartbeat_interval, grace_period)
    engine_kwargs: dict = {"pool_pre_ping": True}
    db = sqlite_path(url)
    if db is not None:
        _prepare_sqlite(db, url, create)
        engine_kwargs["connect_args"] = {"timeout": 60}
    elif url.startswith(("postgres", "mysql")):
        engine_kwargs["connect_args"] = {"connect_timeout": 10}
    return _open_rdb(url, engine_kwargs, heartbeat_interval, grace_period, create)


def _open_journal(url: str, create: bool) -> JournalStorage:
    path = Path(url)
    if not create and not path.exists():
        raise NoStorage(f"no journal storage at {url} (run `linkadapt run` first)")
    if path.exists() and not path.is_file():
        raise LinkadaptError(f"cannot open journal storage {url}: it is not a file")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        lock = JournalFileOpenLock(str(path))
        return RetryingJournalStorage(SafeJournalFileBackend(str(path), lock_obj=lock))
    except OSError as e:
        raise LinkadaptError(f"cannot open journal storage {url}: {e.strerror}") from None


def _prepare_sqlite(db: Path, url: str, create: bool) -> None:
    if not create and not db.exists():
        raise NoStorage(f"no SQLite storage at {db} (from {redact(url)})")
    if db.exists() and not db.is_file():
        raise LinkadaptError(f"cannot open SQLite storage {redact(url)}: {db} is not a file")
    try:
        db.parent.mkdir(parents=True, exist_ok=True)
        with sqlite3.connect(db, timeout=60) as con:  # WAL: readers never block the writer
            con.execute("PRAGMA journal_mode=WAL")
    except (OSError, sqlite3.Error) as e:
        raise LinkadaptError(f"cannot open SQLite storage {url}: {e}") from None


def _has_schema(driver_url: str, engine_kwargs: dict) -> bool:
    """Whether the database holds Optuna's tables, read without creating any (RDBStorage
    creates them as it opens)."""
    import sqlalchemy

    engine = sqlalchemy.create_engine(driver_url, **engine_kwargs)
    try:
        return sqlalchemy.inspect(engine).has_table("studies")
    finally:
        engine.dispose()


def _open_rdb(url: str, engine_kwargs: dict, heartbeat_interval: int,
              grace_period: int, create: bool = True) -> RetryingRDBStorage:
    scheme = url.partition("://")[0]
    driver_url = _driver_url(url)
    attempts = 8
    for attempt in range(attempts):
        try:
            if not create and not _has_schema(driver_url, engine_kwargs):
                raise NoStorage(f"no Optuna storage in {redact(url)}: the database has no "
                                "Optuna tables (run `linkadapt run` first)")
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
        except LinkadaptError:
            raise
        except ImportError:
            raise LinkadaptError(
                f"cannot open storage {redact(url)}: no database driver for '{scheme}' is "
                "installed (PostgreSQL: pip install psycopg2-binary)"
            ) from None
        except Exception as e:  # sqlalchemy raises a zoo of types for bad/unreachable URLs
            # Workers started together race to create the schema: the losers see "table
            # exists" / "duplicate key"; the tables are there now, so opening again succeeds.
            if attempt < attempts - 1 and (_SCHEMA_RACE.search(str(e)) or is_transient(e)):
                time.sleep(0.2 + random.random())
                continue
            raise LinkadaptError(f"cannot open storage {redact(url)}: {_first_line(e)}") from None
    raise AssertionError("unreachable")


class LinkadaptStudy(NamedTuple):
    """A study of an open storage with its linkadapt metadata (``study_meta``)."""

    study: optuna.Study
    meta: dict[str, Any]

    @property
    def name(self) -> str:
        return self.study.study_name


def open_studies(url: str | BaseStorage, names: Sequence[str] | None = None, *,
                 missing_ok: bool = False) -> list[LinkadaptStudy]:
    """Open an existing storage (never creating it) and its linkadapt studies.

    All of them in storage order, or those ``names`` (each once, in the order given). A named
    study that does not exist is refused in one line (or skipped with ``missing_ok``); a named
    study without linkadapt metadata is refused, and one of those is left out of "all".
    """
    storage = open_storage(url, create=False) if isinstance(url, str) else url
    label = redact(url) if isinstance(url, str) else type(url).__name__
    present = [s.study_name for s in optuna.get_all_study_summaries(storage)]
    if names is None:
        chosen, named = present, False
    else:
        chosen, named = list(dict.fromkeys(names)), True
        missing = [n for n in chosen if n not in present]
        if missing and not missing_ok:
            raise LinkadaptError(f"no study {', '.join(repr(n) for n in missing)} in {label}")
        chosen = [n for n in chosen if n in present]
    out = []
    for name in chosen:
        study = optuna.load_study(study_name=name, storage=storage)
        meta = study_meta(study)
        if not meta:
            if named:
                raise LinkadaptError(f"study '{name}' in {label} is not a linkadapt study")
            continue
        out.append(LinkadaptStudy(study, dict(meta)))
    return out
