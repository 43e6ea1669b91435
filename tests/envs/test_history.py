"""Observation history (obs_history, obs_history_actions, obs_history_outages): settings, column
layout by hand, the pre-episode rule, the env against the batched simulator slot for slot, the
env checker, ω-conditioning and the reference policies with history columns present."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from linkadapt.envs import (
    REFERENCE_POLICIES,
    ConditionedPolicy,
    ConfigError,
    InXLinkEnv,
    OmegaConditioned,
    ScenarioConfig,
    episode_seeds,
    field_names,
    formulation,
    link_constants,
    make_reference,
    omega_feature,
    simulate,
)
from linkadapt.envs._link import observe_history

NEW = ("obs_history", "obs_history_actions", "obs_history_outages", "obs_change_flag",
       "obs_change_periods", "obs_level")
FULL = {"obs_prev_action": True, "obs_run_length": True, "obs_history_actions": True,
        "obs_history_outages": True}
ALIGNED = formulation("aligned")  # 1-D action, g observed, run length on
HISTORY_SCENARIOS = [
    {"obs_history": 3},  # SINR history alone, 2-D action
    {"obs_history": 4, **FULL},  # every column, 2-D action
    {"obs_history": 2, "obs_prev_action": True, "obs_history_actions": True,
     "blocklength": "max", "fading": "ar1", "power_scale": "db"},  # 1-D action history
    {"obs_history": 2, "obs_prev_action": True, "obs_run_length": True},  # signal history only
    {"obs_history": 40, "activation": 0.3, "obs_run_length": True,
     "obs_history_outages": True, "obs_signal": "gain"},  # a history as long as the episode
    {"obs_history": 10, "obs_change_flag": True, "obs_run_length": True,
     "obs_signal": "gain"},  # causal-h's context bit as the last column
    {"obs_history": 3, "obs_change_flag": True, "obs_prev_action": True,
     "obs_history_actions": True},  # the flag's P = 10 lags beyond a 3-slot history
    {"obs_history": 10, "obs_change_flag": True, "obs_change_periods": 3, "obs_level": True,
     "obs_run_length": True, "obs_signal": "gain"},  # causal-ctx's information (sac-sbx-ctx)
    {"obs_change_periods": 2, "obs_level": True},  # 2 periods' share and the level alone
]
POLICIES = [("fbl-la", {"margin_db": 1.0}), ("olla", {}), ("genie", {})]


def _feature(x_db: np.ndarray) -> np.ndarray:
    """Column 0's scaling by hand: clip to [−30, 50] dB, map onto [−1, 1]."""
    return 2.0 * (np.clip(x_db, -30.0, 50.0) + 30.0) / 80.0 - 1.0


# ---- settings -------------------------------------------------------------------------------
def test_defaults_off_and_absent_from_stored_form():
    """A scenario without history serialises exactly as before the fields existed."""
    for cfg in (ScenarioConfig(), ALIGNED, ScenarioConfig(obs_prev_action=True)):
        d = cfg.to_dict()
        assert not set(NEW) & set(d)
        assert set(d) == set(field_names()) - set(NEW)
        assert ScenarioConfig.from_dict(d) == cfg
        assert "obs_history" not in cfg.to_json()
    assert (ScenarioConfig().obs_history, ScenarioConfig().obs_history_actions,
            ScenarioConfig().obs_history_outages) == (0, False, False)


def test_set_history_is_stored_and_round_trips():
    cfg = ScenarioConfig(obs_history=3, **FULL)
    d = json.loads(cfg.to_json())
    assert (d["obs_history"], d["obs_history_actions"], d["obs_history_outages"]) == (3, True, True)
    assert ScenarioConfig.from_dict(d) == cfg
    assert ScenarioConfig().with_overrides(["obs_history=2"]).obs_history == 2


