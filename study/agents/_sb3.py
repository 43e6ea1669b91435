"""stable-baselines3 learners with the paper's Table I networks, and their batched policy."""

from __future__ import annotations

import contextlib
import io
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from sb3_contrib import RecurrentPPO
from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger, make_output_format
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from linkadapt.study.core import PrunedTraining

SB3_CLASSES: dict[str, type[BaseAlgorithm]] = {
    "sac": SAC, "ddpg": DDPG, "td3": TD3, "a2c": A2C, "ppo": PPO, "ppo-lstm": RecurrentPPO,
}
#: One XLA CPU thread per worker process, as one torch thread (set before JAX starts).
_XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


def sbx_classes() -> dict[str, type[BaseAlgorithm]]:
    """SBX's classes of ``SBX_LEARNERS``, imported on first use (JAX costs 1-2 s to import).

    Raises LinkadaptError (one line, with the install command) when SBX is missing: a model
    file of SBX's is then not damaged, only unreadable here.
    """
    import os
    import sys

    from linkadapt.study.core import LinkadaptError

    if "jax" not in sys.modules:
        os.environ.setdefault("XLA_FLAGS", _XLA_ONE_THREAD)
    try:
        import sbx
    except ImportError:
        raise LinkadaptError("this needs SBX (JAX), for --backend sbx and its models: pip "
                             "install 'linkadapt[jax]'") from None
    return {"sac": sbx.SAC, "td3": sbx.TD3, "ddpg": sbx.DDPG}


def model_backend(path: Path | io.BufferedIOBase) -> str:
    """The backend a saved model was trained with, read from its own zip (the module of its
    policy class in SB3's ``data`` file): a model file says what it is."""
    import json
    import zipfile

    with zipfile.ZipFile(path) as z:
        data = json.loads(z.read("data"))
    if isinstance(path, io.IOBase):
        path.seek(0)
    module = str(data.get("policy_class", {}).get("__module__", ""))
    return "sbx" if module.split(".")[0] == "sbx" else "sb3"


#: The SB3 policy name of each learner (sb3-contrib's recurrent policy for ppo-lstm).
POLICY_NAMES = {name: "MlpLstmPolicy" if name == "ppo-lstm" else "MlpPolicy"
                for name in SB3_CLASSES}


class SharedMlp(BaseFeaturesExtractor):
    """Hidden layers shared by actor and critic (Table I, "Shared" for A2C and PPO).

    SB3 ≥ 1.8 no longer shares ``net_arch`` layers, so the shared MLP is the features extractor
    (shared between policy and value) followed by linear action and value heads.
    """

    def __init__(self, observation_space: gym.Space, net: tuple[int, ...] = (64, 64)) -> None:
        super().__init__(observation_space, features_dim=net[-1])
        layers: list[torch.nn.Module] = []
        width = int(np.prod(observation_space.shape))
        for n in net:
            layers += [torch.nn.Linear(width, n), torch.nn.ReLU()]
            width = n
        self.mlp = torch.nn.Sequential(*layers)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mlp(obs)


