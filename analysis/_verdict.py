"""Which learner is best in a report, in words: each learner's judged trial ranked by energy,
against the best feasible trial of each classical reference in the same report, with the genie
(the limit) beside it. Computed from the trials table alone; the four rules on unseen slots are
``linkadapt judge``'s (the report says so)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ._judged import judged_trial
from ._table import algo_order, learner_algos

#: The one table of what each reference is for, by role, each in the order it is shown:
#: every list of references in a verdict, a report or a doc is one of these rows.
REFERENCE_ROLES: dict[str, tuple[str, ...]] = {
    # the limit: it sees the current slot's gain, so nobody is expected to beat it
    "limit": ("genie",),
    # a learned result counts only if it beats these at their feasibility edges
    "must-beat": ("const", "fbl-la"),
    # the classical bars a learner is set against by name (memoryless, then one bit of history)
    "classical": ("fbl-la", "causal", "causal-h"),
    # every fixed bar of a verdict row, before the bar of the learner's own information
    "verdict-bars": ("const", "fbl-la", "causal", "causal-h", "causal-ctx"),
    # what `judge` and the per-scenario tables show beside a learner
    "judged": ("genie", "fbl-la", "causal", "causal-h", "const"),
    # REPORT.md's bars: references a study of the report may hold, seeing what a transmitter knows
    "report": ("fbl-la", "causal", "olla", "const"),
    # docs/results.md's out-of-sample check
    "holdout": ("genie", "fbl-la", "olla", "causal", "const"),
    # the fronts whose hypervolume a scenario table quotes beside the learners'
    "hypervolume": ("fbl-la", "causal", "genie"),
    # every row `reference_rows` computes by default (docs/results.md's references table)
    "rows": ("mr", "genie", "genie (mr in hopeless slots)", "fbl-la", "olla", "causal",
             "causal-h", "const"),
}
BARS = REFERENCE_ROLES["report"]
LIMIT = REFERENCE_ROLES["limit"][0]


@dataclass(frozen=True)
class Ranked:
    """One learner's judged trial (best of its trials) and where it stands."""

    algo: str
    number: int
    energy: float
    feasible: bool
    feasible_fraction: float
    feasible_low: float  # Wilson 95 % lower bound on the feasible-episode fraction
    trials: int  # complete trials it is the best of
    seeds_iqm: tuple[float, float, float, int] | None  # (IQM, low, high, studies) over studies


def _best_feasible(g: pd.DataFrame) -> pd.Series | None:
    f = g[g["feasible"]]
    return None if f.empty else f.sort_values(["energy_fraction", "f1"]).iloc[0]


def bar_energies(trials: pd.DataFrame) -> dict[str, float]:
    """The least energy of a feasible trial of each bar and of the genie present."""
    done = trials[trials["state"] == "COMPLETE"]
    out = {}
    for name in (*BARS, LIMIT):
        best = _best_feasible(done[done["algo"] == name])
        if best is not None:
            out[name] = float(best["energy_fraction"])
    return out


def _seeds(done: pd.DataFrame) -> tuple[float, float, float, int] | None:
    """IQM and 95 % interval of the judged energy over a learner's studies (one per seed)."""
    per = [judged_trial(g) for _, g in done.groupby("study", sort=True)]
    e = np.array([p["energy_fraction"] for p in per if p and p["feasible"]], dtype=float)
    if e.size < 2:
        return None
    from ._seedstats import seed_interval

    iv = seed_interval({"studies": e}, "iqm", rng=0, n_resamples=10_000)
    return iv.point, iv.low, iv.high, int(e.size)


def rank_learners(trials: pd.DataFrame) -> list[Ranked]:
    """Each learner's judged trial, feasible ones first, then by energy."""
    done = trials[trials["state"] == "COMPLETE"]
    learners = learner_algos(trials)
    out = []
    for algo in (a for a in algo_order(trials) if a in learners):
        g = done[done["algo"] == algo]
        pick = judged_trial(g)
        if pick is None:
            continue
        low = pick.get("feasible_frac_low", np.nan)
        out.append(Ranked(algo, int(pick["number"]), float(pick["energy_fraction"]),
                          bool(pick["feasible"]), float(pick["feasible_episode_fraction"]),
                          float(low) if low is not None else np.nan, len(g), _seeds(g)))
    return sorted(out, key=lambda r: (not r.feasible, r.energy))
