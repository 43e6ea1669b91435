"""ω-conditioning: one agent for the whole ω1 front (docs/model.md §6).

A conditioned agent sees the reward weight ω1 as one more observation column, scaled onto
[−1, 1] over the study's ω1 range. During training, :class:`OmegaConditioned` draws ω1 afresh
for every episode; at test, :class:`ConditionedPolicy` appends the trial's fixed ω1 to every
observation of the batched simulator. Both use :func:`omega_feature`, so training and test see
the same column.

Two scales (``W1_SCALES``). ``linear``: ω1 ~ U[low, high] and a feature linear in ω1, the
first design. ``log``: ω1 log-uniform and a feature linear in log ω1. A feasibility edge near
ω1 ≈ 0.03–0.06 on [0.001, 0.999] gets about 3 % of a linear agent's training and a sliver of
its input range ([−0.94, −0.88]); on the log scale it gets about a tenth of both.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ._env import InXLinkEnv

#: How a conditioned agent sees ω1 and how its training draws it (module docstring).
W1_SCALES = ("linear", "log")


def check_w1_scale(scale: object) -> str:
    """``scale`` if it is one of ``W1_SCALES``; ValueError naming the choices otherwise."""
    if scale not in W1_SCALES:
        raise ValueError(f"unknown ω1 scale {scale!r} (choose from {', '.join(W1_SCALES)})")
    return str(scale)


def omega_feature(w1: float, low: float, high: float, scale: str = "linear") -> float:
    """ω1 ∈ [low, high] mapped onto [−1, 1] (the appended observation column): linearly in
    ω1, or in log ω1 for ``scale="log"`` (then 0 < low)."""
    if not low < high:
        raise ValueError(f"the ω1 range needs low < high, got [{low}, {high}]")
    if check_w1_scale(scale) == "log":
        if not low > 0:
            raise ValueError(f"a log ω1 scale needs 0 < low, got [{low}, {high}]")
        w1, low, high = np.log(max(w1, low)), np.log(low), np.log(high)
    return float(np.clip(2.0 * (w1 - low) / (high - low) - 1.0, -1.0, 1.0))


def draw_w1(rng: np.random.Generator, low: float, high: float, scale: str = "linear") -> float:
    """One training episode's ω1: uniform on [low, high], or log-uniform for ``scale="log"``
    (one draw from ``rng`` either way)."""
    if check_w1_scale(scale) == "log":
        return float(np.exp(rng.uniform(np.log(low), np.log(high))))
    return float(rng.uniform(low, high))


class OmegaConditioned(gym.Wrapper):
    """``InXLinkEnv`` whose ω1 is drawn per episode and observed.

    - **Observation space**: ``Box(-1, 1, (obs_dim + 1,), float32)``: the link's observation
      (history columns included), then :func:`omega_feature` of the episode's ω1, always last.
    - **Action space**: the link's.
    - **Reward**: the link's, at the episode's ω1 (eq. 11, or the aligned reward).
    - **Reset**: ω1 ~ U[``low``, ``high``] (log-uniform for ``scale="log"``, :func:`draw_w1`)
      from ``self.np_random`` after the channel is drawn (so the same seed gives the same
      channel and the same ω1), or ``options={"w1": x}``.
    - **info**: the link's, plus ``w1``.
    """

    def __init__(self, env: InXLinkEnv, low: float, high: float, scale: str = "linear"
                 ) -> None:
        super().__init__(env)
        omega_feature(low, low, high, scale)  # validates the range and the scale
        self.low, self.high, self.scale = float(low), float(high), scale
        n = int(np.prod(env.observation_space.shape)) + 1
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (n,), np.float32)
        self.w1 = float(env.unwrapped.w1)
        self._col = np.float32(omega_feature(self.w1, low, high, scale))

    def _with_w1(self, obs: np.ndarray) -> np.ndarray:
        # The column is fixed for the episode: computed at reset, not in every step.
        return np.append(obs, self._col).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        opts = dict(options or {})
        fixed = opts.pop("w1", None)
        obs, info = self.env.reset(seed=seed, options=opts or None)
        w1 = float(fixed) if fixed is not None else draw_w1(
            self.env.unwrapped.np_random, self.low, self.high, self.scale)
        self.env.unwrapped.w1 = w1
        self.w1 = w1
        self._col = np.float32(omega_feature(w1, self.low, self.high, self.scale))
        return self._with_w1(obs), {**info, "w1": w1}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._with_w1(obs), reward, terminated, truncated, {**info, "w1": self.w1}


class ConditionedPolicy:
    """A conditioned agent's batched policy at one fixed ω1 (for ``simulate``).

    ``act(obs)`` passes ``[obs, omega_feature(w1)]`` (B, obs_dim + 1) to the inner policy; the
    scale is the one the agent trained with.
    """

    def __init__(self, inner: Any, w1: float, low: float, high: float,
                 scale: str = "linear") -> None:
        self.inner, self.w1 = inner, float(w1)
        self.oracle = bool(getattr(inner, "oracle", False))
        self._col = np.float32(omega_feature(w1, low, high, scale))

    def reset(self, n: int) -> None:
        self.inner.reset(n)

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        col = np.full((x.shape[0], 1), self._col, dtype=np.float32)
        return self.inner.act(np.concatenate([x, col], axis=1), gain)