def build_model(
    algo: str, env: gym.Env, hp: dict[str, Any], seed: int, total_steps: int,
    log_folder: Path | None = None,
) -> BaseAlgorithm:
    """An untrained SB3 model of ``algo`` on ``env`` with hyperparameters ``hp`` (see _registry).

    ``log_folder``: SB3's logger writes its ``progress.csv`` there (else nowhere); ``hp``'s
    ``tensorboard_log`` (not a hyperparameter: never stored) is the run's TensorBoard folder.
    """
    hp = dict(hp)
    net = list(hp.pop("net"))
    tensorboard = hp.pop("tensorboard_log", None)
    backend = hp.pop("backend", "sb3")
    if hp.pop("ent_auto", False):  # SAC's automatic entropy tuning (--space tune samples it)
        hp["ent_coef"] = "auto"
    if backend == "sbx":
        return _with_logger(_build_sbx(algo, env, hp, net, seed, total_steps), log_folder,
                            tensorboard)
    kw: dict[str, Any] = {"seed": seed, "device": "cpu", "verbose": 0}
    if algo == "ppo-lstm":
        # observation -> LSTM(lstm) -> MLP(net) -> heads, one LSTM for the actor and one for
        # the critic (sb3-contrib's defaults); rollouts cut into sequences at episode starts
        n_steps = int(min(hp.pop("n_steps", 128), max(total_steps, 8)))
        kw["n_steps"] = n_steps
        kw["batch_size"] = min(int(hp.pop("batch_size", 128)), n_steps)
        kw["policy_kwargs"] = {"lstm_hidden_size": int(hp.pop("lstm", 64)),
                               "net_arch": {"pi": net, "vf": net},
                               "activation_fn": torch.nn.ReLU}
    elif algo in ("a2c", "ppo"):
        kw["policy_kwargs"] = {
            "features_extractor_class": SharedMlp,
            "features_extractor_kwargs": {"net": tuple(net)},
            "share_features_extractor": True,
            "net_arch": [],
            "activation_fn": torch.nn.ReLU,
        }
        if algo == "ppo":
            # A rollout longer than the whole budget would overshoot it; keep batches dividing.
            n_steps = int(min(hp.pop("n_steps", 2048), max(total_steps, 8)))
            kw["n_steps"] = n_steps
            kw["batch_size"] = min(64, n_steps)
    else:
        kw["policy_kwargs"] = {"net_arch": {"pi": net, "qf": net}, "activation_fn": torch.nn.ReLU}
        kw.update(_off_policy_kwargs(env, hp, total_steps))
    kw.update(hp)
    if "learning_starts" in kw:  # a tiny budget still learns from a tenth of its steps
        kw["learning_starts"] = min(int(kw["learning_starts"]), max(total_steps // 10, 1))
    return _with_logger(SB3_CLASSES[algo](POLICY_NAMES[algo], env, **kw), log_folder, tensorboard)


def _off_policy_kwargs(env: gym.Env, hp: dict[str, Any], total_steps: int) -> dict[str, Any]:
    """learning_starts and action noise of an off-policy learner, either backend."""
    kw: dict[str, Any] = {"learning_starts": min(100, max(total_steps // 10, 1))}
    sigma = hp.pop("action_noise", None)
    if sigma is not None:
        dims = int(np.prod(env.action_space.shape))  # 2, or 1 under blocklength='max'
        kw["action_noise"] = NormalActionNoise(np.zeros(dims), sigma * np.ones(dims))
    return kw


def _build_sbx(algo: str, env: gym.Env, hp: dict[str, Any], net: list[int], seed: int,
               total_steps: int) -> BaseAlgorithm:
    """The SBX (JAX) model of ``algo``: the same networks (ReLU MLPs ``net`` for actor and
    critics), the same settings and noise as the torch one."""
    cls = sbx_classes()[algo]
    hp.pop("device", None)  # JAX places arrays itself (the CPU here)
    kw: dict[str, Any] = {"seed": seed, "verbose": 0,
                          "policy_kwargs": {"net_arch": {"pi": net, "qf": net}}}
    kw.update(_off_policy_kwargs(env, hp, total_steps))
    kw.update(hp)
    kw["learning_starts"] = min(int(kw["learning_starts"]), max(total_steps // 10, 1))
    return cls("MlpPolicy", env, **kw)


def _with_logger(model: BaseAlgorithm, log_folder: Path | None, tensorboard: str | None
                 ) -> BaseAlgorithm:
    """``model`` logging through one SB3 logger to its ``progress.csv`` in ``log_folder`` and,
    with ``tensorboard``, to that TensorBoard run too: the same rows in both (SB3's own
    ``tensorboard_log`` would name the run ``PPO_1`` and write no CSV). Without a logger of
    its own, every learn() makes an empty tempdir/SB3-<time> folder (logger.configure)."""
    formats = [make_output_format("csv", str(log_folder))] if log_folder else []
    if tensorboard is not None:
        formats.append(make_output_format("tensorboard", tensorboard))
    model.set_logger(Logger(folder=str(log_folder) if log_folder else None,
                            output_formats=formats))
    return model


def log_interval(model: BaseAlgorithm, total_steps: int, episode_slots: int,
                 rows: int = 20) -> int:
    """SB3's ``learn(log_interval=...)`` for about ``rows`` rows of ``progress.csv`` whatever
    the budget: SB3 logs every ``log_interval`` episodes (off-policy) or rollouts (on-policy),
    by default 4 episodes or 100 rollouts, so a budget of 2 episodes wrote no row."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    per = model.n_steps * model.n_envs if isinstance(model, OnPolicyAlgorithm) else episode_slots
    return max(total_steps // max(per, 1) // rows, 1)


def _deterministic_forward(policy: BasePolicy) -> Callable[[torch.Tensor], torch.Tensor] | None:
    """The deterministic action of ``policy`` as a plain forward of its actor, or None.

    The same modules in the same order as ``policy._predict(obs, deterministic=True)`` — without
    the distribution objects, the observation copy and the checks around them — for the
    policies built here: SAC (tanh of the actor mean), TD3/DDPG (the actor net ends in tanh)
    and A2C/PPO (the Gaussian mean of the action net). Observations must be a float32 Box that
    ``preprocess_obs`` leaves unchanged. None for anything else (gSDE, discrete actions, …).
    """
    from gymnasium import spaces
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.preprocessing import is_image_space
    from stable_baselines3.sac.policies import SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    space = policy.observation_space
    if not isinstance(space, spaces.Box) or space.dtype != np.float32 or is_image_space(space):
        return None
    if not isinstance(policy.action_space, spaces.Box):
        return None
    if isinstance(policy, SACPolicy) and not policy.actor.use_sde:
        actor = policy.actor
        fe, latent, mu = actor.features_extractor, actor.latent_pi, actor.mu
        return lambda x: torch.tanh(mu(latent(fe(x))))
    if isinstance(policy, TD3Policy):  # DDPG too
        actor = policy.actor
        fe, mu = actor.features_extractor, actor.mu
        return lambda x: mu(fe(x))
    if (isinstance(policy, ActorCriticPolicy) and not policy.use_sde
            and type(policy.action_dist) is DiagGaussianDistribution):
        fe, mlp, head = policy.pi_features_extractor, policy.mlp_extractor, policy.action_net
        return lambda x: head(mlp.forward_actor(fe(x)))
    return None


@contextlib.contextmanager
def one_torch_thread() -> Iterator[None]:
    """Run the block on one torch thread, then restore the process's count.

    A policy's actions must not depend on the process it runs in: MKL's float32 GEMM sums in
    another order on two threads than on one on some CPUs (seen on an AMD EPYC: a trial's
    energy and a standalone ``evaluate`` of its model apart by 2e-9, relative), and the trial
    workers run on one thread (``_worker``), as every evaluation here does then."""
    before = torch.get_num_threads()
    if before != 1:
        torch.set_num_threads(1)
    try:
        yield
    finally:
        if before != 1:
            torch.set_num_threads(before)


class PredictPolicy:
    """The batched policy through ``model.predict``: the reference the fast path must equal."""

    oracle = False

    def __init__(self, model: BaseAlgorithm) -> None:
        self.model = model

    def reset(self, n: int) -> None:
        pass

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        with one_torch_thread():
            return self.model.predict(obs, deterministic=True)[0]


class SB3Policy:
    """Deterministic actions of a trained SB3 model on a batch of observations (B, obs_dim).

    ``act`` equals ``model.predict(obs, deterministic=True)[0]`` (same modules, same float32
    arithmetic, tested) but runs the actor directly on a float32 tensor sharing the
    observation's memory, under ``torch.inference_mode``, then rescales (squashed policies) or
    clips exactly as ``predict`` does. Policies without a direct forward use ``predict``.

    A recurrent policy (ppo-lstm) goes through ``predict`` with its LSTM state: one state per
    episode of the batch, zero and flagged as an episode start after ``reset``, carried from
    slot to slot (the batch's episodes run in lockstep, so one flag serves them all).
    """

    oracle = False

    def __init__(self, model: BaseAlgorithm) -> None:
        self.model = model
        policy = model.policy
        self._recurrent = hasattr(policy, "lstm_hidden_state_shape")
        self._state: tuple[np.ndarray, ...] | None = None
        self._start = np.ones(0, dtype=bool)
        self._forward = None if self._recurrent else _deterministic_forward(policy)
        self._obs_shape = tuple(policy.observation_space.shape)
        self._act_shape = tuple(policy.action_space.shape)
        self._squash = bool(policy.squash_output)
        self._low, self._high = policy.action_space.low, policy.action_space.high
        self._span = self._high - self._low

    def reset(self, n: int) -> None:
        self.model.policy.set_training_mode(False)  # as predict does (no dropout/batch norm)
        self._state, self._start = None, np.ones(n, dtype=bool)

    def act(self, obs: np.ndarray, gain: np.ndarray | None = None) -> np.ndarray:
        with one_torch_thread():
            return self._act(obs)

    def _act(self, obs: np.ndarray) -> np.ndarray:
        if self._recurrent:
            action, self._state = self.model.predict(
                obs, state=self._state, episode_start=self._start, deterministic=True)
            self._start = np.zeros(len(obs), dtype=bool)
            return action
        if self._forward is None:
            action, _ = self.model.predict(obs, deterministic=True)
            return action
        x = np.ascontiguousarray(obs, dtype=np.float32).reshape((-1, *self._obs_shape))
        device = self.model.device  # a model trained with --device cuda validates there
        with torch.inference_mode():
            t = torch.from_numpy(x)
            a = self._forward(t if device.type == "cpu" else t.to(device))
        a = a.cpu().numpy().reshape((-1, *self._act_shape))
        if self._squash:  # BasePolicy.unscale_action
            return self._low + (0.5 * (a + 1.0) * self._span)
        return np.clip(a, self._low, self._high)


class StepsCallback(BaseCallback):
    """Report ``num_timesteps`` to ``progress`` every ``every`` steps (the study's bar)."""

    def __init__(self, progress: Callable[[int], None], every: int = 256) -> None:
        super().__init__()
        self.progress, self.every = progress, every

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            self.progress(self.num_timesteps)
        return True


class ValidationCallback(BaseCallback):
    """SB3's ``EvalCallback`` on linkadapt's metrics: every ``every`` training steps the
    deterministic policy runs on fixed validation episodes (``seeds``, of their own stream,
    never the test seeds) through the batched simulator. Each run is a row of
    ``evaluations.csv``; the model with the best validation reward so far is kept as
    ``best_model.zip``. Training itself is untouched (no RNG of it is drawn from), and the
    trial is still tested on its final model, as the paper's Algorithm 1 does.

    ``prune(step, (f1, energy, feasible fraction)) -> bool`` (``--pruner``) is asked after each
    run; when it says so, training stops by ``PrunedTraining`` with the runs so far. ``runs``
    holds every run as [timesteps, f1, energy, feasible fraction]: the trial stores them."""

    COLUMNS = ("timesteps", "mean_reward", "energy_fraction", "f1", "feasible_episode_fraction")

    def __init__(self, cfg: Any, seeds: list[int], every: int, folder: Path,
                 prune: Any = None) -> None:
        super().__init__()
        self.cfg, self.seeds, self.every, self.folder = cfg, list(seeds), int(every), folder
        self.prune = prune
        self.best = -np.inf
        self.runs: list[list[float]] = []
        (folder / "evaluations.csv").write_text(",".join(self.COLUMNS) + "\n")

    def _on_step(self) -> bool:
        if self.n_calls % self.every:
            return True
        from linkadapt.envs import simulate

        s = simulate(SB3Policy(self.model), self.cfg, seeds=self.seeds).summary
        row = {"timesteps": self.num_timesteps, **{k: s[k] for k in self.COLUMNS[1:]}}
        with open(self.folder / "evaluations.csv", "a") as f:
            f.write(",".join(str(row[k]) for k in self.COLUMNS) + "\n")
        if s["mean_reward"] > self.best:
            self.best = float(s["mean_reward"])
            self.model.save(str(self.folder / "best_model.zip"))
        point = [float(s["f1"]), float(s["energy_fraction"]),
                 float(s["feasible_episode_fraction"])]
        self.runs.append([int(self.num_timesteps), *point])
        if self.prune is not None and self.prune(int(self.num_timesteps), point):
            raise PrunedTraining(int(self.num_timesteps), self.runs)
        return True


def parameters_finite(model: BaseAlgorithm) -> bool:
    """Every weight of the policy is finite (an SBX policy holds its weights in JAX train
    states, not in torch parameters: those are checked, never an empty list)."""
    states = [getattr(model.policy, n) for n in ("actor_state", "qf_state", "vf_state")
              if getattr(model.policy, n, None) is not None]
    if states:
        import jax

        leaves = [x for st in states for x in jax.tree_util.tree_leaves(st.params)]
        return bool(leaves) and all(bool(np.isfinite(np.asarray(x)).all()) for x in leaves)
    return all(bool(torch.isfinite(p).all()) for p in model.policy.parameters())


def load_model(algo: str, path: Path | io.BufferedIOBase) -> BaseAlgorithm:
    """A saved model, from a path or from the bytes of one (SB3 takes either), with the class
    of the backend that trained it (read from the file)."""
    src = path if isinstance(path, io.IOBase) else str(path)
    if model_backend(path) == "sbx":
        return sbx_classes()[algo].load(src)
    return SB3_CLASSES[algo].load(src, device="cpu")
