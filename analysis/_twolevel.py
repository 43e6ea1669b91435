"""Intervals over training seeds **and** test episodes, paired on the same episodes.

A learner's score on a test set is the mean over its training seeds of each seed's mean energy
over the test episodes. Two sources of variance move it: which seeds were trained (a new seed
is a new agent) and which episodes were drawn (a new test set is a new channel). The seeds of
one study share their test episodes, so the spread of the seeds' scores shows only the first;
the second shows in the spread over episodes. The interval adds both:

    se² = s²_seeds / n + s²_episodes / E,

with s²_seeds the variance of the seeds' scores (minus the bar's, for a difference) and
s²_episodes the variance over episodes of the seed-mean per-episode value (minus the bar's on
the same episode: paired, common random numbers). The quantile is Student's t at
min(Welch–Satterthwaite, n − 1) degrees of freedom. The method was chosen by simulation at the
planned seed count (``coverage``; tests check ≥ 0.94 at nominal 0.95 with 5 seeds and
log-normal seed spreads up to σ = 0.3, the widest committed): the 95 % percentile bootstrap of
the IQM over 5 seeds covered 89–90 %, the Welch degrees of freedom alone 0.93 at σ = 0.35,
and the cap at n − 1 ≥ 0.94 up to σ = 0.4.

A difference is a win only when its whole interval lies below 0 (lower energy is better); a
loss when wholly above; anything else is a tie.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

#: How this module's intervals are named in tables and stored metadata.
METHOD = "t-interval over seeds and episodes"


@dataclass(frozen=True)
class TwoLevelInterval:
    """A point estimate with its interval over seeds and test episodes."""

    point: float
    low: float
    high: float
    se: float
    df: float
    seeds: int
    episodes: int

    def excludes_zero(self) -> bool:
        return self.high < 0.0 or self.low > 0.0

    @property
    def verdict(self) -> str:
        """"better" (wholly below 0), "worse" (wholly above) or "tie", for a difference
        learner − bar of energies (lower is better)."""
        return "better" if self.high < 0.0 else "worse" if self.low > 0.0 else "tie"


def _interval(seed_scores: np.ndarray, per_episode: np.ndarray,
              confidence: float) -> TwoLevelInterval:
    n, e = seed_scores.size, per_episode.size
    point = float(seed_scores.mean())
    a = float(seed_scores.var(ddof=1)) / n if n > 1 else 0.0
    b = float(per_episode.var(ddof=1)) / e if e > 1 else 0.0
    se = float(np.sqrt(a + b))
    if se == 0.0:
        return TwoLevelInterval(point, point, point, 0.0, np.inf, n, e)
    den = (a * a / (n - 1) if n > 1 else 0.0) + (b * b / (e - 1) if e > 1 else 0.0)
    df = (a + b) ** 2 / den if den > 0 else np.inf
    df = min(df, n - 1.0) if n > 1 and a > 0 else df
    q = float(stats.t.ppf(0.5 + confidence / 2.0, df))
    return TwoLevelInterval(point, point - q * se, point + q * se, se, float(df), n, e)


def _check(learner: np.ndarray, bar: np.ndarray | None) -> None:
    if learner.ndim != 2 or learner.shape[0] < 1 or learner.shape[1] < 2:
        raise ValueError(f"learner scores must be (seeds, episodes) with >= 2 episodes, got "
                         f"shape {learner.shape}")
    if bar is not None and bar.shape != (learner.shape[1],):
        raise ValueError(f"the bar's per-episode scores must be ({learner.shape[1]},) to pair "
                         f"with the learner's, got {bar.shape}")


def mean_interval(learner: np.ndarray, confidence: float = 0.95) -> TwoLevelInterval:
    """The mean over seeds of each seed's mean over episodes, ``learner`` (seeds, episodes);
    its interval over seeds and episodes. One row (a deterministic reference): over episodes
    alone."""
    x = np.asarray(learner, dtype=float)
    _check(x, None)
    return _interval(x.mean(axis=1), x.mean(axis=0), confidence)


def difference_interval(learner: np.ndarray, bar: np.ndarray,
                        confidence: float = 0.95) -> TwoLevelInterval:
    """learner − bar, paired on the same episodes: ``learner`` (seeds, episodes), ``bar``
    (episodes,) of a reference on the same test episodes."""
    x = np.asarray(learner, dtype=float)
    y = np.asarray(bar, dtype=float)
    _check(x, y)
    return _interval(x.mean(axis=1) - y.mean(), x.mean(axis=0) - y, confidence)


def learners_difference(a: np.ndarray, b: np.ndarray,
                        confidence: float = 0.95) -> TwoLevelInterval:
    """a − b for two learners, each (seeds, episodes) on the same test episodes: the seeds of
    each add their own variance, the episodes are paired. Degrees of freedom are capped at
    the smaller seed count less one, as in the one-learner interval."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    _check(x, None)
    _check(y, x[0])  # both (seeds, episodes), on the same episodes
    sa, sb = x.mean(axis=1), y.mean(axis=1)
    ep = x.mean(axis=0) - y.mean(axis=0)
    va = float(sa.var(ddof=1)) / sa.size if sa.size > 1 else 0.0
    vb = float(sb.var(ddof=1)) / sb.size if sb.size > 1 else 0.0
    ve = float(ep.var(ddof=1)) / ep.size
    point = float(sa.mean() - sb.mean())
    se = float(np.sqrt(va + vb + ve))
    if se == 0.0:
        return TwoLevelInterval(point, point, point, 0.0, np.inf, sa.size + sb.size, ep.size)
    den = sum(v * v / (n - 1) for v, n in ((va, sa.size), (vb, sb.size), (ve, ep.size))
              if n > 1)
    df = (va + vb + ve) ** 2 / den if den > 0 else np.inf
    n_min = min(sa.size, sb.size)
    df = min(df, n_min - 1.0) if n_min > 1 and va + vb > 0 else df
    q = float(stats.t.ppf(0.5 + confidence / 2.0, df))
    return TwoLevelInterval(point, point - q * se, point + q * se, se, float(df),
                            sa.size + sb.size, ep.size)


