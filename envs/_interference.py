"""Bursty interference from N neighbouring subnetworks — paper eqs. (1)–(2), SPEC §1.

Each interferer alternates idle gaps and messages of ``ell`` slots. An idle interferer starts a
message with probability μ per slot, so an idle gap is Geometric(μ) − 1 slots long (0 when μ = 1:
messages back to back). At reset every interferer is inside a message at a uniform random phase.
Each message draws its fading |g_k|² ~ Exp(1) and holds it; an active interferer contributes
INR_k·|g_k|² (noise-normalised) to I_t.
"""

from __future__ import annotations

import numpy as np


def mean_inrs(rng: np.random.Generator, n: int, low_db: float, high_db: float, mode: str):
    """Mean received INR of each active interferer (linear), shape (n,).

    ``aggregate``: one U[low, high] dB draw per episode split equally over the n interferers;
    ``per_interferer``: one draw each.
    """
    if mode == "aggregate":
        return np.full(n, 10.0 ** (rng.uniform(low_db, high_db) / 10.0) / max(n, 1))
    if mode == "per_interferer":
        return 10.0 ** (rng.uniform(low_db, high_db, size=n) / 10.0)
    raise ValueError(f"unknown inr_mode '{mode}'")


def interferer_power(
    rng: np.random.Generator, n_slots: int, message_slots: int, activation: float, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """Activity δ_k(t) and fading |g_k(t)|², both shape (n, n_slots); fading is 0 when idle."""
    ell = message_slots
    if n == 0:
        return np.zeros((0, n_slots), dtype=bool), np.zeros((0, n_slots))
    phase = np.floor(rng.random(n) * ell).astype(np.int64)  # slots already elapsed at t = 0
    t = np.arange(n_slots)
    if activation >= 1.0:
        # μ = 1: messages back to back; slot t lies in message (t + phase) // ell.
        idx = (t[None, :] + phase[:, None]) // ell
        gains = rng.exponential(1.0, size=(n, int(idx[:, -1].max()) + 1))
        return np.ones((n, n_slots), dtype=bool), np.take_along_axis(gains, idx, axis=1)
    # Upper bound on messages that can start inside the window (+1 for the one in progress).
    k = n_slots // ell + 2
    gaps = np.zeros((n, k), dtype=np.int64)
    gaps[:, 1:] = rng.geometric(activation, size=(n, k - 1)) - 1
    # Start of message j: −phase + j·ell + (sum of the idle gaps before it).
    starts = -phase[:, None] + np.arange(k) * ell + np.cumsum(gaps, axis=1)
    gains = rng.exponential(1.0, size=(n, k))
    # Which message covers slot t: the last start ≤ t (one searchsorted over all rows, each
    # row shifted by a large offset so the flattened starts stay sorted).
    big = int(starts[:, -1].max()) + n_slots + ell + 1
    offs = (np.arange(n) * big)[:, None]
    flat_starts = (starts + offs).ravel()
    flat_t = (t[None, :] + offs).ravel()
    j = np.searchsorted(flat_starts, flat_t, side="right") - 1
    active = (flat_t - flat_starts[j] < ell).reshape(n, n_slots)
    fade = np.where(active, gains.ravel()[j].reshape(n, n_slots), 0.0)
    return active, fade
