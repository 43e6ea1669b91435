"""Fewer gradient steps per front (issue 12): ``--agent conditioned`` against per-trial training.

Three parts, each in a fresh interpreter:

- **ms per step** of every learner with its aligned settings (``--space aligned``: 64×64 nets,
  discount 0.5) on the ω-conditioned env, timed after learning has started (SB3's cheap
  ``learning_starts`` steps excluded), one torch thread; QL's per step on the plain env.
- **One front both ways**: the same SAC study of the aligned formulation (same N, ω1 sequence,
  test seeds) with ``--agent per-trial`` and ``--agent conditioned``, ``--jobs 2``: training
  steps per front and wall time per front, end to end.
- **Projection** of the full aligned study (five SB3 learners with ``--agent conditioned``,
  QL per-trial, 100 trials each, 1000 × 500 test slots a trial) on 2 cores, from the measured
  ms per step and the measured seconds per conditioned trial, against the same study trained
  per-trial. Target: ≤ 3 h.
"""

from __future__ import annotations

import statistics
import tempfile
import time

from ._common import CORES, Timer, in_fresh_process, load

#: The aligned preset: 100 episodes × 500 slots a trial; the shared agent trains 4× that.
ALIGNED_TRIAL_STEPS, SHARED_FACTOR, TRIALS = 50_000, 4, 100
LEARNERS = ("sac", "td3", "ddpg", "a2c", "ppo")
TARGET_HOURS = 3.0


def step_ms(algo: str, quick: bool, backend: str = "sb3") -> dict:
    """ms per training step of ``algo`` with its aligned settings, after learning starts
    (``backend``: sb3, or sbx for SBX's JAX learners; its JIT compile falls in the warm-up)."""
    from linkadapt.envs import InXLinkEnv, OmegaConditioned, formulation

    cfg = formulation("aligned")
    if algo == "ql":
        from linkadapt.study.agents import ALGORITHMS, QLearner
        from linkadapt.study.agents._ql import ql_kwargs

        steps = 5_000 if quick else 25_000
        agent = QLearner(**ql_kwargs(cfg, ALGORITHMS["ql"].aligned, 0))
        with Timer() as t:
            agent.learn(InXLinkEnv(cfg), steps)
        return {"ms_per_step": round(1e3 * t.seconds / steps, 4), "load": t.load}
    from stable_baselines3.common.monitor import Monitor

    from linkadapt.study.agents import ALGORITHMS, build_model

    env = Monitor(OmegaConditioned(InXLinkEnv(cfg), 1e-3, 1 - 1e-3))
    env.reset(seed=0)
    hp = {**ALGORITHMS[algo].aligned, **({"backend": backend} if backend != "sb3" else {})}
    model = build_model(algo, env, hp, 0, SHARED_FACTOR * ALIGNED_TRIAL_STEPS)
    start = int(getattr(model, "learning_starts", 0)) + 100
    chunk = 2048 if algo == "ppo" else (300 if quick else 1000)
    model.learn(total_timesteps=start, progress_bar=False)
    runs, loads = [], []
    for _ in range(2 if quick else 3):
        with Timer() as t:
            model.learn(total_timesteps=chunk, reset_num_timesteps=False, progress_bar=False)
        runs.append(1e3 * t.seconds / chunk)
        loads.append(t.load)
    return {"ms_per_step": round(statistics.median(runs), 4), "runs_ms": runs,
            "load": max(loads)}


