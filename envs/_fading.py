"""Desired-link small-scale fading: Rayleigh block fading or Gauss–Markov AR(1) (SPEC §1).

Returns the power gain |h_t|² for slots t = 0..n−1 (slot 0 is the pilot slot before an episode),
shape (n,), unit mean. Each call draws from the explicit generator it is given.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter
from scipy.special import j0


def block_fading(rng: np.random.Generator, n: int, coherence: int) -> np.ndarray:
    """|h|² ~ Exp(1) held for ``coherence`` slots, block boundaries at a random phase."""
    phase = int(rng.random() * coherence)
    n_blocks = (n + phase + coherence - 1) // coherence
    gains = rng.exponential(1.0, size=n_blocks)
    return gains[(np.arange(n) + phase) // coherence]


def ar1_correlation(doppler_hz: float, slot_s: float) -> float:
    """Jakes correlation of consecutive slots, ρ = J0(2π f_d T)."""
    return float(j0(2.0 * np.pi * doppler_hz * slot_s))


def ar1_fading(rng: np.random.Generator, n: int, corr: float) -> np.ndarray:
    """Complex Gauss–Markov h_t = ρ h_{t−1} + sqrt(1−ρ²) w_t, stationary start; returns |h_t|²."""
    w = (rng.standard_normal(n) + 1j * rng.standard_normal(n)) / np.sqrt(2.0)
    innov = np.sqrt(max(1.0 - corr * corr, 0.0))
    drive = innov * w
    drive[0] = w[0]  # h_0 ~ CN(0, 1): start in the stationary distribution
    h = lfilter([1.0], [1.0, -corr], drive)
    return np.abs(h) ** 2
