"""``python tests/hooks/killpoints.py ARGS``: the real ``linkadapt`` CLI in a process that
SIGKILLs itself at the point named by ``KILL_AT``, on the ``KILL_NTH``-th time it gets there
(default 2: the second trial). Precise kill points without any test hook in the product code.

``KILL_SIGNAL=STOP`` stops the process there instead (SIGSTOP): it goes on where it stopped
once it gets SIGCONT. A test sees the stop with ``os.waitpid(pid, os.WUNTRACED)``."""

from __future__ import annotations

import os
import signal
import sys
from typing import Any

from _patch import patch

from linkadapt.study.agents import _conditioned as S
from linkadapt.study.agents import _ql as Q
from linkadapt.study.cli import main
from linkadapt.study.run import _trial as T
from linkadapt.study.run import _worker as R

POINT = os.environ["KILL_AT"]
NTH = int(os.environ.get("KILL_NTH", "2"))
SIGNAL = {"KILL": signal.SIGKILL, "STOP": signal.SIGSTOP}[os.environ.get("KILL_SIGNAL", "KILL")]
_calls = [0]


def due() -> bool:
    _calls[0] += 1
    return _calls[0] == NTH  # the second trial of this process, by default


def die() -> None:
    os.kill(os.getpid(), SIGNAL)


def after(real: Any) -> Any:
    """``real``, then death when due."""
    def wrapped(*a: Any, **k: Any) -> Any:
        out = real(*a, **k)
        if due():
            die()
        return out
    return wrapped


def before(real: Any) -> Any:
    """Death when due, else ``real``."""
    def wrapped(*a: Any, **k: Any) -> Any:
        if due():
            die()
        return real(*a, **k)
    return wrapped


def torn_write(real: Any) -> Any:
    """Artifacts half-written: two files truncated mid-way, then death."""
    def wrapped(folder: Any, *a: Any, **k: Any) -> Any:
        real(folder, *a, **k)
        if due():
            for name in ("episodes.csv", "metrics.json"):
                data = (folder / name).read_bytes()
                (folder / name).write_bytes(data[: len(data) // 2])
            die()
    return wrapped


def mid_train(real: Any) -> Any:
    """QL killed after some of its training steps, whatever the speed."""
    def learn(self: Any, env: Any, total_steps: int, **kw: Any) -> Any:
        if due():
            real(self, env, max(1, total_steps // 4))
            die()
        return real(self, env, total_steps, **kw)
    return learn


if POINT == "test":  # the model is saved, the test phase has begun
    patch(T, "simulate", before)
elif POINT == "write":
    patch(T, "write_artifacts", torn_write)
elif POINT == "after-constraint":  # the constraint is stored, the trial not yet COMPLETE
    import optuna

    patch(optuna.trial.Trial, "set_constraint", after)
elif POINT == "mid-train":
    patch(Q.QLearner, "learn", mid_train)
elif POINT == "after-rename":  # artifacts in place, the trial not yet told COMPLETE
    patch(R, "run_trial", after)
elif POINT == "shared-before-rename":  # hashed, marked and flushed, not yet in place
    patch(S, "fsync_tree", after)
elif POINT == "shared-after-publish":  # in place, complete; the builder dies before using it
    patch(S, "publish", after)
elif POINT == "shared-before-store":  # trained and hashed; its hashes not yet stored
    patch(S, "store_hashes", before)
else:
    raise SystemExit(f"unknown KILL_AT {POINT!r}")

sys.exit(main(sys.argv[1:]))
