"""The figures committed under docs/img/, drawn as their command draws them, are legible:
docs/img/verdicts.png is ``linkadapt rejudge --doc-only``'s, from results/scenarios/judged."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
JUDGED = ROOT / "results" / "scenarios" / "judged"


@pytest.mark.skipif(not JUDGED.is_dir(), reason="no judged files in this checkout")
def test_the_verdicts_figure_from_the_committed_judged_files_is_legible() -> None:
    from linkadapt.analysis._interval_plot import draw_intervals
    from linkadapt.analysis._legibility import legibility_faults
    from linkadapt.study.evidence._rejudge import judged_verdicts
    from linkadapt.study.evidence._verdicts_info import figure_rows

    # the plan names the storage; nothing is opened (rejudge's default storage and root)
    verdicts = judged_verdicts("sqlite:///results/scenarios/scenarios.db",
                               str(ROOT / "results" / "scenarios"), JUDGED)
    rows = figure_rows(verdicts)
    assert len(rows) >= 2 and all(rows.values())
    fig = draw_intervals(rows)
    assert [str(f) for f in legibility_faults(fig)] == []