@pytest.mark.parametrize(("over", "dim"), [
    ({}, 1),
    ({"obs_history": 3}, 4),
    ({"obs_history": 3, **FULL}, 1 + 2 + 1 + 3 * (1 + 2 + 1)),
    ({"obs_history": 5, **FULL, "blocklength": "max"}, 1 + 1 + 1 + 5 * (1 + 1 + 1)),
    ({**FULL, "obs_history": 2, "obs_history_actions": False}, 4 + 2 * 2),
])
def test_obs_dim_counts_the_history(over, dim):
    cfg = ScenarioConfig(**over)
    assert cfg.obs_dim == dim
    assert InXLinkEnv(cfg).reset(seed=0)[0].shape == (dim,)


@pytest.mark.parametrize(("over", "match"), [
    ({"obs_history": -1}, "obs_history must lie"),
    ({"obs_history": 501}, "obs_history must lie"),
    ({"obs_history": 1.5}, "integer"),
    ({"obs_history": True}, "integer"),
    ({"obs_history_actions": True, "obs_prev_action": True}, "needs obs_history >= 1"),
    ({"obs_history": 2, "obs_history_actions": True}, "needs obs_prev_action"),
    ({"obs_history": 2, "obs_history_outages": True}, "needs obs_run_length"),
    ({"obs_history": 2, "obs_history_outages": 1, "obs_run_length": True}, "boolean"),
    ({"obs_change_flag": 1}, "boolean"),
])
def test_bad_history_settings_are_refused(over, match):
    with pytest.raises(ConfigError, match=match):
        ScenarioConfig(**over)


# ---- layout by hand -------------------------------------------------------------------------
def test_column_layout_hand_values():
    """Kernels on a hand-made slot sequence: g = 1, 10, 100, 1e-5 (0, 10, 20, −50 dB)."""
    cfg = ScenarioConfig(obs_signal="gain", blocklength="max", obs_history=2, **FULL)
    k = link_constants(cfg)
    steps = [  # (gain, action a0, run length C ending at the slot)
        (1.0, 1.0, 0),  # the pre-episode pilot: ζ_max, no outage
        (10.0, 0.5, 1),
        (100.0, 2.0, 0),  # clipped to 1 in both the present and the history column
        (1e-5, -0.3, 2),  # −50 dB clipped to −30 dB: −1
    ]
    want = [
        # g_t−1, a_t−1, C_t−1 | g_t−2, g_t−3 | a_t−2, a_t−3 | o_t−2, o_t−3
        [-0.25, 1.0, -1.0, -0.25, -0.25, 1.0, 1.0, 0.0, 0.0],
        [0.0, 0.5, -0.8, -0.25, -0.25, 1.0, 1.0, 0.0, 0.0],
        [0.25, 1.0, -1.0, 0.0, -0.25, 0.5, 1.0, 1.0, 0.0],
        [-1.0, -0.3, -0.6, 0.25, 0.0, 1.0, 0.5, 0.0, 1.0],
    ]
    window = None
    for (g, a0, run), row in zip(steps, want, strict=True):
        obs, window = observe_history(k, np.array([g]), np.array([g]), np.array([[a0]]),
                                      np.array([run]), window)
        assert obs.dtype == np.float32 and obs.shape == (1, cfg.obs_dim)
        np.testing.assert_array_equal(obs[0], np.float32(row))


def test_env_history_by_hand_and_pre_episode_pilot():
    """SINR history in the env: ρ_t = ζ_t·g_t of the slots before, the pilot's before slot 1."""
    cfg = ScenarioConfig(episode_slots=8, obs_history=3, **FULL)
    env = InXLinkEnv(cfg)
    obs, _ = env.reset(seed=4)
    g = env.channel.gain
    pilot = _feature(10.0 * np.log10(cfg.zeta_max * g[0]))
    np.testing.assert_allclose(obs[4:7], pilot, rtol=0, atol=1e-7)  # signal: pilot ×3
    assert np.array_equal(obs[7:13], np.ones(6)) and np.array_equal(obs[13:], np.zeros(3))
    rng = np.random.default_rng(0)
    sig, acts, outs = [pilot] * 3, [np.ones(2)] * 3, [0.0] * 3  # newest last
    for _ in range(cfg.episode_slots):
        a = rng.uniform(-1.2, 1.2, size=2)
        obs, _, _, _, info = env.step(a)
        np.testing.assert_allclose(obs[4:7], sig[::-1][:3], rtol=0, atol=1e-7)
        np.testing.assert_allclose(obs[7:10], [x[0] for x in acts[::-1][:3]], atol=1e-7)
        np.testing.assert_allclose(obs[10:13], [x[1] for x in acts[::-1][:3]], atol=1e-7)
        assert np.array_equal(obs[13:16], outs[::-1][:3])
        assert obs[0] == np.float32(_feature(10.0 * np.log10(info["sinr"])))
        sig.append(_feature(10.0 * np.log10(info["sinr"])))
        acts.append(np.clip(a, -1.0, 1.0))
        outs.append(float(info["outage"]))
    assert env.observation_space.contains(obs)


