"""``linkadapt status``: what every study in a storage holds (library API)."""

from __future__ import annotations

from typing import Any

import numpy as np
import optuna
from optuna.trial import TrialState

from analysis import non_dominated

from ._errors import LinkadaptError
from ._runner import count_states
from ._storage import open_storage, redact, with_retries


def study_status(storage_url: str, study: str | None = None, best: int = 5) -> list[dict[str, Any]]:
    """One dict per study: algorithm, preset, trials by state, feasible count, best trade-offs."""
    storage = open_storage(storage_url)
    names = [s.study_name for s in with_retries(lambda: optuna.get_all_study_summaries(storage))]
    if study is not None:
        if study not in names:
            raise LinkadaptError(f"no study '{study}' in {redact(storage_url)}")
        names = [study]
    out = []
    for name in names:
        st = optuna.load_study(study_name=name, storage=storage)
        meta = st.user_attrs.get("linkadapt", {})
        counts = count_states(st)
        feas = [t for t in st.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
                if t.constraints and all(v <= 0 for v in t.constraints.values())]
        front: list[dict[str, Any]] = []
        if feas:
            pts = np.array([t.values for t in feas], dtype=float)
            mask = non_dominated(pts)
            chosen = sorted((t for t, m in zip(feas, mask, strict=True) if m),
                            key=lambda t: t.values[1])[:best]
            sweep = meta.get("sweep_param")
            front = [{"number": t.number, "f1": t.values[0], "energy_fraction": t.values[1],
                      "param": sweep, "value": t.params.get(sweep, t.user_attrs.get("w1"))}
                     for t in chosen]
        preset = meta.get("preset", {})
        out.append({
            "study": name, "algo": meta.get("algo"),
            "preset": preset.get("name") if isinstance(preset, dict) else preset,
            "complete": counts["complete"], "running": counts["running"],
            "failed": counts["fail"], "pruned": counts["pruned"], "waiting": counts["waiting"],
            "feasible": counts["feasible"], "best": front,
        })
    return out
