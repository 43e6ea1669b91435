"""The exogenous channel process of one episode: desired-link gain and interference (eq. 1).

It does not depend on the actions, so an episode's whole process is drawn from its own
generator at reset. Every policy evaluated on the same episode seeds then sees the same channel
realisations (common random numbers): comparisons between policies are paired and far less
noisy than with independent draws.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._config import ScenarioConfig
from ._fading import ar1_correlation, ar1_fading, block_fading
from ._interference import interferer_power, mean_inrs


class EpisodeChannel(NamedTuple):
    """Per-slot channel of one episode, slots t = 0..S (slot 0: the pilot slot before it).

    All arrays have shape (S + 1,) except ``active`` with shape (N, S + 1).
    """

    h2: np.ndarray  # |h_t|², desired-link power gain
    interference: np.ndarray  # I_t, aggregate interference normalised to the noise
    active: np.ndarray  # δ_k(t), interferer activity
    gain: np.ndarray  # g_t = |h_t|² / (1 + I_t); the SINR is ρ_t = ζ_t g_t


def draw_episode(cfg: ScenarioConfig, rng: np.random.Generator) -> EpisodeChannel:
    """Draw one episode's channel from ``rng`` (the env's ``np_random`` after reset)."""
    n = cfg.episode_slots + 1
    if cfg.fading == "block":
        h2 = block_fading(rng, n, cfg.coherence_slots)
    else:
        h2 = ar1_fading(rng, n, ar1_correlation(cfg.doppler_hz, cfg.slot_s))
    inr = mean_inrs(rng, cfg.n_interferers, cfg.inr_low_db, cfg.inr_high_db, cfg.inr_mode)
    active, fade = interferer_power(
        rng, n, cfg.message_slots, cfg.activation, cfg.n_interferers
    )
    interference = inr @ fade if cfg.n_interferers else np.zeros(n)  # eq. (1)
    return EpisodeChannel(h2, interference, active, h2 / (1.0 + interference))


def sinr(zeta: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """ρ = ζ·g (linear), with ζ the transmit SNR and g the gain-to-interference-plus-noise."""
    return zeta * gain
