"""``linkadapt rejudge``: every landed seed study and every reference, judged once under the
validation protocol (``_protocol``), one file each, resumable.

No retraining: each conditioned study's shared agent is loaded from its folder (checked
against the SHA-256 its study stored) and replayed. References come first on each scenario
(seconds each), then learners in ``LEARNER_ORDER`` (the ones a verdict hinges on first), seeds
outermost, so an interrupted run holds whole verdicts rather than one learner everywhere.
Per-trial studies (QL) have no conditioned agent to bisect in ω1; they are listed as not
judged under this protocol, never mixed in.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from linkadapt.envs import ScenarioConfig
from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import open_studies

from ._plan import SCENARIO_ORDER, seed_plans
from ._protocol import REFERENCES, is_judged, judge_agent, judge_reference, save

if TYPE_CHECKING:
    from ._verdicts_info import ScenarioVerdicts

#: Learners in the order they are judged: the history learners and the best memoryless one
#: (every verdict of docs/scenarios.md hinges on them), then the rest in plan order.
LEARNER_ORDER = ("sac-sbx-log-h10f", "sac-sbx-ctx", "sac-sbx-100k", "sac-sbx", "sac",
                 "ppo-lstm", "sac-sbx-h10f", "sac-sbx-flag", "sac-h11", "ddpg-sbx", "ddpg")

Progress = Callable[[int, int, str], None]


@dataclass(frozen=True)
class Task:
    scenario: str
    label: str
    study: str | None = None  # None: a reference
    agent_seed: int | None = None
    algo: str | None = None


def tasks(url: str, results: str, scenarios: Sequence[str] = SCENARIO_ORDER,
          labels: Sequence[str] | None = None) -> tuple[list[Task], list[str]]:
    """(what is left to judge in order, the landed studies this protocol cannot judge).

    A planned seed study counts once its storage holds it and its shared agent is complete
    in ``results``/STUDY; references are judged on every scenario that has a landed seed."""
    from linkadapt.study.agents import find_shared_agent

    plans = [p for p in seed_plans(url, results) if p.label.split("/")[1] in scenarios]
    opened = {ls.name: ls for ls in open_studies(url, [p.config.study for p in plans],
                                                 missing_ok=True)}
    order = {lab: i for i, lab in enumerate(LEARNER_ORDER)}
    learners = []
    for p in plans:
        label, scen = p.label.split("/")
        ls = opened.get(p.config.study)
        if ls is None or (labels and label not in labels):
            continue
        if p.config.agent != "conditioned":
            continue  # per_trial_studies lists them
        if find_shared_agent(Path(results) / p.config.study, ls.study) is None:
            continue  # its agent is still training
        learners.append(Task(scen, label, p.config.study, p.config.agent_seed, p.config.algo))
    learners.sort(key=lambda t: (order.get(t.label, len(order)), t.agent_seed,
                                 scenarios.index(t.scenario)))
    landed = {t.scenario for t in learners}
    refs = [Task(s, r) for s in scenarios if s in landed for r in REFERENCES]
    return refs + learners, per_trial_studies(url, results, scenarios)


def run_task(t: Task, url: str, results: str, out: Path) -> Path:
    """Judge one task and write its file."""
    from linkadapt.study.agents import find_shared_agent

    if t.study is None:
        return save(judge_reference(t.scenario, t.label), out)
    ls = open_studies(url, [t.study])[0]
    agent = find_shared_agent(Path(results) / t.study, ls.study)
    if agent is None:
        raise LinkadaptError(f"study '{t.study}': no complete shared agent in "
                             f"{Path(results) / t.study}")
    cfg = ScenarioConfig.from_dict(ls.meta["scenario"])
    j = judge_agent(t.scenario, t.label, t.study, int(t.agent_seed or 0), agent, cfg,
                    recurrent=t.algo == "ppo-lstm")
    return save(j, out)


def rejudge(url: str, results: str, out: str | Path, scenarios: Sequence[str] = SCENARIO_ORDER,
            labels: Sequence[str] | None = None, limit: int | None = None,
            progress: Progress | None = None) -> tuple[list[Path], list[str]]:
    """Judge what is not judged yet (at most ``limit`` tasks); (files written, studies this
    protocol cannot judge)."""
    out = Path(out)
    todo, skipped = tasks(url, results, scenarios, labels)
    todo = [t for t in todo if not is_judged(out, t.scenario, t.label, t.agent_seed)]
    if limit is not None:
        todo = todo[:limit]
    done = []
    for i, t in enumerate(todo):
        if progress is not None:
            what = t.study or f"{t.label} on {t.scenario}"
            progress(i, len(todo), f"{what}: chosen on validation, tested on two test sets")
        done.append(run_task(t, url, results, out))
    return done, skipped


def planned_seeds(url: str, results: str) -> dict[tuple[str, str], int]:
    """(scenario, label) -> seeds the plans train there."""
    out: dict[tuple[str, str], int] = {}
    for p in seed_plans(url, results):
        label, scen = p.label.split("/")
        out[(scen, label)] = out.get((scen, label), 0) + 1
    return out


def judged_verdicts(url: str, results: str, judged: str | Path,
                    scenarios: Sequence[str] = SCENARIO_ORDER) -> list[ScenarioVerdicts]:
    """The verdicts of every scenario with judged files under ``judged`` (the storage is
    named for the plan alone: nothing is opened)."""
    from ._protocol import load_all
    from ._verdicts_info import scenario_verdicts

    files = load_all(Path(judged))
    planned = planned_seeds(url, results)
    landed = {j.scenario for j in files}
    return [scenario_verdicts(files, planned, s) for s in scenarios if s in landed]


def write_scenarios_doc(url: str, results: str, judged: str | Path, out: str | Path,
                        scenarios: Sequence[str] = SCENARIO_ORDER) -> Path:
    """docs/scenarios.md and its CSV from the judged files under ``judged``."""
    from ._ranking import ranking_section
    from ._verdicts_doc import write_verdicts
    from ._verdicts_info import coverage_check

    verdicts = judged_verdicts(url, results, judged, scenarios)
    return write_verdicts(verdicts, coverage_check(verdicts),
                          per_trial_studies(url, results, scenarios), out,
                          ranking_section(verdicts))


def per_trial_studies(url: str, results: str,
                      scenarios: Sequence[str] = SCENARIO_ORDER) -> list[str]:
    """The landed seed studies this protocol cannot judge (per-trial: no conditioned agent),
    read from the storage alone (no agent is opened or hashed)."""
    plans = [p for p in seed_plans(url, results) if p.label.split("/")[1] in scenarios
             and p.config.agent != "conditioned"]
    landed = {ls.name for ls in open_studies(url, [p.config.study for p in plans],
                                             missing_ok=True)}
    return [p.config.study for p in plans if p.config.study in landed]
