"""The outer loop's samplers: ``qmc`` fills the ω1 range (no near-duplicates, in the agent's
own scale) and depends only on (seed, trial number), like ``random``."""

from __future__ import annotations

import numpy as np
import optuna
import pytest

from linkadapt.study.run._sampling import make_sampler, van_der_corput


def _points(name: str, n: int, seed: int = 0, log: bool = False) -> np.ndarray:
    study = optuna.create_study(sampler=make_sampler(name, seed))
    study.optimize(lambda t: t.suggest_float("w1", 1e-3, 1 - 1e-3, log=log), n_trials=n)
    return np.array([t.params["w1"] for t in study.trials])


def test_van_der_corput_by_hand():
    assert [van_der_corput(n) for n in range(6)] == [0.0, 0.5, 0.25, 0.75, 0.125, 0.625]


@pytest.mark.parametrize("n", [5, 20, 37])
def test_qmc_points_fill_the_range_without_near_duplicates(n):
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    x = np.sort(_points("qmc", n))
    gaps = np.diff(x)
    mean = (1 - 2e-3) / n
    assert gaps.min() >= 0.5 * mean  # no two closer than half the mean spacing
    assert gaps.max() <= 2.1 * mean  # and no hole wider than about twice it
    r = np.sort(_points("random", n))
    assert np.diff(r).min() < 0.5 * mean  # random draws do leave near-duplicates


def test_qmc_is_a_function_of_seed_and_trial_number_and_log_where_asked():
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    assert np.array_equal(_points("qmc", 8, seed=3), _points("qmc", 8, seed=3))
    assert not np.array_equal(_points("qmc", 8, seed=3), _points("qmc", 8, seed=4))
    u = np.sort(np.log(_points("qmc", 20, log=True)))
    mean = (np.log(1 - 1e-3) - np.log(1e-3)) / 20
    assert np.diff(u).min() >= 0.5 * mean  # evenly spread in log ω1
