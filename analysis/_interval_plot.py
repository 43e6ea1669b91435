"""The verdicts' figure: per scenario, every policy's test energy with its 95 % interval, one
row each, labelled on the axis (no legend to cover anything).

It draws plain rows (``IntervalRow``), computed elsewhere (study/evidence/_verdicts_info.py),
so the figure, the Markdown and the CSV read the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ._figstyle import log_ticks, new_figure

#: Colour per kind of row: the limit, a classical rule, a learner.
COLOURS = {"limit": "#2a9d8f", "rule": "#6c757d", "learner": "#1d4ed8"}
#: Resolution of the written PNG: the figure is two 7.2 in columns wide, for a screen.
DPI = 110


@dataclass(frozen=True)
class IntervalRow:
    label: str  # the y tick: policy and what it saw, short
    point: float
    low: float
    high: float
    kind: str  # "limit", "rule" or "learner"


def _panel(ax: Axes, name: str, items: list[IntervalRow]) -> None:
    y = list(range(len(items)))[::-1]
    for yi, r in zip(y, items, strict=True):
        c = COLOURS.get(r.kind, "#000000")
        ax.errorbar([r.point], [yi], xerr=[[r.point - r.low], [r.high - r.point]], fmt="o",
                    color=c, ms=4, capsize=3, lw=1.2)
    ax.set_yticks(y, [r.label for r in items], fontsize=8)
    ax.set_xscale("log")
    lows = [r.low for r in items if r.low > 0]
    ax.set_xlim(min(lows, default=1e-3) / 1.25, max(r.high for r in items) * 1.25)
    log_ticks(ax.xaxis)
    ax.grid(axis="x", which="both", alpha=0.25)
    ax.set_title(name, fontsize=10, loc="left")
    ax.set_xlabel("energy fraction on the test set (mean, 95 % interval)", fontsize=8)
    ax.tick_params(axis="x", labelsize=8)
    ax.set_ylim(-0.7, len(items) - 0.3)


def draw_intervals(panels: dict[str, list[IntervalRow]], title: str = "") -> Figure:
    """One panel per scenario (two columns), rows top to bottom as given, x = energy fraction
    on a log axis with 1-2-5 ticks."""
    names = [n for n, rows in panels.items() if rows]
    cols = 2 if len(names) > 1 else 1
    nrows = max((len(names) + cols - 1) // cols, 1)
    height = max((len(v) for v in panels.values()), default=1) * 0.32 + 1.2
    fig = new_figure(7.2 * cols, height * nrows)
    axes = fig.subplots(nrows, cols, squeeze=False).ravel()
    for ax in axes[len(names):]:
        ax.set_visible(False)
    for ax, name in zip(axes, names, strict=False):
        _panel(ax, name, panels[name])
    if title:
        fig.suptitle(title, fontsize=11)
    return fig


def interval_figure(panels: dict[str, list[IntervalRow]], path: str | Path,
                    title: str = "") -> Path:
    """:func:`draw_intervals` written to ``path`` (PNG, or any format matplotlib knows by its
    suffix); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    draw_intervals(panels, title).savefig(path, dpi=DPI)
    return path
