"""Fronts, summary tables and the written report (CSV tables, figures, REPORT.md).

Normalisation shared by all algorithms: ``scale = (s1, s2)`` with s1 = the largest f1 and
s2 = the largest energy_fraction over the feasible trials of *all* algorithms in the report
(a zero maximum is replaced by 1). It is used both for the ω1 intervals of the hull vertices
and for the representative trial: the feasible non-dominated trial minimising
``ω1·f1/s1 + (1 − ω1)·energy_fraction/s2`` at the study's scenario ω1 (default 0.3); ties go to
the smaller f1, then the smaller trial number. The representative is therefore the hull
vertex whose ω1 interval contains the study's ω1.

The hypervolume uses one reference point for every algorithm, :data:`DEFAULT_REF` = (1, 1)
unless the caller passes another; it is written in summary.csv and REPORT.md. With f1 of order
1e-3 that volume is about 1 − energy, so a second one, ``hv_const_box``, is bounded by the best
feasible trial of ``const`` (its f1 and energy) when the report holds one: only trade-offs
better than the best constant action in both objectives count there.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ._hull import lower_hull
from ._pareto import DEFAULT_REF, hypervolume_2d
from ._stats import DEFAULT_ALPHA, add_intervals
from ._table import ReportError, algo_order, feasible_trials, learner_algos
from ._trial_tables import read_trial_csv

FRONT_COLUMNS: tuple[str, ...] = (
    "study", "algo", "number", "w1", "param", "param_value", "f1", "energy_fraction",
    "f1_ucb", "feasible_episode_fraction", "non_dominated", "supported", "on_hull",
    "w1_low", "w1_high", "score", "representative", "artifact_dir",
)  # fmt: skip


SUMMARY_COLUMNS: tuple[str, ...] = (
    "algo", "status", "studies", "trials", "complete", "pruned", "feasible", "non_dominated",
    "hull_points", "hypervolume", "ref_f1", "ref_energy", "hv_const_box", "min_energy",
    "min_energy_f1",
    "min_energy_trial", "representative", "representative_study", "representative_w1",
    "representative_f1", "representative_energy", "train_ms_per_step_mean",
    "train_ms_per_step_std",
)  # fmt: skip


FIGURES: tuple[str, ...] = (
    "pareto", "cdf_unavailability", "cdf_energy", "cdf_bursts", "train_reward",
)  # fmt: skip


@dataclass(frozen=True)
class Fronts:
    """Result of :func:`compute_fronts`, consumed unchanged by the CSVs and the figures.

    Attributes:
        fronts: one row per feasible trial (:data:`FRONT_COLUMNS`).
        summary: one row per algorithm, including those without a feasible trial.
        ref: the hypervolume reference point (f1, energy_fraction).
        scale: the shared normalisation (s1, s2) of the ω1 intervals and the representative.
        algos: algorithm names in display order.
    """

    fronts: pd.DataFrame
    summary: pd.DataFrame
    ref: tuple[float, float]
    scale: tuple[float, float]
    algos: list[str]
    learners: frozenset[str] = frozenset()  # the algorithms that learn (the rest: references)


@dataclass(frozen=True)
class MissingArtifact:
    """A COMPLETE trial whose artifact files are not all on this machine."""

    study: str
    algo: str
    number: int
    artifact_dir: str | None
    missing: tuple[str, ...]


def shared_scale(feasible: pd.DataFrame) -> tuple[float, float]:
    """(max f1, max energy_fraction) over all feasible trials; a non-positive max becomes 1."""

    def pick(col: str) -> float:
        v = feasible[col].to_numpy(dtype=float) if len(feasible) else np.empty(0)
        m = float(np.nanmax(v)) if np.isfinite(v).any() else 0.0
        return m if m > 0 else 1.0

    return pick("f1"), pick("energy_fraction")


def _algo_front(g: pd.DataFrame, scale: tuple[float, float]) -> pd.DataFrame:
    """Hull flags, intervals, scores and the representative for one algorithm's feasible rows."""
    g = g.copy()
    pts = g[["f1", "energy_fraction"]].to_numpy(dtype=float)
    hull = lower_hull(pts, scale)
    g["non_dominated"] = hull.non_dominated
    g["supported"] = hull.supported
    g["on_hull"] = hull.on_hull
    g["w1_low"] = hull.w1_low
    g["w1_high"] = hull.w1_high
    w = float(g["scenario_w1"].iloc[0]) if np.isfinite(g["scenario_w1"].iloc[0]) else 0.3
    g["score"] = w * pts[:, 0] / scale[0] + (1.0 - w) * pts[:, 1] / scale[1]
    g["representative"] = False
    nd = g[g["non_dominated"]]
    if not nd.empty:
        best = nd.sort_values(["score", "f1", "number"], kind="stable").index[0]
        g.loc[best, "representative"] = True
    return g


