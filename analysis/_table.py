"""The trials table: the one input of analysis (one row per trial, any state).

``linkadapt.study`` loads a storage into this table (``linkadapt.study.load_trials``); analysis
reads the table alone and never opens a storage. Besides :data:`BASE_COLUMNS` every table has
``kind`` (the stored algorithm kind: ``sb3``, ``ql`` or ``reference``) and ``algo_rank`` (the
algorithm's place in the registry: the paper's order), so analysis needs no registry of its own.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

#: The algorithm kind of a reference policy (no training); every other kind is a learner.
REFERENCE_KIND = "reference"
#: Columns that describe the algorithm, not the trial: used for ordering, not written to CSV.
ALGO_COLUMNS: tuple[str, ...] = ("kind", "algo_rank")

#: Columns every trials table has, in this order (user attributes and ``hp_*`` follow).
BASE_COLUMNS: tuple[str, ...] = (
    "study",
    "algo",
    "preset",
    "space",
    "number",
    "state",
    "w1",
    "param",
    "param_value",
    "f1",
    "energy_fraction",
    "feasible_episode_fraction",
    "constraint",
    "feasible",
    "artifact_dir",
    "train_ms_per_step",
    "scenario_w1",
    "availability_th",
    "feasible_fraction_th",
)


class ReportError(RuntimeError):
    """Nothing to analyse (empty storage, unknown study, no complete trial)."""


def feasible_trials(df: pd.DataFrame) -> pd.DataFrame:
    """COMPLETE, feasible trials with finite (f1, energy_fraction)."""
    obj = df[["f1", "energy_fraction"]].to_numpy(dtype=float)
    keep = (df["state"] == "COMPLETE").to_numpy() & df["feasible"].to_numpy(dtype=bool)
    keep &= np.isfinite(obj).all(axis=1)
    return df[keep]


def algo_order(df: pd.DataFrame) -> list[str]:
    """Distinct algorithm names of a trials table: learners before references, each in the
    registry's order (``algo_rank``), then any unranked ones alphabetically."""
    if df.empty:
        return []
    rank = pd.to_numeric(df.get("algo_rank", pd.Series(np.nan, index=df.index)),
                         errors="coerce")
    ref = (df.get("kind", pd.Series("", index=df.index)) == REFERENCE_KIND).astype(int)
    keys = {}
    for algo, r, is_ref in zip(df["algo"].astype(str), rank, ref, strict=True):
        if algo not in keys:
            keys[algo] = (int(is_ref), 0 if np.isfinite(r) else 1,
                          float(r) if np.isfinite(r) else 0.0, algo)
    return sorted(keys, key=keys.__getitem__)


def learner_algos(df: pd.DataFrame) -> set[str]:
    """The algorithms of a trials table that learn (their stored kind is not a reference)."""
    if df.empty or "kind" not in df.columns:
        return set()
    return set(df.loc[df["kind"] != REFERENCE_KIND, "algo"].astype(str))
