"""The report's figures: the Pareto fronts, the per-episode CDFs, the burst CCDF and the
training curves. Drawing only: every function takes already computed data.

Every legend sits below the axes (it covers no data, whatever the data), log axes get plain
1-2-5 ticks, and the figures use constrained layout (nothing is cut at the edges).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from ._figstyle import (
    algo_colors,
    algo_markers,
    curve_style,
    f1_axis_scale,
    legend_below,
    line_style,
    log_ticks,
    new_figure,
    no_data,
    rc,
    save_figure,
    side_by_side,
)
from ._series import pareto_series

__all__ = ["algo_colors", "pareto_series", "plot_burst_ccdf", "plot_cdf", "plot_pareto",
           "plot_train_reward", "save_figure"]

F1_LABEL = r"$f_1 = \Pr\{C > L_{th}\}$ (fraction of slots)"
ENERGY_LABEL = r"energy fraction $\overline{\zeta m}/(\zeta_{max} M_{max})$"


def _upper_bars(ax: Axes, nd: pd.DataFrame, c: str) -> list[Artist]:
    """f1's one-sided 95 % upper bound as a bar to the right of each point (its Wilson/CP
    bound: how far f1 may be off); the artists drawn."""
    if "f1_ucb" not in nd.columns:
        return []
    x = nd["f1"].to_numpy(dtype=float)
    ucb = nd["f1_ucb"].to_numpy(dtype=float)
    ok = np.isfinite(ucb) & (ucb >= x)
    if not ok.any():
        return []
    bars = ax.errorbar(x[ok], nd["energy_fraction"].to_numpy(dtype=float)[ok],
                       xerr=[np.zeros(ok.sum()), ucb[ok] - x[ok]], fmt="none", ecolor=c,
                       elinewidth=0.6, capsize=1.5, alpha=0.8, zorder=2)
    return [a for a in bars.get_children() if a is not None]


def _hull_line(hull: pd.DataFrame) -> bool:
    """A hull is drawn as a line only where it is one: two points or more, spread in both
    objectives (one point, or points on one vertical or horizontal, draw no segment that
    would suggest a trade-off)."""
    return len(hull) >= 2 and hull["f1"].nunique() > 1 and hull["energy_fraction"].nunique() > 1


def _draw_algo(ax: Axes, g: pd.DataFrame, algo: str, c: str, mk: str, learner: bool
               ) -> tuple[Line2D, list[Artist]]:
    """One algorithm's feasible trials; its legend handle and the artists drawn.
    Non-dominated points: learners filled, references hollow with a thick edge."""
    dom = g[~g["non_dominated"].astype(bool)]
    nd = g[g["non_dominated"].astype(bool)]
    drawn = _upper_bars(ax, nd, c)
    face = c if learner else "none"
    edge = "black" if learner else c
    drawn.append(ax.scatter(nd["f1"], nd["energy_fraction"], s=30 if learner else 42,
                            marker=mk, facecolors=face, edgecolors=edge,
                            linewidths=0.4 if learner else 1.3, zorder=3))
    drawn.append(ax.scatter(dom["f1"], dom["energy_fraction"], s=10, marker=mk,
                            facecolors="white", edgecolors=c, linewidths=0.6, alpha=0.9,
                            zorder=4))
    hull = g[g["on_hull"].astype(bool)].drop_duplicates(["f1", "energy_fraction"])
    hull = hull.sort_values("f1")
    ls = line_style(algo, {algo} if learner else ())
    joined = _hull_line(hull)
    if joined:
        drawn += ax.plot(hull["f1"], hull["energy_fraction"], ls, color=c, zorder=2)
    handle = Line2D([], [], color=c, ls=ls if joined else "none", marker=mk,
                    mfc=face, mec=edge, mew=0.4 if learner else 1.3, label=algo)
    return handle, drawn


def _pareto_key(any_bars: bool) -> list[Line2D]:
    key = [Line2D([], [], ls="none", marker="o", mfc="white", color="0.4", ms=3.5,
                  label="dominated"),
           Line2D([], [], ls="none", marker="o", color="0.4", mec="black", mew=0.4,
                  label="non-dom. (learner)"),
           Line2D([], [], ls="none", marker="o", mfc="none", color="0.4", mew=1.3,
                  label="non-dom. (reference)"),
           Line2D([], [], color="0.4", label="lower hull (refs --)")]
    if any_bars:
        key.append(Line2D([], [], color="0.4", lw=0.6, marker="|", label="f1 → 95 % bound"))
    return key


def _pareto_axes(ax: Axes, fronts: pd.DataFrame) -> None:
    scale, linthresh = f1_axis_scale(fronts["f1"].to_numpy(dtype=float))
    label = F1_LABEL
    if scale == "symlog":
        ax.set_xscale("symlog", linthresh=linthresh, linscale=0.5)
        label += f"\nsymlog axis, linear below {linthresh:g}"
    elif scale == "log":
        ax.set_xscale("log")
        log_ticks(ax.xaxis)
    energy = fronts["energy_fraction"].to_numpy(dtype=float)
    energy = energy[np.isfinite(energy) & (energy > 0)]
    if energy.size and energy.max() > 10 * energy.min():
        ax.set_yscale("log")
        log_ticks(ax.yaxis)
    ax.set_xlabel(label)
    ax.set_ylabel(ENERGY_LABEL)
    ax.grid(True, which="major", alpha=0.3)


def plot_pareto(fronts: pd.DataFrame, algos: Sequence[str], colors: Mapping[str, str],
                learners: Collection[str] = ()) -> Figure:
    """The algorithms' feasible trials (:func:`pareto_series`: at most six): dominated small
    and hollow (drawn above, so none hides under a non-dominated marker), non-dominated
    large (one marker shape per algorithm) with the one-sided 95 % upper bound of f1 as an
    error bar to the right (``f1_ucb``, when present), the lower hull as a line; log axes
    where the values span decades. An algorithm without a feasible trial, and those left
    out, are named in the legend.

    ``fronts`` needs columns algo, f1, energy_fraction, non_dominated, on_hull (f1_ucb
    optional).
    """
    markers = algo_markers(algos)
    drawn, left_out = pareto_series(fronts, algos)
    with rc():
        fig = new_figure(height_in=3.2)
        ax = fig.add_subplot()
        handles, any_bars = [], False
        refs: dict[str, tuple[list[Artist], np.ndarray]] = {}
        for algo in algos:
            if algo in left_out:
                continue
            if algo not in drawn:
                handles.append(Line2D([], [], ls="none", marker=markers[algo], mfc="none",
                                      color="0.6", label=f"{algo} (no feasible trial)"))
                continue
            g = fronts[fronts["algo"] == algo]
            h, artists = _draw_algo(ax, g, algo, colors[algo], markers[algo], algo in learners)
            handles.append(h)
            any_bars |= any(isinstance(a, LineCollection) for a in artists)
            if algo not in learners:
                refs[algo] = (artists, g[["f1", "energy_fraction"]].to_numpy(float))
        if fronts.empty:
            no_data(ax, "feasible trial")
        _pareto_axes(ax, fronts)
        # references that pile up (fbl-la and olla at one f1) go side by side, a marker apart
        side_by_side(ax, refs)
        if left_out:
            handles.append(Line2D([], [], ls="none",
                                  label=f"+{len(left_out)} more in fronts.csv"))
        legend_below(fig, handles + _pareto_key(any_bars))
    return fig


def _ecdf(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.sort(values[np.isfinite(values)])
    return x, np.arange(1, x.size + 1) / x.size


def plot_cdf(
    samples: Mapping[str, np.ndarray],
    colors: Mapping[str, str],
    xlabel: str,
    vline: float | None = None,
    vline_label: str = "",
    hline: float | None = None,
    learners: Collection[str] = (),
) -> Figure:
    """Empirical CDF per algorithm, with optional reference lines. Learners are drawn above
    the references (a learner's tail near CDF 1 never hides under them), and an algorithm
    whose samples equal an earlier one's says so in its label (``mr (= genie)``), since its
    curve lies exactly under the other."""
    with rc():
        fig = new_figure()
        ax = fig.add_subplot()
        drawn = 0
        order = list(samples)
        style_index = {a: i for i, a in enumerate(order)}  # styles stay as without reordering
        shown: dict[str, np.ndarray] = {}
        for algo in sorted(order, key=lambda a: a in learners):  # references first
            x, p = _ecdf(np.asarray(samples[algo], dtype=float))
            if x.size == 0:
                continue
            style = curve_style(style_index[algo], algo, colors, learners)
            same = [b for b, xb in shown.items() if np.array_equal(xb, x)]
            if same:
                style["label"] = f"{algo} (= {same[0]})"
            ax.step(np.r_[x[0], x], np.r_[0.0, p], where="post",
                    zorder=3 if algo in learners else 2, **style)  # fmt: skip
            shown[algo] = x
            drawn += 1
        if vline is not None:
            ax.axvline(vline, color="0.4", lw=0.8, ls=":", label=vline_label or None)
        if hline is not None:
            ax.axhline(hline, color="0.4", lw=0.8, ls="-.", label=f"CDF = {hline:g}")
        if not drawn:
            no_data(ax, "episode data")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("CDF over test episodes")
        ax.set_ylim(0.0, 1.02)
        ax.grid(True, alpha=0.3)
        legend_below(fig, ax.get_legend_handles_labels()[0])
    return fig


def plot_burst_ccdf(histograms: Mapping[str, pd.DataFrame], colors: Mapping[str, str],
                    learners: Collection[str] = (), burst_th: int | None = None) -> Figure:
    """CCDF Pr{L ≥ l | a burst} of maximal outage-run lengths at every integer l, log axis.

    Normalised per burst, and labelled so: a policy with few bursts, all long (MR, the genie:
    only hopeless slots fail, and a fade lasts a coherence block) sits high here although it
    fails least often per slot. ``burst_th`` (L_th) draws the line beyond which a burst counts
    toward f1 (C > L_th). Each histogram has columns ``length`` and ``count``.
    """
    with rc():
        fig = new_figure()
        ax = fig.add_subplot()
        drawn = 0
        for algo, hist in histograms.items():
            h = hist[(hist["count"] > 0) & (hist["length"] > 0)]
            if h.empty:
                continue
            lengths = h["length"].to_numpy(dtype=int)
            counts = np.bincount(lengths, weights=h["count"].to_numpy(dtype=float))[1:]
            ccdf = counts[::-1].cumsum()[::-1] / counts.sum()  # Pr{L >= l}, l = 1..max
            ax.plot(np.arange(1, ccdf.size + 1), ccdf,
                    **curve_style(drawn, algo, colors, learners))
            drawn += 1
        if drawn:
            ax.set_yscale("log")
            log_ticks(ax.yaxis)
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # lengths are whole slots
        else:
            no_data(ax, "outage bursts")
        if burst_th is not None and drawn:
            ax.axvline(burst_th + 0.5, color="0.3", ls=":", lw=0.8,
                       label=f"$L_{{th}} = {burst_th}$: longer bursts count in $f_1$")
        ax.set_xlabel("outage burst length $l$ (consecutive slots)")
        ax.set_ylabel(r"$\Pr\{L \geq l \mid$ a burst$\}$ (per burst)")
        ax.grid(True, which="major", alpha=0.3)
        legend_below(fig, ax.get_legend_handles_labels()[0])
    return fig


def plot_train_reward(curves: Mapping[str, pd.DataFrame], colors: Mapping[str, str],
                      learners: Collection[str] = ()) -> Figure:
    """Training reward per episode: the median over a learner's trials (columns ``episode``,
    ``mean_reward``) with its interquartile band (``q25``, ``q75``, when present). With fewer
    than 5 episodes the points are not joined (a line through two points suggests a trend)
    and the quartiles are error bars."""
    with rc():
        fig = new_figure()
        ax = fig.add_subplot()
        drawn = 0
        for algo, curve in curves.items():
            if curve.empty:
                continue
            c = curve.sort_values("episode")
            style = curve_style(drawn, algo, colors, learners)
            n = int(c["trials"].max()) if "trials" in c else 1
            style["label"] = f"{algo} (median of {n} training{'s' if n != 1 else ''})"
            band = {"q25", "q75"} <= set(c.columns) and n > 1
            if len(c) < 5:
                style.update(ls="none", markevery=None)
                err = [c["mean_reward"] - c["q25"], c["q75"] - c["mean_reward"]] if band else None
                ax.errorbar(c["episode"], c["mean_reward"], yerr=err, capsize=2, elinewidth=0.7,
                            **style)
            else:
                ax.plot(c["episode"], c["mean_reward"], lw=0.9, **style)
                if band:
                    ax.fill_between(c["episode"], c["q25"], c["q75"], color=colors[algo],
                                    alpha=0.2, lw=0)
            drawn += 1
        if not drawn:
            no_data(ax, "training curve")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # episodes are whole
        ax.set_xlabel("training episode")
        # one short line: a two-line label longer than the axes ran off the top edge
        ax.set_ylabel("reward per slot (median)")
        ax.grid(True, alpha=0.3)
        legend_below(fig, ax.get_legend_handles_labels()[0])
    return fig
