"""Samplers of the outer loop. ``random`` draws each trial's parameters from a generator
seeded by (study seed, trial number, parameter name), so the sampled ω1 sequence is the same
whatever the number of workers or hosts. ``qmc`` places trial n at the n-th point of the base-2
van der Corput sequence (the 1-D Sobol sequence), shifted modulo 1 by a draw of (study seed,
parameter name): any first N trials fill the range with no two closer than half the mean
spacing, where N random draws leave gaps and near-duplicate pairs; in the parameter's own
scale (log where its distribution is)."""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np
import optuna
from optuna.distributions import BaseDistribution
from optuna.samplers import BaseSampler, RandomSampler
from optuna.trial import FrozenTrial

from linkadapt.study.core import LinkadaptError

SAMPLERS = ("random", "qmc", "tpe", "nsga2")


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


def van_der_corput(n: int) -> float:
    """The n-th point (n ≥ 0) of the base-2 van der Corput sequence: n's bits mirrored about
    the binary point (0, 1/2, 1/4, 3/4, 1/8, ...)."""
    x, f = 0.0, 0.5
    while n:
        x += f * (n & 1)
        n >>= 1
        f *= 0.5
    return x


class TrialSeededQMCSampler(TrialSeededRandomSampler):
    """Floats at shifted van der Corput points of the trial number; anything else as
    ``random``."""

    def sample_independent(
        self, study: optuna.Study, trial: FrozenTrial, param_name: str,
        param_distribution: BaseDistribution,
    ) -> Any:
        from optuna.distributions import FloatDistribution

        d = param_distribution
        if not isinstance(d, FloatDistribution) or d.step is not None:
            return super().sample_independent(study, trial, param_name, d)
        key = [self.seed, zlib.crc32(param_name.encode())]
        shift = float(np.random.default_rng(np.random.SeedSequence(key)).random())
        u = (van_der_corput(trial.number) + shift) % 1.0
        if d.log:
            return float(np.exp(np.log(d.low) + u * (np.log(d.high) - np.log(d.low))))
        return float(d.low + u * (d.high - d.low))


def make_sampler(name: str, seed: int) -> BaseSampler:
    if name == "random":
        return TrialSeededRandomSampler(seed)
    if name == "qmc":
        return TrialSeededQMCSampler(seed)
    if name == "tpe":
        return optuna.samplers.TPESampler(seed=seed)
    if name == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed)
    raise LinkadaptError(f"unknown sampler '{name}' (choose from {', '.join(SAMPLERS)})")
