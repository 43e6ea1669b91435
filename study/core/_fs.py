"""Tidying folders the toolkit made for itself."""

from __future__ import annotations

import contextlib
from pathlib import Path


def remove_if_empty(folder: Path) -> None:
    """Remove ``folder`` if nothing is in it (a run's scratch folders, once done): rmdir
    refuses a folder that holds anything, so one another process has just written into stays."""
    with contextlib.suppress(OSError):
        folder.rmdir()
