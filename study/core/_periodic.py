"""A daemon thread that calls a function every few seconds while a block runs.

Both liveness signals of the study use it: the journal storage's trial heartbeat
(``_worker``) and the shared agent's lock touch (``_shared``). Each is a beat another process
reads, so a late beat is harmless and a missed one is only noticed after a grace period.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator


@contextlib.contextmanager
def every(interval: float, beat: Callable[[], None], name: str) -> Iterator[None]:
    """Call ``beat`` every ``interval`` s (first after ``interval``) until the block ends."""
    stop = threading.Event()

    def run() -> None:
        while not stop.wait(interval):
            beat()

    thread = threading.Thread(target=run, name=name, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=5)
