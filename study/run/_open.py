"""Opening (or creating) a linkadapt study, with its metadata, and refusing a mismatch."""

from __future__ import annotations

import time
import uuid
import warnings
from typing import Any, NamedTuple

import optuna

from linkadapt.study.core import LinkadaptError, __version__
from linkadapt.study.storage import (
    METRIC_NAMES,
    NoStorage,
    check_schema,
    open_storage,
    read_study_attr,
    redact,
    set_study_token,
    study_meta,
    study_token,
    trial_attrs,
    with_retries,
    write_study_meta,
)

from ._config import StudyConfig, check_metadata
from ._sampling import make_sampler


class Existing(NamedTuple):
    """What the storage holds of a study before a run opens it."""

    new_storage: bool  # there is no storage at the URL yet: the run creates it
    token: str | None  # None: no such study yet, or one from before tokens
    trials: dict[int, dict[str, Any]]  # per trial number: its training seed, params and hashes


def existing_study(cfg: StudyConfig) -> Existing:
    """``cfg``'s study as its storage holds it, read without writing anything (no file, no
    schema). A server that does not answer fails here, in one line, as it would in
    ``open_study``; a study in a newer storage layout is refused."""
    try:
        storage = open_storage(cfg.storage, cfg.heartbeat_interval, cfg.grace_period,
                               create=False)
    except NoStorage:
        return Existing(True, None, {})
    try:
        sid = storage.get_study_id_from_name(cfg.study_name)
    except KeyError:
        return Existing(False, None, {})
    check_schema(storage, sid, cfg.study_name)
    token = read_study_attr(storage, sid, "token")
    trials = {t.number: {"seed": trial_attrs(t).get("seed"), "params": dict(t.params),
                         "sha": trial_attrs(t).get("artifact_sha256")}
              for t in storage.get_all_trials(sid, deepcopy=False)}
    return Existing(False, str(token) if token else None, trials)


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
    check_metadata(study_meta(study) or {}, wanted, name)
    return study


def _load_existing(cfg: StudyConfig, storage: Any, sampler: Any, wanted: dict[str, Any]
                   ) -> optuna.Study:
    """An existing study, once its creator has written its metadata (or completed here if
    that creator died first); a mismatch with ``wanted`` is refused."""
    name = cfg.study_name
    study = optuna.load_study(study_name=name, storage=storage, sampler=sampler)
    stored = study_meta(study)
    deadline = time.monotonic() + 2
    while stored is None and time.monotonic() < deadline:  # its creator may be mid-way
        time.sleep(0.2)
        stored = study_meta(study)
    if stored is None:
        if study.get_trials(deepcopy=False):
            raise LinkadaptError(
                f"study '{name}' in {redact(cfg.storage)} is not a linkadapt study; "
                f"choose another --study or remove it with `linkadapt delete --study {name}`"
            )
        # Half-made: created by a run killed before it wrote the metadata. Complete it.
        _write_metadata(study, wanted)
        stored = study_meta(study) or {}
    check_metadata(stored, wanted, name)
    return study


def version_note(study: optuna.Study) -> str | None:
    """One line when the study was created by another linkadapt version than this one (a
    resume is allowed: what could change the results is locked by ``check_metadata``)."""
    made_by = (study_meta(study) or {}).get("version")
    if not made_by or made_by == __version__:
        return None  # studies made before versions were recorded say nothing
    return (f"study '{study.study_name}' was created by linkadapt {made_by}; resuming it under "
            f"linkadapt {__version__}")


def _write_metadata(study: optuna.Study, wanted: dict[str, Any]) -> None:
    """Metric names, the token, then the metadata (``write_study_meta``: its filter keys
    first, the whole of it last): a study holding it is complete, one without it and
    without trials is half-made."""
    with warnings.catch_warnings():  # marked experimental in Optuna 5.1
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        study.set_metric_names(METRIC_NAMES)
    if study_token(study) is None:  # before the metadata: whoever sees one sees both
        set_study_token(study, uuid.uuid4().hex)
    write_study_meta(study, wanted)
