"""Figures of the report. Drawing only: every function takes already computed data.

No pyplot: figures are plain :class:`matplotlib.figure.Figure` objects (Agg canvas), so no
global state or GUI backend is touched. Sized for one journal column (3.5 in, 8 pt text).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

COLUMN_WIDTH_IN = 3.5
_RC = {
    "font.size": 8,
    "axes.labelsize": 8,
    "axes.titlesize": 8,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "legend.fontsize": 7,
    "lines.linewidth": 1.1,
    "savefig.dpi": 300,
    # TrueType (Type 42) fonts in PDFs: IEEE PDF eXpress rejects Type 3 fonts.
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
}
_PALETTE = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
    "#e377c2", "#7f7f7f", "#17becf", "#bcbd22", "#000000",
)  # fmt: skip


def algo_colors(algos: Sequence[str]) -> dict[str, str]:
    """A fixed colour per algorithm, shared by every figure."""
    return {a: _PALETTE[i % len(_PALETTE)] for i, a in enumerate(algos)}


def _style(algo: str, learners: Collection[str]) -> str:
    return "-" if algo in learners else "--"


#: One marker shape per algorithm (with its colour and line style), so every algorithm stays
#: distinguishable in grey scale too.
_MARKERS = ("o", "s", "^", "v", "D", "P", "X", "<", ">", "h", "p", "d")
#: Dash patterns cycled per curve, on top of colour and marker: coinciding or same-hue curves
#: (mr under genie) stay apart in colour and in grey scale.
_DASHES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)))


def _curve_style(i: int, algo: str, colors: Mapping[str, str], learners: Collection[str]
                 ) -> dict:
    """Colour, dash and marker of the i-th curve of a figure (markers every few points)."""
    return {"color": colors[algo], "ls": _DASHES[i % len(_DASHES)],
            "marker": _MARKERS[i % len(_MARKERS)], "ms": 3.5, "markevery": 0.1,
            "mfc": "none" if algo not in learners else colors[algo], "label": algo}


@contextmanager
def _rc() -> Iterator[None]:
    with mpl.rc_context(_RC):
        yield


def _figure(height_in: float = 2.6) -> tuple[Figure, Axes]:
    fig = Figure(figsize=(COLUMN_WIDTH_IN, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _legend(fig: Figure, ax: Axes, inside_loc: str, force_outside: bool = False) -> None:
    """Small legends go inside the axes; long ones (many algorithms) below them."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    if len(handles) <= 4 and not force_outside:
        ax.legend(loc=inside_loc, frameon=False)
        return
    # long labels ("genie (= mr)", "1 - A_th = 0.02") take fewer columns: never wider than the
    # figure (a legend wider than one column width is cut off at both sides)
    ncols = 5 if max(len(x) for x in labels) <= 8 else 3
    fig.set_figheight(fig.get_figheight() + 0.15 * math.ceil(len(handles) / ncols))
    fig.legend(handles, labels, loc="outside lower center", ncols=ncols, frameon=False,
               handlelength=1.8, columnspacing=0.8)  # fmt: skip


def _no_data(ax: Axes, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} available", ha="center", va="center", transform=ax.transAxes)


def save_figure(fig: Figure, out_dir: Path, stem: str, formats: Sequence[str]) -> list[Path]:
    """Write ``fig`` as ``out_dir/stem.<fmt>`` for every format; return the paths."""
    paths = []
    with _rc():  # savefig reads dpi and font types from rcParams at save time
        for fmt in formats:
            path = out_dir / f"{stem}.{fmt}"
            fig.savefig(path, format=fmt, dpi=_RC["savefig.dpi"])
            paths.append(path)
    return paths


def f1_axis_scale(f1: np.ndarray) -> tuple[str, float | None]:
    """Choose the f1 axis: ``("symlog", linthresh)`` when some f1 is 0 and the positive values
    span more than a decade, ``("log", None)`` when all are positive and span over two decades,
    else ``("linear", None)``. ``linthresh`` is the decade below the least positive f1."""
    f1 = np.asarray(f1, dtype=float)
    f1 = f1[np.isfinite(f1)]
    pos = f1[f1 > 0]
    if pos.size == 0:
        return "linear", None
    lo = 10.0 ** math.floor(math.log10(pos.min()))
    if (f1 <= 0).any():
        return ("symlog", lo) if pos.max() / lo > 10.0 else ("linear", None)
    return ("log", None) if pos.max() / pos.min() > 100.0 else ("linear", None)




def algo_markers(algos: Sequence[str]) -> dict[str, str]:
    return {a: _MARKERS[i % len(_MARKERS)] for i, a in enumerate(algos)}


