"""linkadapt.analysis — from a trials table to fronts, hulls, hypervolumes, figures and the report.

Analysis reads tables, never storages: ``linkadapt.study.load_trials`` turns a storage into the
trials table (:mod:`._table` states its columns), and ``linkadapt.study.write_study_report``
does both steps. It imports ``linkadapt.envs`` alone. Typical use::

    from linkadapt.analysis import write_report, format_summary
    from linkadapt.study import load_trials
    result = write_report(load_trials("sqlite:///results/studies.db"), formats=("png", "pdf"))
    print(format_summary(result.fronts.summary))

Definitions (duplicates, collinear hull points, ω1 intervals, hypervolume reference point,
representative trial) are documented in :mod:`._pareto`, :mod:`._hull` and :mod:`._report_info`;
the judged trial of a learner in :mod:`._judged`.
"""

from ._compare import FrontComparison, StudyFront, compare_fronts, comparison_markdown
from ._format import fmt
from ._hull import HullResult, lower_hull
from ._judged import DEPENDENCE_DB, judged_trial
from ._pareto import DEFAULT_REF, hypervolume_2d, non_dominated
from ._report import (
    FIGURE_FORMATS,
    Fronts,
    MissingArtifact,
    ReportInfo,
    ReportResult,
    build_report_info,
    compute_fronts,
    format_summary,
    shared_scale,
    train_time_table,
    write_report,
)
from ._seedcompare import (
    HypervolumeSeeds,
    SeedComparison,
    compare_seeds,
    hypervolume_seeds,
    interval_verdict,
    reference_verdict,
    scores_by_algorithm,
    seed_table,
    seed_table_markdown,
)
from ._seedstats import (
    PoiInterval,
    SeedInterval,
    aggregate_scores,
    iqm,
    poi_interval,
    probability_of_improvement,
    seed_interval,
)
from ._stats import DEFAULT_ALPHA, add_intervals, f1_upper_bound, wilson_interval
from ._table import (
    ALGO_COLUMNS,
    BASE_COLUMNS,
    REFERENCE_KIND,
    ReportError,
    algo_order,
    feasible_trials,
    learner_algos,
)
from ._trial_tables import (
    SHARED_ROWS,
    TABLE_FILES,
    TableError,
    pack_table,
    read_study_table,
    read_trial_csv,
    shared_file_bytes,
    trial_file,
    trial_file_bytes,
)
from ._verdict import REFERENCE_ROLES

__all__ = [
    "REFERENCE_ROLES",
    "SHARED_ROWS",
    "TABLE_FILES",
    "TableError",
    "pack_table",
    "read_study_table",
    "read_trial_csv",
    "shared_file_bytes",
    "trial_file",
    "trial_file_bytes",
    "SeedInterval",
    "PoiInterval",
    "SeedComparison",
    "HypervolumeSeeds",
    "iqm",
    "aggregate_scores",
    "seed_interval",
    "probability_of_improvement",
    "poi_interval",
    "interval_verdict",
    "reference_verdict",
    "compare_seeds",
    "hypervolume_seeds",
    "scores_by_algorithm",
    "seed_table",
    "seed_table_markdown",
    "ALGO_COLUMNS",
    "BASE_COLUMNS",
    "DEFAULT_ALPHA",
    "DEFAULT_REF",
    "DEPENDENCE_DB",
    "FIGURE_FORMATS",
    "REFERENCE_KIND",
    "FrontComparison",
    "Fronts",
    "HullResult",
    "MissingArtifact",
    "ReportError",
    "ReportInfo",
    "ReportResult",
    "StudyFront",
    "add_intervals",
    "algo_order",
    "build_report_info",
    "compare_fronts",
    "comparison_markdown",
    "compute_fronts",
    "f1_upper_bound",
    "feasible_trials",
    "fmt",
    "format_summary",
    "hypervolume_2d",
    "judged_trial",
    "learner_algos",
    "lower_hull",
    "non_dominated",
    "shared_scale",
    "train_time_table",
    "wilson_interval",
    "write_report",
    "write_seed_fronts",
]


def __getattr__(name: str) -> object:
    """``write_seed_fronts`` loads matplotlib: only when asked for (the CLI starts faster)."""
    if name == "write_seed_fronts":
        from ._seed_fronts import write_seed_fronts

        return write_seed_fronts
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
