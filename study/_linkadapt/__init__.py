"""``import linkadapt``: the toolkit's main entry points under one name.

The installed package ``linkadapt`` holds ``linkadapt.envs`` (the physics and the Gymnasium
environment), ``linkadapt.analysis`` (fronts, figures, the report, from tables) and
``linkadapt.study`` (running, storing and judging studies). The repository keeps them as its
top-level folders ``envs/``, ``analysis/`` and ``study/``; pyproject maps them under the one
name (``[tool.setuptools.package-dir]``), and this facade lives in ``study/_linkadapt``. It
only re-exports, and defines nothing of its own::

    import linkadapt
    linkadapt.__version__
    linkadapt.run_study(linkadapt.StudyConfig(algo="sac", trials=20))
    linkadapt.write_study_report("sqlite:///results/studies.db")
    env = linkadapt.InXLinkEnv(linkadapt.ScenarioConfig())

Importing it changes no global state. ``main`` is the ``linkadapt`` command itself: it loads
the CLI only when called, and then does what the command does to its process (one BLAS thread
unless set, Optuna and library warnings quiet, SIGTERM handled as Ctrl-C).
"""

from __future__ import annotations

from collections.abc import Sequence

from linkadapt.analysis import compare_fronts, write_report
from linkadapt.envs import (
    ENV_ID,
    ConditionedPolicy,
    InXLinkEnv,
    OmegaConditioned,
    ScenarioConfig,
    feasibility_edge,
    make_reference,
    simulate,
)
from linkadapt.study import (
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
    load_trials,
    open_study,
    run_study,
    write_study_report,
)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``linkadapt`` command line with ``argv`` (default ``sys.argv[1:]``); returns the
    exit status. It changes this process as the command would (see the module docstring)."""
    from linkadapt.study.cli import main as _main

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
    "write_study_report",
]
