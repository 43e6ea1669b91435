"""``--backend sbx``: SBX's (JAX) SAC, TD3 and DDPG through the same study, saved-model,
evaluate and test-phase paths as the torch learners (issue "a third of today's cost")."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from linkadapt.envs import InXLinkEnv, ScenarioConfig, formulation, simulate
from linkadapt.study.agents._registry import ALGORITHMS
from linkadapt.study.agents._sb3 import (
    PredictPolicy,
    SB3Policy,
    build_model,
    load_model,
    model_backend,
    parameters_finite,
)
from linkadapt.study.storage import trial_attrs

pytest.importorskip("sbx", reason="SBX is not installed (the jax extra, in the test extra)")

ALIGNED = formulation("aligned")


def _model(algo: str, backend: str, cfg: ScenarioConfig = ALIGNED):
    hp = dict(ALGORITHMS[algo].aligned, net=[8, 8], buffer_size=1000, backend=backend)
    return build_model(algo, InXLinkEnv(cfg), hp, seed=3, total_steps=64)


@pytest.mark.parametrize("algo", ["sac", "td3", "ddpg"])
def test_sbx_model_acts_as_predict_and_round_trips(algo, tmp_path):
    model = _model(algo, "sbx")
    assert type(model).__module__.startswith("sbx.")
    obs = np.random.default_rng(1).uniform(-1, 1, (300, ALIGNED.obs_dim)).astype(np.float32)
    pol = SB3Policy(model)
    pol.reset(300)
    fast = pol.act(obs)
    want, _ = model.predict(obs, deterministic=True)
    assert fast.shape == (300, ALIGNED.action_dim)
    np.testing.assert_array_equal(fast, want)
    assert len(np.unique(fast)) > 100  # an untrained net still moves with its input
    path = tmp_path / "model.zip"
    model.save(str(path))
    assert model_backend(path) == "sbx"
    again = load_model(algo, path)
    assert type(again) is type(model)
    np.testing.assert_array_equal(again.predict(obs, deterministic=True)[0], want)
    # the torch model of the same learner says so too
    torch_path = tmp_path / "torch.zip"
    _model(algo, "sb3").save(str(torch_path))
    assert model_backend(torch_path) == "sb3"


def test_a_whole_test_phase_equals_predict():
    cfg = ALIGNED.replace(episode_slots=40)
    model = _model("sac", "sbx", cfg)
    a = simulate(SB3Policy(model), cfg, episodes=12, seed=2, record=True)
    b = simulate(PredictPolicy(model), cfg, episodes=12, seed=2, record=True)
    assert a.summary == b.summary
    np.testing.assert_array_equal(a.slots.action, b.slots.action)


def test_non_finite_jax_weights_are_seen():
    """SBX keeps its weights in JAX train states, not torch parameters: the divergence check
    must look there (an empty list of torch parameters would pass anything)."""
    import jax

    model = _model("sac", "sbx")
    assert parameters_finite(model)
    st = model.policy.actor_state
    leaves, tree = jax.tree_util.tree_flatten(st.params)
    leaves[0] = leaves[0] * np.nan
    model.policy.actor_state = st.replace(params=jax.tree_util.tree_unflatten(tree, leaves))
    assert not parameters_finite(model)


def _args(db: str, res: Path, name: str, *extra: str) -> list[str]:
    return ["run", "--algo", "sac", "--backend", "sbx", "--formulation", "aligned", "--space",
            "aligned", "--storage", db, "--study", name, "--results", str(res), "--trials", "1",
            "--train-episodes", "2", "--test-episodes", "6", "--set", "episode_slots=100",
            "--no-progress", *extra]


def test_study_evaluate_and_resume_lock(tmp_path, study_name, run_cli, load_trials):
    db, res = f"sqlite:///{tmp_path / 's.db'}", tmp_path / "res"
    rc, out, err = run_cli(*_args(db, res, study_name))
    assert rc == 0, err
    (t,) = load_trials(db, study_name)
    folder = Path(trial_attrs(t)["artifact_dir"])
    meta = json.loads((folder / "trial.json").read_text())
    assert meta["hyperparameters"]["backend"] == "sbx"
    assert model_backend(folder / "model.zip") == "sbx"
    m = json.loads((folder / "metrics.json").read_text())
    rc, out, err = run_cli("evaluate", "--model", str(folder), "--episodes", "6", "--steps",
                           "100", "--json")
    assert rc == 0, err
    ev = json.loads(out)
    for key in ("energy_fraction", "f1", "feasible_episode_fraction"):
        assert ev[key] == pytest.approx(m[key], rel=1e-12)
    # the backend is locked: a resume with the torch one is refused in one line, costing nothing
    args = _args(db, res, study_name)
    args[args.index("sbx")] = "sb3"
    args[args.index("--trials") + 1] = "2"
    rc, out, err = run_cli(*args)
    assert rc == 2 and "backend (sbx -> sb3)" in err and "Traceback" not in err, err
    assert len(load_trials(db, study_name)) == 1


@pytest.mark.parametrize("extra, message", [
    (("--algo", "ppo"), "implements sac, td3, ddpg, not 'ppo'"),
    (("--backend", "jax"), "unknown --backend 'jax' (choose from sb3, sbx)"),
])
def test_refused(tmp_path, run_cli, extra, message):
    rc, out, err = run_cli("run", "--backend", "sbx", "--storage",
                           f"sqlite:///{tmp_path / 's.db'}", *extra)
    assert rc == 2 and message in err and "Traceback" not in err, err
    assert not (tmp_path / "s.db").exists()
