"""Wilson interval and f1 upper bound against hand values."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from linkadapt.analysis import add_intervals, f1_upper_bound, wilson_interval


def test_wilson_hand_values() -> None:
    lo, hi = wilson_interval(9, 10)
    assert float(lo) == pytest.approx(0.5958, abs=1e-4)
    assert float(hi) == pytest.approx(0.9821, abs=1e-4)
    lo, hi = wilson_interval(0, 10)
    assert float(lo) == 0.0 and float(hi) == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(10, 10)
    assert float(lo) == pytest.approx(0.7225, abs=1e-4) and float(hi) == 1.0
    lo, hi = wilson_interval(50, 100)
    assert float(lo) == pytest.approx(0.4038, abs=1e-4)
    assert float(hi) == pytest.approx(0.5962, abs=1e-4)


def test_wilson_vectorised_and_invalid_n() -> None:
    lo, hi = wilson_interval(np.array([1, 2]), np.array([0, np.nan]))
    assert np.isnan(lo).all() and np.isnan(hi).all()


def test_f1_upper_bound_hand_values() -> None:
    # Zero counts: 1 − α^(1/n), close to the rule of three 3/n.
    assert float(f1_upper_bound(0, 1000)) == pytest.approx(1 - 0.05 ** (1 / 1000))
    assert float(f1_upper_bound(0, 1000)) == pytest.approx(0.0029912, abs=1e-7)
    assert float(f1_upper_bound(0, 500_000)) == pytest.approx(3 / 500_000, rel=2e-3)
    # Exact one-sided Clopper–Pearson: 1 of 10 → 0.3942; 10 of 10 → 1.
    assert float(f1_upper_bound(1, 10)) == pytest.approx(0.3942, abs=1e-4)
    assert float(f1_upper_bound(10, 10)) == 1.0
    assert np.isnan(f1_upper_bound(0, 0))


def test_add_intervals_columns() -> None:
    df = pd.DataFrame({
        "f1": [0.0, 0.001, np.nan],
        "f1_slots": [0, 5, np.nan],
        "test_episodes": [10, 10, np.nan],
        "test_slots_per_episode": [100, 500, np.nan],
        "feasible_episode_fraction": [0.9, 1.0, np.nan],
    })  # fmt: skip
    out = add_intervals(df)
    assert out["f1_ucb"].iloc[0] == pytest.approx(1 - 0.05 ** (1 / 1000))
    assert out["f1_ucb"].iloc[1] > 0.001
    assert out["feasible_frac_low"].iloc[0] == pytest.approx(0.5958, abs=1e-4)
    assert out["feasible_frac_high"].iloc[1] == 1.0
    assert out[["f1_ucb", "feasible_frac_low", "feasible_frac_high"]].iloc[2].isna().all()
    # f1_slots recovered from f1·E·S when absent.
    alt = add_intervals(df.drop(columns="f1_slots"))
    np.testing.assert_allclose(alt["f1_ucb"].iloc[:2], out["f1_ucb"].iloc[:2])
