"""The causal bar (docs/model.md §3.1): its table against brute force, fitted on the training
stream only, monotone in its price, at its edge no dearer than fbl-la's, and identical slot for
slot in the env and the batched simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

import linkadapt.envs._causal as C
from linkadapt.envs import (
    TEST_STREAM,
    TRAIN_STREAM,
    InXLinkEnv,
    draw_episode,
    episode_rng,
    episode_seeds,
    feasibility_edge,
    fit_causal,
    formulation,
    link_constants,
    make_reference,
    required_sinr,
    scenario_config,
    simulate,
)
from linkadapt.envs._link import decode_signal

ALIGNED = formulation("aligned")
SMALL = ALIGNED.replace(episode_slots=60)


def _brute_pairs(cfg, episodes, seed=0):
    """(observed g_{t−1} [dB], g_t) with Python floats, each episode drawn as the env draws it."""
    pairs = []
    for s in episode_seeds(seed, episodes, stream=TRAIN_STREAM):
        g = draw_episode(cfg, episode_rng(s)).gain.tolist()
        for t in range(1, len(g)):
            x = min(max(10.0 * math.log10(g[t - 1]), cfg.obs_low_db), cfg.obs_high_db)
            pairs.append((x, g[t]))
    return pairs


def _brute_table(cfg, table, episodes, step_db):
    """Counts, outage and energy of every (bin, candidate) by explicit loops over the pairs."""
    rho = float(required_sinr(cfg.eps_th, cfg.m_max, cfg.packet_bits, cfg.fbl))
    give_m = cfg.m_max if cfg.blocklength == "max" else cfg.m_min
    rho_give = float(required_sinr(cfg.eps_th, give_m, cfg.packet_bits, cfg.fbl))
    span = cfg.zeta_max_db - cfg.zeta_min_db
    margins = [-span + j * step_db for j in range(int(round(2 * span / step_db)) + 1)]
    guard = (cfg.obs_high_db - cfg.obs_low_db) * 2.0**-21  # 16x the observation's rounding
    nb, nc = len(table.edges_db) + 1, len(margins) + 1
    n = [0] * nb
    lost = [[0] * nc for _ in range(nb)]
    energy = [[0.0] * nc for _ in range(nb)]
    for x, g in _brute_pairs(cfg, episodes):
        b = sum(1 for e in table.edges_db if e <= x)
        n[b] += 1
        lost[b][0] += rho_give / g > cfg.zeta_min
        energy[b][0] += cfg.zeta_min * give_m / cfg.e_max
        for j, mu in enumerate(margins, start=1):
            z = min(max(rho * 10.0 ** ((mu + guard - x) / 10.0), cfg.zeta_min), cfg.zeta_max)
            lost[b][j] += rho / g > z
            energy[b][j] += z * cfg.m_max / cfg.e_max
    n_arr = np.array(n)
    return (n_arr, np.array(lost) / np.maximum(n_arr, 1)[:, None],
            np.array(energy) / np.maximum(n_arr, 1)[:, None], np.array(margins))


@pytest.mark.parametrize("cfg", [SMALL, scenario_config("ar1-500", SMALL.replace(
    blocklength="action"))], ids=["aligned", "ar1-500-2d"])
def test_table_equals_brute_force(cfg):
    episodes, bins, step = 5, 4, 2.0
    table = fit_causal(cfg, episodes, bins, step)
    counts, outage, energy, margins = _brute_table(cfg, table, episodes, step)
    assert np.array_equal(table.margin_db, margins)
    assert np.array_equal(table.counts, counts) and counts.sum() == episodes * cfg.episode_slots
    share = episodes * cfg.episode_slots / bins  # equal-count (quantile) bins, up to ties
    assert np.all(np.abs(counts - share) <= 0.1 * share)
    assert np.array_equal(table.outage, outage)
    assert np.allclose(table.energy, energy, rtol=1e-12, atol=0)
    inner = (outage > 0) & (outage < 1)
    assert inner.sum() > 20 and (outage[:, 0] > 0).all()  # not vacuous
    for price in (-20.0, 0.0, 3.0, 15.0):  # the choice is the brute-force argmin
        lam = 10 ** (price / 10)
        want = [min(range(outage.shape[1]), key=lambda j, b=b: energy[b][j] + lam * outage[b][j])
                for b in range(len(counts))]
        got = C.choose(table, price)
        cost = table.energy + lam * table.outage
        assert np.allclose(cost[np.arange(len(got)), got], cost[np.arange(len(got)), want])


def test_policy_plays_the_table():
    cfg = SMALL
    pol = make_reference("causal", cfg, price_db=2.0, episodes=5, bins=4)
    k = link_constants(cfg)
    obs = np.array([[-0.9], [-0.5], [-0.3], [0.0], [0.4]], dtype=np.float32)
    pol.reset(obs.shape[0])
    zeta, _ = C.causal_action(k, pol.table, pol.choice,
                              C.observed_db(cfg, decode_signal(k, obs)))
    got = pol.act(obs)
    assert got.shape == (5, 1)
    rho = k.rho_req[-1]
    guard = (cfg.obs_high_db - cfg.obs_low_db) * 2.0**-21
    for (o,), z, a in zip(obs.tolist(), zeta, got[:, 0], strict=True):
        x = cfg.obs_low_db + (o + 1) / 2 * (cfg.obs_high_db - cfg.obs_low_db)
        b = sum(1 for e in pol.table.edges_db if e <= x)
        j = pol.choice[b]
        want = cfg.zeta_min if j == 0 else min(max(
            rho * 10 ** ((pol.table.margin_db[j - 1] + guard - x) / 10), cfg.zeta_min),
            cfg.zeta_max)
        assert z == pytest.approx(want, rel=1e-6)
        assert a == pytest.approx(2 * (10 * math.log10(want) + 20) / 40 - 1, abs=1e-6)


def test_fitted_on_the_training_stream_only(monkeypatch):
    seen: list[list[int]] = []
    real = C.draw_gains
    monkeypatch.setattr(C, "draw_gains", lambda cfg, seeds: seen.append(list(seeds))
                        or real(cfg, seeds))
    C._fit.cache_clear()
    cfg = SMALL
    tests = [episode_seeds(1, 40), episode_seeds(2, 40)]
    edges = [feasibility_edge("causal", cfg, s) for s in tests]
    assert all(e.value is not None and e.evaluations > 3 for e in edges)
    assert seen == [episode_seeds(0, 200, stream=TRAIN_STREAM)]  # one fit for both bisections
    assert not set(seen[0]) & {x for s in tests for x in s}
    assert not set(seen[0]) & set(episode_seeds(0, 2000, stream=TEST_STREAM))
    a, b = (make_reference("causal", cfg, price_db=e.value).table for e in edges)
    assert a is b
    C._fit.cache_clear()
    fresh = fit_causal(cfg)
    assert len(seen) == 2 and all(np.array_equal(x, y) for x, y in zip(fresh, a, strict=True))
    other = fit_causal(cfg, seed=1)  # another training seed does change it: not vacuous
    assert not np.array_equal(other.outage, fresh.outage)


def test_table_cached_per_physics():
    t = fit_causal(SMALL, 5, 4)
    assert fit_causal(SMALL.replace(w1=0.9, obs_signal="sinr", outage_price=1.0), 5, 4) is t
    assert fit_causal(scenario_config("block-5", SMALL), 5, 4) is not t
    assert fit_causal(SMALL, 6, 4) is not t
    with pytest.raises(ValueError):
        t.outage[0, 0] = 0.5  # read-only
    with pytest.raises(ValueError, match="episodes >= 1"):
        fit_causal(SMALL, 0)
    with pytest.raises(ValueError, match="no parameter"):
        make_reference("causal", SMALL, margin_db=1.0)


def test_power_and_feasibility_rise_with_the_price():
    cfg = ALIGNED.replace(episode_slots=200)
    seeds = episode_seeds(6, 60)
    runs = [simulate(make_reference("causal", cfg, price_db=p), cfg, seeds=seeds, record=True)
            for p in (-40.0, -5.0, 0.0, 3.0, 8.0, 40.0)]
    for lo, hi in zip(runs, runs[1:], strict=False):
        assert np.all(hi.slots.zeta >= lo.slots.zeta)  # slot for slot: the same gains seen
        assert np.all(hi.slots.outage <= lo.slots.outage)
        assert hi.summary["feasible_episode_fraction"] >= lo.summary["feasible_episode_fraction"]
    assert np.all(runs[0].slots.zeta == cfg.zeta_min)  # gives up everywhere
    assert not runs[0].summary["feasible"] and runs[-1].summary["feasible"]


def test_edge_feasible_and_no_dearer_than_fbl_la():
    """The better rule of fbl-la's information: on the aligned paper scenario its edge spends
    less than fbl-la's on the same test seeds (measured: 0.41x on 200 episodes of seed 0)."""
    seeds = episode_seeds(3, 100)
    causal = feasibility_edge("causal", ALIGNED, seeds)
    fbl = feasibility_edge("fbl-la", ALIGNED, seeds)
    assert causal.value is not None and causal.result.summary["feasible"]
    genie = simulate(make_reference("genie", ALIGNED), ALIGNED, seeds=seeds).summary
    e = causal.result.summary["energy_fraction"]
    assert genie["energy_fraction"] < e <= fbl.result.summary["energy_fraction"]


