"""The aligned formulation (docs/model.md §5): its reward, dual ascent, 1-D action, diagnostics,
and the feasibility-edge search of the references."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from linkadapt.envs import (
    InXLinkEnv,
    ScenarioConfig,
    dual_update,
    episode_seeds,
    feasibility_edge,
    formulation,
    make_reference,
    policy_diagnostics,
    simulate,
)

SEEDS = episode_seeds(11, 150)


class Fixed:
    """A constant raw action (any dimension): the corner (−1, …) or the centre (0, …)."""

    oracle = False

    def __init__(self, value: float, dims: int) -> None:
        self.value, self.dims = value, dims

    def reset(self, n: int) -> None:
        pass

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        return np.full((obs.shape[0], self.dims), self.value)


def _edge_margin(cfg: ScenarioConfig) -> float:
    edge = feasibility_edge("fbl-la", cfg, SEEDS, tol=0.25)
    assert edge.value is not None
    return edge.value


def test_aligned_return_orders_corner_below_fbl_la_edge_below_genie() -> None:
    paper = ScenarioConfig()
    margin = _edge_margin(paper)
    for w1 in (0.2, 0.5):
        cfg = formulation("aligned").replace(w1=w1)
        corner = simulate(Fixed(-1.0, cfg.action_dim), cfg, seeds=SEEDS).summary
        fbl = simulate(make_reference("fbl-la", cfg, margin_db=margin), cfg, seeds=SEEDS).summary
        genie = simulate(make_reference("genie", cfg), cfg, seeds=SEEDS).summary
        assert not corner["feasible"] and fbl["feasible"] and genie["feasible"]
        assert corner["mean_reward"] < fbl["mean_reward"] < genie["mean_reward"], w1
    # Under the paper's reward the order is the other way round: failing on purpose pays.
    cfg = paper.replace(w1=0.3)
    corner = simulate(Fixed(-1.0, 2), cfg, seeds=SEEDS).summary
    fbl = simulate(make_reference("fbl-la", cfg, margin_db=margin), cfg, seeds=SEEDS).summary
    assert corner["mean_reward"] > fbl["mean_reward"]


def test_aligned_reward_charges_every_outage() -> None:
    cfg = formulation("aligned").replace(w1=0.4, episode_slots=60)
    res = simulate(Fixed(-0.6, 1), cfg, seeds=episode_seeds(2, 8), record=True)
    sl = res.slots
    assert sl.outage.any() and (sl.outage & (sl.run <= cfg.burst_th)).any()
    e_hat = 1.0 - np.log(sl.energy / cfg.e_min) / np.log(cfg.e_max / cfg.e_min)
    want = (-cfg.w1 * (cfg.outage_price * sl.outage + (sl.run > cfg.burst_th))
            + (1 - cfg.w1) * e_hat)
    assert np.allclose(sl.reward, want)
    assert np.all(sl.blocklength == cfg.m_max)  # blocklength='max'


def test_dual_update_moves_the_price_toward_the_budget() -> None:
    assert dual_update(5.0, 0.05, 0.01, 10.0) == pytest.approx(5.4)
    assert dual_update(5.0, 0.0, 0.01, 10.0) == pytest.approx(4.9)
    assert dual_update(0.05, 0.0, 0.01, 10.0) == 0.0  # projected on λ >= 0


@pytest.mark.parametrize("action,rises", [(-1.0, True), (1.0, False)])
def test_env_dual_ascent_raises_price_on_outages_and_lowers_it_without(action, rises) -> None:
    cfg = formulation("aligned").replace(dual_lr=50.0, episode_slots=40)
    env = InXLinkEnv(cfg)
    prices = [env.outage_price]
    for ep in range(3):
        env.reset(seed=ep)
        for _ in range(cfg.episode_slots):
            *_, truncated, info = env.step(np.array([action], dtype=np.float32))
        assert truncated and info["outage_price"] == prices[-1]  # λ of the episode just run
        prices.append(env.outage_price)
    steps = np.diff(prices)
    assert np.all(steps > 0) if rises else np.all(steps < 0), prices


def test_aligned_env_passes_check_env_with_a_1d_action() -> None:
    env = InXLinkEnv(formulation("aligned"))
    assert env.action_space.shape == (1,)
    assert env.observation_space.shape == (2,)  # g in dB and the run length
    check_env(env, skip_render_check=True)


def test_env_and_batch_agree_under_aligned() -> None:
    cfg = formulation("aligned").replace(episode_slots=30, obs_prev_action=True)
    seeds = episode_seeds(4, 3)
    pol = make_reference("fbl-la", cfg, margin_db=3.0)
    res = simulate(pol, cfg, seeds=seeds, record=True)
    env = InXLinkEnv(cfg)
    for i, s in enumerate(seeds):
        obs, _ = env.reset(seed=s)
        for t in range(cfg.episode_slots):
            assert np.array_equal(obs, res.slots.obs[i, t])
            obs, r, *_ = env.step(res.slots.action[i, t, :1].astype(np.float32))
            assert r == pytest.approx(res.slots.reward[i, t], rel=1e-6, abs=1e-9)


def _diag(policy, cfg: ScenarioConfig, genie: float) -> dict:
    r = simulate(policy, cfg, seeds=SEEDS, record=True)
    sl = r.slots
    return policy_diagnostics(sl.obs, sl.zeta, sl.blocklength, r.summary, genie)


def test_diagnostics_flag_constant_and_corner_policies_not_fbl_la() -> None:
    cfg = ScenarioConfig()
    genie = simulate(make_reference("genie", cfg), cfg, seeds=SEEDS).summary["energy_fraction"]
    centre = _diag(Fixed(0.0, 2), cfg, genie)
    corner = _diag(Fixed(-1.0, 2), cfg, genie)
    fbl = _diag(make_reference("fbl-la", cfg, margin_db=_edge_margin(cfg)), cfg, genie)
    assert centre["constant_policy"] and not centre["outage_farming"]
    assert corner["constant_policy"] and corner["outage_farming"]
    assert not fbl["constant_policy"] and not fbl["outage_farming"]
    # fbl-la sees the SINR its own power produced, which its inversion partly whitens; still
    # its power moves by several dB across the deciles of what it observes.
    assert fbl["obs_dependence_db"] > 2.0 and centre["obs_dependence_db"] < 1e-9


def test_edge_search_finds_the_grid_edge_on_a_small_scenario() -> None:
    cfg = ScenarioConfig(episode_slots=100)
    seeds = episode_seeds(5, 60)
    edge = feasibility_edge("fbl-la", cfg, seeds, tol=0.25)
    grid = np.arange(0.0, 25.0001, 0.125)
    feasible = [m for m in grid if simulate(make_reference("fbl-la", cfg, margin_db=m), cfg,
                                             seeds=seeds).summary["feasible"]]
    first = feasible[0]
    # Bisection assumes feasibility rises with the margin: check that on this grid too.
    assert all(m in feasible for m in grid if m >= first)
    # The true edge lies in (first − 0.125, first]; bisection answers a feasible value ≤ 0.25 dB
    # above the true edge.
    assert edge.value is not None and first - 0.125 < edge.value <= first + 0.25
    assert edge.result.summary["feasible"] and edge.evaluations <= 10
    c = feasibility_edge("const", cfg, seeds, tol=0.25)
    assert c.value is not None and -20 < c.value < 20


def test_genie_hopeless_slots_spend_least_energy() -> None:
    cfg = ScenarioConfig()
    a = simulate(make_reference("genie", cfg), cfg, seeds=SEEDS).summary
    b = simulate(make_reference("genie", cfg.replace(genie_hopeless="mr")), cfg,
                 seeds=SEEDS).summary
    assert a["f1"] == b["f1"] and a["feasible_episode_fraction"] == b["feasible_episode_fraction"]
    assert a["energy_fraction"] < 0.95 * b["energy_fraction"]


def test_formulation_names() -> None:
    assert formulation("paper") == ScenarioConfig()
    al = formulation("aligned")
    assert al.reward == "aligned" and al.power_scale == "db" and al.blocklength == "max"
    with pytest.raises(ValueError, match="unknown formulation"):
        formulation("nope")
