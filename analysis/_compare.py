"""Two (or more) studies' fronts side by side, with what each front cost in training steps.

``compare_fronts`` is pure: a trials table in, a :class:`FrontComparison` out; the Markdown
renderer consumes it. It serves the question of issue 12 — does one ω1-conditioned agent give
the front that per-trial training gives, at a fraction of the steps — on the same test seeds.

Hypervolumes (exact, 2-D) are given twice:

- ``hv``: on objectives divided by the maxima over every compared study's feasible trials,
  reference (1, 1), as the report does;
- ``hv_box``: in raw units inside the box a reference policy leaves open, reference
  (``box_f1``, ``box_energy``) — e.g. 1.5× fbl-la's f1 and fbl-la's energy at its edge. Every
  feasible trial of this problem has an f1 near the floor that hopeless slots set, so the
  normalised HV is dominated by that floor; the box measures only the part of the plane that
  beats the classical rule, where the fronts actually differ.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ._pareto import hypervolume_2d, non_dominated
from ._report_info import shared_scale
from ._table import feasible_trials


@dataclass(frozen=True)
class StudyFront:
    """One study's feasible front and its cost."""

    study: str
    trials: int  # COMPLETE
    feasible: int
    training_steps: int  # every complete trial's own steps, plus a shared agent's once
    shared_agent_steps: int
    hv: float
    hv_box: float | None
    best_energy: float  # lowest energy_fraction of a feasible trial (nan: none)
    best_energy_f1: float
    front: list[tuple[float, float, float]] = field(default_factory=list)  # (w1, f1, energy)


@dataclass(frozen=True)
class FrontComparison:
    fronts: list[StudyFront]
    scale: tuple[float, float]
    box: tuple[float, float] | None

    def ratio(self, key: str, a: int = 1, b: int = 0) -> float:
        """``fronts[a].key / fronts[b].key`` (nan when the denominator is 0)."""
        x, y = getattr(self.fronts[a], key), getattr(self.fronts[b], key)
        return float(x) / float(y) if y else float("nan")


def _steps(g: pd.DataFrame) -> tuple[int, int]:
    done = g[g["state"] == "COMPLETE"]
    own = int(np.nansum(done["train_steps"].to_numpy(dtype=float))) \
        if "train_steps" in done else 0
    shared = 0
    if "shared_agent_steps" in done:  # each distinct shared agent counts once
        agents = done[done["shared_agent_steps"].notna()]
        key = "shared_agent_sha256" if "shared_agent_sha256" in agents else "shared_agent_steps"
        shared = int(agents.drop_duplicates(key)["shared_agent_steps"].sum())
    return own + shared, shared


def compare_fronts(df: pd.DataFrame, studies: Sequence[str],
                   box: tuple[float, float] | None = None) -> FrontComparison:
    """The fronts of ``studies`` (rows of ``df`` from :func:`load_trials`), same scale."""
    feas = feasible_trials(df[df["study"].isin(list(studies))])
    scale = shared_scale(feas)
    out = []
    for name in studies:
        g = df[df["study"] == name]
        f = feas[feas["study"] == name]
        pts = f[["f1", "energy_fraction"]].to_numpy(dtype=float)
        nd = f[non_dominated(pts)] if len(f) else f
        hv = hypervolume_2d(pts / np.asarray(scale), (1.0, 1.0)) if len(f) else 0.0
        hv_box = hypervolume_2d(pts, box) if box is not None and len(f) else (
            0.0 if box is not None else None)
        steps, shared = _steps(g)
        best = f.loc[f["energy_fraction"].idxmin()] if len(f) else None
        out.append(StudyFront(
            study=name, trials=int((g["state"] == "COMPLETE").sum()), feasible=len(f),
            training_steps=steps, shared_agent_steps=shared, hv=hv, hv_box=hv_box,
            best_energy=float(best["energy_fraction"]) if best is not None else float("nan"),
            best_energy_f1=float(best["f1"]) if best is not None else float("nan"),
            front=sorted((float(r.w1), float(r.f1), float(r.energy_fraction))
                         for r in nd.itertuples())))
    return FrontComparison(out, scale, box)


def comparison_markdown(c: FrontComparison) -> str:
    """A Markdown table of the fronts, then each front's points."""
    box = "" if c.box is None else f" | HV in box (f1 < {c.box[0]:.3g}, E < {c.box[1]:.3g})"
    lines = [f"| study | complete | feasible | training steps | HV (normalised){box} | "
             "best feasible energy | its f1 |",
             "|---|---|---|---|---|" + ("---|" if c.box is not None else "") + "---|---|"]
    for f in c.fronts:
        hvb = "" if f.hv_box is None else f" | {f.hv_box:.4g}"
        lines.append(f"| {f.study} | {f.trials} | {f.feasible} | {f.training_steps:,} | "
                     f"{f.hv:.4f}{hvb} | {f.best_energy:.4f} | {f.best_energy_f1:.5f} |")
    lines.append("")
    lines.append(f"Normalisation: f1 / {c.scale[0]:.4g}, energy / {c.scale[1]:.4g} (maxima over "
                 "the compared studies' feasible trials), reference (1, 1).")
    for f in c.fronts:
        pts = "; ".join(f"ω1 {w:.3f}: f1 {a:.5f}, E {e:.4f}" for w, a, e in f.front) or "none"
        lines.append(f"- {f.study} non-dominated: {pts}")
    return "\n".join(lines)
