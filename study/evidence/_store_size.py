"""``linkadapt evidence size``: what the compact store of a results folder would hold, as a
dry run (nothing is written, moved or deleted).

Kept in git: the storages and ``judged/`` beside the study folders, and per study its
``.owner.json``, its shared agent's ``agent.json``, ``.complete`` and actor file, its study
tables, and per trial its ``trial.json``, its ``agent.json`` pointer and QL's ``model.npz``.
Actor files and tables are counted as written (``evidence actors``, ``evidence tables``);
a study that lacks them is listed. Everything else is counted as leaving git (by file name).
``zlib`` is each file compressed as git stores an object: an estimate of what a clone moves.
"""

from __future__ import annotations

import zlib
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from linkadapt.analysis import TABLE_FILES
from linkadapt.study.agents import SHARED_DIR

from ._store import Progress


@dataclass
class Tally:
    """Files and bytes (raw and zlib-compressed) per category, kept or dropped."""

    kept: dict[str, list[int]] = field(default_factory=lambda: defaultdict(lambda: [0, 0, 0]))
    dropped: dict[str, list[int]] = field(default_factory=lambda: defaultdict(lambda: [0, 0, 0]))
    studies: int = 0
    missing: list[str] = field(default_factory=list)  # what the store lacks to be complete
    study_kept: list[int] = field(default_factory=lambda: [0, 0, 0])  # of the study folders

    def add(self, kept: bool, category: str, data: bytes) -> None:
        row = (self.kept if kept else self.dropped)[category]
        row[0] += 1
        row[1] += len(data)
        row[2] += len(zlib.compress(data, 6))

    @staticmethod
    def total(rows: dict[str, list[int]]) -> list[int]:
        return [sum(r[i] for r in rows.values()) for i in range(3)]


_STORE_FILES = {".owner.json", "agent.json", "trial.json", "model.npz", "actor.pt",
                "actor.msgpack", *TABLE_FILES.values()}


def _category(p: Path, study: Path) -> str:
    if p.parent == study:
        return p.name
    where = "shared agent" if p.parent.name == SHARED_DIR else "trials"
    return f"{p.name} ({where})"


def _tally_study(study: Path, tally: Tally) -> None:
    has_actor = any((study / SHARED_DIR / n).is_file() for n in ("actor.pt", "actor.msgpack"))
    if (study / SHARED_DIR / "model.zip").is_file() and not has_actor:
        tally.missing.append(f"{study.name}: no actor file (run `evidence actors`)")
    if not any((study / t).is_file() for t in TABLE_FILES.values()):
        tally.missing.append(f"{study.name}: no study tables (run `evidence tables`)")
    for p in sorted(study.rglob("*")):
        if p.is_file():
            kept = p.name in _STORE_FILES or (p.parent.name == SHARED_DIR
                                              and p.name == ".complete")
            tally.add(kept, _category(p, study), p.read_bytes())


def store_size(results: str, progress: Progress = None) -> Tally:
    """The dry-run tally of the results folder ``results``."""
    root = Path(results)
    tally = Tally()
    studies = sorted(p for p in root.iterdir() if p.is_dir() and (p / ".owner.json").is_file())
    for p in sorted(root.iterdir()):
        if p.is_file():
            tally.add(True, f"storage {p.name}" if p.suffix in (".db", ".log") else p.name,
                      p.read_bytes())
        elif p.is_dir() and p not in studies:
            kept = p.name == "judged"
            for f in sorted(q for q in p.rglob("*") if q.is_file()):
                tally.add(kept, f"{p.name}/", f.read_bytes())
    before = Tally.total(tally.kept)
    for i, s in enumerate(studies):
        if progress is not None:
            progress(i, len(studies), f"{s.name}: counting")
        _tally_study(s, tally)
        tally.studies += 1
    tally.study_kept = [a - b for a, b in zip(Tally.total(tally.kept), before, strict=True)]
    return tally


def size_lines(tally: Tally) -> list[str]:
    """The tally as text: kept and dropped categories, largest first, and the totals."""
    out = []
    for title, rows in (("kept in git", tally.kept), ("leaving git", tally.dropped)):
        out.append(f"{title}:{'files':>44}{'bytes':>14}{'zlib':>14}")
        for cat, (n, b, z) in sorted(rows.items(), key=lambda kv: -kv[1][1]):
            out.append(f"  {cat:<48}{n:>7}{b:>14,}{z:>14,}")
        n, b, z = Tally.total(rows)
        out.append(f"  {'total':<48}{n:>7}{b:>14,}{z:>14,}")
    n, b, z = tally.study_kept
    if tally.studies:
        out.append(f"{tally.studies} studies: {b / tally.studies / 2**20:.2f} MB kept per "
                   f"study folder on average ({z / tally.studies / 2**20:.2f} MB compressed)")
    out += [f"not complete: {m}" for m in tally.missing]
    return out
