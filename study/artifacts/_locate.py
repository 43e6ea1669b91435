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

from ..storage import is_journal, resolve_url, sqlite_path
from ._hashes import sha256_file


def storage_folder(url: str) -> Path | None:
    """The folder of a file storage (SQLite or journal); None for a server or an odd URL."""
    try:
        url = resolve_url(url)
        path = Path(url) if is_journal(url) else sqlite_path(url)
    except Exception:  # noqa: BLE001 - a URL the storage layer refuses has no folder
        return None
    return None if path is None else path.absolute().parent


def _is_this_trial(folder: Path, attrs: dict[str, Any]) -> bool:
    hashes = attrs.get("artifact_sha256")
    if isinstance(hashes, str):
        try:
            hashes = json.loads(hashes)
        except ValueError:
            hashes = None
    if isinstance(hashes, dict) and "metrics.json" in hashes:
        f = folder / "metrics.json"
        return f.is_file() and sha256_file(f) == hashes["metrics.json"]
    try:
        t = json.loads((folder / "trial.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(t, dict) and t.get("study") == attrs.get("_study") and \
        t.get("number") == attrs.get("_number")


def locate_artifact_dir(attrs: dict[str, Any], storage_url: str | None, study: str,
                        number: int) -> str | None:
    """A trial's artifact folder from its user attributes ``attrs``: the recorded
    ``artifact_dir`` when it exists, else its moved copy beside the storage file (see the module
    docstring), else the recorded path unchanged (reported missing by whoever reads it)."""
    recorded = attrs.get("artifact_dir")
    if not isinstance(recorded, str) or not recorded or Path(recorded).is_dir():
        return recorded if isinstance(recorded, str) else None
    base = storage_folder(storage_url) if storage_url else None
    if base is None:
        return recorded
    candidate = base / Path(recorded).parent.name / Path(recorded).name
    if candidate.is_dir() and _is_this_trial(candidate, {**attrs, "_study": study,
                                                         "_number": number}):
        return str(candidate)
    return recorded
