"""One slot of the link: action mapping, outage, run length, energy, reward and observation.

These kernels are the only implementation of the slot dynamics. ``InXLinkEnv`` calls them on
arrays of shape (1,), the batched simulator on arrays of shape (E,), so both are identical slot
for slot. Shapes: ``action`` (B, 2) in [−1, 1]; every per-link quantity (B,).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._config import ScenarioConfig
from ._fbl import outage_probability, required_sinr_table


class LinkConstants(NamedTuple):
    """Constants derived once from a :class:`ScenarioConfig` (kept off the per-step path)."""

    cfg: ScenarioConfig
    zeta_min: float
    zeta_max: float
    e_min: float
    e_max: float
    ee_low: float  # b / E_max
    ee_high: float  # b / E_min
    rho_req: np.ndarray  # least SINR meeting ε_th for m = m_min..M_max (decreasing)


def link_constants(cfg: ScenarioConfig) -> LinkConstants:
    b = cfg.packet_bits
    return LinkConstants(
        cfg,
        cfg.zeta_min,
        cfg.zeta_max,
        cfg.e_min,
        cfg.e_max,
        b / cfg.e_max,
        b / cfg.e_min,
        required_sinr_table(cfg.eps_th, cfg.m_min, cfg.m_max, b, cfg.fbl),
    )


def action_to_physical(k: LinkConstants, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map a (B, 2) action in [−1, 1]² to transmit SNR ζ (linear) and integer blocklength m."""
    a = np.clip(action, -1.0, 1.0)
    u = 0.5 * (a[:, 0] + 1.0)
    c = k.cfg
    if c.power_scale == "linear":
        zeta = k.zeta_min + u * (k.zeta_max - k.zeta_min)
    else:
        zeta = 10.0 ** ((c.zeta_min_db + u * (c.zeta_max_db - c.zeta_min_db)) / 10.0)
    m = np.rint(c.m_min + 0.5 * (a[:, 1] + 1.0) * (c.m_max - c.m_min))
    return zeta, m


def physical_to_action(k: LinkConstants, zeta: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Inverse of :func:`action_to_physical`, shape (B, 2); ζ is clipped to [ζ_min, ζ_max]."""
    c = k.cfg
    zeta = np.clip(zeta, k.zeta_min, k.zeta_max)
    if c.power_scale == "linear":
        a0 = 2.0 * (zeta - k.zeta_min) / (k.zeta_max - k.zeta_min) - 1.0
    else:
        a0 = 2.0 * (10.0 * np.log10(zeta) - c.zeta_min_db) / (c.zeta_max_db - c.zeta_min_db) - 1
    span = max(c.m_max - c.m_min, 1)
    a1 = 2.0 * (np.asarray(m, dtype=float) - c.m_min) / span - 1.0
    return np.clip(np.stack([a0, a1], axis=-1), -1.0, 1.0)


def energy_reward(k: LinkConstants, energy: np.ndarray) -> np.ndarray:
    """Normalised energy term of eq. (11), in [0, 1] (1 at E_min)."""
    mode = k.cfg.energy_reward
    if mode == "paper":  # min-max normalised EE = b/E over [b/E_max, b/E_min]
        return (k.cfg.packet_bits / energy - k.ee_low) / (k.ee_high - k.ee_low)
    if mode == "linear":
        return 1.0 - (energy - k.e_min) / (k.e_max - k.e_min)
    return 1.0 - np.log(energy / k.e_min) / np.log(k.e_max / k.e_min)


class SlotResult(NamedTuple):
    zeta: np.ndarray
    m: np.ndarray
    sinr: np.ndarray
    eps: np.ndarray
    outage: np.ndarray
    run: np.ndarray  # C_t, length of the outage run ending at t (0 on success)
    energy: np.ndarray  # E_t = ζ_t·m_t (eq. 5)
    reward: np.ndarray  # r_t (eq. 11)


def link_step(
    k: LinkConstants, action: np.ndarray, gain: np.ndarray, run: np.ndarray, w1: float
) -> SlotResult:
    """Apply ``action`` in a slot with channel ``gain`` g_t, after outage run ``run``."""
    c = k.cfg
    zeta, m = action_to_physical(k, action)
    rho = zeta * gain
    eps = outage_probability(rho, m, c.packet_bits, c.fbl)
    outage = eps > c.eps_th
    new_run = np.where(outage, run + 1, 0)
    energy = zeta * m
    reward = -w1 * (new_run > c.burst_th) + (1.0 - w1) * energy_reward(k, energy)
    return SlotResult(zeta, m, rho, eps, outage, new_run, energy, reward)


def observe(
    k: LinkConstants,
    sinr: np.ndarray,
    gain: np.ndarray,
    prev_action: np.ndarray,
    run: np.ndarray,
) -> np.ndarray:
    """Observation (B, obs_dim) float32: last slot's SINR (or g) in dB, clipped, scaled to [−1, 1].

    Optional extras (SPEC §1): the previous action (2 columns) and the run length scaled by
    ``run_length_cap``.
    """
    c = k.cfg
    sig = sinr if c.obs_signal == "sinr" else gain
    with np.errstate(divide="ignore"):
        db = 10.0 * np.log10(np.maximum(sig, 1e-300))
    x = 2.0 * (np.clip(db, c.obs_low_db, c.obs_high_db) - c.obs_low_db) / (
        c.obs_high_db - c.obs_low_db
    ) - 1.0
    cols = [x[:, None]]
    if c.obs_prev_action:
        cols.append(np.clip(prev_action, -1.0, 1.0))
    if c.obs_run_length:
        r = np.minimum(run, c.run_length_cap) / c.run_length_cap
        cols.append((2.0 * r - 1.0)[:, None])
    obs = cols[0] if len(cols) == 1 else np.concatenate(cols, axis=1)
    return obs.astype(np.float32)


def decode_signal(k: LinkConstants, obs: np.ndarray) -> np.ndarray:
    """Invert :func:`observe`'s first column to the observed SINR or gain (linear), shape (B,)."""
    c = k.cfg
    db = c.obs_low_db + 0.5 * (obs[:, 0].astype(float) + 1.0) * (c.obs_high_db - c.obs_low_db)
    return 10.0 ** (db / 10.0)


PILOT_ACTION = np.array([1.0, 1.0])  # the pilot before an episode: ζ_max (and M_max)
