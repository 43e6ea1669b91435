"""The verdicts' figure: per scenario, every policy's test energy with its 95 % interval, one
row each, labelled on the axis (no legend to cover anything).

It draws plain rows (``IntervalRow``), computed elsewhere (study/evidence/_verdicts_info.py),
so the figure, the Markdown and the CSV read the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

#: Colour per kind of row: the limit, a classical rule, a learner.
COLOURS = {"limit": "#2a9d8f", "rule": "#6c757d", "learner": "#1d4ed8"}


@dataclass(frozen=True)
class IntervalRow:
    label: str  # the y tick: policy and what it saw, short
    point: float
    low: float
    high: float
    kind: str  # "limit", "rule" or "learner"


def interval_figure(panels: dict[str, list[IntervalRow]], path: str | Path,
                    title: str = "") -> Path:
    """One panel per scenario (two columns), rows top to bottom as given, x = energy fraction
    (log). Returns the written path (PNG, or any format matplotlib knows by its suffix)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    names = list(panels)
    cols = 2 if len(names) > 1 else 1
    rows = (len(names) + cols - 1) // cols
    height = max(len(v) for v in panels.values()) * 0.32 + 1.2
    fig, axes = plt.subplots(rows, cols, figsize=(7.2 * cols, height * rows), squeeze=False)
    for ax in axes.ravel()[len(names):]:
        ax.set_visible(False)
    for ax, name in zip(axes.ravel(), names, strict=False):
        items = panels[name]
        y = list(range(len(items)))[::-1]
        for yi, r in zip(y, items, strict=True):
            c = COLOURS.get(r.kind, "#000000")
            ax.errorbar([r.point], [yi], xerr=[[r.point - r.low], [r.high - r.point]], fmt="o",
                        color=c, ms=4, capsize=3, lw=1.2)
        ax.set_yticks(y, [r.label for r in items], fontsize=8)
        ax.set_xscale("log")
        lo = min(r.low for r in items if r.low > 0) if any(r.low > 0 for r in items) else 1e-3
        ax.set_xlim(lo / 1.25, max(r.high for r in items) * 1.25)
        # 1-2-5 ticks, plainly labelled: readable within a decade, never colliding across three
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(axis="x", which="both", alpha=0.25)
        ax.set_title(name, fontsize=10, loc="left")
        ax.set_xlabel("energy fraction on the test set (mean, 95 % interval)", fontsize=8)
        ax.tick_params(axis="x", labelsize=8)
        ax.set_ylim(-0.7, len(items) - 0.3)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
