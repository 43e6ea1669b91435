"""Opening (or creating) a linkadapt study, with its metadata, and refusing a mismatch."""

from __future__ import annotations

import time
import uuid
import warnings
from typing import Any

import optuna

from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import (
    META_KEY,
    METRIC_NAMES,
    TOKEN_KEY,
    open_storage,
    redact,
    storage_file,
    with_retries,
)

from ._config import StudyConfig, check_metadata
from ._sampling import make_sampler


def existing_study(cfg: StudyConfig) -> tuple[str | None, dict[int, dict[str, Any]]]:
    """``cfg``'s study as its storage holds it, read without writing anything: its creation
    token (None when the storage file or the study does not exist yet, or predates tokens)
    and, per trial number, the training seed and parameters each trial recorded. A server that
    does not answer fails here, in one line, as it would in ``open_study``."""
    path = storage_file(cfg.storage)
    if path is not None and not path.is_file():
        return None, {}
    storage = open_storage(cfg.storage, cfg.heartbeat_interval, cfg.grace_period, create=False)
    try:
        sid = storage.get_study_id_from_name(cfg.study_name)
    except KeyError:
        return None, {}
    token = storage.get_study_user_attrs(sid).get(TOKEN_KEY)
    trials = {t.number: {"seed": t.user_attrs.get("seed"), "params": dict(t.params),
                         "sha": t.user_attrs.get("artifact_sha256")}
              for t in storage.get_all_trials(sid, deepcopy=False)}
    return (str(token) if token else None), trials


def open_study(cfg: StudyConfig, create: bool = True) -> optuna.Study:
    storage = open_storage(cfg.storage, cfg.heartbeat_interval, cfg.grace_period)
    name = cfg.study_name
    wanted = cfg.metadata()
    sampler = make_sampler(cfg.sampler, cfg.seed)
    existing = {s.study_name for s in optuna.get_all_study_summaries(storage)}
    if name in existing:
        return _load_existing(cfg, storage, sampler, wanted)
    if not create:
        raise LinkadaptError(f"no study '{name}' in {redact(cfg.storage)}")
    try:  # only the process that really creates the study writes its token and metadata
        study = with_retries(lambda: optuna.create_study(
            study_name=name, storage=storage, sampler=sampler,
            directions=["minimize", "minimize"], load_if_exists=False,
        ))
    except optuna.exceptions.DuplicatedStudyError:  # another host created it meanwhile
        return _load_existing(cfg, storage, sampler, wanted)
    _write_metadata(study, wanted)
    check_metadata(study.user_attrs[META_KEY], wanted, name)
    return study


def _load_existing(cfg: StudyConfig, storage: Any, sampler: Any, wanted: dict[str, Any]
                   ) -> optuna.Study:
    """An existing study, once its creator has written its metadata (or completed here if
    that creator died first); a mismatch with ``wanted`` is refused."""
    name = cfg.study_name
    study = optuna.load_study(study_name=name, storage=storage, sampler=sampler)
    stored = study.user_attrs.get(META_KEY)
    deadline = time.monotonic() + 2
    while stored is None and time.monotonic() < deadline:  # its creator may be mid-way
        time.sleep(0.2)
        stored = study.user_attrs.get(META_KEY)
    if stored is None:
        if study.get_trials(deepcopy=False):
            raise LinkadaptError(
                f"study '{name}' in {redact(cfg.storage)} is not a linkadapt study; "
                f"choose another --study or remove it with `linkadapt delete --study {name}`"
            )
        # Half-made: created by a run killed before it wrote the metadata. Complete it.
        _write_metadata(study, wanted)
        stored = study.user_attrs.get(META_KEY)
    check_metadata(stored, wanted, name)
    return study


#: Metadata keys also stored as plain study attributes, for filtering in other tools.
_PLAIN_KEYS = ("algo", "seed", "space", "fixed_w1")


def _write_metadata(study: optuna.Study, wanted: dict[str, Any]) -> None:
    """Metric names and plain filter keys first, the ``linkadapt`` metadata last: a study
    holding that key is complete, one without it and without trials is half-made."""
    with warnings.catch_warnings():  # marked experimental in Optuna 5.1
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        study.set_metric_names(METRIC_NAMES)
    if TOKEN_KEY not in study.user_attrs:  # before the metadata: whoever sees one sees both
        study.set_user_attr(TOKEN_KEY, uuid.uuid4().hex)
    for key in _PLAIN_KEYS:
        study.set_user_attr(key, wanted.get(key))
    study.set_user_attr("preset", wanted["preset"]["name"])
    study.set_user_attr(META_KEY, wanted)
