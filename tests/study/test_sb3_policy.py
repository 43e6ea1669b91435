"""SB3Policy's direct actor forward gives the actions of ``model.predict(deterministic=True)``."""

from __future__ import annotations

import numpy as np
import pytest

from linkadapt.envs import InXLinkEnv, ScenarioConfig, simulate
from linkadapt.study.agents._registry import ALGORITHMS
from linkadapt.study.agents._sb3 import PredictPolicy, SB3Policy, build_model

TINY = {"sac": [8, 8], "ddpg": [8, 6], "td3": [8, 6], "a2c": [8], "ppo": [8], "ppo-lstm": [8]}


def _obs(n: int, dim: int) -> np.ndarray:
    """Observations in [-1, 1], the ends and the middle included."""
    obs = np.random.default_rng(1).uniform(-1.0, 1.0, (n, dim)).astype(np.float32)
    obs[:3] = np.array([-1.0, 1.0, 0.0], dtype=np.float32)[:, None]
    return obs


def _model(algo: str, cfg: ScenarioConfig):
    """A tiny untrained model of ``algo`` with its paper settings (small nets and buffer)."""
    hp = dict(ALGORITHMS[algo].paper, net=TINY[algo])
    if algo == "ppo-lstm":
        hp["lstm"] = 8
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


def test_recurrent_policy_carries_one_state_per_episode_as_predict_does() -> None:
    """ppo-lstm: the batched policy equals SB3's own recurrent loop (predict with the state it
    returned, episode starts flagged), slot for slot, and its state does change its actions."""
    cfg = ScenarioConfig(episode_slots=30, obs_history=2)
    model = _model("ppo-lstm", cfg)
    rec = simulate(SB3Policy(model), cfg, episodes=7, seed=4, record=True)
    # SB3's loop, by hand, on the observations the run saw
    obs = rec.slots.obs  # (E, S, obs_dim)
    state, start = None, np.ones(obs.shape[0], dtype=bool)
    want = []
    for t in range(obs.shape[1]):
        a, state = model.predict(obs[:, t], state=state, episode_start=start, deterministic=True)
        start = np.zeros_like(start)
        want.append(a)
    np.testing.assert_array_equal(rec.slots.action, np.stack(want, axis=1))
    # without its state (every slot an episode start) the same observations act otherwise
    fresh = np.stack([model.predict(obs[:, t], episode_start=np.ones(obs.shape[0], bool),
                                    deterministic=True)[0] for t in range(obs.shape[1])], 1)
    assert not np.array_equal(fresh[:, 1:], rec.slots.action[:, 1:])
    # a second run of the same policy object starts from a fresh state again
    again = simulate(SB3Policy(model), cfg, episodes=7, seed=4, record=True)
    np.testing.assert_array_equal(again.slots.action, rec.slots.action)


@pytest.mark.parametrize("algo", ["sac", "ppo-lstm"])
def test_actions_run_on_one_torch_thread_whatever_the_process_has(algo: str) -> None:
    """A trial's actions and a standalone ``evaluate`` of its model must agree bit for bit;
    on some CPUs MKL sums in another order on two threads, so every batched act runs on one
    torch thread (the trial workers' count) and gives the process its own count back."""
    import torch

    cfg = ScenarioConfig()
    model = _model(algo, cfg)
    seen: list[int] = []
    predict = model.predict

    def spy(*args, **kwargs):
        seen.append(torch.get_num_threads())
        return predict(*args, **kwargs)

    model.predict = spy  # the recurrent path and PredictPolicy go through predict
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        for policy in (SB3Policy(model), PredictPolicy(model)):
            if policy.__class__ is SB3Policy and algo == "sac":
                policy._forward = lambda x, f=policy._forward: (
                    seen.append(torch.get_num_threads()), f(x))[1]
            policy.reset(64)
            policy.act(_obs(64, cfg.obs_dim))
            assert torch.get_num_threads() == 2  # the process keeps its own count
        assert seen == [1, 1]
    finally:
        torch.set_num_threads(before)
