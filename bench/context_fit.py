"""``python -m bench.context_fit [--quick]``: seconds to fit causal-ctx on one core.

For each block-fading scenario it fits causal-ctx's default setting (``past``) and ``h10f``
on ``FIT_EPISODES`` training episodes (``--quick``: a tenth), uncached, with the load average
before and after. The target is ≤ 60 s per scenario at the largest fit size. Printed only,
never asserted.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_var] = "1"  # one thread: the target is per core

import argparse  # noqa: E402
import time  # noqa: E402

from linkadapt.envs import formulation, scenario_config  # noqa: E402
from linkadapt.envs._context import CTX_SETTINGS, FIT_EPISODES, clear_fit_cache, fit_context  # noqa: E402

SCENARIOS = ("block", "block-5", "half-busy", "strong-inr")
TARGET_S = 60.0


def measure(quick: bool = False) -> list[dict]:
    episodes = FIT_EPISODES // 10 if quick else FIT_EPISODES
    rows = []
    for name in SCENARIOS:
        cfg = scenario_config(name, formulation("aligned"))
        for setting, ctx in CTX_SETTINGS.items():
            clear_fit_cache()
            load = os.getloadavg()[0]
            t0 = time.perf_counter()
            fit_context(cfg, ctx, episodes)
            rows.append({"scenario": name, "setting": setting, "episodes": episodes,
                         "seconds": time.perf_counter() - t0,
                         "load": f"{load:.1f}/{os.getloadavg()[0]:.1f}"})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a tenth of the fit size")
    a = ap.parse_args()
    print(f"{'scenario':<12} {'setting':<8} {'episodes':>8} {'seconds':>8}  target  load")
    for r in measure(a.quick):
        met = "met" if r["seconds"] <= TARGET_S else "MISSED"
        print(f"{r['scenario']:<12} {r['setting']:<8} {r['episodes']:>8} {r['seconds']:>8.1f}"
              f"  ≤ {TARGET_S:.0f} s {met}  {r['load']}")


if __name__ == "__main__":
    main()
