"""The study's progress bar against a real SQLite study: it counts a trial's training steps
from its progress file until the storage holds the trial finished, and never runs backwards."""

from __future__ import annotations

from pathlib import Path

import pytest
from optuna.trial import TrialState

from linkadapt.envs import ScenarioConfig
from linkadapt.study.run import StudyConfig
from linkadapt.study.run._open import open_study
from linkadapt.study.run._progress import PROGRESS_DIR, ProgressBar, StepReporter, discard_progress
from linkadapt.study.run._recovery import recover


@pytest.fixture
def cfg(tmp_path: Path) -> StudyConfig:
    return StudyConfig(algo="ql", storage=f"sqlite:///{tmp_path / 's.db'}", trials=2,
                       train_episodes=2, test_episodes=5, results=str(tmp_path / "res"),
                       scenario=ScenarioConfig(episode_slots=50), progress=False)


def test_steps_stay_counted_from_training_end_to_complete(cfg: StudyConfig) -> None:
    study = open_study(cfg)
    folder = Path(cfg.results) / cfg.study_name
    bar = ProgressBar(cfg, study)
    trial = study.ask()  # RUNNING, as a worker's trial is
    rep = StepReporter(folder, trial.number, 100, period=0.0)
    rep.update(60)
    bar.update()
    assert bar.bar.n == 60
    rep.update(100)
    rep.close()  # training over; the test phase and the storage writes follow
    bar.update()
    assert bar.bar.n == 100  # was 0: the steps vanished until the trial was COMPLETE
    study.tell(trial, [0.1, 0.2])
    discard_progress(folder, trial.number)
    bar.update()
    assert bar.bar.n == 100  # one complete trial of 2 × 50 slots
    bar.close()


def test_the_bar_never_runs_backwards_when_a_trial_fails(cfg: StudyConfig) -> None:
    study = open_study(cfg)
    folder = Path(cfg.results) / cfg.study_name
    bar = ProgressBar(cfg, study)
    trial = study.ask()
    StepReporter(folder, trial.number, 100, period=0.0).update(80)
    bar.update()
    study.tell(trial, state=TrialState.FAIL)
    bar.update()
    assert bar.bar.n == 80
    bar.close()


def test_recovery_removes_progress_files_of_finished_trials(cfg: StudyConfig) -> None:
    study = open_study(cfg)
    folder = Path(cfg.results) / cfg.study_name
    done, live = study.ask(), study.ask()
    for t in (done, live):
        StepReporter(folder, t.number, 100).update(10, force=True)
    study.tell(done, [0.1, 0.2])
    recover(study, folder, grace_period=3600)
    left = sorted(p.name for p in (folder / PROGRESS_DIR).iterdir())
    assert left == [f"trial-{live.number}.json"]