def const_box(feasible: pd.DataFrame) -> tuple[float, float] | None:
    """(f1, energy) of the least-energy feasible ``const`` trial, the box of ``hv_const_box``;
    None without one."""
    c = feasible[feasible["algo"] == "const"]
    if c.empty:
        return None
    best = c.sort_values(["energy_fraction", "f1"], kind="stable").iloc[0]
    return float(best["f1"]), float(best["energy_fraction"])


def _summary_row(
    algo: str, all_rows: pd.DataFrame, front: pd.DataFrame, ref: tuple[float, float],
    box: tuple[float, float] | None = None,
) -> dict:
    complete = all_rows[all_rows["state"] == "COMPLETE"]
    ms = complete["train_ms_per_step"].to_numpy(dtype=float)
    ms = ms[np.isfinite(ms)]
    row = dict.fromkeys(SUMMARY_COLUMNS, np.nan)
    row.update(
        algo=algo,
        studies=";".join(sorted(all_rows["study"].astype(str).unique())),
        trials=len(all_rows),
        complete=len(complete),
        pruned=int((all_rows["state"] == "PRUNED").sum()),
        feasible=len(front),
        non_dominated=int(front["non_dominated"].sum()) if len(front) else 0,
        hull_points=len(front[front["on_hull"]].drop_duplicates(["f1", "energy_fraction"]))
        if len(front)
        else 0,
        hypervolume=hypervolume_2d(front[["f1", "energy_fraction"]].to_numpy(float), ref),
        ref_f1=ref[0],
        ref_energy=ref[1],
        hv_const_box=hypervolume_2d(front[["f1", "energy_fraction"]].to_numpy(float), box)
        if box is not None else np.nan,
        train_ms_per_step_mean=float(ms.mean()) if ms.size else np.nan,
        train_ms_per_step_std=float(ms.std(ddof=1)) if ms.size > 1 else np.nan,
    )
    if len(complete) == 0:
        row["status"] = "no complete trial"
    elif len(front) == 0:
        row["status"] = "no feasible trial"
    else:
        row["status"] = "ok"
        least = front.sort_values(["energy_fraction", "f1", "number"], kind="stable").iloc[0]
        row.update(min_energy=least["energy_fraction"], min_energy_f1=least["f1"],
                   min_energy_trial=int(least["number"]))  # fmt: skip
        rep = front[front["representative"]].iloc[0]
        row.update(representative=int(rep["number"]), representative_study=rep["study"],
                   representative_w1=rep["w1"], representative_f1=rep["f1"],
                   representative_energy=rep["energy_fraction"])  # fmt: skip
    return row


