"""SHA-256 of artifact files (stored with each trial: a model file is code to SB3's loader).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from ._folder import COMPLETE_MARKER


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def artifact_hashes(folder: Path) -> dict[str, str]:
    """SHA-256 of every artifact file of a trial folder (stored with the trial: a model file
    is code to SB3's loader, so one that differs from its trial's is refused)."""
    return {p.name: sha256_file(p) for p in sorted(folder.iterdir())
            if p.is_file() and p.name != COMPLETE_MARKER}
