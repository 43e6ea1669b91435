"""Intervals over seeds and test episodes (analysis/_twolevel.py): the formula by hand, the
pairing, the verdicts, and the coverage the method was chosen by."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from linkadapt.analysis._twolevel import coverage, difference_interval, mean_interval


def test_mean_interval_by_hand():
    x = np.array([[1.0, 2.0, 3.0, 6.0], [2.0, 2.0, 5.0, 7.0], [0.0, 4.0, 4.0, 4.0]])
    iv = mean_interval(x)
    seeds, eps = x.mean(axis=1), x.mean(axis=0)
    a, b = seeds.var(ddof=1) / 3, eps.var(ddof=1) / 4
    se = np.sqrt(a + b)
    welch = (a + b) ** 2 / (a * a / 2 + b * b / 3)
    q = stats.t.ppf(0.975, min(welch, 2.0))
    assert iv.point == pytest.approx(x.mean())
    assert iv.se == pytest.approx(se)
    assert (iv.low, iv.high) == pytest.approx((x.mean() - q * se, x.mean() + q * se))
    assert iv.df == pytest.approx(min(welch, 2.0)) and (iv.seeds, iv.episodes) == (3, 4)


def test_a_deterministic_bar_has_an_interval_over_episodes_alone():
    e = np.array([1.0, 3.0, 2.0, 2.0, 7.0])
    iv = mean_interval(e[None, :])
    se = e.std(ddof=1) / np.sqrt(5)
    q = stats.t.ppf(0.975, 4)
    assert (iv.low, iv.high) == pytest.approx((e.mean() - q * se, e.mean() + q * se))


def test_pairing_removes_the_shared_episode_difficulty():
    g = np.random.default_rng(1)
    w = np.exp(g.normal(0, 1.0, 500))  # episode difficulty, shared
    learner = np.stack([0.9 * w * np.exp(g.normal(0, 0.01, 500)) for _ in range(5)])
    bar = w
    d = difference_interval(learner, bar)
    assert d.verdict == "better" and d.high < 0
    # unpaired, the difficulty swamps the 10 % gain
    lo = mean_interval(learner)
    hi = mean_interval(bar[None, :])
    assert lo.high > hi.low
    assert difference_interval(learner, 0.9 * bar).verdict == "tie"
    assert difference_interval(learner, 0.5 * bar).verdict == "worse"


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="must be \\(seeds, episodes\\)"):
        mean_interval(np.ones(5))
    with pytest.raises(ValueError, match="to pair"):
        difference_interval(np.ones((3, 5)), np.ones(4))


@pytest.mark.parametrize("effect", [0.0, -0.2])
def test_coverage_at_five_seeds_reaches_094(effect):
    """The method's check (docs/scenarios.md): at 5 seeds, with seed spreads as wide as the
    widest committed learner's (log-σ 0.29; 0.3 here) and skewed episode energies, the 95 %
    interval of the paired difference covers the truth at least 94 % of the time."""
    assert coverage(5, 1000, 0.3, 0.5, effect=effect, reps=1500, rng=7) >= 0.94


def test_coverage_would_catch_an_interval_that_ignores_the_seeds(monkeypatch):
    """The check can fail: with the seeds' variance dropped, coverage collapses."""
    import linkadapt.analysis._twolevel as tl

    real = tl._interval

    def episodes_only(seed_scores, per_episode, confidence):
        return real(np.full_like(seed_scores, seed_scores.mean()), per_episode, confidence)

    monkeypatch.setattr(tl, "_interval", episodes_only)
    assert coverage(5, 1000, 0.3, 0.5, reps=300, rng=7) < 0.8


def test_two_learners_difference_and_improvement_against_brute_force() -> None:
    from linkadapt.analysis._twolevel import learners_difference, paired_improvement

    g = np.random.default_rng(3)
    a = np.exp(g.normal(0, 0.3, (5, 1))) * np.exp(g.normal(0, 0.5, 200))[None, :]
    b = 1.2 * np.exp(g.normal(0, 0.3, (4, 1))) * np.exp(g.normal(0, 0.5, 200))[None, :]
    d = learners_difference(a, b)
    sa, sb = a.mean(axis=1), b.mean(axis=1)
    ep = a.mean(axis=0) - b.mean(axis=0)
    se = np.sqrt(sa.var(ddof=1) / 5 + sb.var(ddof=1) / 4 + ep.var(ddof=1) / 200)
    assert d.point == pytest.approx(sa.mean() - sb.mean()) and d.se == pytest.approx(se)
    assert d.df <= 3.0 and d.low < d.point < d.high  # capped at the smaller count less one
    wins = sum((a[i] < b[j]).mean() + 0.5 * (a[i] == b[j]).mean()
               for i in range(5) for j in range(4)) / 20
    assert paired_improvement(a, b) == pytest.approx(wins)
    assert paired_improvement(a, a) == pytest.approx(0.5)
    assert learners_difference(a, a).point == 0.0
