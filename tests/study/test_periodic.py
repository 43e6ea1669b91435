"""The liveness beats: ``every`` and the journal storage's trial heartbeat, on a real journal."""

import threading
import time

import optuna

from study._periodic import every
from study._schema import HEARTBEAT_ATTR
from study._storage import open_storage
from study._worker import _journal_heartbeat


def _until(cond, deadline_s: float = 60.0) -> bool:
    """Poll ``cond`` (no fixed sleep: a slow machine only takes longer)."""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return False


def _alive(name: str) -> bool:
    return any(t.name == name for t in threading.enumerate())


def test_every_beats_until_the_block_ends_and_then_stops() -> None:
    beats: list[float] = []
    with every(0.01, lambda: beats.append(time.monotonic()), "test-beat"):
        assert _until(lambda: len(beats) >= 3)
        assert _alive("test-beat")
    n = len(beats)
    assert not _alive("test-beat")
    time.sleep(0.05)
    assert len(beats) == n  # the thread is joined: no beat after the block


def test_every_stops_when_the_block_raises() -> None:
    try:
        with every(0.01, lambda: None, "test-raise"):
            raise KeyError("x")
    except KeyError:
        pass
    assert not _alive("test-raise")


def test_journal_heartbeat_advances_while_the_trial_runs(tmp_path) -> None:
    storage = open_storage(str(tmp_path / "j.log"))
    study = optuna.create_study(storage=storage, directions=["minimize", "minimize"])
    trial = study.ask()

    def stored() -> float | None:
        return study.get_trials(deepcopy=False)[0].user_attrs.get(HEARTBEAT_ATTR)

    with _journal_heartbeat(trial, 0.02):
        first = stored()
        assert first is not None  # a beat at once, before the first interval
        assert _until(lambda: stored() > first)
    study.tell(trial, [0.0, 0.0])
    assert not _alive("linkadapt-heartbeat")
