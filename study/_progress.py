"""The study's progress bar (tqdm): complete/target, feasible so far, failures, ETA."""

from __future__ import annotations

from typing import Any

import optuna

from ._config import StudyConfig
from ._reaper import count_states


class _Progress:
    """tqdm bar: complete/target, feasible so far, failures, ETA."""

    def __init__(self, cfg: StudyConfig, study: optuna.Study) -> None:
        from tqdm import tqdm

        self.study, self.target = study, cfg.target
        c = count_states(study)
        self.bar = tqdm(total=self.target, initial=min(c["complete"], self.target),
                        desc=cfg.study_name, unit="trial", dynamic_ncols=True)
        self._show(c)

    def _show(self, c: dict[str, int]) -> None:
        self.bar.set_postfix(feasible=c["feasible"], running=c["running"], failed=c["fail"])

    def update(self, *_: Any) -> None:
        c = count_states(self.study)
        n = min(c["complete"], self.target)
        if n > self.bar.n:
            self.bar.update(n - self.bar.n)
        self._show(c)

    def close(self) -> None:
        self.bar.close()
