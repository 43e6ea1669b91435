"""Analysis of linkadapt studies: Pareto fronts, hulls, hypervolume, figures and the report.

Typical use::

    from analysis import write_report, format_summary
    result = write_report("sqlite:///results/study.db", formats=("png", "pdf"))
    print(format_summary(result.fronts.summary))

Definitions (duplicates, collinear hull points, ω1 intervals, hypervolume reference point,
representative trial) are documented in :mod:`analysis._pareto`, :mod:`analysis._hull` and
:mod:`analysis._report`.
"""

from ._compare import FrontComparison, StudyFront, compare_fronts, comparison_markdown
from ._hull import HullResult, lower_hull
from ._load import ReportError, feasible_trials, load_trials
from ._pareto import DEFAULT_REF, hypervolume_2d, non_dominated
from ._report import (
    Fronts,
    MissingArtifact,
    ReportResult,
    compute_fronts,
    format_summary,
    shared_scale,
    train_time_table,
    write_report,
)
from ._stats import add_intervals, f1_upper_bound, wilson_interval

__all__ = [
    "DEFAULT_REF",
    "FrontComparison",
    "StudyFront",
    "compare_fronts",
    "comparison_markdown",
    "Fronts",
    "HullResult",
    "MissingArtifact",
    "ReportError",
    "ReportResult",
    "add_intervals",
    "compute_fronts",
    "f1_upper_bound",
    "feasible_trials",
    "format_summary",
    "hypervolume_2d",
    "load_trials",
    "lower_hull",
    "non_dominated",
    "shared_scale",
    "train_time_table",
    "wilson_interval",
    "write_report",
]
