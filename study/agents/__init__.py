"""linkadapt.study.agents — the algorithms: the registry (Table I and the search spaces), one
adapter per kind (reference, ql, sb3), the SB3 and tabular learners, the ω1-conditioned shared
agent with its builder's lock, and the reloading of saved policies. SB3 (and torch) load only
when an SB3 name is first used."""

from ._adapters import ADAPTERS, MODEL_FILES, Adapter, Trained
from ._conditioned import (
    AGENT_FILE,
    SHARED_DIR,
    SharedAgent,
    ensure_shared_agent,
    find_shared_agent,
    load_agent_model,
    read_agent,
)
from ._ql import QLearner
from ._registry import (
    ALGORITHMS,
    BACKENDS,
    LEARNERS,
    SBX_LEARNERS,
    SPACES,
    AlgoSpec,
    get_algo,
    hyperparameter_names,
    hyperparameters,
    parse_hyperparams,
)
from ._saved import load_trial_policy, trial_policy, verify_model

#: Names of the SB3 module, loaded on first use: importing linkadapt must not import torch.
_SB3_NAMES = ("PredictPolicy", "SB3Policy", "SB3_CLASSES", "build_model", "load_model")


def __getattr__(name: str) -> object:
    if name in _SB3_NAMES:
        from . import _sb3

        return getattr(_sb3, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ADAPTERS",
    "AGENT_FILE",
    "ALGORITHMS",
    "BACKENDS",
    "Adapter",
    "AlgoSpec",
    "LEARNERS",
    "MODEL_FILES",
    "QLearner",
    "SBX_LEARNERS",
    "SHARED_DIR",
    "SPACES",
    "SharedAgent",
    "Trained",
    "ensure_shared_agent",
    "find_shared_agent",
    "get_algo",
    "hyperparameter_names",
    "hyperparameters",
    "parse_hyperparams",
    "load_agent_model",
    "load_trial_policy",
    "trial_policy",
    "read_agent",
    "verify_model",
]
