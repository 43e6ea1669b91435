"""A trial folder's protocol on disk.

Artifacts are written into a hidden temporary folder ``.trial-N.partial-PID-XXXXXXXX@HOST``
next to their final place; every file in it is fsynced, then the folder is renamed into place
with ``os.replace`` (atomic on one filesystem) and the parent directory is fsynced. A worker
killed at any point therefore never leaves a half-written folder that looks finished: either
``trial-N/`` holds every artifact, or it does not exist (the partial folder is removed by the
next run on the same host, see :func:`parse_partial`). Once the storage holds the trial as
COMPLETE the folder gets its ``.complete`` marker (:func:`seal`).
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Any

from ..core import LinkadaptError, TrialError, host_name
from ..storage import storage_identity

PARTIAL_GLOB = ".trial-*.partial-*"


#: Written into ``trial-N/`` once the storage holds the trial as COMPLETE. The folder is
#: renamed into place before the ~20 storage writes that finish a trial, so a worker dying in
#: between leaves a full-looking folder of a trial that never completed: without the marker,
#: ``evaluate --model`` refuses it, and the next run sets it aside (``.trial-N.failed-…``).
COMPLETE_MARKER = ".complete"




def seal_complete(folder: Path) -> None:
    """Mark ``folder`` as the artifacts of a COMPLETE trial (idempotent)."""
    if folder.is_dir() and not (folder / COMPLETE_MARKER).exists():
        (folder / COMPLETE_MARKER).write_text("complete\n")
        fsync_path(folder)


def set_aside(folder: Path) -> Path | None:
    """Rename the folder of a trial that did not complete out of the way (kept for a look)."""
    if not folder.is_dir():
        return None
    dest = folder.parent / f".{folder.name}.failed-{uuid.uuid4().hex[:8]}"
    os.replace(folder, dest)
    fsync_path(folder.parent)
    return dest


def partial_name(final_name: str) -> str:
    """Hidden name of the temporary folder of ``final_name``, tagged with this PID and host."""
    return f".{final_name}.partial-{os.getpid()}-{uuid.uuid4().hex[:8]}@{host_name()}"


def parse_partial(name: str) -> tuple[str | None, int | None]:
    """(host, pid) of a partial folder name; host is None for names without one (old runs)."""
    tail = name.partition(".partial-")[2]
    tail, _, host = tail.partition("@")
    pid = tail.split("-")[0]
    return (host or None), (int(pid) if pid.isdigit() else None)


def fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_tree(folder: Path) -> None:
    """Flush every file of ``folder`` (and the folder itself) to stable storage."""
    for p in folder.rglob("*"):
        if p.is_file():
            fsync_path(p)
    fsync_path(folder)


#: ``RESULTS/STUDY/.owner.json``: the study and storage whose trials this folder holds.
OWNER_FILE = ".owner.json"


def _read_json(path: Path) -> dict[str, Any]:
    try:
        d = json.loads(path.read_text())
        return d if isinstance(d, dict) else {}
    except (OSError, ValueError):
        return {}


def _written_by(folder: Path) -> dict[str, Any] | None:
    """Study, storage identity and token recorded by the first trial or agent file of a folder
    made before owner files; None if none says."""
    for p in [*sorted(folder.glob("trial-*/trial.json")), folder / "shared-agent" / "agent.json"]:
        d = _read_json(p)
        st = d.get("storage")
        if isinstance(st, str) and st and not st.startswith("env:"):
            return {"study": d.get("study"), "storage": storage_identity(st),
                    "token": d.get("study_token")}
    return None


def _same_trials(folder: Path, stored: dict[int, dict[str, Any]]) -> bool:
    """Whether the folder's trial files are the stored study's trials: the SHA-256 of each
    one's ``metrics.json`` as the storage recorded it at completion (seeds and parameters
    alone follow from the study seed, so another storage's study of that name and seed would
    match them). How a study from before tokens is recognised under another URL."""
    import hashlib  # not ._hashes, which imports this module (no circle between modules)

    files = sorted(folder.glob("trial-*/metrics.json"))[:5]
    if not files or not stored:
        return False
    for p in files:
        number = p.parent.name[len("trial-"):]
        t = stored.get(int(number)) if number.isdigit() else None
        sha = (t or {}).get("sha")
        if not isinstance(sha, dict) or \
                sha.get("metrics.json") != hashlib.sha256(p.read_bytes()).hexdigest():
            return False
    return True


def claim_folder(folder: Path, study: str, storage: str, token: str | None,
                 stored: dict[int, dict[str, Any]] | None = None, write: bool = True) -> None:
    """Make ``folder`` this study's, or refuse it in one line, before anything is written.

    A results folder holds the trials of one study of one storage. The same study name in
    another storage (``--storage B.log`` beside ``sqlite:///A.db``, one ``--results``) would
    otherwise take A's trial folders for its own. ``storage`` is the run's
    ``storage_identity``; ``token`` the study's creation token in that storage (None when the
    study is not there yet); ``stored``: that study's trials (number → training seed and
    parameters). The folder is the study's when the tokens agree (a storage and its results
    moved elsewhere together stay one study), when it was written through this same storage
    (a study deleted and made again there, or one from before tokens), or, for a study from
    before tokens, when its trial files are the stored study's trials. The owner
    is recorded in :data:`OWNER_FILE`; a folder made before owner files is judged by what its
    trial files recorded. ``write=False`` only refuses a foreign folder: run checks so before
    its storage has opened, and records itself once it has (a storage that cannot open must
    leave no claim behind to refuse the corrected command).
    """
    owner = _read_json(folder / OWNER_FILE) or _written_by(folder)
    if owner:
        same_study = bool(token) and owner.get("token") == token
        same_storage = owner.get("storage") == storage and owner.get("study") == study
        if not (same_study or same_storage) and not owner.get("token") and not token:
            same_study = _same_trials(folder, stored or {})  # both from before tokens
        if not (same_study or same_storage):
            raise LinkadaptError(
                f"results folder {folder} holds study '{owner.get('study')}' of storage "
                f"{owner.get('storage')}, not this run's ({storage}): use another --results or "
                "--study (nothing was changed)")
        if (folder / OWNER_FILE).is_file() and (same_study or token is None):
            return  # recorded already (a moved folder keeps its file: nothing is rewritten)
    if not write:
        return
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / OWNER_FILE
    tmp = folder / f"{OWNER_FILE}.{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp.write_text(json.dumps({"study": study, "storage": storage, "token": token}) + "\n")
    try:
        if path.is_file():  # this study's, recorded before its token existed: add the token
            os.replace(tmp, path)
            return
        try:
            os.link(tmp, path)  # first owner wins: two storages starting at once cannot both
        except FileExistsError:
            claim_folder(folder, study, storage, token, stored)  # judged by the winner's file
    finally:
        tmp.unlink(missing_ok=True)


def check_owner(folder: Path, meta: dict[str, Any]) -> None:
    """Refuse to replace a trial folder that another study (or nobody) wrote."""
    try:
        old = json.loads((folder / "trial.json").read_text())
    except (OSError, ValueError):
        old = {}
    if old.get("study") != meta.get("study") or old.get("number") != meta.get("number"):
        raise TrialError(
            f"refusing to replace {folder}: it holds trial {old.get('number')} of study "
            f"{old.get('study')!r}, not trial {meta.get('number')} of {meta.get('study')!r}"
        )


def place(tmp: Path, final: Path, meta: dict[str, Any]) -> None:
    """Move the finished folder ``tmp`` to ``final`` atomically and durably: its data is on
    disk before the rename makes it visible, the rename itself survives a power cut, and a
    folder already at ``final`` is replaced only if it is an earlier attempt of this very
    trial (:func:`check_owner`)."""
    fsync_tree(tmp)
    if final.exists():  # left by an attempt killed between rename and tell
        old = _read_json(final / "trial.json").get("study_token")
        if old and meta.get("study_token") and old != meta["study_token"]:
            set_aside(final)  # a deleted study's of the same name: kept for a look
        else:
            check_owner(final, meta)
            shutil.rmtree(final)
    os.replace(tmp, final)
    fsync_path(final.parent)


def seal(folder: Path, complete: bool) -> None:
    """Bring a trial folder in line with its stored state: the marker for a COMPLETE trial,
    set aside for one that failed."""
    if complete:
        seal_complete(folder)
    else:
        set_aside(folder)
