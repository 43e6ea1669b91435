"""Check-and-write transactions on a study, for the writes that two processes must never both
make: taking or renewing a lock, publishing under it, re-queuing one configuration.

Optuna's storages have no compare-and-set, so each storage gets its own transaction:

- **RDB** (SQLite, PostgreSQL): one SQLAlchemy session on Optuna's own tables that first
  locks the study's row (``SELECT … FOR UPDATE``, as Optuna's trial creation does; SQLite's
  transactions are ``BEGIN IMMEDIATE`` here, see ``_open._serialize_sqlite``). Every
  transaction of this module and every trial creation of the study wait on that row, so the
  read and the write below it are one step; nothing is written unless all of it commits.
- **Journal**: the journal file's own lock, held from the replay that reads the study to the
  appends that write it (:meth:`SafeJournalFileBackend.exclusive`); no other process appends
  in between. (Optuna breaks a journal lock held for 30 s, so a process stopped *inside* this
  short section is the one case it cannot fence.)
- **In memory** (one process): the storage's own re-entrant lock.

A transaction that fails part-way rolls back (RDB) or has appended nothing yet (journal), so
the whole of it is retried on a transient error; ``decide`` must therefore be a pure
function of what it reads. Optuna internals used here are checked against Optuna 5.1.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import optuna
from optuna.storages import BaseStorage, InMemoryStorage, JournalStorage, RDBStorage
from optuna.trial import FrozenTrial

from ._attrs import PREFIX, trial_attrs
from ._journal import SafeJournalFileBackend
from ._retry import with_retries


@dataclass(frozen=True)
class Writes:
    """What a transaction writes: study system and user attributes (key → JSON value)."""

    system: dict[str, Any] = field(default_factory=dict)
    user: dict[str, Any] = field(default_factory=dict)


#: ``decide(system_attrs) -> Writes | None``: given the study's system attributes as the
#: transaction reads them, what to write (None: nothing, and the transaction answers False).
Decide = Callable[[dict[str, Any]], Writes | None]


def _backend(study: optuna.Study) -> BaseStorage:
    """The study's storage itself. Study keeps it private; Optuna wraps an RDBStorage in a
    _CachedStorage, whose cache holds trials only and picks up trials added behind it (as it
    does those of other processes), so writing to the RDBStorage directly is safe."""
    from optuna.storages._cached_storage import _CachedStorage

    storage = study._storage  # noqa: SLF001
    return storage._backend if isinstance(storage, _CachedStorage) else storage  # noqa: SLF001


def study_system_attrs(study: optuna.Study) -> dict[str, Any]:
    """The study's system attributes, read now (Optuna 5's Study has no public reader)."""
    return dict(study._storage.get_study_system_attrs(study._study_id))  # noqa: SLF001


def update_study(study: optuna.Study, decide: Decide) -> bool:
    """In one transaction: read the study's system attributes, and write what ``decide``
    returns; True if it returned writes (all of them are then stored), False if None."""
    storage, sid = _backend(study), study._study_id  # noqa: SLF001
    if isinstance(storage, RDBStorage):
        return with_retries(lambda: _rdb_update(storage, sid, decide))
    with _exclusive(storage):
        writes = decide(dict(storage.get_study_system_attrs(sid)))
        if writes is None:
            return False
        for key, value in writes.user.items():
            storage.set_study_user_attr(sid, key, value)
        for key, value in writes.system.items():
            storage.set_study_system_attr(sid, key, value)
        return True


def add_trial_once(study: optuna.Study, template: FrozenTrial, key: str, value: Any) -> bool:
    """Add ``template`` to the study unless one of its trials has attribute ``key`` equal to
    ``value`` (``_attrs.trial_attrs``: a system attribute, or a user one in an old study;
    ``template`` carries it): check and insert in one transaction. True if this call added
    it."""
    template._validate()  # noqa: SLF001 -- what Study.add_trial checks first
    storage, sid = _backend(study), study._study_id  # noqa: SLF001
    if isinstance(storage, RDBStorage):
        return with_retries(lambda: _rdb_add_once(storage, sid, template, key, value))
    with _exclusive(storage):
        if any(trial_attrs(t).get(key) == value
               for t in storage.get_all_trials(sid, deepcopy=False)):
            return False
        storage.create_new_trial(sid, template_trial=template)
        return True


@contextlib.contextmanager
def _exclusive(storage: BaseStorage) -> Iterator[None]:
    """No other writer of the storage, in any process, until the block ends (journal and
    in-memory storages)."""
    if isinstance(storage, JournalStorage) and isinstance(storage._backend,  # noqa: SLF001
                                                          SafeJournalFileBackend):
        # The storage's thread lock first (re-entrant in RetryingJournalStorage), then the file
        # lock: the order of Optuna's own writes, so no thread waits on the other's lock.
        with storage._thread_lock, storage._backend.exclusive():  # noqa: SLF001
            yield
        return
    if isinstance(storage, InMemoryStorage):
        with storage._lock:  # noqa: SLF001 -- re-entrant; the storage's every call takes it
            yield
        return
    raise TypeError(f"no check-and-write transaction for {type(storage).__name__} "
                    "(open storages with linkadapt.study.storage.open_storage)")


@contextlib.contextmanager
def _session(storage: RDBStorage, study_id: int) -> Iterator[Any]:
    """A session whose transaction holds the study's row; committed at the end, rolled back
    (nothing written) on any error."""
    from optuna.storages._rdb import models
    from optuna.storages._rdb.storage import _create_scoped_session

    with _create_scoped_session(storage.scoped_session) as session:
        models.StudyModel.find_or_raise_by_id(study_id, session, for_update=True)
        yield session


def _rdb_update(storage: RDBStorage, study_id: int, decide: Decide) -> bool:
    from optuna.storages._rdb import models

    with _session(storage, study_id) as session:
        rows = {r.key: r for r in session.query(models.StudySystemAttributeModel)
                .filter(models.StudySystemAttributeModel.study_id == study_id)}
        writes = decide({k: json.loads(r.value_json) for k, r in rows.items()})
        if writes is None:
            return False
        for model, values in ((models.StudyUserAttributeModel, writes.user),
                              (models.StudySystemAttributeModel, writes.system)):
            for key, value in values.items():
                row = rows.get(key) if model is models.StudySystemAttributeModel else \
                    session.query(model).filter(model.study_id == study_id,
                                                model.key == key).one_or_none()
                if row is None:
                    session.add(model(study_id=study_id, key=key, value_json=json.dumps(value)))
                else:
                    row.value_json = json.dumps(value)
        return True


def _rdb_add_once(storage: RDBStorage, study_id: int, template: FrozenTrial, key: str,
                  value: Any) -> bool:
    from optuna.storages._rdb import models

    trial = models.TrialModel
    with _session(storage, study_id) as session:
        for attr, name in ((models.TrialSystemAttributeModel, PREFIX + key),
                           (models.TrialUserAttributeModel, key)):  # this layout, then the old
            stored = (session.query(attr.value_json).join(trial, trial.trial_id == attr.trial_id)
                      .filter(trial.study_id == study_id, attr.key == name))
            if any(json.loads(v) == value for (v,) in stored):
                return False
        # Optuna's own insertion, in this session: the same rows study.add_trial would write.
        storage._get_prepared_new_trial(study_id, template, session)  # noqa: SLF001
        return True
