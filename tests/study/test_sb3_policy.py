"""SB3Policy's direct actor forward gives the actions of ``model.predict(deterministic=True)``."""

from __future__ import annotations

import numpy as np
import pytest

from linkadapt.envs import InXLinkEnv, ScenarioConfig, simulate
from linkadapt.study.agents._registry import ALGORITHMS
from linkadapt.study.agents._sb3 import PredictPolicy, SB3Policy, build_model

TINY = {"sac": [8, 8], "ddpg": [8, 6], "td3": [8, 6], "a2c": [8], "ppo": [8]}


def _obs(n: int, dim: int) -> np.ndarray:
    """Observations in [-1, 1], the ends and the middle included."""
    obs = np.random.default_rng(1).uniform(-1.0, 1.0, (n, dim)).astype(np.float32)
    obs[:3] = np.array([-1.0, 1.0, 0.0], dtype=np.float32)[:, None]
    return obs


def _model(algo: str, cfg: ScenarioConfig):
    """A tiny untrained model of ``algo`` with its paper settings (small nets and buffer)."""
    hp = dict(ALGORITHMS[algo].paper, net=TINY[algo])
    if "buffer_size" in hp:
        hp["buffer_size"] = 1000
    return build_model(algo, InXLinkEnv(cfg), hp, seed=3, total_steps=64)


@pytest.mark.parametrize("algo", ["sac", "ddpg", "td3", "a2c", "ppo"])
@pytest.mark.parametrize("extra_obs", [False, True])
def test_fast_path_equals_predict(algo: str, extra_obs: bool) -> None:
    cfg = ScenarioConfig(obs_prev_action=extra_obs, obs_run_length=extra_obs)
    model = _model(algo, cfg)
    if algo in ("a2c", "ppo"):  # a Gaussian mean beyond [-1, 1] exercises predict's clipping
        model.policy.action_net.bias.data[0] = 1.5
    policy = SB3Policy(model)
    assert policy._forward is not None  # the fast path is taken for every paper algorithm
    policy.reset(257)
    obs = _obs(257, cfg.obs_dim)
    fast = policy.act(obs)
    slow, _ = model.predict(obs, deterministic=True)
    assert fast.dtype == slow.dtype and fast.shape == slow.shape == (257, 2)
    np.testing.assert_array_equal(fast, slow)  # same modules, same float32 arithmetic
    if algo in ("a2c", "ppo"):
        assert np.all(fast[:, 0] == 1.0)  # clipped as predict clips
    one = policy.act(obs[:1])
    np.testing.assert_allclose(one, slow[:1], rtol=0, atol=1e-6)


def test_simulate_with_fast_path_equals_predict() -> None:
    """A whole test phase gives the same metrics through the fast path and through predict."""

    cfg = ScenarioConfig(episode_slots=40)
    model = _model("sac", cfg)
    a = simulate(SB3Policy(model), cfg, episodes=30, seed=2, record=True)
    b = simulate(PredictPolicy(model), cfg, episodes=30, seed=2, record=True)
    assert a.summary == b.summary
    np.testing.assert_array_equal(a.slots.action, b.slots.action)
