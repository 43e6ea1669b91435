"""Tiny real inputs for every figure the toolkit draws: the numbers of a `linkadapt demo` run
(its trials table, artifacts written as the trials write them), a block-fading scenario's
seeds as the scenario diagnostic holds them, and the verdicts' rows."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from linkadapt.analysis import ReportInfo, build_report_info
from linkadapt.analysis._interval_plot import IntervalRow

#: A `linkadapt demo` run's trials: algo -> (kind, [(f1, energy_fraction, feasible episode
#: fraction), ...]). fbl-la and olla share f1 = 0.00145 at nearly one energy, mr and the genie
#: f1 = 0.00144: the references pile up where a figure must keep them apart.
DEMO: dict[str, tuple[str, list[tuple[float, float, float]]]] = {
    "sac": ("sb3", [(0.00696, 0.2543, 0.905), (0.00695, 0.2539, 0.905),
                    (0.00479, 0.2828, 0.935), (0.0059, 0.2726, 0.92)]),
    "ql": ("ql", [(0.05416, 0.2815, 0.0), (0.32781, 0.1756, 0.0), (0.05342, 0.0996, 0.0),
                  (0.63055, 0.1346, 0.0)]),
    "mr": ("reference", [(0.00144, 1.0, 0.99)]),
    "genie": ("reference", [(0.00144, 0.010975, 0.99)]),
    "fbl-la": ("reference", [(0.00145, 0.0278, 0.035), (0.00145, 0.1404, 0.93),
                             (0.00148, 0.0160, 0.0), (0.00145, 0.0503, 0.82),
                             (0.00145, 0.0345, 0.235), (0.00145, 0.0419, 0.61),
                             (0.00145, 0.0566, 0.865), (0.00145, 0.1187, 0.92)]),
    "olla": ("reference", [(0.00145, 0.1438, 0.91), (0.00156, 0.0217, 0.0),
                           (0.00145, 0.0679, 0.31), (0.00145, 0.1499, 0.91)]),
}
EPISODES, SLOTS = 200, 500


def _artifacts(adir: Path, rng: np.random.Generator, energy: float, learner: bool) -> None:
    adir.mkdir(parents=True)
    unavail = np.clip(rng.exponential(0.008, EPISODES) - 0.002, 0.0, 0.05).round(3)
    pd.DataFrame({
        "episode": np.arange(EPISODES), "seed": 10_000 + np.arange(EPISODES),
        "availability": 1.0 - unavail, "unavailability": unavail,
        "energy_fraction": np.clip(rng.normal(energy, 0.2 * energy, EPISODES), 0.0, 1.0),
        "mean_reward": rng.normal(0.0, 1e-4, EPISODES),
        "max_consecutive_outages": rng.integers(0, 10, EPISODES),
    }).to_csv(adir / "episodes.csv", index=False)  # fmt: skip
    lengths = np.arange(1, 11)
    counts = np.maximum((60 * rng.uniform(0.2, 1.0) * 0.6 ** lengths).astype(int), 1)
    pd.DataFrame({"length": lengths, "count": counts}).to_csv(adir / "bursts.csv", index=False)
    if learner:  # the quick preset trains two episodes
        pd.DataFrame({"episode": [1, 2], "mean_reward": rng.normal(0.1, 0.1, 2)}).to_csv(
            adir / "train_curve.csv", index=False)
    (adir / "metrics.json").write_text(json.dumps({"ok": True}))


def demo_trials(root: Path) -> pd.DataFrame:
    """The demo's trials table, each trial's artifacts written under ``root``."""
    rng = np.random.default_rng(0)
    rows = []
    for rank, (algo, (kind, trials)) in enumerate(DEMO.items()):
        for i, (f1, energy, frac) in enumerate(trials):
            adir = root / f"{algo}-quick" / f"trial-{i}"
            _artifacts(adir, rng, energy, kind != "reference")
            rows.append({
                "study": f"{algo}-quick", "algo": algo, "preset": "quick", "space": "paper",
                "number": i, "state": "COMPLETE", "w1": 0.3, "param": None,
                "param_value": np.nan, "f1": f1, "energy_fraction": energy,
                "feasible_episode_fraction": frac, "constraint": 0.9 - frac,
                "feasible": frac >= 0.9, "artifact_dir": str(adir),
                "train_ms_per_step": 10.0 if kind != "reference" else np.nan,
                "scenario_w1": 0.3, "availability_th": 0.98, "feasible_fraction_th": 0.9,
                "kind": kind, "algo_rank": rank, "test_episodes": EPISODES,
                "test_slots_per_episode": SLOTS, "f1_slots": round(f1 * EPISODES * SLOTS),
                "burst_th": 2.0,
            })  # fmt: skip
    return pd.DataFrame(rows)


def demo_info(root: Path) -> ReportInfo:
    return build_report_info(demo_trials(root), "a demo run")


#: Block fading's references at their edges (f1, energy): all at one f1 but const.
BLOCK_REFS = {"genie": (0.00150, 0.0108), "fbl-la": (0.00151, 0.0725),
              "causal": (0.00150, 0.0312), "causal-h": (0.00152, 0.0232),
              "const": (0.00450, 0.2300)}
#: The twelve learners the block scenario trains (label, family), five seeds each.
BLOCK_LEARNERS = [("sac", "sac"), ("ddpg", "ddpg"), ("ql", "ql"), ("sac-sbx", "sac"),
                  ("ddpg-sbx", "ddpg"), ("sac-h11", "sac"), ("sac-sbx-h10f", "sac"),
                  ("sac-sbx-flag", "sac"), ("sac-sbx-log-h10f", "sac"),
                  ("sac-sbx-100k", "sac"), ("sac-sbx-50k", "sac"), ("sac-sbx-50k-utd2", "sac")]


def block_seeds() -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """(points, refs, edges) of a block-fading scenario as ``write_scenarios`` passes them:
    every trial of every seed, with infeasible trials far right, a seed whose front is one
    flat line across the axis (sac-sbx-50k), and a learner one seed of which never reached
    feasibility (ddpg)."""
    rng = np.random.default_rng(1)
    points, edges = [], []
    for algo, family in BLOCK_LEARNERS:
        level = 0.02 + 0.1 * rng.uniform() if algo != "ql" else 0.12
        for s in range(5):
            if algo == "ddpg" and s > 0:
                edges.append({"algo": algo, "family": family, "seed": s, "edge": np.nan})
                points.append({"algo": algo, "seed": s, "f1": np.nan,
                               "energy_fraction": np.nan, "feasible": False})
                continue
            f1 = np.sort(0.0015 + rng.exponential(0.0002, 8))
            energy = np.sort(level * rng.uniform(1.0, 3.0, 8))[::-1]
            if algo == "sac-sbx-50k" and s == 0:
                f1[-1], energy[-2:] = 0.02, energy[-2]
            feas = f1 < 0.0019
            bad_f1 = rng.uniform(0.003, 0.02, 3)
            points += [{"algo": algo, "seed": s, "f1": a, "energy_fraction": e,
                        "feasible": bool(ok)} for a, e, ok in zip(f1, energy, feas, strict=True)]
            points += [{"algo": algo, "seed": s, "f1": a, "energy_fraction": level,
                        "feasible": False} for a in bad_f1]
            edges.append({"algo": algo, "family": family, "seed": s,
                          "edge": float(energy[feas].min()) if feas.any() else np.nan})
    e = pd.DataFrame(edges)
    for _, g in e.groupby("algo"):
        x = g["edge"].to_numpy(float)
        ok = np.isfinite(x).all()
        e.loc[g.index, "iqm"] = np.mean(x) if ok else np.nan
        e.loc[g.index, "low"] = x.min() if ok else np.nan
        e.loc[g.index, "high"] = x.max() if ok else np.nan
    refs = pd.DataFrame([{"name": n, "f1": f, "energy_fraction": v}
                         for n, (f, v) in BLOCK_REFS.items()])
    return pd.DataFrame(points), refs, e


def interval_panels() -> dict[str, list[IntervalRow]]:
    """Three scenarios' rows: twelve long names, a narrow panel within one decade, and a
    panel whose const sits far above the rest."""
    rows = [IntervalRow(f"policy {i} (with a long name)", 0.01 * (1 + i), 0.009 * (1 + i),
                        0.012 * (1 + i), "rule") for i in range(12)]
    return {"block": rows, "narrow": rows[3:5],
            "wide": [*rows[:2], IntervalRow("const", 0.24, 0.24, 0.24, "rule")]}
