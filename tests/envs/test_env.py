"""InXLinkEnv: Gymnasium API conformance, registration, seeding, info and the reward (eq. 11)."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env

from linkadapt.envs import ENV_ID, InXLinkEnv, ScenarioConfig, draw_episode
from linkadapt.envs._batch import episode_rng


@pytest.mark.parametrize(
    "over",
    [{}, {"obs_prev_action": True}, {"obs_run_length": True},
     {"obs_prev_action": True, "obs_run_length": True, "obs_signal": "gain"}],
)
def test_check_env(over):
    env = InXLinkEnv(ScenarioConfig(episode_slots=20, **over))
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (env.config.obs_dim,)


def test_gym_make():
    env = gym.make(ENV_ID, episode_slots=7)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert ENV_ID == "linkadapt/InXLink-v0"
    steps = 0
    while True:
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        steps += 1
        assert env.observation_space.contains(obs) and not term
        if trunc:
            break
    assert steps == 7


def _trajectory(seed, actions, **over):
    env = InXLinkEnv(ScenarioConfig(episode_slots=len(actions), **over))
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, _, _, info = env.step(a)
        out.append(np.concatenate([obs, [r, info["eps"], info["energy"]]]))
    return np.concatenate(out)


def test_seeding_reproducible_and_distinct():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(60, 2))
    a = _trajectory(11, actions)
    assert np.array_equal(a, _trajectory(11, actions))
    assert not np.array_equal(a, _trajectory(12, actions))
    b = _trajectory(11, actions, fading="ar1", activation=0.4)
    assert np.array_equal(b, _trajectory(11, actions, fading="ar1", activation=0.4))


def test_episode_rng_is_gymnasium_generator():
    for seed in (0, 1, 2**40 + 3, 2**64 - 1):
        ref, _ = seeding.np_random(seed)
        mine = episode_rng(seed)
        assert ref.bit_generator.state == mine.bit_generator.state
        assert np.array_equal(ref.random(50), mine.random(50))
    env = InXLinkEnv()
    env.reset(seed=5)
    again = draw_episode(env.config, episode_rng(5))
    for a, b in zip(env.channel, again, strict=True):
        assert np.array_equal(a, b)


def test_info_and_reward_eq11():
    cfg = ScenarioConfig(episode_slots=300, w1=0.4)
    env = InXLinkEnv(cfg)
    env.reset(seed=3)
    rng = np.random.default_rng(4)
    b, zmax, zmin = cfg.packet_bits, cfg.zeta_max, cfg.zeta_min
    ee_lo, ee_hi = b / (zmax * cfg.m_max), b / (zmin * cfg.m_min)
    run, outages = 0, 0
    for t in range(cfg.episode_slots):
        a = rng.uniform(-1, 1, 2) if t % 3 else np.array([-0.9, -0.95])
        obs, r, term, trunc, info = env.step(a)
        assert set(info) >= {"eps", "outage", "run_length", "zeta", "blocklength", "energy"}
        assert info["energy"] == pytest.approx(info["zeta"] * info["blocklength"])
        assert isinstance(info["blocklength"], int)
        zeta_want = zmin + 0.5 * (a[0] + 1) * (zmax - zmin)
        m_want = round(cfg.m_min + 0.5 * (a[1] + 1) * (cfg.m_max - cfg.m_min))
        assert info["zeta"] == pytest.approx(zeta_want) and info["blocklength"] == m_want
        assert info["outage"] == (info["eps"] > cfg.eps_th)
        run = run + 1 if info["outage"] else 0
        outages += info["outage"]
        assert info["run_length"] == run
        ee_hat = (b / info["energy"] - ee_lo) / (ee_hi - ee_lo)
        want = -cfg.w1 * (run > cfg.burst_th) + (1 - cfg.w1) * ee_hat
        assert r == pytest.approx(want, rel=1e-12, abs=1e-15)
        assert not term and trunc == (t == cfg.episode_slots - 1)
    assert outages > 10  # the low-power actions do fail, so the outage term was exercised
    with pytest.raises(RuntimeError):
        env.step(np.zeros(2))


def test_observation_is_last_slot_sinr():
    cfg = ScenarioConfig(episode_slots=50)
    env = InXLinkEnv(cfg)
    obs, info = env.reset(seed=9)
    g = env.channel.gain

    def scaled(rho):
        db = np.clip(10 * np.log10(rho), cfg.obs_low_db, cfg.obs_high_db)
        return np.float32(2 * (db - cfg.obs_low_db) / (cfg.obs_high_db - cfg.obs_low_db) - 1)

    assert obs[0] == pytest.approx(scaled(cfg.zeta_max * g[0]), abs=1e-6)
    for t in range(1, 20):
        obs, _, _, _, info = env.step(np.array([0.2, 0.5]))
        assert info["gain"] == g[t]
        assert obs[0] == pytest.approx(scaled(info["sinr"]), abs=1e-6)


def test_step_before_reset_and_bad_action():
    env = InXLinkEnv()
    with pytest.raises(RuntimeError):
        env.step(np.zeros(2))
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(np.zeros(3))


def test_gymnasium_make_in_a_fresh_interpreter() -> None:
    """Gymnasium 1.x has no plugin entry points any more (removed in 1.0); its ``module:id``
    form imports the registering module, so no ``import linkadapt.envs`` is needed first."""
    import subprocess
    import sys

    code = ("import gymnasium as gym; env = gym.make('linkadapt.envs:linkadapt/InXLink-v0'); "
            "env.reset(seed=0); print(env.spec.id)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       cwd="/")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "linkadapt/InXLink-v0"


def test_spec_gives_the_episode_length_without_a_time_limit_wrapper() -> None:
    """``env.spec.max_episode_steps`` is the scenario's episode length (Gymnasium tools read
    it); no TimeLimit is registered, which would cut other lengths at 500."""
    import gymnasium as gym
    from gymnasium.wrappers import TimeLimit

    from linkadapt.envs import ENV_ID, ScenarioConfig

    for slots in (77, 500, 800):
        env = gym.make(ENV_ID, config=ScenarioConfig(episode_slots=slots))
        assert env.spec.max_episode_steps == slots
        w = env
        while hasattr(w, "env"):
            assert not isinstance(w, TimeLimit)
            w = w.env
        env.reset(seed=1)
        n, done = 0, False
        while not done:
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            n, done = n + 1, term or trunc
        assert n == slots
