"""Loaded by every Python process whose PYTHONPATH starts with this folder (the ``stall``
fixture): with ``LINKADAPT_STALL_DIR`` set, every trial's training stalls after a tenth of its
QL steps or 100 SB3 steps, leaving a mark file per stalled process, until the file named by
``LINKADAPT_STALL_RELEASE`` exists (then training goes on to its end)."""

from __future__ import annotations

import os
import time
from typing import Any


def _stall(kind: str) -> None:
    d = os.environ["LINKADAPT_STALL_DIR"]
    with open(os.path.join(d, f"train-{kind}-{os.getpid()}"), "w"):
        pass
    release = os.environ.get("LINKADAPT_STALL_RELEASE", "")
    while not (release and os.path.exists(release)):  # or until a signal ends this process
        time.sleep(0.05)


def _install() -> None:
    from _patch import patch
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    from linkadapt.study.agents import _ql, _sb3

    class StallCallback(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= 100:
                _stall("sb3")
            return True

    def ql_learn(real: Any) -> Any:
        def learn(self: Any, env: Any, total_steps: int, **kw: Any) -> Any:
            out = real(self, env, max(1, total_steps // 10))
            _stall("ql")
            return out
        return learn

    def build(real: Any) -> Any:
        def build_model(*a: Any, **k: Any) -> Any:
            model = real(*a, **k)

            def learn(*a2: Any, callback: Any = None, **k2: Any) -> Any:
                # The class's own learn again, so that model.save (after a release) pickles
                # no stand-in holding the model; the learner's own callbacks still run.
                del model.learn
                stall = StallCallback() if callback is None else \
                    CallbackList([callback, StallCallback()])
                return model.learn(*a2, callback=stall, **k2)

            model.learn = learn
            return model
        return build_model

    patch(_ql.QLearner, "learn", ql_learn)
    patch(_sb3, "build_model", build)


if os.environ.get("LINKADAPT_STALL_DIR"):
    _install()
