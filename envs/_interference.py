"""Bursty interference from N neighbouring subnetworks — paper eqs. (1)–(2), docs/model.md §1.

Each interferer alternates idle gaps and messages of ``ell`` slots. An idle interferer starts a
message with probability μ per slot, so an idle gap is Geometric(μ) − 1 slots long (0 when μ = 1:
messages back to back). At reset every interferer is inside a message at a uniform random phase.
Each message draws its fading |g_k|² ~ Exp(1) and holds it; an active interferer contributes
INR_k·|g_k|² (noise-normalised) to I_t.

``interferer_raw`` makes the draws of one episode; ``interferer_assemble`` turns the draws of E
episodes into activity and fading arrays at once (``interferer_power`` is the E = 1 case).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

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


class InterfererDraws(NamedTuple):
    """One episode's interferer draws (n interferers)."""

    phase: np.ndarray  # (n,) slots of the current message already elapsed at t = 0
    gaps: np.ndarray | None  # (n, k − 1) idle gaps before messages 1..k−1 (None when μ = 1)
    gains: np.ndarray  # (n, k) |g|² of each message


def _messages(n_slots: int, ell: int) -> int:
    """Upper bound on the messages that can start inside the window (+1 for the one in progress)."""
    return n_slots // ell + 2


def interferer_raw(
    rng: np.random.Generator, n_slots: int, message_slots: int, activation: float, n: int
) -> InterfererDraws:
    ell = message_slots
    if n == 0:  # no draws at all
        return InterfererDraws(np.zeros(0, np.int64), np.zeros((0, 0), np.int64), np.zeros((0, 0)))
    phase = np.floor(rng.random(n) * ell).astype(np.int64)
    if activation >= 1.0:
        # μ = 1: messages back to back; slot t lies in message (t + phase) // ell.
        k = int((n_slots - 1 + phase.max()) // ell) + 1
        return InterfererDraws(phase, None, rng.exponential(1.0, size=(n, k)))
    k = _messages(n_slots, ell)
    gaps = rng.geometric(activation, size=(n, k - 1)) - 1
    return InterfererDraws(phase, gaps, rng.exponential(1.0, size=(n, k)))


def interferer_assemble(
    raw: Sequence[InterfererDraws], n_slots: int, message_slots: int, activation: float, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """Activity δ_k(t) and fading |g_k(t)|², both (E, n, n_slots); fading is 0 when idle."""
    ell, e = message_slots, len(raw)
    if n == 0:
        return np.zeros((e, 0, n_slots), dtype=bool), np.zeros((e, 0, n_slots))
    rows = e * n
    phase = np.concatenate([r.phase for r in raw])  # (rows,)
    if activation >= 1.0:
        width = (n_slots - 1 + ell - 1) // ell + 1  # most messages any phase needs
        gains = np.zeros((rows, width))
        for i, r in enumerate(raw):
            gains[i * n : (i + 1) * n, : r.gains.shape[1]] = r.gains
        # Slot t of a row with phase p holds message (t + p) // ell: each message repeated ell
        # times, then the window [p, p + n_slots) — one block copy per distinct phase.
        rep = np.repeat(gains, ell, axis=1)
        fade = np.empty((rows, n_slots))
        for p in np.unique(phase).tolist():
            sel = phase == p
            fade[sel] = rep[sel, p : p + n_slots]
        return np.ones((e, n, n_slots), dtype=bool), fade.reshape(e, n, n_slots)
    t = np.arange(n_slots)
    k = _messages(n_slots, ell)
    gaps = np.zeros((rows, k), dtype=np.int64)
    gaps[:, 1:] = np.concatenate([r.gaps for r in raw])
    gains = np.concatenate([r.gains for r in raw])  # (rows, k)
    # Start of message j: −phase + j·ell + (sum of the idle gaps before it).
    starts = -phase[:, None] + np.arange(k) * ell + np.cumsum(gaps, axis=1)
    # Which message covers slot t: the last start ≤ t (one searchsorted over all rows, each
    # row shifted by a large offset so the flattened starts stay sorted).
    big = int(starts[:, -1].max()) + n_slots + ell + 1
    offs = (np.arange(rows) * big)[:, None]
    flat_starts = (starts + offs).ravel()
    flat_t = (t[None, :] + offs).ravel()
    j = np.searchsorted(flat_starts, flat_t, side="right") - 1
    active = flat_t - flat_starts[j] < ell
    fade = np.where(active, gains.ravel()[j], 0.0)
    return active.reshape(e, n, n_slots), fade.reshape(e, n, n_slots)


def interferer_power(
    rng: np.random.Generator, n_slots: int, message_slots: int, activation: float, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """Activity δ_k(t) and fading |g_k(t)|², both shape (n, n_slots); fading is 0 when idle."""
    raw = interferer_raw(rng, n_slots, message_slots, activation, n)
    active, fade = interferer_assemble([raw], n_slots, message_slots, activation, n)
    return active[0], fade[0]
