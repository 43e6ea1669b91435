"""Actor files on disk: written beside a ``model.zip``, their SHA-256 recorded in the study,
and loaded back only when their bytes have that hash (``--trust-model`` aside), as a model file
is.

Where each hash is kept: a shared agent's with its other files' hashes
(``storage.shared_hashes``); a per-trial model's in the study attribute ``trial_actors``
(trial number -> hash, ``storage.study_attr``), since a finished trial's own attributes cannot
be written any more. An actor is taken from the ``model.zip`` only after that file's own
stored hash is checked (loading it unpickles code).
"""

from __future__ import annotations

import io
import json
import os
from functools import lru_cache
from pathlib import Path
from typing import Any

from linkadapt.envs import ScenarioConfig
from linkadapt.study.artifacts import fsync_path, sha256_bytes
from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import set_shared_hashes, set_study_attr, shared_hashes, study_attr

from ._actor import actor_bytes, actor_file_name, load_actor

MODEL_ZIP = "model.zip"


def actor_source(path: Path) -> str:
    """The SHA-256 of the ``model.zip`` an actor file was taken from, as the file records it
    (read without running code: for ``--trust-model``, where nothing stored is consulted)."""
    data = path.read_bytes()
    try:
        if path.suffix == ".msgpack":
            from flax import serialization

            meta = json.loads(serialization.msgpack_restore(data)["meta"])
        else:
            import torch

            meta = torch.load(io.BytesIO(data), weights_only=True)["meta"]
        return str(meta["source_sha256"])
    except Exception as e:  # any decoding failure of a damaged file
        raise LinkadaptError(f"actor file {path} is corrupt ({type(e).__name__})") from None


@lru_cache(maxsize=4)
def _cached_actor(path: str, sha: str | None, algo: str, setup: str) -> Any:
    from ._sb3 import SB3Policy

    data = Path(path).read_bytes()
    if sha is not None and sha256_bytes(data) != sha:  # the bytes hashed are the bytes loaded
        raise LinkadaptError(f"refusing {path}: its SHA-256 is not the one the study stored "
                             "(the file was changed); give --trust-model if it is from a "
                             "trusted source")
    d = json.loads(setup)
    cond = tuple(d["condition"]) if d["condition"] is not None else None
    model = load_actor(algo, d["hp"], ScenarioConfig.from_dict(d["scenario"]), data,
                       Path(path), cond)  # type: ignore[arg-type]
    return SB3Policy(model)


def actor_policy(path: Path, sha: str | None, algo: str, hp: dict[str, Any],
                 scenario: ScenarioConfig,
                 condition: tuple[float, float, str] | None = None) -> Any:
    """The batched policy of the actor file ``path``, refused unless its bytes have the stored
    hash ``sha`` (None: trusted, unchecked). Loaded once per process."""
    setup = json.dumps({"hp": hp, "scenario": scenario.to_dict(),
                        "condition": list(condition) if condition else None},
                       sort_keys=True, default=str)
    return _cached_actor(str(path), sha, algo, setup)


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    fsync_path(tmp)
    os.replace(tmp, path)
    fsync_path(path.parent)


def _extract(algo: str, model_file: Path, want: str | None) -> bytes:
    """The actor of ``model_file``, after checking the file against its stored hash."""
    from ._sb3 import load_model

    if not model_file.is_file():
        raise LinkadaptError(f"{model_file} is missing: its actor cannot be taken from it "
                             "(unpack the plan's models first)")
    data = model_file.read_bytes()
    if want is None or sha256_bytes(data) != want:
        raise LinkadaptError(f"refusing {model_file}: its SHA-256 is not the one its study "
                             "stored (changed, or never recorded)")
    return actor_bytes(algo, load_model(algo, io.BytesIO(data)), want)


def _up_to_date(path: Path, recorded: object) -> bool:
    return isinstance(recorded, str) and path.is_file() and \
        sha256_bytes(path.read_bytes()) == recorded


def _read_meta(path: Path) -> tuple[dict[str, Any], str, dict[str, Any]]:
    """A model's ``agent.json`` or ``trial.json``: (the whole file, algorithm,
    hyperparameters), or a one-line error naming the file."""
    try:
        meta = json.loads(path.read_text())
        return meta, str(meta["algo"]), dict(meta["hyperparameters"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise LinkadaptError(f"{path} is unreadable or incomplete ({e})") from None


def write_shared_actor(folder: Path, study: Any) -> bool:
    """Write the actor file of the shared agent in ``folder`` and record its hash with the
    study's other agent hashes. False when it is there already with its recorded hash."""
    stored = shared_hashes(study) or {}
    _, algo, hp = _read_meta(folder / "agent.json")
    name = actor_file_name(hp)
    if _up_to_date(folder / name, stored.get(name)):
        return False
    data = _extract(algo, folder / MODEL_ZIP, stored.get(MODEL_ZIP))
    _write_atomic(folder / name, data)
    # The file first, then its hash: an interrupted run leaves an unrecorded file, rewritten
    # by the next one.
    set_shared_hashes(study, {**stored, name: sha256_bytes(data)})
    return True


def write_trial_actor(folder: Path, study: Any, number: int, hashes: dict[str, str]) -> bool:
    """Write the actor file of per-trial model ``folder/model.zip`` (trial ``number``, whose
    stored artifact hashes are ``hashes``) and record its hash in ``TRIAL_ACTORS_ATTR``. False
    when it is there already with its recorded hash."""
    meta, algo, hp = _read_meta(folder / "trial.json")
    if meta.get("study") != study.study_name or meta.get("number") != number:
        raise LinkadaptError(f"{folder} holds trial {meta.get('number')} of study "
                             f"'{meta.get('study')}', not trial {number} of '{study.study_name}'")
    actors = dict(study_attr(study, "trial_actors") or {})
    name = actor_file_name(hp)
    if _up_to_date(folder / name, actors.get(str(number))):
        return False
    data = _extract(algo, folder / MODEL_ZIP, hashes.get(MODEL_ZIP))
    _write_atomic(folder / name, data)
    set_study_attr(study, "trial_actors", {**actors, str(number): sha256_bytes(data)})
    return True