def test_block_fading_history_repeats_the_gain_within_a_block():
    """The point of the history: under block fading with g observed, g_t−1 == g_t−2 inside a
    coherence block, and the columns show it."""
    cfg = ALIGNED.replace(episode_slots=60, n_interferers=0, obs_history=2)
    res = simulate(make_reference("mr", cfg), cfg, seeds=episode_seeds(3, 4), record=True)
    obs = res.slots.obs  # (E, S, 4): g_t−1, run, g_t−2, g_t−3
    same = np.mean(obs[:, 3:, 0] == obs[:, 3:, 2])
    assert 0.8 <= same <= 0.95  # 9 of 10 slots per block of 10


# ---- env == batch, env checker --------------------------------------------------------------
def _env_run(cfg, name, params, seeds):
    """Step ``InXLinkEnv`` episode by episode with a fresh batch-of-one policy state."""
    policy = make_reference(name, cfg, **params)
    obs_all, act_all, rew_all = [], [], []
    for seed in seeds:
        env = InXLinkEnv(cfg)
        obs, _ = env.reset(seed=int(seed))
        policy.reset(1)
        ep_obs, ep_act, ep_rew = [], [], []
        for t in range(1, cfg.episode_slots + 1):
            gain = env.channel.gain[t : t + 1] if policy.oracle else None
            a = np.asarray(policy.act(obs[None], gain), dtype=float)
            ep_obs.append(obs)
            ep_act.append(a[0])
            obs, r, _, _, _ = env.step(a[0][: cfg.action_dim])
            ep_rew.append(r)
        obs_all.append(ep_obs)
        act_all.append(ep_act)
        rew_all.append(ep_rew)
    return np.array(obs_all), np.array(act_all), np.array(rew_all)


@pytest.mark.parametrize("over", HISTORY_SCENARIOS)
@pytest.mark.parametrize(("name", "params"), POLICIES)
def test_env_equals_batch_with_history(over, name, params):
    cfg = ScenarioConfig(episode_slots=40, **over)
    seeds = episode_seeds(5, 4)
    res = simulate(make_reference(name, cfg, **params), cfg, seeds=seeds, record=True)
    obs, act, rew = _env_run(cfg, name, params, seeds)
    assert res.slots.obs.shape == (4, 40, cfg.obs_dim)
    assert np.array_equal(res.slots.obs, obs)
    assert np.array_equal(res.slots.action, act)
    assert np.array_equal(res.slots.reward, rew)
    tail = int(cfg.obs_change_flag) + int(cfg.obs_change_periods > 0) + int(cfg.obs_level)
    first = cfg.obs_dim - tail - cfg.obs_history * cfg.history_width
    hist = res.slots.obs[:, 5:, first : cfg.obs_dim - tail]
    # genie holds the SINR at ρ_req: constant
    if cfg.obs_history and (name != "genie" or cfg.obs_signal == "gain"):
        assert len(np.unique(hist)) > 20  # the history columns do move


def test_env_equals_batch_random_actions_with_history():
    # Power in dB: random powers are then low often enough to cause outages.
    cfg = ScenarioConfig(episode_slots=40, obs_history=3, power_scale="db", **FULL)
    for seed in episode_seeds(8, 2):
        res = simulate(make_reference("ra", cfg, seed=7), cfg, seeds=[seed], record=True)
        obs, act, _ = _env_run(cfg, "ra", {"seed": 7}, [seed])
        assert np.array_equal(res.slots.obs, obs) and np.array_equal(res.slots.action, act)
        assert np.any(obs[..., -3:] == 1.0)  # the outage-flag columns are exercised


