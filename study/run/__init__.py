"""linkadapt.study.run — running Algorithm 1: the study's configuration and presets, the
samplers, opening a study, one trial as a pipeline, the worker loop, parallel workers, recovery
after crashes, and the progress bar."""

from ._config import AGENTS, StudyConfig, check_study_name
from ._open import open_study
from ._presets import PRESETS, Preset, get_preset
from ._pruning import PRUNERS, MedianPruner
from ._recovery import recover
from ._runner import StudyResult, run_study
from ._sampling import SAMPLERS, make_sampler
from ._trial import TrialOutcome, TrialSpec, run_trial
from ._worker import WorkerReport, quiet_worker_process, run_worker

__all__ = [
    "AGENTS",
    "PRESETS",
    "PRUNERS",
    "MedianPruner",
    "Preset",
    "SAMPLERS",
    "StudyConfig",
    "StudyResult",
    "TrialOutcome",
    "TrialSpec",
    "WorkerReport",
    "check_study_name",
    "get_preset",
    "make_sampler",
    "open_study",
    "quiet_worker_process",
    "recover",
    "run_study",
    "run_trial",
    "run_worker",
]
