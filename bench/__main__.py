"""``python -m bench [--quick] [--only NAME ...]``: run the speed measurements, print them and
merge them into results/bench.json.

Each entry of :data:`MEASUREMENTS` is ``name -> (measure(quick) -> dict, format(dict) -> str)``;
add a measurement by adding an entry. After the runs the headline figures (:data:`SUMMARY`) are
hoisted to the top level of the JSON with the machine, and printed as one table with their
targets and the load average each was measured under (a 2-core machine shared with others).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

# One BLAS thread, as in the CLI: the targets are per core.
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")  # the device is pinned to CPU

from ._common import machine, pin_threads  # noqa: E402
from .backends import format_backends, measure_backends  # noqa: E402
from .conditioned import format_conditioned, measure_conditioned  # noqa: E402
from .envs_speed import format_envs, measure_envs  # noqa: E402
from .parallel import format_parallel, measure_parallel  # noqa: E402
from .references import TARGETED, format_references, measure_references  # noqa: E402
from .test_phase import format_test_phase, measure_test_phase  # noqa: E402
from .training import TARGETS as TRAIN_TARGETS  # noqa: E402
from .training import format_training, measure_training  # noqa: E402
from .trial_run import format_trial, measure_trial  # noqa: E402

Measure = Callable[[bool], dict]
Format = Callable[[dict], str]

MEASUREMENTS: dict[str, tuple[Measure, Format]] = {
    "envs": (measure_envs, format_envs),
    "references": (measure_references, format_references),
    "test_phase": (measure_test_phase, format_test_phase),
    "training": (measure_training, format_training),
    "parallel": (measure_parallel, format_parallel),
    "trial": (measure_trial, format_trial),
    "conditioned": (measure_conditioned, format_conditioned),
    "backends": (measure_backends, format_backends),
}

#: Top-level key -> (entry, field) of the headline figures.
SUMMARY: dict[str, tuple[str, str]] = {
    "test_phase_speedup": ("test_phase", "speedup"),
    "test_phase_seconds": ("test_phase", "batched_seconds"),
    "train_overhead": ("training", "overhead"),
    "ms_per_step": ("training", "ms_per_step"),
    "reference_policy_seconds": ("references", "seconds"),
    "parallel_speedup": ("parallel", "speedup"),
    "peak_rss_gib": ("trial", "peak_rss_gib"),
    "study_overhead_fraction": ("trial", "overhead_fraction"),
    "aligned_study_hours": ("conditioned", "projection"),
}

RESULTS = Path("results") / "bench.json"

#: Left out of ``--quick``, and why: the quick bench's trials would be too short to show it.
NOT_QUICK = {
    "parallel": "its quick trials (about 1 s each) measure worker start-up, not --jobs 2 "
                "(they gave 1.00×); run `python -m bench --only parallel` (12 trials of about "
                "10 s each)",
}


def _rows(data: dict) -> list[tuple[str, str, str, str, str]]:
    """(figure, value, target, met, load) for the summary table."""
    rows = []

    def get(entry: str) -> dict | None:
        return data.get(entry)

    if (r := get("test_phase")) is not None:
        rows.append(("test phase speedup (SAC, batched vs evaluate_policy)",
                     f"{r['speedup']:.0f}×", "≥ 50×", _met(r["speedup"] >= 50),
                     f"{r['batched_load']}/{r['evaluate_policy_load']}"))
        rows.append(("test phase seconds (SAC, 1000 × 500)", f"{r['batched_seconds']:.2f} s",
                     "≤ 5 s", _met(r["batched_seconds"] <= 5), str(r["batched_load"])))
        eq = r["equivalence"]
        rows.append(("fast path = model.predict", f"{eq['max_abs_diff']:.0e}", "≤ 1e-6",
                     _met(eq["ok"]), "-"))
    if (r := get("training")) is not None:
        for a, x in r["algos"].items():
            rows.append((f"training overhead {a} (CPU; wall {x['overhead_wall']:.3f}×)",
                         f"{x['overhead']:.3f}×",
                         f"≤ {TRAIN_TARGETS[a]:.2f}×", _met(x["overhead"] <= TRAIN_TARGETS[a]),
                         str(x["load"])))
        for a, x in r["algos"].items():
            rows.append((f"ms per training step {a} (paper {r['paper_ms_per_step'][a]})",
                         f"{x['ms_per_step']:.3f} ms", "-", "-", str(x["load"])))
        rows.append(("paper preset, all five on 2 cores (projected)",
                     f"{r['paper_projection_hours_total']:.1f} h", "-", "-", "-"))
    if (r := get("references")) is not None:
        for name in TARGETED:
            s = r["seconds"][name]
            rows.append((f"reference {name}, 1000 × 500", f"{s:.3f} s", "≤ 1 s", _met(s <= 1.0),
                         str(r["load"][name])))
    if (r := get("parallel")) is not None and not r.get("quick"):
        rows.append(("parallel speedup, --jobs 2 vs 1 (end to end)", f"{r['speedup']:.2f}×",
                     "≥ 1.8×", _met(r["speedup"] >= 1.8),
                     f"{r['jobs1']['load']}/{r['jobs2']['load']}"))
        rows.append(("parallel speedup, steady state", f"{r['speedup_steady']:.2f}×", "≥ 1.8×",
                     _met(r["speedup_steady"] >= 1.8), "-"))
        rows.append(("parallel: cores used by the study, --jobs 2",
                     f"{r['jobs2']['cores_study']:.2f}", "2", "-",
                     f"others {r['jobs2']['cores_others']:.2f}"))
        rows.append(("parallel: throughput per core used, jobs 2 / 1",
                     f"{r['efficiency_per_core']:.2f}", "-", "-", "-"))
    if (r := get("trial")) is not None:
        rows.append(("peak RSS, paper SAC trial", f"{r['peak_rss_gib']:.3f} GiB", "≤ 1.5 GiB",
                     _met(r["peak_rss_gib"] <= 1.5), str(r["load"])))
        rows.append(("study overhead, of a paper SAC trial", f"{r['overhead_fraction']:.3%}",
                     "≤ 2%", _met(r["overhead_fraction"] <= 0.02), str(r["load"])))
        rows.append(("study overhead, of the shortened trial measured",
                     f"{r['overhead_fraction_measured_trial']:.2%}", "-", "-", str(r["load"])))
    if (r := get("conditioned")) is not None:
        p = r["projection"]
        rows.append((f"conditioned front of {r['trials']} trials: steps vs per-trial",
                     f"{r['steps_ratio']:.2f}×", "-", "-",
                     str(r["fronts"]["conditioned"]["load"])))
        rows.append(("conditioned front: wall time vs per-trial", f"{r['wall_ratio']:.2f}×", "-",
                     "-", str(r["fronts"]["conditioned"]["load"])))
        rows.append(("full aligned study, 2 cores (projected, conditioned)",
                     f"{p['hours_2_cores']:.2f} h", "≤ 3 h", _met(p["hours_2_cores"] <= 3),
                     str(r["load"])))
    return rows


def _met(ok: bool) -> str:
    return "met" if ok else "MISSED"


def format_summary(data: dict) -> str:
    rows = _rows(data)
    head = ("figure", "value", "target", "", "load")
    w = [max(len(str(x[i])) for x in [head, *rows]) for i in range(5)]
    fmt = f"  {{:{w[0]}s}}  {{:>{w[1]}s}}  {{:>{w[2]}s}}  {{:{w[3]}s}}  {{:>{w[4]}s}}"
    m = data.get("machine", {})
    lines = [f"{m.get('cpu')}, {m.get('cores')} cores, torch threads {m.get('torch_threads')}, "
             f"load at start {m.get('load_at_start')}", fmt.format(*head)]
    lines += [fmt.format(*row) for row in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="smaller runs, fewer repeats")
    p.add_argument("--only", nargs="+", choices=list(MEASUREMENTS), help="run only these")
    p.add_argument("--out", type=Path, default=RESULTS, help="JSON file to merge results into")
    a = p.parse_args(argv)
    names = a.only or list(MEASUREMENTS)
    if a.quick and not a.only:
        for name, why in NOT_QUICK.items():
            print(f"== {name}: left out of --quick: {why} ==")
        names = [n for n in names if n not in NOT_QUICK]
    data: dict = {}
    if a.out.exists():
        try:
            data = json.loads(a.out.read_text())
        except (OSError, ValueError):
            data = {}
    pin_threads()
    data["machine"] = machine()
    t_all = time.perf_counter()
    for name in names:
        measure, fmt = MEASUREMENTS[name]
        t0 = time.perf_counter()
        load0 = os.getloadavg()[0]
        res = measure(a.quick)
        res["quick"] = a.quick
        res["measured_at"] = time.strftime("%Y-%m-%dT%H:%M:%S")
        res["machine"] = f"{platform.machine()} {platform.python_version()} cpus={os.cpu_count()}"
        res["elapsed_seconds"] = round(time.perf_counter() - t0, 1)
        res["load_start_end"] = [round(load0, 2), round(os.getloadavg()[0], 2)]
        print(f"== {name} ({res['elapsed_seconds']:.0f} s) ==")
        print(fmt(res), flush=True)
        data[name] = res
    for key, (entry, fld) in SUMMARY.items():
        if entry in data and fld in data[entry]:
            data[key] = data[entry][fld]
    data["bench_seconds"] = round(time.perf_counter() - t_all, 1)
    print(f"== summary ({'quick' if a.quick else 'full'}, {data['bench_seconds']:.0f} s) ==")
    print(format_summary(data))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
