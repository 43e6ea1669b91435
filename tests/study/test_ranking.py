"""The ranking table: order by mean, ties share a rank, the paper's figure beside each."""

from __future__ import annotations

import numpy as np
import pytest
from test_rejudge import _judged

from linkadapt.study.evidence._ranking import ranking, ranking_lines
from linkadapt.study.evidence._verdicts_info import scenario_verdicts


def test_learners_rank_by_mean_and_a_tie_shares_its_rank() -> None:
    g = np.random.default_rng(0)
    w = np.exp(g.normal(0, 0.5, 400))
    pilot = [["pilots", 1]]
    files = [_judged("causal", "reference", 1.0 * w, pilot, 0.030)]
    spread = {"a": (0.50, 0.01), "b": (0.501, 0.01), "c": (0.90, 0.01)}  # a ~ b << c
    for label, (level, sd) in spread.items():
        files += [_judged(label, "learner", level * w * (1 + sd * (s - 2)), pilot + [["run"]],
                          0.0, seed=s) for s in range(5)]
    files += [_judged("d", "learner", 0.7 * w, pilot, 0.0, seed=0)]  # one seed: unranked
    planned = {("block", x): 5 for x in "abcd"}
    r = scenario_verdicts(files, planned, "block")
    learners = {"c": "ppo", "a": "sac", "b": "td3", "d": "a2c", "q": "ql"}
    rows = ranking(r, learners, {"sac": 0.18, "ql": 0.45}, {"q": "per trial"},
                   {x: 5 for x in learners})
    by = {row.learner: row for row in rows}
    assert [row.learner for row in rows[:3]] == ["a", "b", "c"]
    assert by["a"].rank == by["b"].rank == 1 and by["a"].tie_with_next  # a tie shares rank 1
    assert by["c"].rank == 3 and not by["b"].tie_with_next
    assert by["c"].p_better_next is None and 0.4 < by["a"].p_better_next <= 0.6
    assert by["b"].p_better_next > 0.9  # b spends less than c on nearly every episode
    assert by["a"].x_causal == pytest.approx(by["a"].score.point / w.mean())
    assert by["d"].rank is None and "fewer than 2 seeds" in by["d"].note
    assert by["q"].rank is None and by["q"].note == "per trial" and by["q"].paper_share == 0.45
    text = "\n".join(ranking_lines(rows))
    assert "| 1 | a | 5 of 5 |" in text and "| 1 | b |" in text and "18 % (sac)" in text
