"""What every figure shares: size, fonts, colours, markers, legends, log ticks and saving.

No pyplot: figures are plain :class:`matplotlib.figure.Figure` objects (Agg canvas), so no
global state or GUI backend is touched; the style is applied inside ``rc_context`` only, never
to the global rcParams. Sized for one journal column (3.5 in, 8 pt text).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.axis import Axis
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, Locator, LogLocator, MaxNLocator, NullFormatter
from matplotlib.transforms import ScaledTranslation, Transform

COLUMN_WIDTH_IN = 3.5
RC = {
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
PALETTE = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
    "#e377c2", "#7f7f7f", "#17becf", "#bcbd22", "#000000",
)  # fmt: skip
#: One marker shape per algorithm (with its colour and line style), so every algorithm stays
#: distinguishable in grey scale too.
MARKERS = ("o", "s", "^", "v", "D", "P", "X", "<", ">", "h", "p", "d")
#: Dash patterns cycled per curve, on top of colour and marker: coinciding or same-hue curves
#: (mr under genie) stay apart in colour and in grey scale.
DASHES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)))


def algo_colors(algos: Sequence[str]) -> dict[str, str]:
    """A fixed colour per algorithm, shared by every figure."""
    return {a: PALETTE[i % len(PALETTE)] for i, a in enumerate(algos)}


def algo_markers(algos: Sequence[str]) -> dict[str, str]:
    return {a: MARKERS[i % len(MARKERS)] for i, a in enumerate(algos)}


def line_style(algo: str, learners: Collection[str]) -> str:
    return "-" if algo in learners else "--"


def curve_style(i: int, algo: str, colors: Mapping[str, str], learners: Collection[str]
                ) -> dict[str, Any]:
    """Colour, dash and marker of the i-th curve of a figure (markers every few points)."""
    return {"color": colors[algo], "ls": DASHES[i % len(DASHES)],
            "marker": MARKERS[i % len(MARKERS)], "ms": 3.5, "markevery": 0.1,
            "mfc": "none" if algo not in learners else colors[algo], "label": algo}


@contextmanager
def rc() -> Iterator[None]:
    with mpl.rc_context(RC):
        yield


def new_figure(width_in: float = COLUMN_WIDTH_IN, height_in: float = 2.6) -> Figure:
    """A figure on its own Agg canvas, laid out by matplotlib's constrained layout (labels,
    titles and outside legends get their room; nothing is cut at the edges)."""
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def legend_below(fig: Figure, handles: Sequence[Any]) -> None:
    """One legend under the axes, outside them (it covers no data, whatever the data), in
    the most columns that fit the figure's width, as measured by the renderer; the figure
    grows by the legend's height, so the axes keep theirs."""
    if not handles:
        return
    renderer = fig.canvas.get_renderer()
    for ncols in range(len(handles), 0, -1):
        legend = fig.legend(handles=handles, loc="outside lower center", ncols=ncols,
                            frameon=False, handlelength=1.8, columnspacing=0.8)
        box = legend.get_window_extent(renderer)
        if box.width <= 0.97 * fig.bbox.width or ncols == 1:
            break
        legend.remove()
    fig.set_figheight(fig.get_figheight() + box.height / fig.dpi)


def no_data(ax: Axes, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} available", ha="center", va="center", transform=ax.transAxes)


def save_figure(fig: Figure, out_dir: Path, stem: str, formats: Sequence[str]) -> list[Path]:
    """Write ``fig`` as ``out_dir/stem.<fmt>`` for every format; return the paths."""
    paths = []
    with rc():  # savefig reads dpi and font types from rcParams at save time
        for fmt in formats:
            path = out_dir / f"{stem}.{fmt}"
            fig.savefig(path, format=fmt, dpi=RC["savefig.dpi"])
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


def tick_text(v: float) -> str:
    """A log tick's label, short: plain decimals from 0.001 to 10⁴, else ``2×10⁻⁵``."""
    if v <= 0 or not math.isfinite(v):
        return ""
    if 1e-3 <= v < 1e4:
        return f"{v:g}"
    e = math.floor(math.log10(v) + 1e-9)
    m = round(v / 10.0**e, 6)
    return f"$10^{{{e}}}$" if m == 1 else f"${m:g}\\times10^{{{e}}}$"