def plot_pareto(fronts: pd.DataFrame, algos: Sequence[str], colors: Mapping[str, str],
                learners: Collection[str] = ()) -> Figure:
    """All algorithms' feasible trials: dominated hollow (drawn above, so none hides under a
    non-dominated marker), non-dominated filled (one marker shape per algorithm) with the
    one-sided 95 % upper bound of f1 as an error bar to the right (``f1_ucb``, when present),
    lower hull as a line; the energy axis is logarithmic when it spans more than a decade. An
    algorithm without a feasible trial is named in the legend; a legend entry shows a line
    only where a hull of two or more points is drawn.

    ``fronts`` needs columns algo, f1, energy_fraction, non_dominated, on_hull (f1_ucb
    optional).
    """
    markers = algo_markers(algos)
    with _rc():
        fig, ax = _figure(3.8)
        scale, linthresh = f1_axis_scale(fronts["f1"].to_numpy(dtype=float))
        handles = []
        any_bars = False
        for algo in algos:
            g = fronts[fronts["algo"] == algo]
            c, mk = colors[algo], markers[algo]
            if g.empty:
                handles.append(Line2D([], [], ls="none", marker=mk, mfc="none", color="0.6",
                                      label=f"{algo} (no feasible trial)"))
                continue
            dom = g[~g["non_dominated"].astype(bool)]
            nd = g[g["non_dominated"].astype(bool)]
            if "f1_ucb" in nd.columns:  # how far f1 may be off, from its Wilson/CP bound
                ucb = nd["f1_ucb"].to_numpy(dtype=float)
                ok = np.isfinite(ucb) & (ucb >= nd["f1"].to_numpy(dtype=float))
                if ok.any():
                    any_bars = True
                    x = nd["f1"].to_numpy(dtype=float)[ok]
                    ax.errorbar(x, nd["energy_fraction"].to_numpy(dtype=float)[ok],
                                xerr=[np.zeros_like(x), ucb[ok] - x], fmt="none", ecolor=c,
                                elinewidth=0.6, capsize=1.5, alpha=0.8, zorder=2)
            ax.scatter(nd["f1"], nd["energy_fraction"], s=30, marker=mk, color=c, zorder=3,
                       edgecolors="black", linewidths=0.4)  # fmt: skip
            ax.scatter(dom["f1"], dom["energy_fraction"], s=10, marker=mk, facecolors="white",
                       edgecolors=c, linewidths=0.6, alpha=0.9, zorder=4)  # fmt: skip
            hull = g[g["on_hull"].astype(bool)].drop_duplicates(["f1", "energy_fraction"])
            hull = hull.sort_values("f1")
            drawn = len(hull) >= 2
            if drawn:
                ax.plot(hull["f1"], hull["energy_fraction"], _style(algo, learners), color=c,
                        zorder=2)
            handles.append(Line2D([], [], color=c, ls=_style(algo, learners) if drawn else "none",
                                  marker=mk, mec="black", mew=0.4, label=algo))
        if fronts.empty:
            _no_data(ax, "feasible trial")
        label = r"$f_1 = \Pr\{C > L_{th}\}$ (fraction of slots)"
        if scale == "symlog":
            ax.set_xscale("symlog", linthresh=linthresh, linscale=0.5)
            label += f"\nsymlog axis, linear below {linthresh:g}"
        elif scale == "log":
            ax.set_xscale("log")
        energy = fronts["energy_fraction"].to_numpy(dtype=float)
        energy = energy[np.isfinite(energy) & (energy > 0)]
        if energy.size and energy.max() > 10 * energy.min():
            ax.set_yscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel(r"energy fraction $\overline{\zeta m}/(\zeta_{max} M_{max})$")
        ax.grid(True, which="major", alpha=0.3)
        key = [
            Line2D([], [], ls="none", marker="o", mfc="none", color="0.4", label="dominated"),
            Line2D([], [], ls="none", marker="o", color="0.4", mec="black", mew=0.4,
                   label="non-dominated"),
            Line2D([], [], color="0.4", label="lower hull (learners solid, refs dashed)"),
        ]
        if any_bars:
            key.append(Line2D([], [], color="0.4", lw=0.6, marker="|",
                              label="f1 → its 95 % upper bound"))
        ax.legend(handles=key, loc="best", frameon=False)
        if handles:
            fig.legend(handles=handles, loc="outside lower center", ncols=min(4, len(handles)),
                       frameon=False, handlelength=1.8, columnspacing=0.8)  # fmt: skip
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
    with _rc():
        fig, ax = _figure()
        drawn = 0
        order = list(samples)
        style_index = {a: i for i, a in enumerate(order)}  # styles stay as without reordering
        shown: dict[str, np.ndarray] = {}
        for algo in sorted(order, key=lambda a: a in learners):  # references first
            x, p = _ecdf(np.asarray(samples[algo], dtype=float))
            if x.size == 0:
                continue
            style = _curve_style(style_index[algo], algo, colors, learners)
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
            _no_data(ax, "episode data")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("CDF over test episodes")
        ax.set_ylim(0.0, 1.02)
        ax.grid(True, alpha=0.3)
        _legend(fig, ax, "lower right")
    return fig


