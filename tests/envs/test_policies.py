"""Reference policies (docs/model.md §3): MR, genie, fbl-la, olla and the least-energy solver."""

import numpy as np
import pytest

from linkadapt.envs import (
    REFERENCE_POLICIES,
    ScenarioConfig,
    episode_seeds,
    least_energy,
    link_constants,
    make_reference,
    outage_probability,
    simulate,
)
from linkadapt.envs._link import action_to_physical, physical_to_action

CFG = ScenarioConfig(episode_slots=200)
SEEDS = episode_seeds(21, 60)


def _run(name, cfg=CFG, **params):
    return simulate(make_reference(name, cfg, **params), cfg, seeds=SEEDS, record=True)


def test_mr_spends_everything():
    res = _run("mr")
    assert res.summary["energy_fraction"] == 1.0
    assert np.all(res.slots.zeta == CFG.zeta_max) and np.all(res.slots.blocklength == CFG.m_max)


def test_genie_dominates_mr_slot_by_slot():
    for over in ({}, {"fbl": "paper", "power_scale": "db"}, {"zeta_min_db": 5.0}):
        cfg = CFG.replace(**over)
        mr, genie = _run("mr", cfg), _run("genie", cfg)
        assert np.all(genie.slots.energy <= mr.slots.energy)
        assert np.all(genie.slots.outage <= mr.slots.outage)  # no outage MR would not have
        assert genie.summary["energy_fraction"] < 0.2
        # Where the genie fails, nothing could have met ε_th: it spends the least energy there,
        # or MR's with genie_hopeless='mr' -- and fails in exactly the same slots.
        fail = genie.slots.outage
        assert fail.any()
        assert np.all(genie.slots.energy[fail] == cfg.e_min)
        genie_mr = _run("genie", cfg.replace(genie_hopeless="mr"))
        assert np.array_equal(genie_mr.slots.outage, fail)
        assert np.all(genie_mr.slots.energy[fail] == cfg.e_max)
        assert np.array_equal(genie_mr.slots.energy[~fail], genie.slots.energy[~fail])


def test_fbl_la_margin_front():
    margins = [12.0, 8.0, 4.0, 0.0]
    res = [_run("fbl-la", margin_db=m).summary for m in margins]
    energy = [r["energy_fraction"] for r in res]
    outage = [r["mean_unavailability"] for r in res]
    assert all(a > b for a, b in zip(energy, energy[1:], strict=False))
    assert all(a < b for a, b in zip(outage, outage[1:], strict=False))
    assert outage[-1] > 5 * outage[0]


def test_olla_margin_reacts():
    cfg = ScenarioConfig(episode_slots=50)
    pol = make_reference("olla", cfg, step_up_db=2.0)
    res = simulate(pol, cfg, seeds=episode_seeds(3, 40), record=True)
    out = res.slots.outage
    assert out.any()
    # Recompute the margin path from the outages OLLA observed (its ACK/NACK).
    beta = cfg.outage_budget  # the budget A_th allows, not ε_th (which never steps down)
    up, down = 2.0, 2.0 * beta / (1 - beta)
    assert down > 0.01
    want = np.where(out[:, :-1], up, -down).sum(axis=1)
    assert np.allclose(pol.margin, want)
    # The margin rises after an outage and creeps down otherwise.
    pol.reset(1)
    k = link_constants(cfg)
    obs = np.array([[0.0]])
    pol.act(obs)
    m0 = pol.margin.copy()
    pol._zeta = np.array([k.zeta_min])  # last slot sent at ζ_min: surely an outage at this SINR
    pol.act(np.array([[-0.6]]))
    assert pol.margin[0] == pytest.approx(m0[0] + up)
    pol._zeta, pol._m = np.array([k.zeta_max]), np.array([1000.0])
    pol.act(np.array([[0.9]]))
    assert pol.margin[0] == pytest.approx(m0[0] + up - down)


