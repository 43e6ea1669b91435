"""Algorithm registry: the paper's Table I settings and the ``--space tune`` search spaces.

Each algorithm has a *kind* — ``sb3`` (stable-baselines3 learner), ``ql`` (tabular Q-learning)
or ``reference`` (no training) — its ``paper`` hyperparameters, and a sampler of tuned
hyperparameters over an Optuna trial. Learners sweep ω1; references sweep their own parameter.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import optuna

from linkadapt.envs import REFERENCE_POLICIES, SWEEP_PARAMS, SweepParam, did_you_mean
from linkadapt.study.core import LinkadaptError

from ._hpcheck import check_value

if TYPE_CHECKING:
    from ._adapters import Adapter

SpaceFn = Callable[[optuna.Trial], dict[str, Any]]


def _off_policy_space(trial: optuna.Trial) -> dict[str, Any]:
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [64, 128, 256, 512]),
        "gamma": trial.suggest_float("gamma", 0.0, 0.999),
        "tau": trial.suggest_float("tau", 1e-3, 5e-2, log=True),
    }


def _sac_space(trial: optuna.Trial) -> dict[str, Any]:
    hp = _off_policy_space(trial)
    # "auto" (SB3's target-entropy tuning) or a fixed coefficient: a fixed 0.2 swamps rewards
    # of order 1e-4 (issue: SAC stuck at the centre of the box), so both are searched.
    hp["ent_auto"] = trial.suggest_categorical("ent_auto", [True, False])  # see build_model
    if not hp["ent_auto"]:
        hp["ent_coef"] = trial.suggest_float("ent_coef", 1e-4, 0.5, log=True)
    return hp


def _det_space(trial: optuna.Trial) -> dict[str, Any]:
    hp = _off_policy_space(trial)
    hp["action_noise"] = trial.suggest_float("action_noise", 0.02, 0.5, log=True)
    return hp


def _on_policy_space(trial: optuna.Trial, n_steps: list[int]) -> dict[str, Any]:
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
        "n_steps": trial.suggest_categorical("n_steps", n_steps),
        "gamma": trial.suggest_float("gamma", 0.0, 0.999),
        "ent_coef": trial.suggest_float("ent_coef", 1e-8, 1e-1, log=True),
    }


def _a2c_space(trial: optuna.Trial) -> dict[str, Any]:
    return _on_policy_space(trial, [5, 8, 16, 32, 64])


def _ppo_space(trial: optuna.Trial) -> dict[str, Any]:
    hp = _on_policy_space(trial, [128, 256, 512, 1024, 2048])
    hp["clip_range"] = trial.suggest_float("clip_range", 0.1, 0.4)
    return hp


def _lstm_space(trial: optuna.Trial) -> dict[str, Any]:
    hp = _ppo_space(trial)
    hp["lstm"] = trial.suggest_categorical("lstm", [32, 64, 128])
    return hp


def _ql_space(trial: optuna.Trial) -> dict[str, Any]:
    return {
        "alpha": trial.suggest_float("alpha", 0.01, 0.5, log=True),
        "gamma": trial.suggest_float("gamma", 0.0, 0.99),
        "explore_fraction": trial.suggest_float("explore_fraction", 0.1, 0.9),
        "sinr_bins": trial.suggest_int("sinr_bins", 8, 48),
    }


@dataclass(frozen=True)
class AlgoSpec:
    """One algorithm: how it is trained and which hyperparameters it takes."""

    name: str
    kind: str  # "sb3" | "ql" | "reference"
    paper: dict[str, Any] = field(default_factory=dict)  # Table I (``--space paper``)
    space: SpaceFn | None = None  # ``--space tune``
    aligned: dict[str, Any] = field(default_factory=dict)  # ``--space aligned``

    @property
    def adapter(self) -> Adapter:
        """How this kind of algorithm is trained, saved and loaded."""
        from ._adapters import ADAPTERS

        return ADAPTERS[self.kind]

    @property
    def sweep(self) -> SweepParam | None:
        """The parameter swept where learners sweep ω1; None for parameterless refs."""
        if self.kind == "reference":
            return SWEEP_PARAMS[self.name]
        return SweepParam("w1", 1e-3, 1.0 - 1e-3)


# Table I. Where the paper is silent (discount, batch, exploration noise) SB3 defaults hold,
# except DDPG/TD3 Gaussian action noise σ = 0.1 (rl-zoo's choice; without it they do not explore).
#
# ``aligned``: settings for the aligned formulation (docs/model.md §5). The objective of a slot
# reaches about two slots ahead (the burst term), so the discount is 0.5; the state has 1-2
# numbers, so 64×64 nets (2.5× cheaper per SB3 step than 256×256); SAC tunes its entropy.
_OFF_ALIGNED = {"net": [64, 64], "learning_rate": 1e-3, "buffer_size": 200_000,
                "batch_size": 256, "gamma": 0.5, "learning_starts": 2_000}
ALGORITHMS: dict[str, AlgoSpec] = {
    "sac": AlgoSpec("sac", "sb3", {"net": [256, 256], "learning_rate": 3e-4,
                                   "buffer_size": 1_000_000, "ent_coef": 0.2}, _sac_space,
                    {**_OFF_ALIGNED, "ent_coef": "auto"}),
    "ddpg": AlgoSpec("ddpg", "sb3", {"net": [400, 300], "learning_rate": 1e-3,
                                     "buffer_size": 1_000_000, "action_noise": 0.1}, _det_space,
                     {**_OFF_ALIGNED, "action_noise": 0.1}),
    "td3": AlgoSpec("td3", "sb3", {"net": [400, 300], "learning_rate": 1e-3,
                                   "buffer_size": 1_000_000, "action_noise": 0.1}, _det_space,
                    {**_OFF_ALIGNED, "action_noise": 0.1}),
    "a2c": AlgoSpec("a2c", "sb3", {"net": [64, 64], "learning_rate": 7e-4,
                                   "use_rms_prop": True}, _a2c_space,
                    {"net": [64, 64], "learning_rate": 7e-4, "use_rms_prop": True,
                     "gamma": 0.5, "n_steps": 32}),
    "ppo": AlgoSpec("ppo", "sb3", {"net": [64, 64], "learning_rate": 3e-4}, _ppo_space,
                    {"net": [64, 64], "learning_rate": 3e-4, "gamma": 0.5, "n_steps": 2048}),
    # Not in the paper: sb3-contrib's RecurrentPPO, PPO with an LSTM of ``lstm`` units before
    # the actor and critic heads (issue "learners that use history"). ``paper`` takes PPO's
    # Table I values; the LSTM carries what the memoryless observation cannot (docs/model.md).
    "ppo-lstm": AlgoSpec("ppo-lstm", "sb3", {"net": [64], "lstm": 64, "learning_rate": 3e-4},
                         _lstm_space,
                         {"net": [64], "lstm": 64, "learning_rate": 3e-4, "gamma": 0.5,
                          "n_steps": 2048, "batch_size": 256}),
    "ql": AlgoSpec("ql", "ql", {"alpha": 0.1, "gamma": 0.9, "explore_fraction": 0.5,
                                "sinr_bins": 20}, _ql_space,
                   # aligned: a fair tabular learner (QLearner): 16 equal-count bins of what
                   # it observed × the run length 0/1/≥2, visit-count α floored at 0.01, and
                   # exploration that ends greedy; the paper space keeps the paper's QL.
                   {"alpha": 0.01, "gamma": 0.5, "explore_fraction": 0.5, "sinr_bins": 16,
                    "bins": "quantile", "run_states": 3, "lr": "visits", "eps_final": 0.0}),
    **{name: AlgoSpec(name, "reference") for name in REFERENCE_POLICIES},
}

LEARNERS = [n for n, s in ALGORITHMS.items() if s.kind != "reference"]


def get_algo(name: str) -> AlgoSpec:
    """The algorithm called ``name``; an unknown one is refused in one line, with the closest
    name (``SAC`` → ``sac``, ``sacc`` → ``sac``)."""
    if name in ALGORITHMS:
        return ALGORITHMS[name]
    raise LinkadaptError(f"unknown algorithm '{name}' (choose from {', '.join(ALGORITHMS)})"
                         f"{did_you_mean(name, ALGORITHMS)}")


SPACES = ("paper", "tune", "aligned")
#: ``--backend``: who implements a learner. ``sbx`` is SBX (JAX), for the off-policy learners
#: it implements with the same API; torch (``sb3``) is the default and the reference.
BACKENDS = ("sb3", "sbx")
SBX_LEARNERS = ("sac", "td3", "ddpg")


def hyperparameters(spec: AlgoSpec, space: str, trial: optuna.Trial | None,
                    overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The trial's hyperparameters: Table I (``paper``), sampled over Table I (``tune``), or
    the aligned formulation's settings (``aligned``); ``overrides`` (``--hyperparams``) last."""
    hp = dict(spec.aligned if space == "aligned" else spec.paper)
    if space == "tune" and spec.space is not None and trial is not None:
        hp.update(spec.space(trial))
    hp.update(overrides or {})
    return hp


