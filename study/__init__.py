"""linkadapt.study — Algorithm 1 as resumable Optuna studies, and the evidence read back from
them (docs/model.md §4). Its rooms, lowest first, each importing only those below it:

- ``core``: one-line user errors, table text, the version, process identity;
- ``storage``: URLs, the one retry mechanism, opening a storage and its studies, the schema,
  trial-state queries and writes;
- ``artifacts``: a trial folder's protocol on disk (atomic write, seal, hashes, verify);
- ``agents``: the registry, one adapter per kind, SB3 and QL, the conditioned shared agent,
  saved policies;
- ``run``: configuration, presets, samplers, one trial, workers, recovery, progress;
- ``evidence``: the trials table, report, status, evaluate, compare, judge, results doc, demo;
- ``cli``: the ``linkadapt`` command, one module per command group.

Library API::

    from linkadapt.study import StudyConfig, run_study
    run_study(StudyConfig(algo="sac", trials=20, w1=0.3))
"""

from .agents import ALGORITHMS, LEARNERS, AlgoSpec, get_algo
from .core import LinkadaptError, __version__
from .evidence import (
    EvalRequest,
    Judgement,
    evaluate,
    judge_studies,
    load_trials,
    write_study_report,
)
from .run import PRESETS, Preset, StudyConfig, StudyResult, get_preset, open_study, run_study
from .storage import DEFAULT_STORAGE, count_states, open_storage, open_studies, redact

__all__ = [
    "ALGORITHMS",
    "DEFAULT_STORAGE",
    "LEARNERS",
    "PRESETS",
    "AlgoSpec",
    "EvalRequest",
    "Judgement",
    "LinkadaptError",
    "Preset",
    "StudyConfig",
    "StudyResult",
    "__version__",
    "count_states",
    "evaluate",
    "get_algo",
    "get_preset",
    "judge_studies",
    "load_trials",
    "open_storage",
    "open_studies",
    "open_study",
    "redact",
    "run_study",
    "write_study_report",
]
