"""``InXLinkEnv``: the desired URLLC link of an in-X subnetwork as a Gymnasium environment."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ._channel import EpisodeChannel, draw_episode
from ._config import ScenarioConfig
from ._link import (
    PILOT_ACTION,
    dual_update,
    link_constants,
    observation_features,
    observation_step,
    slot_kernel,
)
from ._ops import SCALAR


class InXLinkEnv(gym.Env):
    """Power and blocklength control of one link under fading and bursty interference.

    - **Observation space**: ``Box(-1, 1, (obs_dim,), float32)``, acted on in slot t. Columns,
      in order (A = ``action_dim``, k = ``obs_history``; bracketed blocks only when set):

      1. the signal of slot t−1: the SINR measured there (with the power used there), or g
         under ``obs_signal='gain'``, in dB, clipped to [``obs_low_db``, ``obs_high_db``] and
         scaled to [−1, 1]; at reset, what a pilot at ζ_max saw in the slot before the episode;
      2. [``obs_prev_action``] the action of slot t−1, clipped (A columns);
      3. [``obs_run_length``] the outage-run length C_{t−1}, min(C, cap)/cap scaled to [−1, 1];
      4. [k ≥ 1] the signal of slots t−2, …, t−1−k, each scaled as column 1 (k columns);
      5. [``obs_history_actions``] the power action of slots t−2, …, t−1−k (k columns), then,
         for a 2-D action, their blocklength action (k columns), clipped;
      6. [``obs_history_outages``] the outage flags 0/1 of slots t−2, …, t−1−k (k columns).
      7. [``obs_change_flag``] 1 where the signal changed between slots t−1−P and t−P (or the
         first is before the episode), else 0: ``causal-h``'s context (P = ``change_period``).
      8. [``obs_change_periods`` = K ≥ 1] 2·n/K − 1, n the periods q = 1..K whose signal
         changed between slots t−1−qP and t−qP (a period before the episode counts as
         changed): ``causal-ctx``'s phase context.
      9. [``obs_level``] the mean of column 1 over every slot of the episode so far, the
         pre-episode pilot included: ``causal-ctx``'s level context.

      A past slot before the episode is the pre-episode pilot: its signal, the action
      (1, 1) (ζ_max, M_max) and no outage (docs/model.md §1).
    - **Action space**: ``Box(-1, 1, (2,), float32)``: [transmit SNR, blocklength], mapped
      linearly onto [ζ_min, ζ_max] (or linearly in dB) and onto the integers [m_min, M_max];
      ``Box(-1, 1, (1,), float32)`` (power only, m = M_max) under ``blocklength='max'``.
    - **Reward** (eq. 11): −ω1·1{C_t > L_th} + ω2·EE_hat_t. Under ``reward='aligned'`` every
      outage also costs λ (``outage_price``); with ``dual_lr > 0`` λ follows projected dual
      ascent toward the outage budget β after each episode (``outage_price`` attribute).
    - **Episode**: ``episode_slots`` steps, then ``truncated=True`` (a time limit, never
      ``terminated``); ``env.spec.max_episode_steps`` says so once ``gym.make`` made it.
    - **info**: ``eps`` ε_t, ``outage``, ``run_length`` C_t, ``zeta`` ζ_t, ``blocklength`` m_t,
      ``energy`` ζ_t·m_t, ``sinr`` ρ_t, ``gain`` g_t, ``outage_price`` λ.

    Seeding: ``reset(seed=s)`` reseeds ``self.np_random``; each reset draws the whole
    exogenous channel of the episode from it, so ``simulate`` with the same seeds is identical.
    A step runs the shared slot kernels of ``_link`` on Python scalars (``_ops.SCALAR``), the
    batched simulator runs them on arrays: the same code and the same numbers.
    """

    metadata = {"render_modes": []}

    @property
    def spec(self) -> Any:
        """Gymnasium's ``EnvSpec``, with ``max_episode_steps`` = this episode length: the env
        truncates itself there, so no ``TimeLimit`` is registered (one fixed at 500 would cut
        every episode of another ``episode_slots``), yet tools reading the spec see it."""
        return getattr(self, "_spec", None)

    @spec.setter
    def spec(self, value: Any) -> None:
        if value is not None and value.max_episode_steps is None:
            import dataclasses

            value = dataclasses.replace(value, max_episode_steps=self.config.episode_slots)
        self._spec = value

    def __init__(self, config: ScenarioConfig | None = None, **overrides: Any) -> None:
        cfg = config or ScenarioConfig()
        self.config = cfg.replace(**overrides) if overrides else cfg
        self._k = link_constants(self.config)
        self._w1 = float(self.config.w1)
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (self.config.obs_dim,), np.float32)
        self._adim = self.config.action_dim
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self._adim,), np.float32)
        self.outage_price = float(self.config.outage_price)  # λ; dual ascent moves it
        self._dual_lr = float(self.config.dual_lr) if self.config.reward == "aligned" else 0.0
        self._budget = float(self.config.outage_budget)
        self._outages = 0
        self._channel: EpisodeChannel | None = None
        self._slots = int(self.config.episode_slots)
        self._gain: list[float] = []
        self._t = 0
        self._run = 0
        self._window: list | None = None  # history: R·k floats of the slots before

    @property
    def w1(self) -> float:
        """ω1 of the reward (eq. 11); settable between episodes (``OmegaConditioned``)."""
        return self._w1

    @w1.setter
    def w1(self, value: float) -> None:
        if not 0.0 <= float(value) <= 1.0:
            raise ValueError(f"w1 must lie in [0, 1], got {value}")
        self._w1 = float(value)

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
        self._gain = self._channel.gain.tolist()  # Python floats: cheap to index per step
        self._t = 0
        self._run = 0
        self._outages = 0
        g0 = self._gain[0]
        p0, p1 = PILOT_ACTION.tolist()
        cols = observation_features(self._k, self._k.zeta_max * g0, g0, p0, p1, 0, SCALAR)
        self._window = None
        return self._observation(cols, p0, p1, 0), {"gain": g0}

    def _observation(self, cols: list, a0: float, a1: float, run: int) -> np.ndarray:
        """The (obs_dim,) float32 observation of present ``cols``; advances the history.

        ``_link.observation_step`` on Python scalars, as ``simulate`` runs it on (E,) arrays.
        """
        if self._k.history or self._k.change_period or self._k.level:
            cols, self._window = observation_step(
                self._k, cols, a0, a1, run, self._window, SCALAR, done=self._t
            )
        return np.array(cols, dtype=np.float32)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._channel is None:
            raise RuntimeError("call reset() first")
        if self._t >= self._slots:
            raise RuntimeError("episode is over; call reset()")
        a = np.asarray(action, dtype=float)
        if a.size != self._adim:
            raise ValueError(f"action must have {self._adim} components, got shape {a.shape}")
        a0, a1 = a.ravel().tolist() if self._adim == 2 else (float(a.flat[0]), 1.0)
        self._t += 1
        g = self._gain[self._t]
        k = self._k
        s = slot_kernel(k, a0, a1, g, self._run, self._w1, self.outage_price, SCALAR)
        run = int(s.run)
        self._run = run
        done = self._t >= self._slots
        price = self.outage_price
        if self._dual_lr > 0.0:
            self._outages += bool(s.outage)
        if done and self._dual_lr > 0.0:  # λ for the next episode (RCPO's slower timescale)
            self.outage_price = dual_update(
                price, self._outages / self._slots, self._budget, self._dual_lr
            )
        cols = observation_features(k, s.sinr, g, a0, a1, run, SCALAR)
        obs = self._observation(cols, a0, a1, run)
        info = {
            "eps": float(s.eps),
            "outage": bool(s.outage),
            "run_length": run,
            "zeta": float(s.zeta),
            "blocklength": int(s.m),
            "energy": float(s.energy),
            "sinr": float(s.sinr),
            "gain": g,
            "outage_price": price,
        }
        return obs, float(s.reward), False, done, info