#: Keys of ours that SB3's constructors do not take (build_model turns them into theirs).
_OWN_KEYS = {"net", "ent_auto", "action_noise"}  # ppo-lstm's "lstm" comes from its spaces


def hyperparameter_names(spec: AlgoSpec) -> set[str]:
    """Every hyperparameter ``--hyperparams`` may set for ``spec``: what its spaces set, and
    for SB3 learners every argument of the SB3 class's constructor (SB3 is imported here)."""
    names = set(spec.paper) | set(spec.aligned)
    if spec.kind == "sb3":
        import inspect

        from ._sb3 import SB3_CLASSES

        params = inspect.signature(SB3_CLASSES[spec.name].__init__).parameters
        names |= set(params) - {"self", "policy", "env", "seed", "device", "verbose",
                                "_init_setup_model", "tensorboard_log", "policy_kwargs"}
        names |= _OWN_KEYS
    elif spec.kind == "ql":
        names |= {"alpha", "gamma", "explore_fraction", "sinr_bins", "eps_final", "bins",
                  "run_states", "lr", "warmup"}
    return names


def literal_value(text: str) -> Any:
    """A ``--hyperparams`` value: a Python literal (``1e-3``, ``128``, ``[64, 64]``, ``True``)
    or else the plain string (``auto``)."""
    import ast

    try:
        return ast.literal_eval(text.strip())
    except (ValueError, SyntaxError):
        return text.strip()


def parse_hyperparams(spec: AlgoSpec, items: Sequence[str]) -> dict[str, Any]:
    """``KEY=VALUE`` overrides, checked against :func:`hyperparameter_names`; values as
    :func:`literal_value` reads them."""
    if not items:
        return {}
    if spec.kind == "reference":
        raise LinkadaptError(f"--hyperparams applies to learners; '{spec.name}' trains nothing")
    known = hyperparameter_names(spec)
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise LinkadaptError(f"--hyperparams expects KEY=VALUE, got '{item}'")
        if key not in known:
            raise LinkadaptError(f"{spec.name} has no hyperparameter '{key}'"
                                 f"{did_you_mean(key, sorted(known))}")
        out[key] = literal_value(text)
        check_value(key, out[key])  # before any study exists: one line, nothing written
    return out
