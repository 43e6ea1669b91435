"""REPORT.md's verdict: the learners ranked by their judged trial against the bars, from a
trials table, checked against a hand ranking."""

from __future__ import annotations

import pandas as pd

from linkadapt.analysis import add_intervals
from linkadapt.analysis._report_md import verdict_lines
from linkadapt.analysis._verdict import bar_energies, rank_learners


def _row(algo: str, kind: str, number: int, energy: float, feasible: bool, study: str = "",
         fef: float = 0.95) -> dict:
    return dict(study=study or f"{algo}-s", algo=algo, kind=kind, number=number, state="COMPLETE",
                energy_fraction=energy, f1=0.001, feasible=feasible,
                feasible_episode_fraction=fef if feasible else 0.5, test_episodes=200,
                test_slots_per_episode=500)


def _table(rows: list[dict]) -> pd.DataFrame:
    return add_intervals(pd.DataFrame(rows))


def test_ranking_and_bars_by_hand() -> None:
    t = _table([
        _row("sac", "sb3", 0, 0.30, True), _row("sac", "sb3", 1, 0.05, False),
        _row("td3", "sb3", 0, 0.10, True), _row("td3", "sb3", 1, 0.20, True),
        _row("ql", "ql", 0, 0.01, False),
        _row("fbl-la", "reference", 0, 0.12, True), _row("fbl-la", "reference", 1, 0.08, False),
        _row("genie", "reference", 0, 0.011, True),
    ])
    assert bar_energies(t) == {"fbl-la": 0.12, "genie": 0.011}  # infeasible trials are no bar
    ranked = rank_learners(t)
    assert [(r.algo, r.number, r.feasible) for r in ranked] == [
        ("td3", 0, True), ("sac", 0, True), ("ql", 0, False)]
    text = "\n".join(verdict_lines(t))
    assert "Best learner here: **td3**, trial 0, at energy 0.1 (best of its 2" in text
    assert "fbl-la (0.83×)" in text and "does not beat" not in text
    assert "The genie (the limit: it sees the current gain) spends 0.011" in text


def test_no_feasible_learner_is_said() -> None:
    t = _table([_row("sac", "sb3", 0, 0.05, False), _row("fbl-la", "reference", 0, 0.1, True)])
    assert "No learner has a feasible trial: none can count." in "\n".join(verdict_lines(t))


def test_studies_of_one_learner_get_an_interval() -> None:
    rows = [_row("sac", "sb3", i, e, True, study=f"sac-seed{i}")
            for i, e in enumerate([0.04, 0.05, 0.06, 0.045, 0.055])]
    (r,) = rank_learners(_table(rows))
    point, low, high, n = r.seeds_iqm
    assert n == 5 and low <= point <= high and 0.04 <= low and high <= 0.06
    assert "(5 studies)" in "\n".join(verdict_lines(_table(rows)))
