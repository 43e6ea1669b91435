"""The verdicts' figure: every tick label readable (no two overlap), one row per policy."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from linkadapt.analysis._interval_plot import IntervalRow, interval_figure  # noqa: E402


def _overlaps(texts) -> list[tuple[str, str]]:
    boxes = [(t.get_text(), t.get_window_extent()) for t in texts if t.get_text()]
    return [(a, b) for i, (a, x) in enumerate(boxes) for b, y in boxes[i + 1:] if x.overlaps(y)]


def test_no_tick_labels_overlap(tmp_path, monkeypatch):
    seen = []
    real = plt.Figure.savefig

    def keep(fig, *a, **k):
        seen.append(fig)
        return real(fig, *a, **k)

    monkeypatch.setattr(plt.Figure, "savefig", keep)
    rows = [IntervalRow(f"policy {i} (with a long name)", 0.01 * (1 + i), 0.009 * (1 + i),
                        0.012 * (1 + i), "rule") for i in range(12)]
    panels = {"block": rows, "narrow": rows[3:5], "wide": [*rows[:2], IntervalRow(
        "const", 0.24, 0.24, 0.24, "rule")]}
    path = interval_figure(panels, tmp_path / "v.png")
    assert path.is_file() and path.stat().st_size > 10_000
    (fig,) = seen
    fig.canvas.draw()
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        assert len(ax.get_yticklabels()) == len(panels[ax.get_title(loc="left")])
        assert not _overlaps(ax.get_yticklabels())
        xt = [t for t in ax.get_xticklabels() if t.get_text()]
        assert len(xt) >= 2  # a narrow panel still has labelled ticks
        assert not _overlaps(xt)
