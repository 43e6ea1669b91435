"""``python -m bench.scenario_bars [--episodes E] [--seed S]``: the bars of every scenario.

For each scenario of ``envs.SCENARIOS`` under the aligned formulation, on E test episodes of
the test stream of seed S: fbl-la, causal and causal-h at their feasibility edges (bisected on
those very seeds) and the genie, each as (edge parameter, energy fraction, feasible-episode
fraction); docs/model.md §3.2's table is its run at E = 1000.
Prints a Markdown table; nothing is written. About 10 s per scenario at E = 200 on one core.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def bars(name: str, episodes: int, seed: int) -> dict[str, tuple[float | None, float, float]]:
    """reference -> (edge value or None, energy fraction, feasible-episode fraction)."""
    from linkadapt.envs import (
        episode_seeds,
        feasibility_edge,
        formulation,
        make_reference,
        scenario_config,
        simulate,
    )

    cfg = scenario_config(name, formulation("aligned"))
    seeds = episode_seeds(seed, episodes)
    out: dict[str, tuple[float | None, float, float]] = {}
    for ref in ("fbl-la", "causal", "causal-h"):
        edge = feasibility_edge(ref, cfg, seeds)
        s = edge.result.summary if edge.result is not None else {}
        out[ref] = (edge.value, s.get("energy_fraction", float("nan")),
                    s.get("feasible_episode_fraction", float("nan")))
    g = simulate(make_reference("genie", cfg), cfg, seeds=seeds).summary
    out["genie"] = (None, g["energy_fraction"], g["feasible_episode_fraction"])
    return out


def main() -> None:
    from linkadapt.envs import SCENARIOS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"aligned formulation, {args.episodes} test episodes of seed {args.seed}")
    print("| scenario | fbl-la margin [dB] | energy | feasible | causal price [dB] | energy "
          "| feasible | × fbl-la | causal-h price [dB] | energy | feasible | × causal "
          "| genie energy | feasible | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name in SCENARIOS:
        t = time.perf_counter()
        b = bars(name, args.episodes, args.seed)
        (mv, me, mf), (pv, pe, pf), (hv, he, hf), (_, ge, gf) = (
            b["fbl-la"], b["causal"], b["causal-h"], b["genie"])
        print(f"| {name} | {mv} | {me:.4f} | {mf:.3f} | {pv} | {pe:.4f} | {pf:.3f} "
              f"| {pe / me:.2f} | {hv} | {he:.4f} | {hf:.3f} | {he / pe:.2f} "
              f"| {ge:.4f} | {gf:.3f} | {time.perf_counter() - t:.0f} |", flush=True)


if __name__ == "__main__":
    main()
