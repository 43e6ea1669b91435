"""The evidence plans: which studies to train, in one resumable command.

A plan is a data file (``plans/NAME.toml``, parsed and expanded by ``_planfile``): learner
entries and phases of learners × scenarios × seeds. ``linkadapt evidence --plan NAME|PATH``
runs a built-in plan or a user's file; ``--part K/N`` runs the K-th of N interleaved shares
(start N processes to use N cores); every study resumes, so the command can be repeated after
an interruption. All studies of a plan share the study seed 0, hence the same validation and
test episodes (common random numbers).

The names below are read from the built-in plan files, never written twice: the scenario
docs' wording (seeds, trials, budgets), the learners' memoryless versions and cheaper twins.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from fnmatch import fnmatch
from functools import cache
from typing import Any

from linkadapt.study.core import LinkadaptError
from linkadapt.study.run import StudyConfig, run_study

from ._planfile import Learner, PlanFile, PlannedStudy, builtin_plans, expand, load_plan

__all__ = ["PlannedStudy", "plan_studies", "run_evidence", "seed_plans"]

#: The plans whose studies are per-scenario seed studies (docs/scenarios.md), in doc order.
SEED_PLANS = ("scenarios", "backends", "history", "slots", "ranking")


@cache
def _builtin(name: str) -> PlanFile:
    return load_plan(name)


def builtin_learners() -> dict[str, Learner]:
    """Every learner entry of the built-in seed plans, by label, as the first plan file that
    names it defines it (``seed_plans`` checks that plans sharing a study agree on it)."""
    out: dict[str, Learner] = {}
    for name in SEED_PLANS:
        for label, lr in _builtin(name).learners.items():
            out.setdefault(label, lr)
    return out


#: What makes two studies the same learner: its algorithm and training setup, and every
#: scenario field that is not the channel's physics (observation, reward, action mapping).
_LEARNER_KEYS = {"algo": None, "agent": "per-trial", "shared_episodes": None, "backend": "sb3",
                 "w1_scale": "linear", "hyperparams": {}}


def _learner_key(meta: Mapping[str, Any]) -> tuple:
    from linkadapt.envs import PHYSICS_FIELDS, ScenarioConfig

    scen = ScenarioConfig.from_dict(dict(meta.get("scenario") or {})).to_dict()
    own = tuple(sorted((k, repr(v)) for k, v in scen.items()
                       if k not in PHYSICS_FIELDS and k != "w1"))
    setup = tuple(repr(meta.get(k, d) if meta.get(k) is not None else d)
                  for k, d in _LEARNER_KEYS.items())
    return setup + own


def _literal_hyperparams(pairs: tuple[str, ...]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs as ``hp_overrides`` stores them, without importing the learner
    (SBX's JAX) to check their names: a plan's are checked when its studies run."""
    from linkadapt.study.agents._registry import literal_value

    return {k.strip(): literal_value(v) for k, _, v in (p.partition("=") for p in pairs)}


@cache
def _labels_by_setup() -> dict[tuple, str]:
    out: dict[tuple, str] = {}
    first = {p.learner: p.config for p in reversed(seed_plans("sqlite:///unused.db", "r"))}
    for label, c in first.items():  # the fields of metadata() the key reads, at less cost
        meta = {"algo": c.algo, "agent": c.agent, "backend": c.backend,
                "w1_scale": c.w1_scale, "scenario": c.scenario.to_dict(),
                "shared_episodes": c.shared_train_episodes if c.agent == "conditioned"
                else None, "hyperparams": _literal_hyperparams(c.hyperparams)}
        out.setdefault(_learner_key(meta), label)
    return out


def plan_label(meta: Mapping[str, Any]) -> str | None:
    """The label a built-in plan file gives the learner of a study's metadata ``meta`` (None
    when no plan trains that learner): the one name a learner has in every table."""
    try:
        return _labels_by_setup().get(_learner_key(meta))
    except (TypeError, ValueError, KeyError):  # metadata too old or odd to compare
        return None


def studies_of(name: str, storage: str, results: str) -> list[PlannedStudy]:
    """The studies of built-in plan ``name`` (or of the plan file at that path)."""
    return expand(_builtin(name) if name in builtin_plans() else load_plan(name),
                  storage, results)


def load_plan_file(name: str) -> PlanFile:
    """A built-in plan's parsed file (cached)."""
    return _builtin(name)


