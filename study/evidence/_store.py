"""The studies of the compact evidence store and where their files are.

Every ``evidence`` store command (actors, tables, pack, unpack, replay) works on the studies
of one storage, selected by a plan (``--plan NAME``: its planned studies that the storage
holds) and/or shell patterns on their names (``--study PATTERN``). A study's files are under
``RESULTS/STUDY``: ``shared-agent/`` for a conditioned study, ``trial-N/`` for each trial.
Nothing here trusts the absolute ``artifact_dir`` a trial recorded: the store's commands read
and write under ``RESULTS`` only.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from fnmatch import fnmatch
from pathlib import Path
from typing import Any

from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import LinkadaptStudy, open_studies, redact, trial_attrs

Progress = Callable[[int, int, str], None] | None


def store_studies(storage: str, results: str, plan: str | None = None,
                  patterns: Sequence[str] = ()) -> list[LinkadaptStudy]:
    """The studies of ``storage`` that plan ``plan`` names (all when None) and whose name
    matches one of ``patterns`` (all when empty). A pattern that matches nothing, or a plan
    none of whose studies is stored, is an error: nothing is done as if it were complete."""
    names = None
    if plan is not None:
        from ._plan import studies_of

        names = [p.config.study for p in studies_of(plan, storage, results)]
    found = open_studies(storage, names, missing_ok=True)
    if plan is not None and not found:
        raise LinkadaptError(f"no study of plan '{plan}' is in {redact(storage)}")
    for pat in patterns:
        if not any(fnmatch(ls.name, pat) for ls in found):
            raise LinkadaptError(f"--study '{pat}' matches no study of {redact(storage)}"
                                 + (f" in plan '{plan}'" if plan else ""))
    return [ls for ls in found if not patterns or any(fnmatch(ls.name, p) for p in patterns)]


def complete_trials(ls: LinkadaptStudy) -> list[Any]:
    """The study's COMPLETE trials, in number order."""
    from optuna.trial import TrialState

    return sorted(ls.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)),
                  key=lambda t: t.number)


def trial_hashes(t: Any) -> dict[str, str]:
    """The SHA-256 of each artifact file the trial recorded when it completed ({} if none)."""
    h = trial_attrs(t).get("artifact_sha256")
    if isinstance(h, str):
        try:
            h = json.loads(h)
        except ValueError:
            return {}
    return dict(h) if isinstance(h, dict) else {}


def trial_folder(results: str | Path, study: str, number: int) -> Path:
    return Path(results) / study / f"trial-{number}"


def check_trial_json(folder: Path, study: str, number: int) -> dict[str, Any]:
    """The trial's ``trial.json``, refused unless it names this study and trial."""
    try:
        meta = json.loads((folder / "trial.json").read_text())
    except (OSError, ValueError) as e:
        raise LinkadaptError(f"{folder / 'trial.json'} is missing or unreadable ({e})") from None
    if meta.get("study") != study or meta.get("number") != number:
        raise LinkadaptError(f"{folder} holds trial {meta.get('number')} of study "
                             f"'{meta.get('study')}', not trial {number} of '{study}'")
    return meta


def is_conditioned(ls: LinkadaptStudy) -> bool:
    return ls.meta.get("agent") == "conditioned"
