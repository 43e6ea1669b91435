"""Tabular Q-learning (the paper's QL baseline): ε-greedy over SINR bins × the action grid."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np


class QLearner:
    """Q-table over ``sinr_bins`` bins of the observed SINR × an action grid.

    The grid is ``grid × grid`` (power, blocklength), or ``grid`` powers when ``action_dims`` is
    1 (``blocklength='max'``).

    Exploration ε falls linearly from 1 to ``eps_final`` over ``explore_fraction`` of training.
    ``act`` maps a batch of observations to the greedy grid actions in [−1, 1]².
    """

    oracle = False

    def __init__(
        self,
        sinr_bins: int = 20,
        grid: int = 10,
        alpha: float = 0.1,
        gamma: float = 0.9,
        explore_fraction: float = 0.5,
        eps_final: float = 0.05,
        seed: int = 0,
        action_dims: int = 2,
    ) -> None:
        self.sinr_bins, self.grid = int(sinr_bins), int(grid)
        self.alpha, self.gamma = float(alpha), float(gamma)
        self.explore_fraction, self.eps_final = float(explore_fraction), float(eps_final)
        self.seed = int(seed)
        self.action_dims = int(action_dims)
        if self.action_dims not in (1, 2):
            raise ValueError(f"action_dims must be 1 or 2, got {action_dims}")
        self.levels = np.linspace(-1.0, 1.0, self.grid)
        self.q = np.zeros((self.sinr_bins, self.grid ** self.action_dims))

    def _state(self, obs: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(obs)[:, 0]
        return np.clip(((x + 1.0) * 0.5 * self.sinr_bins).astype(int), 0, self.sinr_bins - 1)

    def _action(self, index: np.ndarray) -> np.ndarray:
        if self.action_dims == 1:
            return self.levels[index][..., None]
        return np.stack([self.levels[index // self.grid], self.levels[index % self.grid]], -1)

    def learn(
        self, env: gym.Env, total_steps: int, progress: Callable[[int], None] | None = None
    ) -> list[float]:
        """Train on ``env`` for ``total_steps``; return the mean reward of each episode.

        ``progress(steps_done)`` is called every 1000 steps when given.
        """
        rng = np.random.default_rng(self.seed)
        obs, _ = env.reset(seed=self.seed)
        s = int(self._state(obs)[0])
        curve: list[float] = []
        ep_sum, ep_len = 0.0, 0
        explore_steps = max(1.0, self.explore_fraction * total_steps)
        for t in range(total_steps):
            eps = max(self.eps_final, 1.0 - (1.0 - self.eps_final) * t / explore_steps)
            if rng.random() < eps:
                a = int(rng.integers(self.q.shape[1]))
            else:
                a = int(np.argmax(self.q[s]))
            obs, r, terminated, truncated, _ = env.step(self._action(np.array(a)))
            s2 = int(self._state(obs)[0])
            target = r + (0.0 if terminated else self.gamma * self.q[s2].max())
            self.q[s, a] += self.alpha * (target - self.q[s, a])
            ep_sum, ep_len, s = ep_sum + r, ep_len + 1, s2
            if progress is not None and t % 1000 == 999:
                progress(t + 1)
            if terminated or truncated:
                curve.append(ep_sum / ep_len)
                ep_sum, ep_len = 0.0, 0
                obs, _ = env.reset()
                s = int(self._state(obs)[0])
        if not np.all(np.isfinite(self.q)):
            raise FloatingPointError("Q-table diverged (non-finite values)")
        return curve

    # Batched policy protocol (envs.Policy)
    def reset(self, n: int) -> None:
        pass

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        return self._action(np.argmax(self.q[self._state(obs)], axis=1))

    def hyperparameters(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in
                ("sinr_bins", "grid", "alpha", "gamma", "explore_fraction", "eps_final", "seed",
                 "action_dims")}

    def save(self, path: Path) -> None:
        with open(path, "wb") as f:
            np.savez(f, q=self.q, **{k: np.asarray(v) for k, v in self.hyperparameters().items()})

    @classmethod
    def load(cls, path: Path) -> QLearner:
        with np.load(path) as z:
            hp = {k: z[k].item() for k in z.files if k != "q"}
            agent = cls(**hp)
            if z["q"].shape != agent.q.shape:
                raise ValueError("Q-table shape does not match its hyperparameters")
            agent.q = z["q"].copy()
        return agent