@pytest.mark.parametrize("over", HISTORY_SCENARIOS[:3])
def test_check_env_with_history(over):
    env = InXLinkEnv(ScenarioConfig(episode_slots=50, **over))
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (env.config.obs_dim,)


# ---- ω-conditioning -------------------------------------------------------------------------
@pytest.mark.filterwarnings("ignore::UserWarning")  # checker's notes on wrappers
def test_omega_conditioned_with_history_keeps_w1_last():
    cfg = ALIGNED.replace(episode_slots=30, obs_history=4, obs_history_outages=True)
    wrapped = OmegaConditioned(InXLinkEnv(cfg), 0.1, 0.9)
    check_env(wrapped, skip_render_check=True)
    assert wrapped.observation_space.shape == (cfg.obs_dim + 1,)
    plain = InXLinkEnv(cfg.replace(w1=0.4))
    ow, _ = wrapped.reset(seed=2, options={"w1": 0.4})
    op, _ = plain.reset(seed=2)
    col = np.float32(omega_feature(0.4, 0.1, 0.9))
    rng = np.random.default_rng(1)
    for _ in range(cfg.episode_slots):
        assert np.array_equal(ow[:-1], op) and ow[-1] == col
        a = rng.uniform(-1, 1, size=1).astype(np.float32)
        ow, rw, *_ = wrapped.step(a)
        op, rp, *_ = plain.step(a)
        assert rw == rp


class _Recorder:
    """Inner policy: remembers what it saw, acts on the ω column only."""

    oracle = False

    def __init__(self, adim: int) -> None:
        self.seen: list[np.ndarray] = []
        self.adim = adim

    def reset(self, n: int) -> None:
        pass

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        self.seen.append(obs.copy())
        return np.repeat(obs[:, -1:], self.adim, axis=1)


def test_conditioned_policy_with_history_appends_w1_after_the_history():
    cfg = ALIGNED.replace(episode_slots=20, obs_history=3, obs_history_outages=True, w1=0.7)
    inner = _Recorder(cfg.action_dim)
    res = simulate(ConditionedPolicy(inner, 0.7, 0.1, 0.9), cfg, episodes=3, record=True)
    col = np.float32(omega_feature(0.7, 0.1, 0.9))
    assert all(o.shape == (3, cfg.obs_dim + 1) and np.all(o[:, -1] == col) for o in inner.seen)
    for t, o in enumerate(inner.seen):
        assert np.array_equal(o[:, :-1], res.slots.obs[:, t])


# ---- reference policies read only their columns --------------------------------------------
_PARAMS = {"fbl-la": {"margin_db": 2.0}, "olla": {"step_up_db": 0.5}, "const": {"power_db": 3.0},
           "ra": {"seed": 3}, "causal-ctx": {"episodes": 50}}


@pytest.mark.parametrize("name", sorted(REFERENCE_POLICIES))
@pytest.mark.parametrize("base", [{}, {"obs_prev_action": True, "obs_run_length": True},
                                  dict(formulation("aligned").to_dict())])
def test_references_act_the_same_with_history(name, base):
    cfg = ScenarioConfig(**{**base, "episode_slots": 60})
    hist = cfg.replace(obs_history=5, obs_history_actions=cfg.obs_prev_action,
                       obs_history_outages=cfg.obs_run_length)
    assert hist.obs_dim > cfg.obs_dim
    seeds = episode_seeds(9, 5)
    runs = [simulate(make_reference(name, c, **_PARAMS.get(name, {})), c, seeds=seeds,
                     record=True) for c in (cfg, hist)]
    a, b = (r.slots for r in runs)
    assert np.array_equal(a.action, b.action)
    assert np.array_equal(a.eps, b.eps) and np.array_equal(a.reward, b.reward)
    assert np.array_equal(a.obs, b.obs[..., : cfg.obs_dim])  # present columns unmoved
    assert runs[0].summary == runs[1].summary


