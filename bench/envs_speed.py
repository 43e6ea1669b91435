"""Speed of the scenario (issue 2): the batched simulator per reference policy and the env step.

Targets: ≥ 2,000,000 slot-steps/s for ``simulate`` with a fixed policy (the 1000 × 500 test in
≤ 0.25 s on one core), and ≤ 30 µs per raw ``InXLinkEnv.step``.
"""

from __future__ import annotations

import time

import numpy as np

POLICIES = ("mr", "ra", "genie", "fbl-la", "olla")


def _best(fn, repeats: int) -> float:
    """Least wall time of ``repeats`` calls (the least-disturbed run on a shared machine)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _env_step_us(env, steps: int, repeats: int) -> float:
    action = np.array([0.3, 0.7], dtype=np.float32)
    slots = env.unwrapped.config.episode_slots

    def run():
        done = 0
        seed = 0
        while done < steps:
            env.reset(seed=seed)
            seed += 1
            for _ in range(min(slots, steps - done)):
                env.step(action)
            done += min(slots, steps - done)

    return _best(run, repeats) / steps * 1e6


def measure_envs(quick: bool = False) -> dict:
    """{"sim_seconds": {policy: s}, "slot_steps_per_s": {policy: n}, "env_step_us": µs,
    "env_step_us_wrapped": µs} for the default scenario (1000 × 500; 200 × 500 when quick)."""
    import gymnasium as gym

    from linkadapt.envs import ENV_ID, InXLinkEnv, ScenarioConfig, make_reference, simulate

    cfg = ScenarioConfig()
    episodes = 200 if quick else 1000
    repeats = 2 if quick else 5
    sim_seconds, rate = {}, {}
    for name in POLICIES:
        s = _best(lambda name=name: simulate(make_reference(name, cfg), cfg, episodes, 0),
                  repeats)
        sim_seconds[name] = round(s, 4)
        rate[name] = round(episodes * cfg.episode_slots / s)
    steps = 2000 if quick else 10000
    raw = _env_step_us(InXLinkEnv(cfg), steps, repeats)
    wrapped = _env_step_us(gym.make(ENV_ID), steps, repeats)
    return {
        "episodes": episodes,
        "steps_per_episode": cfg.episode_slots,
        "sim_seconds": sim_seconds,
        "slot_steps_per_s": rate,
        "env_step_us": round(raw, 2),
        "env_step_us_wrapped": round(wrapped, 2),
    }


def format_envs(res: dict) -> str:
    lines = [f"simulate, {res['episodes']} × {res['steps_per_episode']} slots (best of runs)",
             f"  {'policy':8s} {'seconds':>9s} {'slot-steps/s':>14s}"]
    for name, s in res["sim_seconds"].items():
        lines.append(f"  {name:8s} {s:9.3f} {res['slot_steps_per_s'][name]:14,d}")
    lines.append(f"InXLinkEnv.step        {res['env_step_us']:7.2f} µs (raw)")
    lines.append(f"gym.make(...).step     {res['env_step_us_wrapped']:7.2f} µs (with wrappers)")
    return "\n".join(lines)