def paired_improvement(a: np.ndarray, b: np.ndarray) -> float:
    """P(a spends less than b on an episode): over every pair of a seed of each, the share
    of the shared test episodes where a's energy is lower (ties count half)."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    less = (x[:, None, :] < y[None, :, :]).mean()
    tie = (x[:, None, :] == y[None, :, :]).mean()
    return float(less + 0.5 * tie)


def coverage(n_seeds: int, n_episodes: int, seed_sigma: float, episode_sigma: float,
             effect: float = 0.0, reps: int = 2000, confidence: float = 0.95,
             rng: int = 0) -> float:
    """Share of ``reps`` simulated studies whose paired difference interval covers the true
    difference (Monte Carlo, for choosing the method at a seed count).

    A seed's agent spends μ_s = exp(N(0, seed_sigma²)) (right-skewed, like the committed seed
    edges, whose worst seed can cost twice the best); episode e has a difficulty
    w_e = exp(N(0, episode_sigma²)) shared by learner and bar (their energies move together,
    as on one channel), and each policy its own noise on top. The bar spends
    exp(effect)·E[μ_s] on average; the true difference is E[μ_s]·(1 − exp(effect)).
    """
    g = np.random.default_rng(rng)
    m_seed = np.exp(seed_sigma**2 / 2.0)  # E[μ_s]
    m_ep = np.exp(episode_sigma**2 / 2.0)
    truth = (m_seed - np.exp(effect) * m_seed) * m_ep
    hits = 0
    for _ in range(reps):
        mu = np.exp(g.normal(0.0, seed_sigma, n_seeds))
        w = np.exp(g.normal(0.0, episode_sigma, n_episodes))
        noise = np.exp(g.normal(0.0, 0.2, (n_seeds + 1, n_episodes)) - 0.02)
        learner = mu[:, None] * w[None, :] * noise[:-1]
        bar = np.exp(effect) * m_seed * w * noise[-1]
        iv = difference_interval(learner, bar, confidence)
        hits += iv.low <= truth <= iv.high
    return hits / reps
