"""Where a trial's artifacts are now: as recorded, or beside a storage that moved with them.

A trial records the absolute ``artifact_dir`` it was written to. A storage committed to a
repository, or copied to another machine with its results folder, keeps those old paths. When
the recorded folder is gone, the trial's folder is looked for as ``STUDY/trial-N`` beside the
SQLite or journal file (the layout ``results/scenarios/scenarios.db`` + ``results/scenarios/``),
and taken only when its ``metrics.json`` has the SHA-256 the trial recorded (or, for a trial
from before hashes, when its ``trial.json`` names the same study and number).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..core import LinkadaptError
from ..storage import storage_file
from ._hashes import sha256_file


def _is_this_trial(folder: Path, attrs: dict[str, Any], study: str, number: int) -> bool:
    try:
        t = json.loads((folder / "trial.json").read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(t, dict) or t.get("study") != study or t.get("number") != number:
        return False
    hashes = attrs.get("artifact_sha256")
    if isinstance(hashes, str):
        try:
            hashes = json.loads(hashes)
        except ValueError:
            hashes = None
    if isinstance(hashes, dict) and "metrics.json" in hashes:
        f = folder / "metrics.json"
        return f.is_file() and sha256_file(f) == hashes["metrics.json"]
    return True


def locate_artifact_dir(attrs: dict[str, Any], storage_url: str | None, study: str,
                        number: int, results: str | None = None) -> str | None:
    """A trial's artifact folder from its user attributes ``attrs``: the recorded
    ``artifact_dir`` when it exists, else its moved copy (see the module docstring; ``results``:
    a results root to look in first), else the recorded path unchanged (reported missing by
    whoever reads it)."""
    recorded = attrs.get("artifact_dir")
    if not isinstance(recorded, str) or not recorded or Path(recorded).is_dir():
        return recorded if isinstance(recorded, str) else None
    roots = [Path(results)] if results else []
    try:
        db = storage_file(storage_url) if storage_url else None
    except LinkadaptError:  # a URL the storage layer refuses has no file to look beside
        db = None
    if db is not None:
        db = db.absolute()
        roots += [db.parent, db.parent / db.stem]
    for root in roots:
        candidate = root / study / Path(recorded).name
        if candidate.is_dir() and _is_this_trial(candidate, attrs, study, number):
            return str(candidate)
    return recorded
