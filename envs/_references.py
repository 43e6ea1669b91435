"""The reference policies by name (docs/model.md §3): the registry the CLI, the studies and the
protocol read, each reference's sweep parameter, and building one from its parameters."""

from __future__ import annotations

import inspect
import math
from typing import Any, NamedTuple

from ._config import ScenarioConfig
from ._policies import (
    CausalContextPolicy,
    CausalHistoryPolicy,
    CausalPolicy,
    ConstantAction,
    FblLinkAdaptation,
    Genie,
    MaxResource,
    OuterLoop,
    RandomAction,
)
from ._protocol import Policy

REFERENCE_POLICIES: dict[str, type] = {
    "mr": MaxResource,
    "ra": RandomAction,
    "genie": Genie,
    "fbl-la": FblLinkAdaptation,
    "olla": OuterLoop,
    "const": ConstantAction,
    "causal": CausalPolicy,
    "causal-h": CausalHistoryPolicy,
    "causal-ctx": CausalContextPolicy,
}

class SweepParam(NamedTuple):
    """The parameter a reference sweeps where learners sweep ω1: its range and distribution.

    Larger values are more reliable and dearer, so the feasibility edge is where the smallest
    feasible value lies (``feasibility_edge`` bisects for it).
    """

    name: str
    low: float
    high: float
    log: bool = False  # sampled uniformly in log (Optuna's ``log=True``)


#: The parameter each reference sweeps, with its default search range (None: parameterless).
SWEEP_PARAMS: dict[str, SweepParam | None] = {
    "mr": None,
    "ra": None,
    "genie": None,
    # Ranges reach past the feasibility edges (9.4 dB, 2.7 dB and 13.8 dB by default, on the
    # 1000 test episodes of seed 0: docs/results.md).
    "fbl-la": SweepParam("margin_db", 0.0, 25.0),
    "olla": SweepParam("step_up_db", 0.05, 10.0, log=True),
    "const": SweepParam("power_db", -20.0, 20.0),
    # λ from 1e-4 (gives up in every bin: infeasible) to 1e4 (at 200 × 500 pairs in 16 bins one
    # outage in a bin outweighs MR's energy);
    # its edges lie at −1.9 to 16.7 dB over the scenario suite (aligned, 200 test episodes).
    "causal": SweepParam("price_db", -40.0, 40.0),
    "causal-h": SweepParam("price_db", -40.0, 40.0),
    "causal-ctx": SweepParam("price_db", -40.0, 40.0),
}


def reference_params(name: str, **params: Any) -> dict[str, Any]:
    """The parameters reference ``name`` runs with: ``params`` over its defaults."""
    cls = REFERENCE_POLICIES[name]
    out = {k: p.default for k, p in inspect.signature(cls).parameters.items()
           if k != "cfg" and p.default is not inspect.Parameter.empty}
    return {**out, **params}


def make_reference(name: str, cfg: ScenarioConfig, **params: Any) -> Policy:
    """Build a reference policy by name; unknown names and parameters raise ValueError."""
    if name not in REFERENCE_POLICIES:
        raise ValueError(
            f"unknown policy '{name}' (choose from {', '.join(REFERENCE_POLICIES)})"
        )
    cls = REFERENCE_POLICIES[name]
    allowed = set(inspect.signature(cls).parameters) - {"cfg"}
    bad = set(params) - allowed
    if bad:
        raise ValueError(
            f"policy '{name}' has no parameter {', '.join(sorted(bad))}"
            + (f" (it takes {', '.join(sorted(allowed))})" if allowed else " (it takes none)")
        )
    for key, value in params.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"policy '{name}': {key} must be a finite number, got {value}")
    return cls(cfg, **params)
