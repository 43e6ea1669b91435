"""The liveness beats: ``every`` and the journal storage's trial heartbeat, on a real journal."""

import threading
import time

import optuna
import pytest

from linkadapt.study.core._periodic import every
from linkadapt.study.run._worker import _journal_heartbeat
from linkadapt.study.storage import trial_attrs
from linkadapt.study.storage._open import open_storage
from linkadapt.study.storage._schema import HEARTBEAT_ATTR


def _until(cond, deadline_s: float = 60.0) -> bool:
    """Poll ``cond`` (no fixed sleep: a slow machine only takes longer)."""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return False


def _new_threads(before: set[threading.Thread], name: str) -> list[threading.Thread]:
    """Threads called ``name`` started since ``before`` (not ones other tests left)."""
    return [t for t in threading.enumerate() if t.name == name and t not in before]


def test_every_beats_until_the_block_ends_and_then_stops() -> None:
    beats: list[float] = []
    before = set(threading.enumerate())
    with every(0.01, lambda: beats.append(time.monotonic()), "test-beat"):
        assert _until(lambda: len(beats) >= 3)
        assert len(_new_threads(before, "test-beat")) == 1
    n = len(beats)
    assert _new_threads(before, "test-beat") == []
    time.sleep(0.05)
    assert len(beats) == n  # the thread is joined: no beat after the block


def test_every_stops_when_the_block_raises_and_passes_the_error_on() -> None:
    before = set(threading.enumerate())
    with pytest.raises(KeyError), every(0.01, lambda: None, "test-raise"):
        raise KeyError("x")
    assert _new_threads(before, "test-raise") == []


def test_journal_heartbeat_advances_while_the_trial_runs(tmp_path) -> None:
    storage = open_storage(str(tmp_path / "j.log"))
    study = optuna.create_study(storage=storage, directions=["minimize", "minimize"])
    trial = study.ask()

    def stored() -> float | None:
        return trial_attrs(study.get_trials(deepcopy=False)[0]).get(HEARTBEAT_ATTR)

    before = set(threading.enumerate())
    beat = _journal_heartbeat(trial, 0.02)
    first = stored()
    assert first is not None  # a beat at once, before the thread even starts
    with beat:
        assert _until(lambda: stored() > first)
    study.tell(trial, [0.0, 0.0])
    assert _new_threads(before, "linkadapt-heartbeat") == []
