"""Metrics of one test run, E episodes × S slots (docs/model.md §2): pure functions of slot arrays.

Inputs are arrays of shape (E, S): ``outage`` (bool), ``run`` (C_t, int), ``energy`` (ζ·m),
``reward``. Runs never continue across episodes.
"""

from __future__ import annotations

import numpy as np


def availability(outage: np.ndarray) -> np.ndarray:
    """Per-episode availability Pr{ε_t ≤ ε_th}, shape (E,)."""
    return 1.0 - np.mean(outage, axis=-1)


def feasible_episode_fraction(avail: np.ndarray, availability_th: float) -> float:
    """Share of episodes whose availability meets A_th (feasible when ≥ 0.9, Alg. 1 l.20)."""
    return float(np.mean(avail >= availability_th)) if avail.size else 0.0


def f1(run: np.ndarray, burst_th: int) -> float:
    """F1 = Pr{C > L_th} (eq. 4): share of all test slots whose run length exceeds L_th."""
    return float(np.mean(run > burst_th)) if run.size else 0.0


def energy_fraction(energy: np.ndarray, e_max: float) -> float:
    """mean(ζ·m)/(ζ_max·M_max): the share of MR's resources spent."""
    return float(np.mean(energy) / e_max) if energy.size else 0.0


def run_lengths_from_outage(outage: np.ndarray) -> np.ndarray:
    """C_t from an outage sequence (E, S): C_t = (C_{t−1} + 1)·1{outage_t}, C_0 = 0."""
    out = np.atleast_2d(outage).astype(bool)
    run = np.zeros(out.shape, dtype=np.int64)
    acc = np.zeros(out.shape[0], dtype=np.int64)
    for t in range(out.shape[1]):
        acc = np.where(out[:, t], acc + 1, 0)
        run[:, t] = acc
    return run


def burst_lengths(run: np.ndarray) -> np.ndarray:
    """Lengths of all maximal outage runs, 1-D, from run lengths C_t of shape (E, S)."""
    r = np.atleast_2d(run)
    nxt = np.zeros_like(r)
    nxt[:, :-1] = r[:, 1:]
    ends = (r > 0) & (nxt == 0)  # a run ends where the next slot does not continue it
    return r[ends]


def burst_histogram(run: np.ndarray) -> np.ndarray:
    """counts[L] = number of maximal outage runs of length L (index 0 is always 0)."""
    lengths = burst_lengths(run)
    return np.bincount(lengths, minlength=1).astype(np.int64)


def max_consecutive_outages(run: np.ndarray) -> int:
    return int(run.max()) if run.size else 0


def unavailability_p90(avail: np.ndarray) -> float:
    """90th percentile of per-episode unavailability 1 − availability."""
    return float(np.percentile(1.0 - avail, 90)) if avail.size else 0.0


def mean_reward(reward: np.ndarray) -> np.ndarray:
    """Mean reward of each episode, shape (E,)."""
    return np.mean(reward, axis=-1)
