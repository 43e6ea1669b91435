"""Parallel scaling (issue 6): trials per hour of one study with ``--jobs 2`` against ``--jobs 1``.

The same quick study (``ql`` with a longer training, so a trial takes several seconds) is run
twice through ``study.run_study`` on a temporary SQLite storage, once per ``jobs``, each in a
fresh interpreter whose CPU use is counted from outside (a /proc-sampling thread in the
measuring process made every ``--jobs 1`` trial, which runs in that process, about a second
slower, and the speedup came out above 2×, more than two cores allow). Two figures:
end to end (``run_study``'s wall time, worker start-up included) — the headline — and steady
state (complete trials over the span from the first trial's start to the last one's end in the
storage). Other engineers' test suites share the two cores: beside the load, the cores the
study's processes used (their CPU time over the wall time: 2.0 is both cores fully used) and
the cores everything else on the machine used meanwhile are reported, and the throughput per
core the study actually got (jobs 2 over jobs 1: 1.0 means it scales with the cores it is given,
whatever the other load took).

Target: ≥ 1.8×.
"""

from __future__ import annotations

import tempfile

from ._common import Timer, in_fresh_process

TARGET = 1.8


def run_config(root: str, jobs: int, trials: int, train_episodes: int) -> dict:
    """One configuration, measured in the process it is called in (see ``_run``)."""
    from optuna.trial import TrialState

    from linkadapt.study import StudyConfig, open_study, run_study
    from linkadapt.study.storage import trial_attrs

    cfg = StudyConfig(algo="ql", study=f"scaling-jobs{jobs}", storage=f"sqlite:///{root}/s.db",
                      trials=trials, train_episodes=train_episodes, test_episodes=200,
                      jobs=jobs, results=f"{root}/results", progress=False)
    with Timer() as t:
        res = run_study(cfg)
    done = [x for x in open_study(cfg).get_trials(deepcopy=False)
            if x.state == TrialState.COMPLETE]
    span = (max(x.datetime_complete for x in done)
            - min(x.datetime_start for x in done)).total_seconds()
    per_trial = sorted(trial_attrs(x)["wall_seconds"] for x in done)
    # study overhead of these ql trials: storage span minus training and test
    over = sorted(((x.datetime_complete - x.datetime_start).total_seconds()
                   - trial_attrs(x)["train_seconds"] - trial_attrs(x)["test_seconds"])
                  for x in done)
    return {
        "jobs": jobs,
        "complete": res.counts["complete"],
        "wall_seconds": round(t.seconds, 2),
        "span_seconds": round(span, 2),
        "trials_per_hour": round(3600 * len(done) / t.seconds, 1),
        "trials_per_hour_steady": round(3600 * len(done) / span, 1),
        "median_trial_seconds": round(per_trial[len(per_trial) // 2], 2),
        "median_overhead_seconds": round(over[len(over) // 2], 3),
        "load": t.load,
    }


def _run(root: str, jobs: int, trials: int, train_episodes: int) -> dict:
    """One configuration in a fresh interpreter (``_common.in_fresh_process``)."""
    return in_fresh_process("bench.parallel:run_config", root=root, jobs=jobs, trials=trials,
                            train_episodes=train_episodes)


def measure_parallel(quick: bool = False) -> dict:
    trials, train_episodes = (4, 60) if quick else (12, 150)
    with tempfile.TemporaryDirectory(prefix="bench-parallel-") as root:
        one = _run(root, 1, trials, train_episodes)
        two = _run(root, 2, trials, train_episodes)
    return {
        "algo": "ql",
        "trials": trials,
        "train_episodes": train_episodes,
        "test_episodes": 200,
        "jobs1": one,
        "jobs2": two,
        "speedup": round(two["trials_per_hour"] / one["trials_per_hour"], 3),
        "speedup_steady": round(two["trials_per_hour_steady"] / one["trials_per_hour_steady"], 3),
        # throughput per core the study got: 1.0 = it scales linearly with the cores it is given
        "efficiency_per_core": round(
            (two["trials_per_hour"] / two["cores_study"])
            / (one["trials_per_hour"] / one["cores_study"]), 3),
        "target": TARGET,
    }


def format_parallel(r: dict) -> str:
    lines = [f"one study, {r['trials']} {r['algo']} trials ({r['train_episodes']} training "
             f"episodes, {r['test_episodes']} test episodes each), SQLite"]
    for key in ("jobs1", "jobs2"):
        x = r[key]
        lines.append(f"  --jobs {x['jobs']}: {x['wall_seconds']:6.1f} s wall, "
                     f"{x['trials_per_hour']:7.0f} trials/h ({x['trials_per_hour_steady']:.0f} "
                     f"steady), {x['median_trial_seconds']:.1f} s/trial, load {x['load']}; "
                     f"cores used: study {x['cores_study']}, others {x['cores_others']}, "
                     f"steal {x['cores_steal']}; study overhead "
                     f"{x['median_overhead_seconds']:.2f} s/trial")
    lines.append(f"  speedup {r['speedup']:.2f}× end to end, {r['speedup_steady']:.2f}× steady "
                 f"(target ≥ {r['target']}×); throughput per core used, jobs 2 / jobs 1: "
                 f"{r['efficiency_per_core']:.2f}")
    return "\n".join(lines)
