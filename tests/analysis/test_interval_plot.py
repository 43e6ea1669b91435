"""The verdicts' figure: one labelled row per policy, every panel with labelled ticks, nothing
overlapping (the shared checker, analysis/_legibility.py)."""

from __future__ import annotations

from _figdata import interval_panels

from linkadapt.analysis._interval_plot import draw_intervals, interval_figure
from linkadapt.analysis._legibility import legibility_faults


def test_one_row_per_policy_and_labelled_ticks_in_every_panel() -> None:
    panels = interval_panels()
    fig = draw_intervals(panels)
    assert [str(f) for f in legibility_faults(fig)] == []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        assert len(ax.get_yticklabels()) == len(panels[ax.get_title(loc="left")])
        lo, hi = ax.get_xlim()
        shown = [t for t, x in zip(ax.get_xticklabels(), ax.get_xticks(), strict=True)
                 if lo <= x <= hi and t.get_text()]
        assert len(shown) >= 2  # a narrow panel still has labelled ticks
        assert not [t for t in ax.get_xticklabels(minor=True) if t.get_text()]


def test_the_figure_is_written_where_asked(tmp_path) -> None:
    path = interval_figure(interval_panels(), tmp_path / "img" / "v.png")
    assert path.is_file() and path.stat().st_size > 10_000


def test_a_scenario_without_rows_gets_no_panel() -> None:
    fig = draw_intervals({"block": interval_panels()["narrow"], "empty": []})
    assert [ax.get_title(loc="left") for ax in fig.axes if ax.get_visible()] == ["block"]
