"""Tabular QL: the paper's learner unchanged, and the aligned space's fair tabular learner
(learned equal-count bins, the run length in its state, visit-count α, greedy at the end)."""

from __future__ import annotations

import numpy as np
import pytest

from linkadapt.envs import InXLinkEnv, ScenarioConfig, formulation
from linkadapt.study.agents._ql import QLearner, ql_kwargs
from linkadapt.study.agents._registry import ALGORITHMS

SMALL = ScenarioConfig(episode_slots=50)
ALIGNED = formulation("aligned").replace(episode_slots=50, ql_bins=9)


def _paper_q(cfg, steps, sinr_bins=20, grid=10, alpha=0.1, gamma=0.9, frac=0.5, eps_f=0.05,
             seed=0):
    """The paper's QL written out plainly: the table it must still learn, step for step."""
    rng = np.random.default_rng(seed)
    env = InXLinkEnv(cfg)
    levels = np.linspace(-1, 1, grid)
    q = np.zeros((sinr_bins, grid * grid))

    def state(o):
        return min(max(int((o[0] + 1.0) * 0.5 * sinr_bins), 0), sinr_bins - 1)

    obs, _ = env.reset(seed=seed)
    s = state(obs)
    for t in range(steps):
        eps = max(eps_f, 1.0 - (1.0 - eps_f) * t / max(1.0, frac * steps))
        a = int(rng.integers(grid * grid)) if rng.random() < eps else int(np.argmax(q[s]))
        obs, r, term, trunc, _ = env.step(np.array([levels[a // grid], levels[a % grid]]))
        s2 = state(obs)
        q[s, a] += alpha * (r + (0.0 if term else gamma * q[s2].max()) - q[s, a])
        s = s2
        if term or trunc:
            obs, _ = env.reset()
            s = state(obs)
    return q


def test_the_papers_ql_is_unchanged():
    agent = QLearner(seed=0)
    agent.learn(InXLinkEnv(SMALL), 3000)
    want = _paper_q(SMALL, 3000)
    assert np.count_nonzero(want) > 50  # not vacuous
    np.testing.assert_array_equal(agent.q, want)
    assert ALGORITHMS["ql"].paper == {"alpha": 0.1, "gamma": 0.9, "explore_fraction": 0.5,
                                      "sinr_bins": 20}


def _fair(cfg=ALIGNED, **kw):
    """The aligned QL as the adapter builds it (ql_kwargs), with a shorter warm-up."""
    return QLearner(**{**ql_kwargs(cfg, {**ALGORITHMS["ql"].aligned, "warmup": 500}, 4), **kw})


def test_fair_bins_are_equal_count_over_what_it_saw_and_hold_the_run_length():
    agent = _fair()
    env = InXLinkEnv(ALIGNED)
    agent.learn(env, 5000)  # warm-up = min(500, 5000 // 10) random steps
    assert agent.edges.size == agent.sinr_bins - 1
    assert np.all(np.diff(agent.edges) >= 0) and -1 < agent.edges[0] < agent.edges[-1] < 1
    # the learned bins lie where the signal goes: a fresh episode fills most of them evenly
    obs, info = env.reset(seed=99)
    xs, runs, states = [], [], []
    for _ in range(ALIGNED.episode_slots * 4):
        states.append(int(agent._state(obs)[0]))
        xs.append(float(obs[0]))
        obs, _, _, trunc, info = env.step(env.action_space.sample() * 0 - 1)  # least power
        runs.append(int(info["run_length"]))
        if trunc:
            obs, info = env.reset()
            runs[-1] = 0
    counts = np.bincount(np.searchsorted(agent.edges, xs, side="right"),
                         minlength=agent.sinr_bins)
    assert (counts > 0).sum() >= agent.sinr_bins - 2
    # the state's run part is min(C_{t−1}, R − 1) of the run the env reported
    runs = [0, *runs[:-1]]
    got = [s % agent.run_states for s in states]
    assert got == [min(r, agent.run_states - 1) for r in runs]
    assert max(runs) >= 2  # at least power, outages run: not vacuous


def test_visit_count_rate_and_greedy_end():
    agent = _fair()
    agent.learn(InXLinkEnv(ALIGNED), 5000)
    assert agent.visits.sum() == 5000 - 500  # every step after the warm-up updated once
    once = agent.visits == 1
    assert once.any()  # α = 1 on a first visit: the entry is its first target exactly
    assert agent.eps_final == 0.0 and agent.lr == "visits"


def test_save_load_round_trip_keeps_the_learned_bins(tmp_path):
    agent = _fair()
    agent.learn(InXLinkEnv(ALIGNED), 3000)
    agent.save(tmp_path / "q.npz")
    again = QLearner.load(tmp_path / "q.npz")
    np.testing.assert_array_equal(again.edges, agent.edges)
    obs = np.random.default_rng(0).uniform(-1, 1, (200, ALIGNED.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(again.act(obs), agent.act(obs))


@pytest.mark.parametrize("kw, match", [({"bins": "median"}, "quantile"),
                                       ({"run_column": -1}, "run-length column")])
def test_bad_settings_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        _fair(**kw)


def test_run_states_need_the_run_length_in_the_observation():
    with pytest.raises(ValueError, match="obs_run_length"):
        ql_kwargs(ALIGNED.replace(obs_run_length=False), ALGORITHMS["ql"].aligned, 0)
    kw = ql_kwargs(ALIGNED, ALGORITHMS["ql"].aligned, 0)
    assert kw["run_column"] == 1 and kw["run_cap"] == ALIGNED.run_length_cap  # after g_{t−1}
