"""``linkadapt evidence tables``: each selected study's trial CSVs as one compressed table per
file (``analysis._trial_tables``), written beside its trial folders.

Every trial file taken into a table is first checked against the SHA-256 its trial stored
when it completed, and every table written is read back: each trial's file rebuilt from it
must have that hash again. A study whose CSVs are gone already (the compact store) keeps its
tables when they still rebuild every file; the command is idempotent (equal files give equal
bytes, which are not rewritten).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from linkadapt.analysis import TABLE_FILES, TableError, pack_table, trial_file_bytes
from linkadapt.study.agents import SHARED_DIR
from linkadapt.study.artifacts import fsync_path, sha256_bytes
from linkadapt.study.core import LinkadaptError

from ._store import Progress, complete_trials, store_studies, trial_folder, trial_hashes


@dataclass
class TablesDone:
    written: list[Path] = field(default_factory=list)
    kept: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def _write(path: Path, data: bytes) -> bool:
    if path.is_file() and path.read_bytes() == data:
        return False
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    fsync_path(tmp)
    os.replace(tmp, path)
    fsync_path(path.parent)
    return True


def _files(study: Path, trials: list, name: str) -> dict[int, bytes] | None:
    """Trial number -> the bytes of its file ``name``, each checked against its stored hash;
    None when some trial folder no longer holds the file (the table must be there then)."""
    out = {}
    for t in trials:
        path = trial_folder(study.parent, study.name, t.number) / name
        want = trial_hashes(t).get(name)
        if not path.is_file():
            return None
        data = path.read_bytes()
        if want is not None and sha256_bytes(data) != want:
            raise LinkadaptError(f"{path} is not the file its trial stored (its SHA-256 "
                                 "differs): restore it, or replay the trial")
        out[t.number] = data
    return out


def _check(study: Path, trials: list, name: str) -> None:
    """Every stored file ``name`` of the trials rebuilds from the table with its hash."""
    for t in trials:
        want = trial_hashes(t).get(name)
        got = trial_file_bytes(study, t.number, name)
        if want is not None and (got is None or sha256_bytes(got) != want):
            raise LinkadaptError(f"{study / TABLE_FILES[name]} does not rebuild trial "
                                 f"{t.number}'s {name}: delete it and write it again from the "
                                 "trial files")


def study_tables(study: Path, trials: list, learner: bool = True
                 ) -> tuple[list[Path], list[Path]]:
    """(written, kept) tables of the study folder ``study`` with its complete ``trials``
    (``learner``: they have training curves; a reference's trials have none)."""
    written: list[Path] = []
    kept: list[Path] = []
    for name, table in TABLE_FILES.items():
        if name == "train_curve.csv" and not learner:
            continue
        files = _files(study, trials, name)
        path = study / table
        if files is None:
            if not path.is_file():
                raise LinkadaptError(f"{study.name}: some trial lacks {name} and there is no "
                                     f"{table} (run `linkadapt evidence replay` first)")
        elif files:
            shared = study / SHARED_DIR / name
            try:
                data = pack_table(files, shared.read_bytes() if shared.is_file() else None)
            except TableError as e:
                raise LinkadaptError(f"{study.name}: {e}") from None
            (written if _write(path, data) else kept).append(path)
        if path.is_file():
            _check(study, trials, name)
            if path not in written and path not in kept:
                kept.append(path)
    return written, kept


def write_tables(storage: str, results: str, plan: str | None = None,
                 patterns: tuple[str, ...] = (), progress: Progress = None) -> TablesDone:
    """Write (or keep) the study tables of the selected studies."""
    done = TablesDone()
    studies = store_studies(storage, results, plan, patterns)
    for i, ls in enumerate(studies):
        if progress is not None:
            progress(i, len(studies), f"{ls.name}: study tables")
        trials = complete_trials(ls)
        folder = Path(results) / ls.name
        if not trials or not folder.is_dir():
            done.skipped.append(f"{ls.name} (no complete trial in {folder})")
            continue
        w, k = study_tables(folder, trials, ls.meta.get("kind") != "reference")
        done.written += w
        done.kept += k
    return done
