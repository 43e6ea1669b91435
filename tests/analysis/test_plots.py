"""The Pareto figure as a reviewer reads it: what is drawn must be what the legend says."""

from __future__ import annotations

import pandas as pd

from linkadapt.analysis._plots import algo_colors, plot_pareto


def _fronts() -> pd.DataFrame:
    rows = [  # sac: a hull of two points and one dominated; mr: one point, no hull
        ("sac", 1e-3, 0.30, 1.5e-3, True, True), ("sac", 2e-3, 0.20, 2.6e-3, True, True),
        ("sac", 2e-3, 0.35, 2.6e-3, False, False), ("mr", 1e-3, 1.0, 1.4e-3, True, True)]
    return pd.DataFrame(rows, columns=["algo", "f1", "energy_fraction", "f1_ucb",
                                       "non_dominated", "on_hull"])


def test_legend_lines_only_where_a_hull_is_drawn_and_dominated_points_on_top() -> None:
    fr = _fronts()
    fig = plot_pareto(fr, ["sac", "mr"], algo_colors(["sac", "mr"]), learners={"sac"})
    ax = fig.axes[0]
    legend = {h.get_label(): h for h in fig.legends[0].legend_handles}
    assert legend["sac"].get_linestyle() == "-"
    assert legend["mr"].get_linestyle() == "None"  # one point: no hull, so no line
    hulls = [ln for ln in ax.get_lines() if ln.get_linestyle() != "None"]  # caps have none
    assert len(hulls) == 1 and len(hulls[0].get_xdata()) == 2  # sac's hull only
    # each dominated marker is drawn above the non-dominated ones (none hides under them)
    dominated = [c for c in ax.collections if len(c.get_offsets()) and
                 c.get_offsets()[0][1] == 0.35]
    filled = [c for c in ax.collections if len(c.get_offsets()) == 2]
    assert dominated and filled and dominated[0].get_zorder() > filled[0].get_zorder()
    # f1's upper bounds as error bars: to the right only
    bars = [c for c in ax.collections if type(c).__name__ == "LineCollection"]
    segs = [s for b in bars for s in b.get_segments()]
    assert segs and all(s[1][0] >= s[0][0] and s[1][1] == s[0][1] for s in segs)


def test_burst_ccdf_says_it_is_per_burst_and_marks_l_th() -> None:
    from linkadapt.analysis._plots import plot_burst_ccdf

    hist = {"mr": pd.DataFrame({"length": [10], "count": [3]}),
            "sac": pd.DataFrame({"length": [1, 2, 3], "count": [50, 5, 1]})}
    fig = plot_burst_ccdf(hist, algo_colors(["mr", "sac"]), {"sac"}, burst_th=2)
    ax = fig.axes[0]
    assert "per burst" in ax.get_ylabel()
    vlines = [ln for ln in ax.get_lines() if list(ln.get_xdata()) == [2.5, 2.5]]
    assert len(vlines) == 1  # the L_th line, between l = 2 and l = 3


def test_cdf_names_curves_that_coincide_and_draws_learners_on_top() -> None:
    import numpy as np

    from linkadapt.analysis._plots import plot_cdf

    same = np.array([0.0, 0.0, 0.01])
    fig = plot_cdf({"mr": same, "genie": same.copy(), "sac": np.array([0.0, 0.02, 0.03])},
                   algo_colors(["mr", "genie", "sac"]), "x", learners={"sac"})
    legend = fig.legends[0] if fig.legends else fig.axes[0].get_legend()  # small: inside
    labels = [t.get_text() for t in legend.get_texts()]
    assert "genie (= mr)" in labels and "mr" in labels
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    assert lines["sac"].get_zorder() > lines["mr"].get_zorder()
