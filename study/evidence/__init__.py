"""linkadapt.study.evidence — reading studies back: the trials table, reports, status and
verification, evaluation of one policy, comparison of fronts, the judge's verdict, the evidence
plan and docs/results.md, the demo, and the dashboard."""

from ._compare import compare_studies
from ._dashboard import serve
from ._demo import run_demo
from ._evaluate import EvalRequest, evaluate, parse_params, scenario_from_cli
from ._judge import HOLDOUT_SEED, Judgement, judge_studies, judgement_dict, judgement_markdown
from ._plan import run_evidence
from ._report import write_study_report
from ._results_doc import write_results
from ._robustness import Cell, matrix_markdown, robustness_matrix
from ._scenarios_info import ScenarioResult, scenarios_info
from ._scenarios_write import write_scenarios
from ._status import study_status, verify_study
from ._table import algo_kind, load_trials, param_importances

__all__ = [
    "Cell",
    "matrix_markdown",
    "robustness_matrix",
    "EvalRequest",
    "HOLDOUT_SEED",
    "Judgement",
    "algo_kind",
    "compare_studies",
    "evaluate",
    "judge_studies",
    "judgement_dict",
    "judgement_markdown",
    "load_trials",
    "param_importances",
    "parse_params",
    "run_demo",
    "run_evidence",
    "scenario_from_cli",
    "serve",
    "study_status",
    "verify_study",
    "write_results",
    "write_scenarios",
    "scenarios_info",
    "ScenarioResult",
    "write_study_report",
]