def plot_burst_ccdf(histograms: Mapping[str, pd.DataFrame], colors: Mapping[str, str],
                    learners: Collection[str] = (), burst_th: int | None = None) -> Figure:
    """CCDF Pr{L ≥ l | a burst} of maximal outage-run lengths at every integer l, log axis.

    Normalised per burst, and labelled so: a policy with few bursts, all long (MR, the genie:
    only hopeless slots fail, and a fade lasts a coherence block) sits high here although it
    fails least often per slot. ``burst_th`` (L_th) draws the line beyond which a burst counts
    toward f1 (C > L_th). Each histogram has columns ``length`` and ``count``.
    """
    with _rc():
        fig, ax = _figure()
        drawn = 0
        for algo, hist in histograms.items():
            h = hist[(hist["count"] > 0) & (hist["length"] > 0)]
            if h.empty:
                continue
            lengths = h["length"].to_numpy(dtype=int)
            counts = np.bincount(lengths, weights=h["count"].to_numpy(dtype=float))[1:]
            ccdf = counts[::-1].cumsum()[::-1] / counts.sum()  # Pr{L >= l}, l = 1..max
            ax.plot(np.arange(1, ccdf.size + 1), ccdf,
                    **_curve_style(drawn, algo, colors, learners))
            drawn += 1
        if drawn:
            ax.set_yscale("log")
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # lengths are whole slots
        else:
            _no_data(ax, "outage bursts")
        if burst_th is not None and drawn:
            ax.axvline(burst_th + 0.5, color="0.3", ls=":", lw=0.8)
            ax.text(burst_th + 0.6, 0.02, f"$l > L_{{th}} = {burst_th}$: counts in $f_1$",
                    transform=ax.get_xaxis_transform(), fontsize=6, color="0.3")
        ax.set_xlabel("outage burst length $l$ (consecutive slots)")
        ax.set_ylabel(r"$\Pr\{L \geq l \mid$ a burst$\}$ (per burst)")
        ax.grid(True, which="major", alpha=0.3)
        _legend(fig, ax, "upper right")
    return fig


def plot_train_reward(curves: Mapping[str, pd.DataFrame], colors: Mapping[str, str],
                      learners: Collection[str] = ()) -> Figure:
    """Training reward per episode: the median over a learner's trials (columns ``episode``,
    ``mean_reward``) with its interquartile band (``q25``, ``q75``, when present). With fewer
    than 5 episodes the points are not joined (a line through two points suggests a trend)
    and the quartiles are error bars."""
    with _rc():
        fig, ax = _figure()
        drawn = 0
        for algo, curve in curves.items():
            if curve.empty:
                continue
            c = curve.sort_values("episode")
            style = _curve_style(drawn, algo, colors, learners)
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
            _no_data(ax, "training curve")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # episodes are whole
        ax.set_xlabel("training episode")
        ax.set_ylabel("reward per slot (median over trainings,\neach at its own ω1)")
        ax.grid(True, alpha=0.3)
        _legend(fig, ax, "lower right", force_outside=True)  # never over the curves
    return fig


