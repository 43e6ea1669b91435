"""``python -m bench.memory_value [--episodes E] [--seed S]``: what pilot memory is worth to a
classical rule under Gauss–Markov fading (docs/model.md §3.2).

For ar1-100 and ar1-500 under the aligned formulation, on E test episodes of seed S: ``causal``
and ``causal-h`` with jump thresholds J (a change only where the pilot jumped by more than J dB
one period ago) at their bisected feasibility edges; then, on 400 training episodes, the 1st
percentile of the next slot's change g_t − g_{t−1} [dB] per quartile of g_{t−1} and tercile of
the trend g_{t−1} − g_{t−2}. Prints Markdown; nothing is written. About 1 min at E = 1000.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

SCENARIOS = ("ar1-100", "ar1-500")
JUMPS_DB = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0)


def edges(name: str, episodes: int, seed: int) -> dict[str, float]:
    """'causal' and 'J=…' -> energy fraction at the edge (nan where infeasible everywhere)."""
    from linkadapt.envs import episode_seeds, feasibility_edge, formulation, scenario_config

    cfg = scenario_config(name, formulation("aligned"))
    seeds = episode_seeds(seed, episodes)
    runs = {"causal": ("causal", {})} | {f"J={j:g}": ("causal-h", {"jump_db": j})
                                          for j in JUMPS_DB}
    out = {}
    for label, (ref, params) in runs.items():
        e = feasibility_edge(ref, cfg, seeds, params=params)
        out[label] = e.result.summary["energy_fraction"] if e.result else float("nan")
    return out


def trend_percentiles(name: str, episodes: int = 400) -> list[list[float]]:
    """Per quartile of g_{t−1}: [all, falling, flat, rising] 1st percentiles of g_t − g_{t−1}."""
    import numpy as np

    from linkadapt.envs import TRAIN_STREAM, draw_gains, episode_seeds, formulation, scenario_config
    from linkadapt.envs._causal import observed_db

    cfg = scenario_config(name, formulation("aligned"))
    x = observed_db(cfg, draw_gains(cfg, episode_seeds(0, episodes, TRAIN_STREAM)))
    a, b, c = x[:, :-2].ravel(), x[:, 1:-1].ravel(), x[:, 2:].ravel()
    trend, step = b - a, c - b
    quart = np.searchsorted(np.quantile(b, [0.25, 0.5, 0.75]), b)
    rows = []
    for q in range(4):
        m = quart == q
        terc = np.searchsorted(np.quantile(trend[m], [1 / 3, 2 / 3]), trend[m])
        rows.append([float(np.quantile(step[m], 0.01))]
                    + [float(np.quantile(step[m][terc == k], 0.01)) for k in range(3)])
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"aligned formulation, {args.episodes} test episodes of seed {args.seed}; energy at "
          "the feasibility edge")
    print("| scenario | causal | " + " | ".join(f"causal-h J = {j:g} dB" for j in JUMPS_DB) + " |")
    print("|---|---|" + "---|" * len(JUMPS_DB))
    for name in SCENARIOS:
        e = edges(name, args.episodes, args.seed)
        print(f"| {name} | " + " | ".join(f"{v:.4f}" for v in e.values()) + " |")
    print("\n1st percentile of g_t − g_{t−1} [dB], 400 training episodes: per quartile of "
          "g_{t−1}, all slots and by tercile of the trend g_{t−1} − g_{t−2}")
    print("| scenario | quartile | all | falling | flat | rising |\n|---|---|---|---|---|---|")
    for name in SCENARIOS:
        for q, row in enumerate(trend_percentiles(name)):
            print(f"| {name} | {q + 1} | " + " | ".join(f"{v:.2f}" for v in row) + " |")


if __name__ == "__main__":
    main()
