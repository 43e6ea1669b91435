"""ω-conditioning (envs._conditioned): the observed ω1 column, per-episode draws, the reward at
the episode's ω1, and the batched policy at a fixed ω1."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from linkadapt.envs import (
    ConditionedPolicy,
    InXLinkEnv,
    OmegaConditioned,
    draw_w1,
    formulation,
    omega_feature,
    simulate,
)

CFG = formulation("aligned").replace(episode_slots=50)


def test_omega_feature_hand_values():
    assert omega_feature(0.2, 0.2, 0.8) == -1.0
    assert omega_feature(0.8, 0.2, 0.8) == 1.0
    assert omega_feature(0.5, 0.2, 0.8) == pytest.approx(0.0)
    assert omega_feature(0.9, 0.2, 0.8) == 1.0  # clipped
    with pytest.raises(ValueError, match="low < high"):
        omega_feature(0.5, 0.6, 0.6)


def test_log_scale_hand_values_and_draws():
    """On the log scale the geometric middle of the range maps to 0, and half of the draws
    fall below it (a tenth of [0.001, 0.1] in linear terms)."""
    assert omega_feature(0.01, 0.001, 0.1, "log") == pytest.approx(0.0)
    assert omega_feature(0.001, 0.001, 0.1, "log") == -1.0
    assert omega_feature(0.1, 0.001, 0.1, "log") == pytest.approx(1.0)
    assert omega_feature(1e-6, 0.001, 0.1, "log") == -1.0  # clipped, no log of a tiny value
    assert omega_feature(0.0316, 0.001, 0.999, "log") == pytest.approx(
        2 * (np.log(0.0316) - np.log(0.001)) / (np.log(0.999) - np.log(0.001)) - 1)
    with pytest.raises(ValueError, match="0 < low"):
        omega_feature(0.5, 0.0, 0.9, "log")
    with pytest.raises(ValueError, match="unknown ω1 scale 'cubic'"):
        omega_feature(0.5, 0.1, 0.9, "cubic")
    x = np.array([draw_w1(np.random.default_rng(s), 0.001, 0.1, "log") for s in range(4000)])
    assert x.min() >= 0.001 and x.max() <= 0.1
    assert 0.47 < np.mean(x < 0.01) < 0.53  # linear draws would put 9 % there
    lin = np.random.default_rng(5)
    assert draw_w1(np.random.default_rng(5), 0.1, 0.9) == lin.uniform(0.1, 0.9)  # unchanged


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_log_scale_wrapper_passes_check_env_and_observes_log_w1():
    env = OmegaConditioned(InXLinkEnv(CFG), 0.001, 0.999, "log")
    check_env(env, skip_render_check=True)
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        assert obs[-1] == pytest.approx(omega_feature(info["w1"], 0.001, 0.999, "log"),
                                        abs=1e-6)
    policy = ConditionedPolicy(_Echo(), 0.01, 0.001, 0.999, "log")
    out = policy.act(np.zeros((3, CFG.obs_dim), np.float32))
    assert np.allclose(out[:, -1], omega_feature(0.01, 0.001, 0.999, "log"))


class _Echo:
    """An inner policy that returns what it was given (to read the appended column)."""

    def reset(self, n: int) -> None:
        pass

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        return obs


@pytest.mark.filterwarnings("ignore::UserWarning")  # checker's notes on wrappers, render
def test_wrapper_passes_check_env():
    env = OmegaConditioned(InXLinkEnv(CFG), 0.1, 0.9)
    check_env(env.unwrapped)
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (CFG.obs_dim + 1,)


def test_same_seed_same_draws_and_w1_in_range():
    a, b = (OmegaConditioned(InXLinkEnv(CFG), 0.1, 0.9) for _ in range(2))
    seen = []
    for seed in range(20):
        oa, ia = a.reset(seed=seed)
        ob, ib = b.reset(seed=seed)
        assert np.array_equal(oa, ob) and ia["w1"] == ib["w1"]
        assert 0.1 <= ia["w1"] <= 0.9
        assert oa[-1] == pytest.approx(omega_feature(ia["w1"], 0.1, 0.9), abs=1e-6)
        seen.append(ia["w1"])
    assert np.std(seen) > 0.1  # drawn afresh, not one value


def test_reward_and_channel_are_the_plain_env_at_the_episode_w1():
    """Fixed by ``options``, the conditioned episode is the plain env's at that ω1."""
    rng = np.random.default_rng(3)
    wrapped = OmegaConditioned(InXLinkEnv(CFG), 0.1, 0.9)
    plain = InXLinkEnv(CFG.replace(w1=0.37))
    ow, info = wrapped.reset(seed=11, options={"w1": 0.37})
    op, _ = plain.reset(seed=11)
    assert info["w1"] == 0.37
    assert np.array_equal(ow[:-1], op)
    for _ in range(CFG.episode_slots):
        act = rng.uniform(-1, 1, size=wrapped.action_space.shape).astype(np.float32)
        ow, rw, _, tw, iw = wrapped.step(act)
        op, rp, _, tp, ip = plain.step(act)
        assert rw == rp and tw == tp and np.array_equal(ow[:-1], op)
        assert ow[-1] == pytest.approx(omega_feature(0.37, 0.1, 0.9), abs=1e-6)
        assert iw["w1"] == 0.37


class _Recorder:
    """Inner policy: remembers what it saw, acts on the last column only."""

    oracle = False

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def reset(self, n: int) -> None:
        pass

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        self.seen.append(obs.copy())
        return np.repeat(obs[:, -1:], CFG.action_dim, axis=1)


def test_conditioned_policy_appends_the_fixed_w1():
    inner = _Recorder()
    res = simulate(ConditionedPolicy(inner, 0.7, 0.1, 0.9), CFG.replace(w1=0.7), episodes=4,
                   record=True)
    col = omega_feature(0.7, 0.1, 0.9)
    assert all(np.allclose(o[:, -1], col) for o in inner.seen)
    assert np.array_equal(inner.seen[0][:, :-1], res.slots.obs[:, 0])  # (E, S, obs_dim)
    assert res.slots.obs.shape[-1] == CFG.obs_dim  # the recorded obs is the link's own
