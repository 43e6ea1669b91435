"""Statistics of the channel model over many seeded draws (docs/model.md §1), with tolerances that a
wrong model (another mean, coherence, duty cycle, message length or INR law) would fail."""

import math

import numpy as np
import pytest
from scipy.special import j0

from linkadapt.envs import ScenarioConfig, ar1_fading, block_fading, interferer_power, mean_inrs
from linkadapt.envs._batch import episode_rng
from linkadapt.envs._channel import draw_episodes


def _channels(n_episodes, **over):
    cfg = ScenarioConfig(**over)
    rngs = [episode_rng(s) for s in range(n_episodes)]
    return cfg, draw_episodes(cfg, rngs)


def _runs(x):
    """Lengths and values of the maximal runs of equal values in a 1-D array (interior only)."""
    change = np.flatnonzero(np.diff(x) != 0) + 1
    bounds = np.concatenate([[0], change, [x.size]])
    lengths = np.diff(bounds)
    values = x[bounds[:-1]]
    return lengths[1:-1], values[1:-1]  # drop the runs cut by the window


def test_block_fading_mean_and_coherence():
    cfg, ch = _channels(400, episode_slots=200, coherence_slots=7)
    h2 = ch.h2
    assert h2.mean() == pytest.approx(1.0, abs=0.04)
    assert np.mean(h2 > 1.0) == pytest.approx(math.exp(-1), abs=0.02)  # Exp(1) tail
    first_change = []
    for row in h2:
        lengths, _ = _runs(row)
        assert np.all(lengths == 7)  # constant within a block, changes at every boundary
        first_change.append(np.flatnonzero(np.diff(row))[0] + 1)
    # The boundary phase is uniform over the 7 possible offsets.
    counts = np.bincount(first_change, minlength=8)[1:8]
    assert counts.min() > 30 and counts.sum() == 400


def test_block_fading_function_direct():
    rng = np.random.default_rng(3)
    h2 = np.concatenate([block_fading(rng, 100, 10) for _ in range(300)])
    assert h2.mean() == pytest.approx(1.0, abs=0.06)


def test_ar1_mean_and_correlation():
    doppler, slot = 1500.0, 1e-4
    rho = float(j0(2 * np.pi * doppler * slot))
    assert 0.7 < rho < 0.9
    cfg, ch = _channels(300, episode_slots=400, fading="ar1", doppler_hz=doppler)
    h2 = ch.h2
    assert h2.mean() == pytest.approx(1.0, abs=0.04)
    assert h2[:, 0].mean() == pytest.approx(1.0, abs=0.15)  # stationary from the first slot
    x = h2 - h2.mean()

    def corr(lag):
        return float(np.mean(x[:, lag:] * x[:, :-lag]) / np.mean(x * x))

    assert corr(1) == pytest.approx(rho**2, abs=0.03)  # |ρ|² for complex Gauss–Markov
    assert corr(3) == pytest.approx(rho**6, abs=0.03)
    rng = np.random.default_rng(1)
    y = ar1_fading(rng, 50000, 0.5)
    y = y - y.mean()
    assert np.mean(y[1:] * y[:-1]) / np.mean(y * y) == pytest.approx(0.25, abs=0.03)


@pytest.mark.parametrize(("mu", "ell"), [(0.3, 10), (0.05, 4), (0.7, 3)])
def test_interferer_duty_cycle_message_and_gap_lengths(mu, ell):
    rng = np.random.default_rng(11)
    active, fade = [], []
    for _ in range(60):
        a, f = interferer_power(rng, 2000, ell, mu, 4)
        active.append(a)
        fade.append(f)
    active, fade = np.concatenate(active), np.concatenate(fade)
    assert np.all((fade > 0) == active)
    duty = mu * ell / (mu * ell + 1 - mu)  # message ell slots, idle gap Geometric(μ) − 1
    assert active[:, 200:].mean() == pytest.approx(duty, rel=0.03)
    msg, gap = [], []
    for a, f in zip(active, fade, strict=True):
        lengths, values = _runs(np.where(a, f, 0.0))
        msg.append(lengths[values > 0])
        gap.append(lengths[values == 0])
    msg, gap = np.concatenate(msg), np.concatenate(gap)
    assert np.all(msg == ell)  # each message holds one fading value for exactly ell slots
    assert gap.mean() == pytest.approx(1.0 / mu, rel=0.05)  # a gap, when there is one


def test_full_activation_back_to_back():
    rng = np.random.default_rng(2)
    a, f = interferer_power(rng, 500, 10, 1.0, 5)
    assert a.all()
    for row in f:
        lengths, _ = _runs(row)
        assert np.all(lengths == 10)
    assert f.mean() == pytest.approx(1.0, abs=0.15)


def test_mean_inr_laws():
    rng = np.random.default_rng(5)
    agg = np.array([mean_inrs(rng, 5, -10.0, 5.0, "aggregate") for _ in range(20000)])
    assert np.all(agg == agg[:, :1])  # split equally over the N interferers
    tot_db = 10 * np.log10(agg.sum(axis=1))
    assert tot_db.min() >= -10.0 and tot_db.max() <= 5.0
    assert tot_db.mean() == pytest.approx(-2.5, abs=0.1)  # U[-10, 5] dB
    assert tot_db.std() == pytest.approx(15 / math.sqrt(12), rel=0.03)
    lin_mean = (10**0.5 - 10**-1) / (1.5 * math.log(10))  # E[10^(U/10)] ≈ 0.887
    assert agg.sum(axis=1).mean() == pytest.approx(lin_mean, rel=0.02)
    per = np.array([mean_inrs(rng, 5, -10.0, 5.0, "per_interferer") for _ in range(4000)])
    per_db = 10 * np.log10(per)
    assert per_db.min() >= -10.0 and per_db.max() <= 5.0
    assert per_db.mean() == pytest.approx(-2.5, abs=0.15)
    assert per.mean() == pytest.approx(lin_mean, rel=0.03)


@pytest.mark.parametrize(("mode", "scale"), [("aggregate", 1.0), ("per_interferer", 5.0)])
def test_interference_mean_and_gain(mode, scale):
    lin_mean = (10**0.5 - 10**-1) / (1.5 * math.log(10))
    cfg, ch = _channels(4000, episode_slots=20, inr_mode=mode)
    # μ = 1: every interferer active, E|g|² = 1, so E[I_t] = E[aggregate mean INR].
    assert ch.interference.mean() == pytest.approx(scale * lin_mean, rel=0.05)
    assert np.allclose(ch.gain, ch.h2 / (1.0 + ch.interference))
    assert ch.active.shape == (4000, 5, 21)


def test_no_interferers():
    cfg, ch = _channels(3, episode_slots=30, n_interferers=0)
    assert np.array_equal(ch.interference, np.zeros((3, 31)))
    assert np.array_equal(ch.gain, ch.h2)
