"""``linkadapt demo``: a small quick-preset study over several algorithms, then the report."""

from __future__ import annotations

import dataclasses
from typing import Any

from linkadapt.study.run import StudyConfig, run_study
from linkadapt.study.storage import DEFAULT_STORAGE

#: (algorithm, trials) of the demo: one SB3 learner, QL and three references.
DEMO_PLAN: tuple[tuple[str, int], ...] = (
    ("mr", 1), ("genie", 1), ("fbl-la", 8), ("olla", 4), ("ql", 4), ("sac", 4),
)


def run_demo(storage: str = DEFAULT_STORAGE, results: str = "results", jobs: int = 2,
             out: str = "results/report", progress: bool = True) -> Any:
    """Run (or resume) every study of :data:`DEMO_PLAN`, then write the report (returned)."""
    from ._report import write_study_report

    base = StudyConfig(storage=storage, results=results, jobs=jobs, preset="quick",
                       progress=progress)
    for algo, trials in DEMO_PLAN:
        cfg = dataclasses.replace(base, algo=algo, trials=trials, jobs=min(jobs, trials))
        res = run_study(cfg)
        c = res.counts
        print(f"{res.name}: {c['complete']}/{trials} complete, {c['feasible']} feasible")
        if res.interrupted:
            raise KeyboardInterrupt
    from linkadapt.study.storage import open_storage

    names = [f"{algo}-quick" for algo, _ in DEMO_PLAN]
    return write_study_report(open_storage(storage), studies=names, out_dir=out)
