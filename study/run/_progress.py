"""Progress of a study: the workers' training steps, and the bar (tqdm) the parent draws.

A worker never prints. While it trains, it rewrites one small JSON file per trial,
``RESULTS/STUDY/.progress/trial-N.json`` (steps done, steps in all), at most once a second and
by an atomic rename; the bar sums the files of the trials the storage holds as RUNNING (on
any host that shares the results folder) with the steps of the complete trials, so a study of
long trials shows steps done and an ETA from the step rate, not ``0/100 [?]``.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any, TextIO

import optuna
from optuna.trial import TrialState

from linkadapt.study.agents import get_algo
from linkadapt.study.storage import count_states

from ._config import StudyConfig
from ._display import Clock, Eta, Snapshot, make_display

PROGRESS_DIR = ".progress"


class StepReporter:
    """A trial's training progress, written for the parent's bar (cheap: ≤ 1 write a second)."""

    def __init__(self, folder: Path, number: int, total: int, period: float = 1.0) -> None:
        self.path = folder / PROGRESS_DIR / f"trial-{number}.json"
        self.number, self.total, self.period = number, int(total), period
        self._last = 0.0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.update(0, force=True)

    def update(self, steps: int, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < self.period:
            return
        self._last = now
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}")
        text = json.dumps({"trial": self.number, "steps": int(steps), "total": self.total})
        try:
            try:
                tmp.write_text(text)
            except FileNotFoundError:  # removed as empty by a run that ended meanwhile
                tmp.parent.mkdir(parents=True, exist_ok=True)
                tmp.write_text(text)
            os.replace(tmp, self.path)
        except OSError:  # progress is a courtesy: never fail a trial over it
            pass

    def close(self) -> None:
        """The trial's training is over. Its file stays until the trial is finished in the
        storage (``discard_progress``): removed now, its steps would vanish from the bar for
        the test phase and the storage writes, and the bar would run backwards."""


def discard_progress(folder: Path, number: int) -> None:
    """Remove trial ``number``'s progress file once the storage holds it finished."""
    try:
        (folder / PROGRESS_DIR / f"trial-{number}.json").unlink()
    except OSError:
        pass


def steps_in_flight(folder: Path, running: set[int]) -> int:
    """Training steps done so far by the trials in ``running``, from their progress files."""
    done = 0
    for p in (folder / PROGRESS_DIR).glob("trial-*.json"):
        try:
            d = json.loads(p.read_text())
        except (OSError, ValueError):
            continue
        if d.get("trial") in running:
            done += min(int(d.get("steps", 0)), int(d.get("total", 0)))
    return done


class ProgressBar:
    """The study's progress as the parent process shows it (``_display``: a bar on a
    terminal, plain lines elsewhere). Learners: training steps of the whole study (complete
    trials count in full), with an ETA from them; references and conditioned studies (no
    training per trial): trials. Beside them, complete/target trials, feasible so far,
    running and failed, read in the same update."""

    def __init__(self, cfg: StudyConfig, study: optuna.Study, stream: TextIO | None = None,
                 clock: Clock = time.monotonic) -> None:
        self.study, self.target = study, cfg.target
        self.folder = Path(cfg.results) / cfg.study_name
        preset = cfg.resolved_preset()
        # Trials of references and of a shared (conditioned) agent train nothing: count trials.
        trains = get_algo(cfg.algo).kind != "reference" and cfg.agent != "conditioned"
        self.per_trial = preset.train_episodes * cfg.scenario.episode_slots if trains else 0
        self.total = self.target * (self.per_trial or 1)
        self.n = 0
        self.eta = Eta(clock)
        self._lock = threading.Lock()
        first = self._snapshot()
        self.display = make_display(stream or sys.stderr, cfg.study_name,
                                    "step" if self.per_trial else "trial", first, clock)
        self._show(first)

    def _snapshot(self) -> Snapshot:
        c = count_states(self.study)
        in_flight = 0
        if self.per_trial and c["running"]:
            running = {t.number for t in (self.study.get_trials(
                deepcopy=False, states=(TrialState.RUNNING,)))}
            in_flight = steps_in_flight(self.folder, running)
        n = min(c["complete"], self.target) * (self.per_trial or 1) + in_flight
        # never backwards: a failed trial's steps are held until the study passes them
        self.n = max(self.n, min(n, self.total))
        return Snapshot(self.n, self.total, c["complete"], self.target, c["feasible"],
                        c["running"], c["fail"])

    def _show(self, s: Snapshot, final: bool = False) -> None:
        self.display.show(s, self.eta.update(s.n, s.total), final)

    def update(self, *_: Any) -> None:
        with self._lock:
            self._show(self._snapshot())

    def start_ticker(self, period: float = 2.0) -> threading.Event:
        """Refresh from a thread every ``period`` s (``--jobs 1`` trains in this process)."""
        stop = threading.Event()

        def tick() -> None:
            while not stop.wait(period):
                try:
                    self.update()
                except Exception:  # a storage hiccup must not kill the bar's thread
                    continue

        threading.Thread(target=tick, name="linkadapt-progress", daemon=True).start()
        return stop

    def close(self) -> None:
        with self._lock:
            self._show(self._snapshot(), final=True)
            self.display.close()