def test_change_flag_is_causal_h_s_context_slot_for_slot():
    """The flag column is ``period_context`` of the observed pilots (docs/model.md §3.2): 1
    where the pilot changed one period before, and in the first P slots; under block fading a
    0 means g_t = g_{t−1}. The same slots in env and simulator (above), and check_env passes."""
    from linkadapt.envs._causal import observed_db, period_context, rounding_db

    cfg = ALIGNED.replace(episode_slots=60, obs_change_flag=True)  # no history columns
    assert cfg.obs_dim == 2 + 1
    seeds = episode_seeds(2, 6)
    res = simulate(make_reference("fbl-la", cfg, margin_db=3.0), cfg, seeds=seeds, record=True)
    flag = res.slots.obs[:, :, -1]
    from linkadapt.envs import draw_gains

    gain = draw_gains(cfg, seeds)  # (E, S + 1): slot 0 is the pilot before the episode
    want = period_context(observed_db(cfg, gain), 10, rounding_db(cfg))
    assert np.array_equal(flag == 1.0, want)
    assert set(np.unique(flag)) == {0.0, 1.0} and (flag[:, :10] == 1.0).all()
    held = flag == 0.0
    same = np.isclose(gain[:, 1:], gain[:, :-1], rtol=1e-9)
    # held ⇒ g_t = g_{t−1}, but where the clip (−30 dB) hides a change one period back
    assert held.mean() > 0.3 and same[held].mean() > 0.95 and same[~held].mean() < 0.5
    env = InXLinkEnv(cfg.replace(episode_slots=50))
    check_env(env, skip_render_check=True)
    obs, _, _ = _env_run(cfg, "fbl-la", {"margin_db": 3.0}, seeds)  # the env, slot for slot
    assert np.array_equal(obs, res.slots.obs)
    with_hist = cfg.replace(obs_history=10)  # the same flag beside 10 history columns
    res10 = simulate(make_reference("fbl-la", with_hist, margin_db=3.0), with_hist, seeds=seeds,
                     record=True)
    assert np.array_equal(res10.slots.obs[:, :, -1], flag)


def test_change_share_and_level_by_hand():
    """``obs_change_periods``' column counts the periods q = 1..K whose pilot changed between
    slots t−1−qP and t−qP (unknown: changed), scaled 2n/K − 1; ``obs_level`` is the mean of
    column 0 over the episode so far, the pre-episode pilot included."""
    from linkadapt.envs import draw_gains
    from linkadapt.envs._causal import observed_db, rounding_db
    from linkadapt.envs._link import changed

    cfg = ALIGNED.replace(episode_slots=70, obs_change_periods=3, obs_level=True)
    assert cfg.obs_dim == 2 + 2
    seeds = episode_seeds(4, 3)
    res = simulate(make_reference("fbl-la", cfg, margin_db=3.0), cfg, seeds=seeds, record=True)
    x = observed_db(cfg, draw_gains(cfg, seeds))  # (E, S + 1), column 0 before the episode
    share, level = res.slots.obs[:, :, -2], res.slots.obs[:, :, -1]
    tol = rounding_db(cfg)
    for j in range(1, cfg.episode_slots + 1):  # slot j observes x_{j−1}
        n = np.zeros(len(seeds))
        for q in (1, 2, 3):
            i = j - 1 - q * 10  # x_{j−qP} against x_{j−1−qP}
            n += 1.0 if i < 0 else changed(x[:, i + 1], x[:, i], tol)
        assert np.allclose(share[:, j - 1], 2.0 * n / 3.0 - 1.0)
        assert np.allclose(level[:, j - 1], _feature(x[:, :j]).mean(axis=1), atol=1e-6)
    assert len(np.unique(share)) == 4  # n = 0..3 all occur
    obs, _, _ = _env_run(cfg, "fbl-la", {"margin_db": 3.0}, seeds)
    assert np.array_equal(obs, res.slots.obs)
