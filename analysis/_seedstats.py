"""Learners compared across training seeds, following rliable's definitions.

Agarwal et al., "Deep RL at the edge of the statistical precipice" (NeurIPS 2021), and their
``rliable`` package (``metrics.aggregate_iqm``, ``metrics.aggregate_mean``,
``metrics.probability_of_improvement``, ``library.get_interval_estimates``). The resampling is
``scipy.stats.bootstrap``; nothing here draws its own resamples.

Scores are given per task (scenario) as a mapping ``task -> 1-D array of per-seed values``;
tasks may hold different seed counts. Definitions:

* **IQM** (:func:`iqm`): ``scipy.stats.trim_mean(x, 0.25)`` over every seed of every task
  pooled, as rliable's ``aggregate_iqm`` (``axis=None``). ``trim_mean`` cuts
  ``int(0.25 * n)`` values from each end (rounded *down*), so for n = 5 it drops one value at
  each end and averages the middle three; for n = 1, 2, 3 it cuts nothing and equals the mean.
* **mean**: the mean over tasks of each task's mean over seeds (rliable's ``aggregate_mean``).
  It equals the pooled mean when every task has the same seed count; otherwise each task
  weighs the same, whereas the IQM, being pooled, weighs tasks by their seed counts (as in
  rliable, whose score matrix forces equal counts).
* **Probability of improvement** (:func:`probability_of_improvement`): per task the
  Mann–Whitney U statistic of X against Y divided by n·m, i.e. P(X > Y) + ½ P(X = Y) over all
  pairs of a seed of X and a seed of Y, then averaged over tasks. With ``better="lower"``
  (energy is minimised) X improves on Y when it is *smaller*: P(X < Y) + ½ P(X = Y).
* **Stratified bootstrap**: each task's seeds are resampled with replacement, independently of
  every other task's, keeping each task's seed count; the statistic is computed on the pooled
  resample. This is ``scipy.stats.bootstrap`` with one sample per task (``paired=False``) and a
  statistic that pools them — rliable's ``StratifiedBootstrap`` (and, for the probability of
  improvement, ``StratifiedIndependentBootstrap``: X's and Y's seeds are resampled
  independently, task by task). Tasks are taken in sorted order and each task's values
  sorted, so a result depends on the values, not on the order they were listed in.
* Defaults are rliable's: the percentile method, 95 %, 50 000 resamples (scipy's default is
  BCa with 9 999). The Monte Carlo error of an endpoint falls like 1/sqrt(resamples): on 6
  tasks × 5 seeds, re-seeding moves an IQM endpoint by a standard deviation of 0.7 % of the
  interval's width at 9 999 resamples and 0.3 % at 50 000, so only a verdict whose intervals
  nearly touch can flip with the seed. The cost, for 6 tasks × 10 seeds, is about 0.1 s
  (mean), 0.4 s (IQM) and 1 s (probability of improvement); pass ``n_resamples`` lower for
  quick looks.
* scipy (≥ 1.17, the project's floor): the seed goes in as ``rng=`` (``random_state=`` is the
  legacy spelling); all resamples are drawn in one batch, task after task, so a direct
  ``scipy.stats.bootstrap`` call on the same sorted samples with ``default_rng(seed)`` gives
  the same interval bit for bit; percentile endpoints are ``scipy.stats.quantile`` with linear
  interpolation. scipy itself refuses a sample of fewer than 2 observations.

Verdicts (the project rule, SPEC §6): two intervals that overlap — touching counts — are a
**tie**, never a ranking. Against a fixed reference value (e.g. a deterministic reference
policy's score on the same seeds) a learner is better only when its whole interval lies on the
good side of the value, worse only when its whole interval lies on the bad side.

Bad input raises ``ValueError`` with a one-line message: no task, an empty task, a NaN or
infinite value, and — for any interval — a task with a single seed. A one-seed interval would
be a point of zero width, which the tie rule would then happily rank; refusing it keeps a
single run from ever reading as a significant result. (Point estimates accept one seed.)
SPEC §6 asks for ≥ 5 training seeds per claim; that policy is the caller's, and every result
here carries its seed counts so that a report can show them.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

#: Scores of one learner: task (scenario) name -> per-seed values.
Scores = Mapping[str, ArrayLike]
#: Which direction of a metric is the good one.
Better = Literal["higher", "lower"]
Verdict = Literal["better", "worse", "tie"]
#: A vectorised statistic in ``scipy.stats.bootstrap``'s form: one positional argument per
#: task (sorted task order), keyword ``axis``, reducing along ``axis``.
Statistic = Callable[..., np.ndarray | float]

DEFAULT_N_RESAMPLES = 50_000  # rliable's get_interval_estimates(reps=50000)
DEFAULT_CONFIDENCE = 0.95
DEFAULT_METHOD = "percentile"  # rliable's default; scipy's own default is BCa
_METHODS = {"percentile": "percentile", "basic": "basic", "bca": "BCa"}
IQM_PROPORTION = 0.25


@dataclass(frozen=True)
class SeedInterval:
    """A point estimate over seeds and its stratified-bootstrap interval.

    ``n_seeds`` counts every seed of every task; ``n_tasks`` the tasks pooled.
    """

    statistic: str
    point: float
    low: float
    high: float
    n_seeds: int
    n_tasks: int
    method: str
    confidence: float
    n_resamples: int

    def overlaps(self, other: SeedInterval) -> bool:
        """Whether the two closed intervals share a point (touching counts)."""
        return self.low <= other.high and other.low <= self.high


@dataclass(frozen=True)
class PoiInterval:
    """Probability that X improves on Y (direction ``better``) and its bootstrap interval."""

    point: float
    low: float
    high: float
    better: Better
    n_seeds_x: int
    n_seeds_y: int
    n_tasks: int
    method: str
    confidence: float
    n_resamples: int


# --------------------------------------------------------------------------- validation


def _values(x: ArrayLike, what: str) -> np.ndarray:
    """``x`` as a finite 1-D float array with at least one value, else a one-line ValueError."""
    arr = np.asarray(x, dtype=float)
    if arr.ndim != 1:
        arr = arr.ravel()
    if arr.size == 0:
        raise ValueError(f"{what} has no values")
    if not np.isfinite(arr).all():
        raise ValueError(f"{what} holds a NaN or infinite value")
    return arr


def _tasks(scores: Scores, what: str = "scores", min_seeds: int = 1) -> dict[str, np.ndarray]:
    """Validated scores in sorted task order, each task's values sorted."""
    if not isinstance(scores, Mapping):
        raise ValueError(f"{what} must be a mapping task -> per-seed values")
    if len(scores) == 0:
        raise ValueError(f"{what} has no task")
    out: dict[str, np.ndarray] = {}
    for task in sorted(scores):
        arr = np.sort(_values(scores[task], f"{what}[{task!r}]"))
        if arr.size < min_seeds:
            raise ValueError(
                f"{what}[{task!r}] has {arr.size} seed(s); a bootstrap interval needs "
                f">= {min_seeds} seeds per task"
            )
        out[task] = arr
    return out


