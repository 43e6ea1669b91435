"""Samplers of the outer loop. ``random`` draws each trial's parameters from a generator
seeded by (study seed, trial number, parameter name), so the sampled ω1 sequence is the same
whatever the number of workers or hosts."""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np
import optuna
from optuna.distributions import BaseDistribution
from optuna.samplers import BaseSampler, RandomSampler
from optuna.trial import FrozenTrial

from linkadapt.study.core import LinkadaptError

SAMPLERS = ("random", "tpe", "nsga2")


class TrialSeededRandomSampler(BaseSampler):
    """Uniform sampling whose draws depend only on (seed, trial number, parameter name)."""

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)

    def infer_relative_search_space(self, study, trial):  # noqa: ANN001, D102
        return {}

    def sample_relative(self, study, trial, search_space):  # noqa: ANN001, D102
        return {}

    def sample_independent(
        self, study: optuna.Study, trial: FrozenTrial, param_name: str,
        param_distribution: BaseDistribution,
    ) -> Any:
        key = [self.seed, trial.number, zlib.crc32(param_name.encode())]
        inner = RandomSampler(seed=int(np.random.SeedSequence(key).generate_state(1)[0]))
        return inner.sample_independent(study, trial, param_name, param_distribution)


def make_sampler(name: str, seed: int) -> BaseSampler:
    if name == "random":
        return TrialSeededRandomSampler(seed)
    if name == "tpe":
        return optuna.samplers.TPESampler(seed=seed)
    if name == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed)
    raise LinkadaptError(f"unknown sampler '{name}' (choose from {', '.join(SAMPLERS)})")
