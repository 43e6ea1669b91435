"""``InXLinkEnv``: the desired URLLC link of an in-X subnetwork as a Gymnasium environment."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ._channel import EpisodeChannel, draw_episode
from ._config import ScenarioConfig
from ._link import PILOT_ACTION, link_constants, link_step, observe


class InXLinkEnv(gym.Env):
    """Power and blocklength control of one link under fading and bursty interference.

    - **Observation space**: ``Box(-1, 1, (obs_dim,), float32)``. Column 0 is the SINR measured
      on the previous slot (with the power used there), in dB, clipped to
      [``obs_low_db``, ``obs_high_db``] and scaled to [−1, 1]; at reset, what a pilot at ζ_max
      saw in the slot before the episode. Options append the previous action (2 columns) and
      the outage-run length (1 column), or observe g instead of ρ (``obs_signal='gain'``).
    - **Action space**: ``Box(-1, 1, (2,), float32)``: [transmit SNR, blocklength], mapped
      linearly onto [ζ_min, ζ_max] (or linearly in dB) and onto the integers [m_min, M_max].
    - **Reward** (eq. 11): −ω1·1{C_t > L_th} + ω2·EE_hat_t.
    - **Episode**: ``episode_slots`` steps, then ``truncated=True`` (a time limit, never
      ``terminated``).
    - **info**: ``eps`` ε_t, ``outage``, ``run_length`` C_t, ``zeta`` ζ_t, ``blocklength`` m_t,
      ``energy`` ζ_t·m_t, ``sinr`` ρ_t, ``gain`` g_t.

    Seeding: ``reset(seed=s)`` reseeds ``self.np_random``; each reset draws the whole
    exogenous channel of the episode from it, so ``simulate`` with the same seeds is identical.
    """

    metadata = {"render_modes": []}

    def __init__(self, config: ScenarioConfig | None = None, **overrides: Any) -> None:
        cfg = config or ScenarioConfig()
        self.config = cfg.replace(**overrides) if overrides else cfg
        self._k = link_constants(self.config)
        self._w1 = float(self.config.w1)
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (self.config.obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._channel: EpisodeChannel | None = None
        self._t = 0
        self._run = np.zeros(1, dtype=np.int64)

    @property
    def channel(self) -> EpisodeChannel:
        """The current episode's channel (slots 0..S); for diagnostics and the genie."""
        if self._channel is None:
            raise RuntimeError("call reset() first")
        return self._channel

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._channel = draw_episode(self.config, self.np_random)
        self._t = 0
        self._run = np.zeros(1, dtype=np.int64)
        g0 = self._channel.gain[:1]
        obs = observe(self._k, self._k.zeta_max * g0, g0, PILOT_ACTION[None, :], self._run)
        return obs[0], {"gain": float(g0[0])}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        ch = self.channel
        if self._t >= self.config.episode_slots:
            raise RuntimeError("episode is over; call reset()")
        self._t += 1
        a = np.asarray(action, dtype=float).reshape(1, 2)
        g = ch.gain[self._t : self._t + 1]
        s = link_step(self._k, a, g, self._run, self._w1)
        self._run = s.run
        obs = observe(self._k, s.sinr, g, a, s.run)
        info = {
            "eps": float(s.eps[0]),
            "outage": bool(s.outage[0]),
            "run_length": int(s.run[0]),
            "zeta": float(s.zeta[0]),
            "blocklength": int(s.m[0]),
            "energy": float(s.energy[0]),
            "sinr": float(s.sinr[0]),
            "gain": float(g[0]),
        }
        truncated = self._t >= self.config.episode_slots
        return obs[0], float(s.reward[0]), False, truncated, info
