"""Batched simulator vs InXLinkEnv: identical slot for slot; summary = metrics of the slots."""

import numpy as np
import pytest

from linkadapt.envs import (
    InXLinkEnv,
    ScenarioConfig,
    draw_episode,
    episode_seeds,
    make_reference,
    simulate,
)
from linkadapt.envs import metrics as mx
from linkadapt.envs._batch import draw_gains, episode_rng
from linkadapt.envs._channel import draw_episodes

SCENARIOS = [
    {},
    {"activation": 0.3, "obs_prev_action": True, "obs_run_length": True},
    {"fading": "ar1", "power_scale": "db", "fbl": "paper", "energy_reward": "log",
     "inr_mode": "per_interferer", "obs_signal": "gain"},
    {"energy_reward": "linear", "n_interferers": 0, "zeta_min_db": -5.0},
]
POLICIES = [("mr", {}), ("genie", {}), ("fbl-la", {"margin_db": 1.0}), ("olla", {}),
            ("causal", {"price_db": 3.0}), ("causal-h", {"price_db": 3.0})]


def _env_run(cfg, name, params, seeds):
    policy = make_reference(name, cfg, **params)  # a fresh, same-seeded instance for ra
    cols = {k: [] for k in ("outage", "run", "energy", "reward", "obs", "eps", "action")}
    for seed in seeds:
        env = InXLinkEnv(cfg)
        obs, _ = env.reset(seed=int(seed))
        policy.reset(1)
        ep = {k: [] for k in cols}
        for t in range(1, cfg.episode_slots + 1):
            gain = env.channel.gain[t : t + 1] if policy.oracle else None
            a = np.asarray(policy.act(obs[None], gain), dtype=float)
            ep["obs"].append(obs)
            ep["action"].append(a[0])
            obs, r, _, _, info = env.step(a[0])
            ep["outage"].append(info["outage"])
            ep["run"].append(info["run_length"])
            ep["energy"].append(info["energy"])
            ep["reward"].append(r)
            ep["eps"].append(info["eps"])
        for k in cols:
            cols[k].append(np.array(ep[k]))
    return {k: np.stack(v) for k, v in cols.items()}


@pytest.mark.parametrize("over", SCENARIOS)
@pytest.mark.parametrize(("name", "params"), POLICIES)
def test_env_equals_batch_slot_for_slot(over, name, params):
    cfg = ScenarioConfig(episode_slots=40, **over)
    seeds = episode_seeds(5, 6)
    res = simulate(make_reference(name, cfg, **params), cfg, seeds=seeds, record=True)
    env = _env_run(cfg, name, params, seeds)
    s = res.slots
    assert np.array_equal(s.outage, env["outage"])
    assert np.array_equal(s.run, env["run"])
    assert np.array_equal(s.energy, env["energy"])
    assert np.array_equal(s.reward, env["reward"])
    assert np.array_equal(s.eps, env["eps"])
    assert np.array_equal(s.obs, env["obs"])
    assert np.array_equal(s.action, env["action"])


@pytest.mark.parametrize("over", SCENARIOS[:3])
def test_env_equals_batch_random_actions(over):
    """ra draws its actions from its own generator, slot-major over the batch: with one episode
    per run, a fresh same-seeded instance on each side sees the same stream."""
    cfg = ScenarioConfig(episode_slots=40, **over)
    for seed in episode_seeds(8, 3):
        res = simulate(make_reference("ra", cfg, seed=7), cfg, seeds=[seed], record=True)
        env = _env_run(cfg, "ra", {"seed": 7}, [seed])
        s = res.slots
        for name in ("outage", "run", "energy", "reward", "eps", "obs", "action"):
            assert np.array_equal(getattr(s, name), env[name]), name


def test_equivalence_is_not_vacuous():
    """The compared runs contain outages, bursts and varied actions."""
    cfg = ScenarioConfig(episode_slots=40)
    res = simulate(make_reference("olla", cfg), cfg, seeds=episode_seeds(5, 6), record=True)
    assert res.slots.outage.any() and len(np.unique(res.slots.zeta)) > 100


def test_batched_channel_equals_single_episodes():
    for over in SCENARIOS:
        cfg = ScenarioConfig(episode_slots=60, **over)
        seeds = episode_seeds(1, 5)
        batch = draw_episodes(cfg, [episode_rng(s) for s in seeds])
        for i, s in enumerate(seeds):
            one = draw_episode(cfg, episode_rng(s))
            for a, b in zip(one, batch, strict=True):
                assert np.array_equal(a, b[i])
        assert np.array_equal(draw_gains(cfg, seeds), batch.gain)


def test_summary_equals_metrics_of_recorded_slots():
    cfg = ScenarioConfig(episode_slots=100)
    res = simulate(make_reference("fbl-la", cfg, margin_db=0.5), cfg, 30, seed=2, record=True)
    s, out = res.slots, res.summary
    avail = mx.availability(s.outage)
    assert np.array_equal(res.episodes["availability"], avail)
    assert out["energy_fraction"] == pytest.approx(np.mean(s.zeta * s.blocklength) / cfg.e_max)
    assert out["f1"] == pytest.approx(np.mean(s.run > cfg.burst_th))
    assert np.array_equal(s.run, mx.run_lengths_from_outage(s.outage))
    assert out["feasible_episode_fraction"] == pytest.approx(np.mean(avail >= 0.98))
    assert out["feasible"] == (out["feasible_episode_fraction"] >= 0.9)
    assert out["mean_unavailability"] == pytest.approx(np.mean(1 - avail))
    assert out["unavailability_p90"] == pytest.approx(np.percentile(1 - avail, 90))
    assert out["max_consecutive_outages"] == s.run.max()
    assert out["mean_reward"] == pytest.approx(np.mean(s.reward))
    assert np.array_equal(res.bursts, mx.burst_histogram(s.run))
    assert (out["episodes"], out["steps"]) == (30, 100)
    assert np.array_equal(s.outage, s.eps > cfg.eps_th)
    assert out["f1"] > 0  # a margin this small does produce bursts


def test_seed_streams():
    a = episode_seeds(0, 10)
    assert a == episode_seeds(0, 10) and a[:5] == episode_seeds(0, 5)
    assert not set(a) & set(episode_seeds(0, 10, stream=0x7A1))
    assert not set(a) & set(episode_seeds(1, 10))
