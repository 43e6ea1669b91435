"""Evidence plans as data: a TOML file of learner entries and phases, expanded into studies.

A plan file (the built-in ones are under ``plans/``, installed as ``linkadapt.plans``)::

    description = "one line: what the plan answers"
    [defaults]                    # StudyConfig fields for every study, and `formulation`
    preset = "aligned"
    agent = "conditioned"
    [learners.sac-h11]            # a learner label -> how it trains and what it observes
    algo = "sac"                  # default: the label
    description = "SAC on the last 11 pilots"
    scenario = { obs_history = 11 }   # ScenarioConfig fields on top of formulation + scenario
    memoryless = ["sac"]          # its memoryless versions, most alike first
    [[phases]]                    # learners x scenarios x seeds (x w1), seeds outermost
    learners = ["sac-h11"]
    scenarios = ["block", "ar1-500"]
    seeds = 5

Every key a learner or a phase sets that is not one of the plan's own (``PLAN_KEYS``) is a
``StudyConfig`` field, checked against the dataclass, so a typo is an error, not a silent
default. The same file gives the same studies, in the same order, on every machine.
"""

from __future__ import annotations

import dataclasses
import difflib
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from linkadapt.envs import SCENARIOS, ConfigError, ScenarioConfig, formulation, scenario_config
from linkadapt.study.core import LinkadaptError
from linkadapt.study.run import StudyConfig

#: Study-name and label templates of a seed study: ``{learner}`` is the learner's label,
#: ``{algo}`` its algorithm, ``{mode}`` "trial" or "cond", ``{w1}`` the fixed ω1 (``:g``).
DEFAULT_NAME = "{learner}-{mode}-{scenario}-s{seed}"
DEFAULT_LABEL = "{learner}/{scenario}"
#: Keys of a learner entry that are the plan's own, not StudyConfig fields.
LEARNER_KEYS = frozenset({"algo", "description", "scenario", "memoryless", "twin_of", "twin",
                          "label", "name"})
#: Keys of a phase (and of ``[defaults]``) that are the plan's own.
PHASE_KEYS = frozenset({"learners", "scenarios", "seeds", "w1", "scenario", "formulation",
                        "label", "name"})
#: StudyConfig fields a plan may not set: they belong to the command that runs it.
_RUNTIME = frozenset({"storage", "results", "progress", "study", "algo", "agent_seed", "w1",
                      "scenario", "jobs"})
_CONFIG_FIELDS = frozenset(f.name for f in dataclasses.fields(StudyConfig)) - _RUNTIME
_SCENARIO_FIELDS = frozenset(f.name for f in dataclasses.fields(ScenarioConfig))


@dataclass(frozen=True)
class Learner:
    """One learner entry of a plan."""

    label: str
    algo: str
    description: str = ""
    scenario: Mapping[str, Any] = field(default_factory=dict)  # ScenarioConfig overrides
    config: Mapping[str, Any] = field(default_factory=dict)  # StudyConfig overrides
    memoryless: tuple[str, ...] = ()  # its memoryless versions, most alike first
    twin_of: str | None = None  # the learner this cheaper twin stands in for
    twin: tuple[str, str] | None = None  # (what differs, how the doc names it)
    label_template: str | None = None
    name_template: str | None = None


@dataclass(frozen=True)
class Phase:
    learners: tuple[str, ...]
    scenarios: tuple[str | None, ...]
    seeds: int
    w1: tuple[float | None, ...]
    settings: Mapping[str, Any]  # StudyConfig, formulation, scenario and template keys


@dataclass(frozen=True)
class PlanFile:
    """A parsed plan file: its learners and phases (``expand`` turns it into studies)."""

    name: str
    description: str
    defaults: Mapping[str, Any]
    learners: Mapping[str, Learner]
    phases: tuple[Phase, ...]
    paper: Mapping[str, float] = field(default_factory=dict)  # what the paper reports, by algo


@dataclass(frozen=True)
class PlannedStudy:
    label: str  # the group it reports under (``learner/scenario``)
    config: StudyConfig
    learner: str = ""  # the learner entry's label


def builtin_plans() -> tuple[str, ...]:
    """The names of the plans shipped with linkadapt (``plans/NAME.toml``)."""
    return tuple(sorted(p.name[:-5] for p in resources.files("linkadapt.plans").iterdir()
                        if p.name.endswith(".toml")))


def _fail(where: str, msg: str) -> LinkadaptError:
    return LinkadaptError(f"plan {where}: {msg}")


