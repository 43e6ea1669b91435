"""Which real database errors the storage retries: a lock, yes; a mistyped database, no."""

import sqlite3

import pytest
import sqlalchemy as sa

from linkadapt.study.storage._retry import is_transient
from linkadapt.study.storage._url import _driver_url


def _error_of(url: str, sql: str = "select 1", **connect_args) -> BaseException:
    engine = sa.create_engine(_driver_url(url), connect_args=connect_args)
    try:
        with engine.connect() as con:
            con.execute(sa.text(sql))
    except Exception as e:
        return e
    finally:
        engine.dispose()
    raise AssertionError("no error")


def test_a_locked_sqlite_database_is_retried(tmp_path) -> None:
    db = tmp_path / "x.db"
    holder = sqlite3.connect(db, isolation_level=None)
    holder.execute("create table t (x)")
    holder.execute("begin exclusive")
    try:
        e = _error_of(f"sqlite:///{db}", "select * from t", timeout=0)
    finally:
        holder.close()
    assert "locked" in str(e) and is_transient(e)


@pytest.mark.postgres
def test_a_missing_postgres_database_is_not_retried(pg_url) -> None:
    e = _error_of(pg_url.rsplit("/", 1)[0] + "/linkadapt_no_such_db")
    assert isinstance(e, sa.exc.OperationalError)  # the type alone would say "retry"
    assert "does not exist" in str(e) and not is_transient(e)
