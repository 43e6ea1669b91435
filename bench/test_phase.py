"""Test phase of a learner (issue 6): a trained SAC policy over 1000 × 500 slots.

The batched simulator (``linkadapt.envs.simulate`` with ``agents.SB3Policy``) against SB3's
``evaluate_policy`` on one ``InXLinkEnv`` (a sample of episodes, scaled to 1000). Also timed:
the same batched run through ``model.predict`` (the path ``SB3Policy`` took before its direct
actor forward), and a check that the fast path gives ``model.predict``'s actions.

Targets: batched ≥ 50× faster than ``evaluate_policy``; ≤ 5 s for SAC.
"""

from __future__ import annotations

import numpy as np

from ._common import PAPER_TEST_EPISODES, PAPER_TRAIN_STEPS, Timer, median_of, pin_threads

TARGET_SPEEDUP, TARGET_SECONDS = 50.0, 5.0


def trained_sac(train_steps: int):
    """A SAC model with the paper's settings (nets 256×256, buffer 1e6) after a short training."""
    from stable_baselines3.common.monitor import Monitor

    from linkadapt.envs import InXLinkEnv, ScenarioConfig
    from linkadapt.study.agents import ALGORITHMS, build_model

    env = Monitor(InXLinkEnv(ScenarioConfig()))
    env.reset(seed=0)
    model = build_model("sac", env, ALGORITHMS["sac"].paper, 0, PAPER_TRAIN_STEPS)
    model.learn(total_timesteps=train_steps, progress_bar=False)
    return model


def equivalence(model, cfg) -> dict:
    """Largest |fast − predict| over the observations of a recorded run (and per-slot batches)."""
    from linkadapt.envs import simulate
    from linkadapt.study.agents import SB3Policy

    fast = SB3Policy(model)
    rec = simulate(fast, cfg, episodes=40, seed=1, record=True)
    obs = rec.slots.obs  # (E, S, obs_dim): the observations the actions were taken on
    whole = obs.reshape(-1, obs.shape[-1])
    diffs = [np.max(np.abs(fast.act(whole) - model.predict(whole, deterministic=True)[0]))]
    for t in (0, 1, obs.shape[1] // 2, obs.shape[1] - 1):  # batches as simulate passes them
        o = np.ascontiguousarray(obs[:, t])
        diffs.append(np.max(np.abs(fast.act(o) - model.predict(o, deterministic=True)[0])))
    worst = float(max(diffs))
    return {"max_abs_diff": worst, "ok": worst <= 1e-6, "observations": int(whole.shape[0])}


def measure_test_phase(quick: bool = False) -> dict:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from linkadapt.envs import InXLinkEnv, ScenarioConfig, simulate
    from linkadapt.study.agents import PredictPolicy, SB3Policy

    threads = pin_threads()
    cfg = ScenarioConfig()
    train_steps = 300 if quick else 1000
    with Timer() as tt:
        model = trained_sac(train_steps)
    eq = equivalence(model, cfg)
    episodes = PAPER_TEST_EPISODES  # the figure is of the full test, quick or not
    fast = SB3Policy(model)
    results = {}

    def run_fast() -> None:
        results["fast"] = simulate(fast, cfg, episodes, 0)

    fast_s, fast_runs, fast_load = median_of(run_fast, 2 if quick else 3)

    def run_predict() -> None:
        results["predict"] = simulate(PredictPolicy(model), cfg, episodes, 0)

    pred_s, pred_runs, pred_load = median_of(run_predict, 1 if quick else 2)
    same = results["fast"].summary == results["predict"].summary
    sample = 3 if quick else 12
    env = Monitor(InXLinkEnv(cfg))
    env.reset(seed=0)
    evaluate_policy(model, env, n_eval_episodes=1, deterministic=True)  # warm-up

    def run_eval() -> None:
        evaluate_policy(model, env, n_eval_episodes=sample, deterministic=True)

    ev_s, ev_runs, ev_load = median_of(run_eval, 1 if quick else 2)
    ev_scaled = ev_s / sample * episodes
    return {
        "algo": "sac",
        "episodes": episodes,
        "steps_per_episode": cfg.episode_slots,
        "train_steps": train_steps,
        "train_seconds": round(tt.seconds, 2),
        "torch_threads": threads,
        "batched_seconds": round(fast_s, 3),
        "batched_runs": fast_runs,
        "batched_load": fast_load,
        "predict_batched_seconds": round(pred_s, 3),
        "predict_batched_runs": pred_runs,
        "predict_batched_load": pred_load,
        "fast_vs_predict_same_summary": same,
        "equivalence": eq,
        "evaluate_policy_sample_episodes": sample,
        "evaluate_policy_sample_seconds": round(ev_s, 3),
        "evaluate_policy_seconds_scaled": round(ev_scaled, 1),
        "evaluate_policy_load": ev_load,
        "speedup": round(ev_scaled / fast_s, 1),
        "targets": {"speedup": TARGET_SPEEDUP, "seconds": TARGET_SECONDS},
    }


def format_test_phase(r: dict) -> str:
    eq = r["equivalence"]
    return "\n".join([
        f"SAC (paper nets, trained {r['train_steps']} steps), {r['episodes']} × "
        f"{r['steps_per_episode']} slots, torch threads {r['torch_threads']}",
        f"  batched, SB3Policy fast path   {r['batched_seconds']:8.2f} s   "
        f"(median of {len(r['batched_runs'])}, load {r['batched_load']})",
        f"  batched, via model.predict     {r['predict_batched_seconds']:8.2f} s   "
        f"(before; load {r['predict_batched_load']}; same summary: "
        f"{r['fast_vs_predict_same_summary']})",
        f"  evaluate_policy, one env       {r['evaluate_policy_seconds_scaled']:8.1f} s   "
        f"({r['evaluate_policy_sample_episodes']} episodes in "
        f"{r['evaluate_policy_sample_seconds']:.2f} s, scaled; load {r['evaluate_policy_load']})",
        f"  speedup {r['speedup']:.0f}× (target ≥ {r['targets']['speedup']:.0f}×, "
        f"≤ {r['targets']['seconds']:.0f} s)",
        f"  fast path vs model.predict: max |Δaction| = {eq['max_abs_diff']:.1e} over "
        f"{eq['observations']} observations ({'ok' if eq['ok'] else 'MISMATCH'}, tol 1e-6)",
    ])
