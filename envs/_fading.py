"""Desired-link small-scale fading: Rayleigh block fading or Gauss–Markov AR(1) (docs/model.md §1).

Returns the power gain |h_t|² for slots t = 0..n−1 (slot 0 is the pilot slot before an episode),
unit mean. Each episode draws from the explicit generator it is given; the ``*_raw`` functions
make the draws of one episode and the ``*_assemble`` functions turn the draws of E episodes
into an (E, n) array at once (the single-episode functions are the E = 1 case).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.special import j0


def block_fading_raw(rng: np.random.Generator, n: int, coherence: int) -> tuple[int, np.ndarray]:
    """One episode's draws: the block-boundary phase and the |h|² ~ Exp(1) of each block."""
    phase = int(rng.random() * coherence)
    n_blocks = (n + phase + coherence - 1) // coherence
    return phase, rng.exponential(1.0, size=n_blocks)


def block_fading_assemble(
    raw: Sequence[tuple[int, np.ndarray]], n: int, coherence: int
) -> np.ndarray:
    """(E, n) gains: slot t of episode e holds block (t + phase_e) // coherence."""
    e = len(raw)
    width = (n + 2 * (coherence - 1)) // coherence  # most blocks any phase needs
    blocks = np.zeros((e, width))
    phase = np.empty(e, dtype=np.int64)
    for i, (p, g) in enumerate(raw):
        phase[i] = p
        blocks[i, : g.size] = g
    idx = (np.arange(n)[None, :] + phase[:, None]) // coherence + (np.arange(e) * width)[:, None]
    return blocks.ravel()[idx]


def block_fading(rng: np.random.Generator, n: int, coherence: int) -> np.ndarray:
    """|h|² ~ Exp(1) held for ``coherence`` slots, block boundaries at a random phase; (n,)."""
    return block_fading_assemble([block_fading_raw(rng, n, coherence)], n, coherence)[0]


def ar1_correlation(doppler_hz: float, slot_s: float) -> float:
    """Jakes correlation of consecutive slots, ρ = J0(2π f_d T)."""
    return float(j0(2.0 * np.pi * doppler_hz * slot_s))


def ar1_fading_raw(rng: np.random.Generator, n: int) -> np.ndarray:
    """One episode's draws: the CN(0, 1) innovations w_t, shape (n,)."""
    return (rng.standard_normal(n) + 1j * rng.standard_normal(n)) / np.sqrt(2.0)


def ar1_fading_assemble(raw: Sequence[np.ndarray], corr: float) -> np.ndarray:
    """(E, n) |h_t|² of h_t = ρ h_{t−1} + sqrt(1−ρ²) w_t with a stationary start h_0 = w_0."""
    from scipy.signal import lfilter  # imported here: scipy.signal takes ~1 s to import

    w = np.stack(raw)
    drive = np.sqrt(max(1.0 - corr * corr, 0.0)) * w
    drive[:, 0] = w[:, 0]  # h_0 ~ CN(0, 1): start in the stationary distribution
    h = lfilter([1.0], [1.0, -corr], drive, axis=1)
    return np.abs(h) ** 2


def ar1_fading(rng: np.random.Generator, n: int, corr: float) -> np.ndarray:
    """Complex Gauss–Markov h_t = ρ h_{t−1} + sqrt(1−ρ²) w_t, stationary start; returns |h_t|²."""
    return ar1_fading_assemble([ar1_fading_raw(rng, n)], corr)[0]