def plan_description(name: str) -> str:
    """The one-line description a built-in plan file gives itself."""
    return _builtin(name).description


def plan(storage: str, results: str) -> list[PlannedStudy]:
    """The formulation plan (docs/results.md)."""
    return studies_of("formulation", storage, results)







def seed_plans(storage: str, results: str) -> list[PlannedStudy]:
    """Every per-scenario seed study of docs/scenarios.md: the scenario plan, then the
    backend, history and slots plans (their labels name their learners)."""
    seen: dict[str, PlannedStudy] = {}
    for name in SEED_PLANS:  # a study two plans share is listed once, where it first appears
        for p in studies_of(name, storage, results):
            first = seen.setdefault(p.config.study_name, p)
            if (first.label, first.config) != (p.label, p.config):
                raise LinkadaptError(f"plans/{name}.toml plans study '{p.config.study_name}' "
                                     "with another setup than an earlier plan file")
    return list(seen.values())


def scenario_study_name(algo: str, scenario: str, agent_seed: int) -> str:
    """The scenario plan's name of a seed study (QL trains per trial, the rest conditioned)."""
    mode = "trial" if algo == "ql" else "cond"
    return f"{algo}-{mode}-{scenario}-s{agent_seed}"


def _scenario_order() -> tuple[str, ...]:
    seen: dict[str, None] = {}
    for name in SEED_PLANS:
        for ph in _builtin(name).phases:
            seen.update((s, None) for s in ph.scenarios if s is not None)
    return tuple(seen)


_SCEN = _builtin("scenarios")
#: Scenarios in the order the seed plans first train them (the scenario doc's order).
SCENARIO_ORDER = _scenario_order()
#: Seeds of the scenario plan's first phase and of its second (the doc's wording).
SCENARIO_SEEDS = _SCEN.phases[0].seeds
OTHER_SEEDS = _SCEN.phases[1].seeds
#: Trials of a conditioned seed study: the ω1 points at which its agent is evaluated.
SCENARIO_TRIALS = int(_SCEN.defaults["trials"])
#: QL's training episodes a trial in the scenario plan.
QL_TRAIN_EPISODES = int(_SCEN.learners["ql"].config["train_episodes"])
#: A learner with history -> its memoryless versions, most alike first (the plan files').
MEMORYLESS_VERSIONS: dict[str, tuple[str, ...]] = {
    label: lr.memoryless for label, lr in builtin_learners().items() if lr.memoryless}
#: A cheaper twin -> (the learner it stands in for, what differs, how the doc names it).
CHEAPER_TWINS: dict[str, tuple[str, str, str]] = {
    label: (lr.twin_of, *lr.twin) for label, lr in builtin_learners().items()
    if lr.twin_of and lr.twin}
#: Every plan linkadapt ships.
PLANS = builtin_plans()


def parse_part(text: str) -> tuple[int, int]:
    k, sep, n = text.partition("/")
    if not sep or not k.isdigit() or not n.isdigit() or not 1 <= int(k) <= int(n):
        raise LinkadaptError(f"--part expects K/N with 1 <= K <= N, got '{text}'")
    return int(k), int(n)


def _matches(p: PlannedStudy, pattern: str) -> bool:
    return fnmatch(p.config.study, pattern) or fnmatch(p.label, pattern)


def select(studies: list[PlannedStudy], only: tuple[str, ...] = ()) -> list[PlannedStudy]:
    """The studies whose name or label matches one of the shell patterns ``only`` (all when
    empty): ``sac-sbx-h10f-*`` or ``*/block``. A pattern that matches nothing is an error, so a
    typo never runs an empty plan as if it were complete."""
    if not only or not studies:
        return studies
    for pat in only:
        if not any(_matches(p, pat) for p in studies):
            raise LinkadaptError(f"--only '{pat}' matches no study of this plan "
                                 f"(names look like '{studies[0].config.study}', "
                                 f"labels like '{studies[0].label}')")
    return [p for p in studies if any(_matches(p, pat) for pat in only)]


def plan_studies(storage: str, results: str, which: str = "formulation",
                 only: tuple[str, ...] = (), part: str = "1/1") -> list[PlannedStudy]:
    """The studies of plan ``which`` (a name of :data:`PLANS` or a plan file's path) matching
    ``only``, and of them the
    K-th of N interleaved shares (``part`` "K/N")."""
    k, n = parse_part(part)
    studies = select(studies_of(which, storage, results), only)
    return [p for i, p in enumerate(studies) if i % n == k - 1]