def _env_actions(cfg, policy, seeds):
    """Actions, energies and outages of ``policy`` stepping InXLinkEnv one episode at a time."""
    out = {"action": [], "energy": [], "outage": []}
    for seed in seeds:
        env = InXLinkEnv(cfg)
        obs, _ = env.reset(seed=int(seed))
        policy.reset(1)
        for key in out:
            out[key].append([])
        for _ in range(cfg.episode_slots):
            a = np.asarray(policy.act(obs[None]), dtype=float)
            obs, _, _, _, info = env.step(a[0])
            out["action"][-1].append(a[0])
            out["energy"][-1].append(info["energy"])
            out["outage"][-1].append(info["outage"])
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize("name", ["causal", "causal-h"])
@pytest.mark.parametrize("over", [{}, {"obs_signal": "sinr"}, {"blocklength": "action"}])
def test_env_equals_batch(over, name):
    cfg = ALIGNED.replace(episode_slots=50, **over)
    seeds = episode_seeds(5, 5)
    res = simulate(make_reference(name, cfg, price_db=3.0), cfg, seeds=seeds, record=True)
    env = _env_actions(cfg, make_reference(name, cfg, price_db=3.0), seeds)
    assert np.array_equal(res.slots.action, env["action"])
    assert np.array_equal(res.slots.energy, env["energy"])
    assert np.array_equal(res.slots.outage, env["outage"])
    if name == "causal":  # not vacuous: outages happen, powers vary
        assert res.slots.outage.any() and len(np.unique(res.slots.zeta)) > 50
    else:  # not vacuous: its history acts, not the memoryless rule's actions
        plain = simulate(make_reference("causal", cfg, price_db=3.0), cfg, seeds=seeds,
                         record=True)
        assert not np.array_equal(res.slots.action, plain.slots.action)


