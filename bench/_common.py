"""Helpers shared by the measurements: thread pinning, medians of repeats, load, machine."""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

#: The paper's Table III: ms per training step on an i7-6850K + TITAN X.
PAPER_MS_PER_STEP = {"sac": 11.538, "ddpg": 6.467, "td3": 6.072, "a2c": 2.205, "ppo": 1.914}
SB3_ALGOS = tuple(PAPER_MS_PER_STEP)
#: The paper preset: trials per algorithm, training slots and test episodes of a trial.
PAPER_TRIALS, PAPER_TRAIN_STEPS, PAPER_TEST_EPISODES = 100, 25_000, 1000
CORES = 2


#: Cores that other processes may use during a timing for its wall time to count as idle.
IDLE_OTHERS = 0.2


def pin_threads() -> int:
    """One torch thread, CPU only (BLAS threads are pinned by ``bench/__main__`` at import)."""
    import torch

    torch.set_num_threads(1)
    return torch.get_num_threads()


def load() -> float:
    """1-minute load average (other engineers share the machine)."""
    return round(os.getloadavg()[0], 2)


class Timer:
    """Wall time of a block and the 1-minute load average at its start and end."""

    def __enter__(self) -> Timer:
        self.load0 = os.getloadavg()[0]
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc: object) -> None:
        self.seconds = time.perf_counter() - self.t0
        self.load = round(max(self.load0, os.getloadavg()[0]), 2)


def median_of(fn: Callable[[], object], repeats: int) -> tuple[float, list[float], float]:
    """(median seconds, every run's seconds, highest load seen) of ``repeats`` calls of fn."""
    runs, loads = [], []
    for _ in range(repeats):
        with Timer() as t:
            fn()
        runs.append(t.seconds)
        loads.append(t.load)
    return statistics.median(runs), [round(r, 4) for r in runs], max(loads)


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def machine() -> dict:
    import platform

    import torch

    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "blas_threads": os.environ.get("OMP_NUM_THREADS"),
        "torch": torch.__version__,
        "python": platform.python_version(),
        "load_at_start": [round(x, 2) for x in os.getloadavg()],
    }


def _machine_cpu() -> tuple[float, float]:
    """(busy, steal) CPU seconds of the whole machine since boot, from /proc/stat."""
    vals = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    tick = os.sysconf("SC_CLK_TCK")
    idle = vals[3] + (vals[4] if len(vals) > 4 else 0)
    steal = vals[7] if len(vals) > 7 else 0
    return (sum(vals[:8]) - idle - steal) / tick, steal / tick


class QuietMeter:
    """Cores this process and its reaped descendants used over a block, and everything else,
    from counters read at its start and end only: no sampling thread.

    A sampling thread in the measured process competes with a trial for the GIL and a core:
    in the ``--jobs 1`` parallel bench (the trial runs in the measuring process) it cost a QL
    trial about a second, 4.85–4.99 s against 3.65–4.15 s without it (measured idle, issue
    12). Use this one around work done in this process or in children it waits for.
    """

    def __enter__(self) -> QuietMeter:
        import resource

        self._r0 = _rusage_seconds(resource.RUSAGE_SELF) + \
            _rusage_seconds(resource.RUSAGE_CHILDREN)
        self._m0 = _machine_cpu()
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc: object) -> None:
        import resource

        wall = time.perf_counter() - self._t0
        ours = _rusage_seconds(resource.RUSAGE_SELF) + \
            _rusage_seconds(resource.RUSAGE_CHILDREN) - self._r0
        busy, steal = (b - a for a, b in zip(self._m0, _machine_cpu(), strict=True))
        self.cores_ours = round(ours / wall, 2)
        self.cores_others = round(max(busy - ours, 0.0) / wall, 2)
        self.cores_steal = round(steal / wall, 2)


def _rusage_seconds(who: int) -> float:
    import resource

    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


def in_fresh_process(func: str, **kwargs: object) -> dict:
    """``bench.MODULE:FUNC(**kwargs)`` run in a new interpreter; its JSON result.

    Each configuration runs in a process of its own, as a study does, and its CPU use is
    measured from here (:class:`QuietMeter`), so no meter runs inside the measured process.
    The result gains ``cores_study`` (cores the child and its workers used), ``cores_others``
    (everything else), ``cores_steal`` and ``idle`` (others used ≤ ``IDLE_OTHERS`` cores).
    """
    import json
    import subprocess
    import sys

    module, _, name = func.partition(":")
    meter = QuietMeter()
    code = ("import json, sys\n"
            "from bench._common import pin_threads\n"
            "pin_threads()\n"
            f"from {module} import {name} as f\n"
            "print('BENCH-RESULT ' + json.dumps(f(**json.loads(sys.argv[1]))))\n")
    with meter:  # measured from here, the parent: nothing runs in the measured process
        p = subprocess.run([sys.executable, "-c", code, json.dumps(kwargs)],
                           capture_output=True, text=True,
                           env={**os.environ, "OMP_NUM_THREADS": "1"})
    lines = [x for x in p.stdout.splitlines() if x.startswith("BENCH-RESULT ")]
    if p.returncode != 0 or not lines:
        raise RuntimeError(f"{func} failed ({p.returncode}): {p.stderr.strip()[-500:]}")
    out = json.loads(lines[-1][len("BENCH-RESULT "):])
    # The whole child's life (interpreter start-up included) and its workers, once reaped.
    out.update(cores_study=meter.cores_ours, cores_others=meter.cores_others,
               cores_steal=meter.cores_steal, idle=meter.cores_others <= IDLE_OTHERS)
    return out
