"""Studies of the aligned formulation end to end: every learner trains on its 1-D action, a
saved model is evaluated under the scenario it was trained on, and ``--set`` overrides apply."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

SMALL = ["--formulation", "aligned", "--space", "aligned", "--w1", "0.4", "--trials", "1",
         "--train-episodes", "2", "--test-episodes", "20", "--set", "episode_slots=60",
         "--no-progress"]


# SAC and QL in `make test`; the other four (40 s) in `make test-slow`.
@pytest.mark.parametrize("algo", ["sac", "ql", *(pytest.param(a, marks=pytest.mark.slow)
                                               for a in ("td3", "ddpg", "a2c", "ppo"))])
def test_every_learner_trains_under_the_aligned_formulation(tmp_path, run_cli, algo):
    db = f"sqlite:///{tmp_path / 's.db'}"
    rc, out, err = run_cli("run", "--algo", algo, "--storage", db, "--results",
                           str(tmp_path / "r"), *SMALL)
    assert rc == 0, err
    assert "1/1 complete" in out
    (folder,) = (tmp_path / "r").glob("*/trial-0")
    meta = json.loads((folder / "trial.json").read_text())
    assert meta["scenario"]["reward"] == "aligned" and meta["scenario"]["blocklength"] == "max"
    m = json.loads((folder / "metrics.json").read_text())
    for key in ("power_spread_db", "obs_dependence_db", "constant_policy", "outage_farming",
                "genie_energy_fraction"):
        assert key in m
    # Evaluated alone, under the scenario it was trained on (not the paper's default): the
    # same seeds and episodes give the trial's own figures.
    rc, out, err = run_cli("evaluate", "--model", str(folder), "--episodes", "20",
                           "--steps", "60", "--json")
    assert rc == 0, err
    ev = json.loads(out)
    assert ev["energy_fraction"] == pytest.approx(m["energy_fraction"])
    assert ev["feasible_episode_fraction"] == m["feasible_episode_fraction"]


def test_evaluate_override_equal_to_the_default_is_applied(tmp_path, run_cli):
    """A trial trained with burst_th=4: ``--set burst_th=2`` (the default) must apply."""
    db = f"sqlite:///{tmp_path / 's.db'}"
    rc, out, err = run_cli("run", "--algo", "fbl-la", "--storage", db, "--results",
                           str(tmp_path / "r"), "--trials", "1", "--test-episodes", "30",
                           "--set", "burst_th=4", "--set", "episode_slots=200", "--no-progress")
    assert rc == 0, err
    (folder,) = (tmp_path / "r").glob("*/trial-0")
    own = json.loads(Path(folder, "metrics.json").read_text())

    def f1(*sets: str) -> float:
        args = [x for s in sets for x in ("--set", s)]
        rc, out, err = run_cli("evaluate", "--model", str(folder), "--episodes", "30",
                               "--steps", "200", "--json", *args)
        assert rc == 0, err
        return json.loads(out)["f1"]

    assert f1() == pytest.approx(own["f1"])
    assert f1("burst_th=2") > f1()  # more runs exceed 2 than 4: the override took effect
    assert f1("burst_th=4") == pytest.approx(own["f1"])