class ReadableLogLocator(Locator):
    """Log-axis majors a reader can label without collisions, chosen at draw time from the
    view: the decades alone beyond 2.5 decades (every k-th, at most 7), 1-2-5 beyond 0.6
    decades, every 1..9 below, and a few linear ticks where even those give fewer than two
    (a view narrower than a factor of about 1.5)."""

    def __call__(self) -> Sequence[float]:
        lo, hi = self.axis.get_view_interval()
        return self.tick_values(lo, hi)

    def tick_values(self, vmin: float, vmax: float) -> Sequence[float]:
        lo, hi = sorted((float(vmin), float(vmax)))
        if not (lo > 0 and math.isfinite(hi) and hi > lo):
            return []
        decades = math.log10(hi / lo)
        subs = (1.0,) if decades > 2.5 else (1.0, 2.0, 5.0) if decades > 0.6 else tuple(
            float(m) for m in range(1, 10))
        first, last = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
        stride = max(1, math.ceil((last - first + 1) / 7)) if subs == (1.0,) else 1
        ticks = [m * 10.0**e for e in range(first, last + 1, stride) for m in subs]
        ticks = [t for t in ticks if lo * (1 - 1e-9) <= t <= hi * (1 + 1e-9)]
        if len(ticks) < 2:
            ticks = [t for t in MaxNLocator(nbins=3).tick_values(lo, hi) if lo <= t <= hi]
        return ticks


def log_ticks(axis: Axis) -> None:
    """Readable log ticks (:class:`ReadableLogLocator`), each labelled plainly; minor ticks
    unlabelled (matplotlib labels them on a short log axis, and "2×10⁻³3×10⁻³" collides)."""
    axis.set_major_locator(ReadableLogLocator())
    axis.set_major_formatter(FuncFormatter(lambda v, _: tick_text(v)))
    axis.set_minor_locator(LogLocator(base=10.0, subs=tuple(range(2, 10)), numticks=12))
    axis.set_minor_formatter(NullFormatter())


def _shift(artist: Artist, offset: Transform) -> None:
    if isinstance(artist, PathCollection):  # scatter: its markers sit at offsets
        artist.set_offset_transform(artist.get_offset_transform() + offset)
    else:
        artist.set_transform(artist.get_transform() + offset)


def side_by_side(ax: Axes, groups: Mapping[str, tuple[Sequence[Artist], np.ndarray]],
                 radius_pt: float = 7.0, step_pt: float = 7.0) -> list[list[str]]:
    """Place groups whose points pile up (within ``radius_pt`` of each other on the drawn
    axes) side by side, ``step_pt`` apart horizontally, centred on their true place, so no
    marker hides another. ``groups``: name -> (its artists, its points in data
    coordinates). Call once the axes' scales and data are set; returns the piles moved."""
    fig = ax.get_figure()
    assert fig is not None
    px = fig.dpi / 72.0
    names = list(groups)
    xy = {n: ax.transData.transform(np.asarray(groups[n][1], float).reshape(-1, 2))
          for n in names}
    pile = {n: n for n in names}

    def root(n: str) -> str:
        while pile[n] != n:
            n = pile[n]
        return n

    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if not (len(xy[a]) and len(xy[b])):
                continue
            d = np.linalg.norm(xy[a][:, None, :] - xy[b][None, :, :], axis=-1)
            if np.nanmin(d) < radius_pt * px:
                pile[root(b)] = root(a)
    piles = [[n for n in names if root(n) == r] for r in dict.fromkeys(map(root, names))]
    piles = [p for p in piles if len(p) > 1]
    for p in piles:
        for k, n in enumerate(p):
            dx = (k - (len(p) - 1) / 2) * step_pt / 72.0
            for artist in groups[n][0]:
                _shift(artist, ScaledTranslation(dx, 0.0, fig.dpi_scale_trans))
    return piles
