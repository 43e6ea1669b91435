"""The conditioned agent's builder lock: ``RESULTS/STUDY/.shared-agent.lock``, created whole
with a hard link, touched every few seconds while its builder lives, broken once its builder
is dead.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..core import every, host_name, process_start, same_process_alive


class Held:
    """The outcome of trying the lock: ``mine``, or ``owner`` (HOST:PID) holds it."""

    def __init__(self, path: Path, token: str | None, owner: str = "") -> None:
        self.path, self.token, self.owner = path, token, owner

    @property
    def mine(self) -> bool:
        return self.token is not None

    def still_mine(self) -> bool:
        return self.mine and read_lock(self.path).get("token") == self.token


def read_lock(path: Path) -> dict[str, Any]:
    try:
        d = json.loads(path.read_text())
        return d if isinstance(d, dict) else {}
    except (OSError, ValueError):
        return {}


def create_lock(path: Path, content: dict[str, Any]) -> bool:
    """Create ``path`` holding ``content``, atomically (written aside, then hard-linked:
    never an empty or half-written lock); False if it exists."""
    tmp = path.with_name(f"{path.name}.new-{uuid.uuid4().hex[:8]}")
    tmp.write_text(json.dumps(content))
    try:
        os.link(tmp, path)
        return True
    except FileExistsError:
        return False
    finally:
        tmp.unlink()


@contextlib.contextmanager
def builder_lock(path: Path, interval: float, grace: float) -> Iterator[Held]:
    """Try to take the builder's lock. While this process holds it, a thread touches it every
    ``interval`` s (only while it is still this process's lock)."""
    token = uuid.uuid4().hex
    me_now = {"host": host_name(), "pid": os.getpid(), "start": process_start(os.getpid()),
              "token": token}
    if not create_lock(path, me_now):
        break_if_stale(path, grace)
        held = read_lock(path)
        if not held:  # broken just now (its builder was dead): the caller tries again
            yield Held(path, None, "")
            return
        yield Held(path, None, f"{held.get('host', 'another host')}:{held.get('pid', '?')}")
        return
    me = Held(path, token)

    def touch() -> None:
        if me.still_mine():
            with contextlib.suppress(OSError):
                os.utime(path)

    try:
        with every(max(1.0, min(interval, grace / 3)), touch, "linkadapt-shared-lock"):
            yield me
    finally:
        if me.still_mine():
            with contextlib.suppress(OSError):
                path.unlink()


def break_if_stale(path: Path, grace: float) -> None:
    """Remove the lock of a dead builder.

    Stale, on this host: its process is gone, or its PID now names another process (the lock
    records the builder's start time; PID 1 in containers and recycled PIDs make a PID alone
    ambiguous), or, for a lock without a start time, it is untouched for ``grace`` s. A live
    builder on this host keeps its lock however long it is stopped. On another host: unreadable
    or untouched for ``grace`` s. One breaker at a time (an ``O_EXCL`` ``.break`` file), which
    re-reads the lock and removes it only if it is still the one judged stale.
    """
    try:
        age = time.time() - path.stat().st_mtime
    except OSError:
        return
    held = read_lock(path)
    here = held.get("host") == host_name() and isinstance(held.get("pid"), int)
    start = held.get("start") if isinstance(held.get("start"), int) else None
    if here:
        stale = not same_process_alive(held["pid"], start) or (start is None and age > grace)
    else:
        stale = age > grace
    if not stale:
        return
    guard = path.with_name(path.name + ".break")
    try:
        fd = os.open(guard, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        with contextlib.suppress(OSError):  # a breaker that died holding it
            if time.time() - guard.stat().st_mtime > grace:
                guard.unlink()
        return
    os.close(fd)
    try:
        if read_lock(path).get("token") == held.get("token"):
            with contextlib.suppress(OSError):
                path.unlink()
    finally:
        with contextlib.suppress(OSError):
            guard.unlink()
