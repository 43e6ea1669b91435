"""``linkadapt evidence pack`` / ``unpack``: a plan's full models in one archive outside git.

The compact store keeps actor files in git; whoever resumes training needs the full models
(critics, targets, optimizer state) and the training logs beside them. ``pack`` puts those
files of a plan's studies (:data:`PACKED`, from each shared agent and trial folder) into one
``.tar.xz``, built deterministically (sorted members, no times, owners or modes of the
machine's), with a ``MANIFEST.json`` first that lists each file's SHA-256. It prints the
archive's SHA-256 and writes it, as ``sha256sum`` does, to a small text file to commit.

``unpack`` checks the archive against that SHA-256, then every file against the manifest and,
where the storage recorded one, against the storage's own hash (a shared agent's ``model.zip``;
a per-trial folder's every file). Files are extracted into a staging folder first and moved
into place only when all of them passed; a file already in place is kept when equal, and one
that differs is refused (nothing is overwritten).
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tarfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from linkadapt.study.agents import SHARED_DIR
from linkadapt.study.artifacts import fsync_path, sha256_bytes, sha256_file
from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import open_studies, redact, shared_hashes

from ._store import Progress, complete_trials, store_studies, trial_hashes

#: The files of an agent's folder that a training resume needs and git does not keep.
PACKED = ("model.zip", "best_model.zip", "monitor.csv", "progress.csv", "evaluations.csv")
#: ...and a shared agent's training curve (a trial's is in its study's curves table).
PACKED_SHARED = (*PACKED, "train_curve.csv")
MANIFEST = "MANIFEST.json"
PACK_FORMAT = 1


@dataclass(frozen=True)
class Packed:
    path: Path
    sha256: str
    sha_file: Path
    files: int
    bytes_in: int


def _members(results: Path, storage: str, plan: str | None, patterns: tuple[str, ...]
             ) -> list[Path]:
    """The packed files of the plan's studies, relative to ``results``, sorted."""
    out = []
    for ls in store_studies(storage, str(results), plan, patterns):
        folder = results / ls.name
        shared = folder / SHARED_DIR
        out += [shared / n for n in PACKED_SHARED if (shared / n).is_file()]
        for t in complete_trials(ls):
            tf = folder / f"trial-{t.number}"
            out += [tf / n for n in PACKED if (tf / n).is_file()]
    return sorted(p.relative_to(results) for p in out)


def _add(tar: tarfile.TarFile, name: str, data: bytes) -> None:
    info = tarfile.TarInfo(name)
    info.size, info.mtime, info.mode = len(data), 0, 0o644
    info.uid = info.gid = 0
    info.uname = info.gname = ""
    tar.addfile(info, io.BytesIO(data))


def pack_plan(storage: str, results: str, plan: str | None, out: str | Path,
              patterns: tuple[str, ...] = (), progress: Progress = None) -> Packed:
    """Write the archive ``out`` of the plan's full models (``plan`` None: every study's of
    the storage, or of those ``patterns`` match) and its ``.sha256`` file."""
    root, out = Path(results), Path(out)
    if not out.name.endswith(".tar.xz"):
        raise LinkadaptError(f"--out {out}: the archive's name must end in .tar.xz")
    if not out.parent.is_dir():
        raise LinkadaptError(f"--out {out}: its folder does not exist")
    members = _members(root, storage, plan, patterns)
    if not members:
        raise LinkadaptError(f"none of the selected studies has a model in {root} (packed "
                             "already, or not trained here)")
    hashes = {m.as_posix(): sha256_file(root / m) for m in members}
    manifest = {"format": PACK_FORMAT, "plan": plan, "storage": redact(storage),
                "files": hashes}
    tmp = out.with_name(f".{out.name}.{os.getpid()}.partial")
    try:
        with tarfile.open(tmp, "w:xz", format=tarfile.PAX_FORMAT) as tar:
            _add(tar, MANIFEST, json.dumps(manifest, indent=1, sort_keys=True).encode())
            for i, m in enumerate(members):
                if progress is not None and i % 50 == 0:
                    progress(i, len(members), f"packing {m}")
                _add(tar, m.as_posix(), (root / m).read_bytes())
        fsync_path(tmp)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    sha = sha256_file(out)
    sha_file = out.with_name(out.name + ".sha256")
    sha_file.write_text(f"{sha}  {out.name}\n")
    return Packed(out, sha, sha_file, len(members), sum((root / m).stat().st_size
                                                         for m in members))