def _check_better(better: str) -> None:
    if better not in ("higher", "lower"):
        raise ValueError(f"better must be 'higher' or 'lower', got {better!r}")


def _method(method: str) -> str:
    try:
        return _METHODS[method.lower()]
    except KeyError:
        raise ValueError(f"method must be one of percentile, basic, BCa; got {method!r}") from None


def _check_confidence(confidence: float) -> None:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")


def _generator(rng: int | np.random.Generator) -> np.random.Generator:
    """An int seeds a fresh Generator (so every call with it repeats); a Generator is used."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise ValueError(f"rng must be an int seed or a numpy Generator, got {type(rng).__name__}")


# --------------------------------------------------------------------------- statistics


def iqm(x: ArrayLike) -> float:
    """Interquartile mean of all values of ``x`` (flattened): ``trim_mean(x, 0.25)``.

    ``int(0.25 * n)`` values are cut from each end (rounded down): n = 5 → the middle 3,
    n = 6 → the middle 4, n ≤ 3 → all of them (the mean).
    """
    from scipy import stats

    return float(stats.trim_mean(_values(x, "x"), IQM_PROPORTION, axis=None))


def _iqm_statistic(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
    """IQM of the tasks' samples pooled along ``axis`` (vectorised, for the bootstrap)."""
    from scipy import stats

    return stats.trim_mean(np.concatenate(samples, axis=axis), IQM_PROPORTION, axis=axis)


