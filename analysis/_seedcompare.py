"""Verdicts, hypervolumes and tables over training seeds, from the intervals of
:mod:`._seedstats` (rliable's definitions; its module docstring states them).

Verdicts (the project rule, SPEC §6): two intervals that overlap — touching counts — are a
**tie**, never a ranking. Against a fixed reference value (e.g. a deterministic reference
policy's score on the same seeds) a learner is better only when its whole interval lies on the
good side of the value, worse only when its whole interval lies on the bad side.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from ._pareto import hypervolume_2d
from ._seedstats import (
    DEFAULT_CONFIDENCE,
    DEFAULT_METHOD,
    DEFAULT_N_RESAMPLES,
    Better,
    PoiInterval,
    Scores,
    SeedInterval,
    Statistic,
    Verdict,
    _check_better,
    _oriented_pair,
    poi_interval,
    seed_interval,
)


@dataclass(frozen=True)
class SeedComparison:
    """X against Y: both intervals of one statistic, P(X improves on Y), and the verdict.

    ``verdict`` is X's, from the two intervals alone (overlap → ``"tie"``); ``poi`` is reported
    beside it and does not enter it.
    """

    x: SeedInterval
    y: SeedInterval
    poi: PoiInterval
    better: Better
    verdict: Verdict


@dataclass(frozen=True)
class HypervolumeSeeds:
    """Per-seed 2-D hypervolumes (higher is better) and their IQM and mean intervals."""

    ref: tuple[float, float]
    per_seed: dict[str, tuple[float, ...]]
    iqm: SeedInterval
    mean: SeedInterval


def _check_finite(a: SeedInterval) -> None:
    if not all(np.isfinite(v) for v in (a.point, a.low, a.high)):
        raise ValueError(f"interval of {a.statistic} is not finite: {a}")


def interval_verdict(a: SeedInterval, b: SeedInterval, *, better: Better) -> Verdict:
    """``a``'s verdict against ``b``: ``"tie"`` whenever the intervals overlap (touching too).

    Otherwise ``"better"`` when ``a`` lies wholly on the good side of ``b``, else ``"worse"``.
    Both must be the same statistic at the same confidence.
    """
    _check_better(better)
    _check_finite(a)
    _check_finite(b)
    if a.statistic != b.statistic or a.confidence != b.confidence:
        raise ValueError(
            f"cannot compare {a.statistic} at {a.confidence} with {b.statistic} at {b.confidence}"
        )
    if a.overlaps(b):
        return "tie"
    a_higher = a.low > b.high
    return "better" if a_higher == (better == "higher") else "worse"


def reference_verdict(a: SeedInterval, reference: float, *, better: Better) -> Verdict:
    """``a``'s verdict against a fixed value: better only if its whole interval is on the good side.

    ``"better"`` when ``a.high < reference`` (lower is better) or ``a.low > reference`` (higher
    is better); ``"worse"`` when the whole interval is on the other side; ``"tie"`` when the
    interval contains (or touches) the reference.
    """
    _check_better(better)
    _check_finite(a)
    ref = float(reference)
    if not np.isfinite(ref):
        raise ValueError(f"reference must be finite, got {reference!r}")
    if a.low <= ref <= a.high:
        return "tie"
    a_higher = a.low > ref
    return "better" if a_higher == (better == "higher") else "worse"


def compare_seeds(
    x_scores: Scores,
    y_scores: Scores,
    *,
    better: Better,
    rng: int | np.random.Generator,
    statistic: str | Statistic = "iqm",
    n_resamples: int = DEFAULT_N_RESAMPLES,
    confidence: float = DEFAULT_CONFIDENCE,
    method: str = DEFAULT_METHOD,
) -> SeedComparison:
    """X against Y on the same tasks: both intervals, P(X improves on Y), and X's verdict.

    With an int ``rng`` each of the three bootstraps starts from that seed; a Generator is
    drawn from in the order x, y, poi.
    """
    kw = dict(rng=rng, n_resamples=n_resamples, confidence=confidence, method=method)
    _oriented_pair(x_scores, y_scores, better, 2)  # same tasks, valid direction, before work
    x = seed_interval(x_scores, statistic, **kw)
    y = seed_interval(y_scores, statistic, **kw)
    poi = poi_interval(x_scores, y_scores, better=better, **kw)
    v = interval_verdict(x, y, better=better)
    return SeedComparison(x=x, y=y, poi=poi, better=better, verdict=v)


def hypervolume_seeds(
    fronts: Sequence[ArrayLike] | Mapping[str, Sequence[ArrayLike]],
    ref: Sequence[float],
    *,
    rng: int | np.random.Generator,
    n_resamples: int = DEFAULT_N_RESAMPLES,
    confidence: float = DEFAULT_CONFIDENCE,
    method: str = DEFAULT_METHOD,
) -> HypervolumeSeeds:
    """2-D hypervolume of each seed's front and its IQM and mean intervals over seeds.

    ``fronts``: one front per seed, each an ``(n, 2)`` array of (f1, energy) points, both
    minimised — or a mapping task -> such a list, for a stratified interval over tasks (a plain
    list is the single task ``"all"``). ``ref`` is required: the hypervolume depends on it, so
    it is declared, not inferred. Volumes are :func:`analysis._pareto.hypervolume_2d` (points
    not strictly inside the reference box and NaN rows are ignored; an empty front has 0).
    Higher is better. With an int ``rng`` both intervals use the same resamples.
    """
    r = np.asarray(ref, dtype=float)
    if r.shape != (2,) or not np.isfinite(r).all():
        raise ValueError(f"ref must be two finite numbers, got {ref!r}")
    by_task = fronts if isinstance(fronts, Mapping) else {"all": fronts}
    per_seed: dict[str, tuple[float, ...]] = {}
    for task in sorted(by_task):
        seeds = by_task[task]
        if isinstance(seeds, np.ndarray) and seeds.ndim == 2:
            raise ValueError(f"fronts[{task!r}] must be a list of per-seed fronts, not one front")
        per_seed[task] = tuple(hypervolume_2d(f, (r[0], r[1])) for f in seeds)
    kw = dict(rng=rng, n_resamples=n_resamples, confidence=confidence, method=method)
    return HypervolumeSeeds(
        ref=(float(r[0]), float(r[1])),
        per_seed=per_seed,
        iqm=seed_interval(per_seed, "iqm", **kw),
        mean=seed_interval(per_seed, "mean", **kw),
    )


_LONG_COLUMNS = ("algorithm", "task", "seed")


def scores_by_algorithm(df: pd.DataFrame, value: str = "value") -> dict[str, dict[str, np.ndarray]]:
    """A long table (algorithm, task, seed, ``value``) as algorithm -> task -> per-seed values.

    Values within a task are in seed order. A repeated (algorithm, task, seed) row, a missing
    column or a NaN value is a ValueError. Algorithms keep their first-appearance order.
    """
    missing = [c for c in (*_LONG_COLUMNS, value) if c not in df.columns]
    if missing:
        raise ValueError(f"table lacks column(s) {missing}")
    if len(df) == 0:
        raise ValueError("table has no rows")
    dup = df.duplicated(list(_LONG_COLUMNS))
    if dup.any():
        row = df.loc[dup, list(_LONG_COLUMNS)].iloc[0].tolist()
        raise ValueError(f"repeated (algorithm, task, seed) row: {row}")
    vals = pd.to_numeric(df[value], errors="coerce")
    if not np.isfinite(vals.to_numpy(dtype=float)).all():
        bad = df.loc[~np.isfinite(vals.to_numpy(dtype=float)), list(_LONG_COLUMNS)].iloc[0]
        raise ValueError(f"non-numeric, NaN or infinite {value!r} at {bad.tolist()}")
    work = df.assign(_v=vals.astype(float)).sort_values(list(_LONG_COLUMNS), kind="stable")
    out: dict[str, dict[str, np.ndarray]] = {}
    for algorithm in pd.unique(df["algorithm"]):
        g = work[work["algorithm"] == algorithm]
        out[str(algorithm)] = {
            str(task): t["_v"].to_numpy(dtype=float) for task, t in g.groupby("task", sort=True)
        }
    return out


def seed_table(
    df: pd.DataFrame,
    *,
    seed: int,
    value: str = "value",
    n_resamples: int = DEFAULT_N_RESAMPLES,
    confidence: float = DEFAULT_CONFIDENCE,
    method: str = DEFAULT_METHOD,
) -> pd.DataFrame:
    """Per-algorithm IQM and mean with intervals and seed counts, from a long table.

    ``df`` has columns algorithm, task, seed and ``value``. Every algorithm must cover the
    same tasks (a pooled statistic over different scenarios is not comparable). Each
    algorithm's bootstrap starts from ``seed`` (an int, so that adding or removing an algorithm
    leaves the other rows unchanged), and its IQM and mean use the same resamples.

    Columns: algorithm, n_tasks, n_seeds, iqm, iqm_low, iqm_high, mean, mean_low, mean_high,
    confidence, method, n_resamples, bootstrap_seed. Write it with ``to_csv`` or
    :func:`seed_table_markdown`.
    """
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool):
        raise ValueError(f"seed must be an int, got {type(seed).__name__}")
    by_alg = scores_by_algorithm(df, value)
    task_sets = {alg: sorted(t) for alg, t in by_alg.items()}
    first = next(iter(task_sets.values()))
    for alg, tasks in task_sets.items():
        if tasks != first:
            raise ValueError(f"algorithm {alg!r} covers tasks {tasks}, others {first}")
    rows = []
    for alg, scores in by_alg.items():
        kw = dict(rng=int(seed), n_resamples=n_resamples, confidence=confidence, method=method)
        q = seed_interval(scores, "iqm", **kw)
        m = seed_interval(scores, "mean", **kw)
        rows.append({
            "algorithm": alg, "n_tasks": q.n_tasks, "n_seeds": q.n_seeds,
            "iqm": q.point, "iqm_low": q.low, "iqm_high": q.high,
            "mean": m.point, "mean_low": m.low, "mean_high": m.high,
            "confidence": q.confidence, "method": q.method, "n_resamples": q.n_resamples,
            "bootstrap_seed": int(seed),
        })
    return pd.DataFrame(rows)


def seed_table_markdown(table: pd.DataFrame, digits: int = 4) -> str:
    """A Markdown table of :func:`seed_table`'s output, with a line saying how it was made."""
    if len(table) == 0:
        raise ValueError("seed table has no rows")

    def fmt(v: float) -> str:
        return f"{v:.{digits}g}"

    conf = float(table["confidence"].iloc[0])
    pct = f"{100 * conf:g} %"
    lines = [
        f"| algorithm | tasks | seeds | IQM [{pct} CI] | mean [{pct} CI] |",
        "|---|---|---|---|---|",
    ]
    for r in table.itertuples(index=False):
        lines.append(
            f"| {r.algorithm} | {r.n_tasks} | {r.n_seeds} | "
            f"{fmt(r.iqm)} [{fmt(r.iqm_low)}, {fmt(r.iqm_high)}] | "
            f"{fmt(r.mean)} [{fmt(r.mean_low)}, {fmt(r.mean_high)}] |"
        )
    r0 = table.iloc[0]
    lines.append("")
    lines.append(
        f"Stratified bootstrap over seeds within each task ({r0['method']}, "
        f"{int(r0['n_resamples']):,} resamples, seed {int(r0['bootstrap_seed'])}); "
        "IQM = 25 % trimmed mean over all seeds pooled, mean = mean of per-task means. "
        "Overlapping intervals are a tie."
    )
    return "\n".join(lines)
