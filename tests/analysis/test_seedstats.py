"""Seed statistics against direct scipy calls, brute force and hand values."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from linkadapt.analysis import (
    SeedInterval,
    aggregate_scores,
    compare_seeds,
    hypervolume_seeds,
    interval_verdict,
    iqm,
    poi_interval,
    probability_of_improvement,
    reference_verdict,
    scores_by_algorithm,
    seed_interval,
    seed_table,
    seed_table_markdown,
)
from linkadapt.analysis._pareto import hypervolume_2d

N = 2000  # resamples in tests: fast; the defaults are exercised by test_defaults_are_rliables

# Two tasks with different seed counts; keys already sorted, values already sorted, so the
# direct scipy calls below see exactly the samples the module builds.
SCORES = {
    "block": np.array([0.11, 0.13, 0.2, 0.21, 0.35]),
    "gm_fast": np.array([0.4, 0.42, 0.47, 0.5, 0.51, 0.6, 0.9]),
}


def _direct_iqm(*samples: np.ndarray, axis: int) -> np.ndarray:
    return stats.trim_mean(np.concatenate(samples, axis=axis), 0.25, axis=axis)


def _direct_mean(*samples: np.ndarray, axis: int) -> np.ndarray:
    return np.mean(np.stack([np.mean(s, axis=axis) for s in samples]), axis=0)


def _direct(data: tuple[np.ndarray, ...], fn, seed: int, method: str = "percentile"):
    res = stats.bootstrap(data, fn, n_resamples=N, vectorized=True, paired=False, axis=-1,
                          confidence_level=0.95, method=method, rng=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _brute_poi(x: dict, y: dict, better: str) -> float:
    per_task = []
    for task in x:
        wins = 0.0
        for a, b in itertools.product(x[task], y[task]):
            if a == b:
                wins += 0.5
            elif (a > b) == (better == "higher"):
                wins += 1.0
        per_task.append(wins / (len(x[task]) * len(y[task])))
    return sum(per_task) / len(per_task)


# --------------------------------------------------------------------------- intervals


@pytest.mark.parametrize("statistic,fn", [("iqm", _direct_iqm), ("mean", _direct_mean)])
@pytest.mark.parametrize("method", ["percentile", "basic", "BCa"])
def test_interval_equals_direct_scipy_call(statistic, fn, method) -> None:
    got = seed_interval(SCORES, statistic, rng=42, n_resamples=N, method=method)
    low, high = _direct((SCORES["block"], SCORES["gm_fast"]), fn, 42, method)
    assert (got.low, got.high) == (low, high)  # exact
    assert got.point == float(fn(SCORES["block"], SCORES["gm_fast"], axis=-1))
    assert (got.n_seeds, got.n_tasks, got.method, got.confidence, got.n_resamples) == (
        12, 2, method, 0.95, N)
    assert got.low < got.point < got.high


def test_interval_reproducible_and_order_free() -> None:
    a = seed_interval(SCORES, rng=7, n_resamples=N)
    assert seed_interval(SCORES, rng=7, n_resamples=N) == a
    assert seed_interval(SCORES, rng=np.random.default_rng(7), n_resamples=N) == a
    # Listing tasks or seeds in another order changes nothing.
    shuffled = {"gm_fast": SCORES["gm_fast"][::-1], "block": SCORES["block"][[3, 0, 4, 1, 2]]}
    assert seed_interval(shuffled, rng=7, n_resamples=N) == a
    assert seed_interval(SCORES, rng=8, n_resamples=N) != a
    # A Generator is consumed: two draws from one differ.
    g = np.random.default_rng(7)
    assert seed_interval(SCORES, rng=g, n_resamples=N) != seed_interval(SCORES, rng=g,
                                                                       n_resamples=N)


def test_stratified_resamples_keep_each_tasks_seed_count() -> None:
    # Task "big" is 1000× the scale of task "small": a pooled (unstratified) resample would
    # draw a varying number of big values; a stratified one always draws exactly 5.
    scores = {"small": np.array([0.1, 0.2, 0.3]), "big": np.array([1e3, 2e3, 3e3, 4e3, 5e3])}

    def n_big(*samples: np.ndarray, axis: int) -> np.ndarray:
        return np.sum(np.concatenate(samples, axis=axis) > 500.0, axis=axis)

    r = seed_interval(scores, n_big, rng=0, n_resamples=N)
    assert (r.point, r.low, r.high) == (5.0, 5.0, 5.0)

    # The statistic sees one resample per task, each of its own size, drawn from its own values.
    seen: list[tuple[tuple[int, ...], bool]] = []

    def spy(*samples: np.ndarray, axis: int) -> np.ndarray:
        big, small = samples  # sorted task order: "big" < "small"
        seen.append(((small.shape[-1], big.shape[-1]),
                     bool((small < 1).all() and (big >= 1e3).all())))
        return np.mean(small, axis=axis)

    seed_interval(scores, spy, rng=0, n_resamples=N)
    assert all(shape == (3, 5) and ok for shape, ok in seen)

    # And the mean of per-task means has the interval of the small task's mean + a constant:
    # the big task's resampled mean varies, but never by mixing in small values.
    const = {"small": scores["small"], "big": np.full(5, 1e3)}
    m = seed_interval(const, "mean", rng=0, n_resamples=N)
    assert m.low >= (0.1 + 1e3) / 2 - 1e-9 and m.high <= (0.3 + 1e3) / 2 + 1e-9


# --------------------------------------------------------------------------- IQM


def _brute_iqm(x: np.ndarray) -> float:
    s = sorted(x.tolist())
    cut = (len(s) * 25) // 100  # trim_mean rounds int(0.25 n) down
    kept = s[cut:len(s) - cut]
    return sum(kept) / len(kept)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 17])
def test_iqm_equals_sort_and_trim(n: int) -> None:
    x = np.random.default_rng(n).normal(size=n) ** 3
    assert iqm(x) == pytest.approx(_brute_iqm(x), rel=1e-12, abs=1e-15)


def test_iqm_hand_values_and_rounding() -> None:
    assert iqm([1, 2, 3, 100]) == 2.5  # n = 4: cut 1 each end
    assert iqm([1, 2, 3, 4, 100]) == 3.0  # n = 5: int(1.25) = 1 cut each end, mean of 2, 3, 4
    assert iqm([1, 2, 100]) == pytest.approx(103 / 3)  # n = 3: int(0.75) = 0, plain mean
    assert iqm([[1, 2], [3, 100]]) == 2.5  # flattened
    assert aggregate_scores({"a": [1, 2], "b": [3, 100]}, "iqm") == 2.5  # pooled across tasks
    assert aggregate_scores({"a": [1, 2], "b": [3, 4, 5, 100]}, "mean") == pytest.approx(
        (1.5 + 28) / 2)  # mean of per-task means, not the pooled mean


# --------------------------------------------------------------------------- improvement

X = {"a": np.array([1.0, 2.0, 2.0, 5.0]), "b": np.array([10.0, 10.0, 30.0])}
Y = {"a": np.array([2.0, 3.0, 0.5]), "b": np.array([10.0, 20.0, 20.0, 40.0, 5.0])}


@pytest.mark.parametrize("better", ["higher", "lower"])
def test_poi_equals_double_loop_with_ties(better: str) -> None:
    got = probability_of_improvement(X, Y, better=better)
    assert got == pytest.approx(_brute_poi(X, Y, better), abs=1e-15)
    # Identities: direction flips sides; P(X beats Y) + P(Y beats X) = 1 (ties split).
    other = "lower" if better == "higher" else "higher"
    assert got == pytest.approx(probability_of_improvement(Y, X, better=other), abs=1e-15)
    assert got + probability_of_improvement(Y, X, better=better) == pytest.approx(1.0)
    # Per task it is scipy's Mann–Whitney U over n·m (rliable's definition).
    sign = 1 if better == "higher" else -1
    u = np.mean([stats.mannwhitneyu(sign * X[t], sign * Y[t]).statistic
                 / (len(X[t]) * len(Y[t])) for t in X])
    assert got == pytest.approx(u, abs=1e-15)


def test_poi_hand_values() -> None:
    # Energy (lower is better): x always lower → 1; identical samples → 0.5 (rliable's case).
    assert probability_of_improvement({"t": [1, 2]}, {"t": [3, 4]}, better="lower") == 1.0
    assert probability_of_improvement({"t": [1, 2]}, {"t": [3, 4]}, better="higher") == 0.0
    assert probability_of_improvement({"t": [1, 2]}, {"t": [1, 2]}, better="lower") == 0.5
    assert probability_of_improvement({"t": [1, 1]}, {"t": [1]}, better="higher") == 0.5


def test_poi_interval_equals_direct_scipy_call() -> None:
    got = poi_interval(X, Y, better="lower", rng=5, n_resamples=N)

    def poi(xa, xb, ya, yb, axis):
        def frac(x, y):
            return (np.sum(x[..., :, None] > y[..., None, :], axis=(-2, -1))
                    + 0.5 * np.sum(x[..., :, None] == y[..., None, :], axis=(-2, -1))) / (
                x.shape[-1] * y.shape[-1])
        return (frac(xa, ya) + frac(xb, yb)) / 2

    # The module orients by negating (lower is better) and sorts each task's values.
    data = tuple(np.sort(-v) for v in (X["a"], X["b"], Y["a"], Y["b"]))
    low, high = _direct(data, poi, 5)
    assert got.low == pytest.approx(low, abs=1e-15) and got.high == pytest.approx(high, abs=1e-15)
    assert got.point == pytest.approx(_brute_poi(X, Y, "lower"), abs=1e-15)
    assert (got.n_seeds_x, got.n_seeds_y, got.n_tasks, got.better) == (7, 8, 2, "lower")
    assert poi_interval(X, Y, better="lower", rng=5, n_resamples=N) == got


# --------------------------------------------------------------------------- verdicts


def _iv(low: float, high: float, statistic: str = "iqm") -> SeedInterval:
    return SeedInterval(statistic, (low + high) / 2, low, high, 5, 1, "percentile", 0.95, N)


def test_tie_rule() -> None:
    lo, hi = _iv(0.10, 0.20), _iv(0.30, 0.40)
    assert interval_verdict(lo, hi, better="lower") == "better"
    assert interval_verdict(lo, hi, better="higher") == "worse"
    assert interval_verdict(hi, lo, better="lower") == "worse"
    assert interval_verdict(hi, lo, better="higher") == "better"
    # Overlap of any size — including only touching — is a tie, whatever the points say.
    assert interval_verdict(_iv(0.10, 0.31), hi, better="lower") == "tie"
    assert interval_verdict(_iv(0.10, 0.30), hi, better="lower") == "tie"
    assert interval_verdict(_iv(0.0, 1.0), hi, better="higher") == "tie"  # nested
    with pytest.raises(ValueError, match="cannot compare"):
        interval_verdict(lo, _iv(0.3, 0.4, "mean"), better="lower")
    with pytest.raises(ValueError, match="better must be"):
        interval_verdict(lo, hi, better="smaller")


def test_reference_value() -> None:
    a = _iv(0.10, 0.20)
    assert reference_verdict(a, 0.25, better="lower") == "better"
    assert reference_verdict(a, 0.25, better="higher") == "worse"
    assert reference_verdict(a, 0.05, better="lower") == "worse"
    assert reference_verdict(a, 0.05, better="higher") == "better"
    assert reference_verdict(a, 0.15, better="lower") == "tie"  # inside
    assert reference_verdict(a, 0.20, better="lower") == "tie"  # touching
    assert reference_verdict(a, 0.10, better="higher") == "tie"
    # A deterministic reference over several tasks: its statistic on the learner's seed counts.
    ref = aggregate_scores({"a": np.full(5, 0.3), "b": np.full(3, 0.5)}, "iqm")
    assert ref == pytest.approx(0.35)  # n = 8, 2 cut each end: mean(0.3, 0.3, 0.3, 0.5)
    assert reference_verdict(_iv(0.30, 0.34), ref, better="lower") == "better"
    with pytest.raises(ValueError, match="reference must be finite"):
        reference_verdict(a, float("nan"), better="lower")


def test_compare_seeds_end_to_end() -> None:
    rng = np.random.default_rng(3)
    good = {t: rng.normal(0.30, 0.01, 6) for t in ("s1", "s2")}  # energy: lower is better
    bad = {t: rng.normal(0.50, 0.01, 8) for t in ("s1", "s2")}
    near = {t: v + rng.normal(0.0, 0.01, v.size) for t, v in good.items()}
    c = compare_seeds(good, bad, better="lower", rng=1, n_resamples=N)
    assert c.verdict == "better" and c.poi.point == 1.0 and c.poi.low == 1.0
    assert c.x == seed_interval(good, rng=1, n_resamples=N)
    assert compare_seeds(bad, good, better="lower", rng=1, n_resamples=N).verdict == "worse"
    assert compare_seeds(good, bad, better="higher", rng=1, n_resamples=N).verdict == "worse"
    assert compare_seeds(good, near, better="lower", rng=1, n_resamples=N).verdict == "tie"
    with pytest.raises(ValueError, match="different tasks"):
        compare_seeds(good, {"s1": bad["s1"]}, better="lower", rng=1, n_resamples=N)


# --------------------------------------------------------------------------- hypervolume


def test_hypervolume_seeds_reuses_hypervolume_2d() -> None:
    ref = (1.0, 1.0)
    fronts = [
        np.array([[0.5, 0.5]]),  # 0.25
        np.array([[0.2, 0.8], [0.6, 0.4]]),  # 0.4·0.2 + 0.4·0.6 = 0.32
        np.array([[0.1, 0.9], [0.3, 0.3], [0.5, 0.6]]),  # dominated point ignored
        np.empty((0, 2)),  # 0
        np.array([[1.2, 0.1]]),  # outside the box: 0
    ]
    hv = hypervolume_seeds(fronts, ref, rng=4, n_resamples=N)
    assert hv.per_seed["all"] == tuple(hypervolume_2d(f, ref) for f in fronts)
    assert hv.per_seed["all"][:2] == pytest.approx((0.25, 0.32))
    assert hv.iqm == seed_interval(hv.per_seed, "iqm", rng=4, n_resamples=N)
    assert hv.mean == seed_interval(hv.per_seed, "mean", rng=4, n_resamples=N)
    assert hv.iqm.n_seeds == 5 and hv.ref == ref
    # Per task: a mapping gives a stratified interval over tasks.
    by_task = hypervolume_seeds({"a": fronts[:3], "b": fronts[1:]}, ref, rng=4, n_resamples=N)
    assert by_task.iqm.n_tasks == 2 and by_task.iqm.n_seeds == 7
    with pytest.raises(ValueError, match="ref must be two finite numbers"):
        hypervolume_seeds(fronts, (1.0,), rng=4, n_resamples=N)
    with pytest.raises(ValueError, match="list of per-seed fronts"):
        hypervolume_seeds({"a": fronts[1]}, ref, rng=4, n_resamples=N)


# --------------------------------------------------------------------------- table


def _long() -> pd.DataFrame:
    rows = []
    rng = np.random.default_rng(11)
    for alg, loc in (("ppo", 0.3), ("fbl-la", 0.5)):
        for task, n in (("block", 5), ("gm_fast", 6)):
            for s in range(n):
                rows.append((alg, task, s, float(rng.normal(loc, 0.05))))
    return pd.DataFrame(rows, columns=["algorithm", "task", "seed", "value"])


def test_seed_table_matches_intervals_and_ignores_row_order() -> None:
    df = _long()
    t = seed_table(df, seed=9, n_resamples=N)
    assert list(t["algorithm"]) == ["ppo", "fbl-la"]
    scores = scores_by_algorithm(df)["ppo"]
    q = seed_interval(scores, "iqm", rng=9, n_resamples=N)
    m = seed_interval(scores, "mean", rng=9, n_resamples=N)
    row = t.iloc[0]
    assert (row["iqm"], row["iqm_low"], row["iqm_high"]) == (q.point, q.low, q.high)
    assert (row["mean"], row["mean_low"], row["mean_high"]) == (m.point, m.low, m.high)
    assert (row["n_tasks"], row["n_seeds"], row["method"]) == (2, 11, "percentile")
    shuffled = df.sample(frac=1.0, random_state=0)  # algorithms keep first-appearance order
    by_alg = seed_table(shuffled, seed=9, n_resamples=N).set_index("algorithm").sort_index()
    pd.testing.assert_frame_equal(by_alg, t.set_index("algorithm").sort_index())
    # A row does not depend on which other algorithms are in the table.
    alone = seed_table(df[df["algorithm"] == "fbl-la"], seed=9, n_resamples=N)
    pd.testing.assert_frame_equal(alone, t.iloc[[1]].reset_index(drop=True))
    md = seed_table_markdown(t)
    assert sum(ln.startswith("| ") for ln in md.splitlines()) == 3  # header + 2 algorithms
    assert f"{q.point:.4g} [{q.low:.4g}, {q.high:.4g}]" in md
    assert "2,000 resamples" in md and "tie" in md


def test_seed_table_bad_input() -> None:
    df = _long()
    with pytest.raises(ValueError, match="repeated"):
        seed_table(pd.concat([df, df.iloc[[0]]]), seed=0, n_resamples=N)
    with pytest.raises(ValueError, match="covers tasks"):
        seed_table(df[~((df["algorithm"] == "ppo") & (df["task"] == "block"))], seed=0,
                   n_resamples=N)
    with pytest.raises(ValueError, match="lacks column"):
        seed_table(df.drop(columns="seed"), seed=0, n_resamples=N)
    bad = df.copy()
    bad.loc[3, "value"] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        seed_table(bad, seed=0, n_resamples=N)
    with pytest.raises(ValueError, match="seed must be an int"):
        seed_table(df, seed=np.random.default_rng(0), n_resamples=N)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: iqm([]), "no values"),
        (lambda: iqm([1.0, np.nan]), "NaN"),
        (lambda: seed_interval({}, rng=0), "no task"),
        (lambda: seed_interval({"a": []}, rng=0), "no values"),
        (lambda: seed_interval({"a": [1.0, np.inf]}, rng=0), "infinite"),
        (lambda: seed_interval({"a": [0.3]}, rng=0), "1 seed"),
        (lambda: seed_interval({"a": [0.3, 0.4], "b": [0.5]}, rng=0), r"\['b'\] has 1 seed"),
        (lambda: seed_interval([0.3, 0.4], rng=0), "mapping"),
        (lambda: seed_interval({"a": [1, 2]}, "median", rng=0), "statistic must be"),
        (lambda: seed_interval({"a": [1, 2]}, rng=0, method="bc"), "method must be"),
        (lambda: seed_interval({"a": [1, 2]}, rng=0, confidence=95), "confidence"),
        (lambda: seed_interval({"a": [1, 2]}, rng=None), "rng must be"),
        (lambda: poi_interval({"a": [1]}, {"a": [1, 2]}, better="lower", rng=0), "1 seed"),
        (lambda: seed_interval({"a": [1, 1, 1]}, rng=0, n_resamples=N, method="BCa"),
         "degenerate"),
    ],
)
def test_bad_input_is_a_one_line_value_error(call, match) -> None:
    with pytest.raises(ValueError, match=match) as e:
        call()
    assert "\n" not in str(e.value)


def test_degenerate_but_valid_data() -> None:
    # Every seed equal: the percentile interval is the point (zero width), which is honest.
    r = seed_interval({"a": [0.25, 0.25, 0.25]}, rng=0, n_resamples=N)
    assert (r.point, r.low, r.high) == (0.25, 0.25, 0.25)
    # A point estimate accepts a single seed; only intervals refuse it.
    assert aggregate_scores({"a": [0.3]}) == 0.3
    assert probability_of_improvement({"a": [1]}, {"a": [2]}, better="lower") == 1.0


def test_defaults_are_rliables() -> None:
    r = seed_interval(SCORES, rng=0)
    assert (r.n_resamples, r.method, r.confidence) == (50_000, "percentile", 0.95)
