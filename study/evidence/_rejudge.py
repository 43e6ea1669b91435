"""``linkadapt rejudge``: every landed seed study and every reference, judged once under the
validation protocol (``_protocol``), one file each, resumable.

No retraining: each conditioned study's shared agent is loaded from its folder (checked
against the SHA-256 its study stored) and replayed. References come first on each scenario
(seconds each), then learners in ``LEARNER_ORDER`` (the ones a verdict hinges on first), seeds
outermost, so an interrupted run holds whole verdicts rather than one learner everywhere.
Per-trial studies (QL) have no conditioned agent to bisect in ω1: of their trials, the one
feasible on validation with the least validation energy is chosen (``judge_trials``), then
tested once, as a conditioned agent's ω1 is.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from linkadapt.envs import ScenarioConfig
from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import count_states, open_studies

from ._plan import SCENARIO_ORDER, seed_plans
from ._protocol import REFERENCES, is_judged, judge_agent, judge_reference, judge_trials, save

if TYPE_CHECKING:
    import optuna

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
    per_trial: bool = False  # its trials each trained their own policy (QL)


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
        per_trial = p.config.agent != "conditioned"
        if per_trial and count_states(ls.study)["complete"] < p.config.target:
            continue  # still training
        if not per_trial and find_shared_agent(Path(results) / p.config.study,
                                               ls.study) is None:
            continue  # its agent is still training
        learners.append(Task(scen, label, p.config.study, p.config.agent_seed, p.config.algo,
                             per_trial))
    learners.sort(key=lambda t: (order.get(t.label, len(order)), t.agent_seed,
                                 scenarios.index(t.scenario)))
    landed = {t.scenario for t in learners}
    refs = [Task(s, r) for s in scenarios if s in landed for r in REFERENCES]
    return refs + learners, []


def run_task(t: Task, url: str, results: str, out: Path) -> Path:
    """Judge one task and write its file."""
    from linkadapt.study.agents import find_shared_agent

    if t.study is None:
        return save(judge_reference(t.scenario, t.label), out)
    ls = open_studies(url, [t.study])[0]
    if t.per_trial:
        return save(judge_trials(t.scenario, t.label, t.study, int(t.agent_seed or 0),
                                 _trial_policies(ls.study, url, results)), out)
    agent = find_shared_agent(Path(results) / t.study, ls.study)
    if agent is None:
        raise LinkadaptError(f"study '{t.study}': no complete shared agent in "
                             f"{Path(results) / t.study}")
    cfg = ScenarioConfig.from_dict(ls.meta["scenario"])
    j = judge_agent(t.scenario, t.label, t.study, int(t.agent_seed or 0), agent, cfg,
                    recurrent=t.algo == "ppo-lstm")
    return save(j, out)


def _trial_policies(study: optuna.Study, url: str,
                    results: str) -> list[tuple[int, Any, ScenarioConfig]]:
    """(number, policy, scenario) of each complete trial, each model checked against the
    SHA-256 its trial stored."""
    from optuna.trial import TrialState

    from linkadapt.study.agents import load_trial_policy

    out = []
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        folder = Path(results) / study.study_name / f"trial-{t.number}"
        policy, cfg, _ = load_trial_policy(folder, storage=url)
        out.append((t.number, policy, cfg))
    return out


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
                          per_trial_studies(url, results, scenarios, judged), out,
                          ranking_section(verdicts, planned_seeds(url, results)))


def per_trial_studies(url: str, results: str, scenarios: Sequence[str] = SCENARIO_ORDER,
                      judged: str | Path | None = None) -> list[str]:
    """The landed per-trial seed studies (no conditioned agent) with no judged file under
    ``judged`` yet, read from the storage alone (no model is opened or hashed)."""
    plans = [p for p in seed_plans(url, results) if p.label.split("/")[1] in scenarios
             and p.config.agent != "conditioned"]
    landed = {ls.name for ls in open_studies(url, [p.config.study for p in plans],
                                             missing_ok=True)}
    return [p.config.study for p in plans if p.config.study in landed and (
        judged is None or not is_judged(Path(judged), p.label.split("/")[1],
                                        p.label.split("/")[0], p.config.agent_seed))]