def compute_fronts(
    df: pd.DataFrame,
    ref: Sequence[float] = DEFAULT_REF,
    scale: Sequence[float] | None = None,
) -> Fronts:
    """Per algorithm: feasible trials → non-dominated set → lower hull, HV and representative.

    Args:
        df: a trials table (:mod:`._table`; any states).
        ref: hypervolume reference point shared by all algorithms.
        scale: normalisation (s1, s2); default :func:`shared_scale` of all feasible trials.
    """
    if "f1_ucb" not in df.columns:
        df = add_intervals(df)
    ref_t = (float(ref[0]), float(ref[1]))
    feas = feasible_trials(df)
    scale_t = shared_scale(feas) if scale is None else (float(scale[0]), float(scale[1]))
    algos = algo_order(df)
    box = const_box(feas)
    parts, rows = [], []
    for algo in algos:
        g = feas[feas["algo"] == algo]
        front = _algo_front(g, scale_t) if len(g) else g.assign(
            non_dominated=False, supported=False, on_hull=False, w1_low=np.nan,
            w1_high=np.nan, score=np.nan, representative=False)  # fmt: skip
        parts.append(front)
        rows.append(_summary_row(algo, df[df["algo"] == algo], front, ref_t, box))
    fronts = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    for col in FRONT_COLUMNS:
        if col not in fronts.columns:
            fronts[col] = pd.Series(dtype=float)
    fronts = fronts[list(FRONT_COLUMNS)]
    for col in ("non_dominated", "supported", "on_hull", "representative"):
        fronts[col] = fronts[col].astype(bool)
    summary = pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))
    # trial numbers stay integers beside an algorithm without one (NaN made them 3.0)
    for col in ("min_energy_trial", "representative"):
        summary[col] = pd.to_numeric(summary[col], errors="coerce").astype("Int64")
    return Fronts(fronts, summary, ref_t, scale_t, algos, frozenset(learner_algos(df)))


def train_time_table(df: pd.DataFrame) -> pd.DataFrame:
    """Table III analogue: training time per step (ms) per algorithm over COMPLETE trials."""
    rows = []
    for algo in algo_order(df):
        g = df[(df["algo"] == algo) & (df["state"] == "COMPLETE")]
        ms = g["train_ms_per_step"].to_numpy(dtype=float)
        ms = ms[np.isfinite(ms)]
        steps = pd.to_numeric(g.get("train_steps", pd.Series(dtype=float)), errors="coerce")
        rows.append({
            "algo": algo,
            "trials": int(ms.size),
            "ms_per_step_mean": float(ms.mean()) if ms.size else np.nan,
            "ms_per_step_std": float(ms.std(ddof=1)) if ms.size > 1 else np.nan,
            "train_steps_mean": float(steps.mean()) if steps.notna().any() else np.nan,
        })  # fmt: skip
    return pd.DataFrame(
        rows, columns=["algo", "trials", "ms_per_step_mean", "ms_per_step_std", "train_steps_mean"]
    )


def _read_csv(adir: object, name: str, columns: Sequence[str]) -> pd.DataFrame | None:
    """``adir/name`` as a DataFrame when it exists (as a file, or as the trial's rows in its
    study's table: ``_trial_tables``) and has ``columns``; else None."""
    if not isinstance(adir, str) or not adir:
        return None
    try:
        data = read_trial_csv(Path(adir), name)
    except (OSError, ValueError):
        return None
    if data is None:
        return None
    if not set(columns) <= set(data.columns):
        return None
    return data


@dataclass(frozen=True)
class _RepData:
    episodes: dict[str, pd.DataFrame]
    bursts: dict[str, pd.DataFrame]
    curves: dict[str, pd.DataFrame]


def _representative_data(fronts: Fronts, untrusted: set[tuple[str, int]]) -> _RepData:
    """The representatives' per-episode data; none is read from a trial whose artifacts are
    missing or changed since it completed (listed in REPORT.md instead)."""
    reps = fronts.fronts[fronts.fronts["representative"]]
    ep, bu, cu = {}, {}, {}
    for algo in fronts.algos:
        r = reps[reps["algo"] == algo]
        if r.empty or (r["study"].iloc[0], int(r["number"].iloc[0])) in untrusted:
            continue
        adir = r["artifact_dir"].iloc[0]
        episodes = _read_csv(adir, "episodes.csv", ("unavailability", "energy_fraction"))
        if episodes is not None:
            ep[algo] = episodes
        bursts = _read_csv(adir, "bursts.csv", ("length", "count"))
        if bursts is not None:
            bu[algo] = bursts
        if algo in fronts.learners:
            curve = _read_csv(adir, "train_curve.csv", ("episode", "mean_reward"))
            if curve is not None:
                cu[algo] = curve
    return _RepData(ep, bu, cu)


