"""The exogenous channel process of one episode: desired-link gain and interference (eq. 1).

It does not depend on the actions, so an episode's whole process is drawn from its own
generator at reset. Every policy evaluated on the same episode seeds then sees the same channel
realisations (common random numbers): comparisons between policies are paired and far less
noisy than with independent draws.

:func:`draw_episodes` draws E episodes, each from its own generator in the same order of draws
as :func:`draw_episode`, and assembles them as (E, ·) arrays at once; :func:`draw_episode` is
its E = 1 case, so the environment and the batched simulator see the same channel.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ._config import ScenarioConfig
from ._fading import (
    ar1_correlation,
    ar1_fading_assemble,
    ar1_fading_raw,
    block_fading_assemble,
    block_fading_raw,
)
from ._interference import interferer_assemble, interferer_raw, mean_inrs


class EpisodeChannel(NamedTuple):
    """Per-slot channel of one episode, slots t = 0..S (slot 0: the pilot slot before it).

    All arrays have shape (S + 1,) except ``active`` with shape (N, S + 1). From
    :func:`draw_episodes` every array carries a leading episode axis E.
    """

    h2: np.ndarray  # |h_t|², desired-link power gain
    interference: np.ndarray  # I_t, aggregate interference normalised to the noise
    active: np.ndarray  # δ_k(t), interferer activity
    gain: np.ndarray  # g_t = |h_t|² / (1 + I_t); the SINR is ρ_t = ζ_t g_t


def draw_episodes(cfg: ScenarioConfig, rngs: Sequence[np.random.Generator]) -> EpisodeChannel:
    """One episode from each generator in ``rngs``: arrays (E, S + 1), ``active`` (E, N, S + 1)."""
    n, nk = cfg.episode_slots + 1, cfg.n_interferers
    block = cfg.fading == "block"
    fading_raw, inr, interf_raw = [], np.empty((len(rngs), nk)), []
    for i, rng in enumerate(rngs):  # per episode, in a fixed order of draws
        if block:
            fading_raw.append(block_fading_raw(rng, n, cfg.coherence_slots))
        else:
            fading_raw.append(ar1_fading_raw(rng, n))
        inr[i] = mean_inrs(rng, nk, cfg.inr_low_db, cfg.inr_high_db, cfg.inr_mode)
        interf_raw.append(interferer_raw(rng, n, cfg.message_slots, cfg.activation, nk))
    if block:
        h2 = block_fading_assemble(fading_raw, n, cfg.coherence_slots)
    else:
        h2 = ar1_fading_assemble(fading_raw, ar1_correlation(cfg.doppler_hz, cfg.slot_s))
    active, fade = interferer_assemble(interf_raw, n, cfg.message_slots, cfg.activation, nk)
    # eq. (1): I_t = Σ_k INR_k·|g_k(t)|²·δ_k(t), summed in a fixed order (no BLAS), so one
    # episode's numbers do not depend on how many are drawn alongside it.
    interference = np.zeros(h2.shape)
    for j in range(nk):
        interference += inr[:, j, None] * fade[:, j, :]
    return EpisodeChannel(h2, interference, active, h2 / (1.0 + interference))


def draw_episode(cfg: ScenarioConfig, rng: np.random.Generator) -> EpisodeChannel:
    """Draw one episode's channel from ``rng`` (the env's ``np_random`` after reset)."""
    return EpisodeChannel(*(x[0] for x in draw_episodes(cfg, [rng])))
