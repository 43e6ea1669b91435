"""Confidence intervals on a trial's test metrics.

* :func:`wilson_interval`: two-sided Wilson score interval for a binomial proportion; used on
  the feasible-episode fraction with n = ``test_episodes``.
* :func:`f1_upper_bound`: one-sided exact Clopper–Pearson upper bound on f1 with n = test slots
  (E·S). With zero counted slots it is ``1 − α^(1/n)`` (≈ 3/n at α = 0.05, the rule of three).

Caveat: outage runs make slots correlated, so the slot-level binomial bound is optimistic; it
is a floor on the uncertainty, not a guarantee.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

DEFAULT_ALPHA = 0.05


def wilson_interval(
    successes: np.ndarray | float, n: np.ndarray | float, alpha: float = DEFAULT_ALPHA
) -> tuple[np.ndarray, np.ndarray]:
    """Two-sided ``1 − alpha`` Wilson score interval for ``successes`` out of ``n``.

    Vectorised; rows with ``n <= 0`` or NaN give NaN bounds.
    """
    k = np.asarray(successes, dtype=float)
    m = np.asarray(n, dtype=float)
    from scipy import special  # scipy loads lazily: ~1 s of every CLI start otherwise

    z = float(special.ndtri(1.0 - alpha / 2.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        p = k / m
        z2n = z * z / m
        center = (p + z2n / 2.0) / (1.0 + z2n)
        half = z / (1.0 + z2n) * np.sqrt(p * (1.0 - p) / m + z * z / (4.0 * m * m))
        low = np.where(k <= 0, 0.0, np.clip(center - half, 0.0, 1.0))
        high = np.where(k >= m, 1.0, np.clip(center + half, 0.0, 1.0))
    bad = ~(m > 0)
    low = np.where(bad, np.nan, low)
    high = np.where(bad, np.nan, high)
    return low, high


def f1_upper_bound(
    count: np.ndarray | float, n: np.ndarray | float, alpha: float = DEFAULT_ALPHA
) -> np.ndarray:
    """One-sided ``1 − alpha`` Clopper–Pearson upper bound on a proportion ``count / n``.

    For ``count == 0`` this equals ``1 − alpha ** (1 / n)``; for ``count == n`` it is 1.
    Rows with ``n <= 0`` or NaN give NaN.
    """
    from scipy import stats

    k = np.asarray(count, dtype=float)
    m = np.asarray(n, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        zero = 1.0 - np.power(alpha, 1.0 / m)
        general = stats.beta.ppf(1.0 - alpha, k + 1.0, m - k)
    out = np.where(k <= 0, zero, np.where(k >= m, 1.0, general))
    return np.where(~(m > 0) | np.isnan(k), np.nan, out)


def add_intervals(df: pd.DataFrame, alpha: float = DEFAULT_ALPHA) -> pd.DataFrame:
    """Return a copy of a trials table with ``f1_ucb``, ``feasible_frac_low/high`` added.

    Uses ``test_episodes`` E, ``test_slots_per_episode`` S, ``f1_slots`` and
    ``feasible_episode_fraction``. When ``f1_slots`` is absent it is recovered as
    ``round(f1 · E · S)``. Missing inputs give NaN.
    """
    out = df.copy()

    def col(name: str) -> np.ndarray:
        if name in out.columns:
            return pd.to_numeric(out[name], errors="coerce").to_numpy(dtype=float)
        return np.full(len(out), np.nan)

    episodes = col("test_episodes")
    slots = episodes * col("test_slots_per_episode")
    counted = col("f1_slots")
    counted = np.where(np.isnan(counted), np.round(col("f1") * slots), counted)
    successes = np.round(col("feasible_episode_fraction") * episodes)
    out["f1_ucb"] = f1_upper_bound(counted, slots, alpha)
    low, high = wilson_interval(successes, episodes, alpha)
    out["feasible_frac_low"] = low
    out["feasible_frac_high"] = high
    return out
