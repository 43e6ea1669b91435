"""``--pruner median``: stop a hopeless per-trial SB3 trial at one of its validation runs.

Optuna's pruners read ``trial.report``, which Optuna refuses for multi-objective studies
("Trial.report is not supported for multi-objective optimization"), and the median of a
scalar reward is no fair test here anyway: the reward weighs outages by the trial's own ω1,
so a reliable (high-ω1) trial would look worse than a cheap one at every step. linkadapt keeps
each trial's validation runs (``--eval-freq``, on validation episodes, never test ones) as the
trial attribute ``validation`` and applies the median rule in the study's own order:

    a trial is pruned at a validation step s when more than half of the completed trials
    that were validated at s dominate its validation point at s,

where "dominate" is Optuna's constrained domination (the study's ``best_trials`` order): a
validation-feasible point dominates an infeasible one; two feasible points compare as Pareto
points of (f1, energy); two infeasible ones by their violation. With one objective this is
exactly the median rule of ``optuna.pruners.MedianPruner``. As there, nothing is pruned before
``startup`` completed trials were validated at that step (Optuna's ``n_startup_trials``,
default 5), nor in the first third of a trial's training (rl-zoo's ``n_warmup_steps``).

A pruned trial is PRUNED: it has no objective values and no constraint, so it is never
feasible, never on a front and never counted toward ``--trials`` (the study runs others in its
place); status, REPORT.md and summary.csv count it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import optuna
from optuna.trial import TrialState

from linkadapt.study.storage import trial_attrs

#: ``--pruner``: none, or the median rule above.
PRUNERS = ("none", "median")
#: The trial attribute holding a trial's validation runs: [[timesteps, f1, energy, ffrac], ...].
VALIDATION_ATTR = "validation"
PRUNED_AT_ATTR = "pruned_at_step"


def dominates(a: Sequence[float], b: Sequence[float], feasible_fraction: float) -> bool:
    """Constrained domination of validation points (f1, energy, feasible-episode fraction).

    Feasible (fraction ≥ ``feasible_fraction``) beats infeasible; among feasible points, Pareto
    domination in (f1, energy), both minimised; among infeasible ones, the smaller violation.
    """
    fa, fb = a[2] >= feasible_fraction, b[2] >= feasible_fraction
    if fa != fb:
        return fa
    if not fa:
        return a[2] > b[2]
    return a[0] <= b[0] and a[1] <= b[1] and (a[0] < b[0] or a[1] < b[1])


def median_prune(point: Sequence[float], others: Sequence[Sequence[float]],
                 feasible_fraction: float, startup: int) -> bool:
    """Whether ``point`` is dominated by more than half of ``others`` (at least ``startup``
    of them: else never)."""
    if len(others) < max(startup, 1):
        return False
    beaten = sum(dominates(o, point, feasible_fraction) for o in others)
    return 2 * beaten > len(others)


def runs_at(trials: Sequence[Any], step: int) -> list[list[float]]:
    """(f1, energy, ffrac) of each trial's validation run at exactly ``step``, where it has
    one (trials validated at other steps, by another --eval-freq, are left out)."""
    out = []
    for t in trials:
        for row in trial_attrs(t).get(VALIDATION_ATTR) or ():
            if int(row[0]) == step:
                out.append([float(x) for x in row[1:4]])
                break
    return out


class MedianPruner:
    """The rule of this module, bound to a study; called by the validation callback with the
    step and the validation point, it reads the study's completed trials then."""

    def __init__(self, study: optuna.Study, feasible_fraction: float, total_steps: int,
                 startup: int = 5) -> None:
        self.study, self.feasible_fraction = study, float(feasible_fraction)
        self.warmup = total_steps // 3
        self.startup = int(startup)

    def __call__(self, step: int, point: Sequence[float]) -> bool:
        if step <= self.warmup:
            return False
        done = self.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        return median_prune(point, runs_at(done, step), self.feasible_fraction, self.startup)
