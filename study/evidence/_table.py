"""Read linkadapt studies into the trials table that analysis reads (one row per trial).

The table's columns are analysis's contract (:data:`linkadapt.analysis.BASE_COLUMNS`, then
``kind`` and ``algo_rank``); this module is the only place a storage becomes a table.
"""

from __future__ import annotations

import json
import math
from typing import Any

import optuna
import pandas as pd

from linkadapt.analysis import ALGO_COLUMNS, BASE_COLUMNS, ReportError
from linkadapt.envs import ScenarioConfig

from ..agents import ALGORITHMS
from ..artifacts import locate_artifact_dir
from ..core import LinkadaptError
from ..storage import (
    AVAILABILITY,
    is_feasible,
    open_storage,
    open_studies,
    study_meta,
    trial_attrs,
)

_DEFAULTS = ScenarioConfig()
#: The registry's order (learners first, as the paper lists them), for ``algo_rank``.
_RANK = {name: i for i, name in enumerate(ALGORITHMS)}


def _storage(storage: str | optuna.storages.BaseStorage) -> optuna.storages.BaseStorage:
    """The storage at a URL or journal path, opened as ``linkadapt`` opens it, never created:
    a missing SQLite or journal file is an error, not a new empty database."""
    if not isinstance(storage, str):
        return storage
    try:
        return open_storage(storage, create=False)
    except LinkadaptError as e:
        raise ReportError(str(e)) from None


def _scalar(value: Any) -> Any:
    """Keep scalars as they are; render anything else (lists, dicts) as a string."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)


def _float(value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        return math.nan
    return out


def algo_kind(meta: dict[str, Any]) -> str:
    """A study's algorithm kind, as stored (older metadata has none: the registry's)."""
    kind = meta.get("kind")
    if kind:
        return str(kind)
    spec = ALGORITHMS.get(str(meta.get("algo")))
    return spec.kind if spec is not None else "unknown"


def learner_label(meta: dict[str, Any], algo: str) -> str:
    """The name a study's trials report under. A learner that a built-in plan file trains has
    the plan's label (``sac-sbx-100k``, ``sac-sbx-ctx``); any other is named from its setup
    in the same grammar, so that a report never merges two different learners into one
    front: the algorithm, then the backend when not SB3 (``sac-sbx``), log ω1 (``-log``),
    and what it observes beyond the last pilot: k pilots (``-h11``), the change flag
    (``-h10f``, or ``-flag`` alone), the change phase over K periods (``c3``) and the running
    level (``l``)."""
    from ._plan import plan_label

    planned = plan_label(meta) if meta.get("algo") == algo else None
    if planned is not None:
        return planned
    label = algo
    backend = meta.get("backend") or "sb3"
    if backend != "sb3":
        label += f"-{backend}"
    if (meta.get("w1_scale") or "linear") != "linear":
        label += f"-{meta['w1_scale']}"
    scenario = meta.get("scenario") or {}
    k = int(scenario.get("obs_history", 0) or 0)
    periods = int(scenario.get("obs_change_periods", 0) or 0)
    extra = ("f" if scenario.get("obs_change_flag") else "") + (
        f"c{periods}" if periods else "") + ("l" if scenario.get("obs_level") else "")
    if k:
        label += f"-h{k}{extra}"
    elif extra:
        label += "-flag" if extra == "f" else f"-{extra}"
    return label


def _study_meta(study: optuna.Study) -> dict[str, Any]:
    meta = study_meta(study) or {}
    scenario = meta.get("scenario") or {}
    algo = str(meta.get("algo") or study.study_name)
    label = learner_label(meta, algo)
    return {
        "algo": label,
        "kind": algo_kind(meta),
        # a variant sorts right after its algorithm
        "algo_rank": _RANK.get(algo, math.nan) + (0.5 if label != algo else 0.0),
        "preset": meta.get("preset"),
        "space": meta.get("space"),
        "sweep_param": meta.get("sweep_param"),
        "fixed_w1": meta.get("fixed_w1"),
        "scenario_w1": _float(scenario.get("w1", _DEFAULTS.w1)),
        "availability_th": _float(scenario.get("availability_th", _DEFAULTS.availability_th)),
        "feasible_fraction_th": _float(
            scenario.get("feasible_fraction", _DEFAULTS.feasible_fraction)
        ),
        "burst_th": _float(scenario.get("burst_th", _DEFAULTS.burst_th)),
        "information": study_information(meta),
    }


def study_information(meta: dict[str, Any]) -> str:
    """What a study's policy observes, in words: as stored since information sets, else (an
    older study) from its stored scenario; REPORT.md's "What each saw" and ``judge``."""
    algo = str(meta.get("algo"))
    if meta.get("information"):
        return str(meta["information"])
    from linkadapt.envs import ScenarioConfig
    from linkadapt.envs._information import (
        config_information,
        describe,
        reference_information,
    )

    try:
        if algo_kind(meta) == "reference":
            return describe(reference_information(algo))
        cfg = ScenarioConfig.from_dict(meta.get("scenario") or {})
        return describe(config_information(cfg, recurrent=algo == "ppo-lstm"))
    except (ValueError, TypeError, KeyError):
        return "not recorded"


