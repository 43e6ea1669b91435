"""The full test phase of the reference policies (issue 6): 1000 × 500 slots each.

Target: ≤ 1 s each for ``mr``, ``genie``, ``fbl-la``, ``olla`` (``ra`` is timed too).
"""

from __future__ import annotations

from ._common import PAPER_TEST_EPISODES, median_of

POLICIES = ("mr", "genie", "fbl-la", "olla", "ra")
TARGETED = ("mr", "genie", "fbl-la", "olla")
TARGET_SECONDS = 1.0


def measure_references(quick: bool = False) -> dict:
    from linkadapt.envs import ScenarioConfig, make_reference, simulate

    cfg = ScenarioConfig()
    repeats = 3 if quick else 5
    seconds, runs, loads = {}, {}, {}
    for name in POLICIES:
        s, rs, ld = median_of(
            lambda name=name: simulate(make_reference(name, cfg), cfg, PAPER_TEST_EPISODES, 0),
            repeats,
        )
        seconds[name], runs[name], loads[name] = round(s, 4), rs, ld
    return {"episodes": PAPER_TEST_EPISODES, "steps_per_episode": cfg.episode_slots,
            "repeats": repeats, "seconds": seconds, "runs": runs, "load": loads,
            "target_seconds": TARGET_SECONDS}


def format_references(r: dict) -> str:
    lines = [f"reference policies, {r['episodes']} × {r['steps_per_episode']} slots "
             f"(median of {r['repeats']})", f"  {'policy':8s} {'seconds':>8s} {'load':>5s}"]
    for name, s in r["seconds"].items():
        mark = "" if name in TARGETED else "  (no target)"
        lines.append(f"  {name:8s} {s:8.3f} {r['load'][name]:5.2f}{mark}")
    return "\n".join(lines)
