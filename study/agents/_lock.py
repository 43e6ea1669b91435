"""The conditioned agent's builder lock, held by the study in its storage.

One lock per study, whatever results folder or host a run uses: the study's system attribute
``AGENT_LOCK_KEY``. Taking it, renewing it, releasing it and publishing under it are each one
check-and-write transaction of the storage (``storage.update_study``), so of two processes that
try at once exactly one holds it, and a holder that lost it can no longer write under it: its
token, checked inside the transaction, is the fence.

Its holder renews it (a beat) every few seconds. It is taken over once its holder is dead: on
this host, its process is gone or its PID now names another process (the lock records the
process's start time; PIDs are reused); on any host, its last beat is older than
``grace_period`` s by this host's clock, or has not changed while this process watched it for
``grace_period`` s (the clocks of two hosts may disagree). A live holder on this host keeps it
however long it is stopped.
"""

from __future__ import annotations

import contextlib
import os
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import optuna

from ..core import every, host_name, process_start, same_process_alive
from ..storage import AGENT_HOME_KEY, AGENT_LOCK_KEY, SHARED_HASHES_KEY, Writes, update_study


@dataclass(frozen=True)
class Holder:
    """Who holds the lock, for which results folder, and its last beat (count and time)."""

    token: str
    host: str
    pid: int
    start: int | None
    folder: str
    beat: int
    at: float

    @property
    def tag(self) -> str:
        return f"{self.host}:{self.pid}"


def read_holder(value: Any) -> Holder | None:
    """The holder a stored lock names; None for a free lock (or one no process could hold:
    unreadable, as if hand-edited)."""
    if not isinstance(value, dict):
        return None
    try:
        start = value.get("start")
        return Holder(str(value["token"]), str(value["host"]), int(value["pid"]),
                      None if start is None else int(start), str(value["folder"]),
                      int(value["beat"]), float(value["at"]))
    except (KeyError, TypeError, ValueError):
        return None


def same_folder(recorded: str, folder: Path) -> bool:
    """Whether the folder a lock or publication recorded is ``folder`` (a path, or the same
    directory under another name on this host)."""
    if Path(recorded) == folder.absolute():
        return True
    try:
        return os.path.samefile(recorded, folder)
    except OSError:
        return False


class Lease:
    """This process's side of the lock of ``study``'s shared agent, built into ``folder``."""

    def __init__(self, study: optuna.Study, folder: Path, interval: float,
                 grace: float) -> None:
        self.study, self.grace = study, grace
        self.interval = max(1.0, min(interval, grace / 3))
        pid = os.getpid()
        self.me = Holder(uuid.uuid4().hex, host_name(), pid, process_start(pid),
                         str(folder.absolute()), 0, 0.0)
        self._watched: tuple[str, int] | None = None  # the other holder's last beat seen
        self._since = 0.0  # when it was first seen (this host's monotonic clock)

    def _stale(self, other: Holder, now: float) -> bool:
        if other.host == host_name():
            if not same_process_alive(other.pid, other.start):
                return True
            if other.start is not None:  # that very process, alive: kept however long stopped
                return False
        watched_long = self._watched == (other.token, other.beat) and \
            time.monotonic() - self._since > self.grace
        return now - other.at > self.grace or watched_long

    def take(self) -> Holder | None:
        """Take the lock if it is free, already this process's, or its holder is dead: None.
        Otherwise the live holder, left in place."""
        now, seen = time.time(), []

        def decide(attrs: dict[str, Any]) -> Writes | None:
            seen.clear()
            other = read_holder(attrs.get(AGENT_LOCK_KEY))
            if other is None or other.token == self.me.token or self._stale(other, now):
                return Writes(system={AGENT_LOCK_KEY: asdict(replace(self.me, at=now))})
            seen.append(other)
            return None

        if update_study(self.study, decide):
            return None
        other = seen[0]
        if self._watched != (other.token, other.beat):
            self._watched, self._since = (other.token, other.beat), time.monotonic()
        return other

    def _if_mine(self, write: Callable[[Holder], Writes]) -> bool:
        """Make ``write(lock)`` only while the lock is still this process's, in the same
        transaction that checks it (the fence); False, writing nothing, once it is not."""
        def decide(attrs: dict[str, Any]) -> Writes | None:
            held = read_holder(attrs.get(AGENT_LOCK_KEY))
            return write(held) if held is not None and held.token == self.me.token else None

        return update_study(self.study, decide)

    def holds(self) -> bool:
        """Whether the lock is still this process's (renewing it: one more beat)."""
        now = time.time()
        return self._if_mine(lambda held: Writes(system={
            AGENT_LOCK_KEY: asdict(replace(held, beat=held.beat + 1, at=now))}))

    def publish(self, hashes: dict[str, str]) -> bool:
        """Store the agent's ``hashes``, and where and by whom it was built, if the lock is
        still this process's; False, storing nothing, if it was taken over."""
        home = {"folder": self.me.folder, "by": self.me.tag, "token": self.me.token,
                "at": time.time()}
        return self._if_mine(lambda _: Writes(system={AGENT_HOME_KEY: home,
                                                      SHARED_HASHES_KEY: hashes}))

    def release(self) -> None:
        self._if_mine(lambda _: Writes(system={AGENT_LOCK_KEY: None}))

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """While the block runs, renew the lock every ``interval`` s; release it after."""
        def beat() -> None:
            # A renewal that fails (a storage gone for a moment) is only a late beat: the
            # fence at publication decides, not this thread.
            with contextlib.suppress(Exception):
                self.holds()

        try:
            with every(self.interval, beat, "linkadapt-shared-lock"):
                yield
        finally:
            with contextlib.suppress(Exception):
                self.release()
