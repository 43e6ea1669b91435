"""Every figure the toolkit draws can be read: no two texts overlap, no text leaves the canvas,
no legend covers data. First the checker itself, on figures made to fail; then every
figure-drawing function on tiny real inputs (tests/analysis/_figdata.py)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _figdata import block_seeds, demo_info, demo_trials, interval_panels
from matplotlib.figure import Figure

from linkadapt.analysis import build_report_info
from linkadapt.analysis._interval_plot import draw_intervals
from linkadapt.analysis._legibility import legibility_faults
from linkadapt.analysis._report import report_figures
from linkadapt.analysis._seed_fronts import plot_seed_fronts


def _kinds(fig: Figure) -> set[str]:
    return {f.kind for f in legibility_faults(fig)}


def _axes(w: float = 3.0, h: float = 2.0) -> tuple[Figure, object]:
    fig = Figure(figsize=(w, h), layout="constrained")
    return fig, fig.add_subplot()


# ------------------------------------------------------------------------------ the checker


def test_a_clean_figure_has_no_fault() -> None:
    fig, ax = _axes()
    ax.plot([0, 1], [0, 1], label="a line")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    fig.legend(loc="outside lower center")
    assert legibility_faults(fig) == []


def test_overlapping_texts_are_found() -> None:
    fig, ax = _axes()
    ax.text(0.5, 0.5, "first words", transform=ax.transAxes)
    ax.text(0.52, 0.5, "second words", transform=ax.transAxes)
    faults = legibility_faults(fig)
    assert [f.kind for f in faults] == ["overlap"]
    assert "first words" in faults[0].what and "second words" in faults[0].what


def test_colliding_tick_labels_are_found() -> None:
    fig, ax = _axes(1.2, 1.2)
    ax.set_xticks(np.arange(10), [f"label {i}" for i in range(10)])
    assert _kinds(fig) == {"overlap"}


def test_text_leaving_the_canvas_is_found() -> None:
    fig = Figure(figsize=(3, 2))  # no layout to rescue it
    ax = fig.add_subplot()
    ax.set_ylabel("a y label far too long for a figure only two inches high")
    assert "off-canvas" in _kinds(fig)


def test_a_legend_over_a_line_or_points_is_found() -> None:
    fig, ax = _axes()
    ax.plot([0, 1], [0.5, 0.5], label="across the middle")  # no vertex under the legend
    ax.legend(loc="center")
    assert _kinds(fig) == {"legend-over-data"}
    fig, ax = _axes()
    ax.scatter([0.0, 0.5, 1.0], [0.0, 0.5, 1.0], label="points")
    ax.legend(loc="center")
    assert _kinds(fig) == {"legend-over-data"}


def test_a_legend_beside_the_data_is_fine() -> None:
    fig, ax = _axes()
    ax.plot([0, 1], [0, 0.2], label="low")
    ax.set_ylim(0, 1)
    ax.legend(loc="upper left")
    assert legibility_faults(fig) == []


def test_hidden_axes_and_ticks_beyond_the_view_do_not_count() -> None:
    fig = Figure(figsize=(3, 2), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    bx.text(0.5, 0.5, "hidden", transform=bx.transAxes)
    bx.text(0.5, 0.5, "hidden too", transform=bx.transAxes)
    bx.set_visible(False)
    ax.set_xticks([0, 1, 5, 6], ["0", "1", "beyond, over the label", "more"])
    ax.set_xlim(0, 1)
    ax.set_xlabel("x")
    assert legibility_faults(fig) == []


# ------------------------------------------------------------------- every figure, as drawn


def _report(name: str) -> Callable[[Path], Figure]:
    return lambda root: report_figures(demo_info(root))[name]


def _many_learners(root: Path) -> Figure:
    """The Pareto figure of a report over nine algorithms (three more than it draws)."""
    t = demo_trials(root)
    extra = t[t["algo"] == "sac"].copy()
    more = []
    for k, name in enumerate(("td3", "ppo", "a2c")):
        e = extra.copy()
        e["algo"], e["study"] = name, f"{name}-quick"
        e["energy_fraction"] *= 1.2 + 0.3 * k
        more.append(e)
    return report_figures(build_report_info(pd.concat([t, *more]), "nine"))["pareto"]


def _zero_f1(root: Path) -> Figure:
    """f1 = 0 on some trials: the symlog axis and its two-line label."""
    t = demo_trials(root)
    t.loc[t["algo"] == "sac", "f1"] = [0.0, 1e-4, 0.004, 0.02]
    t.loc[t["algo"] == "sac", "f1_slots"] = [0, 10, 400, 2000]
    return report_figures(build_report_info(t, "zero"))["pareto"]


def _seeds(root: Path) -> Figure:
    points, refs, edges = block_seeds()
    return plot_seed_fronts(points, refs, "block: every training seed's front, and its edge "
                            "against the bars", edges)


def _seeds_without_learners(root: Path) -> Figure:
    _, refs, _ = block_seeds()
    return plot_seed_fronts(pd.DataFrame(columns=["algo", "seed", "f1", "energy_fraction",
                                                  "feasible"]), refs, "references only")


FIGURES: dict[str, Callable[[Path], Figure]] = {
    **{name: _report(name) for name in ("pareto", "cdf_unavailability", "cdf_energy",
                                         "cdf_bursts", "train_reward")},
    "pareto-nine-algorithms": _many_learners,
    "pareto-symlog": _zero_f1,
    "scenario-seed-fronts": _seeds,
    "scenario-references-only": _seeds_without_learners,
    "verdicts": lambda root: draw_intervals(interval_panels()),
}


@pytest.mark.parametrize("name", FIGURES)
def test_every_figure_is_legible(name: str, tmp_path: Path) -> None:
    fig = FIGURES[name](tmp_path)
    assert [str(f) for f in legibility_faults(fig)] == []
