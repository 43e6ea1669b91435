"""``linkadapt report``: a storage's studies, loaded into the trials table and checked against
their artifacts here, then handed to analysis, which computes and draws the report."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import optuna

from linkadapt.analysis import DEFAULT_ALPHA, DEFAULT_REF, ReportResult, write_report

from ..artifacts import find_missing_artifacts
from ..storage import redact
from ._table import _storage, load_trials, param_importances


def _storage_label(storage: str | optuna.storages.BaseStorage) -> str:
    """The storage as REPORT.md names it: its URL (password hidden) or journal file path."""
    if isinstance(storage, str):
        return redact(storage)
    url = getattr(storage, "url", None)  # an RDB storage keeps the URL it was opened with
    if isinstance(url, str):
        return redact(url)
    backend = getattr(storage, "_backend", None)  # a journal: its file (Optuna 5.1 internals)
    path = getattr(backend, "_file_path", None)
    if isinstance(path, str):
        return path
    return type(storage).__name__


def write_study_report(
    storage: str | optuna.storages.BaseStorage,
    studies: Sequence[str] | None = None,
    out_dir: str | Path = "results/report",
    formats: Sequence[str] = ("png",),
    ref: Sequence[float] = DEFAULT_REF,
    alpha: float = DEFAULT_ALPHA,
) -> ReportResult:
    """Write the report of ``studies`` (default: every linkadapt study) of ``storage``: trials.csv,
    fronts.csv, summary.csv, train_time.csv, importance.csv, missing_artifacts.csv, the figures
    and REPORT.md (see :func:`linkadapt.analysis.write_report`).

    Raises:
        ReportError: no study, unknown study, or no COMPLETE trial.
    """
    st = _storage(storage)
    names = None if studies is None else list(studies)
    trials = load_trials(storage if isinstance(storage, str) else st, names)  # names the URL
    return write_report(trials, out_dir, formats, ref, alpha, storage_label=_storage_label(st),
                        missing=find_missing_artifacts(trials),
                        importances=param_importances(st, names))
