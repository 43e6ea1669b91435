"""torch (SB3) against JAX (SBX) per training step, side by side, and the scenario plan's hours.

- **ms per step** of SAC, TD3 and DDPG with their aligned settings on the ω-conditioned env,
  after learning starts (JIT compile excluded), one thread each (torch threads, and XLA's
  ``intra_op_parallelism_threads=1``). Each run is a fresh interpreter; the two backends are
  interleaved (sb3, sbx, sbx, sb3, ...) so drifting load hits both alike; the figure is the
  ratio of the medians, with the load and the other processes' cores of every run.
- **A conditioned trial's test phase** (1000 × 500 slots through the batched simulator) with a
  model of each backend: SB3's direct actor forward against SBX's ``predict``.
- **Projection** of ``linkadapt evidence --plan scenarios`` (every study: 200,000-slot agents,
  20 trials each; QL 20 per-trial trials of 50,000 slots) on 2 cores, with every off-policy
  learner on SB3 and then on SBX (the other learners stay on SB3). Target: ≤ 3 h.
"""

from __future__ import annotations

import statistics
import time

from ._common import CORES, Timer, in_fresh_process, load

ALGOS = ("sac", "td3", "ddpg")
TARGET_HOURS = 3.0


def test_phase_seconds(backend: str) -> dict:
    """Seconds of one 1000 × 500 test phase of an untrained aligned SAC of ``backend``."""
    from stable_baselines3.common.monitor import Monitor

    from linkadapt.envs import InXLinkEnv, OmegaConditioned, formulation, simulate
    from linkadapt.study.agents import ALGORITHMS, SB3Policy, build_model

    cfg = formulation("aligned")
    env = Monitor(OmegaConditioned(InXLinkEnv(cfg), 1e-3, 1 - 1e-3))
    hp = {**ALGORITHMS["sac"].aligned, **({"backend": backend} if backend != "sb3" else {})}
    model = build_model("sac", env, hp, 0, 1000)
    from linkadapt.envs import ConditionedPolicy

    policy = ConditionedPolicy(SB3Policy(model), 0.35, 1e-3, 1 - 1e-3)
    simulate(policy, cfg, 50, 0)  # warm-up (SBX compiles for the batch shape here)
    with Timer() as t:
        simulate(policy, cfg, 1000, 0)
    return {"seconds": round(t.seconds, 3), "load": t.load}


def _plan_hours(ms: dict[str, float], trial_s: float) -> dict:
    """Core-hours of every study of the scenario plan, and hours on 2 cores."""
    from linkadapt.study.evidence._plan import studies_of

    per_algo: dict[str, float] = {}
    for p in studies_of("scenarios", "sqlite://", "results"):
        c = p.config
        if c.agent == "conditioned":
            steps = c.shared_train_episodes * c.scenario.episode_slots
        else:
            steps = c.target * c.resolved_preset().train_episodes * c.scenario.episode_slots
        core_s = steps * ms[c.algo] / 1e3 + c.target * trial_s
        per_algo[c.algo] = per_algo.get(c.algo, 0.0) + core_s / 3600
    return {"core_hours": {a: round(v, 2) for a, v in per_algo.items()},
            "hours_2_cores": round(sum(per_algo.values()) / CORES, 2)}


def measure_backends(quick: bool = False) -> dict:
    t0, load0 = time.perf_counter(), load()
    pairs = 1 if quick else 2
    runs: dict[str, dict[str, list[dict]]] = {a: {"sb3": [], "sbx": []} for a in ALGOS}
    for a in ALGOS:
        for r in range(pairs):
            order = ("sb3", "sbx", "sbx", "sb3") if r % 2 == 0 else ("sbx", "sb3", "sb3", "sbx")
            for b in order:
                runs[a][b].append(in_fresh_process("bench.conditioned:step_ms", algo=a,
                                                   quick=quick, backend=b))
    med = {a: {b: statistics.median(x["ms_per_step"] for x in v) for b, v in r.items()}
           for a, r in runs.items()}
    others = ("ppo", "a2c", "ql")
    rest = {a: in_fresh_process("bench.conditioned:step_ms", algo=a, quick=quick)
            for a in others}
    phase = {b: in_fresh_process("bench.backends:test_phase_seconds", backend=b)
             for b in ("sb3", "sbx")}
    base = {**{a: med[a]["sb3"] for a in ALGOS}, **{a: rest[a]["ms_per_step"] for a in others}}
    jax_ms = {**base, **{a: med[a]["sbx"] for a in ALGOS}}
    # a conditioned trial: its test phase (SB3's fast path; SBX's predict) plus bookkeeping
    before = _plan_hours(base, phase["sb3"]["seconds"])
    after = _plan_hours(jax_ms, phase["sbx"]["seconds"])
    every = [x for r in runs.values() for v in r.values() for x in v]
    return {
        "ms_per_step": med, "ratio": {a: round(med[a]["sb3"] / med[a]["sbx"], 2) for a in ALGOS},
        "runs": runs, "others_ms_per_step": {a: rest[a]["ms_per_step"] for a in others},
        "test_phase": phase, "plan_sb3": before, "plan_sbx": after,
        "idle": all(x["idle"] for x in every),
        "cores_others_max": max(x["cores_others"] for x in every),
        "target_hours": TARGET_HOURS, "load": max(load0, load()),
        "seconds": round(time.perf_counter() - t0, 1),
    }


def format_backends(r: dict) -> str:
    lines = ["ms per training step, aligned settings, ω-conditioned env, after learning "
             "starts, one thread (median of interleaved fresh-process runs; other processes "
             f"used ≤ {r['cores_others_max']} cores{'' if r['idle'] else ': BUSY, not idle'}):"]
    for a, m in r["ms_per_step"].items():
        sb3 = [x["ms_per_step"] for x in r["runs"][a]["sb3"]]
        sbx = [x["ms_per_step"] for x in r["runs"][a]["sbx"]]
        lines.append(f"  {a:4s}: SB3 {m['sb3']:.2f} ms {sb3}, SBX {m['sbx']:.2f} ms {sbx}: "
                     f"{r['ratio'][a]:.2f}× faster")
    ph = r["test_phase"]
    lines.append(f"test phase of a conditioned trial, 1000 × 500: SB3 {ph['sb3']['seconds']:.2f} "
                 f"s, SBX {ph['sbx']['seconds']:.2f} s")
    for key, label in (("plan_sb3", "all SB3"), ("plan_sbx", "SAC/TD3/DDPG on SBX")):
        p = r[key]
        lines.append(f"scenario plan ({label}): {p['hours_2_cores']:.1f} h on 2 cores "
                     f"(target ≤ {r['target_hours']:.0f} h); core-hours "
                     + ", ".join(f"{a} {v:.2f}" for a, v in p["core_hours"].items()))
    return "\n".join(lines)
