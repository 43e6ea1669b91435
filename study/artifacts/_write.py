"""The files of a trial folder: per-episode metrics, burst histogram, training curve, metrics
and the trial's metadata.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from linkadapt.envs import SimResult


def write_artifacts(folder: Path, result: SimResult, curve: list[float], metrics: dict[str, Any],
                    meta: dict[str, Any]) -> None:
    """``episodes.csv`` (per-episode metrics of the test run), ``bursts.csv`` (its histogram of
    outage-run lengths), ``train_curve.csv`` (learners only), ``metrics.json`` and
    ``trial.json`` (the trial's metadata)."""
    pd.DataFrame(result.episodes).to_csv(folder / "episodes.csv", index=False)
    hist = result.bursts
    lengths = np.nonzero(hist)[0]
    pd.DataFrame({"length": lengths, "count": hist[lengths]}).to_csv(
        folder / "bursts.csv", index=False
    )
    if meta.get("kind") != "reference":
        write_curve(folder, curve)
    with open(folder / "metrics.json", "w") as f:
        json.dump(metrics, f, indent=1, default=float)
    with open(folder / "trial.json", "w") as f:
        json.dump(meta, f, indent=1, default=str)


def write_curve(folder: Path, curve: list[float]) -> None:
    """``train_curve.csv``: mean reward per training episode."""
    pd.DataFrame({"episode": np.arange(1, len(curve) + 1), "mean_reward": curve}).to_csv(
        folder / "train_curve.csv", index=False)