#: What a stored study must share with its planned config to count as that study (its test
#: slots and its learner); metadata written before a key existed holds that key's default.
#: The budgets (training and test episodes) are left out: a smaller run of the plan's setup
#: (a test's, a trial run's) still reads as its study.
_SETUP_KEYS = {"algo": None, "agent": None, "agent_seed": 0, "seed": None, "scenario": None,
               "backend": "sb3", "w1_scale": "linear", "hyperparams": {}}


def has_plan_setup(meta: dict[str, object], config: StudyConfig) -> bool:
    """Whether a stored study's metadata ``meta`` is the setup the plan gives ``config``."""
    want = config.metadata()
    return all(meta.get(k, default) == want[k] for k, default in _SETUP_KEYS.items())


@dataclass(frozen=True)
class PlanProgress:
    """What the storage holds of one planned study (``linkadapt evidence --list``)."""

    study: str
    label: str
    target: int  # trials the plan asks for
    complete: int = 0
    feasible: int = 0
    failed: int = 0
    planned_setup: bool = True  # False: a study of that name with another setup (not the plan's)


def plan_progress(storage: str, studies: list[PlannedStudy]) -> list[PlanProgress]:
    """Per planned study, what ``storage`` holds of it; a study (or an SQLite or journal file)
    not there yet holds nothing. Reads only: nothing is created or trained."""
    from linkadapt.study.storage import count_states, open_studies, storage_file

    file = storage_file(storage)
    opened = {} if file is not None and not file.is_file() else {
        ls.name: ls for ls in open_studies(storage, [p.config.study for p in studies],
                                           missing_ok=True)}
    out = []
    for p in studies:
        ls = opened.get(p.config.study)
        if ls is None:
            out.append(PlanProgress(p.config.study, p.label, p.config.target))
            continue
        c = count_states(ls.study)
        out.append(PlanProgress(p.config.study, p.label, p.config.target, c["complete"],
                                c["feasible"], c["fail"], has_plan_setup(ls.meta, p.config)))
    return out


def progress_lines(rows: list[PlanProgress]) -> list[str]:
    """``evidence --list``'s text: one line per study, then the count done."""
    width = max((len(r.study) for r in rows), default=0)
    lwidth = max((len(r.label) for r in rows), default=0)
    lines = []
    for r in rows:
        state = ("not the plan's setup: rename it" if not r.planned_setup else
                 "done" if r.complete >= r.target else "partial" if r.complete else "to run")
        failed = f", {r.failed} failed" if r.failed else ""
        lines.append(f"{r.study:<{width}}  {r.label:<{lwidth}}  {r.complete}/{r.target} "
                     f"complete, {r.feasible} feasible{failed}  [{state}]")
    done = sum(r.planned_setup and r.complete >= r.target for r in rows)
    lines.append(f"{done} of {len(rows)} studies done")
    return lines


def run_evidence(storage: str, results: str, part: str = "1/1",
                 which: str = "formulation", only: tuple[str, ...] = (),
                 progress: Callable[[int, int, str], None] | None = None) -> list[str]:
    """Run (or resume) this process's share of a plan; return the studies it ran.

    ``which``: a built-in plan's name (:data:`PLANS`) or a plan file's path. ``only``:
    shell patterns on study names or labels (:func:`select`);
    the shares of ``part`` split what they select. ``progress(k, n, what)`` is told before
    each of the n studies that still have trials to run (the ones done are only checked), so
    an ETA counts real work.
    """
    share = plan_studies(storage, results, which, only, part)
    left = {r.study for r in plan_progress(storage, share)
            if not (r.planned_setup and r.complete >= r.target)}
    todo = [p for p in share if p.config.study in left]
    done = []
    for i, p in enumerate(share, 1):
        if progress is not None and p in todo:
            k = todo.index(p)
            progress(k, len(todo), f"{p.config.study}: training and testing "
                                   f"({k} of {len(todo)} studies left to run done)")
        res = run_study(p.config)
        c = res.counts
        print(f"[{i}/{len(share)}] {res.name}: {c['complete']}/{p.config.target} complete, "
              f"{c['feasible']} feasible", flush=True)
        if res.interrupted:
            raise KeyboardInterrupt
        done.append(res.name)
    return done
