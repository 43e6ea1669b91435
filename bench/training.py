"""Training cost of the SB3 learners (issue 6) and the paper's Table III analogue.

Seconds per training step of each algorithm with its paper hyperparameters
(``agents.build_model`` + ``ALGORITHMS[algo].paper``, built for a 25,000-step budget as in a
paper trial) on ``InXLinkEnv``, against the same algorithm on :class:`NullEnv` — the same spaces
and episode length, no physics (a table of random observations and rewards). Both are wrapped
in ``Monitor`` as in a trial, so the ratio is what the scenario's physics adds to SB3's own
cost. Chunks of steps alternate between the two
models (steady state: after a warm-up past ``learning_starts``; PPO chunks are whole
2048-step rollouts with their 10 epochs), and the median chunk of each is taken. The overhead
ratio is of CPU time per step (``time.process_time``; one torch thread), which other
engineers' load on the two cores does not inflate as it does wall time; the wall-time ratio is
reported beside it, and ms per step (Table III, the paper projection) is wall time.

Targets: ratio ≤ 1.10 for SAC, TD3, DDPG; ≤ 1.5 for A2C and PPO.
"""

from __future__ import annotations

import statistics
import time

import gymnasium as gym
import numpy as np

from ._common import (
    CORES,
    IDLE_OTHERS,
    PAPER_MS_PER_STEP,
    PAPER_TEST_EPISODES,
    PAPER_TRAIN_STEPS,
    PAPER_TRIALS,
    SB3_ALGOS,
    QuietMeter,
    Timer,
    pin_threads,
)

TARGETS = {"sac": 1.10, "td3": 1.10, "ddpg": 1.10, "a2c": 1.5, "ppo": 1.5}
#: Steps per timed chunk (full, quick).
CHUNK = {"sac": (600, 100), "ddpg": (600, 100), "td3": (600, 100), "a2c": (2000, 500),
         "ppo": (2048, 2048)}
WARMUP = {"sac": 150, "ddpg": 150, "td3": 150, "a2c": 100, "ppo": 0}


class NullEnv(gym.Env):
    """The spaces and episode length of ``InXLinkEnv``, no physics.

    Observations and rewards are read in turn from a fixed table of random values (not zeros:
    a constant input drives the nets' values and gradients towards zero, where subnormal floats
    would make the null env's arithmetic slower and flatter the ratio).
    """

    metadata = {"render_modes": []}
    TABLE = 4096

    def __init__(self, like: gym.Env) -> None:
        self.observation_space = like.observation_space
        self.action_space = like.action_space
        rng = np.random.default_rng(12345)
        shape = (self.TABLE, *self.observation_space.shape)
        self._obs = rng.uniform(-1.0, 1.0, shape).astype(np.float32)
        self._rew = rng.uniform(-1.0, 1.0, self.TABLE).tolist()
        self._slots = int(like.unwrapped.config.episode_slots)
        self._t = 0
        self._i = 0

    def reset(self, *, seed=None, options=None):  # noqa: ANN001, D102
        super().reset(seed=seed)
        self._t = 0
        return self._obs[self._i].copy(), {}

    def step(self, action):  # noqa: ANN001, D102
        self._t += 1
        self._i = (self._i + 1) % self.TABLE
        return self._obs[self._i].copy(), self._rew[self._i], False, self._t >= self._slots, {}


def _model(algo: str, env: gym.Env):
    from stable_baselines3.common.monitor import Monitor

    from linkadapt.study.agents import ALGORITHMS, build_model

    menv = Monitor(env)
    menv.reset(seed=0)
    return build_model(algo, menv, ALGORITHMS[algo].paper, 0, PAPER_TRAIN_STEPS)


def _chunk_seconds(model, steps: int) -> tuple[float, float, float]:
    """(wall seconds, CPU seconds of this process, load) of ``steps`` more training steps."""
    c0 = time.process_time()
    with Timer() as t:
        model.learn(total_timesteps=steps, reset_num_timesteps=False, progress_bar=False)
    return t.seconds, time.process_time() - c0, t.load


def _test_seconds(model, quick: bool) -> float:
    """The batched 1000 × 500 test of this model (200 episodes scaled by 5 when quick)."""
    from linkadapt.envs import ScenarioConfig, simulate
    from linkadapt.study.agents import SB3Policy

    episodes = 200 if quick else PAPER_TEST_EPISODES
    with Timer() as t:
        simulate(SB3Policy(model), ScenarioConfig(), episodes, 0)
    return t.seconds * PAPER_TEST_EPISODES / episodes


