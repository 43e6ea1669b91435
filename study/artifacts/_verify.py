"""Which COMPLETE trials' artifacts are missing on this machine, or changed since they were
hashed (the report reads none of their data).
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from linkadapt.analysis import MissingArtifact, trial_file

from ._hashes import sha256_bytes, sha256_file

ARTIFACT_FILES: tuple[str, ...] = ("episodes.csv", "bursts.csv", "metrics.json")


LEARNER_ARTIFACT_FILES: tuple[str, ...] = ("train_curve.csv",)


def _expected_files(kind: str) -> tuple[str, ...]:
    return ARTIFACT_FILES + (LEARNER_ARTIFACT_FILES if kind != "reference" else ())


def _changed_files(adir: Path, stored: object) -> tuple[str, ...]:
    """Artifacts whose SHA-256 is not the one their trial stored when it completed."""
    if not isinstance(stored, str) or not stored:
        return ()
    try:
        hashes = json.loads(stored)
    except ValueError:
        return ("stored hashes unreadable",)
    out = []
    for name, want in hashes.items():
        path = adir / name
        if path.is_file():
            if sha256_file(path) != want:
                out.append(f"{name} changed since its trial completed")
        elif (data := trial_file(adir, name)) is not None and sha256_bytes(data) != want:
            out.append(f"{name} changed since its trial completed (in its study table)")
    return tuple(out)


def find_missing_artifacts(df: pd.DataFrame) -> list[MissingArtifact]:
    """COMPLETE trials whose ``artifact_dir`` (or some expected file in it) is not present.

    Relative directories are resolved against the current working directory.
    """
    missing = []
    for row in df[df["state"] == "COMPLETE"].itertuples(index=False):
        expected = _expected_files(str(getattr(row, "kind", "")))
        adir = row.artifact_dir if isinstance(row.artifact_dir, str) and row.artifact_dir else None
        if adir is None:
            lost = ("artifact_dir not recorded",)
        elif not Path(adir).is_dir():
            lost = ("directory not found",)
        else:
            # a file kept only in its study's table (the compact store) is there too
            lost = tuple(f for f in expected if not (Path(adir) / f).is_file()
                         and trial_file(Path(adir), f) is None)
            lost += _changed_files(Path(adir), getattr(row, "artifact_sha256", None))
        if lost:
            missing.append(MissingArtifact(row.study, row.algo, int(row.number), adir, lost))
    return missing
