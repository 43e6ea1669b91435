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


#: A URL inside a message: scheme, "://", then anything up to white space.
_URL_IN_TEXT = re.compile(r"[A-Za-z][\w+.-]*://\S+")
#: Shorter secrets are hidden inside their URL only: replacing every "ab" of a message would
#: garble it, and a two-character password is no secret anyway.
_MIN_SECRET_ANYWHERE = 4


def url_secrets(url: str) -> set[str]:
    """The password of ``url`` as SQLAlchemy (the parser that connects) reads it, in the forms
    a message may show it (decoded, percent-encoded, and with the part of an unencoded "@"
    that SQLAlchemy takes for the host); empty when it has none or does not parse."""
    from urllib.parse import quote

    from sqlalchemy.engine import make_url

    try:
        u = make_url(url)
    except Exception:  # noqa: BLE001 - not a URL SQLAlchemy reads: nothing it would send
        return set()
    pw = u.password
    if pw is None:
        return set()
    pw = str(pw)
    out = {pw, quote(pw, safe="")} - {""}
    if u.host and "@" in u.host:  # "u:p@ss@host": SQLAlchemy reads password "p", host "ss@host"
        head = u.host.rsplit("@", 1)[0]
        out |= {f"{pw}@{head}", f"{quote(pw, safe='')}@{head}"}
    return out


def redact(text: str) -> str:
    """Hide every password of a URL inside ``text``: as SQLAlchemy parses each URL (so a
    password holding "/", "@" or spaces is hidden whole), then any ``user:password@host``
    shape and ``password=`` query left over."""
    text = str(text)
    for m in _URL_IN_TEXT.finditer(text):
        url = m.group().rstrip("'\",.;)]}>")
        for secret in sorted(url_secrets(url), key=len, reverse=True):
            hidden = url.replace(f":{secret}@", ":***@")
            text = text.replace(url, hidden)
            if len(secret) >= _MIN_SECRET_ANYWHERE:
                text = text.replace(secret, "***")
            url = hidden
    text = _SEVERAL_AT.sub(lambda m: f"{m['head']}***@", text)
    text = _PASSWORD.sub(lambda m: f"{m['head']}***{m['tail']}", text)
    return _QUERY_PASSWORD.sub(lambda m: f"{m['head']}***", text)


#: ``scheme://user:pa@ss/x@host``: with several "@" before the query no parser can tell where
#: the password ends (such a URL is refused); all up to the last "@" is hidden.
_SEVERAL_AT = re.compile(r"(?P<head>[A-Za-z][\w+.-]*://[^:/@\s]*:)[^?\s]*@(?=[^@?\s]*$|"
                         r"[^@?\s]*[?\s])")


def check_url(url: str) -> None:
    """Refuse, in one line and before anything is written, a storage URL no storage would
    open: an unknown scheme (``sqlte:///x.db``), or a password holding an unencoded "@"
    (SQLAlchemy would take its tail for the host name)."""
    url = resolve_url(url)
    if is_journal(url):
        return
    from sqlalchemy.engine import make_url

    scheme = url.partition("://")[0]
    if "://" not in url or not re.fullmatch(r"[a-zA-Z][\w+.-]*", scheme):
        raise LinkadaptError(
            f"malformed storage URL '{redact(url)}' (expected e.g. sqlite:///results/studies.db, "
            "postgresql://user@host/db or a path ending in .log)")
    try:
        u = make_url(_driver_url(url) if scheme in ("postgres", "postgresql") else url)
        u.get_dialect()
    except LinkadaptError:
        raise
    except Exception:  # noqa: BLE001 - SQLAlchemy's NoSuchModuleError, ArgumentError, ...
        raise LinkadaptError(
            f"unknown storage scheme '{scheme}' in '{redact(url)}' (expected sqlite:///PATH, "
            "postgresql://user@host/db, mysql://user@host/db or a path ending in .log)"
        ) from None
    several = not url.startswith("sqlite") and url.partition("?")[0].count("@") > 1
    if u.host and "@" in u.host or several:
        raise LinkadaptError(
            f"storage URL '{redact(url)}': the password holds an unencoded '@'; write it as "
            "%40 (SQLAlchemy would read what follows as the host name)")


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


def storage_identity(url: str) -> str:
    """One spelling per storage, to tell whether two URLs name the same one: a journal or
    SQLite file by its absolute path (no query), a server URL as SQLAlchemy parses it, with
    the driver dropped (``postgresql+psycopg2`` is ``postgresql``) and no password."""
    url = resolve_url(url)
    if is_journal(url):
        return str(Path(url).resolve())
    db = sqlite_path(url) if url.startswith("sqlite:") else None
    if db is not None:
        return f"sqlite:///{db.resolve()}"
    from sqlalchemy.engine import make_url

    try:
        u = make_url(url)
    except Exception:  # noqa: BLE001 - check_url has refused what does not parse
        return redact(url)
    backend = {"postgres": "postgresql"}.get(u.get_backend_name(), u.get_backend_name())
    port = u.port or _DEFAULT_PORTS.get(backend)
    user = f"{u.username}@" if u.username else ""
    host = (u.host or "").lower()
    return f"{backend}://{user}{host}{f':{port}' if port else ''}/{u.database or ''}"


_DEFAULT_PORTS = {"postgresql": 5432, "mysql": 3306, "mariadb": 3306}


def storage_file(url: str) -> Path | None:
    """The file of a file storage: a journal's path or a SQLite database's (``env:`` resolved,
    no query); None for a server URL. Refuses what ``sqlite_path`` refuses."""
    url = resolve_url(url)
    return Path(url) if is_journal(url) else sqlite_path(url)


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
