"""linkadapt.study — Algorithm 1 as resumable Optuna studies (docs/model.md §4).

Library API::

    from study import StudyConfig, run_study
    run_study(StudyConfig(algo="sac", trials=20, w1=0.3))
"""

from ._algos import ALGORITHMS, LEARNERS, AlgoSpec, get_algo
from ._errors import LinkadaptError
from ._evaluate import EvalRequest, evaluate
from ._judge import Judgement, judge_studies
from ._presets import PRESETS, Preset, get_preset
from ._runner import StudyConfig, StudyResult, count_states, open_study, run_study
from ._storage import DEFAULT_STORAGE, open_storage, redact
from ._version import __version__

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
    "open_storage",
    "open_study",
    "redact",
    "run_study",
]
