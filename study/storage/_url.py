"""Storage URLs: ``env:VAR`` indirection, the URL recorded with a trial, SQLite paths, the
PostgreSQL driver, and redaction: passwords in URLs are never printed.
"""

from __future__ import annotations

import importlib.util
import os
import re
from pathlib import Path

from ..core import LinkadaptError

DEFAULT_STORAGE = "sqlite:///results/studies.db"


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


def is_journal(url: str) -> bool:
    return "://" not in url and url.endswith(".log")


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