def expected_sha(archive: Path, sha: str | None) -> str:
    """The archive's SHA-256 as given, else as its ``.sha256`` file beside it says."""
    if sha:
        return sha.strip().lower()
    path = archive.with_name(archive.name + ".sha256")
    if not path.is_file():
        raise LinkadaptError(f"no SHA-256 to check {archive} against: give --sha256 HEX, or "
                             f"put its {path.name} beside it")
    return path.read_text().split()[0].lower()


def _safe_name(name: str) -> PurePosixPath:
    p = PurePosixPath(name)
    if p.is_absolute() or ".." in p.parts or len(p.parts) != 3 or \
            (p.parts[1] != SHARED_DIR and not p.parts[1].startswith("trial-")):
        raise LinkadaptError(f"refusing archive member '{name}': not STUDY/FOLDER/FILE")
    return p


def _stored_hashes(storage: str, studies: set[str]) -> dict[str, str]:
    """Member name -> the SHA-256 the storage recorded for it, for the studies named."""
    out = {}
    for ls in open_studies(storage, sorted(studies), missing_ok=True):
        for name, sha in (shared_hashes(ls.study) or {}).items():
            out[f"{ls.name}/{SHARED_DIR}/{name}"] = sha
        for t in complete_trials(ls):
            for name, sha in trial_hashes(t).items():
                out[f"{ls.name}/trial-{t.number}/{name}"] = sha
    return out


@dataclass(frozen=True)
class Unpacked:
    placed: int
    kept: int
    checked_by_storage: int
    checked_by_manifest: int


def _extract(tar: tarfile.TarFile, stage: Path) -> tuple[dict[str, str], dict]:
    """Every member into ``stage``, checked against the manifest; (member -> its SHA-256,
    the manifest)."""
    first = tar.next()
    if first is None or first.name != MANIFEST:
        raise LinkadaptError(f"the archive does not start with its {MANIFEST}")
    manifest = json.loads(tar.extractfile(first).read())  # type: ignore[union-attr]
    if manifest.get("format") != PACK_FORMAT:
        raise LinkadaptError(f"archive format {manifest.get('format')!r}, this linkadapt "
                             f"reads {PACK_FORMAT}")
    want, seen = dict(manifest["files"]), {}
    for m in iter(tar.next, None):
        name = _safe_name(m.name).as_posix()
        if not m.isfile() or name not in want or name in seen:
            raise LinkadaptError(f"refusing archive member '{m.name}': not a file its "
                                 "manifest lists once")
        data = tar.extractfile(m).read()  # type: ignore[union-attr]
        if sha256_bytes(data) != want[name]:
            raise LinkadaptError(f"{name} in the archive is not the file its manifest names")
        (stage / name).parent.mkdir(parents=True, exist_ok=True)
        (stage / name).write_bytes(data)
        seen[name] = want[name]
    if set(seen) != set(want):
        raise LinkadaptError(f"the archive lacks {len(set(want) - set(seen))} file(s) of "
                             "its manifest")
    return seen, manifest


def unpack_archive(archive: str | Path, results: str, storage: str | None = None,
                   sha: str | None = None) -> Unpacked:
    """Check the archive and its files (see the module docstring), then place them under
    ``results``. ``storage``: where the studies' hashes are (default: the one the archive
    was packed from); ``sha``: the archive's SHA-256 (default: its ``.sha256`` file's)."""
    archive, root = Path(archive), Path(results)
    if not archive.is_file():
        raise LinkadaptError(f"archive {archive} does not exist")
    want = expected_sha(archive, sha)
    if sha256_file(archive) != want:
        raise LinkadaptError(f"refusing {archive}: its SHA-256 is not {want} (changed, or "
                             "another archive)")
    root.mkdir(parents=True, exist_ok=True)
    stage = root / f".unpack-{os.getpid()}"
    stage.mkdir()
    try:
        with tarfile.open(archive, "r:xz") as tar:
            files, manifest = _extract(tar, stage)
        stored = _stored_hashes(storage or str(manifest.get("storage")),
                                {n.split("/")[0] for n in files})
        wrong = [n for n, h in files.items() if n in stored and stored[n] != h]
        if wrong:
            raise LinkadaptError(f"{wrong[0]} in the archive is not the file its study "
                                 f"stored ({len(wrong)} such file(s)): another storage's?")
        clash = [n for n in files if (root / n).is_file() and sha256_file(root / n) != files[n]]
        if clash:
            raise LinkadaptError(f"{root / clash[0]} exists and differs from the archive's "
                                 "(nothing was overwritten)")
        placed = 0
        for n in files:
            if not (root / n).is_file():
                (root / n).parent.mkdir(parents=True, exist_ok=True)
                os.replace(stage / n, root / n)
                placed += 1
        by_storage = sum(n in stored for n in files)
        return Unpacked(placed, len(files) - placed, by_storage, len(files) - by_storage)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
