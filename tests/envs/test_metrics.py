"""docs/model.md §2 metrics on hand-made outage sequences."""

import numpy as np
import pytest

from linkadapt.envs import ScenarioConfig, summarize
from linkadapt.envs import metrics as mx

# Two episodes of 10 slots; 1 = outage.
OUT = np.array(
    [
        [0, 1, 1, 1, 0, 0, 1, 0, 1, 1],
        [0, 0, 0, 0, 0, 0, 0, 0, 0, 1],
    ],
    dtype=bool,
)
RUN = np.array(
    [
        [0, 1, 2, 3, 0, 0, 1, 0, 1, 2],
        [0, 0, 0, 0, 0, 0, 0, 0, 0, 1],
    ]
)


def test_run_lengths():
    assert np.array_equal(mx.run_lengths_from_outage(OUT), RUN)
    # Runs never continue across episodes: episode 2 starts at 0 although episode 1 ended in 2.
    assert mx.run_lengths_from_outage(OUT)[1, 0] == 0
    assert np.array_equal(mx.run_lengths_from_outage(np.ones((1, 4), bool)), [[1, 2, 3, 4]])


def test_bursts_and_histogram():
    assert sorted(mx.burst_lengths(RUN).tolist()) == [1, 1, 2, 3]
    assert mx.burst_histogram(RUN).tolist() == [0, 2, 1, 1]
    assert mx.burst_histogram(np.zeros((2, 5), int)).tolist() == [0]
    assert mx.max_consecutive_outages(RUN) == 3


def test_f1_availability_feasible_p90():
    assert mx.f1(RUN, 2) == pytest.approx(1 / 20)  # only C = 3 exceeds L_th = 2
    assert mx.f1(RUN, 1) == pytest.approx(3 / 20)
    assert mx.f1(RUN, 0) == pytest.approx(7 / 20)
    avail = mx.availability(OUT)
    assert avail.tolist() == pytest.approx([0.4, 0.9])
    assert mx.feasible_episode_fraction(avail, 0.9) == 0.5
    assert mx.feasible_episode_fraction(avail, 0.95) == 0.0
    assert mx.feasible_episode_fraction(np.array([0.98, 0.97999]), 0.98) == 0.5
    un = 1 - np.array([1.0, 0.99, 0.98, 0.97, 0.9, 0.99, 1.0, 1.0, 0.95, 0.96])
    assert mx.unavailability_p90(1 - un) == pytest.approx(np.percentile(un, 90))
    assert mx.unavailability_p90(1 - un) == pytest.approx(0.055)
    assert mx.energy_fraction(np.array([[100.0, 50.0]]), 100.0) == 0.75
    assert mx.mean_reward(np.array([[1.0, 3.0], [0.0, -1.0]])).tolist() == [2.0, -0.5]


def test_summarize_on_hand_made_run():
    cfg = ScenarioConfig(episode_slots=10, availability_th=0.9, feasible_fraction=0.5)
    energy = np.full(OUT.shape, cfg.e_max / 4)
    reward = np.arange(20.0).reshape(2, 10)
    res = summarize(cfg, OUT, RUN, energy, reward, [3, 4])
    s = res.summary
    assert s["f1"] == pytest.approx(0.05) and s["f1_slots"] == 1
    assert s["feasible_episode_fraction"] == 0.5 and s["feasible"] is True
    assert s["mean_unavailability"] == pytest.approx(0.35)
    assert s["unavailability_p90"] == pytest.approx(np.percentile([0.6, 0.1], 90))
    assert s["max_consecutive_outages"] == 3
    assert s["energy_fraction"] == pytest.approx(0.25)
    assert s["mean_reward"] == pytest.approx(9.5)
    assert res.bursts.tolist() == [0, 2, 1, 1]
    assert res.episodes["max_consecutive_outages"].tolist() == [3, 1]
    assert res.episodes["seed"].tolist() == [3, 4]
