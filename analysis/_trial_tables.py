"""One compressed table per study in place of its trials' CSV files.

A study of 20 trials writes 60 small CSV files (``episodes.csv``, ``bursts.csv``,
``train_curve.csv`` per trial), 2 MB of full-precision text. The study table keeps each of
them as one xz-compressed CSV beside the trial folders (:data:`TABLE_FILES`), with a leading
``trial`` column: its rows are the trial files' own lines, byte for byte, so a trial's file is
rebuilt exactly (:func:`trial_file_bytes`, checked against the SHA-256 its trial stored) and
pandas reads the table as it is (:func:`read_study_table`). xz, because this install has no
Parquet engine and xz keeps these tables at 60 % of gzip's size; pandas reads either.

Trials of one study share the header of each file. The ``trial`` set of a study is that of
its episodes table (every trial has its test episodes): a trial without rows in the bursts
table had no outage run. A conditioned study's trials all copy their shared agent's training
curve: it is stored once, as trial :data:`SHARED_ROWS`, and a trial without rows of its own in
the curves table has that curve.
"""

from __future__ import annotations

import io
import lzma
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path

import pandas as pd

#: A trial file -> its study table, beside the study's trial folders.
TABLE_FILES: dict[str, str] = {"episodes.csv": "episodes.csv.xz",
                               "bursts.csv": "bursts.csv.xz",
                               "train_curve.csv": "curves.csv.xz"}
#: The ``trial`` value of a shared agent's rows (its training curve).
SHARED_ROWS = -1
_XZ_PRESET = 9


class TableError(ValueError):
    """Trial files that one table cannot hold (headers that differ between trials)."""


def _split(data: bytes) -> tuple[bytes, list[bytes]]:
    """(header line, data lines) of a CSV file's bytes, each line with its end. A file whose
    last line has no end could not be followed by the next trial's rows: refused."""
    if not data.endswith(b"\n"):
        raise TableError("a file that does not end its last line cannot be kept in a table")
    lines = [line + b"\n" for line in data[:-1].split(b"\n")]
    return lines[0], lines[1:]


def pack_table(files: Mapping[int, bytes], shared: bytes | None = None) -> bytes:
    """The xz-compressed study table of one trial file: ``files`` maps trial number to the
    file's bytes; ``shared`` is a shared agent's file (training curve), stored once, which
    trials whose file equals it do not repeat. Deterministic: equal files, equal bytes."""
    header = None
    out = io.BytesIO()
    rows = ([(SHARED_ROWS, shared)] if shared is not None else []) + sorted(files.items())
    for number, data in rows:
        head, lines = _split(data)
        if header is None:
            header = head
            out.write(b"trial," + head)
        elif head != header:
            raise TableError(f"trial {number}'s header {head!r} differs from {header!r}")
        if number != SHARED_ROWS and shared is not None and data == shared:
            continue
        prefix = b"%d," % number
        out.writelines(prefix + line for line in lines)
    return lzma.compress(out.getvalue(), preset=_XZ_PRESET)


@lru_cache(maxsize=32)
def _unpacked(path: str, mtime_ns: int, size: int) -> tuple[bytes, dict[int, list[bytes]]]:
    """(header, trial -> its lines) of a table file (cached while the file is unchanged)."""
    head, lines = _split(lzma.decompress(Path(path).read_bytes()))
    by_trial: dict[int, list[bytes]] = {}
    for line in lines:
        number, _, rest = line.partition(b",")
        by_trial.setdefault(int(number), []).append(rest)
    if not head.startswith(b"trial,"):
        raise TableError(f"{path} is not a study table (no trial column)")
    return head[len(b"trial,"):], by_trial


def _table(study: Path, name: str) -> tuple[bytes, dict[int, list[bytes]]] | None:
    table = study / TABLE_FILES.get(name, "")
    if name not in TABLE_FILES or not table.is_file():
        return None
    st = table.stat()
    try:
        return _unpacked(str(table), st.st_mtime_ns, st.st_size)
    except (OSError, ValueError, lzma.LZMAError):
        return None  # a damaged table holds nothing: the file is reported missing


def _trials(study: Path) -> set[int]:
    episodes = _table(study, "episodes.csv")
    return set(episodes[1]) - {SHARED_ROWS} if episodes is not None else set()


def trial_file_bytes(study: Path, number: int, name: str) -> bytes | None:
    """The exact bytes of trial ``number``'s file ``name`` from the tables of the study folder
    ``study``, or None when they hold no such file."""
    t = _table(study, name)
    if t is None or number not in _trials(study):
        return None
    head, by_trial = t
    lines = by_trial.get(number)
    if lines is None and name == "train_curve.csv":
        lines = by_trial.get(SHARED_ROWS, [])
    return head + b"".join(lines or [])


def shared_file_bytes(study: Path, name: str) -> bytes | None:
    """A shared agent's file (its training curve) from the study's tables, or None."""
    t = _table(study, name)
    if t is None or SHARED_ROWS not in t[1]:
        return None
    return t[0] + b"".join(t[1][SHARED_ROWS])


def _trial_number(folder: Path) -> int | None:
    tail = folder.name.removeprefix("trial-")
    return int(tail) if tail != folder.name and tail.isdigit() else None


def trial_file(folder: Path, name: str) -> bytes | None:
    """The bytes of ``folder/name`` (a trial folder ``trial-N``): the file itself, else its
    rows in the study's table beside the folder; None when neither holds it."""
    path = folder / name
    if path.is_file():
        return path.read_bytes()
    number = _trial_number(folder)
    return trial_file_bytes(folder.parent, number, name) if number is not None else None


def read_trial_csv(folder: Path, name: str) -> pd.DataFrame | None:
    """``folder/name`` as pandas reads the file, from the file or from its study table."""
    data = trial_file(folder, name)
    return pd.read_csv(io.BytesIO(data)) if data is not None else None


def read_study_table(study: Path, name: str) -> pd.DataFrame | None:
    """The study table of trial file ``name`` (every trial's rows, with a ``trial`` column;
    a shared agent's as trial :data:`SHARED_ROWS`), or None when the study has none."""
    table = study / TABLE_FILES.get(name, "")
    return pd.read_csv(table) if name in TABLE_FILES and table.is_file() else None