def training_curves(trials: pd.DataFrame, learners: Collection[str],
                    untrusted: set[tuple[str, int]]) -> dict[str, pd.DataFrame]:
    """Per learner, over all its complete trials (feasible or not: a learner with no feasible
    trial is where one wants its curve): the median training reward per episode with its
    quartiles. Columns: episode, mean_reward (the median), q25, q75, trials."""
    out: dict[str, pd.DataFrame] = {}
    done = trials[trials["state"] == "COMPLETE"]
    for algo in (a for a in algo_order(trials) if a in learners):
        parts, agents = [], set()
        for r in done[done["algo"] == algo].itertuples(index=False):
            if (r.study, int(r.number)) in untrusted or not isinstance(r.artifact_dir, str):
                continue
            agent = getattr(r, "shared_agent_sha256", None)
            if isinstance(agent, str):  # a conditioned study: one training, one curve
                if agent in agents:
                    continue
                agents.add(agent)
            curve = _read_csv(r.artifact_dir, "train_curve.csv", ("episode", "mean_reward"))
            if curve is not None and len(curve):
                parts.append(curve[["episode", "mean_reward"]])
        if not parts:
            continue
        g = pd.concat(parts).groupby("episode")["mean_reward"]
        out[algo] = pd.DataFrame({"mean_reward": g.median(), "q25": g.quantile(0.25),
                                  "q75": g.quantile(0.75), "trials": g.size()}).reset_index()
    return out


# ------------------------------------------------------------------------------- formatting


def _thresholds(trials: pd.DataFrame) -> tuple[float, float]:
    """(A_th, feasible fraction) of the stored scenarios (the defaults where none is stored)."""
    from linkadapt.envs import ScenarioConfig

    default = ScenarioConfig()
    a_th = pd.to_numeric(trials["availability_th"], errors="coerce").dropna()
    frac = pd.to_numeric(trials["feasible_fraction_th"], errors="coerce").dropna()
    return (float(a_th.iloc[0]) if len(a_th) else default.availability_th,
            float(frac.iloc[0]) if len(frac) else default.feasible_fraction)


# ---------------------------------------------------------------------------------- writing


@dataclass(frozen=True)
class ReportInfo:
    """Everything a report shows, computed once and drawn by nobody here: the CSV tables, the
    Markdown and the figures are all rendered from this one object."""

    storage_label: str
    trials: pd.DataFrame
    fronts: Fronts
    train_time: pd.DataFrame
    missing: list[MissingArtifact]
    rep: _RepData  # the representatives' per-episode data (none from untrusted folders)
    availability_th: float
    feasible_fraction: float
    importances: pd.DataFrame  # study, param, importance (``--space tune`` studies)


def build_report_info(
    trials: pd.DataFrame,
    storage_label: str,
    missing: Sequence[MissingArtifact] = (),
    importances: pd.DataFrame | None = None,
    ref: Sequence[float] = DEFAULT_REF,
    alpha: float = DEFAULT_ALPHA,
) -> ReportInfo:
    """Compute fronts, hulls, hypervolumes, representatives and checks from a trials table.

    ``storage_label`` names where the trials came from (REPORT.md shows it); ``missing`` lists
    the trials whose artifacts are not on this machine or changed (their per-episode data is
    not read); ``importances`` has columns study, param, importance.

    Raises:
        ReportError: no trial, or no COMPLETE trial.
    """
    if trials.empty:
        raise ReportError("no trials to report: the storage holds no linkadapt study, or its "
                          "studies have no trial")
    if not (trials["state"] == "COMPLETE").any():
        raise ReportError(f"no complete trial among the {len(trials)} trials in storage")
    trials = add_intervals(trials, alpha)
    fronts = compute_fronts(trials, ref)
    a_th, frac = _thresholds(trials)
    untrusted = {(m.study, m.number) for m in missing}
    rep = _representative_data(fronts, untrusted)
    rep = dataclasses.replace(rep, curves=training_curves(trials, fronts.learners, untrusted))
    if importances is None:
        importances = pd.DataFrame(columns=["study", "param", "importance"])
    return ReportInfo(storage_label, trials, fronts, train_time_table(trials), list(missing),
                      rep, a_th, frac, importances)
