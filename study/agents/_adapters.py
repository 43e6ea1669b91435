"""One adapter per algorithm kind (reference, ql, sb3): train, save, load, policy.

In the manner of SB3's ``BaseAlgorithm``: the trial and ``evaluate --model`` talk to an
adapter, never to an if-chain over kinds. ``AlgoSpec.adapter`` hangs the right one on each
algorithm.
"""

from __future__ import annotations

import json
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from linkadapt.envs import ScenarioConfig, make_reference
from linkadapt.study.core import TrialError

Progress = Callable[[int], None] | None


@dataclass(frozen=True)
class Trained:
    """What training gives: the batched policy, its curve, steps and seconds, and the
    ``--eval-freq`` validation runs ([timesteps, f1, energy, feasible fraction] each)."""

    policy: Any
    curve: list[float]
    steps: int
    seconds: float
    validation: list[list[float]] = field(default_factory=list)


class Adapter:
    """How one kind of algorithm is trained, saved and loaded."""

    kind: ClassVar[str]
    model_file: ClassVar[str]

    def train(self, name: str, cfg: ScenarioConfig, steps: int, seed: int,
              hp: dict[str, Any], params: dict[str, float], folder: Path,
              progress: Progress = None, condition: tuple[float, float, str] | None = None,
              validation: tuple[int, list[int], Any] | None = None) -> Trained:
        """Train from scratch and save the model into ``folder / model_file``.

        ``condition=(low, high, scale)``: train one ω1-conditioned agent
        (envs.OmegaConditioned; scale: envs.W1_SCALES).
        ``validation=(every, seeds, prune)``: run it on those validation episodes every
        ``every`` steps (``--eval-freq``; SB3 learners), asking ``prune`` (``--pruner``; None:
        never) after each run."""
        raise NotImplementedError

    def load(self, name: str, path: Path, scenario: ScenarioConfig, seed: int) -> Any:
        """The batched policy of a saved model (``seed``: the trial's training seed)."""
        raise NotImplementedError


class ReferenceAdapter(Adapter):
    """No training: the model is the reference's parameter."""

    kind, model_file = "reference", "model.json"

    @staticmethod
    def kwargs(name: str, params: dict[str, float], seed: int) -> dict[str, Any]:
        """``ra`` draws its actions from the trial's seed; the others take their parameter."""
        kw: dict[str, Any] = dict(params)
        if name == "ra":
            kw["seed"] = int(seed)
        return kw

    def train(self, name, cfg, steps, seed, hp, params, folder, progress=None,
              condition=None, validation=None) -> Trained:
        policy = make_reference(name, cfg, **self.kwargs(name, params, seed))
        (folder / self.model_file).write_text(json.dumps({"params": params}))
        return Trained(policy, [], 0, 0.0)

    def load(self, name, path, scenario, seed) -> Any:
        params = json.loads(path.read_text())["params"]
        return make_reference(name, scenario, **self.kwargs(name, params, seed))


class QLAdapter(Adapter):
    kind, model_file = "ql", "model.npz"

    def train(self, name, cfg, steps, seed, hp, params, folder, progress=None,
              condition=None, validation=None) -> Trained:
        from linkadapt.envs import InXLinkEnv

        from ._ql import QLearner, ql_kwargs

        if condition is not None:
            raise TrialError("QL has no ω1-conditioned mode (its table has no ω1 axis)")
        try:
            agent = QLearner(**ql_kwargs(cfg, hp, seed))
        except ValueError as e:
            raise TrialError(str(e)) from None
        t0 = time.perf_counter()
        curve = agent.learn(InXLinkEnv(cfg), steps, progress=progress)
        seconds = time.perf_counter() - t0
        agent.save(folder / self.model_file)
        return Trained(agent, curve, steps, seconds)

    def load(self, name, path, scenario, seed) -> Any:
        from ._ql import QLearner

        return QLearner.load(path)


class SB3Adapter(Adapter):
    kind, model_file = "sb3", "model.zip"

    def train(self, name, cfg, steps, seed, hp, params, folder, progress=None,
              condition=None, validation=None) -> Trained:
        from stable_baselines3.common.callbacks import CallbackList
        from stable_baselines3.common.monitor import Monitor

        from linkadapt.envs import InXLinkEnv, OmegaConditioned

        from ._sb3 import (
            SB3Policy,
            StepsCallback,
            ValidationCallback,
            build_model,
            log_interval,
            parameters_finite,
        )

        env = InXLinkEnv(cfg)
        # SB3's standard logs beside the model: monitor.csv (one row per training episode:
        # reward, length, time) and progress.csv (the learner's own losses, as rl-zoo keeps)
        menv = Monitor(OmegaConditioned(env, *condition) if condition is not None else env,
                       filename=str(folder / "monitor.csv"))
        menv.reset(seed=seed)
        model = build_model(name, menv, hp, seed, steps, log_folder=folder)
        t0 = time.perf_counter()
        callbacks = [StepsCallback(progress)] if progress is not None else []
        val = None
        if validation is not None:  # (every, seeds, prune or None): --eval-freq, --pruner
            val = ValidationCallback(cfg, validation[1], validation[0], folder,
                                     prune=validation[2])
            callbacks.append(val)
        try:
            model.learn(total_timesteps=steps, progress_bar=False,
                        log_interval=log_interval(model, steps, cfg.episode_slots),
                        callback=CallbackList(callbacks) if callbacks else None)
        finally:
            menv.close()
            model.logger.close()
        seconds = time.perf_counter() - t0
        if not parameters_finite(model):
            raise TrialError(f"{name} diverged: non-finite policy parameters")
        rewards, lengths = menv.get_episode_rewards(), menv.get_episode_lengths()
        curve = [r / n for r, n in zip(rewards, lengths, strict=True)]
        model.save(str(folder / self.model_file))
        if model.device.type != "cpu":  # the test phase runs on the CPU, as a reload would
            from ._sb3 import load_model

            model = load_model(name, folder / self.model_file)
        return Trained(SB3Policy(model), curve, model.num_timesteps, seconds,
                       val.runs if val is not None else [])

    def load(self, name, path, scenario, seed) -> Any:
        from ._sb3 import SB3Policy, load_model

        if not zipfile.is_zipfile(path):
            raise ValueError("not a zip archive")
        return SB3Policy(load_model(name, path))


ADAPTERS: dict[str, Adapter] = {a.kind: a for a in (ReferenceAdapter(), QLAdapter(),
                                                     SB3Adapter())}
MODEL_FILES: dict[str, str] = {k: a.model_file for k, a in ADAPTERS.items()}
