"""Real conditioned SAC seed studies of the scenario plan at a tiny budget, shared by the
scenario-doc and rejudge tests."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from linkadapt.study.evidence._plan import scenario_study_name, studies_of
from linkadapt.study.run import run_study


def seed_sac_block(root: Path, seeds: int = 2) -> str:
    """``seeds`` seeds of conditioned SAC on block fading (all 20 ω1 points, 20 test
    episodes) in ``root``/s.db with artifacts in ``root``/res; returns the storage URL."""
    url = f"sqlite:///{root}/s.db"
    for i in range(seeds):
        (plan,) = [x for x in studies_of("scenarios", url, str(root / "res"))
                   if x.config.study_name == scenario_study_name("sac", "block", i)]
        run_study(dataclasses.replace(plan.config, shared_episodes=1, test_episodes=20))
    return url
