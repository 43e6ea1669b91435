"""Actor-only weights: for every learner a seed study can hold (torch SAC, DDPG, TD3, A2C, PPO,
ppo-lstm; SBX SAC, TD3, DDPG), a replay from the actor file equals a replay from model.zip bit
for bit, on real agents trained at a tiny budget."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from linkadapt.envs import ConditionedPolicy, formulation, simulate
from linkadapt.study.agents import ADAPTERS
from linkadapt.study.agents._actor import ACTOR_FILES, actor_bytes, actor_shell, load_actor
from linkadapt.study.agents._registry import ALGORITHMS
from linkadapt.study.agents._sb3 import SB3Policy, load_model
from linkadapt.study.core import LinkadaptError

CFG = formulation("aligned").replace(episode_slots=40)
KINDS = [(a, "sb3") for a in ("sac", "ddpg", "td3", "a2c", "ppo", "ppo-lstm")] + [
    (a, "sbx") for a in ("sac", "td3", "ddpg")]


def _hp(algo: str, backend: str) -> dict:
    hp = dict(ALGORITHMS[algo].aligned, net=[8, 8], backend=backend)
    if algo in ("sac", "td3", "ddpg"):
        hp.update(buffer_size=500, learning_starts=20)
    else:
        hp.update(n_steps=40)
    if algo == "ppo-lstm":
        hp.update(lstm=6, batch_size=40)
    return hp


def _train(algo: str, backend: str, folder, condition=None):
    if backend == "sbx":
        pytest.importorskip("sbx", reason="SBX is not installed (the jax extra)")
    hp = _hp(algo, backend)
    folder.mkdir()
    ADAPTERS["sb3"].train(algo, CFG, 160, 11, hp, {}, folder, condition=condition)
    return hp, folder / "model.zip"


def _replay(policy) -> tuple[dict, list, np.ndarray]:
    r = simulate(policy, CFG, episodes=12, seed=3, record=True)
    return r.summary, r.episodes, r.slots.action


@pytest.mark.parametrize("algo, backend", KINDS, ids=[f"{a}-{b}" for a, b in KINDS])
def test_a_replay_from_the_actor_equals_one_from_model_zip(algo, backend, tmp_path):
    hp, zip_path = _train(algo, backend, tmp_path / "trial")
    model = load_model(algo, zip_path)
    data = actor_bytes(algo, model, "ab" * 32)
    path = tmp_path / ACTOR_FILES[backend]
    path.write_bytes(data)
    assert len(data) < zip_path.stat().st_size / 2  # the critics and optimizers are gone
    actor = load_actor(algo, hp, CFG, path.read_bytes(), path)
    want = _replay(SB3Policy(model))
    got = _replay(SB3Policy(actor))
    np.testing.assert_equal(got, want)  # the summary, every per-episode metric, each action
    untrained = _replay(SB3Policy(actor_shell(algo, hp, CFG)))  # what the file's weights change
    assert not np.array_equal(untrained[2], want[2])
    assert actor_bytes(algo, actor, "ab" * 32) == data  # the same bytes again: idempotent


@pytest.mark.parametrize("backend", ["sb3", "sbx"])
def test_a_conditioned_agent_replays_from_its_actor(backend, tmp_path):
    cond = (1e-3, 0.999, "log")
    hp, zip_path = _train("sac", backend, tmp_path / "agent", condition=cond)
    model = load_model("sac", zip_path)
    path = tmp_path / ACTOR_FILES[backend]
    path.write_bytes(actor_bytes("sac", model))
    actor = load_actor("sac", hp, CFG, path.read_bytes(), path, condition=cond)
    for w1 in (0.01, 0.4):
        want = _replay(ConditionedPolicy(SB3Policy(model), w1, *cond))
        np.testing.assert_equal(_replay(ConditionedPolicy(SB3Policy(actor), w1, *cond)), want)


def test_an_actor_of_another_learner_is_refused_in_one_line(tmp_path):
    hp, zip_path = _train("td3", "sb3", tmp_path / "trial")
    path = tmp_path / "actor.pt"
    path.write_bytes(actor_bytes("td3", load_model("td3", zip_path)))
    with pytest.raises(LinkadaptError, match="not of the stored learner"):
        load_actor("ddpg", hp, CFG, path.read_bytes(), path)
    wider = dataclasses.replace(CFG, obs_prev_action=not CFG.obs_prev_action)
    with pytest.raises(LinkadaptError, match="not of the stored learner"):
        load_actor("td3", hp, wider, path.read_bytes(), path)
    with pytest.raises(LinkadaptError, match="corrupt"):
        load_actor("td3", hp, CFG, path.read_bytes()[:200], path)