def _check_keys(where: str, table: Mapping[str, Any], own: frozenset[str]) -> None:
    for key in table:
        if key not in own and key not in _CONFIG_FIELDS:
            near = difflib.get_close_matches(key, sorted(own | _CONFIG_FIELDS), n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise _fail(where, f"unknown key '{key}'{hint}")


def _learner(where: str, label: str, t: Mapping[str, Any]) -> Learner:
    if not isinstance(t, Mapping):
        raise _fail(where, f"learner '{label}' must be a table")
    _check_keys(f"{where}, learner '{label}'", t, LEARNER_KEYS)
    twin = t.get("twin")
    if twin is not None and (not isinstance(twin, list) or len(twin) != 2):
        raise _fail(where, f"learner '{label}': twin must be [what differs, its name]")
    return Learner(
        label, str(t.get("algo", label)), str(t.get("description", "")),
        dict(t.get("scenario", {})), {k: v for k, v in t.items() if k in _CONFIG_FIELDS},
        tuple(t.get("memoryless", ())), t.get("twin_of"), tuple(twin) if twin else None,
        t.get("label"), t.get("name"))


def _phase(where: str, i: int, t: Mapping[str, Any], learners: Mapping[str, Learner]) -> Phase:
    w = f"{where}, phase {i + 1}"
    _check_keys(w, t, PHASE_KEYS)
    names = tuple(t.get("learners", ()))
    if not names:
        raise _fail(w, "no learners")
    for n in names:
        if n not in learners:
            near = difflib.get_close_matches(n, list(learners), n=1)
            raise _fail(w, f"learner '{n}' has no [learners.{n}] entry"
                        + (f" (did you mean '{near[0]}'?)" if near else ""))
    scens = tuple(t.get("scenarios", ())) or (None,)
    for s in scens:
        if s is not None and s not in SCENARIOS:
            raise _fail(w, f"unknown scenario '{s}' (choose from {', '.join(SCENARIOS)})")
    seeds = t.get("seeds", 1)
    if not isinstance(seeds, int) or seeds < 1:
        raise _fail(w, f"seeds must be a positive integer, not {seeds!r}")
    w1 = tuple(float(x) for x in t.get("w1", ())) or (None,)
    settings = {k: v for k, v in t.items() if k not in ("learners", "scenarios", "seeds", "w1")}
    return Phase(names, scens, seeds, w1, settings)


def parse_plan(text: str, name: str = "<plan>") -> PlanFile:
    """A plan file's text, parsed and checked (one-line errors naming the bad key)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise _fail(name, f"not valid TOML: {e}") from None
    _check_keys(name, {k: v for k, v in data.items()
                       if k not in ("description", "defaults", "learners", "phases", "paper")},
                frozenset())
    defaults = data.get("defaults", {})
    _check_keys(f"{name}, [defaults]", defaults, PHASE_KEYS)
    learners = {label: _learner(name, label, t)
                for label, t in data.get("learners", {}).items()}
    phases = tuple(_phase(name, i, t, learners) for i, t in enumerate(data.get("phases", [])))
    if not phases:
        raise _fail(name, "no [[phases]]")
    paper = {str(k): float(v) for k, v in data.get("paper", {}).items()}
    return PlanFile(name, str(data.get("description", "")), defaults, learners, phases, paper)


def load_plan(which: str) -> PlanFile:
    """A built-in plan by name, or a user's plan file by path (``plans/ranking.toml``)."""
    path = Path(which)
    if which.endswith(".toml") or path.is_file():
        try:
            return parse_plan(path.read_text(), path.stem)
        except OSError as e:
            raise LinkadaptError(f"cannot read plan file '{which}': {e.strerror}") from None
    if which not in builtin_plans():
        near = difflib.get_close_matches(which, builtin_plans(), n=1)
        hint = f"; did you mean {near[0]}?" if near else ""
        raise LinkadaptError(f"unknown plan '{which}' (choose from "
                             f"{', '.join(builtin_plans())}, or give a .toml file){hint}")
    return parse_plan((resources.files("linkadapt.plans") / f"{which}.toml").read_text(), which)


def _study(plan: PlanFile, phase: Phase, lr: Learner, scen: str | None, seed: int,
           w1: float | None, base: StudyConfig) -> PlannedStudy:
    s = {**plan.defaults, **phase.settings}
    config = {k: v for k, v in s.items() if k in _CONFIG_FIELDS} | dict(lr.config)
    if "hyperparams" in config:
        config["hyperparams"] = tuple(config["hyperparams"])
    overrides = {**dict(s.get("scenario", {})), **dict(lr.scenario)}
    for key in overrides:
        if key not in _SCENARIO_FIELDS:
            near = difflib.get_close_matches(key, sorted(_SCENARIO_FIELDS), n=1)
            raise _fail(plan.name, f"learner '{lr.label}': unknown scenario setting '{key}'"
                        + (f" (did you mean '{near[0]}'?)" if near else ""))
    try:
        form = formulation(str(s.get("formulation", "paper")))
        cfg = scenario_config(scen, form) if scen is not None else form
        cfg = cfg.replace(**overrides)
    except ConfigError as e:
        raise _fail(plan.name, f"learner '{lr.label}': {e}") from None
    fields = {"learner": lr.label, "algo": lr.algo, "scenario": scen or "", "seed": seed,
              "w1": f"{w1:g}" if w1 is not None else "",
              "mode": "cond" if config.get("agent", base.agent) == "conditioned" else "trial"}
    name = (lr.name_template or s.get("name") or DEFAULT_NAME).format(**fields)
    label = (lr.label_template or s.get("label") or DEFAULT_LABEL).format(**fields)
    try:
        study = dataclasses.replace(base, algo=lr.algo, agent_seed=seed, w1=w1, scenario=cfg,
                                    study=name, **config)
    except (TypeError, ValueError) as e:
        raise _fail(plan.name, f"learner '{lr.label}': {e}") from None
    return PlannedStudy(label, study, lr.label)


def expand(plan: PlanFile, storage: str, results: str) -> list[PlannedStudy]:
    """Every study of ``plan``, phase by phase; within a phase seeds outermost, then
    scenarios, learners and ω1 points, so an interrupted phase holds n seeds of each of its
    scenarios rather than every seed of one."""
    base = StudyConfig(storage=storage, results=results, progress=False, seed=0)
    return [_study(plan, ph, plan.learners[lr], scen, i, w1, base)
            for ph in plan.phases for i in range(ph.seeds) for scen in ph.scenarios
            for lr in ph.learners for w1 in ph.w1]