def test_sinr_observation_recovers_the_pilot():
    """Under obs_signal='sinr' it recovers g_{t−1} = ρ_{t−1}/ζ_{t−1}: where the SINR it saw was
    not clipped it plays what it plays on the pilot itself."""
    cfg = ALIGNED.replace(episode_slots=200)
    seeds = episode_seeds(9, 40)
    gain = simulate(make_reference("causal", cfg, price_db=3.0), cfg, seeds=seeds, record=True)
    sinr_cfg = cfg.replace(obs_signal="sinr")
    sinr = simulate(make_reference("causal", sinr_cfg, price_db=3.0), sinr_cfg, seeds=seeds,
                    record=True)
    seen = np.abs(sinr.slots.obs[..., 0]) < 1  # the observed SINR lay inside the clip
    same = np.isclose(sinr.slots.zeta, gain.slots.zeta, rtol=1e-5)
    assert seen.mean() > 0.99 and same[seen].mean() > 0.999


# --- causal-h: causal with one bit of its own pilot history ------------------------------


def _brute_context_pairs(cfg, episodes, period):
    """(observed g_{t−1} [dB], g_t, context) by explicit loops over each env-drawn episode."""
    out = []
    for s in episode_seeds(0, episodes, stream=TRAIN_STREAM):
        g = draw_episode(cfg, episode_rng(s)).gain.tolist()
        x = [min(max(10.0 * math.log10(v), cfg.obs_low_db), cfg.obs_high_db) for v in g]
        tol = (cfg.obs_high_db - cfg.obs_low_db) * 2.0**-21  # 16x the observation's rounding
        for j in range(1, len(g)):
            ctx = 1 if j - 1 - period < 0 else int(abs(x[j - period] - x[j - 1 - period]) > tol)
            out.append((x[j - 1], g[j], ctx))
    return out


def test_change_period_of_the_scenarios():
    assert C.change_period(ALIGNED) == 10  # lcm(10, 10)
    assert C.change_period(scenario_config("block-5", ALIGNED)) == 10  # lcm(5, 10)
    assert C.change_period(ALIGNED.replace(coherence_slots=4, message_slots=6)) == 12
    assert C.change_period(scenario_config("ar1-100", ALIGNED)) == 10  # the messages' l


