"""The study's progress against a real SQLite study: it counts a trial's training steps from
its progress file until the storage holds the trial finished, and never runs backwards; its
ETA never rises and is redrawn at every update, its counts and its postfix agree, and a
terminal without columns or a file gets plain periodic lines. The clock is injected: no test
here waits."""

from __future__ import annotations

import io
import os
import re
from pathlib import Path

import pytest
from optuna.trial import TrialState

from linkadapt.envs import ScenarioConfig
from linkadapt.study.run import StudyConfig
from linkadapt.study.run._display import BarDisplay, LineDisplay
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
    bar = ProgressBar(cfg, study, stream=io.StringIO())
    trial = study.ask()  # RUNNING, as a worker's trial is
    rep = StepReporter(folder, trial.number, 100, period=0.0)
    rep.update(60)
    bar.update()
    assert bar.n == 60
    rep.update(100)
    rep.close()  # training over; the test phase and the storage writes follow
    bar.update()
    assert bar.n == 100  # was 0: the steps vanished until the trial was COMPLETE
    study.tell(trial, [0.1, 0.2])
    discard_progress(folder, trial.number)
    bar.update()
    assert bar.n == 100  # one complete trial of 2 × 50 slots
    bar.close()


def test_the_bar_never_runs_backwards_when_a_trial_fails(cfg: StudyConfig) -> None:
    study = open_study(cfg)
    folder = Path(cfg.results) / cfg.study_name
    bar = ProgressBar(cfg, study, stream=io.StringIO())
    trial = study.ask()
    StepReporter(folder, trial.number, 100, period=0.0).update(80)
    bar.update()
    study.tell(trial, state=TrialState.FAIL)
    bar.update()
    assert bar.n == 80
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


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def _terminal(cols: int, rows: int = 24) -> tuple[int, io.TextIOWrapper]:
    """A real pseudo-terminal of that size, raw (what is written is what is read)."""
    import fcntl
    import pty
    import struct
    import termios
    import tty

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
    tty.setraw(slave)
    os.set_blocking(master, False)
    return master, open(slave, "w", closefd=True)


def _drain(master: int) -> str:
    out = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except BlockingIOError:
            return out.decode()
        if not chunk:
            return out.decode()
        out += chunk


def _eta_seconds(frame: str) -> float | None:
    m = re.search(r"<(\?|[\d:]+),", frame)
    assert m, frame
    if m.group(1) == "?":
        return None
    parts = [int(x) for x in m.group(1).split(":")]
    return float(sum(p * 60 ** i for i, p in enumerate(reversed(parts))))


def test_the_eta_never_rises_and_every_update_redraws(cfg: StudyConfig) -> None:
    study = open_study(cfg)
    folder = Path(cfg.results) / cfg.study_name
    clock = Clock()
    master, term = _terminal(120)
    bar = ProgressBar(cfg, study, stream=term, clock=clock)
    assert isinstance(bar.display, BarDisplay)
    _drain(master)
    trial = study.ask()
    rep = StepReporter(folder, trial.number, 100, period=0.0)
    # training (steps grow), then its test phase (no step for 10 s), then the next trial
    plan = [(s, None) for s in (20, 40, 60, 80, 100)] + [(100, None)] * 5 + [(100, "tell")]
    plan += [(s, "second" if s == 10 else None) for s in (10, 30, 50)]
    etas, second = [], None
    for steps, event in plan:
        clock.t += 2.0
        if event == "tell":
            study.tell(trial, [0.1, 0.2])
            discard_progress(folder, trial.number)
        elif event == "second":
            second = study.ask()
            rep = StepReporter(folder, second.number, 100, period=0.0)
        (rep.update(steps) if event != "tell" else None)
        bar.update()
        frames = [f for f in _drain(master).split("\r") if f.strip()]
        assert len(frames) == 1, frames  # redrawn at this update (the ticker's, every 2 s)
        etas.append(_eta_seconds(frames[0]))
    shown = [e for e in etas if e is not None]
    assert len(shown) == len(etas)
    # tqdm's own ETA rose 1:40 -> 2:02 in a pause like this one
    assert all(b <= a for a, b in zip(shown, shown[1:], strict=False)), etas
    bar.close()
    term.close()
    os.close(master)


def test_the_bar_and_its_postfix_count_the_same_trials(tmp_path: Path) -> None:
    cfg = StudyConfig(algo="fbl-la", storage=f"sqlite:///{tmp_path / 's.db'}", trials=3,
                      test_episodes=5, results=str(tmp_path / "res"),
                      scenario=ScenarioConfig(episode_slots=50), progress=False)
    study = open_study(cfg)
    master, term = _terminal(150)
    bar = ProgressBar(cfg, study, stream=term, clock=Clock())
    for k in (1, 2, 3):
        t = study.ask()
        study.tell(t, [0.1, 0.2])
        bar.update()
        (frame,) = [f for f in _drain(master).split("\r") if f.strip()][-1:]
        assert f" {k}/3 [" in frame and f"trials={k}/3" in frame, frame  # was 1/3, trials=0/3
    bar.close()
    term.close()
    os.close(master)


@pytest.mark.parametrize("where", ["0-column terminal", "0-row terminal", "file"])
def test_no_columns_or_a_file_get_plain_periodic_lines(cfg: StudyConfig, where: str) -> None:
    study = open_study(cfg)
    folder = Path(cfg.results) / cfg.study_name
    clock = Clock()
    sizes = {"0-column terminal": (0, 24), "0-row terminal": (120, 0)}
    master, term = _terminal(*sizes[where]) if where in sizes else (None, io.StringIO())
    bar = ProgressBar(cfg, study, stream=term, clock=clock)
    assert isinstance(bar.display, LineDisplay)
    trial = study.ask()
    rep = StepReporter(folder, trial.number, 100, period=0.0)
    for dt, steps in ((10, 20), (10, 40), (11, 60), (9, 80), (22, 100)):
        clock.t += dt
        rep.update(steps)
        bar.update()
    bar.close()
    text = term.getvalue() if master is None else _drain(master)
    lines = text.splitlines()
    assert "\r" not in text and text.endswith("\n"), text
    # at the start, after 31 s and after 62 s (a line every 30 s at most), and the last one
    assert [ln.split(":")[1].split()[0] for ln in lines] == ["0/200", "60/200", "100/200",
                                                            "100/200"], lines
    assert lines[-1].endswith("trials=0/2, feasible=0, running=1, failed=0"), lines
    if master is not None:
        term.close()
        os.close(master)
