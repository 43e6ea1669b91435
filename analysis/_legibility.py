"""Whether a figure can be read: overlapping text, text off the canvas, legends over data.

Measured with matplotlib's own renderer (each artist's window extent after a draw), not on
pixels, so a fault names the artists involved. Pure: it draws the figure it is given and
changes nothing else.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.axis import Axis
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import Collection, PathCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.path import Path
from matplotlib.text import Text
from matplotlib.transforms import Bbox

#: Display pixels two boxes may share (or a box may stick out) before it counts: text
#: extents include the font's descent and a rounding pixel, so touching is not overlapping.
TOLERANCE_PX = 1.0


@dataclass(frozen=True)
class Fault:
    kind: str  # "overlap", "off-canvas" or "legend-over-data"
    what: str

    def __str__(self) -> str:
        return f"{self.kind}: {self.what}"


def _in_view(axis: Axis, loc: float) -> bool:
    """A tick is drawn only where its location lies in the axis's view interval (matplotlib
    keeps formatted labels for the ticks beyond it, never drawn)."""
    lo, hi = sorted(axis.get_view_interval())
    span = max(abs(hi - lo), 1e-300)
    return lo - 1e-9 * span <= loc <= hi + 1e-9 * span


def _visible(artist: Artist) -> Iterator[Artist]:
    """Every artist drawn under ``artist``: invisible subtrees and ticks outside the view
    are skipped, as the draw skips them."""
    if not artist.get_visible():
        return
    yield artist
    if isinstance(artist, Axis):
        ticks = set(artist.get_major_ticks()) | set(artist.get_minor_ticks())
        for child in artist.get_children():
            if child in ticks and not _in_view(artist, child.get_loc()):
                continue
            yield from _visible(child)
        return
    for child in artist.get_children():
        yield from _visible(child)


def _name(t: Text) -> str:
    return repr(t.get_text().replace("\n", " ")[:40])


def _shrunk(b: Bbox) -> Bbox:
    return Bbox.from_extents(b.x0 + TOLERANCE_PX, b.y0 + TOLERANCE_PX,
                             b.x1 - TOLERANCE_PX, b.y1 - TOLERANCE_PX)


def _texts(fig: Figure) -> list[tuple[Text, Bbox]]:
    renderer = fig.canvas.get_renderer()
    out = []
    for a in _visible(fig):
        if isinstance(a, Text) and a.get_text().strip():
            b = a.get_window_extent(renderer)
            if b.width > 0 and b.height > 0:
                out.append((a, b))
    return out


def _text_faults(fig: Figure) -> list[Fault]:
    texts = _texts(fig)
    canvas = fig.bbox
    faults = [Fault("off-canvas", _name(t)) for t, b in texts
              if b.x0 < canvas.x0 - TOLERANCE_PX or b.y0 < canvas.y0 - TOLERANCE_PX
              or b.x1 > canvas.x1 + TOLERANCE_PX or b.y1 > canvas.y1 + TOLERANCE_PX]
    boxes = [(t, _shrunk(b)) for t, b in texts]
    for i, (t, b) in enumerate(boxes):
        for u, c in boxes[i + 1:]:
            if b.overlaps(c):
                faults.append(Fault("overlap", f"{_name(t)} and {_name(u)}"))
    return faults


def _paths(artist: Artist) -> list[Path]:
    """What a plotted artist draws, in display space: a line's vertices (joined unless it
    has no line style), each segment of a line collection (error bars), each scatter point.
    Filled bands (``fill_between``) are left out: a legend over a band's edge is still
    read, and the band's lines are drawn on their own."""
    if isinstance(artist, Line2D):
        xy = artist.get_transform().transform(np.asarray(artist.get_xydata(), dtype=float))
        if artist.get_linestyle() in ("None", "none", " ", ""):
            return [Path(p[None, :]) for p in xy if np.isfinite(p).all()]
        ok = np.isfinite(xy).all(axis=1)
        runs = np.split(xy, np.flatnonzero(np.diff(ok.astype(int)) != 0) + 1)
        return [Path(r) for r in runs if len(r) and np.isfinite(r).all()]
    if isinstance(artist, PathCollection):  # scatter: one marker per offset
        off = np.asarray(artist.get_offsets(), dtype=float).reshape(-1, 2)
        xy = artist.get_offset_transform().transform(off)
        return [Path(p[None, :]) for p in xy if np.isfinite(p).all()]
    if isinstance(artist, Collection) and not isinstance(artist, PolyCollection):
        tr = artist.get_transform()
        return [Path(tr.transform(p.vertices)) for p in artist.get_paths() if len(p.vertices)]
    return []


def _legends(fig: Figure) -> list[Legend]:
    inside = [ax.get_legend() for ax in fig.axes if ax.get_visible()]
    return [lg for lg in [*inside, *fig.legends] if lg is not None and lg.get_visible()]


def _data_under(ax: Axes, box: Bbox) -> bool:
    """Whether anything plotted in ``ax`` lies in ``box`` (only the part inside the axes is
    drawn, so data clipped away does not count)."""
    area = Bbox.intersection(box, ax.bbox)
    if area is None or area.width <= 0 or area.height <= 0:
        return False
    for a in [*ax.lines, *ax.collections]:
        if not a.get_visible():
            continue
        if any(p.intersects_bbox(area, filled=False) for p in _paths(a)):
            return True
    return False


def _legend_faults(fig: Figure) -> list[Fault]:
    renderer = fig.canvas.get_renderer()
    faults = []
    for lg in _legends(fig):
        box = _shrunk(lg.get_window_extent(renderer))
        for ax in fig.axes:
            if ax.get_visible() and _data_under(ax, box):
                first = lg.get_texts()[0].get_text() if lg.get_texts() else ""
                faults.append(Fault("legend-over-data",
                                    f"legend ({first!r}, ...) over the data of an axes "
                                    f"labelled {ax.get_xlabel()[:30]!r}"))
    return faults


def legibility_faults(fig: Figure) -> list[Fault]:
    """Every fault of ``fig`` as drawn: two visible texts whose boxes overlap (tick labels,
    axis labels, titles, legend texts, annotations), a text leaving the canvas, a legend
    whose box covers plotted data (line vertices and segments, scatter points, error bars).
    """
    if not hasattr(fig.canvas, "get_renderer"):  # a bare Figure: measure it as Agg draws
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    return [*_text_faults(fig), *_legend_faults(fig)]