def _trial_row(study_name: str, meta: dict[str, Any], t: optuna.trial.FrozenTrial,
               url: str | None = None) -> dict:
    stored = trial_attrs(t)
    attrs = {k: _scalar(v) for k, v in stored.items()}
    if isinstance(stored.get("artifact_sha256"), dict):  # kept whole, for the check
        attrs["artifact_sha256"] = json.dumps(stored["artifact_sha256"], sort_keys=True)
    sweep = meta["sweep_param"]
    row: dict[str, Any] = {
        "study": study_name,
        "algo": meta["algo"],
        "preset": meta["preset"],
        "space": meta["space"],
        "number": t.number,
        "state": t.state.name,
    }
    # Every trial attribute (metrics), then the derived columns that take precedence.
    for key, value in attrs.items():
        row["feasible_attr" if key == "feasible" else key] = value
    w1 = attrs.get("w1", t.params.get("w1", meta["fixed_w1"]))
    if w1 is None and sweep != "w1":
        w1 = meta["scenario_w1"]
    row["w1"] = _float(w1)
    row["param"] = sweep
    row["param_value"] = _float(t.params.get(sweep, attrs.get(sweep))) if sweep else math.nan
    values = t.values if t.state == optuna.trial.TrialState.COMPLETE else None
    if values is not None and len(values) >= 2:
        row["f1"], row["energy_fraction"] = float(values[0]), float(values[1])
    else:
        row["f1"] = _float(attrs.get("f1"))
        row["energy_fraction"] = _float(attrs.get("energy_fraction"))
    row["feasible_episode_fraction"] = _float(attrs.get("feasible_episode_fraction"))
    constraint = (t.constraints or {}).get(AVAILABILITY)
    row["constraint"] = _float(constraint)
    row["feasible"] = constraint is not None and is_feasible(t.constraints)
    row["artifact_dir"] = locate_artifact_dir(stored, url, study_name, t.number)
    row["train_ms_per_step"] = _float(attrs.get("train_ms_per_step"))
    for key in ("scenario_w1", "availability_th", "feasible_fraction_th", "burst_th",
                "information", *ALGO_COLUMNS):
        row[key] = meta[key]
    for key, value in t.params.items():
        if key not in ("w1", sweep):
            row[f"hp_{key}"] = _scalar(value)
    return row


def load_trials(
    storage: str | optuna.storages.BaseStorage, studies: list[str] | None = None
) -> pd.DataFrame:
    """Load every trial of ``studies`` (default: all studies in ``storage``) as a tidy table.

    One row per trial, any state. Columns: :data:`BASE_COLUMNS` first, then every user
    attribute of the trials (metrics; a stored ``feasible`` attribute is kept as
    ``feasible_attr``), then the tuned hyperparameters as ``hp_<name>``.

    * ``f1`` / ``energy_fraction``: the trial's objective values when COMPLETE, else the user
      attributes of the same name (NaN when absent).
    * ``feasible``: from the stored constraint ``availability`` (feasible ⇔ value ≤ 0); False
      when the trial has no constraint.
    * ``w1``: the ω1 used (user attribute, else the parameter, else the study's fixed ω1,
      else — for references — the scenario's ω1).
    * ``param`` / ``param_value``: the study's sweep parameter and its value.

    Raises:
        ReportError: a requested study does not exist.
    """
    try:  # a URL is opened by open_studies itself, which then names it in its messages
        opened = open_studies(storage if isinstance(storage, str) else _storage(storage),
                              studies)
    except LinkadaptError as e:
        raise ReportError(str(e)) from None
    rows: list[dict] = []
    url = storage if isinstance(storage, str) else None  # a storage object: nothing to locate by
    for ls in opened:
        meta = _study_meta(ls.study)
        rows.extend(_trial_row(ls.name, meta, t, url) for t in ls.study.get_trials(deepcopy=False))
    df = pd.DataFrame(rows)
    for col in BASE_COLUMNS:
        if col not in df.columns:
            df[col] = pd.Series(dtype=float)
    extra = [c for c in df.columns if c not in BASE_COLUMNS and not c.startswith("hp_")]
    hps = sorted(c for c in df.columns if c.startswith("hp_"))
    for col in ALGO_COLUMNS:
        if col not in df.columns:
            df[col] = pd.Series(dtype=object)
    extra = [c for c in extra if c not in ALGO_COLUMNS]
    df = df[list(BASE_COLUMNS) + extra + hps + list(ALGO_COLUMNS)]
    df["feasible"] = df["feasible"].astype(bool)
    return df.reset_index(drop=True)


def param_importances(
    storage: str | optuna.storages.BaseStorage, studies: list[str] | None = None
) -> pd.DataFrame:
    """Hyperparameter importances (Optuna's default evaluator) of the ``--space tune`` studies.

    Over each study's feasible complete trials, for the energy fraction (the objective that
    varies along the front; f1 is nearly constant on the feasible side). Columns: study,
    param, importance. Studies with fewer than 3 such trials are left out.
    """
    import warnings


    rows = []
    for ls in open_studies(_storage(storage), studies, missing_ok=True):
        name, study = ls.name, ls.study
        if ls.meta.get("space") != "tune":
            continue
        feas = [t for t in study.get_trials(deepcopy=False,
                                            states=(optuna.trial.TrialState.COMPLETE,))
                if is_feasible(t.constraints)]
        params = sorted({p for t in feas for p in t.params if p != "w1"})
        if len(feas) < 3 or not params:
            continue
        sub = optuna.create_study(directions=["minimize"])  # in memory: just the feasible ones
        for t in feas:
            sub.add_trial(optuna.trial.create_trial(
                params={p: t.params[p] for p in params if p in t.params},
                distributions={p: t.distributions[p] for p in params if p in t.params},
                value=t.values[1]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                imp = optuna.importance.get_param_importances(sub)
            except (ValueError, RuntimeError):  # e.g. a parameter that never varied
                continue
        rows += [{"study": name, "param": p, "importance": float(v)} for p, v in imp.items()]
    return pd.DataFrame(rows, columns=["study", "param", "importance"])