def _brute_least_energy(cfg, g):
    """min ζ·m over a fine ζ grid × every m meeting ε_th, straight from outage_probability."""
    zeta = np.geomspace(cfg.zeta_min, cfg.zeta_max, 4001)
    best = np.inf
    for m in range(cfg.m_min, cfg.m_max + 1, 1):
        ok = outage_probability(zeta * g, m, cfg.packet_bits, cfg.fbl) <= cfg.eps_th
        if ok.any():
            best = min(best, zeta[np.argmax(ok)] * m)
    return best


@pytest.mark.parametrize("fbl", ["normal", "paper"])
def test_least_energy_is_least(fbl):
    cfg = ScenarioConfig(fbl=fbl, zeta_min_db=-10.0)
    k = link_constants(cfg)
    gains = np.array([0.02, 0.3, 1.0, 3.0, 40.0, 400.0])
    zeta, m = least_energy(k, gains)
    step = (cfg.zeta_max / cfg.zeta_min) ** (1 / 4000)  # grid resolution in ζ
    for g, z, mm in zip(gains, zeta, m, strict=True):
        assert outage_probability(z * g, mm, 50, fbl) <= cfg.eps_th
        brute = _brute_least_energy(cfg, g)
        assert z * mm <= brute * (1 + 1e-8)  # never worse than any grid point
        assert z * mm >= brute / step * (1 - 1e-8)  # and the grid is only that fine


@pytest.mark.parametrize("fbl", ["normal", "paper"])
def test_least_energy_exact_over_all_blocklengths(fbl):
    for zmin_db in (-20.0, 0.0, 12.0):
        cfg = ScenarioConfig(fbl=fbl, zeta_min_db=zmin_db)
        k = link_constants(cfg)
        rng = np.random.default_rng(1)
        g = np.concatenate([rng.exponential(size=200), 10 ** rng.uniform(-4, 3, 800)])
        zeta, m = least_energy(k, g)
        ms = np.arange(cfg.m_min, cfg.m_max + 1)
        z_all = np.maximum(k.rho_req[None, :] / g[:, None], cfg.zeta_min)
        feasible = z_all <= cfg.zeta_max
        best = np.where(feasible, z_all * ms, np.inf).min(axis=1)
        hopeless = ~feasible.any(axis=1)
        assert hopeless.any() and (~hopeless).all() is not True
        assert np.all(zeta[hopeless] == cfg.zeta_max) and np.all(m[hopeless] == cfg.m_max)
        ok = ~hopeless
        assert np.allclose(zeta[ok] * m[ok], best[ok], rtol=1e-8, atol=0)
        assert np.all(outage_probability(zeta[ok] * g[ok], m[ok], 50, fbl) <= cfg.eps_th)
        # The action round trip keeps ε_th: the link gets what the policy chose.
        z2, m2 = action_to_physical(k, physical_to_action(k, zeta, m))
        assert np.array_equal(m2, m)
        assert np.all(outage_probability(z2[ok] * g[ok], m2[ok], 50, fbl) <= cfg.eps_th)


def test_make_reference_errors():
    assert set(REFERENCE_POLICIES) == {"mr", "ra", "genie", "fbl-la", "olla", "const", "causal",
                                       "causal-h", "causal-ctx"}
    with pytest.raises(ValueError, match="unknown policy"):
        make_reference("nope", CFG)
    with pytest.raises(ValueError, match="no parameter"):
        make_reference("mr", CFG, margin_db=3)
    with pytest.raises(ValueError, match="genie needs"):
        make_reference("genie", CFG).act(np.zeros((1, 1)))


def test_ra_uniform_and_reproducible():
    a = make_reference("ra", CFG, seed=3).act(np.zeros((5000, 1)))
    b = make_reference("ra", CFG, seed=3).act(np.zeros((5000, 1)))
    assert np.array_equal(a, b) and a.shape == (5000, 2)
    assert a.min() >= -1 and a.max() <= 1 and abs(a.mean()) < 0.03
