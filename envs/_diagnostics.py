"""Diagnostics that expose fake learning: does the action depend on the observation at all?

A learned policy that spends the same power whatever it observes is a constant action in
disguise, and one that is infeasible while spending less than the genie is farming outages
(failing on purpose because its reward pays for it). Both are flagged per trial and in the
report. Inputs are the per-slot arrays of a recorded test run (``simulate(record=True)``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: A policy whose power moves by less than this [dB] (across slots, and across observation
#: deciles) and whose blocklength moves by less than ``CONSTANT_M`` channel uses is constant.
CONSTANT_DB = 0.5
CONSTANT_M = 5.0


def obs_dependence_db(obs0: np.ndarray, zeta_db: np.ndarray, bins: int = 10) -> float:
    """Range [dB] of the mean power over the deciles of the observed signal (column 0).

    Flat (≈ 0) when the power ignores the observation; about the dynamic range of the channel
    inversion for fbl-la. ``obs0`` and ``zeta_db`` are flat arrays of the same length.
    """
    x, z = np.ravel(obs0), np.ravel(zeta_db)
    if x.size == 0:
        return 0.0
    edges = np.unique(np.quantile(x, np.linspace(0.0, 1.0, bins + 1)))
    if edges.size < 2:  # the observation itself never moved
        return 0.0
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
    counts = np.bincount(idx, minlength=edges.size - 1)
    sums = np.bincount(idx, weights=z, minlength=edges.size - 1)
    means = sums[counts > 0] / counts[counts > 0]
    return float(means.max() - means.min())


def policy_diagnostics(
    obs: np.ndarray,
    zeta: np.ndarray,
    blocklength: np.ndarray,
    summary: dict[str, Any],
    genie_energy_fraction: float | None,
) -> dict[str, Any]:
    """Diagnostics of one recorded test run.

    ``obs`` (E, S, obs_dim), ``zeta`` and ``blocklength`` (E, S) are the recorded arrays;
    ``summary`` its metrics (docs/model.md §2); ``genie_energy_fraction`` the genie's energy on the
    same seeds (None to skip the outage-farming test).
    """
    zdb = 10.0 * np.log10(np.maximum(zeta, 1e-300))
    spread = float(np.std(zdb)) if zdb.size else 0.0
    dep = obs_dependence_db(obs[..., 0], zdb)
    m_spread = float(np.std(blocklength)) if blocklength.size else 0.0
    constant = spread < CONSTANT_DB and dep < CONSTANT_DB and m_spread < CONSTANT_M
    farming = (
        genie_energy_fraction is not None
        and not summary["feasible"]
        and summary["energy_fraction"] < genie_energy_fraction
    )
    return {
        "power_spread_db": spread,
        "obs_dependence_db": dep,
        "blocklength_spread": m_spread,
        "mean_power_db": float(np.mean(zdb)) if zdb.size else 0.0,
        "constant_policy": bool(constant),
        "outage_farming": bool(farming),
        "genie_energy_fraction": genie_energy_fraction,
    }
