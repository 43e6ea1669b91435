"""``linkadapt status``: what every study in a storage holds (library API)."""

from __future__ import annotations

from typing import Any

import numpy as np
import optuna
from optuna.trial import TrialState

from linkadapt.analysis import non_dominated
from linkadapt.envs import ScenarioConfig
from linkadapt.study.artifacts import locate_artifact_dir
from linkadapt.study.storage import (
    AVAILABILITY,
    LEGACY_CONSTRAINTS_KEY,
    availability_constraint,
    count_states,
    dropped_configurations,
    is_feasible,
    open_studies,
    shared_hashes,
    study_meta,
    trial_attrs,
)


def _studies(storage_url: str, study: str | None) -> list[optuna.Study]:
    """The linkadapt studies of an existing storage (all, or the one named)."""
    return [ls.study for ls in open_studies(storage_url, None if study is None else [study])]


def study_status(storage_url: str, study: str | None = None, best: int = 5) -> list[dict[str, Any]]:
    """One dict per study: algorithm, preset, trials by state, feasible count, best trade-offs."""
    out = []
    for st in _studies(storage_url, study):
        name = st.study_name
        meta = study_meta(st) or {}
        counts = count_states(st)
        feas = [t for t in st.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
                if is_feasible(t.constraints)]
        front: list[dict[str, Any]] = []
        if feas:
            pts = np.array([t.values for t in feas], dtype=float)
            mask = non_dominated(pts)
            chosen = sorted((t for t, m in zip(feas, mask, strict=True) if m),
                            key=lambda t: t.values[1])[:best]
            sweep = meta.get("sweep_param")
            front = [{"number": t.number, "f1": t.values[0], "energy_fraction": t.values[1],
                      "param": sweep, "value": t.params.get(sweep, trial_attrs(t).get("w1"))}
                     for t in chosen]
        preset = meta.get("preset", {})
        dropped = [{"params": d.params, "trials": list(d.trials), "text": d.describe()}
                   for d in dropped_configurations(st.get_trials(deepcopy=False))]
        out.append({
            "study": name, "algo": meta.get("algo"),
            "preset": preset.get("name") if isinstance(preset, dict) else preset,
            "complete": counts["complete"], "running": counts["running"],
            "failed": counts["fail"], "surplus": counts["surplus"], "pruned": counts["pruned"],
            "waiting": counts["waiting"],
            "feasible": counts["feasible"], "best": front, "dropped": dropped,
        })
    return out


def verify_trial(t: optuna.trial.FrozenTrial, feasible_fraction: float,
                 study: str | None = None, storage_url: str | None = None) -> list[str]:
    """What is wrong with a COMPLETE trial: its stored objectives and constraint must equal
    its own ``metrics.json``, and its folder must be in place (empty list when all is well)."""
    import json
    from pathlib import Path

    folder = locate_artifact_dir(trial_attrs(t), storage_url, study or "", t.number)
    if not folder:
        return ["no artifact_dir recorded"]
    path = Path(folder) / "metrics.json"
    try:
        m = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        return [f"{path} unreadable ({type(e).__name__})"]
    problems = []
    if t.values is None or len(t.values) != 2 or \
            not np.allclose(t.values, [m["f1"], m["energy_fraction"]], rtol=0, atol=1e-12):
        problems.append(f"objectives {t.values} != metrics.json "
                        f"({m['f1']}, {m['energy_fraction']})")
    want = availability_constraint(feasible_fraction, m["feasible_episode_fraction"])
    got = (t.constraints or {}).get(AVAILABILITY)
    if got is None or abs(got - want) > 1e-12:
        problems.append(f"constraint {got} != {want} from metrics.json")
    legacy = t.system_attrs.get(LEGACY_CONSTRAINTS_KEY)  # what optuna-dashboard reads
    if legacy is not None and (len(legacy) != 1 or abs(float(legacy[0]) - want) > 1e-12):
        problems.append(f"legacy constraint list {legacy} != [{want}] from metrics.json")
    stored_feasible = got is not None and got <= 0
    if stored_feasible != bool(m["feasible"]):
        problems.append(f"stored feasible={stored_feasible}, metrics.json says {m['feasible']}")
    return problems


def _shared_agent_problem(t: optuna.trial.FrozenTrial, stored: Any) -> str | None:
    """A conditioned trial that evaluated another agent than the one its study stores: two
    agents in one study (its hashes overwritten by a second builder)."""
    from linkadapt.study.agents import MODEL_FILES

    used = trial_attrs(t).get("shared_agent_sha256")
    want = stored.get(MODEL_FILES["sb3"]) if isinstance(stored, dict) else None
    if used is None or used == want:
        return None
    return (f"evaluated shared agent {str(used)[:12]}…, but the study stores "
            f"{str(want)[:12]}… (two agents in one study)")


def verify_study(storage_url: str, study: str | None = None) -> list[dict[str, Any]]:
    """Every inconsistency between a storage and its trials' artifacts (``status --verify``)."""
    out = []
    for st in _studies(storage_url, study):
        name = st.study_name
        scen = (study_meta(st) or {}).get("scenario", {})
        ff = float(scen.get("feasible_fraction", ScenarioConfig().feasible_fraction))
        stored = shared_hashes(st)
        for t in st.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
            problems = verify_trial(t, ff, name, storage_url)
            problems += [p for p in [_shared_agent_problem(t, stored)] if p]
            out.extend({"study": name, "number": t.number, "problem": p} for p in problems)
    return out
