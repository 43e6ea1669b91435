"""The Pareto figure as a reviewer reads it: what is drawn must be what the legend says."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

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


def test_log_ticks_are_few_and_plain_at_every_span() -> None:
    from linkadapt.analysis._figstyle import ReadableLogLocator, tick_text

    loc = ReadableLogLocator()
    assert loc.tick_values(0.0015, 0.0045) == pytest.approx([0.002, 0.003, 0.004])
    assert loc.tick_values(0.008, 0.3) == pytest.approx([0.01, 0.02, 0.05, 0.1, 0.2])
    decades = loc.tick_values(1e-9, 1.0)
    assert 2 <= len(decades) <= 7 and all(np.log10(t) % 1 == pytest.approx(0) for t in decades)
    assert len(loc.tick_values(0.00144, 0.00150)) >= 2  # narrower than 1-9 ticks: linear
    assert [tick_text(v) for v in (0.002, 0.5, 1e-4, 2e-5)] == [
        "0.002", "0.5", "$10^{-4}$", r"$2\times10^{-5}$"]


def test_pareto_draws_six_algorithms_at_most_and_names_the_rest() -> None:
    rows = [(f"a{i}", 1e-3 * (1 + i), 0.1 * (1 + i), 2e-3, True, True) for i in range(8)]
    fr = pd.DataFrame(rows, columns=["algo", "f1", "energy_fraction", "f1_ucb",
                                     "non_dominated", "on_hull"])
    algos = [r[0] for r in rows]
    fig = plot_pareto(fr, algos, algo_colors(algos), learners=set(algos))
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert {"a0", "a5"} <= set(labels) and not {"a6", "a7"} & set(labels)
    assert "+2 more in fronts.csv" in labels
    from linkadapt.analysis._series import pareto_series

    assert pareto_series(fr, algos) == (algos[:6], ["a6", "a7"])


def test_references_at_one_spot_are_drawn_apart() -> None:
    """olla and fbl-la at one f1 and nearly one energy (a demo run's numbers): each marker
    stays visible, side by side, instead of one hiding the other."""
    rows = [("fbl-la", 0.00145, 0.1187, 0.00166, True, True),
            ("olla", 0.00145, 0.1438, 0.00166, True, True),
            ("genie", 0.00144, 0.0110, 0.00165, True, True),
            ("sac", 0.00479, 0.2828, 0.0052, True, True)]
    fr = pd.DataFrame(rows, columns=["algo", "f1", "energy_fraction", "f1_ucb",
                                     "non_dominated", "on_hull"])
    algos = [r[0] for r in rows]
    fig = plot_pareto(fr, algos, algo_colors(algos), learners={"sac"})
    fig.canvas.draw()
    ax = fig.axes[0]
    big = [c for c in ax.collections if type(c).__name__ == "PathCollection"
           and len(c.get_offsets()) and c.get_sizes()[0] > 20]
    xy = [c.get_offset_transform().transform(c.get_offsets())[0] for c in big]
    marker_px = np.sqrt(42) * fig.dpi / 72
    gaps = [np.linalg.norm(a - b) for i, a in enumerate(xy) for b in xy[i + 1:]]
    assert len(xy) == 4 and min(gaps) >= 0.9 * marker_px
    # hollow: where two still touch, the one above shows the one below
    refs = [c for c in big if c.get_facecolors().size == 0 or c.get_facecolors()[0][3] == 0]
    assert len(refs) == 3


def test_seed_fronts_draw_the_best_seed_per_family_six_at_most() -> None:
    from _figdata import block_seeds

    from linkadapt.analysis._seed_fronts import plot_seed_fronts
    from linkadapt.analysis._series import best_seeds

    points, refs, edges = block_seeds()
    shown = best_seeds(edges)
    assert sorted(shown["family"]) == ["ddpg", "ql", "sac"]
    for r in shown.itertuples():
        mine = edges[edges["family"] == r.family]
        assert r.edge == mine["edge"].min()
    fig = plot_seed_fronts(points, refs, edges=edges)
    front = fig.axes[0]
    assert sorted(ln.get_label() for ln in front.get_lines()) == sorted(
        f"{r.algo}, seed {r.seed}" for r in shown.itertuples())
    many = edges.copy()
    many["family"] = many["algo"]  # twelve families: six drawn
    assert len(best_seeds(many)) == 6


def test_a_one_point_front_is_not_drawn_as_a_line() -> None:
    from linkadapt.analysis._seed_fronts import plot_seed_fronts

    points = pd.DataFrame({"algo": "sac", "seed": 0, "f1": [0.0015, 0.02, 0.0015],
                           "energy_fraction": [0.09, 0.09, 0.12], "feasible": True})
    edges = pd.DataFrame({"algo": ["sac"], "seed": [0], "edge": [0.09]})
    refs = pd.DataFrame({"name": ["genie"], "f1": [0.0015], "energy_fraction": [0.01]})
    fig = plot_seed_fronts(points, refs, edges=edges)
    (line,) = fig.axes[0].get_lines()
    assert line.get_linestyle() == "None" and len(line.get_xdata()) == 1


def test_seed_fronts_draw_references_at_one_spot_apart() -> None:
    from linkadapt.analysis._seed_fronts import plot_seed_fronts

    refs = pd.DataFrame({"name": ["genie", "fbl-la", "causal-h", "const"],
                         "f1": [0.003, 0.003, 0.003, 0.0083],
                         "energy_fraction": [0.012, 0.30, 0.30, 0.27]})
    points = pd.DataFrame({"algo": "sac", "seed": 0, "f1": [0.0047], "energy_fraction": [0.23],
                           "feasible": True})
    edges = pd.DataFrame({"algo": ["sac", "sac"], "seed": [0, 1], "edge": [0.23, np.nan]})
    fig = plot_seed_fronts(points, refs, edges=edges)
    fig.canvas.draw()
    ax = fig.axes[0]
    xy = [c.get_offset_transform().transform(c.get_offsets())[0] for c in ax.collections
          if c.get_sizes().size and c.get_sizes()[0] == 36]
    assert len(xy) == 4
    gaps = [np.linalg.norm(a - b) for i, a in enumerate(xy) for b in xy[i + 1:]]
    assert min(gaps) >= 6 * fig.dpi / 72
