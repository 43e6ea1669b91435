"""stable-baselines3 learners with the paper's Table I networks, and their batched policy."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

SB3_CLASSES: dict[str, type[BaseAlgorithm]] = {
    "sac": SAC, "ddpg": DDPG, "td3": TD3, "a2c": A2C, "ppo": PPO,
}


class SharedMlp(BaseFeaturesExtractor):
    """Hidden layers shared by actor and critic (Table I, "Shared" for A2C and PPO).

    SB3 ≥ 1.8 no longer shares ``net_arch`` layers, so the shared MLP is the features extractor
    (shared between policy and value) followed by linear action and value heads.
    """

    def __init__(self, observation_space: gym.Space, net: tuple[int, ...] = (64, 64)) -> None:
        super().__init__(observation_space, features_dim=net[-1])
        layers: list[torch.nn.Module] = []
        width = int(np.prod(observation_space.shape))
        for n in net:
            layers += [torch.nn.Linear(width, n), torch.nn.ReLU()]
            width = n
        self.mlp = torch.nn.Sequential(*layers)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mlp(obs)


def build_model(
    algo: str, env: gym.Env, hp: dict[str, Any], seed: int, total_steps: int
) -> BaseAlgorithm:
    """An untrained SB3 model of ``algo`` on ``env`` with hyperparameters ``hp`` (see _algos)."""
    hp = dict(hp)
    net = list(hp.pop("net"))
    kw: dict[str, Any] = {"seed": seed, "device": "cpu", "verbose": 0}
    if algo in ("a2c", "ppo"):
        kw["policy_kwargs"] = {
            "features_extractor_class": SharedMlp,
            "features_extractor_kwargs": {"net": tuple(net)},
            "share_features_extractor": True,
            "net_arch": [],
            "activation_fn": torch.nn.ReLU,
        }
        if algo == "ppo":
            # A rollout longer than the whole budget would overshoot it; keep batches dividing.
            n_steps = int(min(hp.pop("n_steps", 2048), max(total_steps, 8)))
            kw["n_steps"] = n_steps
            kw["batch_size"] = min(64, n_steps)
    else:
        kw["policy_kwargs"] = {"net_arch": {"pi": net, "qf": net}, "activation_fn": torch.nn.ReLU}
        kw["learning_starts"] = min(100, max(total_steps // 10, 1))
        sigma = hp.pop("action_noise", None)
        if sigma is not None:
            kw["action_noise"] = NormalActionNoise(np.zeros(2), sigma * np.ones(2))
    kw.update(hp)
    return SB3_CLASSES[algo]("MlpPolicy", env, **kw)


class SB3Policy:
    """Deterministic actions of a trained SB3 model on a batch of observations (B, obs_dim)."""

    oracle = False

    def __init__(self, model: BaseAlgorithm) -> None:
        self.model = model

    def reset(self, n: int) -> None:
        pass

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        action, _ = self.model.predict(obs, deterministic=True)
        return action


def parameters_finite(model: BaseAlgorithm) -> bool:
    return all(bool(torch.isfinite(p).all()) for p in model.policy.parameters())


def load_model(algo: str, path: Path) -> BaseAlgorithm:
    return SB3_CLASSES[algo].load(str(path), device="cpu")
