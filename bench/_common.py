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


def _proc_table() -> dict[int, tuple[int, float]]:
    """pid -> (ppid, CPU seconds so far) of every process."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cpu = (int(fields[11]) + int(fields[12])) / tick  # utime + stime
            out[int(stat.parent.name)] = (int(fields[1]), cpu)
        except (OSError, ValueError, IndexError):
            continue
    return out


def _machine_cpu() -> tuple[float, float]:
    """(busy, steal) CPU seconds of the whole machine since boot, from /proc/stat."""
    vals = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    tick = os.sysconf("SC_CLK_TCK")
    idle = vals[3] + (vals[4] if len(vals) > 4 else 0)
    steal = vals[7] if len(vals) > 7 else 0
    return (sum(vals[:8]) - idle - steal) / tick, steal / tick


class CpuMeter:
    """Cores used by this process and its descendants, and by everything else, over a block.

    A thread samples /proc every ``interval`` seconds; a process's CPU counts up to its last
    sample (loky keeps its workers alive after a run, so none is lost). ``ours`` + ``others``
    is what the machine was busy with; ``steal`` is what the hypervisor took.
    """

    def __init__(self, interval: float = 0.25) -> None:
        self.interval = interval

    def _ours(self) -> dict[int, float]:
        table = _proc_table()
        me, mine = os.getpid(), {}
        for pid, (_, cpu) in table.items():
            p, depth = pid, 0
            while p not in (0, 1) and depth < 32:
                if p == me:
                    mine[pid] = cpu
                    break
                p, depth = table.get(p, (0, 0.0))[0], depth + 1
        return mine

    def _sample(self) -> None:
        for pid, cpu in self._ours().items():
            self._seen[pid] = max(cpu, self._seen.get(pid, 0.0))

    def _loop(self) -> None:
        while not self._stop.wait(self.interval):
            self._sample()

    def __enter__(self) -> CpuMeter:
        import threading

        self._base = self._ours()
        self._seen = dict(self._base)
        self._m0 = _machine_cpu()
        self._t0 = time.perf_counter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self._sample()
        wall = time.perf_counter() - self._t0
        busy, steal = (b - a for a, b in zip(self._m0, _machine_cpu(), strict=True))
        ours = sum(c - self._base.get(pid, 0.0) for pid, c in self._seen.items())
        self.cores_ours = round(ours / wall, 2)
        self.cores_others = round(max(busy - ours, 0.0) / wall, 2)
        self.cores_steal = round(steal / wall, 2)


def in_fresh_process(func: str, **kwargs: object) -> dict:
    """``bench.MODULE:FUNC(**kwargs)`` run in a new interpreter; its JSON result.

    A measurement run in the bench's own process pays for what earlier measurements left in
    it (a large heap that every garbage collection walks, torch and SB3 state): a QL trial
    spanned 2.87 s there against 1.84–1.93 s in a fresh ``linkadapt run`` (issue 12). Each
    configuration therefore runs in a process of its own, as a study does.
    """
    import json
    import subprocess
    import sys

    module, _, name = func.partition(":")
    code = ("import json, sys\n"
            "from bench._common import pin_threads\n"
            "pin_threads()\n"
            f"from {module} import {name} as f\n"
            "print('BENCH-RESULT ' + json.dumps(f(**json.loads(sys.argv[1]))))\n")
    p = subprocess.run([sys.executable, "-c", code, json.dumps(kwargs)], capture_output=True,
                       text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    lines = [x for x in p.stdout.splitlines() if x.startswith("BENCH-RESULT ")]
    if p.returncode != 0 or not lines:
        raise RuntimeError(f"{func} failed ({p.returncode}): {p.stderr.strip()[-500:]}")
    return json.loads(lines[-1][len("BENCH-RESULT "):])
