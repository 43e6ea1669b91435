"""``python -m bench.history [--quick]``: cost per slot with the observation history on and off.

For each base scenario (the paper's, the aligned formulation) it times ``obs_history`` = 0, 4,
and 4 with every history column, on one thread: ``InXLinkEnv.step`` [µs per step] and
``simulate`` with fbl-la [ns per episode-slot, E episodes side by side]. The variants are timed
in turn inside each repeat, so a change of load hits all of them alike; the least of the
repeats (the least-disturbed run on a shared machine) and the median are printed, with the
ratio to k = 0 and ``os.getloadavg()`` before and after. Printed only, never asserted.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_var] = "1"  # one thread: the cost per core is what is compared

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

from linkadapt.envs import InXLinkEnv, ScenarioConfig, formulation, make_reference, simulate  # noqa: E402

VARIANTS: dict[str, dict] = {
    "k=0": {},
    "k=4": {"obs_history": 4},
    "k=4 all": {"obs_history": 4, "obs_prev_action": True, "obs_history_actions": True,
                "obs_run_length": True, "obs_history_outages": True},
}


def _seconds(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _env_run(cfg: ScenarioConfig, steps: int) -> Callable[[], None]:
    env = InXLinkEnv(cfg)
    action = np.full(cfg.action_dim, 0.3, dtype=np.float32)

    def run() -> None:
        done, seed = 0, 0
        while done < steps:
            env.reset(seed=seed)
            n = min(cfg.episode_slots, steps - done)
            for _ in range(n):
                env.step(action)
            done, seed = done + n, seed + 1

    return run


def _sim_run(cfg: ScenarioConfig, episodes: int) -> Callable[[], object]:
    return lambda: simulate(make_reference("fbl-la", cfg, margin_db=3.0), cfg, episodes, 0)


def measure(quick: bool) -> list[dict]:
    """One row per (base, variant, kind): least and median seconds per unit, over repeats."""
    steps, episodes, repeats = (2000, 200, 3) if quick else (10000, 1000, 5)
    bases = {"paper": ScenarioConfig(), "aligned": formulation("aligned")}
    jobs = {}
    for bname, base in bases.items():
        for vname, over in VARIANTS.items():
            cfg = base.replace(**over)
            jobs[(bname, vname, "env µs/step")] = (_env_run(cfg, steps), 1e6 / steps)
            per = 1e9 / (episodes * cfg.episode_slots)
            jobs[(bname, vname, "sim ns/slot")] = (_sim_run(cfg, episodes), per)
    runs: dict[tuple, list[float]] = {key: [] for key in jobs}
    for _ in range(repeats):  # interleaved: every variant inside every repeat
        for key, (fn, scale) in jobs.items():
            runs[key].append(_seconds(fn) * scale)
    return [{"base": b, "variant": v, "kind": kind, "least": min(r),
             "median": statistics.median(r)} for (b, v, kind), r in runs.items()]


def format_rows(rows: list[dict]) -> str:
    ref = {(r["base"], r["kind"]): r for r in rows if r["variant"] == "k=0"}
    lines = [f"{'base':8s} {'kind':12s} {'variant':8s} {'least':>9s} {'median':>9s} "
             f"{'ratio':>6s} {'ratio(med)':>10s}"]
    for r in sorted(rows, key=lambda r: (r["base"], r["kind"])):
        z = ref[(r["base"], r["kind"])]
        lines.append(f"{r['base']:8s} {r['kind']:12s} {r['variant']:8s} {r['least']:9.2f} "
                     f"{r['median']:9.2f} {r['least'] / z['least']:6.3f} "
                     f"{r['median'] / z['median']:10.3f}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps, episodes and repeats")
    quick = ap.parse_args().quick
    print(f"loadavg before {os.getloadavg()}  OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}")
    t0 = time.perf_counter()
    rows = measure(quick)
    print(format_rows(rows))
    print(f"loadavg after  {os.getloadavg()}  ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