def run_front(root: str, agent: str, trials: int, train_episodes: int,
              test_episodes: int) -> dict:
    """One SAC study of the aligned formulation, ``--jobs 2``: its steps and wall time."""
    from optuna.trial import TrialState

    from linkadapt.envs import formulation
    from linkadapt.study import StudyConfig, open_study, run_study
    from linkadapt.study.storage import trial_attrs

    cfg = StudyConfig(algo="sac", study=f"front-{agent}", storage=f"sqlite:///{root}/s.db",
                      trials=trials, preset="aligned", space="aligned",
                      train_episodes=train_episodes, test_episodes=test_episodes, jobs=2,
                      agent=agent, results=f"{root}/results", progress=False,
                      scenario=formulation("aligned"))
    with Timer() as t:
        run_study(cfg)
    done = [x for x in open_study(cfg).get_trials(deepcopy=False)
            if x.state == TrialState.COMPLETE]
    steps = sum(int(trial_attrs(x)["train_steps"]) for x in done)
    shared = int(trial_attrs(done[0]).get("shared_agent_steps", 0)) if done else 0
    walls = sorted(float(trial_attrs(x)["wall_seconds"]) for x in done)
    return {"agent": agent, "complete": len(done), "steps_per_front": steps + shared,
            "shared_agent_steps": shared, "wall_seconds": round(t.seconds, 2),
            "median_trial_seconds": round(walls[len(walls) // 2], 3), "load": t.load}


def _projection(ms: dict[str, float], trial_s: float, eval_s: float) -> dict:
    """Hours on 2 cores: every study's core-seconds, packed onto the cores."""
    parts, per_trial = {}, {}
    for algo in LEARNERS:
        build = SHARED_FACTOR * ALIGNED_TRIAL_STEPS * ms[algo] / 1e3
        parts[algo] = round((build + TRIALS * eval_s) / 3600, 3)
        per_trial[algo] = round(TRIALS * (ALIGNED_TRIAL_STEPS * ms[algo] / 1e3 + trial_s)
                                / 3600, 3)
    parts["ql"] = per_trial["ql"] = round(
        TRIALS * (ALIGNED_TRIAL_STEPS * ms["ql"] / 1e3 + trial_s) / 3600, 3)
    return {"core_hours": parts, "hours_2_cores": round(sum(parts.values()) / CORES, 2),
            "per_trial_core_hours": per_trial,
            "per_trial_hours_2_cores": round(sum(per_trial.values()) / CORES, 2)}


def measure_conditioned(quick: bool = False) -> dict:
    t0, load0 = time.perf_counter(), load()
    ms_runs = {a: in_fresh_process("bench.conditioned:step_ms", algo=a, quick=quick)
               for a in (*LEARNERS, "ql")}
    ms = {a: r["ms_per_step"] for a, r in ms_runs.items()}
    trials, train_episodes, test_episodes = (4, 1, 200) if quick else (10, 2, 1000)
    with tempfile.TemporaryDirectory(prefix="bench-conditioned-") as root:
        fronts = {agent: in_fresh_process(
            "bench.conditioned:run_front", root=root, agent=agent, trials=trials,
            train_episodes=train_episodes, test_episodes=test_episodes)
            for agent in ("per-trial", "conditioned")}
    # A conditioned trial is its test phase plus bookkeeping; scaled to 1000 test episodes.
    eval_s = fronts["conditioned"]["median_trial_seconds"] * 1000 / test_episodes
    per, cond = fronts["per-trial"], fronts["conditioned"]
    return {
        "ms_per_step": ms, "ms_runs": ms_runs, "fronts": fronts,
        "trials": trials, "train_episodes": train_episodes, "test_episodes": test_episodes,
        "steps_ratio": round(cond["steps_per_front"] / per["steps_per_front"], 3),
        "wall_ratio": round(cond["wall_seconds"] / per["wall_seconds"], 3),
        "eval_seconds_per_trial": round(eval_s, 3),
        "projection": _projection(ms, eval_s, eval_s),
        "target_hours": TARGET_HOURS, "load": max(load0, load()),
        "seconds": round(time.perf_counter() - t0, 1),
    }


def format_conditioned(r: dict) -> str:
    ms = r["ms_per_step"]
    lines = ["ms per training step, aligned settings, ω-conditioned env, after learning starts: "
             + ", ".join(f"{a} {v:.3f}" for a, v in ms.items()) + " (other processes used "
             + ", ".join(str(x["cores_others"]) for x in r["ms_runs"].values()) + " cores"
             + ("" if all(x["idle"] for x in r["ms_runs"].values()) else
                "; BUSY: not idle figures") + ")",
             f"one SAC front of {r['trials']} trials ({r['train_episodes']} training episodes "
             f"each, {r['test_episodes']} test episodes), --jobs 2:"]
    for f in r["fronts"].values():
        lines.append(f"  {f['agent']:11s}: {f['steps_per_front']:>8,d} training steps, "
                     f"{f['wall_seconds']:7.1f} s wall, {f['median_trial_seconds']:.2f} s "
                     f"per trial (median), load {f['load']}, cores: study "
                     f"{f['cores_study']}, others {f['cores_others']}")
    p = r["projection"]
    lines += [f"  conditioned / per-trial: {r['steps_ratio']:.2f}× the steps, "
              f"{r['wall_ratio']:.2f}× the wall time (at 100 trials: shared agent = "
              f"{SHARED_FACTOR}/{TRIALS} of the per-trial steps)",
              f"full aligned study (5 SB3 learners conditioned + QL per-trial, {TRIALS} trials "
              f"each), 2 cores: {p['hours_2_cores']:.2f} h projected (target ≤ "
              f"{r['target_hours']:.0f} h); per-trial training: {p['per_trial_hours_2_cores']:.1f}"
              f" h; a conditioned trial {r['eval_seconds_per_trial']:.2f} s",
              "  core-hours: " + ", ".join(f"{a} {v:.2f}" for a, v in p["core_hours"].items())]
    return "\n".join(lines)
