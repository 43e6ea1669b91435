"""Writing a report: CSV tables, figures and REPORT.md, all from one :class:`ReportInfo`.

The definitions (fronts, hulls, normalisation, representatives) are in ``_report_info``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from ._pareto import DEFAULT_REF
from ._report_info import (
    FIGURES,
    Fronts,
    MissingArtifact,
    ReportInfo,
    build_report_info,
    compute_fronts,
    shared_scale,
    train_time_table,
)
from ._report_md import diagnostics_lines, format_summary, markdown_table, render_markdown
from ._stats import DEFAULT_ALPHA
from ._table import ALGO_COLUMNS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["FIGURES", "Fronts", "MissingArtifact", "ReportInfo", "ReportResult",
           "build_report_info", "compute_fronts", "diagnostics_lines", "report_figures",
           "format_summary", "markdown_table", "shared_scale", "train_time_table",
           "write_report"]

#: The figure formats a report can be written in.
FIGURE_FORMATS: tuple[str, ...] = ("png", "pdf", "svg")

TRIAL_CSV_FIRST: tuple[str, ...] = (
    "study", "algo", "number", "state", "w1", "param", "param_value", "f1", "energy_fraction",
    "feasible_episode_fraction", "feasible", "f1_ucb", "feasible_frac_low",
    "feasible_frac_high",
)  # fmt: skip


@dataclass(frozen=True)
class ReportResult:
    """What :func:`write_report` wrote."""

    out_dir: Path
    report_md: Path
    files: list[Path]
    trials: pd.DataFrame
    fronts: Fronts
    train_time: pd.DataFrame
    missing_artifacts: list[MissingArtifact] = field(default_factory=list)


# ----------------------------------------------------------------------------------- compute


def _burst_th(info: ReportInfo) -> int:
    """L_th of the stored scenarios (the default where none is stored)."""
    from linkadapt.envs import ScenarioConfig

    col = info.trials.get("burst_th")
    vals = pd.to_numeric(col, errors="coerce").dropna() if col is not None else []
    return int(vals.iloc[0]) if len(vals) else ScenarioConfig().burst_th


def report_figures(info: ReportInfo) -> dict[str, Figure]:
    """The report's figures, drawn from its info (what the tables and REPORT.md read too),
    by name: pareto, cdf_unavailability, cdf_energy, cdf_bursts, train_reward."""
    from . import _plots  # matplotlib loads only when a figure is drawn

    fronts, data = info.fronts, info.rep
    colors = _plots.algo_colors(fronts.algos)
    learners = fronts.learners
    a_th, frac = info.availability_th, info.feasible_fraction
    return {
        "pareto": _plots.plot_pareto(fronts.fronts, fronts.algos, colors, learners),
        "cdf_unavailability": _plots.plot_cdf(
            {a: d["unavailability"].to_numpy(float) for a, d in data.episodes.items()},
            colors, "per-episode unavailability $1 - A$ (fraction of slots)",
            vline=1.0 - a_th, vline_label=f"$1 - A_{{th}}$ = {1.0 - a_th:g}", hline=frac,
            learners=learners,
        ),
        "cdf_energy": _plots.plot_cdf(
            {a: d["energy_fraction"].to_numpy(float) for a, d in data.episodes.items()},
            colors, r"per-episode energy fraction $\overline{\zeta m}/(\zeta_{max} M_{max})$",
            learners=learners,
        ),
        "cdf_bursts": _plots.plot_burst_ccdf(data.bursts, colors, learners, _burst_th(info)),
        "train_reward": _plots.plot_train_reward(data.curves, colors, learners),
    }  # fmt: skip


def _draw_figures(info: ReportInfo, out_dir: Path, formats: Sequence[str]
                  ) -> dict[str, list[Path]]:
    from ._figstyle import save_figure

    return {name: save_figure(fig, out_dir, name, formats)
            for name, fig in report_figures(info).items()}


def _trials_csv(trials: pd.DataFrame) -> pd.DataFrame:
    first = [c for c in TRIAL_CSV_FIRST if c in trials.columns]
    rest = [c for c in trials.columns if c not in first and c not in ALGO_COLUMNS]
    return trials[first + rest]


def write_report(
    trials: pd.DataFrame,
    out_dir: str | Path = "results/report",
    formats: Sequence[str] = ("png",),
    ref: Sequence[float] = DEFAULT_REF,
    alpha: float = DEFAULT_ALPHA,
    *,
    storage_label: str = "a trials table",
    missing: Sequence[MissingArtifact] = (),
    importances: pd.DataFrame | None = None,
) -> ReportResult:
    """Compute the fronts of a trials table once and write tables, figures and REPORT.md.

    ``storage_label``, ``missing`` and ``importances`` as in :func:`build_report_info`.

    Writes into ``out_dir``: trials.csv, fronts.csv, summary.csv, train_time.csv,
    missing_artifacts.csv, one file per figure and format (pareto, cdf_unavailability,
    cdf_energy, cdf_bursts, train_reward) and REPORT.md.

    Raises:
        ReportError: no trial, or no COMPLETE trial.
    """
    if not isinstance(trials, pd.DataFrame):
        raise TypeError("write_report takes a trials table; for a storage use "
                        "linkadapt.study.write_study_report (or load_trials first)")
    formats = tuple(dict.fromkeys(f.lower().lstrip(".") for f in formats))
    if not formats or not set(formats) <= set(FIGURE_FORMATS):
        raise ValueError(f"formats must be a non-empty subset of {', '.join(FIGURE_FORMATS)}: "
                         f"{formats!r}")
    info = build_report_info(trials, storage_label, missing, importances, ref, alpha)
    trials, fronts, train_time, missing = info.trials, info.fronts, info.train_time, info.missing

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    tables = {
        "trials.csv": _trials_csv(trials),
        "fronts.csv": fronts.fronts,
        "summary.csv": fronts.summary,
        "train_time.csv": train_time,
        "importance.csv": info.importances,
        "missing_artifacts.csv": pd.DataFrame(
            [(m.study, m.algo, m.number, m.artifact_dir, ";".join(m.missing)) for m in missing],
            columns=["study", "algo", "number", "artifact_dir", "missing"],
        ),
    }
    for name, table in tables.items():
        table.to_csv(out / name, index=False)
        files.append(out / name)
    figure_files = _draw_figures(info, out, formats)
    for paths in figure_files.values():
        files.extend(paths)
    md = out / "REPORT.md"
    md.write_text(render_markdown(info, figure_files), encoding="utf-8")
    files.append(md)
    return ReportResult(out, md, files, trials, fronts, train_time, missing)