def test_context_table_equals_brute_force():
    cfg, episodes, bins, period = SMALL, 5, 4, 10
    table = fit_causal(cfg, episodes, bins, 2.0, period=period)
    pairs = _brute_context_pairs(cfg, episodes, period)
    nb = len(table.edges_db) + 1
    counts = np.zeros(2 * nb, dtype=int)
    for x, _, ctx in pairs:
        counts[ctx * nb + sum(1 for e in table.edges_db if e <= x)] += 1
    assert table.period == period and table.outage.shape[0] == 2 * nb
    assert np.array_equal(table.counts, counts)
    assert counts[:nb].sum() > 0.3 * len(pairs)  # context 0 is common: not vacuous
    # The table of context c is the plain table of the pairs in context c: check context 0's
    # outage against the brute-force counts (give up, and the candidate that backs off 0 dB).
    rho = float(required_sinr(cfg.eps_th, cfg.m_max, cfg.packet_bits, cfg.fbl))
    guard = (cfg.obs_high_db - cfg.obs_low_db) * 2.0**-21
    j0 = int(np.flatnonzero(table.margin_db == 0.0)[0]) + 1
    lost = np.zeros(2 * nb)
    for x, g, ctx in pairs:
        z = min(max(rho * 10.0 ** ((guard - x) / 10.0), cfg.zeta_min), cfg.zeta_max)
        lost[ctx * nb + sum(1 for e in table.edges_db if e <= x)] += rho / g > z
    assert np.array_equal(table.outage[:, j0], lost / np.maximum(counts, 1))


def test_no_change_one_period_ago_means_an_unchanged_gain_under_block_fading():
    """The physics behind causal-h: with periodic blocks and back-to-back messages, context 0
    implies g_t = g_{t−1} exactly; with random gaps (half-busy) it does not."""
    x, g, ctx = C.training_pairs(SMALL, 20, period=10)
    prev = 10 ** (x / 10)  # unclipped in this scenario's range, up to rounding
    held = ~ctx.astype(bool)
    assert held.mean() > 0.3
    assert np.allclose(g[held], prev[held], rtol=1e-9)
    hb = scenario_config("half-busy", SMALL)
    x, g, ctx = C.training_pairs(hb, 20, period=10)
    held = ~ctx.astype(bool)
    assert not np.allclose(g[held], 10 ** (x[held] / 10), rtol=1e-9)


def test_history_edge_no_dearer_than_causal():
    """One bit of history pays on the paper's scenario (measured: 0.72x causal's energy on 200
    episodes of seed 0); both at their edges on the same test seeds."""
    seeds = episode_seeds(3, 100)
    hist = feasibility_edge("causal-h", ALIGNED, seeds)
    plain = feasibility_edge("causal", ALIGNED, seeds)
    assert hist.value is not None and hist.result.summary["feasible"]
    genie = simulate(make_reference("genie", ALIGNED), ALIGNED, seeds=seeds).summary
    e = hist.result.summary["energy_fraction"]
    assert genie["energy_fraction"] < e < plain.result.summary["energy_fraction"]


def test_a_jump_threshold_marks_only_moves_above_it():
    """causal-h's ``jump_db``: under Gauss–Markov fading every slot moves, so the default
    (any move) calls every slot changed; a threshold keeps only the larger moves, and the table,
    the policy's context and the fit key all follow it."""
    cfg = scenario_config("ar1-500", SMALL)
    x, _, any_move = C.training_pairs(cfg, 10, period=10)
    _, _, big = C.training_pairs(cfg, 10, period=10, jump_db=3.0)
    assert any_move.mean() > 0.97  # fading moves g in nearly every slot
    assert 0.02 < big.mean() < any_move.mean()  # and only some moves exceed 3 dB
    assert big.sum() < any_move.sum() and not (big & ~any_move).any()
    e = x.reshape(10, -1)  # the context is the 3 dB test, one period back
    i = np.arange(10, e.shape[1])  # pair i: observed x_i, current g_{i+1}
    moved = np.abs(e[:, i + 1 - 10] - e[:, i - 10]) > 3.0
    assert np.array_equal(big.reshape(10, -1)[:, i], moved)
    t0 = fit_causal(cfg, 10, 4, 2.0, period=10)
    t3 = fit_causal(cfg, 10, 4, 2.0, period=10, jump_db=3.0)
    assert t0 is not t3 and not np.array_equal(t0.counts, t3.counts)
    assert C.change_tol_db(cfg, 0.0) == C.rounding_db(cfg) and C.change_tol_db(cfg, 3.0) == 3.0
    pol = make_reference("causal-h", cfg, jump_db=3.0)
    assert pol.table is t3 or np.array_equal(pol.table.counts,
                                             fit_causal(cfg, 200, 16, period=10,
                                                        jump_db=3.0).counts)
    with pytest.raises(ValueError, match="jump_db"):
        fit_causal(cfg, 10, 4, 2.0, period=10, jump_db=-1.0)
    seeds = episode_seeds(1, 5)  # the edge bisects with the fixed parameter in every run
    edge = feasibility_edge("causal-h", cfg, seeds, params={"jump_db": 3.0})
    again = simulate(make_reference("causal-h", cfg, jump_db=3.0, price_db=edge.value), cfg,
                     seeds=seeds).summary
    assert again == edge.result.summary
