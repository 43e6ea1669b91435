"""Optuna's artifact store of a results folder (the dashboard's Artifacts tab).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

ARTIFACTS_DIR = ".artifacts"


def artifact_store(results: str | Path) -> Any:
    """The study artifacts' store, ``RESULTS/.artifacts`` (created if missing).

    A ``FileSystemArtifactStore`` that hard-links a trial's file into the store instead of
    copying it when both are on one filesystem (they are, under one ``--results``): the
    Artifacts tab costs no second copy of every model and table. A trial's files never change
    once it completes (their SHA-256 is stored), so a shared inode is safe. Elsewhere: a copy.
    """
    import os
    import shutil
    from typing import BinaryIO

    from optuna.artifacts import FileSystemArtifactStore

    class _LinkingStore(FileSystemArtifactStore):
        def __init__(self, base: Path) -> None:
            super().__init__(base)
            self.base = base

        def write(self, artifact_id: str, content_body: BinaryIO) -> None:
            dest = self.base / artifact_id
            src = getattr(content_body, "name", None)
            if isinstance(src, str) and os.path.isfile(src) and not os.path.isabs(artifact_id):
                try:
                    os.link(src, dest)
                    return
                except OSError:  # another filesystem, or links not allowed: copy
                    pass
            with open(dest, "wb") as f:
                shutil.copyfileobj(content_body, f)

    root = Path(results) / ARTIFACTS_DIR
    root.mkdir(parents=True, exist_ok=True)
    return _LinkingStore(root)


