"""Journal storages (``*.log``): Optuna's journal file, repaired before any append after a torn
record.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from optuna.storages.journal import JournalFileBackend


class SafeJournalFileBackend(JournalFileBackend):
    """Optuna's journal file, which never appends after a torn record.

    A crash or a full disk can leave the last record without its newline. Optuna's reader
    skips such a tail, but its writer appends right after it, gluing the next record onto the
    torn bytes: from then on every read fails. Here, under the journal's own lock, a torn tail
    is cut back to the last complete record before each append; the cut bytes are kept in a
    ``FILE.torn-N`` copy of the whole file, and a one-line warning names it.

    :meth:`exclusive` holds the lock across several reads and appends of one thread: the
    journal's check-and-write transaction (``_atomic``).
    """

    #: The thread that holds the file lock through :meth:`exclusive` (None: nobody here).
    _holder: int | None = None

    @contextlib.contextmanager
    def exclusive(self) -> Iterator[None]:
        """Hold the journal's file lock until the block ends; this thread's appends inside it
        go straight to the file (the lock is not re-entrant), every other writer waits."""
        from optuna.storages.journal._file import get_lock_file

        with get_lock_file(self._lock):
            self._holder = threading.get_ident()
            try:
                yield
            finally:
                self._holder = None

    def append_logs(self, logs: list[dict[str, Any]]) -> None:
        from optuna.storages.journal._file import get_lock_file

        # The body of Optuna's append_logs (5.1), with the repair inside the same lock: calling
        # super() would take the lock again, and the journal's file lock is not re-entrant.
        if self._holder == threading.get_ident():
            self._append(logs)
            return
        with get_lock_file(self._lock):
            self._append(logs)

    def _append(self, logs: list[dict[str, Any]]) -> None:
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
        try:
            with open(backup, "wb") as b:
                shutil.copyfileobj(f, b)
                b.flush()
                os.fsync(b.fileno())
        except OSError:  # no room for the copy (a full disk tore the record): cut nothing
            backup.unlink(missing_ok=True)
            raise
        f.truncate(keep)
        f.flush()
        os.fsync(f.fileno())
    print(f"linkadapt: warning: cut a torn last record ({size - keep} bytes) off journal {path}; "
          f"the file before the cut is kept as {backup}", file=sys.stderr)
    return backup
