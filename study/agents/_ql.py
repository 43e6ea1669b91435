"""Tabular Q-learning (the paper's QL baseline): ε-greedy over SINR bins × the action grid."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np


def ql_kwargs(cfg: Any, hp: dict[str, Any], seed: int) -> dict[str, Any]:
    """QLearner's arguments for scenario ``cfg`` and hyperparameters ``hp``: the action grid
    and dimensions of the scenario, and, when the state holds the run length
    (``run_states``), the observation column it is read from and its scale.

    Raises ValueError when ``run_states`` is set but the observation has no run length.
    """
    kw = {"grid": cfg.ql_bins, "seed": seed, "action_dims": cfg.action_dim, **hp}
    if kw.get("run_states"):
        if not cfg.obs_run_length:
            raise ValueError("QL run_states needs obs_run_length (the aligned observation)")
        kw.update(run_column=1 + cfg.action_dim * int(cfg.obs_prev_action),
                  run_cap=int(cfg.run_length_cap))
    return kw


class QLearner:
    """Q-table over ``sinr_bins`` bins of the observed SINR × an action grid.

    The grid is ``grid × grid`` (power, blocklength), or ``grid`` powers when ``action_dims`` is
    1 (``blocklength='max'``).

    Exploration ε falls linearly from 1 to ``eps_final`` over ``explore_fraction`` of training.
    ``act`` maps a batch of observations to the greedy grid actions in [−1, 1]².

    The paper's QL is the default: ``sinr_bins`` equal bins over the whole observation range
    [−1, 1], a constant ``alpha``. The aligned space makes it a fair tabular learner:

    - ``bins='quantile'``: equal-count bins of the observations it saw in its first
      ``warmup`` steps (uniformly random actions), so every bin lies where the signal goes
      (of 20 equal bins over [−30, 50] dB most are never visited);
    - ``run_states`` R > 0: the outage-run length min(C, R − 1) joins the state (read from
      observation column ``run_column``, scaled by ``run_cap``), as the aligned learners see it;
    - ``lr='visits'``: α = max(``alpha``, 1/n(s, a)), a sample mean until it floors at ``alpha``;
    - ``eps_final = 0``: exploration ends greedy.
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
        bins: str = "uniform",
        run_states: int = 0,
        lr: str = "constant",
        run_column: int = -1,
        run_cap: int = 1,
        warmup: int = 5000,
    ) -> None:
        if bins not in ("uniform", "quantile") or lr not in ("constant", "visits"):
            raise ValueError(f"QL: bins must be uniform or quantile and lr constant or visits, "
                             f"got {bins!r}, {lr!r}")
        if run_states < 0 or (run_states and run_column < 0):
            raise ValueError("QL: run_states needs the run-length column of the observation")
        self.bins, self.run_states, self.lr = str(bins), int(run_states), str(lr)
        self.run_column, self.run_cap, self.warmup = int(run_column), int(run_cap), int(warmup)
        self.edges = np.linspace(-1.0, 1.0, int(sinr_bins) + 1)[1:-1]  # uniform: the paper's
        self.sinr_bins, self.grid = int(sinr_bins), int(grid)
        self.alpha, self.gamma = float(alpha), float(gamma)
        self.explore_fraction, self.eps_final = float(explore_fraction), float(eps_final)
        self.seed = int(seed)
        self.action_dims = int(action_dims)
        if self.action_dims not in (1, 2):
            raise ValueError(f"action_dims must be 1 or 2, got {action_dims}")
        self.levels = np.linspace(-1.0, 1.0, self.grid)
        self.q = np.zeros((self.sinr_bins * max(self.run_states, 1),
                           self.grid ** self.action_dims))
        self.visits = np.zeros(self.q.shape, dtype=np.int64)

    def _state(self, obs: np.ndarray) -> np.ndarray:
        o = np.atleast_2d(obs)
        x = o[:, 0]
        if self.bins == "uniform":  # the paper's: exactly int((x + 1)/2 · B), clipped
            b = np.clip(((x + 1.0) * 0.5 * self.sinr_bins).astype(int), 0, self.sinr_bins - 1)
        else:
            b = np.searchsorted(self.edges, x, side="right")
        if not self.run_states:
            return b
        run = np.rint((o[:, self.run_column] + 1.0) * 0.5 * self.run_cap).astype(int)
        return b * self.run_states + np.minimum(run, self.run_states - 1)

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
        curve: list[float] = []
        ep_sum, ep_len = 0.0, 0
        warm = min(self.warmup, total_steps // 10) if self.bins == "quantile" else 0
        seen: list[float] = [float(obs[0])]
        explore_steps = max(1.0, self.explore_fraction * total_steps)
        s = int(self._state(obs)[0])
        for t in range(total_steps):
            if t == warm and warm:  # equal-count bins of what it saw, then learning starts
                q = np.quantile(np.array(seen), np.linspace(0, 1, self.sinr_bins + 1)[1:-1])
                self.edges = np.asarray(q, dtype=float)
                s = int(self._state(obs)[0])
            eps = max(self.eps_final, 1.0 - (1.0 - self.eps_final) * t / explore_steps)
            if t < warm or rng.random() < eps:
                a = int(rng.integers(self.q.shape[1]))
            else:
                a = int(np.argmax(self.q[s]))
            obs, r, terminated, truncated, _ = env.step(self._action(np.array(a)))
            if t < warm:
                seen.append(float(obs[0]))
            s2 = int(self._state(obs)[0])
            if t >= warm:
                target = r + (0.0 if terminated else self.gamma * self.q[s2].max())
                self.visits[s, a] += 1
                alpha = (max(self.alpha, 1.0 / self.visits[s, a]) if self.lr == "visits"
                         else self.alpha)
                self.q[s, a] += alpha * (target - self.q[s, a])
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
                 "action_dims", "bins", "run_states", "lr", "run_column", "run_cap", "warmup")}

    def save(self, path: Path) -> None:
        with open(path, "wb") as f:
            np.savez(f, q=self.q, edges=self.edges,
                     **{k: np.asarray(v) for k, v in self.hyperparameters().items()})

    @classmethod
    def load(cls, path: Path) -> QLearner:
        with np.load(path) as z:
            hp = {k: z[k].item() for k in z.files if k not in ("q", "edges")}
            agent = cls(**hp)
            if z["q"].shape != agent.q.shape:
                raise ValueError("Q-table shape does not match its hyperparameters")
            agent.q = z["q"].copy()
            if "edges" in z.files:  # a table saved before learned bins has uniform ones
                agent.edges = z["edges"].copy()
        return agent
