"""Where linkadapt keeps what it stores with a study and its trials, and the one way to read it.

Optuna's CLI (``optuna studies``, ``optuna trials``) and its dashboard print user attributes
whole, one study or trial a line. So user attributes hold only the short keys a user filters
on: a study's algorithm, scenario, formulation, agent and seed (:data:`STUDY_FILTER_KEYS`), a
trial's feasibility (:data:`TRIAL_USER_KEYS`). Everything else, the study's configuration, its
creation token, its shared agent's hashes and its per-trial actors' hashes, a trial's metrics,
artifact hashes and bookkeeping, is a system attribute named ``linkadapt:KEY``.

Studies written before this layout (layout 1) kept all of it in user attributes. Every read
here looks at the system attribute first and at the user attribute second, so both layouts,
and an old study resumed under this layout, read alike. A study whose layout is newer than
:data:`SCHEMA` is refused in one line: this version would misread it.
"""

from __future__ import annotations

from typing import Any

import optuna
from optuna.storages import BaseStorage
from optuna.trial import FrozenTrial

from ..core import LinkadaptError
from ._schema import META_KEY, SHARED_AGENT_ATTR, TOKEN_KEY, TRIAL_ACTORS_ATTR

#: The storage layout this version writes and the newest it reads (1: all in user attributes).
SCHEMA = 2
PREFIX = "linkadapt:"
_SCHEMA_KEY = PREFIX + "schema"
#: Study user attributes kept short for filtering (``optuna studies``), from the metadata.
STUDY_FILTER_KEYS = {"algo": "algo", "scenario": "scenario_name",
                     "formulation": "formulation", "agent": "agent", "seed": "seed"}
#: Trial attributes kept as user attributes (``optuna trials``); the rest are system ones.
TRIAL_USER_KEYS = frozenset({"feasible"})
#: Study keys and the user attribute layout 1 kept each under.
_STUDY_KEYS = {"meta": META_KEY, "token": TOKEN_KEY, "shared_agent": SHARED_AGENT_ATTR,
               "trial_actors": TRIAL_ACTORS_ATTR}
#: The system attribute of the shared agent's hashes (published in one transaction with its
#: lock's home, ``agents._lock``).
SHARED_HASHES_KEY = PREFIX + "shared_agent"


def _handle(study: optuna.Study) -> tuple[BaseStorage, int]:
    # Study has no public handle on its storage and id; these two attributes are stable across
    # Optuna 3-5 and are what Study itself uses. Optuna 5 has no public system-attribute API.
    return study._storage, study._study_id  # noqa: SLF001


def read_study_attr(storage: BaseStorage, sid: int, key: str) -> Any:
    """Study attribute ``key`` (one of :data:`_STUDY_KEYS`): system first, then layout 1."""
    value = storage.get_study_system_attrs(sid).get(PREFIX + key)
    if value is None:
        value = storage.get_study_user_attrs(sid).get(_STUDY_KEYS[key])
    return value


def study_attr(study: optuna.Study, key: str) -> Any:
    """Study attribute ``key`` (``meta``, ``token``, ``shared_agent``, ``trial_actors``)."""
    storage, sid = _handle(study)
    return read_study_attr(storage, sid, key)


def set_study_attr(study: optuna.Study, key: str, value: Any) -> None:
    if key not in _STUDY_KEYS:
        raise KeyError(key)
    storage, sid = _handle(study)
    storage.set_study_system_attr(sid, PREFIX + key, value)


def check_schema(storage: BaseStorage, sid: int, name: str) -> None:
    """Refuse a study written in a newer layout than this version reads (one line)."""
    stored = storage.get_study_system_attrs(sid).get(_SCHEMA_KEY) or 1
    if int(stored) > SCHEMA:
        from ..core import __version__

        meta = storage.get_study_system_attrs(sid).get(PREFIX + "meta") or {}
        by = f"linkadapt {meta['version']}" if meta.get("version") else "a newer linkadapt"
        raise LinkadaptError(
            f"study '{name}' was written by {by} in storage layout {stored}; linkadapt "
            f"{__version__} reads layouts up to {SCHEMA}: upgrade linkadapt to use it")


def study_meta(study: optuna.Study) -> dict[str, Any] | None:
    """The study's linkadapt metadata (its whole configuration), None for a study that has
    none (not linkadapt's, or half-made); refused when its layout is too new."""
    storage, sid = _handle(study)
    check_schema(storage, sid, study.study_name)
    meta = read_study_attr(storage, sid, "meta")
    return dict(meta) if meta else None


def write_study_meta(study: optuna.Study, meta: dict[str, Any]) -> None:
    """The filter keys, then the layout, then the metadata last: a study holding the
    metadata is complete (one without it, and without trials, is half-made)."""
    storage, sid = _handle(study)
    for key, source in STUDY_FILTER_KEYS.items():
        study.set_user_attr(key, meta.get(source))
    storage.set_study_system_attr(sid, _SCHEMA_KEY, SCHEMA)
    storage.set_study_system_attr(sid, PREFIX + "meta", meta)


def study_token(study: optuna.Study) -> str | None:
    """The study's creation token (None for a study made before tokens)."""
    storage, sid = _handle(study)
    token = read_study_attr(storage, sid, "token")
    return str(token) if token else None


def set_study_token(study: optuna.Study, token: str | None) -> None:
    storage, sid = _handle(study)
    storage.set_study_system_attr(sid, PREFIX + "token", token)


def shared_hashes(study: optuna.Study) -> dict[str, str] | None:
    """SHA-256 of the files of the study's shared (``--agent conditioned``) agent, or None."""
    storage, sid = _handle(study)
    hashes = read_study_attr(storage, sid, "shared_agent")
    return dict(hashes) if hashes else None


def set_shared_hashes(study: optuna.Study, hashes: dict[str, str]) -> None:
    set_study_attr(study, "shared_agent", hashes)


def trial_attrs(t: FrozenTrial) -> dict[str, Any]:
    """Every linkadapt attribute of a trial, in either layout (system attributes win)."""
    own = {k[len(PREFIX):]: v for k, v in t.system_attrs.items() if k.startswith(PREFIX)}
    return {**t.user_attrs, **own}


def set_trial_attr(trial: optuna.Trial | FrozenTrial, key: str, value: Any,
                   storage: BaseStorage | None = None) -> None:
    """Store one trial attribute where :func:`trial_attrs` reads it. A FrozenTrial (a trial
    another process runs) needs the ``storage`` that holds it."""
    st = storage if storage is not None else trial.storage  # type: ignore[union-attr]
    trial_id = trial._trial_id  # noqa: SLF001  (Optuna has no public id of a live trial)
    if key in TRIAL_USER_KEYS:
        st.set_trial_user_attr(trial_id, key, value)
    else:
        st.set_trial_system_attr(trial_id, PREFIX + key, value)


def new_trial_system_attrs(attrs: dict[str, Any]) -> dict[str, Any]:
    """``attrs`` as the system attributes of a trial made with ``optuna.create_trial``."""
    return {PREFIX + k: v for k, v in attrs.items()}
