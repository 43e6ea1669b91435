"""Memory and study overhead of paper-preset SAC trials (issue 6), run in a subprocess.

The child (``python -m bench.trial_run CONFIG``) runs ``study.run_study`` for a few trials of
the ``paper`` preset — paper nets, replay buffer 1e6, the 1000 × 500 test — with a reduced
training budget, in one process (``jobs=1``: the worker is the child itself), and prints its
peak RSS (VmHWM and ru_maxrss) and every trial's stored timings as JSON.

- **memory**: the child's peak RSS. Target ≤ 1.5 GiB.
- **study overhead**: what a trial costs beyond its training and test: ``wall_seconds −
  train_seconds − test_seconds`` (storage reads, sampling, model build and save, artifact
  writes, fsyncs) plus what the storage records outside ``wall_seconds`` (Optuna's
  ``datetime_start`` → ``datetime_complete``: ``ask``, storing the user attributes, ``tell``).
  None of it grows with the training budget, so the fraction of a full paper trial (25,000
  steps at the measured ms/step, plus the test) is the headline; the fraction of the shortened
  trial measured is reported beside it. The first trial of a worker also pays the lazy
  SB3 imports; the headline is the median trial. Target ≤ 2 %.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from ._common import PAPER_TRAIN_STEPS, Timer

TARGET_GIB, TARGET_FRACTION = 1.5, 0.02
ROOT = Path(__file__).resolve().parents[1]


def _vm_hwm_kib() -> int | None:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return None


def child(config: dict) -> dict:
    from optuna.trial import TrialState

    from linkadapt.study import StudyConfig, open_study, run_study
    from linkadapt.study.storage import trial_attrs

    with tempfile.TemporaryDirectory(prefix="bench-trial-") as root:
        cfg = StudyConfig(algo="sac", study="bench-sac-paper", preset="paper",
                          storage=f"sqlite:///{root}/s.db", results=f"{root}/results",
                          trials=config["trials"], train_episodes=config["train_episodes"],
                          jobs=1, progress=False)
        run_study(cfg)
        trials = []
        for t in open_study(cfg).get_trials(deepcopy=False):
            if t.state != TrialState.COMPLETE:
                continue
            a = trial_attrs(t)
            trials.append({
                "number": t.number,
                "span_seconds": (t.datetime_complete - t.datetime_start).total_seconds(),
                **{k: a[k] for k in ("wall_seconds", "train_seconds", "test_seconds",
                                     "write_seconds", "train_steps", "test_episodes")},
            })
    import torch

    return {"vm_hwm_kib": _vm_hwm_kib(),
            "ru_maxrss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
            "torch_threads": torch.get_num_threads(), "trials": trials}


def measure_trial(quick: bool = False) -> dict:
    config = {"trials": 2, "train_episodes": 1} if quick else {"trials": 3, "train_episodes": 2}
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    with Timer() as t:
        p = subprocess.run([sys.executable, "-m", "bench.trial_run", json.dumps(config)],
                           cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    if p.returncode != 0:
        raise RuntimeError(f"trial subprocess failed:\n{p.stderr[-3000:]}")
    out = json.loads(p.stdout.strip().splitlines()[-1])
    peak_kib = max(out["vm_hwm_kib"] or 0, out["ru_maxrss_kib"])
    rows = []
    for x in out["trials"]:
        inside = x["wall_seconds"] - x["train_seconds"] - x["test_seconds"]
        outside = x["span_seconds"] - x["wall_seconds"]
        over = inside + outside
        paper_train = PAPER_TRAIN_STEPS * x["train_seconds"] / x["train_steps"]
        rows.append({
            **{k: round(v, 4) if isinstance(v, float) else v for k, v in x.items()},
            "overhead_in_wall_seconds": round(inside, 4),
            "overhead_outside_wall_seconds": round(outside, 4),
            "overhead_seconds": round(over, 4),
            "fraction_of_this_trial": round(over / x["span_seconds"], 5),
            "paper_trial_seconds": round(paper_train + x["test_seconds"] + over, 1),
            "fraction_of_paper_trial": round(over / (paper_train + x["test_seconds"] + over), 5),
        })
    median = statistics.median
    return {
        "algo": "sac",
        "preset": "paper",
        "buffer_size": 1_000_000,
        "train_episodes": config["train_episodes"],
        "trials": rows,
        "torch_threads": out["torch_threads"],
        "peak_rss_gib": round(peak_kib / 2**20, 3),
        "vm_hwm_kib": out["vm_hwm_kib"],
        "ru_maxrss_kib": out["ru_maxrss_kib"],
        "overhead_seconds": round(median(r["overhead_seconds"] for r in rows), 4),
        "overhead_fraction": round(median(r["fraction_of_paper_trial"] for r in rows), 5),
        "overhead_fraction_measured_trial": round(
            median(r["fraction_of_this_trial"] for r in rows), 5),
        "subprocess_seconds": round(t.seconds, 1),
        "load": t.load,
        "targets": {"peak_rss_gib": TARGET_GIB, "overhead_fraction": TARGET_FRACTION},
    }


def format_trial(r: dict) -> str:
    lines = [
        f"paper-preset SAC trials (nets 256×256, buffer 1e6, 1000 × 500 test; "
        f"{r['train_episodes']} training episodes), one worker process, load {r['load']}",
        f"  peak RSS {r['peak_rss_gib']:.3f} GiB (VmHWM {r['vm_hwm_kib']} KiB; target "
        f"≤ {r['targets']['peak_rss_gib']} GiB)",
        f"  {'trial':>5s} {'span s':>7s} {'train s':>8s} {'test s':>7s} {'in-wall':>8s} "
        f"{'outside':>8s} {'of trial':>9s} {'of paper trial':>15s}",
    ]
    for x in r["trials"]:
        lines.append(
            f"  {x['number']:5d} {x['span_seconds']:7.2f} {x['train_seconds']:8.2f} "
            f"{x['test_seconds']:7.2f} {x['overhead_in_wall_seconds']:8.3f} "
            f"{x['overhead_outside_wall_seconds']:8.3f} {x['fraction_of_this_trial']:9.2%} "
            f"{x['fraction_of_paper_trial']:15.3%}")
    lines.append(f"  study overhead {r['overhead_seconds']:.3f} s per trial (median): "
                 f"{r['overhead_fraction']:.3%} of a paper trial (target ≤ "
                 f"{r['targets']['overhead_fraction']:.0%}), "
                 f"{r['overhead_fraction_measured_trial']:.2%} of the shortened trial")
    return "\n".join(lines)


if __name__ == "__main__":
    print(json.dumps(child(json.loads(sys.argv[1]))))