def plot_seed_fronts(points: pd.DataFrame, refs: pd.DataFrame, title: str = "",
                     edges: pd.DataFrame | None = None) -> Figure:
    """Two panels, two columns wide. Left: every training seed's front of every learner (its
    feasible non-dominated trials joined, one line per seed; infeasible trials as small
    crosses) with the references as single points. Right: each seed's edge energy (its
    least-energy feasible trial) per learner, with the IQM and its interval, and the
    references' edge energies as horizontal lines: where learning pays, or does not.

    ``points``: algo, seed, f1, energy_fraction, feasible (one row per trial). ``refs``: name,
    f1, energy_fraction (one row per reference at its edge; the genie as the limit).
    ``edges``: algo, seed, edge (NaN: that seed never feasible), and optionally iqm, low, high.
    """
    from ._pareto import non_dominated

    algos = list(pd.unique(points["algo"])) if len(points) else []
    colors = algo_colors(algos)
    ref_marks = {"genie": "*", "fbl-la": "s", "causal": "D", "const": "^"}
    ref_dash = {"genie": ":", "fbl-la": "--", "causal": "-.", "const": (0, (1, 3))}
    with _rc():
        fig = Figure(figsize=(2 * COLUMN_WIDTH_IN, 2.9), layout="constrained")
        FigureCanvasAgg(fig)
        ax, bx = fig.subplots(1, 2, width_ratios=(3, 2))
        for algo in algos:
            g = points[points["algo"] == algo]
            c = colors[algo]
            for k, (_, s) in enumerate(g.groupby("seed", sort=True)):
                feas = s[s["feasible"].astype(bool)]
                bad = s[~s["feasible"].astype(bool)]
                ax.scatter(bad["f1"], bad["energy_fraction"], s=6, marker="x", color=c,
                           alpha=0.35, linewidths=0.5)  # fmt: skip
                if feas.empty:
                    continue
                ax.scatter(feas["f1"], feas["energy_fraction"], s=8, facecolors="none",
                           edgecolors=c, linewidths=0.5, alpha=0.6)  # dominated ones too
                nd = feas[non_dominated(feas[["f1", "energy_fraction"]].to_numpy(float))]
                nd = nd.sort_values("f1")
                ax.plot(nd["f1"], nd["energy_fraction"], "-", marker="o", ms=2.5, lw=0.7,
                        color=c, alpha=0.8, label=f"{algo} (a line per seed)" if k == 0 else None)
        for r in refs.itertuples(index=False):
            ax.scatter([r.f1], [r.energy_fraction], s=36, marker=ref_marks.get(r.name, "P"),
                       color="0.5" if r.name == "genie" else "black", zorder=4,
                       label="genie (limit)" if r.name == "genie" else f"{r.name} (edge)")
        if points.empty and refs.empty:
            _no_data(ax, "trial")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(r"$f_1 = \Pr\{C > L_{th}\}$ (fraction of slots)")
        ax.set_ylabel(r"energy fraction $\overline{\zeta m}/(\zeta_{max} M_{max})$")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(loc="upper right", frameon=False, fontsize=6)
        # right: the seeds' edges against the bars
        if edges is not None and len(edges):
            for i, algo in enumerate(algos):
                g = edges[edges["algo"] == algo]
                ok = g[np.isfinite(g["edge"].to_numpy(float))]
                x = i + np.linspace(-0.12, 0.12, max(len(ok), 1))[:len(ok)]
                bx.scatter(x, ok["edge"], s=14, color=colors[algo], zorder=3,
                           edgecolors="black", linewidths=0.3)
                n_bad = len(g) - len(ok)
                if n_bad:
                    bx.annotate(f"{n_bad} seed(s) never feasible", (i, 0.02),
                                xycoords=("data", "axes fraction"), ha="center", fontsize=6)
                if "iqm" in g and np.isfinite(g["iqm"].to_numpy(float)).any():
                    q = g.iloc[0]
                    bx.errorbar([i + 0.3], [q["iqm"]],
                                yerr=[[q["iqm"] - q["low"]], [q["high"] - q["iqm"]]],
                                fmt="_", color=colors[algo], capsize=3, lw=1.2)
            for r in refs.itertuples(index=False):
                bx.axhline(r.energy_fraction, color="0.5" if r.name == "genie" else "black",
                           ls=ref_dash.get(r.name, "-"), lw=0.8,
                           label="genie (limit)" if r.name == "genie" else r.name)
            has_iv = {a: bool(np.isfinite(edges.loc[edges["algo"] == a, "iqm"]
                                          .to_numpy(float)).any()) if "iqm" in edges else False
                      for a in algos}
            bx.set_xticks(range(len(algos)), [f"{a}\n(IQM, 95 % CI →)" if has_iv[a]
                                              else f"{a}\n(no interval)" for a in algos])
            bx.set_xlim(-0.5, len(algos) - 0.3)
            bx.set_yscale("log")
            bx.set_ylabel("edge energy of each seed")
            bx.grid(True, axis="y", which="major", alpha=0.3)
            bx.legend(loc="center right", frameon=False, fontsize=6)
        else:
            _no_data(bx, "seed")
        if title:
            fig.suptitle(title)
    return fig


def write_seed_fronts(points: pd.DataFrame, refs: pd.DataFrame, out_dir: Path, stem: str,
                      title: str = "", formats: Sequence[str] = ("png",),
                      edges: pd.DataFrame | None = None) -> list[Path]:
    """:func:`plot_seed_fronts` written as ``out_dir/stem.<fmt>``; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return save_figure(plot_seed_fronts(points, refs, title, edges), out_dir, stem, formats)
