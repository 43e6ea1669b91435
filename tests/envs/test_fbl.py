"""FBL kernel (docs/model.md §1, outage) against hand-computed values and its numerics."""

import math

import numpy as np
import pytest

from linkadapt.envs import outage_probability, required_sinr, required_sinr_table


def _db(x):
    return 10.0 * math.log10(float(x))


def _eps_by_hand(rho: float, m: int, b: int, paper: bool = False) -> float:
    c = math.log2(1.0 + rho)
    v = math.log2(math.e) ** 2 * (1.0 - (1.0 + rho) ** -2)
    x = (c - b / m) / math.sqrt(v / m)
    if paper:
        x *= math.log(2.0)
    return 0.5 * math.erfc(x / math.sqrt(2.0))


def test_required_sinr_matches_spec_values():
    assert _db(required_sinr(1e-5, 1000, 50, "normal")) == pytest.approx(-10.30, abs=0.01)
    assert _db(required_sinr(1e-5, 1000, 50, "paper")) == pytest.approx(-8.69, abs=0.01)


@pytest.mark.parametrize(("rho", "m", "paper"), [(0.5, 200, False), (0.1, 1000, False),
                                                 (2.0, 100, True), (0.08, 1000, True)])
def test_outage_matches_erfc_by_hand(rho, m, paper):
    want = _eps_by_hand(rho, m, 50, paper)
    got = float(outage_probability(rho, m, 50, "paper" if paper else "normal"))
    assert got == pytest.approx(want, rel=1e-9)
    assert 1e-12 < want < 1.0  # a non-trivial point in the tail


def test_hand_value_at_one_point():
    # ρ = 1 (0 dB), m = 100, b = 50: C = 1 bit, V = (log2 e)²·3/4, x = 0.5/sqrt(V/100).
    v = (1.0 / math.log(2.0)) ** 2 * 0.75
    x = 0.5 / math.sqrt(v / 100.0)
    assert x == pytest.approx(5 * math.log(2) / math.sqrt(0.75)) == pytest.approx(4.00189, abs=1e-5)
    assert float(outage_probability(1.0, 100)) == pytest.approx(0.5 * math.erfc(x / math.sqrt(2)))
    assert float(outage_probability(1.0, 100)) == pytest.approx(3.1420e-5, rel=1e-4)


def test_nonpositive_sinr_is_certain_outage():
    eps = outage_probability(np.array([0.0, -1e-3, -5.0, -np.inf]), 500)
    assert np.array_equal(eps, np.ones(4))


def test_monotone_in_sinr_and_blocklength():
    rho = np.logspace(-3, 2, 400)
    for f in ("normal", "paper"):
        e = outage_probability(rho, 300, 50, f)
        assert np.all(np.diff(e) <= 0) and e[0] > 0.99 and e[-1] < 1e-100
        em = outage_probability(0.3, np.arange(50, 1001), 50, f)
        assert np.all(np.diff(em) <= 0) and em[0] > em[-1]


def test_extreme_arguments_are_finite_and_in_range():
    with np.errstate(all="raise"):  # no overflow, division by zero or invalid operation
        tiny = outage_probability(np.array([1e-12, 1e-100, 1e-300, 5e-324]), 1000)
        huge = outage_probability(np.array([1e8, 1e300, np.inf]), 1000)
        long_ = outage_probability(1e-12, 1e9)
    assert np.all(np.isfinite(tiny)) and np.all(tiny <= 1.0) and np.all(tiny > 0.99)
    assert np.array_equal(huge, np.zeros(3))
    assert 0.0 <= float(long_) <= 1.0
    # Accurate small tails, not a wrong 0: ε at a moderate SINR is tiny but resolved.
    deep = float(outage_probability(1.0, 1000))
    assert 0.0 < deep < 1e-30
    assert deep == pytest.approx(_eps_by_hand(1.0, 1000, 50), rel=1e-8)


def test_required_sinr_round_trip():
    m = np.array([50, 51, 100, 333, 1000])
    for f in ("normal", "paper"):
        for eps in (1e-3, 1e-5, 1e-9):
            rho = required_sinr(eps, m, 50, f)
            assert np.all(outage_probability(rho, m, 50, f) <= eps)
            assert np.all(outage_probability(rho * (1 - 1e-6), m, 50, f) > eps)


def test_required_sinr_table_decreasing_and_consistent():
    t = required_sinr_table(1e-5, 50, 1000)
    assert t.shape == (951,) and np.all(np.diff(t) < 0)
    assert t[-1] == required_sinr(1e-5, 1000)
    with pytest.raises(ValueError):
        required_sinr(1.5, 100)
    with pytest.raises(ValueError):
        outage_probability(1.0, 100, 50, "bogus")