def measure_algo(algo: str, quick: bool) -> dict:
    from linkadapt.envs import InXLinkEnv, ScenarioConfig

    cfg = ScenarioConfig()
    models = {"env": _model(algo, InXLinkEnv(cfg)), "null": _model(algo, NullEnv(InXLinkEnv(cfg)))}
    if WARMUP[algo]:
        for m in models.values():
            m.learn(total_timesteps=WARMUP[algo], progress_bar=False)
    steps = CHUNK[algo][1 if quick else 0]
    repeats = 2 if quick else 3
    runs: dict[str, list[float]] = {"env": [], "null": []}
    cpu: dict[str, list[float]] = {"env": [], "null": []}
    loads = []
    meter = QuietMeter()  # counters only: a sampling thread would slow the training measured
    meter.__enter__()
    for r in range(repeats):
        order = ("env", "null") if r % 2 == 0 else ("null", "env")  # alternate: drift cancels
        for kind in order:
            s, c, ld = _chunk_seconds(models[kind], steps)
            runs[kind].append(s / steps)
            cpu[kind].append(c / steps)
            loads.append(ld)
    meter.__exit__(None, None, None)
    med = statistics.median
    env_s, null_s = med(runs["env"]), med(runs["null"])
    env_c, null_c = med(cpu["env"]), med(cpu["null"])
    return {
        "chunk_steps": steps,
        "repeats": repeats,
        "ms_per_step": round(1e3 * env_s, 4),
        "ms_per_step_null": round(1e3 * null_s, 4),
        "cpu_ms_per_step": round(1e3 * env_c, 4),
        "cpu_ms_per_step_null": round(1e3 * null_c, 4),
        "runs_ms": {k: [round(1e3 * v, 4) for v in vs] for k, vs in runs.items()},
        "cpu_runs_ms": {k: [round(1e3 * v, 4) for v in vs] for k, vs in cpu.items()},
        "overhead": round(env_c / null_c, 4),
        "overhead_wall": round(env_s / null_s, 4),
        "load": max(loads),
        # Wall time per step counts only if nothing else ran meanwhile (the load average
        # lags and counts this process itself; the other processes' CPU time does not).
        "cores_others": meter.cores_others,
        "idle": meter.cores_others <= IDLE_OTHERS,
        "test_seconds": round(_test_seconds(models["env"], quick), 3),
    }


def measure_training(quick: bool = False) -> dict:
    threads = pin_threads()
    per = {algo: measure_algo(algo, quick) for algo in SB3_ALGOS}
    proj = {}
    for algo, r in per.items():
        trial_s = PAPER_TRAIN_STEPS * r["ms_per_step"] / 1e3 + r["test_seconds"]
        proj[algo] = round(PAPER_TRIALS * trial_s / CORES / 3600, 3)
    return {
        "torch_threads": threads,
        "algos": per,
        "ms_per_step": {a: r["ms_per_step"] for a, r in per.items()},
        "overhead": {a: r["overhead"] for a, r in per.items()},
        "load": {a: r["load"] for a, r in per.items()},
        "paper_ms_per_step": PAPER_MS_PER_STEP,
        "paper_projection_hours": proj,
        "paper_projection_hours_total": round(sum(proj.values()), 2),
        "targets": TARGETS,
    }


def format_training(r: dict) -> str:
    lines = [
        "ms per training step, paper hyperparameters, InXLinkEnv vs NullEnv (no physics): "
        "wall (median chunk), and the ratio of CPU time (the headline: robust to other load) "
        "and of wall time",
        f"  {'algo':5s} {'env ms':>8s} {'null ms':>8s} {'ratio':>6s} {'wall':>6s} {'target':>7s} "
        f"{'paper ms':>9s} {'test s':>7s} {'paper h/2 cores':>16s} {'load':>5s}",
    ]
    for a, x in r["algos"].items():
        lines.append(
            f"  {a:5s} {x['ms_per_step']:8.3f} {x['ms_per_step_null']:8.3f} {x['overhead']:6.3f} "
            f"{x['overhead_wall']:6.3f} {'≤ ' + format(r['targets'][a], '.2f'):>7s} "
            f"{r['paper_ms_per_step'][a]:9.3f} {x['test_seconds']:7.2f} "
            f"{r['paper_projection_hours'][a]:16.2f} {x['load']:5.2f}"
            + ("" if x.get("idle", True) else
               f"  BUSY: others used {x['cores_others']} cores; wall ms not an idle figure")
        )
    lines.append(
        f"  paper preset (100 trials × 25,000 steps + 1000 × 500 test each), all five on "
        f"{CORES} cores: {r['paper_projection_hours_total']:.1f} h"
    )
    return "\n".join(lines)