def _mean_statistic(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
    """Mean over tasks of each task's mean along ``axis`` (vectorised, for the bootstrap)."""
    return np.mean(np.stack([np.mean(s, axis=axis) for s in samples]), axis=0)


_STATISTICS: dict[str, Statistic] = {"iqm": _iqm_statistic, "mean": _mean_statistic}


def _statistic(statistic: str | Statistic) -> tuple[str, Statistic]:
    if callable(statistic):
        return getattr(statistic, "__name__", "custom"), statistic
    try:
        return statistic, _STATISTICS[statistic]
    except KeyError:
        raise ValueError(
            f"statistic must be 'iqm', 'mean' or a callable, got {statistic!r}"
        ) from None


def aggregate_scores(scores: Scores, statistic: str | Statistic = "iqm") -> float:
    """Point estimate of ``statistic`` (``"iqm"``, ``"mean"`` or a callable) over ``scores``.

    For a deterministic reference policy with per-task values ``r[t]``, the reference value
    comparable to a learner's (for :func:`reference_verdict`) is
    ``aggregate_scores({t: np.full(n[t], r[t])}, statistic)`` with the learner's seed counts.
    """
    _, fn = _statistic(statistic)
    return float(fn(*_tasks(scores).values(), axis=-1))


def _bootstrap(
    data: tuple[np.ndarray, ...],
    fn: Statistic,
    *,
    rng: int | np.random.Generator,
    n_resamples: int,
    confidence: float,
    method: str,
) -> tuple[float, float]:
    """(low, high) from ``scipy.stats.bootstrap``; a non-finite bound is a ValueError."""
    from scipy import stats  # loaded on first use: importing analysis stays cheap for the CLI

    _check_confidence(confidence)

    def as_float(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        return np.asarray(fn(*samples, axis=axis), dtype=float)  # scipy's quantile wants floats

    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)
        res = stats.bootstrap(
            data,
            as_float,
            n_resamples=n_resamples,
            vectorized=True,
            paired=False,
            axis=-1,
            confidence_level=confidence,
            method=method,
            rng=_generator(rng),
        )
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (np.isfinite(low) and np.isfinite(high)):
        raise ValueError(
            f"the {method} interval is undefined here (degenerate bootstrap distribution); "
            "use method='percentile'"
        )
    return low, high


def seed_interval(
    scores: Scores,
    statistic: str | Statistic = "iqm",
    *,
    rng: int | np.random.Generator,
    n_resamples: int = DEFAULT_N_RESAMPLES,
    confidence: float = DEFAULT_CONFIDENCE,
    method: str = DEFAULT_METHOD,
) -> SeedInterval:
    """Point estimate and stratified-bootstrap interval of ``statistic`` over ``scores``.

    ``statistic`` is ``"iqm"``, ``"mean"`` or a vectorised callable taking one sample per task
    (sorted task order) and ``axis``. Each task needs ≥ 2 seeds. ``rng``: an int seed (the
    same seed gives the same numbers) or a ``numpy.random.Generator`` (consumed).
    """
    name, fn = _statistic(statistic)
    method = _method(method)
    tasks = _tasks(scores, min_seeds=2)
    data = tuple(tasks.values())
    low, high = _bootstrap(
        data, fn, rng=rng, n_resamples=n_resamples, confidence=confidence, method=method
    )
    return SeedInterval(
        statistic=name,
        point=float(fn(*data, axis=-1)),
        low=low,
        high=high,
        n_seeds=int(sum(a.size for a in data)),
        n_tasks=len(data),
        method=method,
        confidence=float(confidence),
        n_resamples=int(n_resamples),
    )


# --------------------------------------------------------------------------- improvement


def _u_fraction(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
    """Mann–Whitney U of ``x`` against ``y`` over n·m: P(x > y) + ½ P(x = y).

    U = R_x − n(n+1)/2 with R_x the sum of x's average ranks in the combined sample — the
    statistic ``scipy.stats.mannwhitneyu`` reports for ``x``.
    """
    x, y = np.moveaxis(x, axis, -1), np.moveaxis(y, axis, -1)
    n, m = x.shape[-1], y.shape[-1]
    from scipy import stats

    ranks = stats.rankdata(np.concatenate([x, y], axis=-1), axis=-1)
    u = ranks[..., :n].sum(axis=-1) - n * (n + 1) / 2.0
    return u / (n * m)


def _poi_statistic(n_tasks: int) -> Statistic:
    def poi(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        per_task = [_u_fraction(samples[i], samples[n_tasks + i], axis) for i in range(n_tasks)]
        return np.mean(np.stack(per_task), axis=0)

    return poi


def _oriented_pair(
    x_scores: Scores, y_scores: Scores, better: Better, min_seeds: int
) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """X's and Y's samples, task by task, negated when lower is better (so "greater" wins)."""
    _check_better(better)
    x = _tasks(x_scores, "x_scores", min_seeds)
    y = _tasks(y_scores, "y_scores", min_seeds)
    if list(x) != list(y):
        raise ValueError(f"x and y cover different tasks: {sorted(x)} vs {sorted(y)}")
    sign = 1.0 if better == "higher" else -1.0
    return (
        tuple(np.sort(sign * a) for a in x.values()),
        tuple(np.sort(sign * a) for a in y.values()),
    )


def probability_of_improvement(x_scores: Scores, y_scores: Scores, *, better: Better) -> float:
    """P(X improves on Y), averaged over tasks (rliable's definition, direction explicit).

    Per task: P(X > Y) + ½ P(X = Y) over all seed pairs when ``better="higher"``,
    P(X < Y) + ½ P(X = Y) when ``better="lower"``. Both must cover the same tasks.
    """
    x, y = _oriented_pair(x_scores, y_scores, better, 1)
    return float(_poi_statistic(len(x))(*x, *y, axis=-1))


def poi_interval(
    x_scores: Scores,
    y_scores: Scores,
    *,
    better: Better,
    rng: int | np.random.Generator,
    n_resamples: int = DEFAULT_N_RESAMPLES,
    confidence: float = DEFAULT_CONFIDENCE,
    method: str = DEFAULT_METHOD,
) -> PoiInterval:
    """:func:`probability_of_improvement` with its stratified-bootstrap interval.

    X's and Y's seeds are resampled independently within each task (one scipy sample per task
    and learner). Each task needs ≥ 2 seeds in both.
    """
    method = _method(method)
    x, y = _oriented_pair(x_scores, y_scores, better, 2)
    fn = _poi_statistic(len(x))
    low, high = _bootstrap(
        (*x, *y), fn, rng=rng, n_resamples=n_resamples, confidence=confidence, method=method
    )
    return PoiInterval(
        point=float(fn(*x, *y, axis=-1)),
        low=low,
        high=high,
        better=better,
        n_seeds_x=int(sum(a.size for a in x)),
        n_seeds_y=int(sum(a.size for a in y)),
        n_tasks=len(x),
        method=method,
        confidence=float(confidence),
        n_resamples=int(n_resamples),
    )


# --------------------------------------------------------------------------- verdicts


# --------------------------------------------------------------------------- hypervolume


# --------------------------------------------------------------------------- tables


