"""``import linkadapt``: the toolkit's main entry points under one name.

The project's top level is fixed to ``envs/``, ``study/`` and ``analysis/`` (one package per
job), so this facade lives here and pyproject maps the name ``linkadapt`` onto this folder
(``[tool.setuptools] package-dir``); it only re-exports, and defines nothing of its own::

    import linkadapt
    linkadapt.__version__
    linkadapt.run_study(linkadapt.StudyConfig(algo="sac", trials=20))
    linkadapt.write_report("sqlite:///results/studies.db")
    env = linkadapt.InXLinkEnv(linkadapt.ScenarioConfig())

Importing it changes no global state. ``main`` is the ``linkadapt`` command itself: it loads
the CLI only when called, and then does what the command does to its process (one BLAS thread
unless set, Optuna and library warnings quiet, SIGTERM handled as Ctrl-C).
"""

from __future__ import annotations

from collections.abc import Sequence

from analysis import compare_fronts, load_trials, write_report
from envs import (
    ENV_ID,
    ConditionedPolicy,
    InXLinkEnv,
    OmegaConditioned,
    ScenarioConfig,
    feasibility_edge,
    make_reference,
    simulate,
)
from study import (
    ALGORITHMS,
    PRESETS,
    EvalRequest,
    LinkadaptError,
    StudyConfig,
    StudyResult,
    __version__,
    evaluate,
    get_algo,
    get_preset,
    judge_studies,
    open_study,
    run_study,
)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``linkadapt`` command line with ``argv`` (default ``sys.argv[1:]``); returns the
    exit status. It changes this process as the command would (see the module docstring)."""
    from study.cli import main as _main

    return _main(argv)


__all__ = [
    "ALGORITHMS",
    "ENV_ID",
    "PRESETS",
    "ConditionedPolicy",
    "EvalRequest",
    "InXLinkEnv",
    "LinkadaptError",
    "OmegaConditioned",
    "ScenarioConfig",
    "StudyConfig",
    "StudyResult",
    "__version__",
    "compare_fronts",
    "evaluate",
    "feasibility_edge",
    "get_algo",
    "get_preset",
    "judge_studies",
    "load_trials",
    "main",
    "make_reference",
    "open_study",
    "run_study",
    "simulate",
    "write_report",
]
