"""A scenario's seeds against the bars: the front panel (the best seed per learner family, at
most six series) and the edges panel (every seed's edge energy, one row per learner, the IQM
with its interval). Drawing only; which seeds are drawn is :func:`best_seeds`'s choice.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ._figstyle import (
    COLUMN_WIDTH_IN,
    algo_colors,
    legend_below,
    log_ticks,
    new_figure,
    no_data,
    rc,
    save_figure,
    side_by_side,
)
from ._plots import ENERGY_LABEL, F1_LABEL
from ._series import best_seeds

#: The references' marks: a marker in the front panel, a dash in the edges panel, both in
#: their one legend entry.
REF_MARKS = {"genie": "*", "fbl-la": "s", "causal": "D", "causal-h": "P", "const": "^"}
REF_DASH = {"genie": ":", "fbl-la": "--", "causal": "-.", "causal-h": "-",
            "const": (0, (1, 3))}


def _ref_color(name: str) -> str:
    return "0.5" if name == "genie" else "black"


def _ref_handle(name: str) -> Line2D:
    return Line2D([], [], color=_ref_color(name), ls=REF_DASH.get(name, "-"), lw=0.8,
                  marker=REF_MARKS.get(name, "X"), ms=5,
                  label="genie (limit)" if name == "genie" else name)


def _front(ax: Axes, trials: pd.DataFrame, color: str, label: str) -> None:
    """One seed's feasible trials: its non-dominated ones joined when they span both
    objectives (a single point, or points in one line, draws no trade-off), the dominated
    ones as small rings."""
    from ._pareto import non_dominated

    feas = trials[trials["feasible"].astype(bool)].dropna(subset=["f1", "energy_fraction"])
    if feas.empty:
        return
    nd = feas[non_dominated(feas[["f1", "energy_fraction"]].to_numpy(float))]
    nd = nd.drop_duplicates(["f1", "energy_fraction"]).sort_values("f1")
    ax.scatter(feas["f1"], feas["energy_fraction"], s=8, facecolors="none", edgecolors=color,
               linewidths=0.5, alpha=0.6)
    joined = len(nd) >= 2 and nd["f1"].nunique() > 1 and nd["energy_fraction"].nunique() > 1
    ax.plot(nd["f1"], nd["energy_fraction"], ls="-" if joined else "none", marker="o", ms=3,
            lw=0.9, color=color, label=label)


def _front_panel(ax: Axes, points: pd.DataFrame, refs: pd.DataFrame, shown: pd.DataFrame,
                 colors: dict[str, str]) -> None:
    for r in shown.itertuples(index=False):
        mine = points[(points["algo"] == r.algo) & (points["seed"] == r.seed)]
        _front(ax, mine, colors[r.family], f"{r.algo}, seed {r.seed}")
    marks = {r.name: ([ax.scatter([r.f1], [r.energy_fraction], s=36, zorder=4,
                                  marker=REF_MARKS.get(r.name, "X"), color=_ref_color(r.name))],
                      np.array([[r.f1, r.energy_fraction]], dtype=float))
             for r in refs.itertuples(index=False)}
    if shown.empty and refs.empty:
        no_data(ax, "feasible trial")
        return
    ax.set_xscale("log")
    ax.set_yscale("log")
    log_ticks(ax.xaxis)
    log_ticks(ax.yaxis)
    side_by_side(ax, marks)  # references at one spot (fbl-la on causal-h) both stay visible
    ax.set_xlabel(F1_LABEL)
    ax.set_ylabel(ENERGY_LABEL)
    ax.grid(True, which="major", alpha=0.3)
    ax.set_title("best seed per learner family (all seeds: the CSV)", loc="left")


def _row_label(algo: str, g: pd.DataFrame) -> str:
    bad = int((~np.isfinite(g["edge"].to_numpy(float))).sum())
    return f"{algo} ({bad} never feasible)" if bad else algo


def _edges_panel(bx: Axes, edges: pd.DataFrame, refs: pd.DataFrame, shown: pd.DataFrame,
                 colors: dict[str, str]) -> None:
    """One row per learner, top to bottom in the table's order: each seed's edge (the drawn
    seed in its front's colour), the IQM with its 95 % interval; the bars as vertical
    lines."""
    algos = list(pd.unique(edges["algo"]))
    y = np.arange(len(algos))[::-1]
    picked = {(r.algo, r.seed): colors[r.family] for r in shown.itertuples(index=False)}
    for yi, algo in zip(y, algos, strict=True):
        g = edges[edges["algo"] == algo]
        ok = g[np.isfinite(g["edge"].to_numpy(float))]
        jitter = np.linspace(-0.15, 0.15, len(ok)) if len(ok) > 1 else np.zeros(len(ok))
        cs = [picked.get((algo, s), "0.55") for s in ok["seed"]]
        bx.scatter(ok["edge"], yi + jitter, s=12, c=cs, edgecolors="black", linewidths=0.3,
                   zorder=3)
        if "iqm" in g and np.isfinite(g["iqm"].to_numpy(float)).any():
            q = g.iloc[0]
            bx.errorbar([q["iqm"]], [yi - 0.32], xerr=[[q["iqm"] - q["low"]],
                                                       [q["high"] - q["iqm"]]],
                        fmt="|", color="black", ms=6, capsize=2, lw=1.0)
    for r in refs.itertuples(index=False):
        bx.axvline(r.energy_fraction, color=_ref_color(r.name), ls=REF_DASH.get(r.name, "-"),
                   lw=0.8)
    bx.set_yticks(y, [_row_label(a, edges[edges["algo"] == a]) for a in algos])
    bx.set_ylim(-0.7, len(algos) - 0.3)
    bx.set_xscale("log")
    log_ticks(bx.xaxis)
    bx.set_xlabel("edge energy of each seed (●)\nIQM with its 95 % CI (|)")
    bx.grid(True, axis="x", which="major", alpha=0.3)


def plot_seed_fronts(points: pd.DataFrame, refs: pd.DataFrame, title: str = "",
                     edges: pd.DataFrame | None = None,
                     shown: pd.DataFrame | None = None) -> Figure:
    """Two panels, two columns wide, one legend below both. Left: the front of the best seed
    per learner family (``shown``, by default :func:`best_seeds` of ``edges``), with the
    references as single points. Right: every seed's edge energy (its least-energy feasible
    trial) per learner, with the IQM and its interval, and the references' edge energies as
    vertical lines: where learning pays, or does not.

    ``points``: algo, seed, f1, energy_fraction, feasible (one row per trial). ``refs``: name,
    f1, energy_fraction (one row per reference at its edge; the genie as the limit).
    ``edges``: algo, seed, edge (NaN: that seed never feasible), optionally family, iqm, low,
    high.
    """
    edges = edges if edges is not None else pd.DataFrame(columns=["algo", "seed", "edge"])
    shown = best_seeds(edges) if shown is None else shown
    colors = algo_colors(list(shown["family"]))
    rows = len(pd.unique(edges["algo"])) if len(edges) else 0
    with rc():
        fig = new_figure(2 * COLUMN_WIDTH_IN, max(2.9, 0.2 * rows + 1.2))
        ax, bx = fig.subplots(1, 2, width_ratios=(1, 1))
        _front_panel(ax, points, refs, shown, colors)
        if rows:
            _edges_panel(bx, edges, refs, shown, colors)
        else:
            no_data(bx, "seed")
        handles = ax.get_legend_handles_labels()[0]
        names = refs["name"] if "name" in refs else []
        legend_below(fig, [*handles, *(_ref_handle(n) for n in names)])
        if title:
            fig.suptitle(title)
    return fig


def write_seed_fronts(points: pd.DataFrame, refs: pd.DataFrame, out_dir: Path, stem: str,
                      title: str = "", formats: Sequence[str] = ("png",),
                      edges: pd.DataFrame | None = None) -> list[Path]:
    """:func:`plot_seed_fronts` written as ``out_dir/stem.<fmt>``; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return save_figure(plot_seed_fronts(points, refs, title, edges), out_dir, stem, formats)
